"""A grain's energy cycle by cycle, just below and just above the sedimentation angle of R = 5.

Below theta_sed(5) the grain loses more in the collision cascade than the slope gives it back and
stops at the first barrier it cannot climb; above, its energy converges to the fixed point
alpha Delta E_K / (1 - alpha). Both grains start from the same energy. The script prints how each
sequence ends and saves grain_cycles.png.

Run it as ``python grain_cycles.py [OUTPUT_FOLDER]``.
"""

import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import granflow as gf  # noqa: E402
from granflow.dynamics import grain_cycles  # noqa: E402
from granflow.plotting import plot_grain_energies  # noqa: E402

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)

R = 5.0
critical = gf.theta_sed(R)
print(f"theta_sed({R:g}) = {critical:.4f} deg")

trajectories = [grain_cycles(critical + offset, R, 2.0) for offset in (-0.5, +0.5)]
for tr in trajectories:
    if tr.stopped:
        print(f"theta = {tr.theta:.4f} deg: stops at cycle {tr.stop_cycle}, alpha = {tr.alpha:.4f}")
    else:
        print(f"theta = {tr.theta:.4f} deg: flows, energy -> {tr.energies[-1]:.6f} m g d "
              f"(fixed point {tr.limit:.6f}), alpha = {tr.alpha:.4f}")

ax = plot_grain_energies(trajectories)
ax.set_title(rf"a grain at $\mathcal{{R}} = {R:g}$, $\theta_{{sed}} = {critical:.2f}^\circ$")
ax.figure.savefig(out / "grain_cycles.png", dpi=80)
plt.close(ax.figure)
print(f"wrote {out / 'grain_cycles.png'}")
