"""One knob, several plane campaigns: θ_stop(R) side by side (issue 11's protocol studies).

Each campaign folder (or its ``stop_angles.csv``) is one value of the knob: a dwell, a footprint, a
base, ``ke_stop``, a protocol. Per nominal thickness R each campaign gives the mean stop angle over its
seeds and that mean's standard error, as :func:`granflow.dem.compare.plane_points` computes them (the
seed spread and each seed's bracket, uniform). The set-up columns in which the campaigns differ name
them; a campaign whose own rows mix set-ups is refused.

Per R the sweep reports the spread of the means (largest minus smallest: what the knob moves), and
with ``against`` (a numeric set-up column that varies, e.g. ``dwell``) the knob's trend: the weighted
least-squares slope of θ_stop against log2 of the knob, in degrees per doubling,

.. math::

    \\theta_i = a + b \\log_2 x_i, \\qquad w_i = 1 / \\sigma_i^2, \\qquad
    \\sigma_b^2 = \\frac{\\sum w_i}{\\sum w_i \\sum w_i u_i^2 - (\\sum w_i u_i)^2}, \\quad u_i = \\log_2 x_i,

with σ_b from the campaigns' own errors (not rescaled by the scatter), and the last step: the change of
θ_stop between the two largest values of the knob and its combined error. Against a descent's ``rate``
(its precision, rate times the check interval, varies with it) the sweep also gives the stop angle at
rate → 0: a layer that stops a time τ after the angle has passed θ_0 stops r τ low in a descent at r,
so the weighted line θ_i = θ_0 − τ r_i through the descents gives θ_0 (its error σ_a from the same
sums, with u_i = r_i), to set beside a converged bisection. A creep-like drift shows as a
slope of one sign at every R; a saturating one as a last step smaller than the precision. Beside the
angles, what each campaign cost: the mean simulated time of its runs per thickness (the table's
``simulated_time``, the preparation included). Angles in degrees, thicknesses in grain diameters,
times in seconds.
"""

from __future__ import annotations

import math

from granflow.dem.campaign import distinct_values, read_table, setup_differs
from granflow.dem.compare import (_PLANE_SETUP, _csv_text, _fmt, _table_path, _write_pair, plane_points,
                                   setup_value, table_kind)

#: The columns whose values name a campaign of the sweep (its set-up, its measurement, its engine).
SWEEP_COLUMNS = _PLANE_SETUP + ("precision", "engine")
#: With ``against="rate"`` (descents): the stop angle at rate -> 0 and the lag time (:func:`_rate_limit`).
RATE_LIMIT_COLUMNS = ("limit", "limit_sigma", "lag_time", "lag_time_sigma")


def _one_value(rows, column, name):
    values = distinct_values(setup_value(r, column) for r in rows)
    if len(values) > 1:
        raise ValueError(f"{name} mixes {column} values {sorted(values, key=str)}: one campaign, one set-up")
    return values[0] if values else None


def _applies(setup, column):
    """Whether a set-up column means anything for this campaign: a jammed base has no coverage to set
    (its rows keep the unused default, so that the labels would read "base jammed, base_coverage 0.5")."""
    return not (column == "base_coverage" and setup.get("base") == "jammed")


def _label(setup, varying):
    return ", ".join(f"{c} {setup[c]:g}" if isinstance(setup[c], float) else f"{c} {setup[c]}" for c in varying
                     if setup[c] is not None and _applies(setup, c))


def _mean_simulated(rows, R):
    """Mean simulated time of a campaign's runs at nominal thickness R (the table's: the preparation, the
    same at one set-up, and every probe, pass or descent), or None where a run lacks it. [s]"""
    times = [r.get("simulated_time") for r in rows if float(r["R_nominal"]) == R]
    if not times or any(not isinstance(t, (int, float)) or not math.isfinite(t) for t in times):
        return None
    return sum(times) / len(times)


