"""What the edge server perceives, when it perceives less than the truth: the environment model
with position noise, late, with status messages lost, and maneuvers lost on their way out.

The paper's simulation hands the planners the true state ("It is assumed that all CAVs receive
their maneuvers reliably" is the paper's own caveat for the pilot site); `cimkit study perception`
asks how much worse it may get. The error model is ours, the simplest one per axis:

- noise: every perceived position off along the vehicle's heading by a Gaussian error of `noise`
  metres (standard deviation), drawn anew every cycle for every vehicle, CAVs and HDVs alike (a
  fused roadside and V2X model). Along the lane only: a fusion at a lane-level junction matches
  its objects to the map, and the planners' association refuses a CAV off its route, as a real
  one would;
- latency: the model a cycle plans on is the world as it was `latency` seconds before (sensing,
  fusion and the uplink), on top of the maneuvers' downlink (`SimConfig.comm_latency`);
- loss: each vehicle's update is lost with probability `loss` every cycle (the model keeps what
  it last received of that vehicle, as old as it is), and each maneuver sent is lost with the same
  probability (its CAV keeps the one it had).

The draws are seeded by the scenario's seed: a run stays deterministic.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from cimkit.edge import EnvironmentModel
from cimkit.errors import ConfigError

if TYPE_CHECKING:
    from cimkit._core import Snapshot
    from cimkit.edge import Maneuver

PERCEPTION_AXES = {
    "noise": ("perception_noise", (0.0, 0.25, 0.5, 1.0), "position noise [m]"),
    "latency": ("perception_latency", (0.0, 0.1, 0.2, 0.5), "perception latency [s]"),
    "loss": ("message_loss", (0.0, 0.1, 0.25, 0.5), "message loss [share]"),
}
"""Each axis of `cimkit study perception`: its `SimConfig` field, its levels, its label."""
FIELDS = ("id", "x", "y", "heading", "speed", "accel", "length", "width", "is_cav", "route", "s")


@dataclass(frozen=True)
class PerceptionError:
    noise: float = 0.0
    """[m] standard deviation of the position error along the vehicle's heading."""
    latency: float = 0.0
    """[s] age of the environment model a cycle plans on."""
    loss: float = 0.0
    """Probability that a vehicle's update, or a maneuver, is lost."""

    def __post_init__(self) -> None:
        ok = all(math.isfinite(x) and x >= 0 for x in (self.noise, self.latency, self.loss))
        if not (ok and self.loss < 1):
            raise ConfigError(
                f"perception error needs noise >= 0 m, latency >= 0 s and 0 <= loss < 1, finite: {self}"
            )

    @property
    def perfect(self) -> bool:
        return self.noise == 0 and self.latency == 0 and self.loss == 0


class Perception:
    """The edge server's view through a `PerceptionError`. Hand it the world's snapshots as they
    are taken (`observe`); `model` gives the environment model of a cycle, `deliver` the
    maneuvers that get through."""

    def __init__(self, error: PerceptionError, seed: int) -> None:
        self.error = error
        self._rng = np.random.default_rng([seed, 0x9E3779B9])
        self._snapshots: deque[Snapshot] = deque()
        self._last: dict[int, dict[str, Any]] = {}

    def observe(self, snap: Snapshot) -> None:
        self._snapshots.append(snap)

    def _as_of(self, t: float) -> Snapshot:
        """The newest snapshot taken at or before t - latency (the first one while none is)."""
        due = t - self.error.latency + 1e-9
        while len(self._snapshots) > 1 and self._snapshots[1]["t"] <= due:
            self._snapshots.popleft()
        return self._snapshots[0]

    def model(self, t: float) -> EnvironmentModel:
        snap = self._as_of(t)
        if self.error.perfect:
            return EnvironmentModel.from_snapshot(snap)
        fields: dict[str, Any] = {f: np.asarray(snap[f]) for f in FIELDS}  # type: ignore[literal-required]
        rows: list[dict[str, Any]] = []
        lost = self._rng.random(len(snap["id"])) < self.error.loss
        for k, vid in enumerate(snap["id"]):
            if lost[k]:
                old = self._last.get(int(vid))
                if old is not None:
                    rows.append(old)
                continue
            row = {f: fields[f][k] for f in FIELDS}
            self._last[int(vid)] = row
            rows.append(row)
        cols = {f: np.array([r[f] for r in rows], dtype=fields[f].dtype) for f in FIELDS}
        if self.error.noise > 0:
            along = self._rng.normal(0.0, self.error.noise, len(rows))
            cols["x"] = cols["x"] + along * np.cos(cols["heading"])
            cols["y"] = cols["y"] + along * np.sin(cols["heading"])
        return EnvironmentModel.from_snapshot({**cols, "t": snap["t"]})  # type: ignore[typeddict-item]

    def deliver(self, maneuvers: Sequence[Maneuver]) -> list[Maneuver]:
        if self.error.loss == 0:
            return list(maneuvers)
        kept = self._rng.random(len(maneuvers)) >= self.error.loss
        return [m for m, k in zip(maneuvers, kept, strict=True) if k]
