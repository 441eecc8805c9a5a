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

    \\sigma_{engine}^2 = \\frac{s^2}{n} + \\frac{1}{n^2} \\sum_i \\epsilon_i^2 \\quad \\text{(heap)}, \\qquad
    \\sigma_{engine}^2 = \\frac{s^2}{n} + \\frac{1}{n} \\sum_i \\epsilon_i^2 \\quad \\text{(plane)},

with s the sample standard deviation over seeds (0 for one seed). The second term is a floor that holds
for one seed too. A heap's seeds have independent fit errors, which average down. A plane's bracket
term is the worst case instead, the seeds' roundings fully correlated: one-dwell bisections halve one
grid of angles, so seeds that agree end in the same bracket and share its rounding (s = 0, and the
mean is known no better than one bracket), and for any correlation the rounding of the mean has at
most the seeds' mean variance. It is exact where the seeds share a bracket and an upper bound
otherwise: where they spread, s already carries the rounding, which the floor then counts again (for
two seeds a fraction of a bracket apart, about 1.2-1.4 times the true error; near 1 once they lie a
bracket or more apart). The converged protocol's later passes bracket around each seed's own last
bracket and a descent steps in time, so their seeds' grids differ and the bound is looser there. In a
comparison the shared rounding of two sides in one bracket cancels, so the tolerance errs lenient. The
plane's union of brackets (low, high, as :func:`granflow.dem.campaign.summarize` gives) is reported
beside it. Angles in degrees, thicknesses in grain diameters.
"""

from __future__ import annotations

import csv
import io
import math
import pathlib

import numpy as np

from granflow.dem.campaign import (CSV_NAME, HEAP_CSV_NAME, HEAP_SETUP_COLUMNS, PER_RUN, SETUP_COLUMNS,
                                   distinct_values, read_table, setup_differs, summarize)
from granflow.dem.files import write_atomic

#: Longest side name a comparison's Markdown takes from the set-up columns that differ. [characters]
SIDE_NAME_MAX = 40
#: Issue 12's target: |delta| <= max(TOLERANCE_FLOOR, SIGMAS * sigma). [deg], [-]
TOLERANCE_FLOOR = 0.5
SIGMAS = 2.0
KINDS = ("plane", "heap")

#: Columns that name a heap point; the other set-up columns must agree between the two tables.
HEAP_POINT = ("geometry", "length", "width", "rate")
#: A heap point across geometries (the reduced heap against the filled box: issue 10's equivalence).
ACROSS_GEOMETRY_POINT = ("length", "width", "rate")
#: A heap point across widths at one refill rate per unit width (issue 10's width study: W = 5 d against 15 d).
ACROSS_WIDTH_POINT = ("geometry", "length", "rate_per_width")
#: Set-up columns that only one geometry has, or that the geometry sets: not compared across geometries.
GEOMETRY_COLUMNS = ("geometry", "bed_depth", "wedge_angle", "initial_angle", "exit_height", "pile_height",
                    "freeze_depth", "freeze_interval", "freeze_line", "base")
#: A plane table's set-up, and what makes its measurement what it is (a converged theta_stop, a descent at
#: its rate and one bisection at one dwell are different numbers; rows from before these columns are
#: bisections, :func:`granflow.dem.campaign.plane_defaults`).
_PLANE_SETUP = SETUP_COLUMNS + ("protocol", "longest_dwell", "rate")
_HEAP_SETUP = tuple(c for c in HEAP_SETUP_COLUMNS if c not in HEAP_POINT)
#: Heap set-up columns of how long a run's steady state is watched, not of its physics: tables that
#: differ in them are compared all the same, each point on its usable runs, which are judged steady over
#: their own windows (5 s against 8 s of flow at L = 240 d: data/dem/heap-width-window.md, within 0.08
#: deg). The table still names them on each side (setup_a, setup_b), as it does any difference.
OBSERVATION_COLUMNS = ("flow_time",)
#: Columns of one side in the comparison table (suffixed _a and _b).
SIDE_COLUMNS = {"plane": ("R_measured", "theta", "sigma", "seed_std", "low", "high", "n_seeds"),
                "heap": ("theta", "sigma", "seed_std", "surface", "surface_sigma", "R", "R_sigma", "n_seeds",
                         "n_usable", "usable")}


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


def setup_value(row, column):
    """A recorded set-up value as comparisons read it: a missing engine as LIGGGHTS (tables from before
    the engine column). Values are then compared by :func:`granflow.dem.campaign.setup_differs`."""
    value = row.get(column)
    if column == "engine":
        return str(value or "liggghts")
    return value


def _engine(rows, name):
    engines = sorted({setup_value(r, "engine") for r in rows})
    if len(engines) != 1:
        raise ValueError(f"{name} mixes engines {engines}; compare one engine's table with another's")
    return engines[0]


def _mean_error(values, errors, shared=False):
    """Mean over seeds, its standard error (module docstring), and the seed spread. `shared`: the
    seeds' errors are one rounding (a plane's brackets on one grid), so they do not average down. [deg]"""
    n = len(values)
    mean = sum(values) / n
    spread = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    floor = sum(e ** 2 for e in errors) / (n if shared else n ** 2)
    sigma = math.sqrt(spread ** 2 / n + floor)
    return mean, sigma, spread


def plane_points(rows):
    """Per nominal thickness: the engine's mean stop angle over seeds and its standard error.

    Returns {R_nominal: dict(R_measured, theta, sigma, seed_std, low, high, n_seeds, centres)}; low and
    high are the union of the seeds' brackets (:func:`granflow.dem.campaign.summarize`), centres the
    seeds' bracket centres in seed order. [deg, d]
    """
    out = {}
    for line in summarize(rows):
        group = sorted((r for r in rows if float(r["R_nominal"]) == line["R_nominal"]), key=lambda r: r["seed"])
        centres = [0.5 * (float(r["bracket_low"]) + float(r["bracket_high"])) for r in group]
        widths = [(float(r["bracket_high"]) - float(r["bracket_low"])) / math.sqrt(12.0) for r in group]
        mean, sigma, spread = _mean_error(centres, widths, shared=True)
        out[line["R_nominal"]] = {"R_measured": line["R_measured"], "theta": mean, "sigma": sigma,
                                  "seed_std": spread, "low": line["low"], "high": line["high"],
                                  "n_seeds": line["n_seeds"], "centres": centres}
    return out


def _heap_key(row, point):
    """A heap row's point: its values of the `point` columns, a missing geometry as "box" and a missing
    rate per unit width (tables from before the column) as rate / width."""
    def value(column):
        if column == "geometry":
            return row.get(column) or "box"
        if column == "rate_per_width" and row.get(column) is None and _finite(row.get("rate")) \
                and _finite(row.get("width")) and row["width"] > 0:
            return float(row["rate"]) / float(row["width"])
        return row.get(column)

    return tuple(value(c) for c in point)


def _sort_key(key):
    """A point's key sorted numbers as numbers (60 before 240), text as text."""
    return tuple((0, float(v), "") if _finite(v) else (1, 0.0, str(v)) for v in key)


