"""Figures of the model. Each function draws on an Axes (a new one if ax is None) and returns it.

Nothing here computes physics of its own; it calls the model modules. Nothing calls plt.show().
"""

from __future__ import annotations

import math

import numpy as np

from granflow.angles import critical_angles, theta_ero, theta_sed
from granflow.constants import PHI_SOL_BAND
from granflow.cooperativity import ANSATZ_FORMS, n_flu
from granflow.energy import barrier_energy, kinetic_gain, potential_energy
from granflow.parameters import DEFAULT_PARAMETERS

SED_COLOUR = "#7b3294"  # purple, as the paper's theta_sed band
ERO_COLOUR = "#e66101"  # orange, as the paper's theta_ero band
FIT_SED_COLOUR = "#40004b"  # dark purple: a fitted theta_sed curve
FIT_ERO_COLOUR = "#7f3b08"  # dark orange: a fitted theta_ero curve
#: Legend entry of the vertical guide at R = 1 (the paper's Fig. 3 and Fig. S1 draw it: one grain diameter).
R_ONE_LABEL = r"$\mathcal{R}=1$ (one grain diameter)"
REGIME_SHADES = {"sedimentation": "#c2a5cf", "stationary": "#f7f7f7", "erosion": "#fdb863"}


def _axes(ax):
    if ax is None:
        from matplotlib.figure import Figure

        ax = Figure(figsize=(6.0, 4.5), layout="constrained").add_subplot()
    return ax


def angle_bands(thickness, params=DEFAULT_PARAMETERS, band=PHI_SOL_BAND, samples=5):
    """Lower and upper envelopes of theta_sed and theta_ero as phi_sol spans `band`. [deg]

    Returns a dict with keys "sed" and "ero", each a (low, high) pair of arrays over `thickness`.
    """
    sed, ero = [], []
    for phi in np.linspace(band[0], band[1], samples):
        s, e = critical_angles(thickness, params.replace(phi_sol=float(phi)))
        sed.append(s)
        ero.append(e)
    sed, ero = np.array(sed), np.array(ero)
    return {"sed": (np.min(sed, 0), np.max(sed, 0)), "ero": (np.min(ero, 0), np.max(ero, 0))}


def plot_phase_diagram(
    params=DEFAULT_PARAMETERS, *, band=PHI_SOL_BAND, r_max=30.0, theta_range=(15.0, 45.0), ax=None
):
    """The theta-R phase diagram (Fig. 3): theta_sed and theta_ero bands over phi_sol, regimes shaded.

    Parameters
    ----------
    params : ModelParameters
        Everything but phi_sol, which spans `band`. [-]
    band : (float, float)
        Range of phi_sol drawn as a band. [deg]
    r_max : float
        Largest thickness shown. [grain diameters]
    theta_range : (float, float)
        Vertical extent. [deg]
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
        Measured points can be added later with ``ax.errorbar`` (theta against R).
    """
    ax = _axes(ax)
    r = np.linspace(0.0, r_max, 600)[1:]
    env = angle_bands(r, params, band)
    top = theta_range[1]
    sed_lo, sed_hi = (np.nan_to_num(x, nan=top) for x in env["sed"])
    ero_lo, ero_hi = env["ero"]
    ero_lo = np.fmin(np.nan_to_num(ero_lo, nan=top), top)
    ero_hi = np.fmin(np.nan_to_num(ero_hi, nan=top), top)
    bottom = theta_range[0]
    ax.fill_between(r, bottom, sed_lo, color=REGIME_SHADES["sedimentation"], alpha=0.35, lw=0)
    ax.fill_between(r, np.fmin(sed_hi, ero_lo), ero_lo, color=REGIME_SHADES["stationary"], lw=0)
    ax.fill_between(r, ero_hi, top, color=REGIME_SHADES["erosion"], alpha=0.35, lw=0)
    ax.fill_between(r, sed_lo, sed_hi, color=SED_COLOUR, alpha=0.45, lw=0,
                    label=rf"$\theta_{{sed}}$, $\varphi_{{sol}}\in[{band[0]:g}^\circ,{band[1]:g}^\circ]$")
    ax.fill_between(r, ero_lo, ero_hi, color=ERO_COLOUR, alpha=0.45, lw=0,
                    label=rf"$\theta_{{ero}}$, $\varphi_{{sol}}\in[{band[0]:g}^\circ,{band[1]:g}^\circ]$")
    ax.axhline(params.friction_angle, color="k", ls="--", lw=0.8, label=r"$\arctan\mu_{eff}$")
    ax.axvline(1.0, color="k", ls=":", lw=0.8, label=R_ONE_LABEL)
    x_text = 0.62 * r_max
    ax.text(x_text, 0.5 * (bottom + params.friction_angle), "sedimentation", ha="center", va="center")
    mid = 0.5 * (env["sed"][1][-1] + env["ero"][0][-1])
    ax.text(x_text, mid, "stationary flow", ha="center", va="center")
    ax.text(x_text, 0.5 * (env["ero"][1][-1] + top), "erosion", ha="center", va="center")
    ax.set_xlim(0.0, r_max)
    ax.set_ylim(*theta_range)
    ax.set_xlabel(r"fluid-layer thickness $\mathcal{R}$ [d]")
    ax.set_ylabel(r"interface angle $\theta$ [deg]")
    ax.legend(loc="upper right", fontsize="small")
    return ax


