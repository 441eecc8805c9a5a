"""The model's parameter set: one immutable, validated bundle with the paper's values as defaults."""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Union

import numpy as np

from granflow.checks import check_mu_eff, check_phi_sol, check_range
from granflow.constants import A_TRANSFER, FRACTAL_DIM, MU_EFF, PHI_SOL, PHI_SOL_BAND, XI
from granflow.cooperativity import cooperative_length, resolve_ansatz

__all__ = ["A_TRANSFER", "DEFAULT_PARAMETERS", "FRACTAL_DIM", "MU_EFF", "ModelParameters", "PHI_SOL", "PHI_SOL_BAND", "XI"]

AnsatzLike = Union[str, Callable]


@dataclasses.dataclass(frozen=True)
class ModelParameters:
    """The five dimensionless parameters of the model, plus the cooperativity ansatz.

    Parameters
    ----------
    mu_eff : float
        Effective (sliding + rolling) friction coefficient, > 0. [-]
    a : float
        Fraction of the incoming energy handed to the static grain in the primary collision, in (0, 1). [-]
    phi_sol : float
        Roughness angle of the solid-fluid interface, in (0, 90). [deg]
    xi : float
        Bulk number of grains in a cooperative region, > 0. [grains]
    D : float
        Fractal dimension of a cooperative region, > 0. [-]
    ansatz : str or callable
        N_flu(R): the name of a built-in form (see :data:`granflow.cooperativity.ANSATZ_FORMS`) or a
        callable ``f(R, xi, D) -> N_flu`` that broadcasts over numpy arrays and returns xi at R = inf.

    Raises
    ------
    ValueError
        On construction, naming the parameter, its value and the allowed range; also when the
        cooperative length xi^(1/D) overflows a float.

    References
    ----------
    .. [1] P. Soulard, D. Dumont, T. Salez, E. Raphaël and P. Damman, "A microscopic picture of
       erosion and sedimentation processes in dense granular flows". The five parameters and the
       defaults are listed after Eq. (7).
    """

    mu_eff: float = MU_EFF
    a: float = A_TRANSFER
    phi_sol: float = PHI_SOL
    xi: float = XI
    D: float = FRACTAL_DIM
    ansatz: AnsatzLike = "exponential"

    def __post_init__(self):
        for name in ("mu_eff", "a", "phi_sol", "xi", "D"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"{name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{name} = {value} must be finite")
            object.__setattr__(self, name, float(value))
        check_mu_eff(self.mu_eff)
        check_range("a", self.a, 0.0, 1.0)
        check_phi_sol(self.phi_sol)
        check_range("xi", self.xi, 0.0, math.inf)
        check_range("D", self.D, 0.0, math.inf)
        cooperative_length(self.xi, self.D)  # xi^(1/D) must be a finite float
        resolve_ansatz(self.ansatz)

    @property
    def friction_angle(self):
        """arctan(mu_eff), the angle below which a grain gains no kinetic energy. [deg]"""
        return math.degrees(math.atan(self.mu_eff))

    def replace(self, **changes):
        """A copy with some values changed, validated again."""
        return dataclasses.replace(self, **changes)

    def to_dict(self):
        """Plain values for JSON; a callable ansatz is written by its name."""
        out = dataclasses.asdict(self)
        if callable(self.ansatz):
            out["ansatz"] = getattr(self.ansatz, "__name__", repr(self.ansatz))
        return out


DEFAULT_PARAMETERS = ModelParameters()
