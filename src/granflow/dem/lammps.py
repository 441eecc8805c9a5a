"""LAMMPS as granflow's second DEM engine: where it is, how its log reads, and the contact-parameter mapping.

granflow's grains are defined once (:class:`granflow.dem.material.GrainMaterial`) in LIGGGHTS's terms:
Hertz-Mindlin with material constants (E, nu), a restitution coefficient, Coulomb sliding friction and
the `epsd2` rolling resistance. LAMMPS's `pair_style granular` (GRANULAR package) builds the same contact
from sub-models; this module turns the material into the numbers its decks (``decks/lammps/``) need:

========================  ==============================================  ==================================
ingredient                LIGGGHTS 3.8 (decks/material.in)                LAMMPS (decks/lammps/material.in)
========================  ==============================================  ==================================
normal elastic            ``model hertz``, E and nu per type               ``hertz/material E e nu``
normal damping            from e (Tsuji form, built in)                    ``damping coeff_restitution``
tangential elastic        ``tangential history``, k_t = 8 G* sqrt(R* dn)   ``tangential mindlin NULL ...``
tangential damping        gamma_t, same form as gamma_n with S_t           ``x_gamma_t`` = gamma_t / gamma_n
sliding limit             mu_s                                             mu_s
rolling                   ``epsd2``: k_r = k_t R*^2, no dashpot,           ``rolling sds k_roll 0 mu_r``
                          torque <= mu_r |F_n| R*
========================  ==============================================  ==================================

The one ingredient that does not map exactly is the rolling stiffness: LIGGGHTS's grows with the overlap
(k_t does), LAMMPS's ``k_roll`` is a constant. :func:`rolling_stiffness` takes k_t at a reference
contact: two grains pressed together by one grain's weight. The limit torque, which governs a rolling
grain and hence the flow, is the same in both; the stiffness only sets how far a resting contact turns
(a rotation of order mu_r F_n / (k_t R*), about 1e-3 rad here) before it yields. docs/lammps.rst gives
the derivations.

The pip wheel ``lammps[mpi]`` ships the executable as the console script ``lmp`` in the virtual
environment's ``bin`` and links MPICH, whose ``mpiexec`` it installs beside it; more than one rank
must be launched with that ``mpiexec``, not with a system Open MPI ``mpirun``.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import sys

#: The contact models the LAMMPS decks implement (``rolling sds`` mirrors LIGGGHTS epsd2 only).
ROLLING_MODELS = ("epsd2",)

#: LAMMPS writes "LAMMPS (22 Jul 2025 - Update 4)" as its log's first line.
VERSION_PATTERN = re.compile(r"^LAMMPS \(([^)]+)\)", re.MULTILINE)

LOG_NAME = "log.lammps"
DECK_DIR = "decks/lammps"


def _venv_tool(name):
    """`name` beside the running Python (the virtual environment's bin), else the bare name for PATH."""
    candidate = os.path.join(os.path.dirname(sys.executable), name)
    return candidate if os.access(candidate, os.X_OK) else name


def default_binary():
    """The LAMMPS executable: the `lmp` console script of this environment's `lammps` wheel, else `lmp`."""
    return _venv_tool("lmp")


def default_launcher():
    """MPI launcher argv for the wheel's MPICH build: the `mpiexec` beside its `lmp` ("{ranks}" is the rank count).

    The wheel installs MPICH's `mpiexec` (and an `mpirun`) into the same ``bin`` folder as `lmp`; an Open MPI
    `mpirun` would start that many one-rank copies instead. The bare name is returned if none is found.
    """
    lmp = find_binary()
    if lmp is not None:
        beside = os.path.join(os.path.dirname(os.path.abspath(lmp)), "mpiexec")
        if os.access(beside, os.X_OK):
            return (beside, "-n", "{ranks}")
    return (_venv_tool("mpiexec"), "-n", "{ranks}")


def find_binary(binary=None):
    """Path of the LAMMPS executable, or None if it is not installed."""
    return shutil.which(binary or default_binary())


def engine_version(log_text):
    """LAMMPS's version string from the head of its log, e.g. '22 Jul 2025 - Update 4' ('' if absent)."""
    match = VERSION_PATTERN.search(log_text)
    return match.group(1).strip() if match else ""


# --------------------------------------------------------------------------------------------------
# Contact mechanics of two like spheres (or a sphere on a wall of the same material)
# --------------------------------------------------------------------------------------------------


def effective_modulus(youngs, poisson):
    """Effective Young's modulus of two bodies of one material, E* = E / (2 (1 - nu^2)). [Pa]

    Both engines mix E* = 1 / ((1 - nu_i^2)/E_i + (1 - nu_j^2)/E_j); a flat wall has the base grains'
    material (LIGGGHTS ``primitive type 2``) or, in LAMMPS, the coefficients of its own fix, here the same.
    """
    return youngs / (2.0 * (1.0 - poisson**2))


def effective_shear_modulus(youngs, poisson):
    """Effective shear modulus of two bodies of one material, G* = E / (4 (2 - nu)(1 + nu)). [Pa]"""
    return youngs / (4.0 * (2.0 - poisson) * (1.0 + poisson))


def hertz_overlap(force, reff, youngs, poisson):
    """Overlap of a Hertz contact carrying `force`: F = (4/3) E* sqrt(R*) dn^(3/2) solved for dn. [m]"""
    return (3.0 * force / (4.0 * effective_modulus(youngs, poisson) * math.sqrt(reff))) ** (2.0 / 3.0)


def tangential_stiffness(overlap, reff, youngs, poisson):
    """Mindlin tangential stiffness k_t = 8 G* sqrt(R* dn), as LIGGGHTS and LAMMPS ``mindlin NULL``. [N/m]"""
    return 8.0 * effective_shear_modulus(youngs, poisson) * math.sqrt(reff * overlap)


def tangential_damping_ratio(poisson):
    """LAMMPS ``x_gamma_t``: the tangential damping coefficient as a multiple of the normal one. [-]

    LIGGGHTS's Hertz model damps both directions in one form, gamma = -2 sqrt(5/6) beta sqrt(S m*),
    with S_n = 2 E* sqrt(R* dn) normally and S_t = 8 G* sqrt(R* dn) tangentially, so
    gamma_t / gamma_n = sqrt(S_t / S_n) = sqrt(4 G* / E*) = sqrt(2 (1 - nu) / (2 - nu)), independent of
    the overlap; LAMMPS ``tangential mindlin`` takes exactly this ratio. For nu = 0.45 it is 0.8424.
    """
    return math.sqrt(2.0 * (1.0 - poisson) / (2.0 - poisson))


def reference_contact(material):
    """The contact at which the constant LAMMPS rolling stiffness is matched to LIGGGHTS's.

    Two grains (R* = d/4) pressed together by one grain's weight m g.

    Returns
    -------
    dict
        reff [m], force [N], overlap [m].
    """
    d = material.diameter
    mass = material.density * math.pi / 6.0 * d**3
    reff = d / 4.0
    force = mass * material.gravity
    return {"reff": reff, "force": force, "overlap": hertz_overlap(force, reff, material.youngs, material.poisson)}


def rolling_stiffness(material):
    """LAMMPS ``k_roll`` giving LIGGGHTS epsd2's rolling stiffness at the reference contact. [N/m]

    Notes
    -----
    LIGGGHTS epsd2 adds k_r omega_t dt to the rolling torque each step, with k_r = k_t R*^2 and omega_t
    the relative angular velocity in the contact plane; LAMMPS ``rolling sds`` accumulates a rolling
    displacement xi += v_roll dt with |v_roll| = R* |omega_t| and applies a torque R* k_roll xi. The two
    increments agree when k_roll = k_t. LIGGGHTS's k_t = 8 G* sqrt(R* dn) depends on the overlap; LAMMPS's
    k_roll is a constant, taken at :func:`reference_contact`. Both cap the torque at mu_r |F_n| R*, and
    epsd2 has no rolling dashpot, so ``gamma_roll`` = 0.
    """
    ref = reference_contact(material)
    return tangential_stiffness(ref["overlap"], ref["reff"], material.youngs, material.poisson)


def contact_variables(material):
    """Deck variables the LAMMPS material deck needs beyond the material's own (SI units).

    Raises
    ------
    ValueError
        If the material's rolling model has no LAMMPS counterpart here.
    """
    if material.rolling_model not in ROLLING_MODELS:
        raise ValueError(
            f"rolling_model = {material.rolling_model!r} has no LAMMPS deck; the LAMMPS decks implement {ROLLING_MODELS}"
        )
    return {
        "xgammat": tangential_damping_ratio(material.poisson),
        "k_roll": rolling_stiffness(material),
        "gamma_roll": 0.0,
    }


def rolling_deceleration(rolling, gravity=9.81):
    """Deceleration of a solid sphere rolling without slip on a flat plane under a rolling torque
    mu_r R m g, a = (5/7) mu_r g. [m/s^2]

    Notes
    -----
    With v = omega R, m dv/dt = F_t and I domega/dt = -F_t R - mu_r m g R, I = (2/5) m R^2, so
    (1 + 2/5) m a = -mu_r m g. The friction force this needs, m a = (5/7) mu_r m g, is far below
    mu_s m g, so the sphere does not slip.
    """
    return 5.0 / 7.0 * rolling * gravity
