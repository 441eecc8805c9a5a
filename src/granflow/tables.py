"""Column tables (dicts of equal-length lists) and their text forms: aligned text, CSV and JSON."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np

from granflow.angles import critical_angles
from granflow.parameters import DEFAULT_PARAMETERS

FORMATS = ("table", "csv", "json")


def angle_table(thickness, params=DEFAULT_PARAMETERS, phi_sols=None):
    """theta_sed and theta_ero on a grid of R, one pair of columns per phi_sol. [deg]

    Parameters
    ----------
    thickness : array-like
        Thicknesses R. [grain diameters]
    params : ModelParameters
    phi_sols : sequence of float, optional
        Values of phi_sol, one column pair each; defaults to params.phi_sol alone. [deg]

    Returns
    -------
    dict
        "R" and, per phi_sol, "theta_sed" / "theta_ero" (suffixed "@<phi_sol>" when several).
    """
    r = np.atleast_1d(np.asarray(thickness, dtype=float))
    phi_sols = [params.phi_sol] if phi_sols is None else list(phi_sols)
    columns = {"R": r.tolist()}
    for phi in phi_sols:
        sed, ero = critical_angles(r, params.replace(phi_sol=float(phi)))
        suffix = f"@phi_sol={phi:g}" if len(phi_sols) > 1 else ""
        columns[f"theta_sed{suffix}"] = np.atleast_1d(sed).tolist()
        columns[f"theta_ero{suffix}"] = np.atleast_1d(ero).tolist()
    return columns


def _cell(value):
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def _json_ready(value):
    """`value` with every non-finite float (NaN, inf) as None, numpy scalars and arrays as Python values."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_text(columns, fmt="table", meta=None):
    """Render a column table as aligned text, CSV, or JSON.

    Parameters
    ----------
    columns : dict
        Column name -> list of values, all of one length.
    fmt : {"table", "csv", "json"}
        Aligned text, CSV, or JSON ``{"meta": ..., "rows": [...]}``.
    meta : dict, optional
        Written into the JSON form only.

    Returns
    -------
    str
        The text. The JSON is strict: NaN and infinities, in rows and meta alike, are written as
        ``null`` (``json.dumps(..., allow_nan=False)``).
    """
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r} is not one of {FORMATS}")
    names = list(columns)
    rows = list(zip(*(columns[n] for n in names)))
    if fmt == "json":
        records = [dict(zip(names, row)) for row in rows]
        doc = _json_ready({"meta": meta or {}, "rows": records})
        return json.dumps(doc, indent=2, allow_nan=False) + "\n"
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(names)
        writer.writerows([[_cell(v) for v in row] for row in rows])
        return buf.getvalue()
    cells = [names] + [[_cell(v) for v in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(names))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells) + "\n"
