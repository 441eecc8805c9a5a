"""Parsers for what LIGGGHTS writes: the log's thermo blocks and timing breakdowns, fix ave/time files,
dump custom files.

Each parser takes the text itself or a path (gzip-compressed if it ends in .gz), maps columns by the
header's names and never needs the engine installed.
"""

from __future__ import annotations

import gzip
import os
import pathlib

import numpy as np

from granflow.dem.errors import OutputError


def _text(source):
    if isinstance(source, (os.PathLike, pathlib.Path)) or (isinstance(source, str) and "\n" not in source):
        path = pathlib.Path(source)
        try:
            if path.suffix == ".gz":
                with gzip.open(path, "rt", errors="replace") as fh:
                    return fh.read()
            return path.read_text(errors="replace")
        except OSError as exc:
            raise OutputError(f"cannot read {path}: {exc}") from exc
    return source


def parse_thermo(source):
    """Thermo blocks of a LIGGGHTS/LAMMPS log: one dict {column: array} per `run`.

    A block starts at a header line beginning with "Step" and ends at "Loop time of" (or at the end
    of the text, for a run cut short). Non-numeric lines inside a block (warnings) are skipped.
    """
    blocks = []
    header, rows = None, []

    def close():
        if header is not None:
            data = np.array(rows, dtype=float).reshape(-1, len(header))
            blocks.append({name: data[:, i] for i, name in enumerate(header)})

    for line in _text(source).splitlines():
        words = line.split()
        if words and words[0] == "Step":
            close()
            header, rows = words, []
        elif header is not None and line.startswith("Loop time of"):
            close()
            header = None
        elif header is not None and len(words) == len(header):
            try:
                rows.append([float(w) for w in words])
            except ValueError:
                continue
    close()
    return blocks


#: The sections of a run's timing breakdown, as :func:`parse_timing` names them.
TIMING_SECTIONS = ("pair", "neigh", "comm", "output", "modify", "other")
_LIGGGHTS_SECTION = {"Pair": "pair", "Neigh": "neigh", "Comm": "comm", "Outpt": "output", "Modify": "modify",
                     "Other": "other"}
_LAMMPS_SECTION = {"Pair": "pair", "Neigh": "neigh", "Comm": "comm", "Output": "output", "Modify": "modify",
                   "Other": "other"}


def _is_number(word):
    try:
        float(word)
    except ValueError:
        return False
    return True


def thermo_step(line):
    """The step of a thermo line, or None: a line that opens with an integer (the step) and a number
    (the next column, an atom count or a temperature). The one rule :func:`parse_timing` and
    ``dem status`` read thermo lines by; headers, warnings and a timing breakdown's lines fail it."""
    words = line.split(maxsplit=2)
    if len(words) >= 2 and words[0].isdigit() and _is_number(words[1]):
        return int(words[0])
    return None


def parse_timing(source):
    """Where each run's wall time went: one dict per "Loop time of" line of a LIGGGHTS or LAMMPS log.

    Each dict holds loop [s], procs, steps, atoms, the sections of :data:`TIMING_SECTIONS` [s] that the
    breakdown gives (LIGGGHTS 3.8: "Pair  time (%) = T (P)", no Modify line, so its fixes count in
    Other; LAMMPS: the "Section | min | avg | max | %varavg | %total" table, its average column), and
    nlocal, nghost (the average per rank) where printed, and last_step, the step of the run's last
    thermo line (:func:`thermo_step`) where one came before its "Loop time" line. A run cut short has
    no line and no dict.
    """
    runs = []
    step = None  # the step of the latest thermo line since the last "Loop time" line
    for line in _text(source).splitlines():
        words = line.split()
        if line.startswith("Loop time of"):
            # Loop time of T on P procs for N steps with A atoms[, finish time ...]
            try:
                runs.append({"loop": float(words[3]), "procs": int(words[5]), "steps": int(words[8]),
                             "atoms": int(words[11].rstrip(",")), "last_step": step})
            except (IndexError, ValueError):
                continue
            finally:
                step = None
        elif (found := thermo_step(line)) is not None:
            step = found
        elif not runs:
            continue
        elif len(words) >= 5 and words[1] == "time" and words[2] == "(%)" and words[0] in _LIGGGHTS_SECTION:
            try:
                runs[-1][_LIGGGHTS_SECTION[words[0]]] = float(words[4])
            except ValueError:
                continue
        elif "|" in line and words and words[0] in _LAMMPS_SECTION:
            cells = [c.strip() for c in line.split("|")]
            try:
                runs[-1][_LAMMPS_SECTION[words[0]]] = float(cells[2])
            except (IndexError, ValueError):
                continue
        elif words and words[0] in ("Nlocal:", "Nghost:") and len(words) > 1:
            try:
                runs[-1][words[0][:-1].lower()] = float(words[1])
            except ValueError:
                continue
    return runs