def plot_potential_profile(theta=25.0, thickness=1.0, params=DEFAULT_PARAMETERS, *, ax=None):
    """E_pot over one cycle with the barrier Delta E_B and the gain Delta E_K marked (Fig. 1, inset).

    Parameters
    ----------
    theta : float
        Interface tilt; pick one inside the barrier's domain to see both features. [deg]
    thickness : float
        Fluid-layer thickness R. [grain diameters]
    params : ModelParameters
    ax : matplotlib Axes, optional
    """
    ax = _axes(ax)
    kw = {"mu_eff": params.mu_eff, "phi_sol": params.phi_sol}
    phi = np.linspace(-params.phi_sol, params.phi_sol, 400)
    ax.plot(phi, potential_energy(phi, theta, thickness, **kw), color="k")
    barrier = barrier_energy(theta, thickness, **kw)
    gain = kinetic_gain(theta, thickness, **kw)
    peak = float(np.clip(params.friction_angle - theta, -params.phi_sol, params.phi_sol))
    arrow = {"arrowstyle": "<->", "color": SED_COLOUR}
    ax.annotate("", xy=(peak, barrier), xytext=(peak, 0.0), arrowprops=arrow)
    ax.text(peak, 0.5 * barrier, r" $\Delta E_B$", color=SED_COLOUR, va="center")
    end = params.phi_sol
    ax.annotate("", xy=(end, -gain), xytext=(end, 0.0), arrowprops={**arrow, "color": ERO_COLOUR})
    ax.text(end, -0.5 * gain, r"$\Delta E_K$ ", color=ERO_COLOUR, va="center", ha="right")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel(r"angular position $\varphi$ [deg]")
    ax.set_ylabel(r"$E_{pot}$ [$m g d$]")
    ax.set_title(rf"$\theta={theta:g}^\circ$, $\mathcal{{R}}={thickness:g}$", fontsize="medium")
    return ax


