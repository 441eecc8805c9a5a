"""Writing continuum results: fields as CSV and summaries as JSON, each atomically."""

from __future__ import annotations

import io
import json
import os
import pathlib
import tempfile


def _atomic_write(path, text):
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_fields_csv(result, path):
    """t, x, h, R of every saved time and cell, long format (units: sqrt(d/g), d). pathlib.Path"""
    buf = io.StringIO()
    buf.write("# granflow continuum fields; lengths in grain diameters d, time in sqrt(d/g)\n")
    buf.write("t,x,h,R\n")
    for k, t in enumerate(result.times):
        for x, h, r in zip(result.x, result.h[k], result.R[k]):
            buf.write(f"{t:.6g},{x:.6g},{h:.10g},{r:.10g}\n")
    return _atomic_write(path, buf.getvalue())


def write_json(obj, path):
    """JSON, atomically. pathlib.Path"""
    return _atomic_write(path, json.dumps(obj, indent=2, default=float) + "\n")
