"""Deck templates shipped with the package, resolved into runnable decks, and the glued base layer.

A template is a static LIGGGHTS deck that refers to `${name}` variables. Resolving it puts one
`variable name index value` line per parameter at the top and expands `#@include FILE` lines, so the
resolved deck in a run directory runs by hand with `liggghts -in in.deck`, and `-var name value`
still overrides any parameter.
"""

from __future__ import annotations

import math
import re
from importlib import resources

import numpy as np

from granflow.dem.errors import ConfigError

_VARIABLE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")
_INCLUDE = re.compile(r"^#@include\s+(\S+)\s*$", re.MULTILINE)
_DEFINED = re.compile(r"^\s*(?:variable|label)\s+(\w+)", re.MULTILINE)


def template_text(name):
    """Text of a shipped template (e.g. "plane_prepare.in")."""
    return resources.files("granflow.dem").joinpath("decks", name).read_text()


def resolve_deck(name, variables, title="granflow"):
    """A runnable deck: parameter lines, then the template with its includes expanded.

    Raises ConfigError if the template uses a `${name}` that neither `variables` nor the deck defines.
    """
    body = _INCLUDE.sub(lambda m: template_text(m.group(1)).rstrip("\n"), template_text(name))
    defined = set(_DEFINED.findall(body)) | set(variables)
    missing = sorted(set(_VARIABLE.findall(body)) - defined)
    if missing:
        raise ConfigError(f"deck {name} needs values for: {', '.join(missing)}")
    header = [f"# {title}: resolved from template {name}"]
    for key, value in variables.items():
        text = f"{value:.10g}" if isinstance(value, float) else str(value)
        if not text or any(c.isspace() for c in text):
            raise ConfigError(f"deck variable {key} = {value!r} must be one word")
        header.append(f"variable {key} index {text}")
    return "\n".join(header) + "\n\n" + body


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
