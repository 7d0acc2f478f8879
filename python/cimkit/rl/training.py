"""`cimkit train rl`: TD3 (twin critics, delayed policy updates, target policy smoothing) on the
scene graph, in the batched traffic environment. Reads top to bottom:

0. demonstrations: the worlds run with the CAVs driven by a teacher (IDM's free-road acceleration
   towards the limit, within the safety shield's caps); its accelerations are cloned into the
   actor, and the transitions seed the replay buffer;
1. step all worlds with the actor's accelerations plus exploration noise; store every world's
   transition (graph, actions, the CAVs' mean reward, next graph, done) in a replay buffer;
2. once the buffer has `warmup` transitions, each environment step makes one update: both
   critics towards r + gamma min(Q1', Q2')(s', pi'(s') + clipped noise); after `critic_warmup`
   updates, every `policy_delay` updates the actor ascends Q1(s, pi(s)), kept near the teacher's
   action by a behaviour-cloning term (TD3+BC), and the targets follow by Polyak averaging;
3. every `log_every` steps a row of the learning curve; every `eval_every` steps and at the end
   the actor without noise on worlds of seeds the training never draws (`held_out`), beside the
   teacher on the same worlds, into `held-out.csv` and `held-out.png`; every `checkpoint_every`
   a checkpoint (networks, optimisers, curves, step), from which `--resume` continues.
"""

from __future__ import annotations

import copy
import itertools
import json
import random
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cimkit.rl import REWARD_TERMS
from cimkit.rl.env import TrafficVecEnv, total_reward
from cimkit.rl.nets import _pyg, make_networks, to_batch
from cimkit.rl.policy_file import write_policy

if TYPE_CHECKING:
    from cimkit._core import WorldView

Progress = Callable[[str], None]

REWARD_WEIGHTS = {"speed": 1.0, "smoothness": 1.0, "collision": 1.0, "stop": 1.0, "shield": 1.0}


@dataclass(frozen=True)
class TD3Config:
    steps: int = 12_000
    """Environment steps (each steps every world by 0.1 s)."""
    worlds: int = 8
    demand: tuple[float, float] = (200.0, 500.0)
    """[vehicles/h per approach] drawn per episode; above about 500 the shield's rules and the
    simulator's HDVs can lock each other in a full junction (docs/rl.md)."""
    buffer: int = 100_000
    warmup: int = 500
    batch: int = 64
    gamma: float = 0.98
    tau: float = 0.005
    lr: float = 3e-4
    actor_lr: float = 1e-4
    policy_delay: int = 2
    bc_alpha: float = 0.4
    """TD3+BC (Fujimoto and Gu, 2021): the actor ascends alpha Q / mean |Q| while staying near the
    teacher's action in the same state; 0: plain TD3."""
    critic_warmup: int = 2_000
    """Updates of the critics alone before the actor follows them (so that a cloned actor is not
    pulled around by an untrained critic)."""
    explore_noise: float = 0.3
    """[m/s^2] Gaussian noise on the actions while collecting."""
    target_noise: float = 0.3
    target_clip: float = 0.6
    demo_steps: int = 1_500
    """Steps of demonstrations by the shielded teacher before TD3 (0: none)."""
    clone_updates: int = 1_500
    log_every: int = 200
    eval_every: int = 1_000
    """Environment steps between evaluations of the actor on held-out worlds."""
    eval_worlds: int = 4
    eval_steps: int = 600
    """[0.1 s] of each held-out evaluation: 60 s of traffic in each of `eval_worlds` worlds."""
    eval_seed: int = 1_000_000
    """The held-out worlds' seed (plus `seed`): the training's worlds are drawn from `seed` plus
    the step it starts or resumes at, far below."""
    checkpoint_every: int = 2_000
    seed: int = 0
    threads: int = 1
    """PyTorch threads: the graphs are small, more only contend (and the figures in docs/rl.md
    were measured with one)."""

    @classmethod
    def quick(cls) -> TD3Config:
        # Long enough demonstrations and cloning for a policy that drives (tests/test_rl_planner.py),
        # a few TD3 updates to check the loop.
        return cls(
            steps=120,
            worlds=4,
            warmup=40,
            batch=32,
            log_every=40,
            eval_every=60,
            eval_worlds=2,
            eval_steps=30,
            checkpoint_every=60,
            demo_steps=600,
            clone_updates=800,
            critic_warmup=60,
        )


