"""The main job: regenerate the paper's model figures, tables and the report into one folder.

Two steps. :func:`collect` reads the committed DEM results and builds everything that needs
computing, the confrontation's fits included, into one :class:`PaperResults`. :func:`reproduce`
receives those results and only draws and writes them: each product is a function
``build(results) -> {file name: Figure or text}`` in PRODUCTS (an empty dict: skipped, for want of
DEM data), so adding a figure is adding one function, and a test can read a figure's data before it
is written.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import pathlib
import time

import numpy as np
from matplotlib.figure import Figure

from granflow import __version__, plotting
from granflow.units import vertical_thickness
from granflow.angles import large_thickness_limits
from granflow.constants import PHI_SOL_BAND
from granflow.parameters import DEFAULT_PARAMETERS
from granflow.tables import angle_table, to_text

#: The inclined-plane campaigns that can stand on Fig. 3 and in the report, in order of preference: the
#: converged stop angle of issue 11 once its campaign is complete, else the shipped one-bisection table.
PLANE_CAMPAIGNS = ("dem/issue11/converged-20x10", "dem/plane-20x10")
PLANE_CAMPAIGN = PLANE_CAMPAIGNS[-1]
#: The run whose flowing state is Fig. 2 (bottom).
PLANE_SNAPSHOT = "dem/plane-20x10/snapshot_R10.dump.gz"

#: Heap campaigns: flow rates at one box length, and the box-length study at one rate.
HEAP_RATES = "dem/heap-rates"
HEAP_LENGTHS = "dem/heap-lengths"
#: Every campaign whose runs at HEAP_STUDY_RATE go on Fig. S2, per (geometry, length, width, seed) the
#: later folder's run: the box-length study's own L = 120 d heaps (bed 18 d, frozen below 18 d) stand in
#: place of the hysteresis test's from above, the later folder; its longer heaps run with the straight
#: freeze line (heap-wedge-lengths-linear, the same set-up otherwise). Absent folders are skipped.
HEAP_LENGTH_CAMPAIGNS = (HEAP_LENGTHS, HEAP_RATES, "dem/heap-fullbox", "dem/heap-wedge-equivalence",
                         "dem/heap-hysteresis-above", "dem/heap-wedge-lengths", "dem/heap-wedge-lengths-linear")
#: The DEM hysteresis test's campaign pairs (from above, from below), each folder's usable runs at
#: equal (geometry, L, W, Q): the L = 60 d pilot, then the test at L >= 120 d. Absent pairs are skipped.
HYSTERESIS_PAIRS = (("dem/heap-wedge-equivalence", "dem/heap-hysteresis-pilot-below"),
                    ("dem/heap-hysteresis-above", "dem/heap-hysteresis-below"))
#: Heap campaigns whose usable runs can be Fig. 3's and the report's DEM heap points, in order of
#: preference: theta_heap(R) at a saturated box length (issue 10; in progress, used since its seed 1
#: runs at 1800, 2500, 3500 and 5000 grains/s; its two lowest rates intermittent), the hysteresis
#: test's heaps approached from above at L = 120 d, the round-1 boxes at L = 45 d. The first with usable runs at two rates or more is used.
HEAP_POINT_CAMPAIGNS = ("dem/heap-saturated-rates", "dem/heap-hysteresis-above", HEAP_RATES)
#: The width test's campaign pairs (narrow, wide): the heap at the saturated length W = 5 d against W = 15 d,
#: matched by refill rate per unit width (issue 10), both with 5 s of flow (a 15 d heap with the θ_heap(R)
#: campaign's 8 s would outlast a 3 h session: bench_heap.py's "wide" variant). Absent pairs are skipped.
WIDTH_PAIRS = (("dem/heap-width-5", "dem/heap-width-15"),)
HEAP_STUDY_LENGTH = 45.0
HEAP_STUDY_RATE = 2000.0
HEAP_SNAPSHOT = "dem/heap-rates/snapshot_L45-Q2000.dump.gz"
#: Top of the heap snapshot's colour scale: the surface flow, not the refill grains falling onto it. [m/s]
HEAP_SNAPSHOT_VMAX = 0.25

#: Thickness grid of the shipped angle table. [grain diameters]
TABLE_THICKNESSES = np.concatenate([np.arange(0.5, 10.0, 0.5), np.arange(10.0, 31.0, 2.0), [50.0, 100.0]])
#: Thicknesses at which fitted curves are drawn on Fig. 3. [grain diameters]
FIT_CURVE_THICKNESSES = np.linspace(0.3, 30.0, 300)


# --------------------------------------------------------------------------------------------------
# Step 1: the results


@dataclasses.dataclass(frozen=True)
class PaperResults:
    """Everything the products draw: the parameters, the DEM results read back, and the confrontation.

    Attributes
    ----------
    params : ModelParameters
        The parameters every model curve and the report use.
    data_dir : pathlib.Path
    plane_summary : list of dict or None
        The plane campaign, one row per thickness (:func:`granflow.dem.campaign.summarize`).
    heap_rates, heap_lengths : list of dict
        Rows of the heap campaign whose points stand on Fig. 3 and in the report (:func:`heap_point_campaign`)
        and of the box-length study (empty where absent).
    heap_profile : dict or None
        Velocity profile (depth, velocity, counts) of the study heap run, its recorded R, and the
        crossover construction that gives R (:func:`heap_crossover`); None where absent or unsteady.
    plane_frame, heap_frame : dict or None
        The last frame of each snapshot dump (columns by name).
    confrontation : granflow.report.Confrontation
    continuum : granflow.continuum.figures.ContinuumResults or None
        The depth-averaged model's heap hysteresis at the DEM fluxes, the DEM points from above and
        below, and the opened box's transients (None where collect was told to leave it out).
    hysteresis_runs : tuple of dict
        The hysteresis test's runs, each with its surface angle over time (:func:`hysteresis_runs`).
    length_series : tuple of dict
        The box-length study's runs at its longest reduced heap, each with its surface angle over time
        (:func:`length_study_series`).
    """

    params: object
    data_dir: pathlib.Path
    plane_summary: list | None
    heap_rates: list
    heap_lengths: list
    heap_profile: dict | None
    plane_frame: dict | None
    heap_frame: dict | None
    confrontation: object
    continuum: object = None
    hysteresis_runs: tuple = ()
    length_series: tuple = ()


def _read_table(path):
    from granflow.dem.campaign import read_table

    return read_table(path) if path.exists() else []


def _length_study_rows(data_dir):
    """The runs of :data:`HEAP_LENGTH_CAMPAIGNS` at HEAP_STUDY_RATE, one per (geometry, length, width,
    seed): a run shipped in two folders (the same set-up and seed) counts once, as the later folder has it."""
    from granflow.dem.campaign import HEAP_CSV_NAME

    runs = {}
    for folder in HEAP_LENGTH_CAMPAIGNS:
        for row in _read_table(data_dir / folder / HEAP_CSV_NAME):
            if float(row["rate"]) == HEAP_STUDY_RATE:
                key = (row.get("geometry") or "box", float(row["length"]), float(row["width"]), int(row["seed"]))
                runs[key] = row | {"campaign": folder}
    return [runs[k] for k in sorted(runs)]


def box_length_points(rows):
    """Fig. S2's points: per (geometry, length), theta_heap (the interface angle) and the surface angle,
    means over seeds with their standard errors (seed spread / sqrt(n), floored by the runs' own errors
    as :func:`granflow.dem.compare.heap_points` does). [deg, d]

    A point is the mean of its usable runs (:func:`granflow.report.usable_heap_rows`) and has usable
    True; where none is usable, of its steady runs, with usable False (drawn apart, never fitted).
    """
    from granflow import report

    usable = {id(r) for r in report.usable_heap_rows(rows)}
    groups = {}
    for r in rows:
        if r["steady"] is True and math.isfinite(report.heap_theta(r)):
            groups.setdefault((r.get("geometry") or "box", float(r["length"])), []).append(r)
    points = []
    for (geometry, length), group in sorted(groups.items()):
        good = [r for r in group if id(r) in usable]
        used = good or group
        point = {"geometry": geometry, "length": length, "n_seeds": len(used), "usable": bool(good)}
        for key, value, error in (("theta", report.heap_theta, lambda r: r.get("theta_interface_err")),
                                  ("surface", lambda r: r["theta_surface"], lambda r: r.get("theta_surface_std"))):
            v = np.array([float(value(r)) for r in used])
            e = np.nan_to_num(np.array([float(error(r) if error(r) is not None else 0.0) for r in used]))
            spread = float(np.std(v, ddof=1)) if len(v) > 1 else 0.0
            point[key] = float(v.mean())
            point[f"{key}_err"] = math.sqrt(spread ** 2 / len(v) + float(np.sum(e ** 2)) / len(v) ** 2)
        points.append(point)
    return points


def length_study_series(data_dir, rows):
    """The surface angle over time of the box-length study's runs at its longest reduced heap with a
    steady run: how long each was watched against how the heap moves (a long heap breathes).

    Parameters
    ----------
    data_dir : path-like
        The data folder the rows' campaigns (their ``campaign`` entry) lie under.
    rows : list of dict
        :func:`_length_study_rows`.

    Returns
    -------
    tuple of dict
        Per run, by seed: campaign, length [d], seed, flow_time [s] (None where its result does not
        say), times [s], angles [deg] (the surface angle per frame), steady_start [s], theta_surface
        [deg] (its steady window's), usable. A row without a campaign or a finite steady window, and a
        run whose result file is gone or holds no series, are left out.
    """
    from granflow import report

    steady = [r for r in rows if (r.get("geometry") or "box") == "wedge" and r.get("steady") is True
              and r.get("campaign")
              and all(math.isfinite(report._number(r.get(k))) for k in ("length", "steady_start", "theta_surface"))]
    if not steady:
        return ()
    longest = max(float(r["length"]) for r in steady)
    usable = {id(r) for r in report.usable_heap_rows(steady)}
    out = []
    for row in sorted((r for r in steady if float(r["length"]) == longest), key=lambda r: int(r["seed"])):
        wanted = ("wedge", longest, float(row["width"]), float(row["rate"]), int(row["seed"]))
        for r, point in _series_results(pathlib.Path(data_dir) / row["campaign"]):
            if point == wanted:
                flow = report._number((r.get("setup") or {}).get("flow_time"))
                out.append({"campaign": row["campaign"], "length": longest, "seed": int(row["seed"]),
                            "flow_time": flow if math.isfinite(flow) else None, "times": r["times"],
                            "angles": r["surface_angles"], "steady_start": float(row["steady_start"]),
                            "theta_surface": float(row["theta_surface"]), "usable": id(row) in usable})
                break
    return tuple(out)


def _series_results(folder):
    """Each heap result in folder/results (by name) that holds a surface-angle series, times and
    surface_angles of one length, with its point and seed ((geometry, length, width, rate, seed):
    :func:`_point_of`); a file that does not read, or has no such series, is left out."""
    for path in sorted((pathlib.Path(folder) / "results").glob("*.json")):
        try:
            r = json.loads(path.read_text())
            point = (*_point_of(r), int(r["seed"]))
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError):
            continue
        times, angles = r.get("times"), r.get("surface_angles")
        if isinstance(times, list) and isinstance(angles, list) and times and len(times) == len(angles):
            yield r, point


def datasets(plane_summary, heap_rows, plane_source=PLANE_CAMPAIGN, heap_source=HEAP_RATES):
    """The data the paper's Fig. 3 confronts: this project's DEM (the campaign folders named in each
    point's source) and the published stop law."""
    from granflow import measurements, report

    out = {}
    if plane_summary:
        out["DEM plane"] = report.plane_measurements(plane_summary, source=f"granflow DEM, inclined plane, {plane_source}")
    heap = report.heap_measurements(heap_rows, source=f"granflow DEM, heap, {heap_source}")
    if heap is not None:
        out["DEM heap"] = heap
    out["Forterre & Pouliquen 2003 law"] = measurements.sample_stop_law(report.LAW_THICKNESSES)
    return out


def _used_bins(counts, min_share=0.25):
    """The bins flowing_thickness keeps: at least `min_share` of the median count (not the partly
    filled surface bins)."""
    c = np.asarray(counts, dtype=float)
    return c >= min_share * np.median(c[c > 0]) if np.any(c > 0) else np.zeros(len(c), bool)


def heap_crossover(profile):
    """The crossover construction of one heap velocity profile: the flowing thickness R, the depth and
    velocity of the steepest point the tangent is drawn at, the inflection point (NaN if none), and
    which bins were used.

    R and the tangent's top are recomputed from the recorded profile by
    :func:`granflow.dem.analysis.flowing_thickness`.
    """
    from granflow.dem import analysis

    d, v, c = (np.asarray(profile[k], dtype=float) for k in ("depth", "velocity", "counts"))
    layer = dict(analysis.flowing_thickness(d, v, c))
    used = _used_bins(c) & np.isfinite(d) & np.isfinite(v)
    layer["used"] = used
    return layer


def _heap_profile(data_dir):
    path = data_dir / HEAP_RATES / "results" / f"L{HEAP_STUDY_LENGTH:g}-Q{HEAP_STUDY_RATE:g}-s1.json"
    if not path.exists():
        return None
    result = json.loads(path.read_text())
    if result.get("steady") is not True:
        return None
    prof = result["profile"]
    return {"depth": np.array(prof["depth"], float), "velocity": np.array(prof["velocity"], float),
            "counts": np.array(prof["counts"], float), "R": float(result["R"]), "key": result.get("key", path.stem),
            "crossover": heap_crossover(prof)}


def plane_campaign(data_dir):
    """The first of :data:`PLANE_CAMPAIGNS` under `data_dir` whose table holds every run its campaign.json
    asks for (a campaign committed half-way stands in for nothing); the last one otherwise."""
    from granflow.dem.campaign import CSV_NAME

    for folder in PLANE_CAMPAIGNS[:-1]:
        try:
            asked = json.loads((data_dir / folder / "campaign.json").read_text())
            runs = {(float(r), int(s)) for r in asked["thicknesses"] for s in asked["seeds"]}
        except (OSError, ValueError, KeyError, TypeError):
            continue
        done = {(float(r["R_nominal"]), int(r["seed"])) for r in _read_table(data_dir / folder / CSV_NAME)}
        if runs and runs <= done:
            return folder
    return PLANE_CAMPAIGNS[-1]


def heap_point_campaign(data_dir):
    """The first of :data:`HEAP_POINT_CAMPAIGNS` under `data_dir` with usable runs at two rates or more
    (the last one otherwise), and its rows."""
    from granflow import report
    from granflow.dem.campaign import HEAP_CSV_NAME

    for folder in HEAP_POINT_CAMPAIGNS[:-1]:
        rows = _read_table(data_dir / folder / HEAP_CSV_NAME)
        if len({float(r["rate"]) for r in report.usable_heap_rows(rows)}) >= 2:
            return folder, rows
    return HEAP_POINT_CAMPAIGNS[-1], _read_table(data_dir / HEAP_POINT_CAMPAIGNS[-1] / HEAP_CSV_NAME)


def _paired_tests(data_dir, pairs, test, kept, label, log):
    """Rows of `test` (rows_a, rows_b, names -> list of dict) on each pair of heap campaigns present under
    `data_dir`, each with a ``source`` ("a + b"); rows for which kept(row) is False are left out. A pair
    the test refuses (ValueError) is skipped with a line to `log`, tagged with `label`."""
    from granflow.dem.campaign import HEAP_CSV_NAME

    out = []
    for a, b in pairs:
        rows_a = _read_table(data_dir / a / HEAP_CSV_NAME)
        rows_b = _read_table(data_dir / b / HEAP_CSV_NAME)
        if not (rows_a and rows_b):
            continue
        try:
            rows = test(rows_a, rows_b, (a, b))
        except ValueError as exc:
            log(f"[{label}] {a} + {b} left out: {exc}")
            continue
        out += [r | {"source": f"{a} + {b}"} for r in rows if kept(r)]
    return out


def hysteresis_test(data_dir, params, log=print):
    """Rows of the DEM hysteresis test over :data:`HYSTERESIS_PAIRS` present under `data_dir`, each with
    a ``source`` ("above + below"); points lacking a side are left out. A pair the test refuses (set-ups
    that differ in more than their start, starts the wrong way round) is skipped with a line to `log`."""
    from granflow.dem.compare import hysteresis_rows

    return _paired_tests(data_dir, HYSTERESIS_PAIRS,
                         lambda a, b, names: hysteresis_rows(a, b, params=params, names=names),
                         lambda r: r["two_angles"] is not None, "hysteresis", log)


def width_test(data_dir, log=print):
    """Rows of the width test over :data:`WIDTH_PAIRS` present under `data_dir`
    (:func:`granflow.dem.compare.compare_rows` across widths), each with a ``source`` ("narrow + wide");
    points lacking a side are left out. A pair whose set-ups differ in more than the width is skipped
    with a line to `log`."""
    from granflow.dem.compare import compare_rows

    return _paired_tests(data_dir, WIDTH_PAIRS,
                         lambda a, b, names: compare_rows(a, b, names=names, across_width=True),
                         lambda r: r["agree"] is not None, "width", log)


def width_pending(data_dir):
    """Sentences for the pairs of :data:`WIDTH_PAIRS` of which `data_dir` holds one side and not the
    other, so that the report says the width test has not run there instead of leaving it out."""
    from granflow.dem.campaign import HEAP_CSV_NAME

    out = []
    for pair in WIDTH_PAIRS:
        runs = {folder: len(_read_table(data_dir / folder / HEAP_CSV_NAME)) for folder in pair}
        have = [folder for folder in pair if runs[folder]]
        if len(have) == 1:
            (absent,) = [folder for folder in pair if not runs[folder]]
            n = runs[have[0]]
            out.append(f"The width test has not run: {absent} has no finished run yet, "
                       f"{have[0]} has {n} finished run{'s' if n > 1 else ''}.")
    return out


def _point_of(result):
    """A heap result's point, as the hysteresis test keys it: (geometry, length, width, rate)."""
    return ((result.get("setup") or {}).get("geometry", "box"), float(result["length"]), float(result["width"]),
            float(result["rate"]))


def hysteresis_runs(data_dir):
    """Every run of :data:`HYSTERESIS_PAIRS` at a point both sides' tables have: its surface angle over time.

    Only runs in their folder's table count (a run still being gathered is not drawn before it is in the
    test's table). Returns a tuple of dict: side ("above", "below"), source (folder), point (geometry,
    length, width, rate), length [d], rate [grains/s], seed, times [s], angles [deg], steady_start [s]
    (None where never steady), usable.
    """
    from granflow.dem.campaign import HEAP_CSV_NAME

    out = []
    for pair in HYSTERESIS_PAIRS:
        sides = {}
        for side, folder in zip(("above", "below"), pair):
            tabled = {(r.get("geometry") or "box", float(r["length"]), float(r["width"]), float(r["rate"]), int(r["seed"]))
                      for r in _read_table(data_dir / folder / HEAP_CSV_NAME)}
            sides[side] = []
            for r, point in _series_results(data_dir / folder):
                if point not in tabled:
                    continue
                sides[side].append({
                    "side": side, "source": folder, "point": point[:4], "length": float(r["length"]),
                    "rate": float(r["rate"]), "seed": int(r["seed"]), "times": r["times"], "angles": r["surface_angles"],
                    "steady_start": r.get("steady_start") if r.get("steady") is True else None,
                    "usable": r.get("usable") is True})
        both = {r["point"] for r in sides["above"]} & {r["point"] for r in sides["below"]}
        out += [r | {"source_pair": " + ".join(pair)} for side in ("above", "below") for r in sides[side]
                if r["point"] in both]
    return tuple(out)


def _last_frame(path):
    from granflow.dem.parsers import parse_dump

    return parse_dump(path)[-1]["columns"] if path.exists() else None


def collect(data_dir=None, params=DEFAULT_PARAMETERS, *, bootstrap=200, log=print, continuum=True):
    """Read the DEM results under `data_dir` and compute what the products need, fits included.

    Parameters
    ----------
    data_dir : path, optional
        Folder holding ``dem/`` (the committed campaigns); campaigns missing there are simply absent.
        Default: :func:`granflow.datapath.data_dir` (``$GRANFLOW_DATA``, else the source checkout's
        ``data/``), which raises DataNotFoundError rather than let every DEM product be skipped.
    params : ModelParameters
        The parameters used for every model curve and by the report.
    bootstrap : int
        Bootstrap refits per fit in the confrontation.
    log : callable
        Gets one line saying what was read and how long the fits took (and one for the continuum runs).
    continuum : bool
        Run the depth-averaged model for the continuum-vs-DEM figure (a few seconds).

    Returns
    -------
    PaperResults
    """
    from granflow import report
    from granflow.dem.campaign import CSV_NAME, HEAP_CSV_NAME, summarize

    if data_dir is None:
        from granflow.datapath import data_dir as default_data_dir

        data_dir = default_data_dir()
    data_dir = pathlib.Path(data_dir)
    plane_folder = plane_campaign(data_dir)
    plane_rows = _read_table(data_dir / plane_folder / CSV_NAME)
    plane_summary = summarize(plane_rows) if plane_rows else None
    heap_folder, heap_rates = heap_point_campaign(data_dir)
    heap_lengths = _length_study_rows(data_dir)
    start = time.perf_counter()
    data = datasets(plane_summary, heap_rates, plane_source=plane_folder, heap_source=heap_folder)
    confrontation = report.confront(data, params, bootstrap=bootstrap,
                                    hysteresis=hysteresis_test(data_dir, params, log=log),
                                    box_length=box_length_points(heap_lengths),
                                    width=width_test(data_dir, log=log), width_pending=width_pending(data_dir))
    log(f"[fits] {', '.join(f'{k} ({len(v)} points)' for k, v in data.items())} from {data_dir}: "
        f"{len(confrontation.fits)} fits, {bootstrap} bootstrap refits each ({time.perf_counter() - start:.1f} s)")
    return PaperResults(params=params, data_dir=data_dir, plane_summary=plane_summary, heap_rates=heap_rates,
                        heap_lengths=heap_lengths, heap_profile=_heap_profile(data_dir),
                        plane_frame=_last_frame(data_dir / PLANE_SNAPSHOT),
                        heap_frame=_last_frame(data_dir / HEAP_SNAPSHOT), confrontation=confrontation,
                        continuum=_continuum(data_dir, params, log) if continuum else None,
                        hysteresis_runs=hysteresis_runs(data_dir),
                        length_series=length_study_series(data_dir, heap_lengths))


def _continuum(data_dir, params, log):
    """The continuum model's heap hysteresis and transients at the DEM's fluxes (granflow.continuum)."""
    from granflow.continuum.figures import continuum_results

    start = time.perf_counter()
    out = continuum_results(params, data_dir)
    sides = [f"{side} ({out.dem_points[side + '_source']})" for side in ("above", "below") if out.dem_points[side]]
    log(f"[continuum] heap hysteresis at {len(out.hysteresis['flux'])} fluxes, two angles and one, "
        f"{len(out.transients)} transients; DEM points from {', '.join(sides) or 'nowhere'} "
        f"({time.perf_counter() - start:.1f} s)")
    return out


# --------------------------------------------------------------------------------------------------
# Step 2: the products, each drawn from the results alone


def build_phase_diagram(results):
    """Fig. 3: the phase diagram with the DEM stop and heap angles, the published law and the joint fit."""
    from granflow import measurements

    fig = Figure(figsize=(6.4, 5.2), layout="constrained")
    ax = plotting.plot_phase_diagram(results.params, ax=fig.add_subplot())
    r = FIT_CURVE_THICKNESSES
    law = measurements.stop_angle_law(r)  # h normal to the plane, drawn at its vertical thickness
    ax.plot(vertical_thickness(r, law), law, color="0.3", ls="-.", lw=1, label="stop law, Forterre & Pouliquen 2003")
    if results.plane_summary:
        plotting.plot_stop_angles(results.plane_summary, ax=ax, label=r"DEM $\theta_{stop}$, plane 20d x 10d")
    heap = results.confrontation.datasets.get("DEM heap")
    if heap is not None:
        rows = results.heap_rates
        size = " or ".join(sorted({f"{r['length']:g}d x {r['width']:g}d" for r in rows})) if rows else "?"
        plotting.plot_heap_points(heap, ax=ax, label=rf"DEM $\theta_{{heap}}$ (interface), heap {size}, usable runs")
    joint = results.confrontation.joint
    if joint is not None:
        plotting.plot_fit_curves(joint, r, ax=ax)
    ax.legend(loc="upper right", fontsize="x-small")
    return {"fig3_phase_diagram.png": fig}


def build_report(results):
    return {"report.md": results.confrontation.markdown()}


def build_heap_snapshot(results):
    """Fig. 2 (top): the study heap in steady state."""
    if results.heap_frame is None:
        return {}
    fig, ax, cax = plotting.snapshot_figure(results.heap_frame, width=7.0)
    plotting.plot_grain_snapshot(results.heap_frame, ax=ax, cax=cax, vmax=HEAP_SNAPSHOT_VMAX)
    ax.set_title(f"heap, L = {HEAP_STUDY_LENGTH:g} d, Q = {HEAP_STUDY_RATE:g} grains/s, steady state (Fig. 2, top)",
                 fontsize="small")
    return {"fig2_heap_snapshot.png": fig}


def build_velocity_profile(results):
    """The study heap's velocity profile with the crossover construction that gives its R."""
    prof = results.heap_profile
    if prof is None:
        return {}
    fig = Figure(figsize=(4.8, 4.8), layout="constrained")
    plotting.plot_velocity_profile(prof["depth"], prof["velocity"], prof["crossover"], ax=fig.add_subplot())
    return {"heap_velocity_profile.png": fig}


def build_box_length_study(results):
    """Fig. S2: theta_heap against box length at the study rate."""
    points = box_length_points(results.heap_lengths)
    if len(points) < 2:
        return {}
    from granflow.report import box_length_extrapolation

    fits = [f for f in (box_length_extrapolation(points, key=k) for k in ("theta", "surface")) if f is not None]
    series = results.length_series
    fig = Figure(figsize=(10.4 if series else 5.6, 4.0), layout="constrained")
    ax = plotting.plot_box_length_study(points, fits=fits, ax=fig.add_subplot(1, 2 if series else 1, 1))
    ax.set_title(f"Q = {HEAP_STUDY_RATE:g} grains/s, width 5 d (Fig. S2); crosses: runs not usable", fontsize="small")
    if series:
        # Beside it, how the longest box's runs were watched: its surface angle moves on the scale of
        # seconds, and a point's error is only as good as its steady window is long against that.
        side = plotting.plot_heap_angle_series(series, ax=fig.add_subplot(1, 2, 2))
        side.set_title(f"L = {series[0]['length']:g} d: surface angle over time, steady window solid", fontsize="small")
    return {"figS2_heap_box_length.png": fig}


def build_hysteresis_approach(results):
    """Beyond the paper: the hysteresis test run by run, one panel per heap point and campaign pair."""
    panels = sorted({(r["source_pair"], r["point"]) for r in results.hysteresis_runs}, key=lambda p: (p[1], p[0]))
    if not panels:
        return {}
    from granflow.dem.compare import HEAP_POINT

    rows = {(r["source"], tuple(r[c] for c in HEAP_POINT)): r for r in results.confrontation.hysteresis}
    fig = Figure(figsize=(4.2 * len(panels), 3.6), layout="constrained")
    for k, (pair, point) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        runs = [r for r in results.hysteresis_runs if (r["source_pair"], r["point"]) == (pair, point)]
        row = rows.get((pair, point))
        plotting.plot_hysteresis_approach(runs, row, ax=ax)
        gap = (f"\nθ_heap gap {row['gap']:+.2f} ± {row['sigma']:.2f}°, surfaces {row['surface_gap']:+.2f} ± "
               f"{row['surface_sigma']:.2f}°" if row else "")
        ax.set_title(f"L = {point[1]:g} d, W = {point[2]:g} d, Q = {point[3]:g} grains/s{gap}", fontsize="x-small")
    return {"heap_hysteresis_dem.png": fig}


def build_plane_snapshot(results):
    """Fig. 2 (bottom): the R = 10 plane layer flowing."""
    if results.plane_frame is None:
        return {}
    fig, ax, cax = plotting.snapshot_figure(results.plane_frame, width=8.0)
    plotting.plot_grain_snapshot(results.plane_frame, ax=ax, cax=cax)
    ax.set_title("inclined plane, R = 10 nominal, flowing at 30 deg (Fig. 2, bottom)", fontsize="small")
    return {"fig2_plane_snapshot.png": fig}


def build_potential_profile(results):
    fig = Figure(figsize=(5.0, 3.6), layout="constrained")
    plotting.plot_potential_profile(25.0, 1.0, results.params, ax=fig.add_subplot())
    return {"fig1_potential_profile.png": fig}


def build_ansatz_forms(results):
    fig = Figure(figsize=(10.0, 4.2), layout="constrained")
    left, right = fig.subplots(1, 2)
    plotting.plot_ansatz_forms(results.params, ax_nflu=left, ax_angles=right)
    return {"figS1_ansatz_forms.png": fig}


#: The layer histories on an erodible bed drawn on dynamics.png: (theta [deg], R0 [layers]).
DYNAMICS_HISTORIES = ((22.0, 5), (25.0, 4), (27.0, 5), (30.0, 8), (21.0, 12))


def build_dynamics(results):
    """Layer histories on the phase diagram, and a grain's energy per cycle around theta_sed(5)."""
    from granflow.angles import theta_sed
    from granflow.dynamics import grain_cycles, layer_evolution

    params = results.params
    fig = Figure(figsize=(11.0, 4.4), layout="constrained")
    left, right = fig.subplots(1, 2)
    plotting.plot_phase_diagram(params, ax=left, r_max=20.0)
    histories = [layer_evolution(theta, r0, params, erodible=True, max_thickness=18) for theta, r0 in DYNAMICS_HISTORIES]
    histories.append(layer_evolution(theta_sed(10.0, params) - 0.05, 10, params, erodible=False))
    plotting.plot_layer_histories(histories, ax=left)
    left.set_title("layer rules at fixed θ: from R0 (left end of a run of ticks) to the final state", fontsize="small")
    sed5 = theta_sed(5.0, params)
    start = 2.0 * grain_cycles(sed5 + 1.0, 5.0, params=params).limit
    trajectories = grain_cycles([sed5 - 0.5, sed5 - 0.1, sed5 + 0.1, sed5 + 1.0], 5.0, start, params, max_cycles=40)
    plotting.plot_grain_energies(trajectories, ax=right)
    right.set_title(rf"a grain at $\mathcal{{R}}=5$, $\theta_{{sed}}={sed5:.2f}^\circ$", fontsize="small")
    return {"dynamics.png": fig}


def build_angle_table(results):
    params = results.params
    columns = angle_table(TABLE_THICKNESSES, params, phi_sols=PHI_SOL_BAND)
    sed_inf, ero_inf = large_thickness_limits(params)
    meta = {
        "granflow": __version__,
        "parameters": params.to_dict(),
        "phi_sol_band": list(PHI_SOL_BAND),
        "units": {"R": "grain diameters", "theta": "degrees"},
        "large_R_limits_at_phi_sol": {"theta_sed": sed_inf, "theta_ero": ero_inf},
    }
    return {"critical_angles.csv": to_text(columns, "csv"), "critical_angles.json": to_text(columns, "json", meta)}


def build_continuum(results):
    """Beyond the paper: the depth-averaged model (two angles vs one) against the DEM heaps."""
    if results.continuum is None:
        return {}
    from granflow.continuum.figures import draw_continuum_figure

    return {"continuum_heap.png": draw_continuum_figure(results.continuum)}


PRODUCTS = {
    "Fig. 1 inset: potential over one cycle": build_potential_profile,
    "Fig. 2 (bottom): inclined-plane snapshot": build_plane_snapshot,
    "Fig. 2 (top): heap snapshot": build_heap_snapshot,
    "heap velocity profile and its flowing thickness": build_velocity_profile,
    "Fig. S2: heap angle against box length": build_box_length_study,
    "Fig. 3: phase diagram with DEM stop and heap angles": build_phase_diagram,
    "Fig. S1: ansatz forms": build_ansatz_forms,
    "dynamics: layer histories and a grain's cycles": build_dynamics,
    "table of critical angles": build_angle_table,
    "report: fits and the paper's claims": build_report,
    "continuum vs DEM: heap hysteresis and transients": build_continuum,
    "DEM hysteresis test: the heap from above and from below, run by run": build_hysteresis_approach,
}


def _write_atomic(path, data):
    """Write bytes to `path` atomically (:func:`granflow.files.write_atomic`)."""
    from granflow.files import write_atomic

    return write_atomic(path, data)


def _encode(content):
    if isinstance(content, Figure):
        buffer = io.BytesIO()
        content.savefig(buffer, format="png", dpi=150)
        return buffer.getvalue()
    return content.encode("utf-8")


def reproduce(out_dir, results, *, log=print):
    """Draw and write every product of `results` into `out_dir`; returns the paths written, in order.

    Products that need DEM results the `results` lack are skipped with a message, never drawn from
    anything else. Every file is written atomically.
    """
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for i, (title, build) in enumerate(PRODUCTS.items(), start=1):
        start = time.perf_counter()
        files = build(results)
        for name, content in files.items():
            written.append(_write_atomic(out_dir / name, _encode(content)))
        names = ", ".join(files) or f"skipped (no DEM data under {results.data_dir})"
        log(f"[{i}/{len(PRODUCTS)}] {title}: {names} ({time.perf_counter() - start:.1f} s)")
    manifest = {"granflow": __version__, "parameters": results.params.to_dict(), "files": [p.name for p in written]}
    _write_atomic(out_dir / "manifest.json", (json.dumps(manifest, indent=2) + "\n").encode("utf-8"))
    return written