def plot_ansatz_forms(params=DEFAULT_PARAMETERS, *, r_max=30.0, forms=None, ax_nflu=None, ax_angles=None):
    """N_flu(R) for several ansatz forms and the angles each gives (Fig. S1).

    Parameters
    ----------
    params : ModelParameters
        The ansatz of `params` is replaced by each of `forms` in turn.
    forms : dict, optional
        Name to N_flu callable ``f(R, xi, D)``; defaults to the built-in forms.
    ax_nflu, ax_angles : matplotlib Axes, optional

    Returns
    -------
    (Axes, Axes)
    """
    forms = ANSATZ_FORMS if forms is None else forms
    ax_nflu, ax_angles = _axes(ax_nflu), _axes(ax_angles)
    r = np.linspace(0.0, r_max, 600)[1:]
    for i, (name, form) in enumerate(forms.items()):
        p = params.replace(ansatz=form)
        colour = f"C{i}"
        ax_nflu.plot(r, n_flu(r, p), color=colour, label=name)
        ax_angles.plot(r, theta_sed(r, p), color=colour, label=rf"{name}: $\theta_{{sed}}$")
        ax_angles.plot(r, theta_ero(r, p), color=colour, ls="--", label=rf"{name}: $\theta_{{ero}}$")
    ax_nflu.axhline(params.xi, color="0.5", lw=0.6)
    ax_nflu.set_xlabel(r"$\mathcal{R}$ [d]")
    ax_nflu.set_ylabel(r"$\mathcal{N}_{flu}$ [grains]")
    ax_nflu.legend(fontsize="small")
    for ax in (ax_nflu, ax_angles):
        ax.axvline(1.0, color="k", ls=":", lw=0.8, label=R_ONE_LABEL if ax is ax_angles else None)
        ax.set_xlim(0.0, r_max)
    ax_angles.axhline(params.friction_angle, color="k", ls="--", lw=0.8)
    ax_angles.set_ylim(math.floor(params.friction_angle) - 1.0, 45.0)
    ax_angles.set_xlabel(r"$\mathcal{R}$ [d]")
    ax_angles.set_ylabel(r"$\theta$ [deg]")
    ax_angles.legend(fontsize="x-small", ncol=2)
    return ax_nflu, ax_angles


#: Marker of each final state of a layer history.
STATE_MARKERS = {"stopped": "X", "stationary": "o", "eroding": ">"}


def plot_layer_histories(histories, *, ax=None, colour="k"):
    """Draw layer histories on a phase diagram: a staircase at fixed theta from R0 to where each ends.

    Each history ends in the marker of its final state (:data:`STATE_MARKERS`), drawn over the arrow and
    not clipped by the axes (a stopped layer ends at R = 0, on the left spine); the legend gets one entry
    per state that occurs.

    Parameters
    ----------
    histories : iterable of LayerHistory
    ax : matplotlib Axes, optional
        Typically the one returned by :func:`plot_phase_diagram`.

    Returns
    -------
    matplotlib Axes
        The end markers are the Line2D artists with gid ``"layer end: <state>"``.
    """
    from matplotlib.lines import Line2D

    ax = _axes(ax)
    seen = []
    for h in histories:
        r = h.thicknesses.astype(float)
        y = np.full_like(r, h.theta)
        ax.plot(r, y, color=colour, lw=0.8, marker="|", ms=4)
        if len(r) > 1:  # the arrow stops short of the end marker so that the marker stays visible
            ax.annotate("", xy=(r[-1], h.theta), xytext=(r[0], h.theta),
                        arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.2, "shrinkA": 0, "shrinkB": 5})
        ax.plot(r[-1], h.theta, marker=STATE_MARKERS[h.state], color=colour, mfc="white", mew=1.2, ms=7, ls="none",
                clip_on=False, zorder=5, gid=f"layer end: {h.state}")
        if h.state not in seen:
            seen.append(h.state)
    handles, labels = ax.get_legend_handles_labels()
    for state in seen:
        handles.append(Line2D([], [], marker=STATE_MARKERS[state], color=colour, mfc="white", mew=1.2, ms=7, ls="none"))
        labels.append(f"layer ends {'still eroding' if state == 'eroding' else state}")
    ax.legend(handles, labels, loc="upper right", fontsize="x-small", ncol=2)
    return ax


def plot_grain_energies(trajectories, *, ax=None):
    """Kinetic energy at the start of each cycle against cycle number, one line per trajectory.

    Parameters
    ----------
    trajectories : iterable of GrainTrajectory
    ax : matplotlib Axes, optional
    """
    ax = _axes(ax)
    for i, tr in enumerate(trajectories):
        colour = f"C{i}"
        n = np.arange(len(tr.energies))
        fate = f"stops at cycle {tr.stop_cycle}" if tr.stopped else "flows"
        ax.plot(n, tr.energies, marker=".", color=colour, label=rf"$\theta={tr.theta:.2f}^\circ$: {fate}")
        ax.axhline(tr.barrier, color=colour, ls=":", lw=0.8,
                   label=r"dotted: the barrier $\Delta E_B$ at each $\theta$" if i == 0 else None)
    ax.set_xlabel("cycle n")
    ax.set_ylabel(r"kinetic energy at cycle start [$m g d$]")
    ax.legend(fontsize="small")
    return ax