def _vertical_error(row):
    """The error of a run's vertical thickness: its R_std (normal) scaled as R_vertical / R. [d]"""
    if _finite(row.get("R_std")) and _finite(row.get("R")) and row["R"] > 0 and _finite(row.get("R_vertical")):
        return float(row["R_std"]) * float(row["R_vertical"]) / float(row["R"])
    return 0.0


def _theta_heap(row):
    """theta_heap (the interface angle) and its error; tables from before the interface became theta_heap
    carry the surface angle in that column and the interface in theta_interface (report.heap_theta). [deg]"""
    legacy = "parallel" not in row
    theta = row.get("theta_interface") if legacy else row.get("theta_heap")
    error = row.get("theta_interface_err") if legacy else row.get("theta_heap_std")
    return (float(theta) if _finite(theta) else math.nan), (float(error) if _finite(error) else 0.0)


def _mean_of(rows, value, error):
    """Mean over `rows` of value(row) where finite, with its standard error (errors from error(row),
    an unknown one counted as 0, i.e. the seed spread alone speaks for it); NaN where none is finite."""
    keep = [r for r in rows if _finite(value(r))]
    if not keep:
        return math.nan, math.nan, math.nan
    return _mean_error([float(value(r)) for r in keep], [error(r) for r in keep])


def _error(row, name):
    return float(row[name]) if _finite(row.get(name)) else 0.0


def _is_usable(row):
    """The analysis's own `usable` flag; for tables from before it, the report's test on their columns."""
    if row.get("usable") is not None:
        return row["usable"] is True
    from granflow.report import usable_heap_rows

    return bool(usable_heap_rows([row]))


