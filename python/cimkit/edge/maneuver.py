"""Cooperative maneuvers as a planner sends them to a CAV (the paper's eq. 1, the fields of the
research group's maneuver coordination message, uulm-mrm/v2x_etsi_asn1): at most two
waypoints, each to be crossed within a time window, with the vehicles
to pass it after and before."""

from __future__ import annotations

from dataclasses import dataclass

WaypointTuple = tuple[float, float, float, int | None, int | None]
"""A waypoint as the core passes it: (s, t_min, t_max, preceding, following)."""
ManeuverTuple = tuple[int, int, int, list[WaypointTuple]]
"""A maneuver as the core passes it: (vehicle, maneuver_id, update_id, waypoints)."""


@dataclass(frozen=True)
class Waypoint:
    """mu = (p, t_min, t_max, preceding, following): cross route arc length `s` [m] within
    [t_min, t_max] (simulation time [s])."""

    s: float
    t_min: float
    t_max: float
    preceding: int | None = None
    following: int | None = None


@dataclass(frozen=True)
class Maneuver:
    """At most two waypoints; none withdraws the CAV's maneuver of this id."""

    vehicle: int
    maneuver_id: int
    update_id: int
    waypoints: tuple[Waypoint, ...]

    @classmethod
    def from_core(cls, m: ManeuverTuple) -> Maneuver:
        vehicle, maneuver_id, update_id, wps = m
        return cls(vehicle, maneuver_id, update_id, tuple(Waypoint(*w) for w in wps))

    def to_core(self) -> ManeuverTuple:
        wps = [(w.s, w.t_min, w.t_max, w.preceding, w.following) for w in self.waypoints]
        return (self.vehicle, self.maneuver_id, self.update_id, wps)