def fit_label(result, curve):
    """Legend text of one fitted curve: the fitted values, each marked where it sits on its bound."""
    vals = ", ".join(
        (rf"$\xi$={v:.2f}" if n == "xi" else f"{n}={v:.2f}") + (" (at its bound)" if n in result.at_bound else "")
        for n, v in result.values.items())
    return rf"fit $\theta_{{{curve}}}$: {vals}"


def plot_fit_curves(result, thickness, *, ax=None):
    """theta_sed and theta_ero of a fit's parameters, each its own line and legend entry.

    Parameters
    ----------
    result : FitResult
        Its ``params`` give the curves, its ``values`` and ``at_bound`` the labels (:func:`fit_label`).
    thickness : array-like
        Thicknesses to draw at. [grain diameters]

    Returns
    -------
    (Line2D, Line2D)
        The theta_sed and theta_ero lines (x = R, y = angle).
    """
    ax = _axes(ax)
    r = np.asarray(thickness, dtype=float)
    sed, ero = critical_angles(r, result.params)
    sed_line, = ax.plot(r, sed, color=FIT_SED_COLOUR, lw=1.3, label=fit_label(result, "sed"))
    ero_line, = ax.plot(r, ero, color=FIT_ERO_COLOUR, lw=1.3, label=fit_label(result, "ero"))
    return sed_line, ero_line


def plot_stop_angles(summary, *, ax=None, label=r"DEM $\theta_{stop}$ (this project)", **style):
    """Measured stop angles on a phase diagram: one point per thickness, error bar = union of brackets.

    The settled thickness (normal to the plane) is drawn at its vertical value at theta_stop
    (:func:`granflow.units.vertical_thickness`), the model's R, as the fits see it.

    Parameters
    ----------
    summary : list of dict
        As returned by :func:`granflow.dem.campaign.summarize` (R_measured, theta_stop, low, high).
    """
    from granflow.units import vertical_thickness

    ax = _axes(ax)
    theta = np.array([row["theta_stop"] for row in summary])
    r = np.asarray(vertical_thickness(np.array([row["R_measured"] for row in summary]), theta), dtype=float)
    err = np.array([[row["theta_stop"] - row["low"] for row in summary], [row["high"] - row["theta_stop"] for row in summary]])
    kw = {"fmt": "s", "color": SED_COLOUR, "mfc": "white", "ms": 5, "capsize": 2, "lw": 1} | style
    ax.errorbar(r, theta, yerr=err, label=label, **kw)
    ax.legend(loc="upper right", fontsize="small")
    return ax


def snapshot_figure(columns, *, diameter=1e-3, width=8.0, margins=(0.75, 1.2, 0.6, 0.35)):
    """A figure sized to a side view of `columns`, with the axes and a colour bar placed in it.

    The axes keep equal scales in x and z; the figure's height follows from the grains' extent so
    that the axes fill it but for the room of the labels (constrained layout does not settle with a
    fixed aspect: it moved the z label off the canvas).

    Parameters
    ----------
    columns : dict
        A dump frame's columns (x, z at least). [m]
    diameter : float
        Grain diameter, the length unit of the axes. [m]
    width : float
        Figure width. [inch]
    margins : (float, float, float, float)
        Room left (z label), right (colour bar with its label), bottom (x label) and top (title). [inch]

    Returns
    -------
    (Figure, Axes, Axes)
        The figure, the axes for :func:`plot_grain_snapshot` and the colour bar's axes (its ``cax``).
    """
    from matplotlib.figure import Figure

    x = np.asarray(columns["x"]) / diameter
    z = np.asarray(columns["z"]) / diameter
    left, right, bottom, top = margins
    axes_width = width - left - right
    axes_height = axes_width * (float(z.max()) + 1.0) / (float(x.max() - x.min()) + 1.0)
    height = axes_height + bottom + top
    fig = Figure(figsize=(width, height))
    ax = fig.add_axes((left / width, bottom / height, axes_width / width, axes_height / height))
    cax = fig.add_axes(((left + axes_width + 0.12) / width, bottom / height, 0.18 / width, axes_height / height))
    return fig, ax, cax


