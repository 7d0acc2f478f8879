"""Gap decisions from trajectories: whether a vehicle that must yield went before the prioritized
one. The same extraction serves simulator runs (the shipped model) and drone data mapped onto a
junction (inD, see `ind`).

A sample is taken every `every` seconds while the yielding vehicle i is within `_core.COMMIT_RANGE`
of its conflict zone and neither vehicle has entered its zone; its label is whether i entered its
zone first. Features are the core's gap observation (`GAP_INPUTS`), clipped as the core clips.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cimkit import _core
from cimkit.map import Map
from cimkit.simulation import SimResult


@dataclass(frozen=True)
class Trajectory:
    id: int
    route: str
    t: npt.NDArray[np.float64]
    s: npt.NDArray[np.float64]
    speed: npt.NDArray[np.float64]


@dataclass(frozen=True)
class GapSamples:
    x: npt.NDArray[np.float32]
    """(n, 4) in `GAP_INPUTS` order."""
    went_first: npt.NDArray[np.bool_]
    pair: npt.NDArray[np.int64]
    """Which (run, i, j) pair each sample comes from, for splitting by decision."""

    def __len__(self) -> int:
        return len(self.went_first)

    @staticmethod
    def concat(parts: list[GapSamples]) -> GapSamples:
        offset, pairs = 0, []
        for p in parts:
            pairs.append(p.pair + offset)
            offset += int(p.pair.max()) + 1 if len(p) else 0
        if not parts:
            return GapSamples(np.zeros((0, 4), np.float32), np.zeros(0, bool), np.zeros(0, np.int64))
        return GapSamples(
            np.concatenate([p.x for p in parts]),
            np.concatenate([p.went_first for p in parts]),
            np.concatenate(pairs),
        )


def trajectories(result: SimResult) -> list[Trajectory]:
    r = result.record
    out = []
    for vid in result.vehicles:
        m = r["id"] == vid
        route = result.routes[int(r["route"][m][0])]
        out.append(Trajectory(vid, route, r["t"][m], r["s"][m], r["speed"][m]))
    return out


def _clip(d: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return np.clip(d, -_core.STOP_BEHIND, _core.LEAD_RANGE)


def _entry_time(tr: Trajectory, s: float) -> float:
    k = np.flatnonzero(tr.s >= s)
    return float(tr.t[k[0]]) if len(k) else np.inf


def gap_samples(trajs: list[Trajectory], map_: Map, every: float = 0.5) -> GapSamples:
    pad = _core.ZONE_PAD
    stop_line = {r.id: r.stop_line_s for r in map_.routes}
    xs: list[npt.NDArray[np.float64]] = []
    ys: list[npt.NDArray[np.bool_]] = []
    pairs: list[npt.NDArray[np.int64]] = []
    n_pairs = 0
    for c in map_.conflicts:
        zones = {z.route: z.s for z in c.zones}
        yielding, priority = c.yielding, c.priority
        for ti in (t for t in trajs if t.route == yielding):
            zi = (zones[yielding][0] - pad, zones[yielding][1] + pad)
            for tj in (t for t in trajs if t.route == priority):
                zj = (zones[priority][0] - pad, zones[priority][1] + pad)
                t_i, t_j = _entry_time(ti, zi[0]), _entry_time(tj, zj[0])
                if not (np.isfinite(t_i) or np.isfinite(t_j)):
                    continue
                # Common sample times, before either entered, with i in its decision range.
                t0, t1 = max(ti.t[0], tj.t[0]), min(t_i, t_j, ti.t[-1], tj.t[-1])
                if t1 <= t0:
                    continue
                ts = np.arange(t0, t1, every)
                si, vi = np.interp(ts, ti.t, ti.s), np.interp(ts, ti.t, ti.speed)
                sj, vj = np.interp(ts, tj.t, tj.s), np.interp(ts, tj.t, tj.speed)
                keep = (si >= zi[0] - _core.COMMIT_RANGE) & (si < zi[0]) & (sj < zj[0])
                if not keep.any():
                    continue
                x = np.stack([_clip(zi[1] - si), vi, vj, _clip(stop_line[priority] - sj)], axis=1)[keep]
                xs.append(x)
                ys.append(np.full(len(x), t_i < t_j))
                pairs.append(np.full(len(x), n_pairs, dtype=np.int64))
                n_pairs += 1
    if not xs:
        return GapSamples.concat([])
    return GapSamples(np.concatenate(xs).astype(np.float32), np.concatenate(ys), np.concatenate(pairs))
