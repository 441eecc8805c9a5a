"""Numbers the paper states, with their source; the defaults of :class:`~granflow.ModelParameters`.

From Soulard et al. (main text and Supplementary Materials): mu_eff = tan 20 deg (fixed from the
large-R stop angle), a = 0.5 (after Quartier et al. 2000), phi_sol in [23.4 deg, 30 deg] for spheres
in 3D (after Albert et al. 1997), and the best-fit xi = 4.7, D = 0.94.
"""

import math

#: Effective friction coefficient of the paper, tan(20 deg). [-]
MU_EFF = math.tan(math.radians(20.0))
#: Energy fraction handed to the static grain in the primary collision. [-]
A_TRANSFER = 0.5
#: Roughness angle of the solid-fluid interface, lower end of the paper's band. [deg]
PHI_SOL = 23.4
#: The band of phi_sol for spheres in 3D quoted by the paper. [deg]
PHI_SOL_BAND = (23.4, 30.0)
#: Bulk size of a cooperative region, best fit of the paper. [grains]
XI = 4.7
#: Fractal dimension of a cooperative region, best fit of the paper. [-]
FRACTAL_DIM = 0.94
