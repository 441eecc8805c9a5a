"""The one way granflow writes a file: atomically, with the permissions of an ordinary file.

A temporary file in the same folder is written, flushed and fsynced, given the mode a plain ``open``
would give (0o666 less the process's umask: ``tempfile.mkstemp`` alone leaves 0o600, which a shared
output folder's other users cannot read), then renamed over the final name and the folder synced. A
reader (or a resumed campaign) sees the old file or the whole new one, never half of one; a killed
writer leaves at most a temporary file named ``TMP_PREFIX + name + ...``, which nothing reads.
"""

from __future__ import annotations

import os
import pathlib
import tempfile

#: Prefix of the temporary files `write_atomic` leaves behind only if killed between write and rename.
TMP_PREFIX = ".tmp-"


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path, data):
    """Write `data` (str or bytes) to `path` atomically; returns the path.

    Parameters
    ----------
    path : path-like
        The final name; its folder is made if missing.
    data : str or bytes
        Text is written as is (no newline translation), bytes as bytes.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f"{TMP_PREFIX}{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb" if isinstance(data, bytes) else "w", **({} if isinstance(data, bytes) else
                                                                         {"newline": ""})) as fh:
            fh.write(data)
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    try:  # the rename itself is durable once the folder is synced
        dir_fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)
    return path


def atomic_target(path):
    """A temporary name beside `path` for a writer that must open the file itself (e.g. a NetCDF
    library), to be passed to :func:`commit_target` once written. Returns the temporary path."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f"{TMP_PREFIX}{path.name}.", dir=path.parent)
    os.close(fd)
    return pathlib.Path(tmp)


def commit_target(tmp, path):
    """Give `tmp` an ordinary file's mode, fsync it and rename it over `path`; returns the path."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    return pathlib.Path(path)
