"""granflow: a microscopic model of erosion and sedimentation in dense granular flows.

The model is that of Soulard, Dumont, Salez, Raphael & Damman, "A microscopic picture of erosion
and sedimentation processes in dense granular flows". Angles are in degrees, thicknesses in grain
diameters and energies in units of m g d throughout the public API.
"""

from granflow.angles import (
    Regime,
    critical_angle,
    critical_angles,
    large_thickness_limits,
    minimum_thickness,
    no_solution_reason,
    regime,
    theta_ero,
    theta_sed,
)
from granflow.cooperativity import ANSATZ_FORMS, n_flu, n_sol
from granflow.energy import (
    barrier_energy,
    collision_ratio,
    cycle_step,
    fixed_point_energy,
    kinetic_gain,
    potential_energy,
)
from granflow.datapath import DataNotFoundError, data_dir
from granflow.parameters import DEFAULT_PARAMETERS, PHI_SOL_BAND, ModelParameters

__version__ = "0.1.0"

__all__ = [
    "ANSATZ_FORMS",
    "DEFAULT_PARAMETERS",
    "DataNotFoundError",
    "PHI_SOL_BAND",
    "ModelParameters",
    "Regime",
    "barrier_energy",
    "collision_ratio",
    "critical_angle",
    "critical_angles",
    "cycle_step",
    "data_dir",
    "fixed_point_energy",
    "kinetic_gain",
    "large_thickness_limits",
    "minimum_thickness",
    "n_flu",
    "n_sol",
    "no_solution_reason",
    "potential_energy",
    "regime",
    "theta_ero",
    "theta_sed",
]