def plot_grain_snapshot(columns, *, diameter=1e-3, ax=None, vmax=None, cax=None):
    """Side view of a DEM layer (flow along x, height z) with grains coloured by speed.

    Parameters
    ----------
    columns : dict
        A dump frame's columns: x, z, vx, vy, vz (SI units).
    diameter : float
        Grain diameter, the length unit of the axes. [m]
    vmax : float, optional
        Top of the colour scale [m/s]; default the fastest grain. Faster grains are drawn in the top
        colour and the colour bar gets an arrow (``extend="max"``) saying so.
    cax : matplotlib Axes, optional
        Axes for the colour bar (as :func:`snapshot_figure` places them); default: taken from `ax`.

    Returns
    -------
    matplotlib Axes
        The discs are ``ax.collections[0]``, its colour bar ``ax.collections[0].colorbar``.
    """
    from matplotlib.collections import EllipseCollection

    ax = _axes(ax)
    x, z = np.asarray(columns["x"]) / diameter, np.asarray(columns["z"]) / diameter
    speed = np.sqrt(sum(np.asarray(columns[k]) ** 2 for k in ("vx", "vy", "vz")))
    order = np.argsort(np.asarray(columns["y"])) if "y" in columns else slice(None)
    discs = EllipseCollection(np.ones(len(x)), np.ones(len(x)), np.zeros(len(x)), units="xy",
                              offsets=np.column_stack([x, z])[order], offset_transform=ax.transData,
                              cmap="viridis", edgecolors="k", linewidths=0.2)
    discs.set_array(speed[order])
    top = float(np.max(speed)) if vmax is None else float(vmax)
    discs.set_clim(0.0, top)
    ax.add_collection(discs)
    ax.set_xlim(x.min() - 0.5, x.max() + 0.5)
    ax.set_ylim(0.0, z.max() + 1.0)
    ax.set_aspect("equal")
    ax.set_xlabel("x [d] (downslope)")
    ax.set_ylabel("z [d]")
    extend = "max" if float(np.max(speed)) > top else "neither"
    if cax is None:
        ax.figure.colorbar(discs, ax=ax, label="speed [m/s]", extend=extend, fraction=0.05, pad=0.02)
    else:
        ax.figure.colorbar(discs, cax=cax, label="speed [m/s]", extend=extend)
    return ax


def crossover_rule(crossover):
    """In words, the rule that gave the flowing thickness of one profile (see
    :func:`granflow.dem.analysis.flowing_thickness`): which point the tangent was drawn at."""
    steepest, inflection = crossover["steepest"], crossover["inflection"]
    if not np.isfinite(inflection):
        return f"tangent at the steepest point (depth {steepest:.2f} d); the profile has no inflection point"
    if abs(steepest - inflection) <= 0.5:
        return f"tangent at the steepest point, the inflection point (depth {steepest:.2f} d)"
    return f"tangent at the steepest point (depth {steepest:.2f} d); inflection point at {inflection:.2f} d"


