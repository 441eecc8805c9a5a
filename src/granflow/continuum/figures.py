"""Figures and side-by-side predictions of the continuum model: space-time diagrams, profiles, heap
hysteresis against the DEM, and a released mass under two angles and under one.
"""

from __future__ import annotations

import dataclasses
import io
import math
import pathlib

import numpy as np
from matplotlib.figure import Figure

from granflow.angles import critical_angles, large_thickness_limits
from granflow.continuum import dem as dem_module
from granflow.continuum.closures import Closure, steady_thickness
from granflow.continuum.scenarios import fed_heap, front_position, released_mass, rolling_mass
from granflow.parameters import DEFAULT_PARAMETERS


def _axes(ax):
    if ax is None:
        ax = Figure(figsize=(6, 4)).add_subplot()
    return ax


def plot_spacetime(result, field="R", *, ax=None):
    """Colour map of R(x, t) or h(x, t) - h(x, 0). Returns the Axes."""
    ax = _axes(ax)
    if field not in ("R", "h"):
        raise ValueError(f"field = {field!r} must be 'R' or 'h'")
    data = result.R if field == "R" else result.h - result.h[0]
    mesh = ax.pcolormesh(result.x, result.times, data, shading="auto", cmap="viridis")
    ax.figure.colorbar(mesh, ax=ax, label="R [d]" if field == "R" else "h - h(t=0) [d]")
    ax.set_xlabel("x [d]")
    ax.set_ylabel(r"t [$\sqrt{d/g}$]")
    return ax


def plot_profiles(result, *, ax=None, count=6, field="h"):
    """Profiles at a few saved times: h (solid) and h + R (dashed), or R alone. Returns the Axes."""
    ax = _axes(ax)
    if field not in ("R", "h"):
        raise ValueError(f"field = {field!r} must be 'R' or 'h'")
    picks = np.unique(np.linspace(0, len(result.times) - 1, count).round().astype(int))
    for k in picks:
        label = f"t = {result.times[k]:.0f}"
        if field == "R":
            ax.plot(result.x, result.R[k], lw=1, label=label)
            continue
        line, = ax.plot(result.x, result.h[k], lw=1, label=label)
        ax.plot(result.x, result.h[k] + result.R[k], lw=0.8, ls="--", color=line.get_color())
    ax.set_xlabel("x [d]")
    ax.set_ylabel("R [d]" if field == "R" else "h (solid), h + R (dashed) [d]")
    ax.legend(fontsize=7)
    return ax


