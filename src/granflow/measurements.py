"""Measured critical angles: a small file format, its loader, and the published laws shipped as laws.

Format (CSV, UTF-8). Lines starting with '#' are comments; '# key: value' comments before the header
are metadata (e.g. source, material, d). Columns, by name, in any order:

    theta      critical angle [deg], required
    R          thickness counted vertically [grain diameters], required
    kind       "stop" (inclined plane, compared with theta_sed) or "heap" (compared with theta_ero), required
    theta_err  one-sigma uncertainty of theta [deg], optional (empty: unknown)
    R_err      one-sigma uncertainty of R [d], optional
    material   free text, optional
    source     free text, optional

A malformed file raises ValueError naming the file and the line. Numbers are plain decimals
("2.5", "1e-3"): Python's other spellings ("2_5", "nan", "inf") are refused, as are a repeated
column, R <= 0 or infinite, and fields longer than MAX_FIELD characters. A UTF-8 byte-order mark is
accepted.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import pathlib
import re

import numpy as np

KINDS = ("stop", "heap")
REQUIRED = ("theta", "R", "kind")
#: Longest field the loader reads, in characters: the csv module's limit, which the loader reports.
MAX_FIELD = csv.field_size_limit()
#: Largest measurements file the loader reads. [bytes]
MAX_FILE_BYTES = 50_000_000
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


@dataclasses.dataclass(frozen=True)
class Measurements:
    """A set of measured critical angles, as parallel arrays (one entry per point)."""

    theta: np.ndarray  # [deg]
    R: np.ndarray  # [d]
    kind: np.ndarray  # "stop" or "heap"
    theta_err: np.ndarray  # [deg], NaN where unknown
    R_err: np.ndarray  # [d], NaN where unknown
    material: np.ndarray
    source: np.ndarray
    meta: dict = dataclasses.field(default_factory=dict)

    def __len__(self):
        return len(self.theta)

    def select(self, kind):
        """The points of one kind."""
        return self.subset(self.kind == kind)

    def subset(self, mask):
        mask = np.asarray(mask)
        return dataclasses.replace(self, **{f: getattr(self, f)[mask] for f in _ARRAYS})

    def __add__(self, other):
        return dataclasses.replace(
            self, **{f: np.concatenate([getattr(self, f), getattr(other, f)]) for f in _ARRAYS},
            meta={"combined": [self.meta, other.meta]},
        )


_ARRAYS = ("theta", "R", "kind", "theta_err", "R_err", "material", "source")


def make(theta, R, kind, theta_err=None, R_err=None, material="", source="", meta=None):
    """Build Measurements from arrays or scalars (broadcast), checking every value."""
    theta, R = np.atleast_1d(np.asarray(theta, float)), np.atleast_1d(np.asarray(R, float))
    n = max(len(theta), len(R))

    def full(v, dtype):
        if v is None:
            return np.full(n, np.nan if dtype is float else "", dtype=object if dtype is str else float)
        arr = np.atleast_1d(np.asarray(v, dtype=object if dtype is str else float))
        return np.broadcast_to(arr, (n,)).copy()
    out = Measurements(
        theta=np.broadcast_to(theta, (n,)).copy(), R=np.broadcast_to(R, (n,)).copy(),
        kind=full(kind, str), theta_err=full(theta_err, float), R_err=full(R_err, float),
        material=full(material, str), source=full(source, str), meta=dict(meta or {}),
    )
    for i in range(n):
        problem = _check_row(out.theta[i], out.R[i], out.kind[i], out.theta_err[i], out.R_err[i])
        if problem:
            raise ValueError(f"point {i}: {problem}")
    return out


def _check_row(theta, r, kind, theta_err, r_err):
    if not 0.0 <= theta <= 90.0:
        return f"theta = {theta:g} is outside [0, 90] deg"
    if not 0.0 < r < math.inf:
        return f"R = {r:g} must be > 0 and finite (a thickness in grain diameters)"
    if kind not in KINDS:
        return f"kind = {kind!r} must be one of {KINDS}"
    for name, value in (("theta_err", theta_err), ("R_err", r_err)):
        if not (math.isnan(value) or 0.0 <= value < math.inf):
            return f"{name} = {value:g} must be >= 0 and finite"
    return ""


def _number(raw):
    """A plain decimal number, or ValueError (float() alone would accept '2_5', 'nan', 'inf')."""
    if not _NUMBER.fullmatch(raw):
        raise ValueError(raw)
    return float(raw)


def _cells(line, name, number):
    try:
        return next(csv.reader([line]))
    except csv.Error as exc:
        raise ValueError(f"{name} line {number}: {exc}") from None


def parse(text, name="<text>"):
    """Measurements from the text of a file in the format above.

    Parameters
    ----------
    text : str
        The file's text.
    name : str
        Name used in error messages.

    Returns
    -------
    Measurements
        One entry per data row.

    Raises
    ------
    ValueError
        For a malformed file, naming `name` and the line.
    """
    text = text.removeprefix("\ufeff")
    meta, body = {}, []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if stripped.startswith("#"):
            key, sep, value = stripped.lstrip("#").partition(":")
            if sep and not body:
                meta[key.strip()] = value.strip()
            continue
        if stripped:
            body.append((number, line))
    if not body:
        raise ValueError(f"{name}: no header line")
    header_line, header = body[0][0], _cells(body[0][1], name, body[0][0])
    header = [h.strip() for h in header]
    repeated = sorted({h for h in header if header.count(h) > 1})
    if repeated:
        raise ValueError(f"{name} line {header_line}: column(s) {', '.join(repeated)} appear more than once")
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ValueError(f"{name} line {header_line}: header lacks column(s) {', '.join(missing)}")
    columns = {c: [] for c in ("theta", "R", "kind", "theta_err", "R_err", "material", "source")}
    for number, line in body[1:]:
        cells = _cells(line, name, number)
        if len(cells) != len(header):
            raise ValueError(f"{name} line {number}: {len(cells)} fields, the header has {len(header)}")
        row = dict(zip(header, (c.strip() for c in cells)))
        values = {}
        for col in ("theta", "R", "theta_err", "R_err"):
            raw = row.get(col, "")
            if raw == "" and col in ("theta_err", "R_err"):
                values[col] = math.nan
                continue
            try:
                values[col] = _number(raw)
            except ValueError:
                raise ValueError(f"{name} line {number}: {col} {raw!r} is not a number") from None
        problem = _check_row(values["theta"], values["R"], row["kind"], values["theta_err"], values["R_err"])
        if problem:
            raise ValueError(f"{name} line {number}: {problem}")
        for col in ("theta", "R", "theta_err", "R_err"):
            columns[col].append(values[col])
        columns["kind"].append(row["kind"])
        columns["material"].append(row.get("material", meta.get("material", "")))
        columns["source"].append(row.get("source", meta.get("source", "")))
    if not columns["theta"]:
        raise ValueError(f"{name}: no data rows")
    return Measurements(
        **{k: np.array(v, dtype=float) for k, v in columns.items() if k in ("theta", "R", "theta_err", "R_err")},
        **{k: np.array(v, dtype=object) for k, v in columns.items() if k in ("kind", "material", "source")},
        meta=meta,
    )


def load(path):
    """Read a measurements file (see the module's format).

    Parameters
    ----------
    path : str or path-like
        The file, UTF-8 (a byte-order mark is allowed), at most MAX_FILE_BYTES.

    Returns
    -------
    Measurements
        One entry per data row.

    Raises
    ------
    ValueError
        For a file that is not UTF-8 text, too large, or malformed; the message names the file.
    OSError
        If the file cannot be read.
    """
    path = pathlib.Path(path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ValueError(f"{path}: {size} bytes, more than MAX_FILE_BYTES = {MAX_FILE_BYTES} for a measurements file")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text file (byte {exc.start}: {exc.reason})") from None
    if "\x00" in text:
        raise ValueError(f"{path}: not a text file (it holds NUL bytes)")
    return parse(text, name=str(path.name))


def dumps(data):
    """The text of a measurements file for `data`."""
    buf = io.StringIO()
    for key, value in data.meta.items():
        if isinstance(value, str):
            buf.write(f"# {key}: {value}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["theta", "R", "kind", "theta_err", "R_err", "material", "source"])
    for i in range(len(data)):
        writer.writerow([f"{data.theta[i]:.6g}", f"{data.R[i]:.6g}", data.kind[i],
                         "" if math.isnan(data.theta_err[i]) else f"{data.theta_err[i]:.4g}",
                         "" if math.isnan(data.R_err[i]) else f"{data.R_err[i]:.4g}",
                         data.material[i], data.source[i]])
    return buf.getvalue()


# --- published laws --------------------------------------------------------------------------------

#: Forterre & Pouliquen (2003), glass beads d = 0.5 mm, as used e.g. by Gray & Edwards (2014):
#: tan theta_stop(h) = tan theta1 + (tan theta2 - tan theta1) / (1 + h / L).
FORTERRE_POULIQUEN_2003 = {"theta1": 20.9, "theta2": 32.76, "L": 0.825e-3, "d": 0.5e-3,
                           "source": "Forterre & Pouliquen 2003 (J. Fluid Mech. 486), glass beads d = 0.5 mm"}


def stop_angle_law(thickness, theta1=20.9, theta2=32.76, length_over_d=0.825 / 0.5):
    r"""Pouliquen-type stop law, tan theta_stop = tan theta1 + (tan theta2 - tan theta1)/(1 + R/(L/d)).

    Parameters
    ----------
    thickness : array-like
        Layer thickness h/d. [grain diameters]
    theta1, theta2 : float
        Large- and small-thickness limits. [deg]
    length_over_d : float
        L/d of the law. [-] The defaults are Forterre & Pouliquen (2003) for d = 0.5 mm glass beads.

    Returns
    -------
    numeric
        theta_stop. [deg]

    Notes
    -----
    .. math::

        \tan\theta_{stop}(h) = \tan\theta_1 + \frac{\tan\theta_2 - \tan\theta_1}{1 + h / L}.

    References
    ----------
    .. [1] Y. Forterre and O. Pouliquen, "Long-surface-wave instability in dense granular flows",
       J. Fluid Mech. 486, 21-50 (2003).
    """
    t1, t2 = math.tan(math.radians(theta1)), math.tan(math.radians(theta2))
    h = np.asarray(thickness, dtype=float)
    return np.degrees(np.arctan(t1 + (t2 - t1) / (1.0 + h / length_over_d)))


def sample_stop_law(thickness, law=FORTERRE_POULIQUEN_2003):
    """Points on the stop law at the given thicknesses, marked as sampled from a law (no error bars).

    The law's h is normal to the plane; the points' R is counted vertically, the model's convention
    (:func:`granflow.units.vertical_thickness`).
    """
    from granflow.units import vertical_thickness

    ratio = law["L"] / law["d"]
    theta = stop_angle_law(thickness, law["theta1"], law["theta2"], ratio)
    return make(theta, vertical_thickness(thickness, theta), "stop", material="glass beads",
                source=law["source"] + " (sampled from the law)",
                meta={"source": law["source"], "note": "points sampled from the published law, not measured points"})
