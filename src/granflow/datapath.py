"""Where granflow's shipped DEM results live: one resolver, used by every reader of them.

The DEM results (``dem/`` with the plane and heap campaign tables, snapshots and run scripts) are kept
in the repository's ``data/`` folder, not in the installed package. :func:`data_dir` finds them from,
in order: the ``GRANFLOW_DATA`` environment variable, then the source checkout this package was
imported from. It raises :class:`DataNotFoundError` with what to do, never silently returns a
missing folder.
"""

from __future__ import annotations

import os
import pathlib

#: Environment variable naming the data folder (the one holding ``dem/``).
ENV_VAR = "GRANFLOW_DATA"
#: Sub-folder a data folder must hold to count as granflow's.
MARKER = "dem"


class DataNotFoundError(FileNotFoundError):
    """granflow's data folder cannot be found; the message says how to point at it."""


def _checkout_data():
    """data/ of the source checkout this module sits in (src/granflow/ -> repository root), or None."""
    root = pathlib.Path(__file__).resolve().parents[2]
    candidate = root / "data"
    if (root / "pyproject.toml").is_file() and (candidate / MARKER).is_dir():
        return candidate
    return None


def data_dir():
    """The folder holding granflow's DEM results (it contains ``dem/``).

    Returns
    -------
    pathlib.Path
        From ``$GRANFLOW_DATA`` if set, else the source checkout's ``data/``.

    Raises
    ------
    DataNotFoundError
        If ``$GRANFLOW_DATA`` is set but is not a folder holding ``dem/``, or it is unset and this
        copy of granflow is not a source checkout (e.g. an installed wheel).
    """
    env = os.environ.get(ENV_VAR)
    if env:
        path = pathlib.Path(env).expanduser()
        if not (path / MARKER).is_dir():
            raise DataNotFoundError(f"{ENV_VAR} = {env}: no {MARKER}/ folder there; point it at the repository's data/ folder")
        return path
    found = _checkout_data()
    if found is None:
        raise DataNotFoundError(
            f"granflow's DEM results were not found: this copy ({pathlib.Path(__file__).resolve().parent}) is not a "
            f"source checkout; set {ENV_VAR} to the repository's data/ folder (the one holding {MARKER}/)"
        )
    return found
