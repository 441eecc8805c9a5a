"""Reading a DEM table: the project's inclined-plane stop angles against theta_sed(R).

``data/dem/plane-20x10/stop_angles.csv`` holds one row per (R, seed) of a stop-angle campaign (see
the DEM plane page for how it was made; its ``campaign.json`` holds the command). The script averages
the seeds of each thickness, prints each stop angle beside the model's theta_sed at the measured
thickness (the paper's parameters), and draws them on the phase diagram (dem_table.png).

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
from granflow.plotting import plot_phase_diagram, plot_stop_angles  # noqa: E402

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)
table = pathlib.Path(sys.argv[2]) if len(sys.argv) > 2 else data_dir() / "dem" / "plane-20x10" / "stop_angles.csv"

rows = read_table(table)
summary = summarize(rows)
print(f"{len(rows)} runs in {table.name}, {len(summary)} thicknesses")
print("R_nominal  R_measured  theta_stop [deg]  theta_sed [deg]")
residuals = []
for point in summary:
    model = gf.theta_sed(point["R_measured"])
    residuals.append(model - point["theta_stop"])
    print(f"{point['R_nominal']:9.1f}  {point['R_measured']:10.3f}  "
          f"{point['theta_stop']:8.3f} +- {point['error']:.3f}  {model:15.3f}")
print(f"rms(theta_sed - theta_stop) = {np.sqrt(np.mean(np.square(residuals))):.3f} deg")

ax = plot_phase_diagram(r_max=25.0)
plot_stop_angles(summary, ax=ax)
ax.figure.savefig(out / "dem_table.png", dpi=80)
plt.close(ax.figure)
print(f"wrote {out / 'dem_table.png'}")
