"""Deck templates shipped with the package, resolved into runnable decks, and the glued base layer.

A template is a static deck of one engine family (folder `decks/` for LIGGGHTS; see
:data:`granflow.dem.engine.ENGINES`) that refers to `${name}` variables. Shared blocks (the header,
the material, the kinetic-energy thermo) are separate shipped files that each deck reads with the
engine's own `include FILE`; they are copied beside the deck into the run directory, so the resolved
deck runs by hand with `liggghts -in in.deck` there, and `-var name value` still overrides any
parameter. Resolving puts one `variable name index value` line per parameter at the top. A file may
declare `#@choices NAME a b c`: the only values the deck can run for that variable (checked before a run).
Older `#@include FILE` lines are still expanded in place.
"""

from __future__ import annotations

import math
import re
from importlib import resources

import numpy as np

from granflow.dem.errors import ConfigError

_VARIABLE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")
_EXPAND = re.compile(r"^#@include\s+(\S+)\s*$", re.MULTILINE)
_INCLUDE = re.compile(r"^\s*include\s+(\S+)\s*$", re.MULTILINE)
_CHOICES = re.compile(r"^#@choices\s+(\w+)\s+(.+?)\s*$", re.MULTILINE)
_DEFINED = re.compile(r"^\s*(?:variable|label)\s+(\w+)", re.MULTILINE)
#: A string deck variable that is not a declared choice must be a plain file name or path.
_SAFE_WORD = re.compile(r"^[A-Za-z0-9_.,+/-]+$")


def _folder(engine):
    from granflow.dem.engine import engine_family

    root = resources.files("granflow.dem")
    for part in engine_family(engine).deck_dir.split("/"):
        root = root.joinpath(part)
    return root


def template_text(name, engine="liggghts"):
    """Text of a shipped template of an engine family (e.g. "plane_prepare.in")."""
    path = _folder(engine).joinpath(name)
    if not path.is_file():
        raise ConfigError(f"engine {engine!r} has no deck {name!r}")
    return _EXPAND.sub(lambda m: template_text(m.group(1), engine).rstrip("\n"), path.read_text())


def deck_includes(name, engine="liggghts"):
    """Shipped files a template reads with `include` (recursively): name -> text. Other includes
    (files a set-up writes, such as base.in) are left to the set-up."""
    folder, found, todo = _folder(engine), {}, [template_text(name, engine)]
    while todo:
        for included in _INCLUDE.findall(todo.pop()):
            if included not in found and folder.joinpath(included).is_file():
                found[included] = template_text(included, engine)
                todo.append(found[included])
    return found


def deck_choices(name, engine="liggghts"):
    """Values a template (with its includes) can run, per variable declared with `#@choices`."""
    texts = [template_text(name, engine), *deck_includes(name, engine).values()]
    return {var: tuple(values.split()) for text in texts for var, values in _CHOICES.findall(text)}


def check_variables(name, variables, engine="liggghts"):
    """Raise ConfigError unless every `${name}` the deck uses has a value and every declared choice holds."""
    texts = [template_text(name, engine), *deck_includes(name, engine).values()]
    body = "\n".join(texts)
    defined = set(_DEFINED.findall(body)) | set(variables)
    missing = sorted(set(_VARIABLE.findall(body)) - defined)
    if missing:
        raise ConfigError(f"deck {name} needs values for: {', '.join(missing)}")
    for var, allowed in deck_choices(name, engine).items():
        if var in variables and str(variables[var]) not in allowed:
            raise ConfigError(f"{var} = {variables[var]!r} cannot be run by the {engine} deck {name}; "
                              f"it provides {allowed}")
    choices = deck_choices(name, engine)
    for key, value in variables.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise ConfigError(f"deck variable {key} = {value!r} must be a number or a name")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"deck variable {key} = {value!r} must be finite")
        if isinstance(value, str) and key not in choices and not _SAFE_WORD.match(value):
            raise ConfigError(f"deck variable {key} = {value!r} must be one word of letters, digits and ._-/")


def resolve_deck(name, variables, title="granflow", engine="liggghts"):
    """A runnable deck: parameter lines, then the template. Shipped files it includes are listed by
    :func:`deck_includes` and must be written beside it (the deck templates do that).

    Raises ConfigError if the template uses a `${name}` that neither `variables` nor the deck defines,
    or a variable is outside the values the deck declares it can run.
    """
    check_variables(name, variables, engine)
    header = [f"# {title}: resolved from the {engine} template {name}"]
    for key, value in variables.items():
        text = f"{value:.10g}" if isinstance(value, float) else str(value)
        header.append(f"variable {key} index {text}")
    return "\n".join(header) + "\n\n" + template_text(name, engine)


