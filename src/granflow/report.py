"""The confrontation of the model with data: datasets from the project's DEM and the published law,
fits of xi and D, comparisons of models, and a Markdown report of what the data support.
"""

from __future__ import annotations

import math

import numpy as np

from granflow import measurements
from granflow.angles import large_thickness_limits
from granflow.fitting import FitError, compare_ansatz, fit, fit_constant_angles, model_angles
from granflow.parameters import DEFAULT_PARAMETERS

#: Thicknesses at which the published stop law is sampled for fitting. [d]
LAW_THICKNESSES = np.array([1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0])


def plane_measurements(summary, source="granflow DEM, inclined plane"):
    """Stop-angle points from a plane campaign's summary (error = half the union of the brackets,
    combined with the spread over seeds)."""
    theta = [row["theta_stop"] for row in summary]
    err = [math.hypot(row["error"], row["seed_std"]) for row in summary]
    return measurements.make(theta, [row["R_measured"] for row in summary], "stop", err,
                             material="d = 1 mm spheres (DEM)", source=source)


def heap_measurements(rows, source="granflow DEM, heap"):
    """Heap points from a heap campaign's rows: steady, not intermittent, with a finite R; one point per
    (box length, rate), averaged over seeds.

    theta_err combines the spread of theta_heap over time blocks (mean over seeds) with the spread over
    seeds (sample standard deviation, when there are several); R_err likewise. Where a run has too few
    blocks for a spread, a floor of 0.5 deg stands in (this project's choice, not a measurement). Neither
    catches systematic errors such as the fit range (about 1 deg in short boxes).
    """
    keep = [r for r in rows if str(r["steady"]) == "True" and str(r["intermittent"]) == "False"
            and math.isfinite(float(r["R"])) and math.isfinite(float(r["theta_heap"]))]
    if not keep:
        return None
    groups = {}
    for r in keep:
        groups.setdefault((float(r["length"]), float(r["rate"])), []).append(r)

    def number(value, default):
        try:
            v = float(value)
        except (TypeError, ValueError):
            return default
        return v if math.isfinite(v) else default

    theta, radius, theta_err, radius_err = [], [], [], []
    for group in groups.values():
        t = np.array([float(r["theta_heap"]) for r in group])
        h = np.array([float(r["R"]) for r in group])
        seeds_t = float(np.std(t, ddof=1)) if len(t) > 1 else 0.0
        seeds_h = float(np.std(h, ddof=1)) if len(h) > 1 else 0.0
        theta.append(float(t.mean()))
        radius.append(float(h.mean()))
        theta_err.append(math.hypot(np.mean([number(r["theta_heap_std"], 0.5) for r in group]), seeds_t))
        radius_err.append(math.hypot(np.mean([number(r["R_std"], 0.0) for r in group]), seeds_h))
    return measurements.make(theta, radius, "heap", theta_err, radius_err,
                             material="d = 1 mm spheres (DEM)", source=source)


def _rms(data, params):
    r = model_angles(data, params) - data.theta
    return float(np.sqrt(np.nanmean(r**2))), float(np.nanmax(np.abs(r)))


