"""Experiment (docs/rl.md, "A team share of the reward"): `cimkit train rl` as shipped, but each
CAV credited with (1 - SHARE) of its own reward plus SHARE of the mean reward of the CAVs paid
in its world that step, so that a CAV that slows to let another go first is credited some of
what the other and the queue behind it gain. The trainer's `credit` is wrapped here, not
changed: the option was measured and not kept.

    .venv/bin/python studies/rl_team_share.py SHARE SEED OUTPUT
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import cimkit.rl.training as training

own_credit = training.credit


def team_credit(share: float) -> Any:
    def credit(
        terms: dict[str, np.ndarray], o: Any, o2: Any, ended: bool, gamma: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, after, tail = own_credit(terms, o, o2, ended, gamma)
        paid = o["is_cav"].astype(bool) & (r != 0)  # HDVs and CAVs without a next row get 0
        if paid.any():
            r = r.copy()
            r[paid] = (1 - share) * r[paid] + share * r[paid].mean()
        return r, after, tail

    return credit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("share", type=float)
    ap.add_argument("seed", type=int)
    ap.add_argument("output", type=Path)
    args = ap.parse_args()
    training.credit = team_credit(args.share)
    training.train_rl(args.output, replace(training.TD3Config().without_teacher(), seed=args.seed))


if __name__ == "__main__":
    main()
