"""The planner slot's interface: what a cooperative planner is (`Planner`) and the vocabulary it
speaks with the simulator or a vehicle (`cimkit.edge`: `EnvironmentModel` in, `Maneuver` out)."""

from __future__ import annotations

from typing import Protocol

from cimkit.edge import EnvironmentModel, Maneuver, Waypoint


class Planner(Protocol):
    """A cooperative planner: every `period` seconds it gets the environment model; the
    maneuvers it returns reach their CAVs after `latency` plus the communication latency."""

    name: str
    period: float
    """[s] between planning runs."""
    latency: float
    """Fixed planning latency [s] added before maneuvers are sent."""

    def plan(self, em: EnvironmentModel) -> list[Maneuver]: ...


__all__ = ["EnvironmentModel", "Maneuver", "Planner", "Waypoint"]