def confront(datasets, params=DEFAULT_PARAMETERS, bootstrap=200):
    """Fit each dataset and their joint set; returns a dict of results and the report's Markdown."""
    lines = ["# granflow: the model against the data", ""]
    lines += [f"Model parameters held fixed: mu_eff = {params.mu_eff:.4f} (tan {params.friction_angle:.1f}°), "
              f"a = {params.a:g}, phi_sol = {params.phi_sol:g}°, ansatz `{params.ansatz}`. "
              "The paper's best fit: xi = 4.7, D = 0.94.", ""]
    lines += ["## Data", "", "| dataset | kind | points | R range [d] | theta range [deg] | errors |", "|---|---|---|---|---|---|"]
    for name, data in datasets.items():
        errs = "given" if np.isfinite(data.theta_err).all() else "none (scatter sets the weights)"
        lines.append(f"| {name} | {', '.join(sorted(set(data.kind)))} | {len(data)} | {data.R.min():.2g}–{data.R.max():.3g} "
                     f"| {data.theta.min():.2f}–{data.theta.max():.2f} | {errs} |")
    lines.append("")

    # At the paper's parameters
    lines += ["## The paper's parameters on this data", "", "| dataset | RMS residual [deg] | largest [deg] | mean residual [deg] |", "|---|---|---|---|"]
    at_paper = {}
    for name, data in datasets.items():
        rms, worst = _rms(data, params)
        mean = float(np.nanmean(model_angles(data, params) - data.theta))
        at_paper[name] = (rms, worst, mean)
        lines.append(f"| {name} | {rms:.2f} | {worst:.2f} | {mean:+.2f} |")
    lines += ["", "(residual = model − data: negative means the data lie above the model curve)", ""]

    # Fits
    fits = {}
    plans = [(name, data, ("xi", "D")) for name, data in datasets.items()]
    dem = [d for n, d in datasets.items() if n.startswith("DEM")]
    if len(dem) == 2:
        plans.append(("DEM plane + heap (joint)", dem[0] + dem[1], ("xi", "D")))
    plans += [(f"{name}, mu_eff free too", data, ("xi", "D", "mu_eff")) for name, data in datasets.items()
              if set(data.kind) == {"stop"}]
    lines += ["## Fits", "", "| data | free | values | standard errors | 95 % bootstrap | corr(xi, D) | χ²/dof | RMS [deg] |",
              "|---|---|---|---|---|---|---|---|"]
    for name, data, names in plans:
        try:
            res = fit(data, names, params, bootstrap=bootstrap)
        except FitError as exc:
            lines.append(f"| {name} | {', '.join(names)} | refused: {exc} | | | | | |")
            fits[name] = exc
            continue
        fits[name] = res
        vals = ", ".join(f"{n} = {res.values[n]:.3g}" + (" (at its bound)" if n in res.at_bound else "") for n in names)
        errs = ", ".join(f"{res.errors[n]:.2g}" for n in names)
        boot = ", ".join(f"[{res.bootstrap[n][0]:.3g}, {res.bootstrap[n][1]:.3g}]" for n in names) if res.bootstrap else "–"
        corr = f"{res.correlation[0, 1]:+.2f}" if len(names) > 1 else "–"
        lines.append(f"| {name} | {', '.join(names)} | {vals} | {errs} | {boot} | {corr} | {res.reduced_chi2:.2f} | {res.rms:.2f} |")
    lines.append("")

    # Residuals of every (xi, D) fit
    data_for = {name: data for name, data, _ in plans}
    lines += ["## Residuals of each (xi, D) fit", ""]
    for name, res in fits.items():
        if isinstance(res, Exception) or res.names != ("xi", "D"):
            continue
        data = data_for[name]
        cells = ", ".join(f"R={r:.3g} ({k}): {e:+.2f}" for r, k, e in zip(data.R, data.kind, res.residuals))
        lines.append(f"- {name}: {cells}")
    lines.append("")

    # Model comparisons
    lines += ["## Model comparisons (AIC, lower is better; differences above ~4 matter)", ""]
    comparison_data = dem[0] + dem[1] if len(dem) == 2 else next(iter(datasets.values()))
    label = "DEM plane + heap" if len(dem) == 2 else next(iter(datasets))
    try:
        forms = compare_ansatz(comparison_data, ["exponential", "tanh", "rational", "algebraic"], params=params)
        lines.append(f"Ansatz forms on {label}: " + ", ".join(
            f"{k} AIC {v.aic:.1f} (xi {v.values['xi']:.3g}, D {v.values['D']:.3g})" for k, v in forms.items()))
    except FitError as exc:
        forms = {}
        lines.append(f"Ansatz comparison refused: {exc}")
    one = fit_constant_angles(comparison_data)
    two = fit_constant_angles(comparison_data, per_kind=True)
    model_fit = fits.get("DEM plane + heap (joint)") if len(dem) == 2 else None
    lines += ["", f"On {label}: one neutral angle (BCRE) theta* = {one.values['all']:.2f}°, AIC {one.aic:.1f}; "
              f"one constant angle per process {', '.join(f'{k} {v:.2f}°' for k, v in two.values.items())}, AIC {two.aic:.1f}"
              + (f"; the model (xi, D), AIC {model_fit.aic:.1f}." if model_fit and not isinstance(model_fit, Exception) else "."), ""]

    # Claims
    lines += ["## The paper's claims, on this data", ""]
    lines += claims(datasets, params, one, two, model_fit)
    return {"fits": fits, "at_paper": at_paper, "ansatz": forms, "bcre": one, "two_constants": two,
            "markdown": "\n".join(lines) + "\n"}


