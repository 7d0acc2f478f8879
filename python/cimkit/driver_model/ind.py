"""A loader for the inD drone dataset's file format (Bock et al. 2020; the data needs a licence
from ika, RWTH Aachen, and is not shipped). A recording `XX` is three CSV files:
`XX_recordingMeta.csv` (one row: frameRate, speedLimit, UTM origin, ...), `XX_tracksMeta.csv`
(one row per track: trackId, initialFrame, finalFrame, width, length, class) and `XX_tracks.csv`
(one row per track and frame: xCenter, yCenter, heading [deg], xVelocity, yVelocity, ...).

`on_map` places the vehicle tracks of a recording on a cimkit map of the same junction (routes
found by projection), giving trajectories for `gap_data.gap_samples`.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cimkit.driver_model.gap_data import Trajectory
from cimkit.errors import CimkitError, QueryError
from cimkit.map import Map

TRACK_COLUMNS = ("trackId", "frame", "xCenter", "yCenter", "heading", "xVelocity", "yVelocity")
META_COLUMNS = ("trackId", "initialFrame", "finalFrame", "width", "length", "class")
VEHICLE_CLASSES = ("car", "truck_bus", "truck", "van")


class IndFormatError(CimkitError):
    """An inD file is missing, lacks a column or holds a value that is not a number."""


@dataclass(frozen=True)
class Track:
    id: int
    kind: str
    """inD class: car, truck_bus, pedestrian, bicycle, ..."""
    width: float
    length: float
    frame: npt.NDArray[np.int64]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    heading: npt.NDArray[np.float64]
    """[rad] (inD stores degrees)"""
    speed: npt.NDArray[np.float64]


@dataclass(frozen=True)
class Recording:
    id: str
    frame_rate: float
    speed_limit: float
    """[m/s] (inD stores km/h)"""
    utm_origin: tuple[float, float]
    tracks: list[Track]

    def vehicles(self) -> list[Track]:
        return [t for t in self.tracks if t.kind in VEHICLE_CLASSES]


def _rows(path: Path, needed: tuple[str, ...]) -> list[dict[str, str]]:
    if not path.is_file():
        raise IndFormatError(f"{path}: no such file")
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = [c for c in needed if c not in (reader.fieldnames or [])]
        if missing:
            raise IndFormatError(f"{path}: missing column(s) {', '.join(missing)}")
        return list(reader)


def _number(path: Path, line: int, row: dict[str, str], column: str) -> float:
    try:
        value = float(row[column])
    except (TypeError, ValueError):
        raise IndFormatError(f"{path}:{line}: {column} is not a number: {row[column]!r}") from None
    if not np.isfinite(value):
        raise IndFormatError(f"{path}:{line}: {column} is not finite")
    return value


def load_recording(directory: str | Path, recording: str) -> Recording:
    """Reads recording `recording` (e.g. "07") from an inD `data` directory."""
    d = Path(directory)
    meta_path = d / f"{recording}_recordingMeta.csv"
    meta = _rows(meta_path, ("frameRate", "speedLimit", "xUtmOrigin", "yUtmOrigin"))
    if len(meta) != 1:
        raise IndFormatError(f"{meta_path}: expected one row, found {len(meta)}")
    m = meta[0]
    frame_rate = _number(meta_path, 2, m, "frameRate")
    speed_limit = _number(meta_path, 2, m, "speedLimit") / 3.6
    origin = (_number(meta_path, 2, m, "xUtmOrigin"), _number(meta_path, 2, m, "yUtmOrigin"))
    tm_path = d / f"{recording}_tracksMeta.csv"
    metas = {}
    for line, row in enumerate(_rows(tm_path, META_COLUMNS), start=2):
        tid = int(_number(tm_path, line, row, "trackId"))
        metas[tid] = (
            row["class"],
            _number(tm_path, line, row, "width"),
            _number(tm_path, line, row, "length"),
        )
    tr_path = d / f"{recording}_tracks.csv"
    cols: dict[int, list[list[float]]] = {}
    for line, row in enumerate(_rows(tr_path, TRACK_COLUMNS), start=2):
        values = [_number(tr_path, line, row, c) for c in TRACK_COLUMNS]
        tid = int(values[0])
        if tid not in metas:
            raise IndFormatError(f"{tr_path}:{line}: track {tid} is not in {tm_path.name}")
        cols.setdefault(tid, []).append(values[1:])
    tracks = []
    for tid, rows in sorted(cols.items()):
        a = np.array(sorted(rows))
        kind, width, length = metas[tid]
        tracks.append(
            Track(
                tid,
                kind,
                width,
                length,
                a[:, 0].astype(np.int64),
                a[:, 1],
                a[:, 2],
                np.radians(a[:, 3]),
                np.hypot(a[:, 4], a[:, 5]),
            )
        )
    return Recording(recording, frame_rate, speed_limit, origin, tracks)


def on_map(
    rec: Recording, map_: Map, offset: tuple[float, float] = (0.0, 0.0), max_distance: float = 1.5
) -> list[Trajectory]:
    """Vehicle tracks as trajectories on `map_` routes; `offset` is added to inD coordinates to
    reach map coordinates. A track takes the route it stays closest to over its whole length;
    tracks that leave every route by more than `max_distance` are skipped."""
    out = []
    for tr in rec.vehicles():
        x, y = tr.x + offset[0], tr.y + offset[1]
        best: tuple[float, str, npt.NDArray[np.float64]] | None = None
        for r in map_.route_ids:
            try:
                p = map_.project_on_route(r, x, y)
            except QueryError:
                continue  # some point lies far off this route
            worst = float(np.max(p["distance"]))
            if worst <= max_distance and (best is None or worst < best[0]):
                best = (worst, r, p["s"])
        if best is not None:
            t = tr.frame / rec.frame_rate
            out.append(Trajectory(tr.id, best[1], t, best[2], tr.speed))
    return out
