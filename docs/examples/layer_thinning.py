"""A layer on an inclined plane (glued bed) thinning layer by layer until it stops.

On a glued bed a layer cannot grow; below theta_sed(R) its lowest flowing layer stops, R -> R - 1,
and since theta_sed grows as R shrinks, a layer that starts thinning goes on until it has stopped
whole. Above theta_sed(R0) it flows steadily. The script follows a 10-layer flow at two angles, prints
each history and draws both on the phase diagram (layer_thinning.png).

Run it as ``python layer_thinning.py [OUTPUT_FOLDER]``.
"""

import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import granflow as gf  # noqa: E402
from granflow.dynamics import layer_evolution  # noqa: E402
from granflow.plotting import plot_layer_histories, plot_phase_diagram  # noqa: E402

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)

R0 = 10
print(f"theta_sed({R0}) = {gf.theta_sed(R0):.4f} deg")
histories = [layer_evolution(theta, R0, erodible=False) for theta in (20.5, 22.0)]
for h in histories:
    steps = " -> ".join(str(int(r)) for r in h.thicknesses)
    print(f"theta = {h.theta:g} deg: {h.state}, R: {steps}")

ax = plot_phase_diagram(r_max=15.0)
plot_layer_histories(histories, ax=ax)
ax.set_title(rf"a layer of $\mathcal{{R}}_0 = {R0}$ on a glued bed")
ax.figure.savefig(out / "layer_thinning.png", dpi=80)
plt.close(ax.figure)
print(f"wrote {out / 'layer_thinning.png'}")
