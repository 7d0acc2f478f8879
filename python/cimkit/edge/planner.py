"""The planner slot's interface: what a cooperative planner is to the simulator, the evaluation
and the service (`Planner`), the defaults every planner may inherit (`PlannerBase`), and a
wrapper that keeps what any planner saw and sent (`Recorder`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

from cimkit.edge.maneuver import Maneuver
from cimkit.edge.model import EnvironmentModel


class Planner(Protocol):
    """A cooperative planner: every `period` seconds it gets the environment model; the
    maneuvers it returns reach their CAVs after `latency` plus the communication latency."""

    name: str
    period: float
    """[s] between planning runs."""
    latency: float
    """Fixed planning latency [s] added before maneuvers are sent."""
    wall_clock: bool
    """True for a planner that lives on the wall clock (vehicle clients of a real-time
    service): it runs only in real time (`SimConfig(realtime=1.0)`)."""

    def plan(self, em: EnvironmentModel) -> list[Maneuver]: ...

    def stats(self) -> dict[str, Any]:
        """What the planner counted so far (the service's counts, clients opened, ...)."""
        ...

    def close(self) -> None:
        """Releases what the planner holds (network sessions); it plans no more."""
        ...


class PlannerBase:
    """The members of `Planner` that most planners need not write: not on the wall clock,
    nothing counted, nothing to release."""

    wall_clock = False

    def stats(self) -> dict[str, Any]:
        return {}

    def close(self) -> None:
        return None


@dataclass(frozen=True)
class Cycle:
    """One planning cycle as a `Recorder` saw it."""

    em: EnvironmentModel
    maneuvers: list[Maneuver]
    seconds: float
    """Wall-clock time the planner took [s]."""


class Recorder:
    """Any planner, with every cycle kept (`cycles`, `sent`): for tests, benchmarks and studies
    that ask what a planner saw and did. It is the planner it wraps to the simulator."""

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        self.name, self.period, self.latency = planner.name, planner.period, planner.latency
        self.wall_clock = planner.wall_clock
        self.cycles: list[Cycle] = []

    @property
    def sent(self) -> list[Maneuver]:
        """Every maneuver sent, in order."""
        return [m for c in self.cycles for m in c.maneuvers]

    def plan(self, em: EnvironmentModel) -> list[Maneuver]:
        started = time.perf_counter()
        out = self.planner.plan(em)
        self.cycles.append(Cycle(em, out, time.perf_counter() - started))
        return out

    def stats(self) -> dict[str, Any]:
        return self.planner.stats()

    def close(self) -> None:
        self.planner.close()
