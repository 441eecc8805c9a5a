"""Files a run or a campaign writes: every write atomic, every result read back or refused.

`write_atomic` is the one way granflow's DEM side writes a result, a table or a campaign description:
a temporary file in the same folder, flushed and fsynced, then renamed over the final name, so that a
reader (or a resumed campaign) sees either the old file or the whole new one, never half of one.
"""

from __future__ import annotations

import json
import pathlib

from granflow.files import TMP_PREFIX, write_atomic  # noqa: F401 (the DEM side's writer, re-exported)


def write_json(path, data):
    """Write `data` as indented JSON, atomically."""
    return write_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def remove_stale_tmp(folder):
    """Delete temporary files a killed writer left in `folder`; returns how many."""
    folder = pathlib.Path(folder)
    stale = list(folder.glob(f"{TMP_PREFIX}*")) if folder.is_dir() else []
    for path in stale:
        path.unlink(missing_ok=True)
    return len(stale)


def read_result(path, required=()):
    """A result JSON object, or None when the file is missing, empty, truncated, not an object, or lacks
    one of the `required` keys (then the run is to be redone)."""
    path = pathlib.Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(data, dict) or not data or any(key not in data for key in required):
        return None
    return data
