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
    ax.axvline(1.0, color="k", ls=":", lw=0.8)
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
        ax.axvline(1.0, color="k", ls=":", lw=0.8)
        ax.set_xlim(0.0, r_max)
    ax_angles.axhline(params.friction_angle, color="k", ls="--", lw=0.8)
    ax_angles.set_ylim(math.floor(params.friction_angle) - 1.0, 45.0)
    ax_angles.set_xlabel(r"$\mathcal{R}$ [d]")
    ax_angles.set_ylabel(r"$\theta$ [deg]")
    ax_angles.legend(fontsize="x-small", ncol=2)
    return ax_nflu, ax_angles


def plot_layer_histories(histories, *, ax=None, colour="k"):
    """Draw layer histories on a phase diagram: a staircase at fixed theta from R0 to where each ends.

    Parameters
    ----------
    histories : iterable of LayerHistory
    ax : matplotlib Axes, optional
        Typically the one returned by :func:`plot_phase_diagram`.
    """
    ax = _axes(ax)
    markers = {"stopped": "x", "stationary": "o", "eroding": ">"}
    for h in histories:
        r = h.thicknesses.astype(float)
        y = np.full_like(r, h.theta)
        ax.plot(r, y, color=colour, lw=0.8, marker="|", ms=4)
        if len(r) > 1:
            ax.annotate("", xy=(r[-1], h.theta), xytext=(r[0], h.theta),
                        arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.2})
        ax.plot(r[-1], h.theta, marker=markers[h.state], color=colour, ms=6, ls="none")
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
        ax.axhline(tr.barrier, color=colour, ls=":", lw=0.8)
    ax.set_xlabel("cycle n")
    ax.set_ylabel(r"kinetic energy at cycle start [$m g d$]")
    ax.legend(fontsize="small")
    return ax


def plot_stop_angles(summary, *, ax=None, label=r"DEM $\theta_{stop}$ (this project)", **style):
    """Measured stop angles on a phase diagram: one point per thickness, error bar = union of brackets.

    Parameters
    ----------
    summary : list of dict
        As returned by :func:`granflow.dem.campaign.summarize` (R_measured, theta_stop, low, high).
    """
    ax = _axes(ax)
    r = np.array([row["R_measured"] for row in summary])
    theta = np.array([row["theta_stop"] for row in summary])
    err = np.array([[row["theta_stop"] - row["low"] for row in summary], [row["high"] - row["theta_stop"] for row in summary]])
    kw = {"fmt": "s", "color": SED_COLOUR, "mfc": "white", "ms": 5, "capsize": 2, "lw": 1} | style
    ax.errorbar(r, theta, yerr=err, label=label, **kw)
    ax.legend(loc="upper right", fontsize="small")
    return ax


def plot_grain_snapshot(columns, *, diameter=1e-3, ax=None, vmax=None):
    """Side view of a DEM layer (flow along x, height z) with grains coloured by speed.

    Parameters
    ----------
    columns : dict
        A dump frame's columns: x, z, vx, vy, vz (SI units).
    diameter : float
        Grain diameter, the length unit of the axes. [m]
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
    discs.set_clim(0.0, vmax if vmax is not None else float(np.max(speed)))
    ax.add_collection(discs)
    ax.set_xlim(x.min() - 0.5, x.max() + 0.5)
    ax.set_ylim(0.0, z.max() + 1.0)
    ax.set_aspect("equal")
    ax.set_xlabel("x [d] (downslope)")
    ax.set_ylabel("z [d]")
    ax.figure.colorbar(discs, ax=ax, label="speed [m/s]", shrink=0.8)
    return ax


def plot_heap_angles(rows, *, ax=None, label=r"DEM $\theta_{heap}$ (this project)", **style):
    """Heap interface angle against flowing thickness on a phase diagram; intermittent runs hollow.

    Parameters
    ----------
    rows : list of dict
        Heap results with R, R_std, theta_heap, theta_heap_std and intermittent (True/False/None).
    """
    ax = _axes(ax)
    kw = {"fmt": "o", "color": ERO_COLOUR, "ms": 5, "capsize": 2, "lw": 1} | style
    steady = [r for r in rows if str(r.get("intermittent")) == "False"]
    flagged = [r for r in rows if str(r.get("intermittent")) == "True"]
    for group, extra, text in ((steady, {}, label), (flagged, {"mfc": "white"}, label + ", intermittent")):
        if not group:
            continue
        r = np.array([float(g["R"]) for g in group])
        t = np.array([float(g["theta_heap"]) for g in group])
        xerr = np.nan_to_num(np.array([float(g.get("R_std") or 0.0) for g in group]))
        yerr = np.nan_to_num(np.array([float(g.get("theta_heap_std") or 0.0) for g in group]))
        ax.errorbar(r, t, xerr=xerr, yerr=yerr, label=text, **(kw | extra))
    ax.legend(loc="upper right", fontsize="small")
    return ax


def plot_velocity_profile(depth, velocity, inflection, *, ax=None):
    """Downslope velocity against depth below the free surface, the inflection point marked."""
    ax = _axes(ax)
    ax.plot(velocity, depth, marker=".", color="k")
    if np.isfinite(inflection):
        ax.axhline(inflection, color=ERO_COLOUR, ls="--", label=rf"inflection: $\mathcal{{R}}={inflection:.2f}$ d")
        ax.legend(fontsize="small")
    ax.invert_yaxis()
    ax.set_xlabel("downslope velocity [m/s]")
    ax.set_ylabel("depth below the surface [d]")
    return ax


def plot_box_length_study(rows, *, ax=None):
    """Heap angle against box length (Fig. S2), one point per run, error bar = spread over time blocks."""
    ax = _axes(ax)
    length = np.array([float(r["length"]) for r in rows])
    theta = np.array([float(r["theta_heap"]) for r in rows])
    err = np.nan_to_num(np.array([float(r.get("theta_heap_std") or 0.0) for r in rows]))
    ax.errorbar(length, theta, yerr=err, fmt="o-", color=ERO_COLOUR, capsize=2)
    ax.set_xlabel("box length [d]")
    ax.set_ylabel(r"$\theta_{heap}$ [deg]")
    return ax