def _line(points):
    """Weighted straight line theta = a + b u over (u, theta, sigma) points with sigma > 0:
    (a, sigma_a, b, sigma_b) from the points' own errors, or None with fewer than two distinct u."""
    usable = [(u, t, s) for u, t, s in points if s > 0.0]
    if len(usable) < 2 or len({u for u, _, _ in usable}) < 2:
        return None
    w = [1.0 / s ** 2 for _, _, s in usable]
    sw = sum(w)
    su = sum(wi * u for wi, (u, _, _) in zip(w, usable))
    suu = sum(wi * u * u for wi, (u, _, _) in zip(w, usable))
    st = sum(wi * t for wi, (_, t, _) in zip(w, usable))
    sut = sum(wi * u * t for wi, (u, t, _) in zip(w, usable))
    det = sw * suu - su ** 2
    return (suu * st - su * sut) / det, math.sqrt(suu / det), (sw * sut - su * st) / det, math.sqrt(sw / det)


def _slope(points):
    """Weighted slope of theta against log2(x) over (x, theta, sigma) points, and its error. [deg per doubling]"""
    line = _line([(math.log2(x), t, s) for x, t, s in points])
    return (None, None) if line is None else line[2:]


def _rate_limit(points):
    """A descent's stop angle at rate -> 0 from (rate, theta, sigma) points: the weighted line
    theta = theta_0 - tau r (the layer stops tau after the angle passes theta_0, so a descent at r stops
    r tau low). Returns (theta_0, sigma, tau, sigma_tau) or Nones with fewer than two rates. [deg], [s]"""
    line = _line(points)
    if line is None:
        return None, None, None, None
    a, sa, b, sb = line
    return a, sa, -b, sb


