"""The planner slot's interface, as the planners see it: what a cooperative planner is
(`Planner`, defined with the vocabulary it speaks in `cimkit.edge`: `EnvironmentModel` in,
`Maneuver` out)."""

from cimkit.edge import EnvironmentModel, Maneuver, Planner, PlannerBase, Recorder, Waypoint

__all__ = ["EnvironmentModel", "Maneuver", "Planner", "PlannerBase", "Recorder", "Waypoint"]
