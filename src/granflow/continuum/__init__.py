"""Depth-averaged erosion-deposition flows with the model's two angles (or one, BCRE/BRdG).

A static bed h(x, t) and a rolling layer R(x, t) exchange grains only below theta_sed(R) and above
theta_ero(R): :mod:`~granflow.continuum.closures` (thresholds, rates, velocity),
:mod:`~granflow.continuum.solver` (finite volumes), :mod:`~granflow.continuum.scenarios` (fed heap,
released mass, the DEM box), :mod:`~granflow.continuum.analytic` (single-angle closed forms),
:mod:`~granflow.continuum.dem` (fits to the DEM heaps), :mod:`~granflow.continuum.figures`,
:mod:`~granflow.continuum.io`; ``granflow flow ...`` on the command line.
"""