def scene_reward(rewards: dict[str, np.ndarray], is_cav: np.ndarray) -> float:
    """The CAVs' mean total reward (0 without CAVs): one scalar per world for the joint action."""
    total = total_reward(rewards, REWARD_WEIGHTS)
    return float(total[is_cav].mean()) if is_cav.any() else 0.0


def world_reward(
    rewards: dict[str, list[np.ndarray]], w: int, o: WorldView, o2: WorldView
) -> tuple[dict[str, np.ndarray], np.ndarray, float]:
    """World w's step from observation o to o2: its reward terms, which of them are owed to the
    CAVs that acted in o, and the transition's scalar reward."""
    terms = {t: rewards[t][w] for t in REWARD_TERMS}
    paid = np.isin(o2["reward_ids"], o["ids"][o["is_cav"]])
    return terms, paid, scene_reward(terms, paid)


Act = Callable[[TrafficVecEnv, list["WorldView"]], list[np.ndarray] | None]
"""Accelerations for every world's vehicles from the env and its last observations (None: the
CAVs drive by their own planners, the non-cooperative baseline)."""


def held_out(act: Act, cfg: TD3Config) -> dict[str, float]:
    """Reward and collisions per CAV-second of `act` driving the CAVs on the held-out worlds
    (the same `eval_worlds` worlds every time: seed `eval_seed + seed`)."""
    env = TrafficVecEnv(worlds=cfg.eval_worlds, demand=cfg.demand, seed=cfg.eval_seed + cfg.seed)
    obs, _ = env.reset()
    earned, collisions, cav_steps = 0.0, 0, 0
    for _ in range(cfg.eval_steps):
        actions = act(env, obs)
        nxt, rewards, _, _, _ = env.step_own_planners() if actions is None else env.step(actions)
        for w, (o, o2) in enumerate(zip(obs, nxt, strict=True)):
            terms, paid, _ = world_reward(rewards, w, o, o2)
            earned += float(total_reward(terms, REWARD_WEIGHTS)[paid].sum())
            collisions += int((terms["collision"][paid] < 0).sum())
            cav_steps += int(paid.sum())
        obs = nxt
    cav_s = max(1, cav_steps) * 0.1
    return {"reward_per_cav_s": earned / cav_s, "collisions_per_1000_cav_s": 1000 * collisions / cav_s}


def teacher_act(env: TrafficVecEnv, obs: list[WorldView]) -> list[np.ndarray]:
    return env.teacher_actions()


def own_planners(env: TrafficVecEnv, obs: list[WorldView]) -> None:
    return None


BASELINES: dict[str, Act] = {"teacher": teacher_act, "nc": own_planners}
"""What the held-out curve is drawn against: the teacher (IDM within the shield's caps) and the
non-cooperative CAVs (their own planners under the right-of-way rules)."""


def actor_act(actor: Any) -> Act:
    """The actor's accelerations without exploration noise."""
    torch, _ = _pyg()

    def act(env: TrafficVecEnv, obs: list[WorldView]) -> list[np.ndarray]:
        if not any(len(o["ids"]) for o in obs):
            return [np.zeros(0) for _ in obs]
        with torch.no_grad():
            mean = actor(to_batch(obs)).numpy().astype(np.float64)
        bounds = np.cumsum([0, *(len(o["ids"]) for o in obs)])
        return [np.clip(mean[a:b], -6.0, 3.0) for a, b in itertools.pairwise(bounds)]

    return act


