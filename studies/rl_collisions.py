"""Every collision of a CAV in the RL training environment, the teacher's and a policy's, on the
seeded worlds of `scripts/rl_vs_teacher.py` (8 worlds of the training layouts, 200-500
vehicles/h, 1,500 steps of 0.1 s per seed), each with the vehicle it hit and how (docs/rl.md):

    .venv/bin/python studies/rl_collisions.py [policy.safetensors] [--seeds 123 456 789 1011] [--trace [S]]

The partner is the nearest vehicle in the view before the step (the step that collides may end
the episode, whose next view is then the new one's first). A collision is a rear-end one where
the two head the same way (within 30 degrees), the partner ahead or behind; else it is at a
crossing or merge. The last columns: which of the two was inside the junction (past its entry,
before its exit), and the CAV's shield cap and acceleration before the step. `--trace` adds the
two vehicles' last 2 s before it (`--trace 10`: 10 s, to find where a gap was taken), step by
step: speed, distance to the junction entry, whether the shield held each for another and its
cap, and which of the two had claimed their zone (or taken the gap in front of the other).
"""

import argparse
from collections import Counter, deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from cimkit.planners.rl import load_policy
from cimkit.rl import EDGE_FEATURES, NODE_FEATURES, NODE_SCALES
from cimkit.rl.env import TrafficVecEnv

if TYPE_CHECKING:
    from cimkit._core import WorldView

STEPS = 1_500
TRACE_SECONDS = 2.0
F = {name: k for k, name in enumerate(NODE_FEATURES)}
E = {name: k for k, name in enumerate(EDGE_FEATURES)}


def feature(o: "WorldView", name: str, k: int) -> float:
    return float(o["x"][k, F[name]] * NODE_SCALES[F[name]])


def how(o: "WorldView", k: int, j: int) -> str:
    """Rear-end (the partner ahead or behind) or at a crossing or merge, with the partner's kind."""
    (x, y, h), (xj, yj, hj) = o["pose"][k], o["pose"][j]
    turn = abs((hj - h + np.pi) % (2 * np.pi) - np.pi)
    kind = "CAV" if o["is_cav"][j] else "HDV"
    if turn < np.radians(30):
        ahead = (xj - x) * np.cos(h) + (yj - y) * np.sin(h) > 0
        return f"rear-end, {kind} {'ahead' if ahead else 'behind'}"
    return f"crossing or merge with an {kind}"


def inside(o: "WorldView", k: int) -> bool:
    return feature(o, "d_entry", k) <= 0 < feature(o, "d_exit", k)


def trace(history: deque[tuple[int, "WorldView"]], a: int, b: int) -> list[str]:
    """The two vehicles step by step over `history` (the world's last views)."""
    lines = []
    for t, o in history:
        ka, kb = (np.flatnonzero(o["ids"] == v) for v in (a, b))
        if not (len(ka) and len(kb)):
            continue
        row = [f"    t {t / 10:5.1f} s"]
        for k in (int(ka[0]), int(kb[0])):
            row.append(
                f"{o['ids'][k]}: {feature(o, 'speed', k):4.1f} m/s,"
                f" {feature(o, 'd_entry', k):+6.1f} m to the entry,"
                f" {'held' if feature(o, 'held', k) > 0 else 'free'}, cap {feature(o, 'cap', k):+.1f}"
            )
        src, dst = o["edge_index"]
        edge = np.flatnonzero((src == ka[0]) & (dst == kb[0]))
        if len(edge):
            claimed = [
                v
                for v, f in ((a, "source_claimed"), (b, "target_claimed"))
                if o["edge_attr"][edge[0], E[f]] > 0
            ]
            row.append(f"claimed: {claimed or 'none'}")
        lines.append(" | ".join(row))
    return lines


def drive(
    act: Callable[[TrafficVecEnv, list[Any]], list[np.ndarray]], seed: int, trace_seconds: float = 0.0
) -> list[tuple[str, str]]:
    """Every collision of a CAV on the seed's worlds: how it happened (`how`) and its line."""
    env = TrafficVecEnv(worlds=8, demand=(200.0, 500.0), seed=seed)
    obs, _ = env.reset()
    found = []
    keep = max(1, round(10 * trace_seconds))
    history: list[deque[tuple[int, WorldView]]] = [deque(maxlen=keep) for _ in obs]
    for t in range(STEPS):
        for w, o in enumerate(obs):
            history[w].append((t, o))
        actions = act(env, obs)
        nxt, rewards, _, _, _ = env.step(actions)
        for w, (o, o2) in enumerate(zip(obs, nxt, strict=True)):
            for cid in o2["reward_ids"][rewards["collision"][w] < 0]:
                k = int(np.flatnonzero(o["ids"] == cid)[0])
                d = np.hypot(*(o["pose"][:, :2] - o["pose"][k, :2]).T)
                d[k] = np.inf
                j = int(np.argmin(d))
                kind = how(o, k, j)
                line = (
                    f"world {w} t {t / 10:5.1f} s: CAV {cid} at {feature(o, 'speed', k):4.1f} m/s, "
                    f"{kind} {o['ids'][j]} ({d[j]:.1f} m, {feature(o, 'speed', j):4.1f} m/s); "
                    f"inside: CAV {inside(o, k)}, partner {inside(o, j)}; "
                    f"cap {feature(o, 'cap', k):+.1f}, accel {actions[w][k]:+.1f} m/s^2"
                )
                if trace_seconds > 0:
                    line += "\n" + "\n".join(trace(history[w], int(cid), int(o["ids"][j])))
                found.append((kind, line))
        obs = nxt
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy", nargs="?", help="a cimkit-rl-policy file (default: the shipped one)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[123, 456, 789, 1011])
    ap.add_argument(
        "--trace",
        type=float,
        nargs="?",
        const=TRACE_SECONDS,
        default=0.0,
        metavar="S",
        help="each collision's last S seconds (2 when not given), step by step",
    )
    args = ap.parse_args()
    net = load_policy(args.policy)

    def policy(env: TrafficVecEnv, obs: list[Any]) -> list[np.ndarray]:
        return [net.accelerations(o).astype(np.float64) for o in obs]

    drivers = {"teacher": lambda env, obs: env.teacher_actions(), "policy": policy}
    for name, act in drivers.items():
        kinds: Counter[str] = Counter()
        for seed in args.seeds:
            for kind, line in drive(act, seed, args.trace):
                print(f"{name} seed {seed} {line}")
                kinds[kind] += 1
        print(f"{name}: {sum(kinds.values())} collisions:", dict(kinds.most_common()))


if __name__ == "__main__":
    main()