def sweep_rows(tables, names, *, against=None):
    """Several plane campaigns of one protocol study, per thickness (module docstring).

    Parameters
    ----------
    tables : sequence of list of dict
        Typed stop-angle tables (:func:`granflow.dem.campaign.read_table`), at least two.
    names : sequence of str
        The tables' names, for messages and the ``campaign`` column.
    against : str, optional
        A set-up column that varies between the tables and holds positive numbers: the trend is taken
        against log2 of it, and the campaigns are ordered by it. Against ``rate``, descents' precisions
        that are their rate times their check interval vary with it and are not a second knob.

    Returns
    -------
    dict
        ``varying`` (the set-up columns that differ), ``campaigns`` (per table: name, label, and its
        set-up values), and ``rows``: one per nominal thickness, with per campaign ``theta_i``,
        ``sigma_i``, ``n_seeds_i``, ``seeds_i`` (the seeds' bracket centres), ``R_measured_i`` and
        ``simulated_i`` (the runs' mean simulated time, what the protocol costs; i from 0, in the
        campaigns' order), and ``spread`` (largest minus smallest mean, None with
        fewer than two), ``slope``, ``slope_sigma``, ``last_change`` and ``last_change_sigma`` (with
        ``against``; None where fewer than two campaigns have the thickness); against ``rate``, also
        :data:`RATE_LIMIT_COLUMNS` (the stop angle at rate -> 0, the lag time, their errors).

    Raises
    ------
    ValueError
        Fewer than two tables, a table that is not a stop-angle table or mixes set-ups, tables that do
        not differ in set-up or two with the same set-up, or an `against` that does not vary, varies
        together with another column, or is not a positive number.
    """
    if len(tables) < 2:
        raise ValueError("a sweep needs at least two campaigns")
    if len(names) != len(tables):
        raise ValueError(f"{len(tables)} tables and {len(names)} names")
    setups = []
    for rows, name in zip(tables, names):
        if table_kind(rows, name) != "plane":
            raise ValueError(f"{name} is a heap table; a sweep compares stop-angle tables")
        setups.append({c: _one_value(rows, c, name) for c in SWEEP_COLUMNS})
    # None is a value here: a column that does not apply to a protocol (a bisection's rate) still tells the
    # campaigns apart where it does (two descents' rates); a label leaves it out.
    varying = [c for c in SWEEP_COLUMNS if len(distinct_values(s[c] for s in setups)) > 1]
    if not varying:
        raise ValueError("the campaigns do not differ in set-up: nothing to sweep (granflow dem compare puts "
                         "two seeds' sets side by side)")
    seen = []
    for setup, name in zip(setups, names):
        for other, other_name in seen:
            if not any(setup_differs(setup[c], other[c]) for c in varying):
                raise ValueError(f"{other_name} and {name} have the same set-up ({_label(setup, varying)}): one "
                                 f"campaign per value")
        seen.append((setup, name))
    order = list(range(len(tables)))
    if against is not None:
        if against not in varying:
            raise ValueError(f"--against {against}: not a set-up column that varies here (these do: "
                             f"{', '.join(varying)})")
        # A descent's precision is its rate times the check interval: it varies with the rate, not apart.
        derived = {"precision"} if against == "rate" and all(
            st["protocol"] == "descent" and not setup_differs(st["precision"], st["rate"] * st["check_interval"])
            for st in setups) else set()
        others = [c for c in varying if c != against and c not in derived]
        if others:
            raise ValueError(f"--against {against}: {', '.join(others)} vary too, so the trend would not be "
                             f"{against}'s alone; sweep campaigns that differ in {against} only, or leave out "
                             f"--against")
        for setup, name in zip(setups, names):
            value = setup[against]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"--against {against}: {name} has {against} = {value!r}, not a positive number")
        order.sort(key=lambda i: setups[i][against])
    campaigns = [{"name": names[i], "label": _label(setups[i], varying)} | {c: setups[i][c] for c in varying}
                 for i in order]
    points = [plane_points(tables[i]) for i in order]
    out = []
    for R in sorted(set().union(*points)):
        row = {"R_nominal": R}
        have = []
        for k, p in enumerate(points):
            point = p.get(R)
            row[f"theta_{k}"] = point["theta"] if point else None
            row[f"sigma_{k}"] = point["sigma"] if point else None
            row[f"n_seeds_{k}"] = point["n_seeds"] if point else 0
            row[f"R_measured_{k}"] = point["R_measured"] if point else None
            row[f"seeds_{k}"] = " / ".join(f"{t:.2f}" for t in point["centres"]) if point else ""
            row[f"simulated_{k}"] = _mean_simulated(tables[order[k]], R)
            if point and math.isfinite(point["theta"]) and math.isfinite(point["sigma"]):
                have.append((k, point["theta"], point["sigma"]))
        thetas = [t for _, t, _ in have]
        row["spread"] = max(thetas) - min(thetas) if len(have) > 1 else None
        row.update(slope=None, slope_sigma=None, last_change=None, last_change_sigma=None)
        if against == "rate":
            row.update(dict.fromkeys(RATE_LIMIT_COLUMNS))
        if against is not None and len(have) > 1:
            row["slope"], row["slope_sigma"] = _slope([(campaigns[k][against], t, s) for k, t, s in have])
            (_, t0, s0), (_, t1, s1) = have[-2:]
            row["last_change"], row["last_change_sigma"] = t1 - t0, math.hypot(s0, s1)
            if against == "rate":
                limit = _rate_limit([(campaigns[k]["rate"], t, s) for k, t, s in have])
                row.update(zip(RATE_LIMIT_COLUMNS, limit))
        out.append(row)
    return {"varying": varying, "against": against, "campaigns": campaigns, "rows": out}


def sweep_tables(paths, *, against=None):
    """:func:`sweep_rows` of campaign tables or folders (each a path)."""
    found = [_table_path(p) for p in paths]
    return sweep_rows([read_table(p) for p in found], [str(p) for p in found], against=against)


