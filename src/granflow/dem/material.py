"""The grains and their contacts, common to every DEM set-up, and small helpers the set-ups share.

Values are the paper's (Supplementary Materials): d = 1 mm, Hertz-Mindlin, restitution 0.5, sliding
friction 0.5, rolling friction 0.01, E = 1 MPa, nu = 0.45. Density 2500 kg/m^3 (glass) is this project's
choice: the paper gives none. Rolling model `epsd2`: its rolling stiffness lets a static packing come to
rest, where the constant-torque `cdt` model chatters, which matters for deciding "stopped".
"""

from __future__ import annotations

import dataclasses
import math

from granflow.dem.errors import ConfigError
from granflow.dem.files import write_json  # noqa: F401  (kept for callers of the old name)

ROLLING_MODELS = ("epsd2", "cdt", "epsd")
#: Largest time step as a fraction of the Rayleigh time: the limit LIGGGHTS' `fix check/timestep/gran`
#: is given in the decks (0.2), checked here before a run so that both engines refuse it alike.
MAX_RAYLEIGH_FRACTION = 0.2


#: The values a set-up's numeric field may hold, by its annotation. (A text field is checked against
#: its allowed values where it is used, which names them.)
_NUMBER_TYPES = {"float": ((int, float), "a number"), "int": ((int,), "an integer")}


def check_field_types(obj):
    """Refuse, with a ConfigError naming the field, a value of the wrong type in a numeric field of a
    set-up dataclass (a string where a number goes, say, from Python; the CLI and study files convert
    theirs first), before a comparison raises TypeError on it."""
    for field in dataclasses.fields(obj):
        if field.type not in _NUMBER_TYPES:
            continue
        types, what = _NUMBER_TYPES[field.type]
        value = getattr(obj, field.name)
        if isinstance(value, bool) or not isinstance(value, types):
            raise ConfigError(f"{field.name} = {value!r} must be {what}")


def require_positive(obj, names):
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{name} = {value!r} must be a positive number")


def check_coverage(value):
    if not 0.0 < value <= 0.54:
        raise ConfigError(f"base_coverage = {value!r} is outside its allowed range (0, 0.54]")


def check_seed(value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"seed = {value!r} must be an integer >= 1")


def prime_seed(n):
    """The smallest prime at or after 10007 + n: LIGGGHTS accepts only primes > 10000 as seeds."""
    k = 10007 + int(n)
    while any(k % f == 0 for f in range(2, int(k**0.5) + 1)):
        k += 1
    return k


@dataclasses.dataclass(frozen=True)
class GrainMaterial:
    """Grain and contact parameters (SI units) and the integration time step."""

    diameter: float = 1e-3  # [m]
    density: float = 2500.0  # [kg/m^3], glass; the paper gives none
    youngs: float = 1e6  # [Pa]
    poisson: float = 0.45
    restitution: float = 0.5
    friction: float = 0.5
    rolling: float = 0.01
    rolling_model: str = "epsd2"
    gravity: float = 9.81  # [m/s^2]
    dt: float = 1e-5  # [s]; about 7 % of the Rayleigh time for these grains

    def __post_init__(self):
        check_field_types(self)
        require_positive(self, ("diameter", "density", "youngs", "gravity", "dt"))
        for name, low, high in (("poisson", 0.0, 0.5), ("restitution", 0.0, 1.0)):
            value = getattr(self, name)
            if not low < value < high:
                raise ConfigError(f"{name} = {value!r} is outside its allowed range ({low:g}, {high:g})")
        for name in ("friction", "rolling"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"{name} = {getattr(self, name)!r} must be >= 0")
        if self.rolling_model not in ROLLING_MODELS:
            raise ConfigError(f"rolling_model = {self.rolling_model!r} must be one of {ROLLING_MODELS}")
        if self.dt > MAX_RAYLEIGH_FRACTION * self.rayleigh_time:
            raise ConfigError(
                f"dt = {self.dt:g} s is {self.dt / self.rayleigh_time:.0%} of these grains' Rayleigh time "
                f"({self.rayleigh_time:.3g} s); at most {MAX_RAYLEIGH_FRACTION:.0%} is allowed: give a smaller dt")

    @property
    def rayleigh_time(self):
        """Rayleigh-wave transit time of one grain, the time-step scale of Hertzian contacts. [s]

        T_R = pi r sqrt(rho / G) / (0.1631 nu + 0.8766), with G = E / (2 (1 + nu)) the shear modulus,
        the form LIGGGHTS' `fix check/timestep/gran` uses. About 1.41e-4 s for the paper's grains.
        """
        shear = self.youngs / (2.0 * (1.0 + self.poisson))
        return math.pi * 0.5 * self.diameter * math.sqrt(self.density / shear) / (0.1631 * self.poisson + 0.8766)

    def steps(self, seconds):
        return max(1, round(seconds / self.dt))

    def variables(self):
        """Deck variables of the material, in SI units."""
        d = self.diameter
        return {
            "d": d, "radius": 0.5 * d, "density": self.density, "youngs": self.youngs, "poisson": self.poisson,
            "restitution": self.restitution, "friction": self.friction, "rolling": self.rolling,
            "rolling_model": self.rolling_model, "gravity": self.gravity, "dt": self.dt, "skin": 0.3 * d,
        }

    def to_dict(self):
        return dataclasses.asdict(self)
