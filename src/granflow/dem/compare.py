"""Cross-engine check: two campaign tables of the same protocol, point by point (issue 12's target).

Each table is one engine's campaign (plane: ``stop_angles.csv``, one row per thickness and seed; heap:
``heap.csv``, one row per length, rate and seed). Per point (a nominal thickness R, or a heap's
geometry, length, width and rate) each engine gives the mean angle over its seeds and that mean's
standard error; the comparison gives their difference, its combined uncertainty and whether

.. math::

    |\\Delta\\theta| \\le \\max(0.5^\\circ, 2 \\sigma), \\qquad \\sigma = \\sqrt{\\sigma_A^2 + \\sigma_B^2}.

The standard error of an engine's mean over its n seeds combines the seed spread and each seed's own
error (plane: the stop angle known only within its bracket of width w, uniform, variance w^2/12;
heap: theta_heap_std, the interface regression's error and its spread over time blocks):

.. math::

    \\sigma_{engine}^2 = \\frac{s^2}{n} + \\frac{1}{n^2} \\sum_i \\epsilon_i^2,

with s the sample standard deviation over seeds (0 for one seed). The second term is a floor that holds
for one seed too; it counts the bracket noise that s already carries a second time, so the error is a
little conservative. The plane's union of brackets (low, high, as :func:`granflow.dem.campaign.summarize`
gives) is reported beside it. Angles in degrees, thicknesses in grain diameters.
"""

from __future__ import annotations

import csv
import io
import math
import pathlib

from granflow.dem.campaign import CSV_NAME, HEAP_CSV_NAME, HEAP_SETUP_COLUMNS, SETUP_COLUMNS, read_table, summarize
from granflow.dem.files import write_atomic

#: Issue 12's target: |delta| <= max(TOLERANCE_FLOOR, SIGMAS * sigma). [deg], [-]
TOLERANCE_FLOOR = 0.5
SIGMAS = 2.0
KINDS = ("plane", "heap")

#: Columns that name a heap point; the other set-up columns must agree between the two tables.
HEAP_POINT = ("geometry", "length", "width", "rate")
_PLANE_SETUP = SETUP_COLUMNS
_HEAP_SETUP = tuple(c for c in HEAP_SETUP_COLUMNS if c not in HEAP_POINT)
#: Columns of one engine's side in the comparison table (suffixed _a and _b).
SIDE_COLUMNS = {"plane": ("R_measured", "theta", "sigma", "seed_std", "low", "high", "n_seeds"),
                "heap": ("theta", "sigma", "seed_std", "n_seeds", "n_usable")}


def _table_path(path):
    """A table file, or the table inside a campaign folder (stop_angles.csv or heap.csv)."""
    path = pathlib.Path(path)
    if path.is_dir():
        for name in (CSV_NAME, HEAP_CSV_NAME):
            if (path / name).is_file():
                return path / name
        raise ValueError(f"{path} holds no campaign table ({CSV_NAME} or {HEAP_CSV_NAME})")
    if not path.is_file():
        raise ValueError(f"table {path} does not exist")
    return path


def table_kind(rows, name="table"):
    """'plane' for a stop-angle table, 'heap' for a heap table (from its columns)."""
    if not rows:
        raise ValueError(f"{name} has no rows")
    if "theta_stop" in rows[0]:
        return "plane"
    if "theta_heap" in rows[0]:
        return "heap"
    raise ValueError(f"{name} is neither a stop-angle table (theta_stop) nor a heap table (theta_heap)")


def _engine(rows, name):
    engines = sorted({str(r.get("engine") or "liggghts") for r in rows})
    if len(engines) != 1:
        raise ValueError(f"{name} mixes engines {engines}; compare one engine's table with another's")
    return engines[0]


def _mean_error(values, errors):
    """Mean over seeds, its standard error (module docstring), and the seed spread. [deg]"""
    n = len(values)
    mean = sum(values) / n
    spread = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    sigma = math.sqrt(spread ** 2 / n + sum(e ** 2 for e in errors) / n ** 2)
    return mean, sigma, spread


def plane_points(rows):
    """Per nominal thickness: the engine's mean stop angle over seeds and its standard error.

    Returns {R_nominal: dict(R_measured, theta, sigma, seed_std, low, high, n_seeds)}; low and high
    are the union of the seeds' brackets (:func:`granflow.dem.campaign.summarize`). [deg, d]
    """
    out = {}
    for line in summarize(rows):
        group = [r for r in rows if float(r["R_nominal"]) == line["R_nominal"]]
        centres = [0.5 * (float(r["bracket_low"]) + float(r["bracket_high"])) for r in group]
        widths = [(float(r["bracket_high"]) - float(r["bracket_low"])) / math.sqrt(12.0) for r in group]
        mean, sigma, spread = _mean_error(centres, widths)
        out[line["R_nominal"]] = {"R_measured": line["R_measured"], "theta": mean, "sigma": sigma,
                                  "seed_std": spread, "low": line["low"], "high": line["high"],
                                  "n_seeds": line["n_seeds"]}
    return out