def write_held_out(rows: list[dict[str, float]], baselines: dict[str, dict[str, float]], out: Path) -> None:
    """`held-out.csv` (step; the actor's, then each baseline's reward and collisions per
    CAV-second on the held-out worlds) and `held-out.png`."""
    import csv

    keys = ("reward_per_cav_s", "collisions_per_1000_cav_s")
    with (out / "held-out.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["step", *(f"{who}_{k}" for who in ("policy", *baselines) for k in keys)])
        for r in rows:
            w.writerow([r["step"], *(f"{v[k]:.6g}" for v in (r, *baselines.values()) for k in keys)])
    from cimkit.plotting import evaluation_curve

    panels = [
        ("reward_per_cav_s", "reward per CAV-second"),
        ("collisions_per_1000_cav_s", "collisions per 1000 CAV-s"),
    ]
    refs = {k: [(b[k], f"{name}, same worlds") for name, b in baselines.items()] for k in keys}
    evaluation_curve(
        rows, "step", "environment step", panels, "RL planner on held-out worlds", out / "held-out.png", refs
    )


def train_rl(
    output: str | Path, cfg: TD3Config | None = None, resume: bool = False, progress: Progress = print
) -> dict[str, Any]:
    cfg = cfg or TD3Config()
    torch, _ = _pyg()
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    random.seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    Actor, Critic = make_networks()
    actor, q1, q2 = Actor(), Critic(), Critic()
    actor_t, q1_t, q2_t = copy.deepcopy(actor), copy.deepcopy(q1), copy.deepcopy(q2)
    opt_actor = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr)
    opt_critic = torch.optim.Adam([*q1.parameters(), *q2.parameters()], lr=cfg.lr)
    step, curve = 0, []
    teacher_reward: float | None = None
    """The demonstrations' reward per CAV-second: the baseline of the curve."""
    evaluations: list[dict[str, float]] = []
    baselines: dict[str, dict[str, float]] = {}
    """On the held-out worlds: the teacher, and the CAVs' own planners (NC)."""
    ckpt = out / "checkpoint.pt"
    if resume and ckpt.exists():
        state = torch.load(ckpt, weights_only=False)
        for net, key in (
            (actor, "actor"),
            (q1, "q1"),
            (q2, "q2"),
            (actor_t, "actor_t"),
            (q1_t, "q1_t"),
            (q2_t, "q2_t"),
        ):
            net.load_state_dict(state[key])
        opt_actor.load_state_dict(state["opt_actor"])
        opt_critic.load_state_dict(state["opt_critic"])
        step, curve = state["step"], state["curve"]
        teacher_reward = state.get("teacher_reward")
        evaluations, baselines = state.get("evaluations", []), state.get("baselines", {})
        progress(f"resumed at step {step} from {ckpt}")
    env = TrafficVecEnv(worlds=cfg.worlds, demand=cfg.demand, seed=cfg.seed + step)
    obs, _ = env.reset()
    buffer: deque[tuple[Any, ...]] = deque(maxlen=cfg.buffer)
    counters = ["reward", "cav_steps", "collisions", "speed", "speed_n", "bc", "actor_updates", *REWARD_TERMS]
    window = dict.fromkeys(counters, 0.0)
    started, updates = time.perf_counter(), 0
    if step == 0 and cfg.demo_steps:
        obs, teacher_reward = demonstrate(env, obs, buffer, cfg, actor, progress)
    for name, act in BASELINES.items():
        if name not in baselines:
            baselines[name] = held_out(act, cfg)
            progress(f"held-out worlds: {name}'s reward {baselines[name]['reward_per_cav_s']:.3f}/s")

    def evaluate_actor() -> None:
        row = {"step": step, **held_out(actor_act(actor), cfg)}
        evaluations.append(row)
        progress(f"held-out worlds at step {step}: reward {row['reward_per_cav_s']:.3f}/s")

    if not evaluations:
        evaluate_actor()  # where training starts: the cloned (or untrained) actor
    while step < cfg.steps:
        # 1. Act in every world and store the transitions.
        with torch.no_grad():
            mean = actor(to_batch(obs)).numpy() if any(len(o["ids"]) for o in obs) else np.zeros(0)
        actions, k = [], 0
        for o in obs:
            n = len(o["ids"])
            a = mean[k : k + n] + rng.normal(0.0, cfg.explore_noise, n)
            actions.append(np.clip(a, -6.0, 3.0))
            k += n
        teacher = env.teacher_actions()
        nxt, rewards, _, truncated, _ = env.step(actions)
        for w, (o, o2) in enumerate(zip(obs, nxt, strict=True)):
            terms, paid, r = world_reward(rewards, w, o, o2)
            if len(o["ids"]):
                buffer.append((o, actions[w].astype(np.float32), r, o2, float(truncated[w]), teacher[w]))
            window["reward"] += float(total_reward(terms, REWARD_WEIGHTS)[paid].sum())
            window["cav_steps"] += int(paid.sum())
            window["collisions"] += int((terms["collision"] < 0).sum())
            cav = o["is_cav"]
            window["speed"] += float((o["x"][cav, 0] / np.maximum(o["x"][cav, 4], 0.1)).sum())
            window["speed_n"] += int(cav.sum())
            for t in REWARD_TERMS:
                window[t] += float(terms[t][paid].sum())
        obs = nxt
        step += 1
        # 2. Learn.
        if len(buffer) >= cfg.warmup:
            batch = random.sample(buffer, cfg.batch)
            s = to_batch([b[0] for b in batch], [b[1] for b in batch])
            s2 = to_batch([b[3] for b in batch])
            r = torch.tensor([b[2] for b in batch], dtype=torch.float32)
            done = torch.tensor([b[4] for b in batch], dtype=torch.float32)
            with torch.no_grad():
                a2 = actor_t(s2)
                a2 = (
                    a2 + (torch.randn_like(a2) * cfg.target_noise).clamp(-cfg.target_clip, cfg.target_clip)
                ).clamp(-6.0, 3.0)
                target = r + cfg.gamma * (1.0 - done) * torch.min(q1_t(s2, a2), q2_t(s2, a2))
            critic_loss = ((q1(s, s.action) - target) ** 2).mean() + ((q2(s, s.action) - target) ** 2).mean()
            opt_critic.zero_grad()
            critic_loss.backward()
            opt_critic.step()
            updates += 1
            if updates % cfg.policy_delay == 0 and updates > cfg.critic_warmup:
                pi = actor(s)
                q = q1(s, pi)
                actor_loss = -q.mean()
                if cfg.bc_alpha:
                    # TD3+BC: the Q term normalised, plus staying near the teacher's action.
                    near = torch.from_numpy(np.concatenate([b[5] for b in batch]).astype(np.float32))
                    bc = ((pi - near)[s.cav] ** 2).mean()
                    actor_loss = -cfg.bc_alpha / q.abs().mean().detach().clamp(min=1e-3) * q.mean() + bc
                    window["bc"] += float(bc.detach())
                    window["actor_updates"] += 1
                opt_actor.zero_grad()
                actor_loss.backward()
                opt_actor.step()
                with torch.no_grad():
                    for net, tgt in ((actor, actor_t), (q1, q1_t), (q2, q2_t)):
                        for p, pt in zip(net.parameters(), tgt.parameters(), strict=True):
                            pt.mul_(1 - cfg.tau).add_(cfg.tau * p)
        # 3. Log and checkpoint.
        if step % cfg.log_every == 0:
            cs = max(1, window["cav_steps"])
            row = {
                "step": step,
                "reward_per_cav_s": window["reward"] / cs / 0.1,
                "collisions_per_1000_cav_s": 1000 * window["collisions"] / (cs * 0.1),
                "mean_speed_ratio": window["speed"] / max(1, window["speed_n"]),
                "teacher_mse": window["bc"] / window["actor_updates"] if window["actor_updates"] else None,
                **{f"{t}_per_cav_s": window[t] / cs / 0.1 for t in REWARD_TERMS},
                "seconds": time.perf_counter() - started,
            }
            curve.append(row)
            window = {k: 0.0 for k in window}
            progress(
                f"rl {step}/{cfg.steps}: reward {row['reward_per_cav_s']:.3f}/s, "
                f"collisions {row['collisions_per_1000_cav_s']:.1f} per 1000 CAV-s, "
                f"v/v_max {row['mean_speed_ratio']:.2f}"
            )
        if step % cfg.eval_every == 0 or step == cfg.steps:
            evaluate_actor()
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            torch.save(
                {
                    "actor": actor.state_dict(),
                    "q1": q1.state_dict(),
                    "q2": q2.state_dict(),
                    "actor_t": actor_t.state_dict(),
                    "q1_t": q1_t.state_dict(),
                    "q2_t": q2_t.state_dict(),
                    "opt_actor": opt_actor.state_dict(),
                    "opt_critic": opt_critic.state_dict(),
                    "step": step,
                    "curve": curve,
                    "teacher_reward": teacher_reward,
                    "evaluations": evaluations,
                    "baselines": baselines,
                    "config": asdict(cfg),
                },
                ckpt,
            )
    torch.save({"actor": actor.state_dict(), "config": asdict(cfg), "step": step}, out / "policy.pt")
    # What the planner reads: the actor's weights for the core, no PyTorch needed to plan.
    write_policy(out / "policy.safetensors", actor.state_dict())
    (out / "curve.json").write_text(json.dumps(curve) + "\n", encoding="utf-8")
    if curve:
        plot_curve(curve, out / "learning-curve.png", teacher_reward)
    write_held_out(evaluations, baselines, out)
    return {
        "step": step,
        "updates": updates,
        "curve": curve,
        "teacher_reward": teacher_reward,
        "held_out": evaluations,
        "baselines": baselines,
    }


