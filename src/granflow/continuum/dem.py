"""The continuum model against the committed DEM heap runs: velocity law from the steady states, the
erosion rate from the transients after the box is opened.

The DEM results (``data/dem/heap-*/results/*.json``) hold, per run, the grain count in the box and
the free-surface angle every 0.05 s from the opening, and the steady R and theta_heap. Conversions:
a grain is pi/6 d^3 of solid, the packing fraction is taken as ``PACKING`` = 0.6 (the value the heap
deck fills with; not measured per run), d = 1 mm and g = 9.81 m/s^2, so the time unit
sqrt(d/g) = 10.1 ms.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

import numpy as np
from scipy.optimize import least_squares

from granflow.continuum.closures import Closure
from granflow.continuum.scenarios import dem_box
from granflow.units import vertical_thickness

PACKING = 0.6
GRAIN_VOLUME = math.pi / 6.0  # [d^3]
CAMPAIGNS = ("dem/heap-rates", "dem/heap-lengths")


def time_unit(diameter=1e-3, gravity=9.81):
    """sqrt(d/g). [s]"""
    return math.sqrt(diameter / gravity)


def flux_per_width(rate, width, *, packing=PACKING, diameter=1e-3, gravity=9.81):
    """A refill of ``rate`` grains/s over a width [d] as the continuum flux q. [d sqrt(g d)]"""
    bulk = rate * GRAIN_VOLUME / (packing * width)  # [d^2 / s]
    return bulk * time_unit(diameter, gravity)


def load_heap_runs(data_dir):
    """Every committed heap run (``results/*.json`` of the heap campaigns), sorted by key. list of dict"""
    runs = []
    for campaign in CAMPAIGNS:
        for path in sorted((pathlib.Path(data_dir) / campaign / "results").glob("*.json")):
            run = json.loads(path.read_text())
            run["source"] = str(pathlib.Path(campaign) / "results" / path.name)
            runs.append(run)
    if not runs:
        raise ValueError(f"no heap results under {data_dir}/{{{','.join(CAMPAIGNS)}}}/results")
    return sorted(runs, key=lambda r: r["key"])


@dataclasses.dataclass(frozen=True)
class VelocityFit:
    """u(R) = u0 R^n fitted to the DEM steady states, q = u0 R^(n+1) (least squares in log q)."""

    u0: float
    u0_err: float
    exponent: float
    exponent_err: float
    points: int


def fit_velocity(runs, *, length=None, exponent=None):
    """Fit u0 and n of the velocity law to the (q, R) of steady DEM heaps. VelocityFit

    R is each run's flowing thickness (normal to the surface in the profile) counted vertically,
    R / cos(theta_surface), the model's convention (:func:`granflow.units.vertical_thickness`).
    Least squares in log q = log u0 + (n + 1) log R.

    Parameters
    ----------
    runs : list of dict
        From :func:`load_heap_runs`.
    length : float, optional
        Use only runs with this box length [d] (the rate study is at 45 d).
    exponent : float, optional
        Hold n at this value and fit u0 alone (``exponent_err`` is then 0).
    """
    sel = [r for r in runs if r.get("steady") and (length is None or r["length"] == length)]
    if len(sel) < 3:
        raise ValueError(f"fit_velocity needs at least 3 steady runs, got {len(sel)}")
    q = np.array([flux_per_width(r["rate"], r["width"]) for r in sel])
    # the model's R is counted vertically; the DEM profile's R is normal to the surface
    big_r = np.array([float(vertical_thickness(r["R"], r["theta_surface"])) for r in sel])
    if exponent is not None:
        log_u0 = np.log(q) - (exponent + 1.0) * np.log(big_r)
        u0 = math.exp(float(np.mean(log_u0)))
        return VelocityFit(u0=u0, u0_err=u0 * float(np.std(log_u0, ddof=1)) / math.sqrt(len(sel)),
                           exponent=float(exponent), exponent_err=0.0, points=len(sel))
    coef, cov = np.polyfit(np.log(big_r), np.log(q), 1, cov=True)
    slope, icpt = coef
    err = np.sqrt(np.diag(cov))
    u0 = math.exp(icpt)
    return VelocityFit(u0=u0, u0_err=u0 * float(err[1]), exponent=float(slope - 1.0), exponent_err=float(err[0]),
                       points=len(sel))


def model_series(run, closure, *, dx=0.5):
    """Grain count in the box and surface angle of the continuum DEM box at the run's frame times."""
    width, length = run["width"], run["length"]
    times = np.asarray(run["times"]) / time_unit()
    grains0 = run["grains"][0]
    height = grains0 * GRAIN_VOLUME / (PACKING * width * length)
    q = flux_per_width(run["rate"], width)
    res = dem_box(q, closure=closure, length=length, height=height, feed_length=run["setup"]["feed_length"],
                  t_end=float(times[-1]), dx=dx, saves=len(times))
    grains = res.mass * PACKING * width / GRAIN_VOLUME
    lo, hi = run["x_fit_range"]
    angles = np.array([res.slope_angle((lo, hi), k) for k in range(len(times))])
    return grains, angles


def _noise(run):
    """Scatter of the grain count and the surface angle over the run's steady part (>= 1 grain, 0.1 deg)."""
    t = np.asarray(run["times"])
    steady = t >= run["steady_start"]
    return max(float(np.std(np.asarray(run["grains"])[steady])), 1.0), max(float(np.std(np.asarray(run["surface_angles"])[steady])), 0.1)


@dataclasses.dataclass(frozen=True)
class RateFit:
    """The erosion rate v_ero fitted to one DEM run's transient. [sqrt(g d)]"""

    key: str
    erosion_rate: float
    erosion_rate_err: float
    chi2_per_point: float
    steady_angle_model: float
    steady_angle_dem: float


def _relaxation(grains, steady):
    """(N(t) - N_ss) / (N(0) - N_ss): the share of the excess fill still in the box. [-]"""
    n_ss = float(np.mean(grains[steady]))
    return (grains - n_ss) / (grains[0] - n_ss)


def fit_erosion_rate(run, closure, *, dx=0.5, window=1.5):
    """Fit v_ero to one run: how fast the excess fill leaves the box after the opening. RateFit

    The observable is the relaxation f(t) = (N(t) - N_ss) / (N(0) - N_ss) of the grain count, each
    normalised by its own steady value N_ss (the model's and the DEM's steady masses differ by the
    packing and angle offsets, which would otherwise swamp the transient), over the first
    ``window`` seconds. Residuals are weighted by the DEM count's scatter in its steady part; the
    standard error comes from the Jacobian, scaled by the reduced chi^2. The surface angle is not
    used: in the DEM it reaches its steady value within 0.15 s (three frames) and then fluctuates by
    about 1 deg, which leaves v_ero nearly unconstrained.
    """
    sigma_n, _ = _noise(run)
    t = np.asarray(run["times"])
    steady = t >= run["steady_start"]
    use = (t > 0) & (t <= window)
    n_dem = np.asarray(run["grains"], dtype=float)
    f_dem = _relaxation(n_dem, steady)
    sigma = sigma_n / (n_dem[0] - np.mean(n_dem[steady]))

    def residuals(p):
        grains, _ = model_series(run, closure.replace(erosion_rate=math.exp(p[0])), dx=dx)
        return (_relaxation(grains, steady)[use] - f_dem[use]) / sigma

    sol = least_squares(residuals, x0=[math.log(closure.erosion_rate)], bounds=([math.log(1e-3)], [math.log(100.0)]),
                        diff_step=0.05)
    dof = max(sol.fun.size - 1, 1)
    chi2 = float(sol.fun @ sol.fun) / dof
    jac = sol.jac
    var_log = chi2 / float(jac[:, 0] @ jac[:, 0]) if np.any(jac) else math.inf
    v = math.exp(sol.x[0])
    _, angles = model_series(run, closure.replace(erosion_rate=v), dx=dx)
    return RateFit(key=run["key"], erosion_rate=v, erosion_rate_err=v * math.sqrt(var_log), chi2_per_point=chi2,
                   steady_angle_model=float(np.mean(angles[steady])), steady_angle_dem=float(run["theta_heap"]))


def fit_dem(data_dir, closure=Closure(), *, dx=0.5):
    """Velocity law from the steady states, then v_ero run by run, and their weighted mean. dict

    The velocity law is fitted twice: u0 and n free (``velocity``), and u0 at the closure's exponent
    (``velocity_at_exponent``; the default n = 0.75 lies within the free fit's error and keeps the
    compiled solver on its fast power). The transients are fitted with the latter, so the rate found
    belongs to the closure's velocity law. ``erosion_rate_weighted_err`` is the weighted mean's
    statistical error; ``erosion_rate_scaled_err`` scales it by sqrt(chi^2/dof) of the runs about
    that mean (the runs disagree by more than their errors), the uncertainty to quote.
    """
    runs = load_heap_runs(data_dir)
    free = fit_velocity(runs, length=45.0)
    vel = fit_velocity(runs, length=45.0, exponent=closure.exponent)
    closure = closure.replace(velocity=vel.u0, exponent=vel.exponent)
    fits = [fit_erosion_rate(run, closure.replace(erosion_rate=3.0), dx=dx) for run in runs]
    v = np.array([f.erosion_rate for f in fits])
    e = np.array([f.erosion_rate_err for f in fits])
    w = 1.0 / e ** 2
    mean = float(np.sum(w * v) / np.sum(w))
    err = float(1.0 / math.sqrt(np.sum(w)))
    chi2 = float(np.sum(w * (v - mean) ** 2) / (v.size - 1)) if v.size > 1 else math.nan
    return {
        "velocity": dataclasses.asdict(free),
        "velocity_at_exponent": dataclasses.asdict(vel),
        "runs": [dataclasses.asdict(f) for f in fits],
        "erosion_rate_weighted_mean": mean,
        "erosion_rate_weighted_err": err,
        "erosion_rate_chi2_per_dof": chi2,
        "erosion_rate_scaled_err": err * math.sqrt(max(chi2, 1.0)) if math.isfinite(chi2) else err,
        "erosion_rate_spread": float(np.std(v, ddof=1)) if v.size > 1 else math.nan,
        "thickness": "vertical, R / cos(theta_surface) of each run's normal R",
        "packing": PACKING,
        "time_unit_s": time_unit(),
        "deposition": f"{closure.deposition}, k_dep = {closure.deposition_rate:g} (not fitted)",
    }


#: The DEM hysteresis campaigns: the heap approached from a steeper and from a shallower start. Per side,
#: the first present folder with a usable row is taken: the full campaign (issue 10, L >= 120 d), then
#: the L = 60 d pilot (whose "above" runs are the reduced heaps of the equivalence study, started at
#: 28 deg; its "below" runs the same set-up started at 19 deg).
HYSTERESIS_CAMPAIGNS = {"above": ("dem/heap-hysteresis-above", "dem/heap-wedge-equivalence"),
                        "below": ("dem/heap-hysteresis-below", "dem/heap-hysteresis-pilot-below")}
#: Stand-in for the "from above" points where no such campaign is present: the opened box drains down to
#: its steady angle, i.e. approaches it from above.
OPENED_BOX_CAMPAIGN = "dem/heap-rates"


def _usable_rows(rows):
    """Rows the DEM analysis marked usable; tables from before that column: report.usable_heap_rows."""
    from granflow.report import usable_heap_rows

    if any(r.get("usable") is not None for r in rows):
        return [r for r in rows if r.get("usable") is True]
    return usable_heap_rows(rows)


def read_heap_points(path):
    """Steady heap points of one DEM heap table (``heap.csv``), one per (box length, rate). dict of arrays

    Only usable rows count: those with ``usable`` true, or, in tables from before that column, the
    rows :func:`granflow.report.usable_heap_rows` keeps. Angles and thicknesses follow the project's
    convention (:func:`granflow.report.heap_measurements`, the points of Fig. 3): theta is the
    interface angle (``theta_heap``; ``theta_interface`` in older tables), R the vertical thickness
    (``R_vertical``, or R converted with the surface angle); errors combine the time-block spread with
    the spread over seeds.

    Parameters
    ----------
    path : path
        A heap campaign's table.

    Returns
    -------
    dict
        ``length`` [d], ``width`` [d], ``rate`` [grains/s], ``flux`` (:func:`flux_per_width`,
        [d sqrt(g d)]), ``theta``, ``theta_err`` [deg], ``R``, ``R_err`` [d], ``seeds`` (usable runs
        per point), sorted by length then rate; every array empty when no row is usable.

    Raises
    ------
    ValueError
        The file cannot be read as a heap table (named with the line).
    """
    from granflow.dem.campaign import read_table
    from granflow.report import heap_measurements

    rows = read_table(path)
    missing = [c for c in ("length", "width", "rate", "steady", "intermittent", "theta_heap", "R")
               if rows and c not in rows[0]]
    if missing:
        raise ValueError(f"{path}: not a heap table (no column {', '.join(missing)})")
    groups = {}
    for row in _usable_rows(rows):
        groups.setdefault((float(row["length"]), float(row["rate"])), []).append(row)
    names = ("length", "width", "rate", "flux", "theta", "theta_err", "R", "R_err", "seeds")
    out = {name: [] for name in names}
    for (length, rate), group in sorted(groups.items()):
        point = heap_measurements(group)
        if point is None:
            continue
        width = float(group[0]["width"])
        for name, value in (("length", length), ("width", width), ("rate", rate),
                            ("flux", flux_per_width(rate, width)), ("theta", point.theta[0]),
                            ("theta_err", point.theta_err[0]), ("R", point.R[0]), ("R_err", point.R_err[0]),
                            ("seeds", len(group))):
            out[name].append(value)
    return {name: np.asarray(values, dtype=float) for name, values in out.items()}


def hysteresis_points(data_dir):
    """DEM heap points approached from above and from below, with where each set came from. dict

    Reads, per side, the first of :data:`HYSTERESIS_CAMPAIGNS` present with a usable row. Without any
    "above" campaign, the opened-box heaps of ``dem/heap-rates`` stand in as the from-above points
    (their source says so). Returns ``{"above": points or None, "below":
    points or None, "above_source": str or None, "below_source": str or None}``, points as
    :func:`read_heap_points` gives them (None where absent or without a usable row).
    """
    data_dir = pathlib.Path(data_dir)
    out = {}
    for side, campaign in HYSTERESIS_CAMPAIGNS.items():
        sources = [*campaign] if side == "below" else [*campaign, OPENED_BOX_CAMPAIGN]
        out[side] = out[f"{side}_source"] = None
        for source in sources:
            table = data_dir / source / "heap.csv"
            if not table.exists():
                continue
            points = read_heap_points(table)
            if points["theta"].size:
                out[side], out[f"{side}_source"] = points, source
                break
    return out
