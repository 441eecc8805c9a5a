"""The main job: regenerate the paper's model figures and tables into one folder.

Each product is a function ``make_x(out_dir, params) -> list of written paths`` registered in
PRODUCTS, so adding a figure is adding one function.
"""

from __future__ import annotations

import functools
import json
import pathlib
import time

import numpy as np
from matplotlib.figure import Figure

from granflow import __version__, plotting
from granflow.angles import large_thickness_limits
from granflow.constants import PHI_SOL_BAND
from granflow.parameters import DEFAULT_PARAMETERS
from granflow.tables import angle_table, to_text

#: The repository's data folder (DEM results with their provenance), found beside src/ in a checkout.
DATA_DIR = pathlib.Path(__file__).resolve().parents[2] / "data"
#: The inclined-plane campaign drawn on Fig. 3 and the run whose flowing state is Fig. 2 (bottom).
PLANE_CAMPAIGN = "dem/plane-20x10"
PLANE_SNAPSHOT = "dem/plane-20x10/snapshot_R10.dump.gz"

#: Heap campaigns: flow rates at one box length, and the box-length study at one rate.
HEAP_RATES = "dem/heap-rates"
HEAP_LENGTHS = "dem/heap-lengths"
HEAP_STUDY_RATE = 2000.0
HEAP_SNAPSHOT = "dem/heap-rates/snapshot_L45-Q2000.dump.gz"

#: Thickness grid of the shipped angle table. [grain diameters]
TABLE_THICKNESSES = np.concatenate([np.arange(0.5, 10.0, 0.5), np.arange(10.0, 31.0, 2.0), [50.0, 100.0]])


def _save(fig, path):
    fig.savefig(path, dpi=150)
    return path


def _plane_summary(data_dir):
    from granflow.dem.campaign import CSV_NAME, read_table, summarize

    table = data_dir / PLANE_CAMPAIGN / CSV_NAME
    return summarize(read_table(table)) if table.exists() else None


def _heap_rows(data_dir, campaign):
    from granflow.dem.campaign import HEAP_CSV_NAME, read_table

    table = data_dir / campaign / HEAP_CSV_NAME
    return read_table(table) if table.exists() else []


def datasets(data_dir):
    """The data the paper's Fig. 3 confronts: this project's DEM and the published stop law."""
    from granflow import measurements, report

    out = {}
    summary = _plane_summary(data_dir)
    if summary:
        out["DEM plane"] = report.plane_measurements(summary)
    heap = report.heap_measurements(_heap_rows(data_dir, HEAP_RATES))
    if heap is not None:
        out["DEM heap"] = heap
    out["Forterre & Pouliquen 2003 law"] = measurements.sample_stop_law(report.LAW_THICKNESSES)
    return out


@functools.lru_cache(maxsize=4)
def confrontation(data_dir, params):
    from granflow import report

    return report.confront(datasets(pathlib.Path(data_dir)), params)


def make_phase_diagram(out_dir, params, data_dir):
    from granflow import measurements

    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = plotting.plot_phase_diagram(params, ax=fig.add_subplot())
    r = np.linspace(0.3, 30.0, 300)
    ax.plot(r, measurements.stop_angle_law(r), color="0.3", ls="-.", lw=1,
            label="stop law, Forterre & Pouliquen 2003")
    summary = _plane_summary(data_dir)
    if summary:
        plotting.plot_stop_angles(summary, ax=ax, label=r"DEM $\theta_{stop}$, plane 20d x 10d")
    heap = [r for r in _heap_rows(data_dir, HEAP_RATES) if r["steady"] == "True"]
    if heap:
        plotting.plot_heap_angles(heap, ax=ax, label=r"DEM $\theta_{heap}$, heap 45d x 5d")
    joint = confrontation(str(data_dir), params)["fits"].get("DEM plane + heap (joint)")
    if joint is not None and not isinstance(joint, Exception):
        from granflow.angles import critical_angles

        sed, ero = critical_angles(r, joint.params)
        fitted = rf"fit: $\xi$={joint.values['xi']:.2f}, D={joint.values['D']:.2f}"
        ax.plot(r, sed, color="k", lw=1, label=fitted)
        ax.plot(r, ero, color="k", lw=1)
    ax.legend(loc="upper right", fontsize="x-small")
    return [_save(fig, out_dir / "fig3_phase_diagram.png")]