def demonstrate(
    env: TrafficVecEnv,
    obs: list[WorldView],
    buffer: deque[tuple[Any, ...]],
    cfg: TD3Config,
    actor: Any,
    progress: Progress,
) -> tuple[list[WorldView], float]:
    """Step 0: transitions driven by the shielded teacher into the buffer, then behaviour cloning
    of its actions. Returns the next observations and the teacher's reward per CAV-second."""
    torch, _ = _pyg()
    earned, cav_steps = 0.0, 0
    for _ in range(cfg.demo_steps):
        taken = env.teacher_actions()
        nxt, rewards, _, truncated, _ = env.step(taken)
        for w, (o, o2) in enumerate(zip(obs, nxt, strict=True)):
            if not len(o["ids"]):
                continue
            terms, paid, r = world_reward(rewards, w, o, o2)
            earned += float(total_reward(terms, REWARD_WEIGHTS)[paid].sum())
            cav_steps += int(paid.sum())
            buffer.append((o, taken[w].astype(np.float32), r, o2, float(truncated[w]), taken[w]))
        obs = nxt
    opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
    demos = list(buffer)
    loss = torch.zeros(())
    for _ in range(cfg.clone_updates):
        batch = random.sample(demos, min(cfg.batch, len(demos)))
        b = to_batch([x[0] for x in batch], [x[1] for x in batch])
        loss = ((actor(b) - b.action)[b.cav] ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    reward = earned / max(1, cav_steps) / 0.1
    progress(
        f"demonstrations: {len(demos)} transitions, the teacher's reward {reward:.3f}/s, "
        f"cloned to MSE {loss.item():.3f} (m/s^2)^2"
    )
    return obs, reward


def plot_curve(curve: list[dict[str, float]], path: Path, teacher_reward: float | None = None) -> None:
    from cimkit.plotting import learning_curve

    panels = [
        ("reward_per_cav_s", "reward per CAV-second"),
        ("collisions_per_1000_cav_s", "collisions per 1000 CAV-s"),
        ("mean_speed_ratio", "mean v / v_max"),
    ]
    # The teacher drove without exploration noise; the curve's rows have it.
    refs = None if teacher_reward is None else {"reward_per_cav_s": (teacher_reward, "teacher (no noise)")}
    learning_curve(curve, "step", "environment step", panels, "RL planner: TD3 learning curve", path, refs)
