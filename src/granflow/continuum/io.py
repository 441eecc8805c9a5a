"""Writing continuum results: fields as CSV and NetCDF, summaries as JSON, each atomically.

The NetCDF file is NetCDF-3 (64-bit offset), written with :class:`scipy.io.netcdf_file` (scipy is
already a dependency), so any NetCDF reader (netCDF4, xarray, ncdump) opens it.
"""

from __future__ import annotations

import io
import json
import math
import pathlib

import numpy as np


def _atomic_write(path, text):
    from granflow.files import write_atomic

    return write_atomic(path, text)


def write_fields_csv(result, path):
    """t, x, h, R of every saved time and cell, long format (units: sqrt(d/g), d). pathlib.Path"""
    buf = io.StringIO()
    buf.write("# granflow continuum fields; lengths in grain diameters d, time in sqrt(d/g)\n")
    buf.write("t,x,h,R\n")
    for k, t in enumerate(result.times):
        for x, h, r in zip(result.x, result.h[k], result.R[k]):
            buf.write(f"{t:.6g},{x:.6g},{h:.10g},{r:.10g}\n")
    return _atomic_write(path, buf.getvalue())


def write_bytes(data, path):
    """Bytes (a PNG, say), atomically. pathlib.Path"""
    return _atomic_write(path, bytes(data))


def json_ready(value):
    """``value`` with NaN and infinities as None (JSON ``null``), numpy arrays as lists and numpy
    scalars as Python numbers, through dicts, lists and tuples."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(obj, path):
    """Strict JSON, atomically: NaN and infinities are written as ``null`` (:func:`json_ready`), and
    anything else JSON has no form for is refused (TypeError) before the file is touched. pathlib.Path"""
    return _atomic_write(path, json.dumps(json_ready(obj), indent=2, allow_nan=False) + "\n")


def _closure_attributes(closure):
    """The closure as NetCDF global attributes (numbers and strings only; None left out)."""
    out = {}
    for name, value in closure.__dict__.items():
        if name == "params" or value is None:
            continue
        out[f"closure_{name}"] = value if isinstance(value, str) else np.array([float(value)])
    for name, value in closure.params.to_dict().items():
        out[f"model_{name}"] = value if isinstance(value, str) else np.array([float(value)])
    return out


def write_fields_netcdf(result, path):
    """h(t, x), R(t, x) and the mass budget of a FlowResult as NetCDF-3, atomically. pathlib.Path

    Dimensions ``t`` (saved times) and ``x`` (cell centres); variables t, x, h, R, mass, inflow,
    outflow, each with its ``units``; the closure and the model parameters as global attributes.
    """
    from scipy.io import netcdf_file

    from granflow.files import atomic_target, commit_target

    path = pathlib.Path(path)
    tmp = atomic_target(path)
    try:
        with netcdf_file(tmp, "w", version=2) as nc:
            nc.title = "granflow depth-averaged erosion-deposition fields"
            nc.conventions = "lengths in grain diameters d, time in sqrt(d/g); h and R counted vertically"
            nc.bottom = result.bottom
            nc.steps = int(result.steps)
            for name, value in _closure_attributes(result.closure).items():
                setattr(nc, name, value)
            nc.createDimension("t", len(result.times))
            nc.createDimension("x", len(result.x))
            columns = (("t", ("t",), result.times, "sqrt(d/g)", "saved time"),
                       ("x", ("x",), result.x, "d", "cell centre, along the slope (horizontal)"),
                       ("h", ("t", "x"), result.h, "d", "static bed height"),
                       ("R", ("t", "x"), result.R, "d", "rolling-layer thickness"),
                       ("mass", ("t",), result.mass, "d^2", "integral of h + R over the domain"),
                       ("inflow", ("t",), result.inflow, "d^2", "mass fed in by t"),
                       ("outflow", ("t",), result.outflow, "d^2", "mass that left by t"))
            for name, dims, data, units, long_name in columns:
                var = nc.createVariable(name, "f8", dims)
                var[...] = np.asarray(data, dtype=float)
                var.units = units
                var.long_name = long_name
        commit_target(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_fields_netcdf(path):
    """The variables and global attributes of a file from :func:`write_fields_netcdf`. (dict, dict)"""
    from scipy.io import netcdf_file

    with netcdf_file(path, "r", mmap=False) as nc:
        data = {name: np.array(var.data, dtype=float) for name, var in nc.variables.items()}
        attrs = {name: (value.decode() if isinstance(value, bytes) else value.item() if hasattr(value, "item") else value)
                 for name, value in nc._attributes.items()}
    return data, attrs
