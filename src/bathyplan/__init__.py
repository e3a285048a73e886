"""bathyplan: plan and evaluate AUV bathymetric surveys.

Folders by domain:

- :mod:`bathyplan.world`: the simulated world (bathymetry and its loaders, survey areas and
  scenarios, the vehicle and its Dubins paths, navigation drift, the multibeam echosounder).
- :mod:`bathyplan.planners`: the planner interface and the planners.
- :mod:`bathyplan.survey`: the survey loop on a simulated clock, its outputs and figures.
- :mod:`bathyplan.cli`: the ``bathyplan`` command line.
"""

from bathyplan.errors import BathyplanError

__all__ = ["BathyplanError"]
__version__ = "0.1.0"