def fields_figure(result, title=""):
    """Space-time diagrams of R and of h - h(t=0) (top) and profiles of h and R (bottom). Figure"""
    fig = Figure(figsize=(11, 7.5), layout="constrained")
    (a1, a2), (a3, a4) = fig.subplots(2, 2)
    plot_spacetime(result, "R", ax=a1)
    plot_spacetime(result, "h", ax=a2)
    plot_profiles(result, ax=a3, field="h")
    plot_profiles(result, ax=a4, field="R")
    a1.set_title("rolling layer R(x, t)", fontsize="small")
    a2.set_title("bed change h(x, t) - h(x, 0)", fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def single_angle_closure(theta_star, closure=Closure()):
    """The BCRE/BRdG counterpart of a closure: one neutral angle, linear rates at v_ero both ways."""
    return closure.replace(angles="single", theta_star=float(theta_star), deposition="linear",
                           deposition_rate=closure.erosion_rate)


#: Steadiness of a fed heap's bed angle (:func:`steady_heap_angle`): continued by this fraction of
#: its run, the angle stays within STEADY_ANGLE_TOL [deg] and the outflow rate within STEADY_FLUX_TOL
#: (relative) of the feed. 0.01 deg is 1/50 of the DEM heap angles' error (about 0.5 deg) and 1/10
#: of the smallest step between the model's angles at neighbouring DEM fluxes (0.09 deg, from below).
STEADY_FRACTION = 0.2
STEADY_ANGLE_TOL = 0.01
STEADY_FLUX_TOL = 1e-3
#: Saved times of each continuation (its angle and outflow are checked at every one).
STEADY_CHECKS = 5


def steady_heap_angle(flux, closure=Closure(), *, start_angle, length=60.0, dx=0.5, t_end=1500.0, t_max=12000.0,
                      window=None, fraction=STEADY_FRACTION, angle_tol=STEADY_ANGLE_TOL, flux_tol=STEADY_FLUX_TOL):
    """The steady bed angle of a fed heap, or NaN with ``steady=False`` where it does not settle by t_max.

    The heap (:func:`~granflow.continuum.scenarios.fed_heap`, edge bottom) runs to T = t_end; its bed
    angle at T is a straight-line fit of h over ``window``. The run is then continued from its state
    at T to (1 + fraction) T, saving STEADY_CHECKS times. The angle is steady when at every one of
    them the bed angle lies within ``angle_tol`` of the angle at T and the outflow rate since the
    previous one within ``flux_tol`` of the feed (the outflow test catches a heap whose window has
    not been reached yet: frozen there, but still filling). Otherwise the run goes on to 2 T and is
    checked again, while T <= t_max / 2.

    Parameters
    ----------
    flux : float
        Feed Q >= 0. [d sqrt(g d)]
    closure : Closure
    start_angle : float
        Initial straight bed; above the steady angle the heap is approached from above. [deg]
    length, dx : float
        Heap length and cell width. [d]
    t_end, t_max : float
        First and latest time at which the angle is taken, t_end <= t_max. [sqrt(d/g)]
    window : (float, float), optional
        Horizontal range of the fit; default the middle half of the heap. [d]
    fraction, angle_tol, flux_tol : float
        Length of the continuation relative to T [-], the angle's tolerance [deg], the outflow's
        relative tolerance [-].

    Returns
    -------
    dict
        ``angle`` (at T where steady, else NaN) [deg], ``steady`` (bool), ``t_end`` (T: where the
        angle was taken, or the last T checked) [sqrt(d/g)], ``drift`` (largest change of the angle
        over the last continuation) [deg], ``flux_error`` (largest relative error of the outflow
        rate there) [-] and ``last_angle`` (the angle at the last T, steady or not: a diagnostic,
        not a result) [deg].
    """
    from granflow.continuum.solver import simulate

    for name, value in (("t_end", t_end), ("t_max", t_max), ("fraction", fraction), ("angle_tol", angle_tol),
                        ("flux_tol", flux_tol)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r} must be a finite number > 0")
    if t_end > t_max:
        raise ValueError(f"t_end = {t_end:g} must not exceed t_max = {t_max:g}")
    window = (0.25 * length, 0.75 * length) if window is None else tuple(window)
    res = fed_heap(flux, length=length, closure=closure, start_angle=start_angle, t_end=t_end, dx=dx, saves=2)
    t, h, r = float(t_end), res.h[-1], res.R[-1]
    while True:
        angle = res.slope_angle(window, surface=False)
        leg = simulate(h, r, res.dx, fraction * t, closure, inflow=flux, bottom="edge", floor=0.0,
                       saves=STEADY_CHECKS + 1)
        angles = np.array([leg.slope_angle(window, k, surface=False) for k in range(1, len(leg.times))])
        rates = np.diff(leg.outflow) / np.diff(leg.times)
        drift = float(np.max(np.abs(angles - angle)))
        flux_error = float(np.max(np.abs(rates - flux)) / flux) if flux > 0 else float(np.max(np.abs(rates)))
        steady = drift <= angle_tol and flux_error <= flux_tol
        if steady or 2.0 * t > t_max:
            return {"angle": angle if steady else math.nan, "steady": bool(steady), "t_end": t, "drift": drift,
                    "flux_error": flux_error, "last_angle": angle}
        # not steady yet: go on from the continuation's end to 2 T
        res = simulate(leg.h[-1], leg.R[-1], res.dx, (1.0 - fraction) * t, closure, inflow=flux, bottom="edge",
                       floor=0.0, saves=2)
        t, h, r = 2.0 * t, res.h[-1], res.R[-1]


def heap_hysteresis(fluxes, closure=Closure(), *, theta_star=None, length=60.0, t_end=1500.0, t_max=12000.0, dx=0.5,
                    steep=34.0, shallow=16.0, angle_tol=STEADY_ANGLE_TOL, flux_tol=STEADY_FLUX_TOL):
    """Steady heap angles approached from above and from below, two angles and one. dict of arrays [deg]

    Each angle is :func:`steady_heap_angle` (a straight-line fit of h over the middle half of the
    heap, taken at t_end, or later up to t_max if it has not settled by then): NaN where the heap
    has not settled by t_max.

    Returns
    -------
    dict
        ``flux``, ``theta_star``, ``R`` (R_Q), ``theta_sed`` and ``theta_ero`` at R_Q; per closure
        ("two", "single") and side ("above", "below"), ``<closure>_<side>`` the steady angles (NaN
        where not steady) and ``<closure>_<side>_steady``, ``_t_end``, ``_drift``, ``_flux_error``,
        ``_last_angle`` as in :func:`steady_heap_angle`; ``steadiness``: the criterion's settings.
    """
    if theta_star is None:
        theta_star = 0.5 * sum(large_thickness_limits(closure.params))
    single = single_angle_closure(theta_star, closure)
    out = {"flux": np.asarray(fluxes, dtype=float), "theta_star": theta_star}
    for name, c in (("two", closure), ("single", single)):
        for side, start in (("above", steep), ("below", shallow)):
            runs = [steady_heap_angle(q, c, start_angle=start, length=length, dx=dx, t_end=t_end, t_max=t_max,
                                      angle_tol=angle_tol, flux_tol=flux_tol) for q in out["flux"]]
            out[f"{name}_{side}"] = np.array([run["angle"] for run in runs], dtype=float)
            for key in ("steady", "t_end", "drift", "flux_error", "last_angle"):
                out[f"{name}_{side}_{key}"] = np.array([run[key] for run in runs],
                                                        dtype=bool if key == "steady" else float)
    r_q = steady_thickness(out["flux"], closure.velocity, closure.exponent)
    out["R"] = r_q
    out["theta_sed"], out["theta_ero"] = (np.asarray(a) for a in critical_angles(r_q, closure.params))
    out["steadiness"] = {"t_end": float(t_end), "t_max": float(t_max), "continued_by": STEADY_FRACTION,
                         "angle_tol_deg": float(angle_tol), "flux_tol": float(flux_tol), "checks": STEADY_CHECKS}
    return out


#: The hysteresis curves, by key: (closure, side).
HYSTERESIS_CURVES = (("two", "above"), ("two", "below"), ("single", "above"), ("single", "below"))


def unsteady_points(hyst):
    """(closure, side, index) of every point of :func:`heap_hysteresis` that did not settle. list"""
    out = []
    for name, side in HYSTERESIS_CURVES:
        flags = hyst.get(f"{name}_{side}_steady")
        if flags is not None:
            out += [(name, side, int(i)) for i in np.nonzero(~np.asarray(flags, dtype=bool))[0]]
    return out


def _first_time_below(times, values, level):
    """First saved time at which values < level (NaN if never). [sqrt(d/g)]"""
    below = np.nonzero(np.asarray(values) < level)[0]
    return float(times[below[0]]) if below.size else math.nan


def release_comparison(closure=Closure(), *, slope=None, t_end=1500.0, **kwargs):
    """A released mass at a slope inside the band, two angles against single angles at both ends. dict

    Per case: the result, the rolling mass and front position over time, ``final_over_initial``
    (rolling mass plus outflow at t_end over the released mass: > 1 grew, ~0 died), ``half_life`` and
    ``stop_time`` (first saved time with less than 1/2 and 1/100 of the released mass rolling, NaN if
    never) [sqrt(d/g)], ``run_out`` (farthest front position minus the initial one) [d] and
    ``outflow`` (mass that left the slope) [d^2].
    """
    sed_inf, ero_inf = large_thickness_limits(closure.params)
    slope = 0.5 * (sed_inf + ero_inf) if slope is None else slope
    cases = {"two angles": closure,
             f"one angle, theta* = theta_sed(inf) = {sed_inf:.2f}": single_angle_closure(sed_inf, closure),
             f"one angle, theta* = theta_ero(inf) = {ero_inf:.2f}": single_angle_closure(ero_inf, closure)}
    out = {"slope": slope, "cases": {}}
    for name, c in cases.items():
        res = released_mass(closure=c, slope=slope, t_end=t_end, **kwargs)
        mass = rolling_mass(res)
        front = front_position(res)
        out["cases"][name] = {"result": res, "rolling_mass": mass, "front": front,
                              "final_over_initial": float((mass[-1] + res.outflow[-1]) / mass[0]),
                              "half_life": _first_time_below(res.times, mass, 0.5 * mass[0]),
                              "stop_time": _first_time_below(res.times, mass, 0.01 * mass[0]),
                              "run_out": float(np.nanmax(front) - front[0]), "outflow": float(res.outflow[-1])}
    return out


#: Markers and labels of the DEM hysteresis points, by side.
_DEM_STYLE = {"above": ("v", "C3"), "below": ("^", "C0")}


def _dem_label(side, source):
    if source == dem_module.OPENED_BOX_CAMPAIGN:
        return f"DEM {source.split('/')[-1]}: opened box (from above)"
    return f"DEM from {side} ({source.split('/')[-1]})"


def _mark_steadiness(ax, hyst):
    """Crosses at the last angle of every point that did not settle (no curve passes there), and a legend
    note saying how many points are steady, by which criterion. Nothing without the steadiness keys."""
    if "steadiness" not in hyst:
        return
    bad = unsteady_points(hyst)
    if bad:
        colours = {("two", "above"): "C3", ("two", "below"): "C0"}
        for k, (name, side, i) in enumerate(bad):
            ax.plot(hyst["R"][i], hyst[f"{name}_{side}_last_angle"][i], "x", ms=8, mew=1.5,
                    color=colours.get((name, side), "k"),
                    label=(f"not steady by t = {hyst['steadiness']['t_max']:g} (its last angle, no result)"
                           if k == 0 else None))
    rule = hyst["steadiness"]
    total = sum(np.size(hyst[f"{name}_{side}"]) for name, side in HYSTERESIS_CURVES)
    # a legend entry without a mark: the legend finds room for it
    ax.plot([], [], " ", label=f"steady: {total - len(bad)} of {total} points (angle within {rule['angle_tol_deg']:g}°,\n"
            f"outflow within {rule['flux_tol']:.0e} of Q over a further {rule['continued_by']:.0%};\n"
            f"taken at t = {rule['t_end']:g}, or later up to {rule['t_max']:g})")


def plot_hysteresis(hyst, dem_points=None, *, ax=None):
    """Steady heap angle against R: the continuum from above and from below with two angles and with one,
    and the DEM points from each side. Axes

    Parameters
    ----------
    hyst : dict
        From :func:`heap_hysteresis`: points that did not settle are no part of the curves (NaN);
        a cross marks their last angle, and a note gives how many points are steady.
    dem_points : dict, optional
        From :func:`granflow.continuum.dem.hysteresis_points`: the DEM points (open markers, at their
        measured vertical R) beside the model's (at R_Q).
    """
    ax = _axes(ax)
    r = hyst["R"]
    ax.fill_between(r, hyst["theta_sed"], hyst["theta_ero"], color="0.9", label=r"band $\theta_{sed}$–$\theta_{ero}$")
    ax.plot(r, hyst["two_above"], "v-", color="C3", label="two angles, from above")
    ax.plot(r, hyst["two_below"], "^-", color="C0", label="two angles, from below")
    ax.plot(r, hyst["single_above"], "kv--", mfc="none", label=rf"one angle $\theta^*$ = {hyst['theta_star']:.2f}, from above")
    ax.plot(r, hyst["single_below"], "k^:", mfc="none", label="one angle, from below")
    _mark_steadiness(ax, hyst)
    for side in ("above", "below"):
        points = (dem_points or {}).get(side)
        if points is None:
            continue
        marker, colour = _DEM_STYLE[side]
        ax.errorbar(points["R"], points["theta"], xerr=points["R_err"], yerr=points["theta_err"], fmt=marker, ms=7,
                    mfc="white", color=colour, capsize=2, label=_dem_label(side, dem_points[f"{side}_source"]))
    ax.set_xlabel(r"steady rolling thickness $R$ (vertical) [d]")
    ax.set_ylabel(r"steady heap angle [deg]")
    ax.legend(fontsize=6.5)
    return ax


@dataclasses.dataclass(frozen=True)
class ContinuumResults:
    """What the continuum-vs-DEM figure draws, computed once (:func:`continuum_results`).

    Attributes
    ----------
    closure : Closure
        The two-angle closure of the curves (its single-angle counterpart: :func:`single_angle_closure`).
    hysteresis : dict
        :func:`heap_hysteresis` at the DEM fluxes.
    dem_points : dict
        :func:`granflow.continuum.dem.hysteresis_points` (None entries where absent).
    transients : list of dict
        Per opened-box DEM run at L = 45 d: ``key``, ``rate`` [grains/s], ``times`` [s], ``dem`` and
        ``model`` grain counts in the box.
    """

    closure: Closure
    hysteresis: dict
    dem_points: dict
    transients: list


def continuum_results(params=DEFAULT_PARAMETERS, data_dir=None, *, closure=None):
    """Compute the continuum-vs-DEM comparison: hysteresis at the DEM fluxes, DEM points, transients.

    Parameters
    ----------
    params : ModelParameters
        The model behind the two angles.
    data_dir : path, optional
        Folder holding ``dem/``; without it (or without heap campaigns there) the curves are drawn at
        Q = 0.5, 1, 2, 4 d sqrt(g d) and no DEM point.
    closure : Closure, optional
        Default: ``Closure(params=params)`` (the fitted defaults).

    Returns
    -------
    ContinuumResults
    """
    closure = Closure(params=params) if closure is None else closure.replace(params=params)
    runs, dem_points = [], {"above": None, "below": None, "above_source": None, "below_source": None}
    if data_dir is not None:
        try:
            runs = dem_module.load_heap_runs(data_dir)
        except ValueError:
            runs = []
        dem_points = dem_module.hysteresis_points(data_dir)
    rate_runs = [r for r in runs if r["length"] == 45.0]
    fluxes = {round(dem_module.flux_per_width(r["rate"], r["width"]), 12) for r in rate_runs}
    for side in ("above", "below"):
        if dem_points[side] is not None:
            fluxes.update(round(float(q), 12) for q in dem_points[side]["flux"])
    hyst = heap_hysteresis(sorted(fluxes) or [0.5, 1.0, 2.0, 4.0], closure)
    transients = []
    for run in rate_runs:
        grains, _ = dem_module.model_series(run, closure)
        transients.append({"key": run["key"], "rate": float(run["rate"]), "times": np.asarray(run["times"], float),
                           "dem": np.asarray(run["grains"], float), "model": grains})
    return ContinuumResults(closure=closure, hysteresis=hyst, dem_points=dem_points, transients=transients)


def draw_continuum_figure(results):
    """The continuum-vs-DEM figure from :func:`continuum_results` alone: heap hysteresis (left), the
    opened box's transient (right). Figure"""
    fig = Figure(figsize=(11, 4.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    plot_hysteresis(results.hysteresis, results.dem_points, ax=ax1)
    ax1.set_title("fed heap: steady angle approached from above and from below", fontsize="small")
    if results.transients:
        for i, run in enumerate(results.transients):
            ax2.plot(run["times"], run["dem"], "o", ms=2, color=f"C{i}", label=f"DEM Q = {run['rate']:.0f}/s")
            ax2.plot(run["times"], run["model"], "-", color=f"C{i}")
        ax2.set_xlabel("t after opening [s]")
        ax2.set_ylabel("grains in the box")
        ax2.set_title(f"opened box: DEM (points), continuum v_ero = {results.closure.erosion_rate:g} (lines)",
                      fontsize="small")
        ax2.legend(fontsize=7)
    else:
        ax2.set_axis_off()
    return fig


def make_continuum_figure(out_dir, params=DEFAULT_PARAMETERS, data_dir=None):
    """Compute and write the continuum-vs-DEM figure, ``continuum_heap.png``, into out_dir. list of paths

    :func:`continuum_results` then :func:`draw_continuum_figure`; ``granflow reproduce`` does the
    same in its two steps.
    """
    from granflow.continuum.io import write_bytes

    fig = draw_continuum_figure(continuum_results(params, data_dir))
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    return [write_bytes(buffer.getvalue(), pathlib.Path(out_dir) / "continuum_heap.png")]


__all__ = ["ContinuumResults", "HYSTERESIS_CURVES", "STEADY_ANGLE_TOL", "STEADY_FLUX_TOL", "STEADY_FRACTION",
           "continuum_results", "draw_continuum_figure", "fields_figure", "heap_hysteresis", "make_continuum_figure",
           "plot_hysteresis", "plot_profiles", "plot_spacetime", "release_comparison", "single_angle_closure",
           "steady_heap_angle", "unsteady_points"]
