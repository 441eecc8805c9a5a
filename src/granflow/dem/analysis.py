"""Measurements on DEM grain data: free surfaces, slope angles, velocity profiles, inflection points,
steady state and intermittency. Pure functions of arrays (lengths in grain diameters, angles in degrees,
velocities in the units given); no engine needed.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
from scipy.interpolate import UnivariateSpline
from scipy.signal import savgol_filter

from granflow.units import vertical_thickness
from granflow.dem.errors import OutputError
from granflow.dem.parsers import parse_thermo

_FROZEN = re.compile(r"^GRANFLOW_FROZEN step=(\d+) n=(\d+)", re.MULTILINE)
_INSERTED = re.compile(r"Particle insertion (\w+): inserted (\d+) particle templates .* at step (\d+)")


def frozen_renewals(log_text):
    """(step, frozen grains) at each renewal of the frozen bed, from the lines `bed.flow_commands` prints.

    Empty for a run without freezing.
    """
    return [(int(m.group(1)), int(m.group(2))) for m in _FROZEN.finditer(log_text)]


def column_tops(x, y, z, x_edges, width, cell=1.0):
    """Free-surface height in each x bin: mean over y cells of the top of the highest grain. [d]

    Parameters
    ----------
    x, y, z : array-like
        Grain centres. [d]
    x_edges : array-like
        Bin edges along x. [d]
    width : float
        Periodic extent along y. [d]
    cell : float
        Size of the y cells. [d]

    Returns
    -------
    numpy.ndarray
        One height per x bin (NaN for an empty bin): grain centre + 1/2. [d]
    """
    x, y, z = (np.asarray(a, dtype=float) for a in (x, y, z))
    x_edges = np.asarray(x_edges, dtype=float)
    nx, ny = len(x_edges) - 1, max(1, int(round(width / cell)))
    ix = np.searchsorted(x_edges, x, side="right") - 1
    keep = (ix >= 0) & (ix < nx)
    iy = np.clip((y[keep] / width * ny).astype(int), 0, ny - 1)
    top = np.full(nx * ny, np.nan)
    np.fmax.at(top, ix[keep] * ny + iy, z[keep] + 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an empty bin is meant to give NaN
        return np.nanmean(top.reshape(nx, ny), axis=1)


def fit_slope_angle(x, height):
    """Angle of a descending straight line fitted to (x, height), and its standard error. [deg]

    A surface falling towards +x gives a positive angle. NaN heights are ignored.
    """
    x, h = np.asarray(x, dtype=float), np.asarray(height, dtype=float)
    ok = np.isfinite(x) & np.isfinite(h)
    if ok.sum() < 3:
        return math.nan, math.nan
    coeffs, cov = np.polyfit(x[ok], h[ok], 1, cov=True)
    slope, err = coeffs[0], math.sqrt(cov[0, 0])
    return math.degrees(math.atan(-slope)), math.degrees(err / (1.0 + slope**2))


def surface_line(x, y, z, x_range, width, bin_width=2.0):
    """Fit the free surface over x_range: returns (angle [deg], its error [deg], intercept at x=0 [d])."""
    edges = np.arange(x_range[0], x_range[1] + 1e-9, bin_width)
    tops = column_tops(x, y, z, edges, width)
    centres = 0.5 * (edges[:-1] + edges[1:])
    angle, err = fit_slope_angle(centres, tops)
    if math.isnan(angle):
        return angle, err, math.nan
    ok = np.isfinite(tops)
    intercept = float(np.mean(tops[ok] + math.tan(math.radians(angle)) * centres[ok]))
    return angle, err, intercept


def depth_below_surface(x, z, angle, intercept):
    """Distance of each grain centre below the fitted surface line, measured normal to it. [d]"""
    t = math.tan(math.radians(angle))
    surface = intercept - t * np.asarray(x, dtype=float)
    return (surface - np.asarray(z, dtype=float)) * math.cos(math.radians(angle))


def downslope_velocity(vx, vz, angle):
    """Velocity component along the descending surface direction."""
    a = math.radians(angle)
    return np.asarray(vx) * math.cos(a) - np.asarray(vz) * math.sin(a)


def binned_profile(depth, value, edges):
    """Mean of `value` in depth bins: (bin centres, means, counts); empty bins give NaN."""
    depth, value = np.asarray(depth, dtype=float), np.asarray(value, dtype=float)
    idx = np.searchsorted(edges, depth, side="right") - 1
    ok = (idx >= 0) & (idx < len(edges) - 1)
    counts = np.bincount(idx[ok], minlength=len(edges) - 1)
    sums = np.bincount(idx[ok], weights=value[ok], minlength=len(edges) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = sums / counts
    return 0.5 * (edges[:-1] + edges[1:]), means, counts


def inflection_depth(depth, velocity, *, smoothing=None, significance=0.1):
    """Depth of the inflection point of a velocity profile, where it turns from concave to convex. [d]

    The profile decays from the free surface (depth 0) into the bed. A Bagnold-like flowing layer is
    concave (d2v/d depth2 < 0), the creeping bed convex (> 0); the inflection point is where the second
    derivative of a smoothing spline changes sign from negative to positive, at its steepest point.
    A concave lobe weaker than `significance` times the convex peak counts as none (noise on a straight
    profile): then, as for a profile without a concave or a convex part, the result is NaN.

    Parameters
    ----------
    depth, velocity : array-like
        Profile samples, any order; NaN samples are dropped. [d], [any unit]
    smoothing : float, optional
        Spline smoothing factor s (scipy's UnivariateSpline); default: the number of points times a
        noise estimate (see _smoothing_spline).

    Returns
    -------
    float
        Depth of the inflection point, or NaN.
    """
    d, v = np.asarray(depth, dtype=float), np.asarray(velocity, dtype=float)
    ok = np.isfinite(d) & np.isfinite(v)
    d, v = d[ok], v[ok]
    if len(d) < 6:
        return math.nan
    order = np.argsort(d)
    d, v = d[order], v[order]
    spline = _smoothing_spline(d, v, smoothing)
    fine = np.linspace(d[0], d[-1], 2000)
    curvature = spline.derivative(2)(fine)
    peak = int(np.argmax(curvature))
    if curvature[peak] <= 0 or peak == 0:
        return math.nan
    above = curvature[:peak]
    trough = int(np.argmin(above))
    if above[trough] >= -significance * curvature[peak]:
        return math.nan
    # last sign change between the concave trough and the convex peak
    segment = curvature[trough:peak + 1]
    cross = np.nonzero((segment[:-1] < 0) & (segment[1:] >= 0))[0]
    if len(cross) == 0:
        return math.nan
    j = trough + cross[-1]
    c0, c1 = curvature[j], curvature[j + 1]
    return float(fine[j] + (fine[j + 1] - fine[j]) * (-c0) / (c1 - c0))


def _smoothing_spline(d, v, smoothing=None):
    """Quartic smoothing spline; s defaults to n times the noise variance.

    The noise is estimated from the residual of a local quadratic fit (Savitzky-Golay, 5 points), which
    follows the profile's curvature and leaves only the noise: its variance is (1 - 17/35) of the noise's.
    """
    if smoothing is None:
        residual = v - savgol_filter(v, 5, 2, mode="interp") if len(v) >= 5 else v - v.mean()
        noise = float(np.var(residual)) / (1.0 - 17.0 / 35.0)
        smoothing = len(d) * max(noise, 1e-12 * float(np.var(v)))  # a noiseless profile still gets s > 0
    return UnivariateSpline(d, v, k=4, s=smoothing)


def flowing_thickness(depth, velocity, counts=None, *, min_share=0.25):
    """Flowing-layer thickness from a velocity profile: the solid-fluid crossover. [d]

    One rule for every profile: take the point where the smoothed profile is steepest, and extend the
    tangent there down to zero velocity; its depth is the thickness. For a profile with a concave
    flowing part over a convex bed, the steepest point is the inflection point and this is the
    classical crossover construction; for a profile convex all along (as in the narrow, short heaps
    that fit a small machine) the steepest point is the top of the profile and the thickness is the
    decay length of the velocity plus that depth. The true inflection point is returned beside it (NaN
    when there is none). Bins with fewer than `min_share` of the median count (the partly filled
    surface bins) are dropped first.

    Returns
    -------
    dict
        "thickness", "steepest" (depth of the steepest point) and "inflection", in grain diameters, and
        "steepest_velocity", the smoothed velocity there (the tangent's top).
    """
    d, v = np.asarray(depth, dtype=float), np.asarray(velocity, dtype=float)
    keep = np.isfinite(d) & np.isfinite(v)
    if counts is not None:
        c = np.asarray(counts, dtype=float)
        keep &= (c >= min_share * np.median(c[c > 0])) if np.any(c > 0) else False
    d, v = d[keep], v[keep]
    nothing = {"thickness": math.nan, "steepest": math.nan, "steepest_velocity": math.nan, "inflection": math.nan}
    if len(d) < 6:
        return nothing
    order = np.argsort(d)
    d, v = d[order], v[order]
    spline = _smoothing_spline(d, v)
    fine = np.linspace(d[0], d[-1], 2000)
    slope = spline.derivative()(fine)
    i = int(np.argmin(slope))  # velocity falls with depth: the steepest point has the most negative slope
    if slope[i] >= 0:
        return nothing
    at = float(fine[i])
    return {"thickness": at + float(spline(at)) / -float(slope[i]), "steepest": at,
            "steepest_velocity": float(spline(at)), "inflection": inflection_depth(d, v)}


#: A heap flow is intermittent when its surface speed's coefficient of variation exceeds this, or when
#: it stalls (under a tenth of its flowing level) more than this share of the time (:func:`is_intermittent`).
INTERMITTENT_CV = 0.5
INTERMITTENT_STALLED = 0.2


def is_intermittent(series, *, cv_limit=INTERMITTENT_CV, stall_fraction=INTERMITTENT_STALLED, stall_level=0.1):
    """Flag an intermittent flow from a time series of a flow measure (e.g. surface speed, outflow).

    Intermittent when the coefficient of variation exceeds `cv_limit`, or when more than
    `stall_fraction` of the samples fall below `stall_level` times the flowing level (the 90th
    percentile: the median itself is a stall when the flow stops most of the time).

    Returns
    -------
    (bool, dict)
        The flag and the statistics behind it.
    """
    s = np.asarray(series, dtype=float)
    s = s[np.isfinite(s)]
    if len(s) < 4:
        raise ValueError(f"need at least 4 samples to judge intermittency, got {len(s)}")
    mean, level = float(np.mean(s)), float(np.percentile(s, 90))
    cv = float(np.std(s) / mean) if mean > 0 else math.inf
    stalled = float(np.mean(s < stall_level * level)) if level > 0 else 1.0
    return bool(cv > cv_limit or stalled > stall_fraction), {"cv": cv, "stalled_fraction": stalled}


def steady_start(times, grains, angles, inflow_rate, *, window, balance=0.1, drift=0.5):
    """First time from which the heap is steady: grain count and surface angle no longer drifting.

    Parameters
    ----------
    times : array-like
        Sample times. [s]
    grains : array-like
        Grains in the box at each time.
    angles : array-like
        Surface angle at each time. [deg]
    inflow_rate : float
        Grains inserted per second.
    window : float
        Length of the windows compared. [s]
    balance : float
        Steady when the net change of the grain count over a window is below this fraction of what
        flowed in during it (outflow balancing inflow).
    drift : float
        ... and the mean angle changed by less than this between consecutive windows. [deg]

    Returns
    -------
    float
        The start of the first of two consecutive steady windows, or NaN if never steady.
    """
    t, n, a = (np.asarray(v, dtype=float) for v in (times, grains, angles))
    starts = np.arange(t[0], t[-1] - 2 * window + 1e-12, window / 2.0)
    for s in starts:
        w1 = (t >= s) & (t < s + window)
        w2 = (t >= s + window) & (t <= s + 2 * window)
        if w1.sum() < 2 or w2.sum() < 2:
            continue
        net = abs(n[w2][-1] - n[w1][0])
        if net > balance * inflow_rate * 2 * window:
            continue
        if abs(np.nanmean(a[w2]) - np.nanmean(a[w1])) > drift:
            continue
        return float(s)
    return math.nan


# --- The heap: from a run's log and dump frames to its measurements ---------------------------------


def insertions(log_text, fix_id="feeder"):
    """(step, grains inserted) for every insertion event of one insert fix, from the log."""
    return [(int(m.group(3)), int(m.group(2))) for m in _INSERTED.finditer(log_text) if m.group(1) == fix_id]


def join_thermo(blocks):
    """One thermo series from consecutive runs; a run's first row, where it repeats the step the run
    before ended on, is dropped."""
    if len(blocks) == 1:
        return blocks[0]
    keep = [np.ones(len(blocks[0]["Step"]), bool)]
    for before, block in zip(blocks[:-1], blocks[1:]):
        mask = np.ones(len(block["Step"]), bool)
        if len(mask) and len(before["Step"]) and block["Step"][0] == before["Step"][-1]:
            mask[0] = False
        keep.append(mask)
    return {name: np.concatenate([np.asarray(b[name])[k] for b, k in zip(blocks, keep)]) for name in blocks[0]}


def block_spread(values):
    """Standard deviation (ddof 1) of the finite values, NaN where fewer than two are finite (a profile
    without an inflection in every block, a single block), without numpy's degrees-of-freedom warning."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    return float(np.std(finite, ddof=1)) if len(finite) > 1 else math.nan


def heap_analysis(setup, log_text, frames, *, x_margins=(0.15, 0.15), block_count=3, window=0.5, run_dir=None):
    """Steady state, surface angle, velocity profile, flowing thickness and interface angle of a heap run.

    Parameters
    ----------
    setup : HeapSetup
        The run's set-up (geometry, rate, time step, grain diameter).
    log_text : str
        The engine's log of the run (a settle run, then the flow: one run, or one per freeze interval,
        ``setup.flow_runs``).
    frames : list of dict
        Dump frames of the flow run, as :func:`granflow.dem.parsers.parse_dump` returns them.
    x_margins : (float, float)
        Fractions of the box length left out of the fits after the refill region and before the exit.
    block_count : int
        The steady part is cut into this many time blocks; the spread over blocks is the uncertainty.
    window : float
        Window of the steady-state test. [s]

    Returns
    -------
    dict
        Series (times, grains, surface angles; with freezing, frozen_times and frozen_grains, the frozen
        count each time the set was renewed), inflow and outflow counts, steady start, and for the
        steady part: theta_heap = theta_interface, the angle of the solid-fluid interface fitted to
        the crossover depths along x (the paper's theta_heap), with an error combining the fit's and
        the spread over time blocks; theta_surface, its check; parallel (the two within
        PARALLEL_SIGMAS combined errors); the guard distance between the flow and the glued base
        and guard_ok; usable (parallel, guarded, not intermittent); R (flowing thickness, normal to
        the surface) and R_vertical (the model's convention), the inflection-point thickness where
        there is one; their spreads over blocks, the time-averaged velocity profile, and the
        intermittency flag.
    """
    blocks_of_log = parse_thermo(log_text)
    flow_runs = getattr(setup, "flow_runs", 1)
    if len(blocks_of_log) < 1 + flow_runs:
        raise OutputError(f"the heap log has fewer than {1 + flow_runs} runs (settle, and the flow in {flow_runs} "
                          f"interval(s))", run_dir)
    flow = join_thermo(blocks_of_log[-flow_runs:])
    if "inserted" in flow:
        # LAMMPS: the flow run's thermo column `inserted` is fix deposit's running count, one grain a
        # deposit; a checkpointed heap has one fix per segment, each counted from zero: its count at the
        # segment's last step.
        step_of = np.asarray(flow["Step"])
        ends = [int(step_of[0]) + first + steps for first, steps in getattr(setup, "segments", [(0, 0)])]
        ends[-1] = max(ends[-1], int(step_of[-1]))
        inserted = sum(int(flow["inserted"][step_of <= end][-1]) for end in ends)
        fed = [None] * inserted
    else:  # LIGGGHTS: one "Particle insertion" line per insertion event
        fed = insertions(log_text)
        inserted = sum(n for _, n in fed)
    n_start, n_end = int(flow["nflow"][0]), int(flow["nflow"][-1])
    left = inserted - (n_end - n_start)
    if not frames:
        raise OutputError("frames.dump has no frame", run_dir)
    d = setup.diameter
    step0 = int(flow["Step"][0])
    x_lo = setup.feed_length + x_margins[0] * setup.length
    x_hi = setup.length * (1.0 - x_margins[1])
    times, angles, grains, speeds, lines = [], [], [], [], []
    for frame in frames:
        c = frame["columns"]
        x, y, z = c["x"] / d, c["y"] / d, c["z"] / d
        angle, _, intercept = surface_line(x, y, z, (x_lo, x_hi), setup.width)
        times.append((frame["step"] - step0) * setup.dt)
        angles.append(angle)
        grains.append(len(x))
        lines.append((angle, intercept))
        inside = (x > x_lo) & (x < x_hi)
        depth = depth_below_surface(x[inside], z[inside], angle, intercept) if math.isfinite(angle) else np.array([])
        top = depth < 2.0
        v = downslope_velocity(c["vx"][inside][top], c["vz"][inside][top], angle) if top.any() else [np.nan]
        speeds.append(float(np.mean(v)))
    times, angles, grains, speeds = map(np.array, (times, angles, grains, speeds))
    start = steady_start(times, grains, angles, setup.rate, window=window)
    frozen = [((step - step0) * setup.dt, n) for step, n in frozen_renewals(log_text)]
    result = {
        "frozen_times": [t for t, _ in frozen], "frozen_grains": [n for _, n in frozen],
        "times": times.tolist(), "surface_angles": angles.tolist(), "grains": grains.tolist(),
        "surface_speed": speeds.tolist(), "inserted": inserted, "insertions": len(fed),
        "inserted_rate": inserted / setup.flow_time, "left_the_box": int(left), "steady_start": start,
        "x_fit_range": [x_lo, x_hi], "rate": setup.rate, "rate_per_width": setup.rate_per_width,
        "length": setup.length, "width": setup.width, "seed": setup.seed,
    }
    if math.isnan(start):
        result.update(steady=False, theta_surface=math.nan, theta_heap=math.nan, R=math.nan, intermittent=None)
        return result
    steady = np.nonzero(times >= start)[0]
    flagged, stats = is_intermittent(speeds[steady]) if len(steady) >= 4 else (None, {})
    blocks = np.array_split(steady, max(1, min(block_count, len(steady) // 2)))
    per_block = [profile_block(frames, b, lines, setup, (x_lo, x_hi)) for b in blocks]
    all_frames = profile_block(frames, steady, lines, setup, (x_lo, x_hi))
    spread = {k: block_spread([p[k] for p in per_block]) for k in ("theta_surface", "theta_interface", "R", "R_inflection")}
    # theta_heap is the angle of the solid-fluid interface (the paper's); its error combines the
    # regression's standard error with the spread over time blocks. The surface angle is its check:
    # a steady heap's interface runs parallel to its surface.
    interface_err = float(np.sqrt(np.nansum([all_frames["theta_interface_err"] ** 2, spread["theta_interface"] ** 2])))
    parallel = is_parallel(all_frames["theta_interface"], interface_err, all_frames["theta_surface"],
                           spread["theta_surface"])
    guard = min((p["guard_distance"] for p in per_block if math.isfinite(p["guard_distance"])), default=math.nan)
    guard_ok = bool(math.isfinite(guard) and guard >= GUARD_MIN)
    theta_s = all_frames["theta_surface"]
    result.update(
        steady=True, intermittent=flagged, intermittency=stats,
        theta_surface=theta_s, theta_surface_std=spread["theta_surface"],
        theta_interface=all_frames["theta_interface"], theta_interface_err=interface_err,
        theta_heap=all_frames["theta_interface"], theta_heap_std=interface_err,
        parallel=parallel, guard_distance=guard, guard_ok=guard_ok,
        usable=bool(parallel and guard_ok and flagged is False),
        R=all_frames["R"], R_std=spread["R"], R_inflection=all_frames["R_inflection"],
        R_inflection_std=spread["R_inflection"],
        R_vertical=float(vertical_thickness(all_frames["R"], theta_s)),
        R_inflection_vertical=float(vertical_thickness(all_frames["R_inflection"], theta_s)),
        interface_points=all_frames["interface_points"], guard_windows=all_frames["guard_windows"],
        blocks=per_block, profile=all_frames["profile"], steady_frames=len(steady),
    )
    return result


#: A run is taken as steady and long enough only if its interface and surface angles agree within
#: this many combined standard errors.
PARALLEL_SIGMAS = 2.0


def is_parallel(theta_interface, interface_err, theta_surface, surface_err=math.nan):
    """Whether a heap's solid-fluid interface runs parallel to its free surface, as a steady heap's
    does: the two angles within PARALLEL_SIGMAS of their combined standard error (a surface error that
    is not finite counts as 0). False where an angle or the interface's error is not finite. [deg]
    """
    gap = abs(theta_interface - theta_surface)
    surface = surface_err if math.isfinite(surface_err) else 0.0
    return bool(math.isfinite(gap) and math.isfinite(interface_err)
                and gap <= PARALLEL_SIGMAS * math.hypot(interface_err, surface))


#: Mean downslope speed above which a depth counts as flowing for the guard (about 0.1 sqrt(g d)). [m/s]
GUARD_SPEED = 0.01
#: The guard: the flowing region must stay this far above the glued base (the wedge, or the floor) and
#: above any frozen grain. [d]
GUARD_MIN = 2.0
#: Width of the x windows in which crossover depths are measured along the heap. [d]
WINDOW_WIDTH = 6.0


def profile_block(frames, indices, lines, setup, x_range, n_windows=None):
    """Time-averaged velocity profile over some frames, the crossover depths along x and the guard.

    The profile is binned in depth normal to each frame's surface line (to 40 d, deep enough for a
    creep tail over a deep bed). In x windows of about WINDOW_WIDTH d the crossover depth (the tangent
    rule of :func:`flowing_thickness`) gives an interface point below the mean surface line; a straight
    fit through them is the interface angle and its standard error. In each window the guard distance
    is the depth of the glued base (``setup.base_height``) below the surface minus the deepest depth
    whose mean downslope speed exceeds GUARD_SPEED; with freezing, the base is the highest frozen grain
    in the window where that lies above the glued base.
    """
    d = setup.diameter
    edges = np.arange(-1.0, 40.0 + 1e-9, 0.5)
    angle = float(np.nanmean([lines[i][0] for i in indices]))
    if n_windows is None:
        n_windows = max(3, int((x_range[1] - x_range[0]) // WINDOW_WIDTH))
    sub_edges = np.linspace(x_range[0], x_range[1], n_windows + 1)
    depth_all, vel_all, win_all = [], [], []
    frozen_top = np.full(n_windows, -np.inf)  # highest frozen grain per window over the frames [d]
    freezing = bool(getattr(setup, "freeze_depth", 0.0))
    for i in indices:
        c = frames[i]["columns"]
        x, z = c["x"] / d, c["z"] / d
        a, intercept = lines[i]
        inside = (x > x_range[0]) & (x < x_range[1])
        depth_all.append(depth_below_surface(x[inside], z[inside], a, intercept))
        vel_all.append(downslope_velocity(c["vx"][inside], c["vz"][inside], a))
        win_all.append(np.searchsorted(sub_edges, x[inside]) - 1)
        if freezing:
            # A frozen grain is dumped with a velocity of exactly zero (dem/bed.py, flow_commands).
            frozen = inside & (c["vx"] == 0.0) & (c["vz"] == 0.0) & (c["vy"] == 0.0 if "vy" in c else True)
            w_f = np.searchsorted(sub_edges, x[frozen]) - 1
            ok = (w_f >= 0) & (w_f < n_windows)
            # the top of the grain (its centre + 0.5 d), as base_height is the top of the glued grains
            np.maximum.at(frozen_top, w_f[ok], z[frozen][ok] + 0.5)
    depth, vel, win = (np.concatenate(v) for v in (depth_all, vel_all, win_all))
    centres, mean_v, counts = binned_profile(depth, vel, edges)
    layer = flowing_thickness(centres, mean_v, counts)
    intercept = float(np.nanmean([lines[i][1] for i in indices]))
    tan_a, cos_a = math.tan(math.radians(angle)), math.cos(math.radians(angle))
    xs, zs, rs, guard = [], [], [], []
    for w in range(n_windows):
        sel = win == w
        c_w, v_w, n_w = binned_profile(depth[sel], vel[sel], edges)
        xm = 0.5 * (sub_edges[w] + sub_edges[w + 1])
        filled = np.isfinite(v_w) & (n_w >= 0.25 * np.median(n_w[n_w > 0])) if np.any(n_w > 0) else np.zeros(len(n_w), bool)
        moving = filled & (v_w > GUARD_SPEED)
        # The glued base, or the frozen bed above it where that is higher.
        base_top = max(float(setup.base_height(xm)), float(frozen_top[w]))
        base_depth = (intercept - tan_a * xm - base_top) * cos_a
        guard.append(base_depth - float(c_w[moving].max()) if moving.any() else math.nan)
        r_w = flowing_thickness(c_w, v_w, n_w)["thickness"]
        if math.isfinite(r_w):
            xs.append(xm)
            rs.append(r_w)
            zs.append(intercept - tan_a * xm - r_w / cos_a)
    interface, interface_err = fit_slope_angle(xs, zs) if len(xs) >= 3 else (math.nan, math.nan)
    finite_guard = [g for g in guard if math.isfinite(g)]
    return {
        "theta_surface": angle, "theta_interface": interface, "theta_interface_err": interface_err,
        "R": layer["thickness"], "R_inflection": layer["inflection"],
        "guard_distance": min(finite_guard) if finite_guard else math.nan,
        "interface_points": {"x": xs, "z": zs, "R": rs},
        "guard_windows": {"x": [0.5 * (a + b) for a, b in zip(sub_edges[:-1], sub_edges[1:])], "distance": guard},
        "profile": {"depth": centres.tolist(), "velocity": mean_v.tolist(), "counts": counts.tolist()},
    }