def make_report(out_dir, params, data_dir):
    path = out_dir / "report.md"
    path.write_text(confrontation(str(data_dir), params)["markdown"])
    return [path]


def make_heap_figures(out_dir, params, data_dir):
    import json

    from granflow.dem.parsers import parse_dump

    written = []
    snapshot = data_dir / HEAP_SNAPSHOT
    if snapshot.exists():
        fig = Figure(figsize=(8.0, 4.0), layout="constrained")
        # colour scale set by the heap's surface flow, not by the refill grains falling onto it
        ax = plotting.plot_grain_snapshot(parse_dump(snapshot)[-1]["columns"], ax=fig.add_subplot(), vmax=0.25)
        ax.set_title(f"heap, L = 45 d, Q = {HEAP_STUDY_RATE:g} grains/s, steady state (Fig. 2, top)", fontsize="small")
        written.append(_save(fig, out_dir / "fig2_heap_snapshot.png"))
    result_path = data_dir / HEAP_RATES / "results" / f"L45-Q{HEAP_STUDY_RATE:g}-s1.json"
    if result_path.exists():
        result = json.loads(result_path.read_text())
        if result.get("steady"):
            fig = Figure(figsize=(4.5, 4.5), layout="constrained")
            prof = result["profile"]
            plotting.plot_velocity_profile(np.array(prof["depth"]), np.array(prof["velocity"]), result["R"],
                                           ax=fig.add_subplot())
            written.append(_save(fig, out_dir / "heap_velocity_profile.png"))
    rows = [r for r in _heap_rows(data_dir, HEAP_LENGTHS) + _heap_rows(data_dir, HEAP_RATES)
            if float(r["rate"]) == HEAP_STUDY_RATE and r["steady"] == "True"]
    if len(rows) >= 2:
        rows.sort(key=lambda r: float(r["length"]))
        fig = Figure(figsize=(5.0, 3.8), layout="constrained")
        ax = plotting.plot_box_length_study(rows, ax=fig.add_subplot())
        ax.set_title(f"Q = {HEAP_STUDY_RATE:g} grains/s, width 5 d (Fig. S2)", fontsize="small")
        written.append(_save(fig, out_dir / "figS2_heap_box_length.png"))
    return written


def make_dem_snapshots(out_dir, params, data_dir):
    from granflow.dem.parsers import parse_dump

    path = data_dir / PLANE_SNAPSHOT
    if not path.exists():
        return []
    frame = parse_dump(path)[-1]
    fig = Figure(figsize=(8.0, 3.2), layout="constrained")
    ax = plotting.plot_grain_snapshot(frame["columns"], ax=fig.add_subplot())
    ax.set_title("inclined plane, R = 10 nominal, flowing at 30 deg (Fig. 2, bottom)", fontsize="small")
    return [_save(fig, out_dir / "fig2_plane_snapshot.png")]


def make_potential_profile(out_dir, params, data_dir):
    fig = Figure(figsize=(5.0, 3.6), layout="constrained")
    plotting.plot_potential_profile(25.0, 1.0, params, ax=fig.add_subplot())
    return [_save(fig, out_dir / "fig1_potential_profile.png")]


def make_ansatz_forms(out_dir, params, data_dir):
    fig = Figure(figsize=(10.0, 4.2), layout="constrained")
    left, right = fig.subplots(1, 2)
    plotting.plot_ansatz_forms(params, ax_nflu=left, ax_angles=right)
    return [_save(fig, out_dir / "figS1_ansatz_forms.png")]