def heap_points(rows, point=HEAP_POINT):
    """Per heap point (by default geometry, length, width, rate): mean theta_heap, surface angle and R
    over its runs, with their standard errors.

    The runs are those the figures and fits use: the analysis's `usable` flag (steady, not
    intermittent, interface parallel to the surface, flow clear of the glued base), or for tables from
    before it :func:`granflow.report.usable_heap_rows`; where a point has
    none, its steady runs stand in and the point has usable False, so that a comparison of two short
    boxes still says something, flagged. R is the vertical thickness R_vertical (the model's
    convention, :func:`granflow.units.vertical_thickness`), its per-run error R_std scaled to vertical.
    A point without a steady run has NaN values. [deg, d]
    """
    out = {}
    for key in sorted({_heap_key(r, point) for r in rows}, key=_sort_key):
        group = [r for r in rows if _heap_key(r, point) == key]
        steady = [r for r in group if r.get("steady") is True and _finite(_theta_heap(r)[0])]
        usable = [r for r in steady if _is_usable(r)]
        used = usable or steady
        mean, sigma, spread = _mean_of(used, lambda r: _theta_heap(r)[0], lambda r: _theta_heap(r)[1])
        s_mean, s_sigma, _ = _mean_of(used, lambda r: r.get("theta_surface"), lambda r: _error(r, "theta_surface_std"))
        r_mean, r_sigma, _ = _mean_of(used, lambda r: r.get("R_vertical"), _vertical_error)
        out[key] = {"theta": mean, "sigma": sigma, "seed_std": spread, "surface": s_mean, "surface_sigma": s_sigma,
                    "R": r_mean, "R_sigma": r_sigma, "n_seeds": len(used), "n_usable": len(usable),
                    "usable": bool(usable)}
    return out


