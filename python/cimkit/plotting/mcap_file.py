"""One run as an MCAP file for Foxglove or Rerun, in Foxglove's schemas (protobuf).

Topics (log time = simulation time from 0):
- `/map` (`foxglove.SceneUpdate`, once): lane centerlines, conflict zones, stop lines.
- `/vehicles` (`foxglove.SceneUpdate`, every recorded step): each vehicle as a box coloured by
  kind, its id as a label.
- `/vehicle_state` (JSON, every step): per vehicle its route, arc length, speed, acceleration
  and kind, for plots.
- `/maneuvers` (JSON, every planner cycle): the maneuvers the planner sent, waypoints with their
  time windows and the vehicles to pass after and before.

Everything is in the map's frame `map` (x east, y north [m]).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.plotting.map_lines import stop_lines, zone_lines
from cimkit.simulation import SimResult

FRAME = "map"
KIND_RGBA = {True: (1.0, 0.5, 0.05, 0.9), False: (0.12, 0.47, 0.71, 0.9)}
"""CAV orange, HDV blue, as in the other pictures."""
BOX_HEIGHT = 1.5
"""[m] the boxes' height (the record has only their footprint)."""
STATE_SCHEMA = {
    "type": "object",
    "properties": {
        "t": {"type": "number"},
        "vehicles": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "id": {"type": "integer"},
                    "kind": {"type": "string"},
                    "route": {"type": "string"},
                    "s": {"type": "number"},
                    "speed": {"type": "number"},
                    "accel": {"type": "number"},
                },
            },
        },
    },
}
MANEUVER_SCHEMA = {
    "type": "object",
    "properties": {
        "t": {"type": "number"},
        "maneuvers": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {"vehicle": {"type": "integer"}, "waypoints": {"type": "array"}},
            },
        },
    },
}


def write_mcap(result: SimResult, map_: Map, out: str | Path) -> Path:
    """Writes `result` on `map_` to `out` (an .mcap file)."""
    try:
        from foxglove_schemas_protobuf.Color_pb2 import Color
        from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive as Cube
        from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive as Line
        from foxglove_schemas_protobuf.Point3_pb2 import Point3
        from foxglove_schemas_protobuf.Pose_pb2 import Pose
        from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
        from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity as Entity
        from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion as Deletion
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
        from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive as Text
        from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
        from mcap.writer import Writer
        from mcap_protobuf.schema import register_schema
    except ImportError:
        raise CimkitError("writing MCAP needs the mcap extra: pip install 'cimkit[mcap]'") from None
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)

    def ns(t: float) -> int:
        return round(t * 1e9)

    def line(points_x: Any, points_y: Any, rgba: tuple[float, ...], thickness: float) -> Any:
        pts = [Point3(x=float(x), y=float(y), z=0.0) for x, y in zip(points_x, points_y, strict=True)]
        return Line(
            type=Line.LINE_STRIP,
            thickness=thickness,
            scale_invariant=False,
            points=pts,
            color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
        )

    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="cimkit")
        scene = register_schema(w, SceneUpdate)
        channel = {
            "/map": w.register_channel("/map", "protobuf", scene),
            "/vehicles": w.register_channel("/vehicles", "protobuf", scene),
        }
        for topic, schema in (("/vehicle_state", STATE_SCHEMA), ("/maneuvers", MANEUVER_SCHEMA)):
            sid = w.register_schema(
                name=topic.strip("/"), encoding="jsonschema", data=json.dumps(schema).encode()
            )
            channel[topic] = w.register_channel(topic, "json", sid)

        def emit(topic: str, t: float, payload: bytes) -> None:
            w.add_message(channel[topic], log_time=ns(t), data=payload, publish_time=ns(t))

        lanes = []
        for lane in map_.lane_ids:
            c = map_.lane_centerline(lane)
            lanes.append(line(c["x"][::4], c["y"][::4], (0.6, 0.6, 0.6, 1.0), 0.3))
        colour = {"crossing": (0.84, 0.15, 0.16, 0.6), "merging": (1.0, 0.5, 0.05, 0.6)}
        lanes += [line(xs, ys, colour[kind], 1.0) for kind, xs, ys in zone_lines(map_)]
        stops = [line(xs, ys, (0.0, 0.0, 0.0, 1.0), 0.4) for xs, ys in stop_lines(map_)]
        entity = Entity(frame_id=FRAME, id="map", lines=[*lanes, *stops])
        emit("/map", 0.0, SceneUpdate(entities=[entity]).SerializeToString())

        r = result.record
        routes = result.routes
        times = np.unique(r["t"])
        order = np.argsort(r["t"], kind="stable")
        bounds = [*np.searchsorted(r["t"][order], times, side="left").tolist(), len(order)]
        cycles = sorted(result.cycles, key=lambda c: c["t"])
        k_cycle = 0
        for k, t in enumerate(times):
            rows = order[bounds[k] : bounds[k + 1]]
            while k_cycle < len(cycles) and cycles[k_cycle]["t"] <= t + 1e-9:
                emit("/maneuvers", float(cycles[k_cycle]["t"]), json.dumps(cycles[k_cycle]).encode())
                k_cycle += 1
            entities, state = [], []
            for i in rows:
                cav, h = bool(r["is_cav"][i]), float(r["heading"][i])
                pose = Pose(
                    position=Vector3(x=float(r["x"][i]), y=float(r["y"][i]), z=BOX_HEIGHT / 2),
                    orientation=Quaternion(x=0.0, y=0.0, z=math.sin(h / 2), w=math.cos(h / 2)),
                )
                rgba = KIND_RGBA[cav]
                cube = Cube(
                    pose=pose,
                    size=Vector3(x=float(r["length"][i]), y=float(r["width"][i]), z=BOX_HEIGHT),
                    color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
                )
                label = Text(
                    pose=pose, billboard=True, font_size=14.0, scale_invariant=True, text=str(int(r["id"][i]))
                )
                entity = Entity(frame_id=FRAME, id=f"vehicle {int(r['id'][i])}", cubes=[cube], texts=[label])
                entity.timestamp.FromNanoseconds(ns(float(t)))
                entities.append(entity)
                state.append(
                    {
                        "id": int(r["id"][i]),
                        "kind": "cav" if cav else "hdv",
                        "route": routes[int(r["route"][i])],
                        "s": float(r["s"][i]),
                        "speed": float(r["speed"][i]),
                        "accel": float(r["accel"][i]),
                    }
                )
            # the step's vehicles replace the last step's (a vehicle that left is gone)
            gone = Deletion(type=Deletion.ALL)
            gone.timestamp.FromNanoseconds(ns(float(t)))
            emit("/vehicles", float(t), SceneUpdate(deletions=[gone], entities=entities).SerializeToString())
            emit("/vehicle_state", float(t), json.dumps({"t": float(t), "vehicles": state}).encode())
        w.finish()  # type: ignore[no-untyped-call]
    return path