def random_monolayer(length, width, coverage, seed, *, max_attempts_per_grain=4000):
    """Centres of a random sequential adsorption monolayer of unit discs in a periodic rectangle.

    Parameters
    ----------
    length, width : float
        Periodic rectangle. [grain diameters]
    coverage : float
        Area fraction of the discs, in (0, 0.54]; RSA jams near 0.547. [-]
    seed : int

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Disc centres. [grain diameters]
    """
    if not 0.0 < coverage <= 0.54:
        raise ConfigError(f"base_coverage = {coverage:g} is outside its allowed range (0, 0.54] (RSA jams at 0.547)")
    area = length * width
    n_target = max(1, round(coverage * area / (math.pi / 4.0)))
    rng = np.random.default_rng(seed)
    box = np.array([length, width])
    centres = np.empty((n_target, 2))
    n = 0
    for _ in range(n_target * max_attempts_per_grain // 64 + 1):
        for candidate in rng.uniform((0.0, 0.0), box, size=(64, 2)):
            delta = centres[:n] - candidate
            delta -= box * np.round(delta / box)
            if n == 0 or np.min(np.einsum("ij,ij->i", delta, delta)) >= 1.0:
                centres[n] = candidate
                n += 1
                if n == n_target:
                    return centres
    raise ConfigError(f"could not place a base of coverage {coverage:g} on {length:g} x {width:g} d; lower it")


def base_commands(centres, diameter):
    """LIGGGHTS commands creating the glued base grains (type 2) at height d/2. [SI units]"""
    z = 0.5 * diameter
    return "".join(
        f"create_atoms 2 single {x * diameter:.9e} {y * diameter:.9e} {z:.9e} units box\n" for x, y in centres
    )


#: Grid spacing of the saturated monolayer's candidate points. [grain diameters]
SATURATION_SPACING = 0.025


def saturated_monolayer(length, width, seed, *, spacing=SATURATION_SPACING, periodic_length=True, exclusion=1.0):
    """Centres of a random sequential adsorption monolayer run to saturation (jamming): unit discs
    in a rectangle, periodic (or closed along its length, `periodic_length`), added at random until no
    gap is left that can hold one more.

    Candidate centres are the points of a grid of about `spacing` (fitted to the box), taken once each
    in a random order and kept when no kept centre is closer than `exclusion`. At one diameter this is
    RSA on a fine lattice, whose saturation coverage tends to the continuum's jamming limit, 0.5472
    (Hinrichsen, Feder and Jossang, J. Stat. Phys. 44, 793 (1986)), from below as the spacing falls (a
    gap smaller than the grid stays empty); a smaller exclusion gives overlapping discs. At 0.025 d
    the mean over 12 seeds is 0.542 on 40 d x 20 d (0.538 at 0.05 d); one footprint of 20 d x 10 d
    scatters by about 0.01 (a disc or two) from seed to seed.

    Parameters
    ----------
    length, width : float
        The rectangle, each side >= 2; the width is periodic. [grain diameters]
    seed : int
    spacing : float
        Candidate grid spacing, in (0, 0.25]. [grain diameters]
    periodic_length : bool
        False: the rectangle is closed along its length, centres lie in [0, length] with both ends
        filled to saturation (a strip between two walls, as the reduced heap's wedge); the width stays
        periodic.
    exclusion : float
        Closest two centres may come, in (0, 1]: below 1 the discs overlap (glued grains may: their
        contacts are excluded) and no gap wider than about `exclusion` is left. [grain diameters]

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Disc centres. [grain diameters]
    """
    if not (length >= 2.0 and width >= 2.0):
        raise ConfigError(f"footprint {length:g} x {width:g} d is too small for a saturated base (each side >= 2 d)")
    if not 0.0 < spacing <= 0.25:
        raise ConfigError(f"spacing = {spacing!r} is outside its allowed range (0, 0.25] d")
    if not 0.0 < exclusion <= 1.0:
        raise ConfigError(f"exclusion = {exclusion!r} is outside its allowed range (0, 1] d")
    nx, ny = math.ceil(length / spacing), math.ceil(width / spacing)
    hx, hy = length / nx, width / ny
    kx, ky = math.ceil(exclusion / hx), math.ceil(exclusion / hy)
    ox, oy = np.meshgrid(np.arange(-kx, kx + 1), np.arange(-ky, ky + 1), indexing="ij")
    inside = (ox * hx) ** 2 + (oy * hy) ** 2 < exclusion ** 2
    ox, oy = ox[inside], oy[inside]
    # A closed length has nx + 1 candidate columns (both ends) and a margin of kx columns either side
    # that the exclusion may mark but no disc is drawn from; a periodic one wraps instead.
    pad = 0 if periodic_length else kx
    columns = nx if periodic_length else nx + 1
    free = np.ones((columns + 2 * pad, ny), dtype=bool)
    kept = []
    for flat in np.random.default_rng(seed).permutation(columns * ny):
        i, j = divmod(int(flat), ny)
        if free[i + pad, j]:
            kept.append((i, j))
            rows = (i + ox) % nx if periodic_length else i + pad + ox
            free[rows, (j + oy) % ny] = False
    cells = np.array(kept, dtype=float)
    return cells * np.array([hx, hy])