def _finite(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _setup_differences(rows_a, rows_b, columns):
    """Set-up columns whose values differ between (or within) the two tables: name -> (values A, values B)."""
    out = {}
    for column in columns:
        a = distinct_values(setup_value(r, column) for r in rows_a)
        b = distinct_values(setup_value(r, column) for r in rows_b)
        if len(a) != len(b) or any(all(setup_differs(x, y) for y in b) for x in a):
            out[column] = (sorted(a, key=str), sorted(b, key=str))
    return out


def compare_rows(rows_a, rows_b, *, check_setup=True, names=("A", "B"), across_geometry=False, across_width=False):
    """The comparison of two typed campaign tables (as :func:`granflow.dem.campaign.read_table` reads them).

    Parameters
    ----------
    rows_a, rows_b : list of dict
        One engine's table each, of the same kind (plane or heap).
    check_setup : bool
        Refuse tables whose protocol differs (footprint, grains, time step, ...): a difference between
        engines is only meaningful for the same set-up. Heap tables that differ only in how long their
        flow ran (:data:`OBSERVATION_COLUMNS`) are compared, the difference named in setup_a and
        setup_b. For heap tables with points in common, only those points' runs are checked (a point
        one table lacks is not compared).
    across_geometry : bool
        Heap tables only: match points by length, width and rate whatever their geometry (the reduced
        heap against the filled box, issue 10's equivalence), leave the geometry's own columns
        (:data:`GEOMETRY_COLUMNS`) out of the set-up check, and judge agreement within 2 sigma with no
        0.5 deg floor (the question is then whether the two set-ups measure the same thing, not whether
        two codes do).
    across_width : bool
        Heap tables only: match points by geometry, length and refill rate per unit width whatever the
        width (W = 5 d against W = 15 d at the same grains/(s d)), agreement within 2 sigma with no floor;
        each side's widths are given (width_a, width_b).

    Returns
    -------
    list of dict
        One per point present in either table, sorted: the point's key (R_nominal, or geometry, length,
        width, rate; across geometries length, width, rate; across widths geometry, length,
        rate_per_width, with each side's widths width_a and width_b), engine_a, engine_b, each side's columns (:data:`SIDE_COLUMNS`, suffixed _a and _b),
        delta = theta_b - theta_a, sigma (combined), tolerance = max(0.5, 2 sigma) and agree
        (|delta| <= tolerance); heap tables add delta_R, sigma_R, tolerance_R = 2 sigma_R and agree_R
        for the vertical thickness. A point missing from one table, or without a result there, has NaN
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
    if across_geometry and kind != "heap":
        raise ValueError("across_geometry compares heap tables; these are stop-angle tables")
    if across_width and kind != "heap":
        raise ValueError("across_width compares heap tables; these are stop-angle tables")
    if across_width and across_geometry:
        raise ValueError("compare across geometries or across widths, not both at once")
    engine_a, engine_b = _engine(rows_a, names[0]), _engine(rows_b, names[1])
    setup = _PLANE_SETUP if kind == "plane" else _HEAP_SETUP
    if across_geometry:
        setup = tuple(c for c in setup if c not in GEOMETRY_COLUMNS)
    key_names = (("R_nominal",) if kind == "plane" else ACROSS_GEOMETRY_POINT if across_geometry
                 else ACROSS_WIDTH_POINT if across_width else HEAP_POINT)
    checked_a, checked_b = rows_a, rows_b
    if kind == "heap":
        # Only the points both tables have are compared, so only their set-ups need agree: a filled
        # box's pile height goes with its length, and a length one table lacks is no difference.
        shared = {_heap_key(r, key_names) for r in rows_a} & {_heap_key(r, key_names) for r in rows_b}
        if shared:
            checked_a = [r for r in rows_a if _heap_key(r, key_names) in shared]
            checked_b = [r for r in rows_b if _heap_key(r, key_names) in shared]
    differ = _setup_differences(checked_a, checked_b, setup)
    # Compared anyway: each side is named by the set-up columns in which they differ (e.g. "dt = 2e-05"),
    # leaving out columns one table lacks (older tables); a name of more than SIDE_NAME_MAX characters
    # falls back to the engines' names (the CSV keeps it whole).
    per_run = PER_RUN["plane" if kind == "plane" else "heap"]
    named = {c: v for c, v in differ.items() if None not in v[0] and None not in v[1] and c not in per_run}
    varied = {side: ", ".join(f"{c} = {'/'.join(map(str, values[i]))}" for c, values in named.items())
              for i, side in enumerate("ab")}
    refused = {c: v for c, v in differ.items() if not (kind == "heap" and c in OBSERVATION_COLUMNS)}
    if check_setup:
        if refused:
            text = "; ".join(f"{c}: {a} vs {b}" for c, (a, b) in refused.items())
            raise ValueError(f"{names[0]} and {names[1]} differ in their set-up ({text}); "
                             f"pass check_setup=False (CLI --any-setup) to compare anyway")
    if kind == "plane":
        side_a, side_b = plane_points(rows_a), plane_points(rows_b)
    else:
        side_a, side_b = heap_points(rows_a, key_names), heap_points(rows_b, key_names)
    floor = 0.0 if across_geometry or across_width else TOLERANCE_FLOOR
    nan_side = dict.fromkeys(SIDE_COLUMNS[kind], math.nan) | {"n_seeds": 0} | (
        {"n_usable": 0, "usable": None} if kind == "heap" else {})
    out = []
    for key in sorted(set(side_a) | set(side_b), key=lambda k: k if kind == "plane" else _sort_key(k)):
        a, b = side_a.get(key, nan_side), side_b.get(key, nan_side)
        row = dict(zip(key_names, key if kind == "heap" else (key,)))
        row |= {"engine_a": engine_a, "engine_b": engine_b}
        if differ:
            row |= {"setup_a": varied["a"], "setup_b": varied["b"]}
        row |= {f"{c}_a": a[c] for c in SIDE_COLUMNS[kind]} | {f"{c}_b": b[c] for c in SIDE_COLUMNS[kind]}
        if across_geometry:
            row |= {"geometry_a": _geometries(rows_a, key, key_names), "geometry_b": _geometries(rows_b, key, key_names)}
        if across_width:
            row |= {"width_a": _widths(rows_a, key, key_names), "width_b": _widths(rows_b, key, key_names)}
        row |= agreement(a["theta"], a["sigma"], b["theta"], b["sigma"], floor=floor)
        if kind == "heap":
            r = agreement(a["R"], a["R_sigma"], b["R"], b["R_sigma"], floor=0.0)
            row |= {"delta_R": r["delta"], "sigma_R": r["sigma"], "tolerance_R": r["tolerance"], "agree_R": r["agree"]}
            # The surface angle, theta_heap's check: far more precise than the interface in a short box.
            f = agreement(a["surface"], a["surface_sigma"], b["surface"], b["surface_sigma"], floor=floor)
            row |= {"delta_surface": f["delta"], "sigma_surface": f["sigma"], "tolerance_surface": f["tolerance"],
                    "agree_surface": f["agree"]}
        out.append(row)
    return out


def _geometries(rows, key, key_names):
    """The geometries of the rows at the point `key`, matched as :func:`_heap_key` matches them."""
    return "+".join(sorted({r.get("geometry") or "box" for r in rows if _heap_key(r, key_names) == key})) or "-"


def _widths(rows, key, key_names):
    return "+".join(f"{w:g}" for w in sorted({float(r["width"]) for r in rows
                                              if _heap_key(r, key_names) == key})) or "-"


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


def compare_tables(path_a, path_b, *, check_setup=True, across_geometry=False, across_width=False):
    """:func:`compare_rows` of two table files (or campaign folders holding one)."""
    path_a, path_b = _table_path(path_a), _table_path(path_b)
    return compare_rows(read_table(path_a), read_table(path_b), check_setup=check_setup,
                        names=(str(path_a), str(path_b)), across_geometry=across_geometry,
                        across_width=across_width)


def columns(rows):
    """The comparison table's columns, in order."""
    kind = "plane" if "R_nominal" in rows[0] else "heap"
    across = kind == "heap" and "geometry" not in rows[0]
    widths = kind == "heap" and "width_a" in rows[0]
    key = (("R_nominal",) if kind == "plane" else ACROSS_GEOMETRY_POINT if across
           else ACROSS_WIDTH_POINT if widths else HEAP_POINT)
    side = SIDE_COLUMNS[kind]
    return (*key, "engine_a", "engine_b", *(("setup_a", "setup_b") if "setup_a" in rows[0] else ()),
            *(("geometry_a", "geometry_b") if across else ()), *(("width_a", "width_b") if widths else ()),
            *(f"{c}_a" for c in side), *(f"{c}_b" for c in side), "delta", "sigma", "tolerance", "agree",
            *(("delta_R", "sigma_R", "tolerance_R", "agree_R", "delta_surface", "sigma_surface",
               "tolerance_surface", "agree_surface") if kind == "heap" else ()))


def _csv_text(rows, fieldnames):
    """Rows as CSV text (empty cells for None)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fieldnames, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    return buffer.getvalue()


def to_csv(rows):
    """The comparison as CSV text (empty cells for None)."""
    return _csv_text(rows, columns(rows))


def _write_pair(out, csv_text, markdown):
    """Write `out`.csv and `out`.md (atomically; a .csv or .md suffix of `out` is dropped); their paths."""
    out = pathlib.Path(out)
    if out.suffix in (".csv", ".md"):
        out = out.with_suffix("")
    paths = out.with_name(out.name + ".csv"), out.with_name(out.name + ".md")
    write_atomic(paths[0], csv_text)
    write_atomic(paths[1], markdown)
    return paths


def _fmt(value, digits=2):
    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.{digits}f}"


def _seeds(row, side):
    """'2 seeds', and for heap points whose runs are not usable (steady runs standing in) that they are not."""
    n = row[f"n_seeds_{side}"]
    text = f"{n} seed" if n == 1 else f"{n} seeds"
    if row.get(f"usable_{side}") is False:
        text += ", none usable"
    return text


def _sides(row, kind):
    """The two sides' names: engines; geometries when a heap comparison is across geometries; the set-up
    columns in which they differ when one engine's tables of two set-ups are compared (--any-setup)."""
    if kind == "heap" and "geometry_a" in row:
        a, b = row["geometry_a"], row["geometry_b"]
    elif kind == "heap" and "width_a" in row:
        a, b = f"W = {row['width_a']} d", f"W = {row['width_b']} d"
    elif row.get("setup_a") and max(len(row["setup_a"]), len(row["setup_b"])) <= SIDE_NAME_MAX:
        a, b = row["setup_a"], row["setup_b"]
        if row["engine_a"] != row["engine_b"]:
            a, b = f"{row['engine_a']}, {a}", f"{row['engine_b']}, {b}"
    else:
        a, b = row["engine_a"], row["engine_b"]
    return (f"{a} (A)", f"{b} (B)") if a == b else (a, b)


def to_markdown(rows):
    """The comparison as a Markdown table, with a closing line counting the points that agree."""
    kind = "plane" if "R_nominal" in rows[0] else "heap"
    across = kind == "heap" and "geometry_a" in rows[0]
    widths = kind == "heap" and "width_a" in rows[0]
    # The sides' names from a point both tables have: a point missing on one side has no geometry or
    # width there ("-").
    a, b = _sides(next((r for r in rows if r["agree"] is not None), rows[0]), kind)
    floor = "2σ" if across or widths else f"max({TOLERANCE_FLOOR:g}°, {SIGMAS:g}σ)"
    angle = "θ_stop" if kind == "plane" else "θ_heap"
    point = ("R [d]" if kind == "plane" else "L [d], W [d], Q [grains/s]" if across
             else "geometry, L [d], Q/W [grains/(s d)]" if widths else "geometry, L [d], W [d], Q [grains/s]")
    head = f"| {point} | {angle} {a} [deg] | {angle} {b} [deg] | Δ = {b} − {a} [deg] | σ [deg] | {floor} [deg] | agree |"
    rule = "|---|---|---|---|---|---|---|"
    if kind == "heap":
        head += (f" R {a} [d] | R {b} [d] | ΔR [d] | 2σ_R [d] | agree R | surface {a} [deg] | surface {b} [deg] | "
                 f"Δ surface [deg] | agree surface |")
        rule += "---|---|---|---|---|---|---|---|---|"
    lines = [head, rule]
    verdicts = {True: "yes", False: "**no**", None: "missing"}
    for row in rows:
        if kind == "plane":
            key = _fmt(row["R_nominal"], 0)
        else:
            numbers = ("length", "rate_per_width") if widths else ("length", "width", "rate")
            key = ", ".join(([row["geometry"]] if not across else []) + [_fmt(row[c], 0) for c in numbers])
        sides = [f"{_fmt(row[f'theta_{s}'])} ± {_fmt(row[f'sigma_{s}'])} ({_seeds(row, s)})" for s in "ab"]
        line = (f"| {key} | {sides[0]} | {sides[1]} | {_fmt(row['delta'])} | {_fmt(row['sigma'])} | "
                f"{_fmt(row['tolerance'])} | {verdicts[row['agree']]} |")
        if kind == "heap":
            line += (f" {_fmt(row['R_a'])} ± {_fmt(row['R_sigma_a'])} | {_fmt(row['R_b'])} ± {_fmt(row['R_sigma_b'])} | "
                     f"{_fmt(row['delta_R'])} | {_fmt(row['tolerance_R'])} | {verdicts[row['agree_R']]} |"
                     f" {_fmt(row['surface_a'])} ± {_fmt(row['surface_sigma_a'])} | {_fmt(row['surface_b'])} ± "
                     f"{_fmt(row['surface_sigma_b'])} | {_fmt(row['delta_surface'])} | {verdicts[row['agree_surface']]} |")
        lines.append(line)
    compared = [r for r in rows if r["agree"] is not None]
    lines.append("")
    what = ("θ_heap is the interface angle, the surface angle its check (same tolerance); R is the vertical "
            "thickness; " if kind == "heap" else "")
    lines.append(f"{sum(r['agree'] for r in compared)} of {len(compared)} compared points agree within "
                 f"{floor}; {len(rows) - len(compared)} not compared (missing on one side). {what}± is the "
                 f"standard error of the mean over seeds (granflow.dem.compare).")
    return "\n".join(lines) + "\n"


def write_comparison(rows, out):
    """Write `out`.csv and `out`.md (atomically); returns their paths."""
    return _write_pair(out, to_csv(rows), to_markdown(rows))


# --------------------------------------------------------------------------------------------------
# The hysteresis test (issue 10): one heap point approached from the erosion side and from deposition.

#: Set-up columns in which the two approaches differ by design (the start), left out of the set-up check.
APPROACH_COLUMNS = ("initial_angle", "pile_height")
#: The gap is called significant above this many combined standard errors. [-]
HYSTERESIS_SIGMAS = 2.0


def _initial_angles(rows):
    return sorted({float(r["initial_angle"]) for r in rows if _finite(r.get("initial_angle"))})


def hysteresis_rows(rows_above, rows_below, *, params=None, check_setup=True, names=("above", "below")):
    """Steady heap angles reached from above and from below, point by point, and their gap.

    If there are two angles (the paper), a heap built steep settles at the erosion limit theta_ero(R)
    and one built shallow, whose grains deposit until the flow passes, at the sedimentation limit
    theta_sed(R): the gap is about theta_ero - theta_sed. With one neutral angle (BCRE) both approaches
    meet and the gap is zero within its error.

    Parameters
    ----------
    rows_above, rows_below : list of dict
        Typed heap tables (:func:`granflow.dem.campaign.read_table`) of the same set-up but for the
        initial surface angle: above (steeper than the heap angle), below (shallower).
    params : ModelParameters, optional
        Where given, each point carries the model's theta_sed and theta_ero at the points' mean vertical
        thickness, to set the gap against.
    check_setup : bool
        Refuse tables whose set-ups differ in anything but the start (:data:`APPROACH_COLUMNS`).

    Returns
    -------
    list of dict
        Per point (geometry, length, width, rate): initial angles, each side's theta, sigma, R,
        R_sigma, n_seeds and n_usable (suffixed _above, _below), gap = theta_above - theta_below, its
        combined sigma, significance = gap / sigma, two_angles (gap > 2 sigma; None where a side is
        missing, or the gap's sigma 0: no error known), the same for the surface angle (surface_above,
        surface_below, surface_gap, surface_sigma, surface_significance: the check, no verdict), the gaps
        at equal thickness where each side has two rates or more (R_equal, gap_equal_R,
        surface_gap_equal_R, slope_above, slope_below: :func:`_at_equal_thickness`), and with params theta_sed, theta_ero at R = the
        mean of both sides' R. A gap below -2 sigma (from below settling higher) is two_angles False;
        :func:`hysteresis_markdown` calls it reversed. [deg, d]

    Raises
    ------
    ValueError
        Not heap tables, set-ups that differ, or an 'above' table whose initial angle is not steeper
        than the 'below' table's.
    """
    for rows, name in ((rows_above, names[0]), (rows_below, names[1])):
        if table_kind(rows, name) != "heap":
            raise ValueError(f"{name} is a stop-angle table; the hysteresis test compares heap tables")
    if check_setup:
        setup = tuple(c for c in _HEAP_SETUP if c not in APPROACH_COLUMNS)
        differ = _setup_differences(rows_above, rows_below, setup)
        if differ:
            text = "; ".join(f"{c}: {a} vs {b}" for c, (a, b) in differ.items())
            raise ValueError(f"{names[0]} and {names[1]} differ in more than their start ({text})")
    start_above, start_below = _initial_angles(rows_above), _initial_angles(rows_below)
    if start_above and start_below and not min(start_above) > max(start_below):
        raise ValueError(f"{names[0]} starts at {start_above} deg, not steeper than {names[1]} at {start_below} deg")
    above, below = heap_points(rows_above), heap_points(rows_below)
    nan_side = dict.fromkeys(SIDE_COLUMNS["heap"], math.nan) | {"n_seeds": 0, "n_usable": 0, "usable": None}
    out = []
    for key in sorted(set(above) | set(below), key=lambda k: tuple(map(str, k))):
        a, b = above.get(key, nan_side), below.get(key, nan_side)
        row = dict(zip(HEAP_POINT, key)) | {"initial_angle_above": max(start_above, default=math.nan),
                                            "initial_angle_below": min(start_below, default=math.nan)}
        row |= {f"{c}_above": a[c] for c in SIDE_COLUMNS["heap"]} | {f"{c}_below": b[c] for c in SIDE_COLUMNS["heap"]}
        gap = agreement(b["theta"], b["sigma"], a["theta"], a["sigma"], floor=0.0, sigmas=HYSTERESIS_SIGMAS)
        known = gap["agree"] is not None and gap["sigma"] > 0.0  # a gap with no error known is no verdict
        row |= {"gap": gap["delta"], "sigma": gap["sigma"],
                "significance": gap["delta"] / gap["sigma"] if known else math.nan,
                "two_angles": bool(gap["delta"] > HYSTERESIS_SIGMAS * gap["sigma"]) if known else None}
        # The surface angle, theta_heap's check (parallel to the interface in a steady heap): the same gap,
        # measured far more precisely than the interface's in a box of this length.
        surface = agreement(b["surface"], b["surface_sigma"], a["surface"], a["surface_sigma"], floor=0.0)
        row |= {"surface_gap": surface["delta"], "surface_sigma": surface["sigma"],
                "surface_significance": (surface["delta"] / surface["sigma"]
                                         if surface["agree"] is not None and surface["sigma"] > 0 else math.nan)}
        row |= _at_equal_thickness(key, a, b, above, below)
        if params is not None:
            from granflow.angles import critical_angles

            radii = [r for r in (a["R"], b["R"]) if math.isfinite(r)]
            radius = sum(radii) / len(radii) if radii else math.nan
            sed, ero = critical_angles(radius, params) if radii else (math.nan, math.nan)
            row |= {"R_model": radius, "theta_sed": float(sed), "theta_ero": float(ero)}
        out.append(row)
    return out


def _slopes(points, key):
    """d theta / d R and d surface / d R of one approach at one (geometry, length, width), fitted through
    its points at every rate (NaN with fewer than two rates of finite theta and R). [deg/d]"""
    same = [p for k, p in points.items() if k[:3] == key[:3] and _finite(p["R"]) and _finite(p["theta"])]
    if len({round(p["R"], 9) for p in same}) < 2:
        return math.nan, math.nan
    radius = [p["R"] for p in same]
    theta = np.polyfit(radius, [p["theta"] for p in same], 1)[0]
    with_surface = [p for p in same if _finite(p["surface"])]
    surface = (np.polyfit([p["R"] for p in with_surface], [p["surface"] for p in with_surface], 1)[0]
               if len({round(p["R"], 9) for p in with_surface}) >= 2 else math.nan)
    return float(theta), float(surface)


def _at_equal_thickness(key, a, b, above, below):
    """The gap at one thickness: both approaches' angles moved along their own theta(R) to the mean of
    their R (the two seldom reach the same R at the same Q). Needs two rates or more on each side;
    NaN otherwise. The slopes' own errors are not propagated: the gap keeps the equal-Q sigma. [deg, d]"""
    out = {"R_equal": math.nan, "gap_equal_R": math.nan, "surface_gap_equal_R": math.nan,
           "slope_above": math.nan, "slope_below": math.nan}
    if not (_finite(a["R"]) and _finite(b["R"])):
        return out
    (slope_a, surf_a), (slope_b, surf_b) = _slopes(above, key), _slopes(below, key)
    radius = 0.5 * (a["R"] + b["R"])
    out |= {"R_equal": radius, "slope_above": slope_a, "slope_below": slope_b}
    if _finite(slope_a) and _finite(slope_b):
        out["gap_equal_R"] = (a["theta"] + slope_a * (radius - a["R"])) - (b["theta"] + slope_b * (radius - b["R"]))
    if _finite(surf_a) and _finite(surf_b):
        out["surface_gap_equal_R"] = ((a["surface"] + surf_a * (radius - a["R"]))
                                      - (b["surface"] + surf_b * (radius - b["R"])))
    return out


def hysteresis_markdown(rows):
    """The hysteresis test as a Markdown table, with a line saying which picture each point supports."""
    model = "theta_sed" in rows[0]
    equal = any(_finite(r.get("gap_equal_R")) for r in rows)
    head = ("| geometry, L [d], W [d], Q [grains/s] | from above: start, θ [deg], R [d] | from below: start, θ [deg], "
            "R [d] | gap [deg] | gap / σ | verdict | surfaces: above, below, gap [deg] |"
            + (" at equal R: R, gap, surfaces' gap [d, deg] |" if equal else "")
            + (" model at R: θ_sed, θ_ero [deg] |" if model else ""))
    lines = [head, "|---|---|---|---|---|---|---|" + ("---|" if equal else "") + ("---|" if model else "")]
    for row in rows:
        key = f"{row['geometry']}, {_fmt(row['length'], 0)}, {_fmt(row['width'], 0)}, {_fmt(row['rate'], 0)}"
        sides = [f"{_fmt(row[f'initial_angle_{s}'], 0)}°, {_fmt(row[f'theta_{s}'])} ± {_fmt(row[f'sigma_{s}'])}, "
                 f"{_fmt(row[f'R_{s}'])} ({_seeds(row, s)})" for s in ("above", "below")]
        if row["two_angles"] is None:
            verdict = "missing" if not math.isfinite(row["gap"]) else "no error known"
        elif not row["two_angles"] and row["gap"] < -HYSTERESIS_SIGMAS * row["sigma"]:
            verdict = "reversed (below settles higher)"
        else:
            verdict = "two angles" if row["two_angles"] else "one angle (within 2σ)"
        line = (f"| {key} | {sides[0]} | {sides[1]} | {_fmt(row['gap'])} ± {_fmt(row['sigma'])} | "
                f"{_fmt(row['significance'], 1)} | {verdict} | {_fmt(row['surface_above'])}, "
                f"{_fmt(row['surface_below'])}, {_fmt(row['surface_gap'])} ± {_fmt(row['surface_sigma'])} |")
        if equal:
            line += (f" {_fmt(row['R_equal'])}, {_fmt(row['gap_equal_R'])}, {_fmt(row['surface_gap_equal_R'])} |")
        if model:
            line += f" {_fmt(row['theta_sed'])}, {_fmt(row['theta_ero'])} |"
        lines.append(line)
    lines.append("")
    lines.append(f"gap = θ(from above) − θ(from below) of θ_heap, the interface angle, ± its combined standard error "
                 f"over seeds; 'two angles' where gap > {HYSTERESIS_SIGMAS:g}σ. The surfaces' gap is its check (the "
                 f"two are parallel in a steady heap), with no verdict of its own. R is vertical. Two angles predict "
                 f"a gap near θ_ero − θ_sed, one neutral angle (BCRE) none (granflow.dem.compare.hysteresis_rows)."
                 + (" At equal R: each approach's angles moved along its own θ(R), fitted over its rates, to the "
                    "mean of the two R; the gap keeps the equal-Q σ." if equal else ""))
    return "\n".join(lines) + "\n"


def write_hysteresis(rows, out):
    """Write `out`.csv and `out`.md (atomically); returns their paths."""
    return _write_pair(out, _csv_text(rows, list(rows[0])), hysteresis_markdown(rows))
