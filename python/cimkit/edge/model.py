"""The environment model an edge server holds (the paper's eq. 2): every vehicle's pose, speed,
size and CAV flag, and the route of CAVs (they share it; HDV routes are unknown)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from cimkit._core import EmArrays, Snapshot


@dataclass(frozen=True)
class EnvironmentModel:
    """What the edge server sees at time `t` [s], one array per field ([m], [rad], [m/s],
    [m/s^2]). `route` is the route index for CAVs and -1 for HDVs (unknown)."""

    t: float
    id: npt.NDArray[np.uint32]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    heading: npt.NDArray[np.float64]
    speed: npt.NDArray[np.float64]
    accel: npt.NDArray[np.float64]
    length: npt.NDArray[np.float64]
    width: npt.NDArray[np.float64]
    is_cav: npt.NDArray[np.bool_]
    route: npt.NDArray[np.int64]
    s: npt.NDArray[np.float64]

    def arrays(self) -> EmArrays:
        """The fields the core's planners take (route as int64, -1 for HDVs)."""
        return {
            "id": self.id,
            "x": self.x,
            "y": self.y,
            "heading": self.heading,
            "speed": self.speed,
            "length": self.length,
            "is_cav": self.is_cav,
            "route": np.ascontiguousarray(self.route, np.int64),
        }

    @classmethod
    def from_snapshot(cls, snap: Snapshot) -> EnvironmentModel:
        """From a world's snapshot (`_core.World.snapshot`): HDV routes are forgotten."""
        route = np.where(snap["is_cav"], snap["route"].astype(np.int64), -1)
        return cls(
            t=float(snap["t"]),
            id=snap["id"],
            x=snap["x"],
            y=snap["y"],
            heading=snap["heading"],
            speed=snap["speed"],
            accel=snap["accel"],
            length=snap["length"],
            width=snap["width"],
            is_cav=snap["is_cav"],
            route=route,
            s=snap["s"],
        )