def claims(datasets, params, one, two, model_fit):
    """Each claim with the evidence for or against it, in words and numbers."""
    out = []
    plane = datasets.get("DEM plane")
    heap = datasets.get("DEM heap")
    sed_inf, ero_inf = large_thickness_limits(params)
    if plane is not None:
        order = np.argsort(plane.R)
        steps = np.diff(plane.theta[order])
        falls = int(np.sum(steps < 0))
        out.append(f"- **θ_stop decreases with R** (θ_sed does): {falls} of {len(steps)} steps between successive "
                   f"thicknesses go down; θ_stop from {plane.theta[order][0]:.2f}° at R = {plane.R[order][0]:.2f} to "
                   f"{plane.theta[order][-1]:.2f}° at R = {plane.R[order][-1]:.2f}. "
                   + ("Supported." if falls >= len(steps) - 1 else "Not clearly supported."))
        thick = plane.theta[order][-1]
        out.append(f"- **Thick layers stop near arctan μ_eff = {params.friction_angle:.1f}°** (model: θ_sed(∞) = "
                   f"{sed_inf:.2f}°): the thickest DEM layer stops at {thick:.2f}° ± {plane.theta_err[order][-1]:.2f}°, "
                   f"{thick - params.friction_angle:+.2f}° from arctan μ_eff. "
                   + ("Supported." if abs(thick - params.friction_angle) < 1.5 else
                      "Not supported at this precision: this DEM material's large-R stop angle differs from 20°."))
        rms = _rms(plane, params)[0]
        out.append(f"- **θ_stop ≃ θ_sed with the paper's ξ = 4.7, D = 0.94**: RMS residual {rms:.2f}° on the DEM plane. "
                   + ("Supported." if rms < 1.0 else f"Not supported as such: the DEM points sit off the curve by {rms:.1f}° RMS."))
    if heap is not None:
        rms = _rms(heap, params)[0]
        out.append(f"- **θ_heap ≃ θ_ero with the paper's parameters**: RMS residual {rms:.2f}° on {len(heap)} heap point(s) "
                   f"(model θ_ero(∞) = {ero_inf:.2f}°). " + ("Supported." if rms < 1.0 else "Not supported as such."))
    if plane is not None and heap is not None:
        above = []
        for r, t in zip(heap.R, heap.theta):
            stop_here = float(np.interp(r, np.sort(plane.R), plane.theta[np.argsort(plane.R)]))
            above.append(t - stop_here)
        out.append(f"- **Two distinct angles, θ_sed < θ_ero**: heap angles exceed the stop angle at the same R by "
                   f"{', '.join(f'{a:+.2f}°' for a in above)}. "
                   + ("Supported." if all(a > 0 for a in above) else "Not supported on every point."))
        out.append(f"- **Does the data need two angles?** One neutral angle (BCRE) AIC {one.aic:.1f} against one per "
                   f"process {two.aic:.1f}: " + ("yes, two angles are clearly preferred." if two.aic + 4 < one.aic
                                                  else "the difference is not decisive on this data."))
    if not out:
        out.append("- No DEM data were found; only the model and the published law are compared.")
    return out
