"""What any cooperative planner on an edge server exchanges, and no planner owns (the core's
`edge` layer): the environment model the server holds and the maneuvers it sends to CAVs. The
simulator's planner slot and the planners (`cimkit.planners`) both speak it.
"""

from cimkit.edge.maneuver import Maneuver, ManeuverTuple, Waypoint
from cimkit.edge.model import EnvironmentModel

__all__ = ["EnvironmentModel", "Maneuver", "ManeuverTuple", "Waypoint"]