def plot_velocity_profile(depth, velocity, crossover, *, ax=None):
    """Downslope velocity against depth below the free surface, with the crossover construction.

    Parameters
    ----------
    depth, velocity : array-like
        The profile's bins. [d], [m/s]
    crossover : dict
        How the thickness was found: "thickness" R, "steepest" (depth of the tangent point),
        "steepest_velocity" (the smoothed velocity there) and "inflection" (NaN when there is none),
        in d and m/s; optionally "used", a mask of the bins the construction used (the others are
        drawn hollow). The tangent is drawn from the steepest point down to zero velocity, where it
        gives R; R is labelled by the rule used (:func:`crossover_rule`).

    Returns
    -------
    matplotlib Axes
        The tangent is the Line2D with gid ``"crossover tangent"`` (x = velocity, y = depth), R the one
        with gid ``"thickness"``.
    """
    ax = _axes(ax)
    depth, velocity = np.asarray(depth, dtype=float), np.asarray(velocity, dtype=float)
    used = np.asarray(crossover.get("used", np.ones(len(depth), bool)), dtype=bool)
    ax.plot(velocity, depth, color="k", lw=0.8)
    ax.plot(velocity[used], depth[used], marker="o", ms=3.5, color="k", ls="none", label="time-averaged profile")
    if not used.all():
        ax.plot(velocity[~used], depth[~used], marker="o", ms=3.5, color="k", mfc="white", ls="none",
                label="partly filled bins, not used")
    r = crossover["thickness"]
    if np.isfinite(r):
        d_s, v_s = crossover["steepest"], crossover["steepest_velocity"]
        ax.plot([v_s, 0.0], [d_s, r], color=SED_COLOUR, lw=1.2, gid="crossover tangent",
                label="tangent at the steepest point")
        ax.plot([v_s], [d_s], marker="o", color=SED_COLOUR, ms=5, ls="none")
        ax.axhline(r, color=ERO_COLOUR, ls="--", gid="thickness",
                   label=rf"$\mathcal{{R}}={r:.2f}$ d: where the tangent reaches $v=0$")
        if np.isfinite(crossover["inflection"]):
            ax.axhline(crossover["inflection"], color="0.5", ls=":", label="inflection point")
        ax.set_title(crossover_rule(crossover), fontsize="x-small", wrap=True)
        ax.legend(fontsize="x-small", loc="lower right")
    ax.invert_yaxis()
    ax.set_xlabel("downslope velocity [m/s]")
    ax.set_ylabel("depth below the surface [d]")
    return ax


def plot_heap_points(points, *, ax=None, label=r"DEM $\theta_{heap}$ (this project)", **style):
    """Heap points on a phase diagram: the interface angle against the vertical flowing thickness.

    Parameters
    ----------
    points : granflow.measurements.Measurements
        The heap points as the fits see them (:func:`granflow.report.heap_measurements`: usable runs,
        averaged over seeds, R vertical), with their errors.
    """
    ax = _axes(ax)
    kw = {"fmt": "o", "color": ERO_COLOUR, "ms": 5, "capsize": 2, "lw": 1} | style
    ax.errorbar(points.R, points.theta, xerr=np.nan_to_num(points.R_err), yerr=np.nan_to_num(points.theta_err),
                label=label, **kw)
    ax.legend(loc="upper right", fontsize="small")
    return ax


#: Marker per heap geometry on Fig. S2.
GEOMETRY_MARKERS = {"box": "o", "wedge": "s"}


def _clip_to_usable(ax, points):
    """Scale the angle axis to the usable points and their errors; name any unusable point left outside.

    An unusable run's interface can be wildly off (that is why it is not used); it should not squash the
    usable ones into a band. Each one clipped is written at the axis's edge with its value.
    """
    good = [(p[k], p.get(f"{k}_err")) for p in points if p["usable"] for k in ("theta", "surface")
            if p[k] is not None and np.isfinite(p[k])]
    if not good:
        return
    lows = [v - (e if e is not None and np.isfinite(e) else 0.0) for v, e in good]
    highs = [v + (e if e is not None and np.isfinite(e) else 0.0) for v, e in good]
    pad = 0.1 * (max(highs) - min(lows)) + 0.5
    low, high = min(lows) - pad, max(highs) + pad
    ax.set_ylim(low, high)
    for p in points:
        for key in ("theta", "surface"):
            value = p[key]
            if p["usable"] or value is None or not np.isfinite(value) or low <= value <= high:
                continue
            edge, va = (high, "top") if value > high else (low, "bottom")
            ax.annotate(f"{'↑' if value > high else '↓'} L = {p['length']:g} d: {key} {value:.1f}°",
                        (p["length"], edge), ha="left", va=va, fontsize="xx-small", color="0.3")