def heap_points(rows):
    """Per heap point (geometry, length, width, rate): mean theta_heap over the steady seeds and its error.

    Seeds whose heap never became steady (or whose theta_heap is NaN) are left out; n_usable counts the
    seeds the analysis marked usable. A point without a steady seed has theta and sigma NaN. [deg]
    """
    out = {}
    for key in sorted({tuple(r.get(c) if c != "geometry" else (r.get(c) or "box") for c in HEAP_POINT)
                       for r in rows}, key=str):
        group = [r for r in rows if tuple(r.get(c) if c != "geometry" else (r.get(c) or "box")
                                          for c in HEAP_POINT) == key]
        good = [r for r in group if r.get("steady") is True and _finite(r.get("theta_heap"))]
        if good:
            errors = [float(r["theta_heap_std"]) if _finite(r.get("theta_heap_std")) else 0.0 for r in good]
            mean, sigma, spread = _mean_error([float(r["theta_heap"]) for r in good], errors)
        else:
            mean = sigma = spread = math.nan
        out[key] = {"theta": mean, "sigma": sigma, "seed_std": spread, "n_seeds": len(good),
                    "n_usable": sum(1 for r in good if r.get("usable") is True)}
    return out


def _finite(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _setup_differences(rows_a, rows_b, columns):
    """Set-up columns whose values differ between (or within) the two tables: name -> (values A, values B)."""
    out = {}
    for column in columns:
        a = {r.get(column) for r in rows_a}
        b = {r.get(column) for r in rows_b}
        if a != b:
            out[column] = (sorted(a, key=str), sorted(b, key=str))
    return out


def compare_rows(rows_a, rows_b, *, check_setup=True, names=("A", "B")):
    """The comparison of two typed campaign tables (as :func:`granflow.dem.campaign.read_table` reads them).

    Parameters
    ----------
    rows_a, rows_b : list of dict
        One engine's table each, of the same kind (plane or heap).
    check_setup : bool
        Refuse tables whose protocol differs (footprint, grains, time step, ...): a difference between
        engines is only meaningful for the same set-up.

    Returns
    -------
    list of dict
        One per point present in either table, sorted: the point's key (R_nominal, or geometry, length,
        width, rate), engine_a, engine_b, each side's columns (:data:`SIDE_COLUMNS`, suffixed _a and _b),
        delta = theta_b - theta_a, sigma (combined), tolerance = max(0.5, 2 sigma) and agree
        (|delta| <= tolerance). A point missing from one table, or without a result there, has NaN
        delta and agree None. [deg, d]

    Raises
    ------
    ValueError
        Empty tables, tables of different kinds, a table that mixes engines, or (check_setup) set-ups
        that differ, naming the columns.
    """
    kind = table_kind(rows_a, names[0])
    if table_kind(rows_b, names[1]) != kind:
        raise ValueError(f"{names[0]} is a {kind} table and {names[1]} is not; compare tables of one kind")
    engine_a, engine_b = _engine(rows_a, names[0]), _engine(rows_b, names[1])
    if check_setup:
        differ = _setup_differences(rows_a, rows_b, _PLANE_SETUP if kind == "plane" else _HEAP_SETUP)
        if differ:
            text = "; ".join(f"{c}: {a} vs {b}" for c, (a, b) in differ.items())
            raise ValueError(f"{names[0]} and {names[1]} differ in their set-up ({text}); "
                             f"pass check_setup=False (CLI --any-setup) to compare anyway")
    points = plane_points if kind == "plane" else heap_points
    side_a, side_b = points(rows_a), points(rows_b)
    key_names = ("R_nominal",) if kind == "plane" else HEAP_POINT
    nan_side = dict.fromkeys(SIDE_COLUMNS[kind], math.nan) | {"n_seeds": 0} | (
        {"n_usable": 0} if kind == "heap" else {})
    out = []
    for key in sorted(set(side_a) | set(side_b), key=lambda k: k if kind == "plane" else tuple(map(str, k))):
        a, b = side_a.get(key, nan_side), side_b.get(key, nan_side)
        row = dict(zip(key_names, key if kind == "heap" else (key,)))
        row |= {"engine_a": engine_a, "engine_b": engine_b}
        row |= {f"{c}_a": a[c] for c in SIDE_COLUMNS[kind]} | {f"{c}_b": b[c] for c in SIDE_COLUMNS[kind]}
        row |= agreement(a["theta"], a["sigma"], b["theta"], b["sigma"])
        out.append(row)
    return out


def agreement(theta_a, sigma_a, theta_b, sigma_b, *, floor=TOLERANCE_FLOOR, sigmas=SIGMAS):
    """delta = theta_b - theta_a, its combined sigma, the tolerance max(floor, sigmas sigma) and agree.

    NaN inputs (a point one engine lacks) give NaN delta, sigma and tolerance and agree None. [deg]
    """
    if not all(math.isfinite(v) for v in (theta_a, sigma_a, theta_b, sigma_b)):
        return {"delta": math.nan, "sigma": math.nan, "tolerance": math.nan, "agree": None}
    delta = theta_b - theta_a
    sigma = math.hypot(sigma_a, sigma_b)
    tolerance = max(floor, sigmas * sigma)
    return {"delta": delta, "sigma": sigma, "tolerance": tolerance, "agree": abs(delta) <= tolerance}


def compare_tables(path_a, path_b, *, check_setup=True):
    """:func:`compare_rows` of two table files (or campaign folders holding one)."""
    path_a, path_b = _table_path(path_a), _table_path(path_b)
    return compare_rows(read_table(path_a), read_table(path_b), check_setup=check_setup,
                        names=(str(path_a), str(path_b)))


def columns(rows):
    """The comparison table's columns, in order."""
    kind = "plane" if "R_nominal" in rows[0] else "heap"
    key = ("R_nominal",) if kind == "plane" else HEAP_POINT
    side = SIDE_COLUMNS[kind]
    return (*key, "engine_a", "engine_b", *(f"{c}_a" for c in side), *(f"{c}_b" for c in side),
            "delta", "sigma", "tolerance", "agree")


def to_csv(rows):
    """The comparison as CSV text (empty cells for None)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns(rows), lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    return buffer.getvalue()


def _fmt(value, digits=2):
    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.{digits}f}"


def to_markdown(rows):
    """The comparison as a Markdown table, with a closing line counting the points that agree."""
    kind = "plane" if "R_nominal" in rows[0] else "heap"
    a, b = rows[0]["engine_a"], rows[0]["engine_b"]
    if a == b:
        a, b = f"{a} (A)", f"{b} (B)"
    angle = "θ_stop" if kind == "plane" else "θ_heap"
    point = "R [d]" if kind == "plane" else "geometry, L [d], W [d], Q [grains/s]"
    lines = [f"| {point} | {angle} {a} [deg] | {angle} {b} [deg] | Δ = {b} − {a} [deg] | σ [deg] | "
             f"max(0.5°, 2σ) [deg] | agree |", "|---|---|---|---|---|---|---|"]
    for row in rows:
        key = (_fmt(row["R_nominal"], 0) if kind == "plane" else
               f"{row['geometry']}, {_fmt(row['length'], 0)}, {_fmt(row['width'], 0)}, {_fmt(row['rate'], 0)}")
        sides = [f"{_fmt(row[f'theta_{s}'])} ± {_fmt(row[f'sigma_{s}'])} ({row[f'n_seeds_{s}']} seeds)" for s in "ab"]
        verdict = {True: "yes", False: "**no**", None: "missing"}[row["agree"]]
        lines.append(f"| {key} | {sides[0]} | {sides[1]} | {_fmt(row['delta'])} | {_fmt(row['sigma'])} | "
                     f"{_fmt(row['tolerance'])} | {verdict} |")
    compared = [r for r in rows if r["agree"] is not None]
    lines.append("")
    lines.append(f"{sum(r['agree'] for r in compared)} of {len(compared)} compared points agree within "
                 f"max({TOLERANCE_FLOOR:g}°, {SIGMAS:g}σ); {len(rows) - len(compared)} not compared (missing on "
                 f"one engine). ± is the standard error of the mean over seeds (granflow.dem.compare).")
    return "\n".join(lines) + "\n"


def write_comparison(rows, out):
    """Write `out`.csv and `out`.md (atomically); returns their paths."""
    out = pathlib.Path(out)
    if out.suffix in (".csv", ".md"):
        out = out.with_suffix("")
    paths = out.with_name(out.name + ".csv"), out.with_name(out.name + ".md")
    write_atomic(paths[0], to_csv(rows))
    write_atomic(paths[1], to_markdown(rows))
    return paths
