"""What any cooperative planner on an edge server exchanges, and no planner owns (the core's
`edge` layer): the environment model the server holds, the maneuvers it sends to CAVs, and the
interface of the planner slot between them. The simulator's planner slot, the planners
(`cimkit.planners`) and the service (`cimkit.service`) all speak it.
"""

from cimkit.edge.maneuver import Maneuver, ManeuverTuple, Waypoint
from cimkit.edge.model import EnvironmentModel
from cimkit.edge.planner import Cycle, Planner, PlannerBase, Recorder

__all__ = [
    "Cycle",
    "EnvironmentModel",
    "Maneuver",
    "ManeuverTuple",
    "Planner",
    "PlannerBase",
    "Recorder",
    "Waypoint",
]
