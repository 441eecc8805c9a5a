"""Figures and side-by-side predictions of the continuum model: space-time diagrams, profiles, heap
hysteresis against the DEM, and a released mass under two angles and under one.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
from matplotlib.figure import Figure

from granflow.angles import critical_angles, large_thickness_limits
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


def heap_hysteresis(fluxes, closure=Closure(), *, theta_star=None, length=60.0, t_end=1500.0, dx=0.5,
                    steep=34.0, shallow=16.0):
    """Steady heap angles approached from above and from below, two angles and one. dict of arrays [deg]

    The bed angle is a straight-line fit of h over the middle half of the heap at t_end.
    """
    if theta_star is None:
        theta_star = 0.5 * sum(large_thickness_limits(closure.params))
    single = single_angle_closure(theta_star, closure)
    window = (0.25 * length, 0.75 * length)
    out = {"flux": np.asarray(fluxes, dtype=float), "theta_star": theta_star}
    for name, c in (("two", closure), ("single", single)):
        for side, start in (("above", steep), ("below", shallow)):
            out[f"{name}_{side}"] = np.array([
                fed_heap(q, length=length, closure=c, start_angle=start, t_end=t_end, dx=dx, saves=2)
                .slope_angle(window, surface=False) for q in fluxes])
    r_q = steady_thickness(out["flux"], closure.velocity, closure.exponent)
    out["R"] = r_q
    out["theta_sed"], out["theta_ero"] = (np.asarray(a) for a in critical_angles(r_q, closure.params))
    return out


def release_comparison(closure=Closure(), *, slope=None, t_end=1500.0, **kwargs):
    """A released mass at a slope inside the band, two angles against single angles at both ends. dict"""
    sed_inf, ero_inf = large_thickness_limits(closure.params)
    slope = 0.5 * (sed_inf + ero_inf) if slope is None else slope
    cases = {"two angles": closure,
             f"one angle, theta* = theta_sed(inf) = {sed_inf:.2f}": single_angle_closure(sed_inf, closure),
             f"one angle, theta* = theta_ero(inf) = {ero_inf:.2f}": single_angle_closure(ero_inf, closure)}
    out = {"slope": slope, "cases": {}}
    for name, c in cases.items():
        res = released_mass(closure=c, slope=slope, t_end=t_end, **kwargs)
        mass = rolling_mass(res)
        out["cases"][name] = {"result": res, "rolling_mass": mass, "front": front_position(res),
                              "final_over_initial": float((mass[-1] + res.outflow[-1]) / mass[0])}
    return out


def plot_hysteresis(hyst, dem_points=None, *, ax=None):
    """Steady heap angle against R_Q: from above and below, two angles and one, DEM points. Axes"""
    ax = _axes(ax)
    r = hyst["R"]
    ax.fill_between(r, hyst["theta_sed"], hyst["theta_ero"], color="0.9", label=r"band $\theta_{sed}$–$\theta_{ero}$")
    ax.plot(r, hyst["two_above"], "v-", color="C3", label="two angles, from above")
    ax.plot(r, hyst["two_below"], "^-", color="C0", label="two angles, from below")
    ax.plot(r, hyst["single_above"], "k--", label=rf"one angle $\theta^*$ (either side)")
    if dem_points is not None:
        ax.errorbar(dem_points["R"], dem_points["theta"], yerr=dem_points["theta_err"], fmt="s", color="C2",
                    label="DEM heap (opened box, from above)")
    ax.set_xlabel(r"steady rolling thickness $R_Q$ [d]")
    ax.set_ylabel(r"steady heap angle [deg]")
    ax.legend(fontsize=7)
    return ax


def make_continuum_figure(out_dir, params=DEFAULT_PARAMETERS, data_dir=None):
    """The continuum-vs-DEM figure for ``granflow reproduce``: heap hysteresis and the heap transient.

    Writes ``continuum_heap.png``. DEM points come from ``data_dir`` when it holds the heap
    campaigns (skipped otherwise). Returns the list of written paths.
    """
    from granflow.continuum import dem

    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    closure = Closure(params=params)
    runs = []
    if data_dir is not None:
        try:
            runs = dem.load_heap_runs(data_dir)
        except ValueError:
            runs = []
    rate_runs = [r for r in runs if r["length"] == 45.0]
    fluxes = [dem.flux_per_width(r["rate"], r["width"]) for r in rate_runs] or [0.5, 1.0, 2.0, 4.0]
    hyst = heap_hysteresis(sorted(fluxes), closure)
    fig = Figure(figsize=(10, 4))
    ax1, ax2 = fig.subplots(1, 2)
    points = None
    if rate_runs:
        points = {"R": [r["R"] for r in rate_runs], "theta": [r["theta_heap"] for r in rate_runs],
                  "theta_err": [r["theta_heap_std"] for r in rate_runs]}
    plot_hysteresis(hyst, points, ax=ax1)
    ax1.set_title("fed heap: steady angle, approached from above and below")
    if rate_runs:
        for i, run in enumerate(rate_runs):
            grains, _ = dem.model_series(run, closure)
            t = np.asarray(run["times"])
            ax2.plot(t, run["grains"], "o", ms=2, color=f"C{i}", label=f"DEM Q = {run['rate']:.0f}/s")
            ax2.plot(t, grains, "-", color=f"C{i}")
        ax2.set_xlabel("t after opening [s]")
        ax2.set_ylabel("grains in the box")
        ax2.set_title(f"transient: DEM (points), continuum v_ero = {closure.erosion_rate:g} (lines)")
        ax2.legend(fontsize=7)
    else:
        ax2.set_axis_off()
    fig.tight_layout()
    path = out_dir / "continuum_heap.png"
    fig.savefig(path, dpi=120)
    return [path]


__all__ = ["heap_hysteresis", "make_continuum_figure", "plot_hysteresis", "plot_profiles", "plot_spacetime",
           "release_comparison", "single_angle_closure"]