def to_csv(sweep):
    """The sweep as CSV text, one row per thickness and campaign (empty cells for None)."""
    rows = []
    for row in sweep["rows"]:
        for k, campaign in enumerate(sweep["campaigns"]):
            rows.append({"R_nominal": row["R_nominal"], "campaign": campaign["name"], "label": campaign["label"],
                         **{c: campaign[c] for c in sweep["varying"]},
                         "theta_stop": row[f"theta_{k}"], "sigma": row[f"sigma_{k}"],
                         "n_seeds": row[f"n_seeds_{k}"], "seeds": row[f"seeds_{k}"],
                         "R_measured": row[f"R_measured_{k}"], "simulated_time": row[f"simulated_{k}"],
                         "spread": row["spread"], "slope": row["slope"],
                         "slope_sigma": row["slope_sigma"], "last_change": row["last_change"],
                         "last_change_sigma": row["last_change_sigma"],
                         **{c: row[c] for c in RATE_LIMIT_COLUMNS if c in row}})
    return _csv_text(rows, list(rows[0]))


def to_markdown(sweep):
    """The sweep as two Markdown tables, one row per thickness and one column per campaign: θ_stop (with
    the spread and, with ``against``, the trend), then the mean simulated time per run."""
    labels = [c["label"] for c in sweep["campaigns"]]
    head = "| R [d] | " + " | ".join(f"{label} [deg]" for label in labels) + " | spread [deg] |"
    rule = "|---|" + "---|" * len(labels) + "---|"
    rate = sweep["against"] == "rate"
    if sweep["against"]:
        head += f" slope per doubling of {sweep['against']} [deg] | last step [deg] |"
        rule += "---|---|"
    if rate:
        head += " at rate → 0 [deg] | lag time [s] |"
        rule += "---|---|"
    lines = [head, rule]
    for row in sweep["rows"]:
        cells = []
        for k in range(len(labels)):
            if row[f"theta_{k}"] is None or not math.isfinite(row[f"theta_{k}"]):
                cells.append("-")
            else:
                cells.append(f"{_fmt(row[f'theta_{k}'])} ± {_fmt(row[f'sigma_{k}'])} ({row[f'seeds_{k}']})")
        line = f"| {_fmt(row['R_nominal'], 0)} | " + " | ".join(cells) + f" | {_fmt(row['spread'])} |"
        if sweep["against"]:
            slope = "-" if row["slope"] is None else f"{row['slope']:+.2f} ± {row['slope_sigma']:.2f}"
            last = ("-" if row["last_change"] is None
                    else f"{row['last_change']:+.2f} ± {row['last_change_sigma']:.2f}")
            line += f" {slope} | {last} |"
        if rate:
            line += (" - | - |" if row["limit"] is None else
                     f" {row['limit']:.2f} ± {row['limit_sigma']:.2f} | {row['lag_time']:.2f} ± {row['lag_time_sigma']:.2f} |")
        lines.append(line)
    lines += ["", "θ_stop: mean over seeds ± its standard error (seed spread and brackets; in brackets each seed's "
              "bracket centre); spread: largest minus smallest mean" +
              (f"; slope: weighted fit against log2({sweep['against']}); last step: between the two largest "
               f"{sweep['against']}" if sweep["against"] else "") +
              ("; at rate → 0: the weighted line θ = θ_0 − τ r through the descents, τ the lag time" if rate else "") +
              " (granflow.dem.sweep).", ""]
    lines += ["| R [d] | " + " | ".join(f"{label} [s]" for label in labels) + " |",
              "|---|" + "---|" * len(labels)]
    for row in sweep["rows"]:
        cells = ["-" if row[f"simulated_{k}"] is None else f"{row[f'simulated_{k}']:.1f}" for k in range(len(labels))]
        lines.append(f"| {_fmt(row['R_nominal'], 0)} | " + " | ".join(cells) + " |")
    lines += ["", "Cost: simulated time per run, mean over seeds (the preparation, the same at one set-up, and the "
              "probes, passes or the descent)."]
    return "\n".join(lines) + "\n"


def write_sweep(sweep, out):
    """Write `out`.csv and `out`.md (atomically); returns their paths."""
    return _write_pair(out, to_csv(sweep), to_markdown(sweep))
