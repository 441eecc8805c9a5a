"""Phase diagram of one material: where a layer of thickness R sediments, flows steadily or erodes.

A material enters the model through its effective friction and its static packing: here glass beads
with an effective friction angle of 21 degrees (mu_eff = tan 21 deg) and phi_sol = 26 degrees, inside
the paper's band of 23.4-30 degrees. The script prints both critical angles on a few thicknesses and
the regime of a 26 degree slope, and saves the phase diagram as phase_diagram.png.

Run it as ``python phase_diagram.py [OUTPUT_FOLDER]``.
"""

import math
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import granflow as gf  # noqa: E402
from granflow.plotting import plot_phase_diagram  # noqa: E402

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)

material = gf.ModelParameters(mu_eff=math.tan(math.radians(21.0)), phi_sol=26.0)
R = np.array([1.0, 2.0, 5.0, 10.0, 30.0])
theta_sed, theta_ero = gf.critical_angles(R, material)
slope = 26.0
names = {-1: "sedimentation", 0: "stationary", 1: "erosion"}

print("R [d]   theta_sed [deg]   theta_ero [deg]   regime at 26 deg")
for r, s, e, k in zip(R, theta_sed, theta_ero, gf.regime(slope, R, material)):
    print(f"{r:5.1f}   {s:15.3f}   {e:15.3f}   {names[int(k)]}")

ax = plot_phase_diagram(material, band=(23.4, 30.0))
ax.axhline(slope, color="C3", lw=1.0)
ax.set_title(r"glass beads, $\mu_{eff} = \tan 21^\circ$")
ax.figure.savefig(out / "phase_diagram.png", dpi=80)
plt.close(ax.figure)
print(f"wrote {out / 'phase_diagram.png'}")