def plot_box_length_study(points, *, fits=(), ax=None):
    """Heap angle against box length (Fig. S2): per geometry, the interface angle (theta_heap, filled)
    and the surface angle (its check, hollow), each a mean over seeds with its standard error. Points
    with no usable run (interface not parallel to the surface, or flow reaching the glued base) are
    drawn as crosses, apart from the lines.

    Parameters
    ----------
    points : list of dict
        One per (geometry, length): geometry, length [d], theta, theta_err, surface, surface_err [deg],
        n_seeds, usable (:func:`granflow.reproduce.box_length_points`).
    fits : sequence of dict
        Finite-size fits theta_inf + A / L (:func:`granflow.report.box_length_extrapolation`), each
        drawn in its angle's colour, dashed over the boxes it was fitted to and dotted beyond them, up to
        the longest box of its geometry.
    """
    ax = _axes(ax)
    names = {"box": "filled box", "wedge": "reduced heap"}
    for fit in fits:
        geometry = fit.get("geometry", "wedge")
        shortest, fitted = min(fit["lengths"]), max(fit["lengths"])
        longest = max([p["length"] for p in points if p["geometry"] == geometry] + [fitted])
        interface = fit.get("key", "theta") == "theta"
        colour, angle = (ERO_COLOUR, "interface") if interface else ("0.4", "surface")
        for start, end, style, label in (
                (shortest, fitted, "--", f"{names.get(geometry, geometry)}, {angle} fit θ_∞ + A/L: "
                                         f"θ_∞ = {fit['theta_inf']:.1f} ± {fit['theta_inf_err']:.1f}°"),
                (fitted, longest, ":", None)):
            if end > start:
                lengths = np.linspace(start, end, 100)
                ax.plot(lengths, fit["theta_inf"] + fit["A"] / lengths, style, color=colour, lw=0.8, alpha=0.8,
                        label=label)
    for geometry in sorted({p["geometry"] for p in points}):
        group = sorted((p for p in points if p["geometry"] == geometry), key=lambda p: p["length"])
        marker = GEOMETRY_MARKERS.get(geometry, "^")
        name = names.get(geometry, geometry)
        for key, colour, fill, text in (("theta", ERO_COLOUR, None, "interface"), ("surface", "0.4", "white", "surface")):
            good = [p for p in group if p["usable"]]
            if good:
                ax.errorbar([p["length"] for p in good], [p[key] for p in good],
                            yerr=np.nan_to_num([p[f"{key}_err"] for p in good]), fmt=marker + "-", color=colour,
                            mfc=fill or colour, capsize=2, lw=1, ms=5, label=f"{name}: {text}")
        bad = [p for p in group if not p["usable"]]
        if bad:
            ax.errorbar([p["length"] for p in bad], [p["theta"] for p in bad],
                        yerr=np.nan_to_num([p["theta_err"] for p in bad]), fmt="x", color=ERO_COLOUR, capsize=2,
                        lw=0.8, ms=6, alpha=0.6, label=f"{name}: interface, not usable (not parallel / guard)")
            ax.plot([p["length"] for p in bad], [p["surface"] for p in bad], "x", color="0.4", ms=6, alpha=0.6,
                    label=f"{name}: surface, not usable")
        for p in group:
            ax.annotate(f"{p['n_seeds']}", (p["length"], p["theta"]), textcoords="offset points", xytext=(4, 4),
                        fontsize="xx-small", color=ERO_COLOUR)
    _clip_to_usable(ax, points)
    ax.set_xlabel("box length L [d]")
    ax.set_ylabel(r"angle [deg]")
    ax.legend(loc="best", fontsize="x-small", title="numbers: seeds per point", title_fontsize="xx-small")
    return ax