def parse_ave_time(source):
    """A `fix ave/time` file (scalar mode): {column: array}, names from the last '#' header line."""
    names, rows = None, []
    for line in _text(source).splitlines():
        if line.startswith("#"):
            names = line.lstrip("# ").split()
        elif line.strip():
            rows.append([float(w) for w in line.split()])
    if names is None:
        raise OutputError("ave/time file has no '#' header line")
    data = np.array(rows, dtype=float).reshape(-1, len(names))
    return {name: data[:, i] for i, name in enumerate(names)}


def parse_dump(source):
    """Frames of a `dump custom` text file, each {"step", "box", "columns": {name: array}} sorted by id.

    The number of grains may change between frames.
    """
    lines = _text(source).splitlines()
    frames, i = [], 0
    try:
        while i < len(lines):
            if not lines[i].startswith("ITEM: TIMESTEP"):
                i += 1
                continue
            step = int(lines[i + 1])
            count = int(lines[i + 3])
            box = np.array([[float(v) for v in lines[i + 5 + k].split()[:2]] for k in range(3)])
            names = lines[i + 8].split()[2:]
            body = lines[i + 9 : i + 9 + count]
            if len(body) != count:
                raise OutputError(f"dump frame at step {step} is truncated ({len(body)} of {count} rows)")
            data = np.array([row.split() for row in body], dtype=float).reshape(count, len(names))
            columns = {name: data[:, k] for k, name in enumerate(names)}
            if "id" in columns:
                order = np.argsort(columns["id"], kind="stable")
                columns = {name: col[order] for name, col in columns.items()}
            frames.append({"step": step, "box": box, "columns": columns})
            i += 9 + count
    except (IndexError, ValueError) as exc:
        raise OutputError(f"malformed dump near line {i + 1}: {exc}") from exc
    return frames


def write_last_frame(source, target, columns=("id", "x", "y", "z", "vx", "vy", "vz", "radius")):
    """Write the last frame of a dump (text or path) to `target` (gzip if it ends in .gz), keeping `columns`.

    For shipping one small snapshot of a run beside its results.
    """
    frame = parse_dump(source)[-1]
    cols = frame["columns"]
    lines = ["ITEM: TIMESTEP", str(frame["step"]), "ITEM: NUMBER OF ATOMS", str(len(cols["id"])),
             "ITEM: BOX BOUNDS pp pp ff"] + [f"{lo:.9g} {hi:.9g}" for lo, hi in frame["box"]]
    lines.append("ITEM: ATOMS " + " ".join(columns))
    data = np.column_stack([cols[c] for c in columns])
    lines += [" ".join(f"{v:.7g}" for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    target = pathlib.Path(target)
    if target.suffix == ".gz":
        with gzip.open(target, "wt") as fh:
            fh.write(text)
    else:
        target.write_text(text)
    return target


def echoed_commands(source, command=None):
    """Commands as the engine ran them: the log's echoed input lines with every variable substituted.

    LIGGGHTS and LAMMPS echo each input line to the log, then again after each `${name}` they
    substitute; the last echo, without any `${`, is the command run. With `command` (e.g. "fix"),
    only lines starting with that word.

    Returns
    -------
    list of list of str
        Each command split into words.
    """
    out = []
    for line in _text(source).splitlines():
        words = line.split()
        if not words or "${" in line or (command is not None and words[0] != command):
            continue
        out.append(words)
    return out
