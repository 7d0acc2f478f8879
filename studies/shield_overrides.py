"""How often the safety shield overrides the RL planner's policy, and why (issue 24; docs/rl.md):
the shipped policy (or `--policy FILE`) on every `--every`-th paper scenario, fully automated
and mixed, summed over every planning run's `overrides`.

    .venv/bin/python studies/shield_overrides.py [--every 24] [--policy FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.map import Map
from cimkit.planners.rl import OVERRIDE_REASONS, RlPlanner


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--every", type=int, default=24, help="every n-th paper scenario (default 24: 20 of 480)")
    ap.add_argument("--policy", type=Path, help="a policy.safetensors (default: the shipped one)")
    args = ap.parse_args()
    m = Map.builtin()
    scenarios = S.paper_set()[:: args.every]
    for traffic in ("full", "mixed"):
        total = dict.fromkeys((*OVERRIDE_REASONS, "actions", "cut"), 0.0)
        for sc in scenarios:
            planner = RlPlanner(m, policy=args.policy)
            sim.simulate(sc, traffic, m, planner=planner)
            for k, v in planner.stats()["overrides"].items():
                total[k] += v
        capped = sum(total[k] for k in OVERRIDE_REASONS)
        shares = ", ".join(f"{k} {100 * total[k] / max(total['actions'], 1):.1f} %" for k in OVERRIDE_REASONS)
        print(
            f"{traffic}: {len(scenarios)} scenarios, {total['actions']:.0f} CAV actions in the rollouts;"
            f" the shield capped {100 * capped / max(total['actions'], 1):.1f} % ({shares}),"
            f" a mean {total['cut'] / max(capped, 1):.2f} m/s^2 off each"
        )


if __name__ == "__main__":
    main()