def plot_heap_angle_series(runs, *, ax=None):
    """Heap runs' surface angle over time, each run's steady window solid (its start dotted) with its
    mean over that window as a short horizontal line, to judge a window's length against how the heap
    moves.

    Parameters
    ----------
    runs : list of dict
        Per run: seed, times [s], angles [deg] (the surface angle per frame, as many as times),
        steady_start [s] (NaN or None where never steady: drawn dotted throughout), theta_surface [deg]
        (its steady window's mean), usable (:func:`granflow.reproduce.length_study_series`).

    Raises
    ------
    ValueError
        A run's times and angles differ in length.
    """
    ax = _axes(ax)
    colours = ["#1b7837", "#2166ac", "#b2182b", "#762a83", "#e08214", "0.3"]
    for k, run in enumerate(runs):
        t, a = np.asarray(run["times"], dtype=float), np.asarray(run["angles"], dtype=float)
        if t.shape != a.shape:
            raise ValueError(f"seed {run['seed']}: {t.size} times but {a.size} surface angles")
        start = run.get("steady_start")
        start = float(start) if start is not None and math.isfinite(float(start)) else np.inf
        colour = colours[k % len(colours)]
        steady = t >= start
        window = t[steady]
        label = f"seed {run['seed']}" + (" (never steady)" if not steady.any() else "")
        if len(window) > 1:
            label += f": {run['theta_surface']:.2f}° over {window[-1] - window[0]:.1f} s"
        if not run.get("usable", True):
            label += " (not usable)"
        ax.plot(t[t <= start], a[t <= start], ":", color=colour, lw=0.8, label=None if steady.any() else label)
        if steady.any():
            ax.plot(window, a[steady], "-", color=colour, lw=1.0, label=label)
        if len(window) > 1:
            ax.plot([window[0], window[-1]], [run["theta_surface"]] * 2, "--", color=colour, lw=1.6, alpha=0.8)
    ax.set_xlabel("time since the exit opened [s]")
    ax.set_ylabel("surface angle [deg]")
    ax.legend(loc="best", fontsize="x-small", title="window mean (dashed)", title_fontsize="xx-small")
    return ax


def plot_hysteresis_approach(runs, point=None, *, ax=None):
    """The hysteresis test run by run: the heap's surface angle over time from a steep and a shallow start.

    With two angles the two sets of curves stay apart, near theta_ero(R) and theta_sed(R); with one
    neutral angle (BCRE) they meet. Each run's steady window is drawn solid and its start dotted.

    Parameters
    ----------
    runs : list of dict
        Runs of one heap point: side ("above" or "below"), seed, times [s], angles [deg] (the surface
        angle per frame), steady_start [s] (None where never steady), usable.
    point : dict, optional
        The point's row of :func:`granflow.dem.compare.hysteresis_rows`; where it carries theta_sed and
        theta_ero (the model at the point's R), they are drawn as dashed lines.
    """
    ax = _axes(ax)
    colours = {"above": ERO_COLOUR, "below": SED_COLOUR}
    for run in sorted(runs, key=lambda r: (r["side"], r["seed"])):
        t, a = np.asarray(run["times"], dtype=float), np.asarray(run["angles"], dtype=float)
        start = run["steady_start"] if run["steady_start"] is not None else np.inf
        colour = colours.get(run["side"], "0.5")
        ax.plot(t[t < start], a[t < start], ":", color=colour, lw=0.8)
        label = f"from {run['side']}, seed {run['seed']}" + ("" if run["usable"] else " (not usable)")
        ax.plot(t[t >= start], a[t >= start], "-", color=colour, lw=1.2 if run["usable"] else 0.6, label=label)
    if point is not None and "theta_ero" in point:
        for key, side, name in (("theta_ero", "above", "ero"), ("theta_sed", "below", "sed")):
            ax.axhline(point[key], color=colours[side], ls="--", lw=0.8,
                       label=rf"model $\theta_{{{name}}}$ at R = {point['R_model']:.1f} d")
    ax.set_xlabel("time since the exit opened [s]")
    ax.set_ylabel("surface angle [deg]")
    ax.legend(loc="best", fontsize="xx-small")
    return ax
