"""The RL policy against its teacher, both without exploration noise, on the same seeded worlds
(8 worlds of the training layouts, 200-500 vehicles/h, 1,500 steps of 0.1 s, per seed): reward
per CAV-second by term and collisions (docs/rl.md).

    .venv/bin/python scripts/rl_vs_teacher.py [policy.safetensors] [--seeds 123 456]
    # default: the shipped policy, seed 123 (none of them is a seed training draws)

The policy runs in the core (`_core.RlPolicy`), as the planner runs it: no PyTorch needed.
"""

import argparse
from collections.abc import Callable
from typing import Any

import numpy as np

from cimkit.planners.rl import load_policy
from cimkit.rl import REWARD_TERMS
from cimkit.rl.env import TrafficVecEnv

STEPS = 1_500


def drive(act: Callable[[TrafficVecEnv, list[Any]], list[np.ndarray]], seed: int) -> str:
    env = TrafficVecEnv(worlds=8, demand=(200.0, 500.0), seed=seed)
    obs, _ = env.reset()
    earned = dict.fromkeys(REWARD_TERMS, 0.0)
    cav_steps = collisions = 0
    for _ in range(STEPS):
        nxt, rewards, _, _, _ = env.step(act(env, obs))
        for w, (o, o2) in enumerate(zip(obs, nxt, strict=True)):
            paid = np.isin(o2["reward_ids"], o["ids"][o["is_cav"]])
            for t in REWARD_TERMS:
                earned[t] += float(rewards[t][w][paid].sum())
            cav_steps += int(paid.sum())
            collisions += int((rewards["collision"][w][paid] < 0).sum())
        obs = nxt
    cav_s = cav_steps * 0.1
    terms = ", ".join(f"{t} {v / cav_s:.4f}" for t, v in earned.items())
    return (
        f"reward {sum(earned.values()) / cav_s:.3f} per CAV-s ({terms}), "
        f"{1000 * collisions / cav_s:.2f} collisions per 1000 CAV-s, {cav_s:.0f} CAV-s"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy", nargs="?", help="a cimkit-rl-policy file (default: the shipped one)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[123])
    args = ap.parse_args()
    net = load_policy(args.policy)

    def policy(env: TrafficVecEnv, obs: list[Any]) -> list[np.ndarray]:
        return [net.accelerations(o).astype(np.float64) for o in obs]

    for seed in args.seeds:
        print(f"seed {seed} teacher:", drive(lambda env, obs: env.teacher_actions(), seed))
        print(f"seed {seed} policy: ", drive(policy, seed))


if __name__ == "__main__":
    main()
