"""Reading a DEM table: the project's inclined-plane stop angles against theta_sed(R).

``data/dem/plane-20x10/stop_angles.csv`` holds one row per (R, seed) of a stop-angle campaign (see
the DEM plane page for how it was made; its ``campaign.json`` holds the command).
:func:`granflow.dem.campaign.read_table` reads it back with its types. The script averages the seeds
of each thickness, turns the settled layer's thickness (measured normal to the plane) into the
model's vertical R at the stop angle, prints each stop angle beside the model's theta_sed there (the
paper's parameters), and draws them on the phase diagram (dem_table.png).

Run it as ``python dem_table.py [OUTPUT_FOLDER] [TABLE]``; TABLE defaults to the shipped table, found
through :func:`granflow.datapath.data_dir` (the source checkout's ``data/``, or ``$GRANFLOW_DATA``).
"""

import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import granflow as gf  # noqa: E402
from granflow.datapath import data_dir  # noqa: E402
from granflow.dem.campaign import read_table, summarize  # noqa: E402
from granflow.plotting import plot_phase_diagram  # noqa: E402
from granflow.report import plane_measurements  # noqa: E402

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)
table = pathlib.Path(sys.argv[2]) if len(sys.argv) > 2 else data_dir() / "dem" / "plane-20x10" / "stop_angles.csv"

rows = read_table(table)
summary = summarize(rows)
points = plane_measurements(summary)  # R counted vertically, theta_err from brackets and seeds
model = gf.theta_sed(points.R)
print(f"{len(rows)} runs in {table.name}, {len(summary)} thicknesses")
print("R_nominal  R_normal  R_vertical  theta_stop [deg]  theta_sed [deg]")
for row, r, theta, err, sed in zip(summary, points.R, points.theta, points.theta_err, model):
    print(f"{row['R_nominal']:9.1f}  {row['R_measured']:8.3f}  {r:10.3f}  {theta:8.3f} +- {err:.3f}  {sed:15.3f}")
print(f"rms(theta_sed - theta_stop) = {np.sqrt(np.mean((model - points.theta) ** 2)):.3f} deg")

ax = plot_phase_diagram(r_max=25.0)
ax.errorbar(points.R, points.theta, yerr=points.theta_err, fmt="s", mfc="white", capsize=2,
            label=r"DEM $\theta_{stop}$, $\mathcal{R}$ counted vertically")
ax.legend(loc="upper right", fontsize="small")
ax.figure.savefig(out / "dem_table.png", dpi=80)
plt.close(ax.figure)
print(f"wrote {out / 'dem_table.png'}")
