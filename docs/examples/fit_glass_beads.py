"""Fitting xi and D to the shipped stop law of glass beads (Forterre & Pouliquen 2003).

The law tan theta_stop = tan theta1 + (tan theta2 - tan theta1) / (1 + h/L), with theta1 = 20.9 deg,
theta2 = 32.76 deg, L = 0.825 mm for d = 0.5 mm beads, is sampled at a few thicknesses (the points are
marked as sampled from a law, not measured) and compared with theta_sed(R); the law's h is normal to
the plane, the points' R counted vertically as the model's (R = h / cos theta). xi and D are fitted with
the paper's values for everything else (mu_eff = tan 20 deg, phi_sol = 23.4 deg), with errors from the
Jacobian and 95 % intervals from a bootstrap over the points. The script prints the fit and saves
fit_glass_beads.png. The residuals stay near 1 deg: the law approaches its large-R limit as 1/R, the
model's theta_sed exponentially, so no (xi, D) follows it closely over the whole range.

Run it as ``python fit_glass_beads.py [OUTPUT_FOLDER]``.
"""

import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import granflow as gf  # noqa: E402
from granflow import measurements  # noqa: E402
from granflow.fitting import fit  # noqa: E402
from granflow.units import vertical_thickness  # noqa: E402

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)

data = measurements.sample_stop_law([1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0])
result = fit(data, ("xi", "D"), bootstrap=100, seed=1)

for name in result.names:
    low, high = result.bootstrap[name]
    print(f"{name} = {result.values[name]:.4f} +- {result.errors[name]:.4f}  (95 % bootstrap: {low:.4f} .. {high:.4f})")
print(f"rms residual = {result.rms:.4f} deg on {result.n_points} points")
if result.at_bound:
    print(f"at a bound: {', '.join(result.at_bound)}")

fig, ax = plt.subplots()
ax.plot(data.R, data.theta, "o", mfc="white", label="Forterre & Pouliquen (2003), sampled")
h = np.linspace(0.7, 25.0, 200)
law = measurements.stop_angle_law(h)
ax.plot(vertical_thickness(h, law), law, "k:", lw=0.8, label="the law")
r = np.linspace(0.7, 25.0, 200)
ax.plot(r, gf.theta_sed(r, result.params), "C0",
        label=rf"$\theta_{{sed}}$, $\xi = {result.values['xi']:.2f}$, $D = {result.values['D']:.2f}$")
ax.set_xlabel(r"thickness $\mathcal{R}$, counted vertically [d]")
ax.set_ylabel(r"stop angle [deg]")
ax.legend(fontsize="small")
fig.savefig(out / "fit_glass_beads.png", dpi=80)
plt.close(fig)
print(f"wrote {out / 'fit_glass_beads.png'}")