def make_dynamics(out_dir, params, data_dir):
    """Layer histories on the phase diagram, and a grain's energy per cycle around theta_sed(5)."""
    from granflow.angles import theta_sed
    from granflow.dynamics import grain_cycles, layer_evolution

    fig = Figure(figsize=(11.0, 4.4), layout="constrained")
    left, right = fig.subplots(1, 2)
    plotting.plot_phase_diagram(params, ax=left, r_max=20.0)
    histories = [layer_evolution(theta, r0, params, erodible=True, max_thickness=18)
                 for theta, r0 in ((22.0, 5), (25.0, 4), (27.0, 5), (30.0, 8), (21.0, 12))]
    histories.append(layer_evolution(theta_sed(10.0, params) - 0.05, 10, params, erodible=False))
    plotting.plot_layer_histories(histories, ax=left)
    left.set_title("layer rules: x stopped, o stationary, > still eroding", fontsize="small")
    sed5 = theta_sed(5.0, params)
    start = 2.0 * grain_cycles(sed5 + 1.0, 5.0, params=params).limit
    trajectories = grain_cycles([sed5 - 0.5, sed5 - 0.1, sed5 + 0.1, sed5 + 1.0], 5.0, start, params, max_cycles=40)
    plotting.plot_grain_energies(trajectories, ax=right)
    right.set_title(rf"a grain at $\mathcal{{R}}=5$, $\theta_{{sed}}={sed5:.2f}^\circ$", fontsize="small")
    return [_save(fig, out_dir / "dynamics.png")]


def make_angle_table(out_dir, params, data_dir):
    columns = angle_table(TABLE_THICKNESSES, params, phi_sols=PHI_SOL_BAND)
    sed_inf, ero_inf = large_thickness_limits(params)
    meta = {
        "granflow": __version__,
        "parameters": params.to_dict(),
        "phi_sol_band": list(PHI_SOL_BAND),
        "units": {"R": "grain diameters", "theta": "degrees"},
        "large_R_limits_at_phi_sol": {"theta_sed": sed_inf, "theta_ero": ero_inf},
    }
    csv_path = out_dir / "critical_angles.csv"
    json_path = out_dir / "critical_angles.json"
    csv_path.write_text(to_text(columns, "csv"))
    json_path.write_text(to_text(columns, "json", meta))
    return [csv_path, json_path]


PRODUCTS = {
    "Fig. 1 inset: potential over one cycle": make_potential_profile,
    "Fig. 2 (bottom): inclined-plane snapshot": make_dem_snapshots,
    "Fig. 2 (top), heap profile, Fig. S2: heap": make_heap_figures,
    "Fig. 3: phase diagram with DEM stop and heap angles": make_phase_diagram,
    "Fig. S1: ansatz forms": make_ansatz_forms,
    "dynamics: layer histories and a grain's cycles": make_dynamics,
    "table of critical angles": make_angle_table,
    "report: fits and the paper's claims": make_report,
}


def reproduce(out_dir="paper-output", params=DEFAULT_PARAMETERS, *, data_dir=DATA_DIR, log=print):
    """Write every product into `out_dir`; returns the paths written, in order.

    Products that need DEM results read them from `data_dir`; where they are missing the product is
    skipped with a message, never drawn from anything else.
    """
    out_dir = pathlib.Path(out_dir)
    data_dir = pathlib.Path(data_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for i, (title, make) in enumerate(PRODUCTS.items(), start=1):
        start = time.perf_counter()
        paths = make(out_dir, params, data_dir)
        written += paths
        names = ", ".join(p.name for p in paths) or f"skipped (no DEM data under {data_dir})"
        log(f"[{i}/{len(PRODUCTS)}] {title}: {names} ({time.perf_counter() - start:.1f} s)")
    (out_dir / "manifest.json").write_text(
        json.dumps({"granflow": __version__, "files": [p.name for p in written]}, indent=2) + "\n"
    )
    return written
