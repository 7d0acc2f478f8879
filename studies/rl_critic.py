"""What a training checkpoint's critic knows (issue 24; docs/rl.md): on worlds the training never
draws, driven by the teacher, its Q-values of the teacher's actions against the discounted
returns that followed (each CAV's own rewards, the road going on where it leaves, as training
values them), and the sign of dQ/da there, the direction the actor is pushed without the
teacher's pull.

    .venv/bin/python studies/rl_critic.py RUN_DIR/checkpoint.pt [--steps 500] [--seed 777]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cimkit.rl import NODE_FEATURES
from cimkit.rl.env import TrafficVecEnv, default_layouts
from cimkit.rl.nets import make_networks, to_batch
from cimkit.rl.training import TD3Config, Transition, discounted_returns, record, world_reward


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--steps", type=int, default=500, help="teacher steps of 4 worlds (default 500)")
    ap.add_argument("--seed", type=int, default=777)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    state = torch.load(args.checkpoint, weights_only=False)
    critic = make_networks()[1]()
    critic.load_state_dict(state["q1"])
    cfg = TD3Config()
    env = TrafficVecEnv(default_layouts(), worlds=4, seed=args.seed, demand=cfg.demand)
    obs, _ = env.reset()
    features: list[np.ndarray] = []
    runs: list[list[tuple[int, Transition]]] = [[] for _ in obs]
    judged: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]] = []
    """(world, step, CAVs, Q, dQ/da) over the first half of the steps (the second half gives
    their returns)."""
    for t in range(args.steps):
        taken = env.teacher_actions()
        if t < args.steps // 2:
            for w, (o, a) in enumerate(zip(obs, taken, strict=True)):
                if not o["is_cav"].any():
                    continue
                b = to_batch([o], [a])
                act = b.action.clone().requires_grad_(True)
                q = critic(b, act)
                (grad,) = torch.autograd.grad(q[b.cav].sum(), act)
                cav = o["is_cav"]
                features.append(o["x"][cav])
                judged.append((w, t, cav, q.detach().numpy()[cav], grad.numpy()[cav]))
        nxt, rewards, _, truncated, _ = env.step(taken)
        for w, (o, o2) in enumerate(zip(obs, nxt, strict=True)):
            terms, _ = world_reward(rewards, w, o, o2)
            tr = record(terms, o, o2, bool(truncated[w]), taken[w], taken[w], cfg.gamma)
            if tr is not None:
                runs[w].append((t, tr))
        obs = nxt
    returns = {
        w: dict(zip((t for t, _ in run), discounted_returns(run, cfg.gamma), strict=True))
        for w, run in enumerate(runs)
    }
    q = np.concatenate([j[3] for j in judged])
    grad = np.concatenate([j[4] for j in judged])
    g = np.concatenate([returns[w][t][cav] for w, t, cav, _, _ in judged])
    x = np.concatenate(features)
    f = {n: k for k, n in enumerate(NODE_FEATURES)}
    print(
        f"{len(q)} CAV states: returns mean {g.mean():.2f}, Q mean {q.mean():.2f},"
        f" correlation {np.corrcoef(g, q)[0, 1]:.2f}"
    )
    print(
        f"dQ/da at the teacher's action: mean {grad.mean():+.4f}, negative in {100 * (grad < 0).mean():.0f} %"
    )
    ratio = x[:, f["speed"]] / np.maximum(x[:, f["v_max"]], 0.01)
    for name, mask in (
        ("v / v_max < 0.6", ratio < 0.6),
        ("v / v_max >= 0.6", ratio >= 0.6),
        ("held for another", x[:, f["held"]] > 0),
        ("before the entry", x[:, f["d_entry"]] > 0),
        ("past the entry", x[:, f["d_entry"]] <= 0),
    ):
        if mask.any():
            share = 100 * (grad[mask] < 0).mean()
            print(f"  {name}: {mask.sum()} states, dQ/da {grad[mask].mean():+.4f}, negative in {share:.0f} %")


if __name__ == "__main__":
    main()
