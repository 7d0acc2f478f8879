"""Experiment (docs/rl.md, "A team share of the reward"): `cimkit train rl` as shipped, but each
CAV credited with (1 - SHARE) of its own reward plus SHARE of the mean reward of a group of CAVs
paid that step, so that a CAV that slows to let another go first is credited some of what the
other and the queue behind it gain: `--group world`, every CAV of its world; `--group local`,
the vehicles it shares a crossing edge with and those queued behind them (same-lane edges, leader
to follower), itself not included. `--platoons` as `cimkit train rl`'s; `--gamma`, the discount
per 0.1 s step (the trainer's 0.98). The trainer's `credit` is wrapped here, not changed: the
option was measured and not kept.

    .venv/bin/python studies/rl_team_share.py SHARE SEED OUTPUT [--group world|local] [--platoons P]
        [--gamma G]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import cimkit.rl.training as training
from cimkit.rl import EDGE_TYPES

own_credit = training.credit


def local_groups(o: Any) -> list[set[int]]:
    """Per vertex: the vertices it shares a crossing edge with, and those queued behind them."""
    n = len(o["ids"])
    src, dst = o["edge_index"]
    crossing: list[set[int]] = [set() for _ in range(n)]
    behind: list[set[int]] = [set() for _ in range(n)]
    for a, b, kind in zip(src.tolist(), dst.tolist(), o["edge_type"].tolist(), strict=True):
        if kind == EDGE_TYPES["crossing"]:
            crossing[a].add(b)
            crossing[b].add(a)
        elif kind == EDGE_TYPES["same_lane"]:
            behind[a].add(b)
    groups = []
    for i in range(n):
        group, todo = set(), list(crossing[i])
        while todo:
            j = todo.pop()
            if j != i and j not in group:
                group.add(j)
                todo.extend(behind[j])
        groups.append(group)
    return groups


def team_credit(share: float, group: str) -> Any:
    def credit(
        terms: dict[str, np.ndarray], o: Any, o2: Any, ended: bool, gamma: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, after, tail = own_credit(terms, o, o2, ended, gamma)
        paid = o["is_cav"].astype(bool) & (r != 0)  # HDVs and CAVs without a next row get 0
        if not paid.any():
            return r, after, tail
        out = r.copy()
        if group == "world":
            out[paid] = (1 - share) * r[paid] + share * r[paid].mean()
            return out, after, tail
        for i, g in enumerate(local_groups(o)):
            mates = [j for j in g if paid[j]]
            if paid[i] and mates:
                out[i] = (1 - share) * r[i] + share * r[mates].mean()
        return out, after, tail

    return credit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("share", type=float)
    ap.add_argument("seed", type=int)
    ap.add_argument("output", type=Path)
    ap.add_argument("--group", choices=("world", "local"), default="world")
    ap.add_argument("--platoons", type=float, default=0.0)
    ap.add_argument("--gamma", type=float, default=training.TD3Config.gamma)
    args = ap.parse_args()
    training.credit = team_credit(args.share, args.group)
    cfg = replace(
        training.TD3Config().without_teacher(), seed=args.seed, platoons=args.platoons, gamma=args.gamma
    )
    training.train_rl(args.output, cfg)


if __name__ == "__main__":
    main()
