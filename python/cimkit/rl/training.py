"""`cimkit train rl`: TD3 (twin critics, delayed policy updates, target policy smoothing) on the
scene graph, in the batched traffic environment. Reads top to bottom:

0. demonstrations: the worlds run with the CAVs driven by a teacher (IDM's free-road acceleration
   towards the limit, within the safety shield's caps); its accelerations are cloned into the
   actor, and the transitions seed the replay buffer;
1. step all worlds with the actor's accelerations plus exploration noise; store every world's
   transition (graph, actions, each CAV's own reward, next graph, where each vehicle is in it) in
   a replay buffer;
2. once the buffer has `warmup` transitions, each environment step makes one update: both
   critics, one Q-value per CAV, towards r_i + gamma min(Q1', Q2')_i(s', pi'(s') + clipped
   noise) of the same vehicle in the next graph (where it has none, r_i plus the value of the
   road going on, `credit`); after `critic_warmup` updates, every `policy_delay` updates the
   actor ascends the CAVs' Q1(s, pi(s)), pulled towards the teacher's action by a
   behaviour-cloning term (TD3+BC) whose weight stays, or falls linearly to zero by `bc_until`
   of the training (then plain TD3); without a teacher, the actor's gradient passes the
   shield's cap, a pull keeps it below (`straight_through`, `shield_pull`) and a governor to
   the speed limit (`speed_governor`); the targets
   follow by Polyak averaging;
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
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from cimkit.errors import CimkitError
from cimkit.rl import REWARD_TERMS
from cimkit.rl.env import TrafficVecEnv, total_reward
from cimkit.rl.nets import SPEED, V_MAX, _pyg, make_networks, shield_caps, to_batch
from cimkit.rl.policy_file import write_policy

if TYPE_CHECKING:
    from cimkit._core import WorldView

Progress = Callable[[str], None]

REWARD_WEIGHTS = {"speed": 1.0, "smoothness": 1.0, "collision": 1.0, "stop": 1.0, "shield": 1.0}
GRADIENT_COUNTERS = ("grad_q", "grad_teacher", "actor_step")
"""The curve's columns with `TD3Config.log_gradients`: per actor update, the norms of the Q
term's and the teacher term's gradients and of the update itself, over all the actor's weights."""


@dataclass(frozen=True)
class TD3Config:
    steps: int = 12_000
    """Environment steps (each steps every world by 0.1 s)."""
    worlds: int = 8
    demand: tuple[float, float] = (200.0, 500.0)
    """[vehicles/h per approach] drawn per episode; above about 500 the shield's rules and the
    simulator's HDVs can lock each other in a full junction (docs/rl.md)."""
    platoons: float = 0.0
    """Share of the training episodes that start as the paper's scenarios: a platoon on each
    approach, no gaps (`cimkit._core` `TrafficEnv`, `PLATOON`), where letting the minor road go
    first pays most; the held-out worlds stay continuous traffic. 0: none (the shipped policy's)."""
    buffer: int = 100_000
    warmup: int = 500
    batch: int = 64
    gamma: float = 0.98
    tau: float = 0.005
    lr: float = 3e-4
    actor_lr: float = 1e-4
    policy_delay: int = 2
    bc_weight: float = 2.5
    """The teacher as a warm start (TD3+BC, Fujimoto and Gu, 2021, whose alpha 0.4 this is the
    inverse of): the actor ascends Q / mean |Q| minus this weight times its squared distance to
    the teacher's action in the same state; 0: plain TD3 from the cloned start."""
    bc_until: float | None = None
    """Fraction of `steps` by which the teacher's weight falls linearly to zero; None: it stays
    (TD3+BC throughout). The default, because every run whose weight reached zero ended below
    the teacher, its CAVs slowing towards a stop within 1,000 steps of it (docs/rl.md)."""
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
    straight_through: bool = False
    """The actor's gradient passes the shield's cap as if it were not there (`Critic.forward`):
    an actor above the cap learns whether less than the cap would be better."""
    shield_pull: float = 0.0
    """Weight (beside the normalised Q term) of the actor's squared excess over the shield's cap
    (`over_the_cap`): keeps the actor at or below the cap, where the critic's slope is the
    action's effect, rather than above it, where the critic is flat but for the small shield
    penalty and a teacher-free actor rides the cap (docs/rl.md)."""
    speed_governor: float | None = None
    """tau [s] of the actor's speed governor: its acceleration at most (v_max - v) / tau
    (`cimkit.rl.nets`; written into the policy file, applied by the core too). None: none. The
    teacher-free actor otherwise spends 44 % of its time between 1 and 1.05 times the limit,
    where the shield lets it drive and the speed term falls (docs/rl.md)."""
    log_gradients: bool = False
    """Also log, per curve row, the mean norm over the actor's weights of each term's gradient
    (the critic's Q term and the teacher's pull as weighted) and of each actor update: where the
    two terms pull against each other, and how far the actor moves once the pull ends
    (docs/rl.md). Costs two more backward passes per actor update."""
    seed: int = 0
    threads: int = 1
    """PyTorch threads: the graphs are small, more only contend (and the figures in docs/rl.md
    were measured with one)."""
    device: str = "cpu"
    """Where the networks learn (`cuda` where PyTorch sees a GPU); the environment, its worlds
    and the replay buffer stay on the CPU."""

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

    def without_teacher(self) -> TD3Config:
        """TD3 from a randomly initialised actor: no demonstrations, no cloning, no teacher term
        in any loss (the teacher is only a line of the held-out curve). It learns without the fall
        of the warm-started runs whose pull ends. Its actor learns below the shield's cap
        (`straight_through`, `shield_pull`; without them it rode the cap, 65 % of its actions
        cut) and keeps to the speed limit (`speed_governor`): so, in 12,000 steps, three of four
        seeds end above the teacher (docs/rl.md)."""
        return replace(
            self,
            demo_steps=0,
            clone_updates=0,
            bc_weight=0.0,
            bc_until=None,
            straight_through=True,
            shield_pull=1.0,
            speed_governor=0.5,
        )


def world_reward(
    rewards: dict[str, list[np.ndarray]], w: int, o: WorldView, o2: WorldView
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """World w's step from observation o to o2: its reward terms (per vehicle of o2's
    `reward_ids`) and which of them are owed to the CAVs that acted in o."""
    terms = {t: rewards[t][w] for t in REWARD_TERMS}
    return terms, np.isin(o2["reward_ids"], o["ids"][o["is_cav"]])


def credit(
    terms: dict[str, np.ndarray], o: WorldView, o2: WorldView, ended: bool, gamma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per vertex of o: its own weighted reward for the step (0 for an HDV), so that each CAV's
    action is credited with its own outcome; its vertex in o2 (-1: it has left, or the episode
    ended and o2 is the next one's first graph); and, for those without one, the value of what
    comes after. The road goes on past the graph: a CAV that has left, or whose episode ended
    (by the time limit or a collision of others), is valued as driving on at the speed it had,
    its speed term / (1 - gamma); one that collided, at zero. Valued at zero on leaving, staying
    in the graph by driving slowly would pay (each step's speed term is positive) - the actor
    learned exactly that once the teacher's pull was gone (docs/rl.md)."""
    own = total_reward(terms, REWARD_WEIGHTS)
    row = {i: k for k, i in enumerate(o2["reward_ids"].tolist())}
    ids = o["ids"].tolist()
    k = np.array([row.get(i, -1) if cav else -1 for i, cav in zip(ids, o["is_cav"], strict=True)])
    paid = k >= 0
    r, tail = np.zeros(len(ids), np.float32), np.zeros(len(ids), np.float32)
    r[paid] = own[k[paid]]
    crashed = terms["collision"][k[paid]] < 0
    tail[paid] = np.where(crashed, 0.0, terms["speed"][k[paid]] / (1.0 - gamma))
    after = {} if ended else {i: j for j, i in enumerate(o2["ids"].tolist())}
    return r, np.array([after.get(i, -1) for i in ids], np.int64), tail


class Transition(NamedTuple):
    """One world's step in the replay buffer, per vertex of `graph` where not said otherwise."""

    graph: WorldView
    actions: np.ndarray
    reward: np.ndarray
    """Each CAV's own (0 for HDVs)."""
    next_graph: WorldView
    next_vertex: np.ndarray
    """The same vehicle's vertex in `next_graph`; -1: none (`credit`)."""
    tail: np.ndarray
    """The value of what comes after, where there is no next vertex (`credit`)."""
    teacher: np.ndarray
    """The teacher's actions in the same state."""


def record(
    terms: dict[str, np.ndarray],
    o: WorldView,
    o2: WorldView,
    ended: bool,
    actions: np.ndarray,
    teacher: np.ndarray,
    gamma: float,
) -> Transition | None:
    """A world's step from o to o2 with its reward terms (`world_reward`) as a transition (None
    where o had no vehicle)."""
    if not len(o["ids"]):
        return None
    r, after, tail = credit(terms, o, o2, ended, gamma)
    return Transition(o, actions.astype(np.float32), r, o2, after, tail, teacher)


def discounted_returns(run: list[tuple[int, Transition]], gamma: float) -> list[np.ndarray]:
    """Per transition of one world's consecutive steps, each vertex's discounted return: its own
    rewards, then the transition's `tail` where it leaves the graph, the episode ends, or the
    run does (or skips a step)."""
    out: list[np.ndarray] = []
    later: np.ndarray | None = None
    for k in range(len(run) - 1, -1, -1):
        t, tr = run[k]
        future = tr.tail.copy()
        if later is not None and run[k + 1][0] == t + 1:
            has = tr.next_vertex >= 0
            future[has] = later[tr.next_vertex[has]]
        later = (tr.reward + gamma * future).astype(np.float32)
        out.append(later)
    return out[::-1]


def over_the_cap(pi: Any, batch: Any) -> Any:
    """The CAVs' mean squared excess of the actor's accelerations over the shield's caps
    [(m/s^2)^2]: what the shield would cut."""
    torch, _ = _pyg()
    return (torch.relu(pi - shield_caps(batch))[batch.cav] ** 2).mean()


def teacher_free_from(cfg: TD3Config) -> float | None:
    """The step from which the teacher's weight is zero (None: it stays, TD3+BC throughout)."""
    if not cfg.bc_weight:
        return 0.0
    return None if cfg.bc_until is None else cfg.bc_until * cfg.steps


def teacher_weight(cfg: TD3Config, step: int) -> float:
    """The behaviour-cloning term's weight at `step`: `bc_weight`, falling linearly to 0 at
    `bc_until` of the training where that is given."""
    end = teacher_free_from(cfg)
    if end is None:
        return cfg.bc_weight
    return cfg.bc_weight * max(0.0, 1.0 - step / end) if end > 0 else 0.0


def norm(tensors: Any) -> float:
    """The Euclidean norm over all of `tensors` together (as over one vector of the weights)."""
    return float(sum(float((t**2).sum()) for t in tensors) ** 0.5)


def gradient_norm(loss: Any, params: list[Any]) -> float:
    """The norm of d loss / d params; the graph is kept for the update's own backward pass."""
    torch, _ = _pyg()
    grads = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
    return norm(g for g in grads if g is not None)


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
            terms, paid = world_reward(rewards, w, o, o2)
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


def learning_device(name: str) -> Any:
    """The torch device `name`, refused naming why where PyTorch cannot use it."""
    torch, _ = _pyg()
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise CimkitError(f"--device {name}: PyTorch sees no GPU here (torch.cuda.is_available() is False)")
    try:
        return torch.device(name)
    except RuntimeError as e:
        raise CimkitError(f"--device {name}: {e}") from e


def actor_act(actor: Any, device: Any = "cpu") -> Act:
    """The actor's accelerations without exploration noise."""
    torch, _ = _pyg()

    def act(env: TrafficVecEnv, obs: list[WorldView]) -> list[np.ndarray]:
        if not any(len(o["ids"]) for o in obs):
            return [np.zeros(0) for _ in obs]
        with torch.no_grad():
            mean = actor(to_batch(obs).to(device)).cpu().numpy().astype(np.float64)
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
    device = learning_device(cfg.device)
    torch.manual_seed(cfg.seed)
    random.seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)

    def graphs(gs: list[Any], actions: list[np.ndarray] | None = None) -> Any:
        return to_batch(gs, actions).to(device)

    def tensor(a: np.ndarray) -> Any:
        return torch.from_numpy(a).to(device)

    Actor, Critic = make_networks()
    actor, q1, q2 = (net.to(device) for net in (Actor(cfg.speed_governor), Critic(), Critic()))
    actor_t, q1_t, q2_t = copy.deepcopy(actor), copy.deepcopy(q1), copy.deepcopy(q2)
    opt_actor = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr)
    opt_critic = torch.optim.Adam([*q1.parameters(), *q2.parameters()], lr=cfg.lr)
    step, curve, updates = 0, [], 0
    """`updates` counts the critics' updates over the whole training, resumes included (the
    critics' warm-up and the policy delay count them)."""
    teacher_reward: float | None = None
    """The demonstrations' reward per CAV-second: the baseline of the curve."""
    evaluations: list[dict[str, float]] = []
    baselines: dict[str, dict[str, float]] = {}
    """On the held-out worlds: the teacher, and the CAVs' own planners (NC)."""
    ckpt = out / "checkpoint.pt"
    if resume and ckpt.exists():
        state = torch.load(ckpt, weights_only=False, map_location=device)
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
        # Checkpoints from before the count was kept: one update a step (the demonstrations
        # fill the buffer past `warmup`).
        updates = state.get("updates", step)
        teacher_reward = state.get("teacher_reward")
        evaluations, baselines = state.get("evaluations", []), state.get("baselines", {})
        progress(f"resumed at step {step} from {ckpt}")
    env = TrafficVecEnv(worlds=cfg.worlds, demand=cfg.demand, seed=cfg.seed + step, platoons=cfg.platoons)
    obs, _ = env.reset()
    buffer: deque[Transition] = deque(maxlen=cfg.buffer)
    counters = [
        "reward",
        "cav_steps",
        "collisions",
        "speed_ratio",
        "speed_n",
        "bc",
        "actor_updates",
        *GRADIENT_COUNTERS,
        *REWARD_TERMS,
    ]
    window = dict.fromkeys(counters, 0.0)
    started, updates_before = time.perf_counter(), updates
    if step == 0 and cfg.demo_steps:
        obs, teacher_reward = demonstrate(env, obs, buffer, cfg, actor, (q1, q2), progress, graphs)
        # The targets start where the networks do: the cloned actor, the critics on the
        # teacher's returns (left at their random start, they would be what TD learns towards).
        for net, tgt in ((actor, actor_t), (q1, q1_t), (q2, q2_t)):
            tgt.load_state_dict(net.state_dict())
    for name, act in BASELINES.items():
        if name not in baselines:
            baselines[name] = held_out(act, cfg)
            progress(f"held-out worlds: {name}'s reward {baselines[name]['reward_per_cav_s']:.3f}/s")

    def evaluate_actor() -> None:
        row = {"step": step, **held_out(actor_act(actor, device), cfg)}
        evaluations.append(row)
        progress(f"held-out worlds at step {step}: reward {row['reward_per_cav_s']:.3f}/s")

    if not evaluations:
        evaluate_actor()  # where training starts: the cloned (or untrained) actor
    while step < cfg.steps:
        # 1. Act in every world and store the transitions.
        with torch.no_grad():
            mean = actor(graphs(obs)).cpu().numpy() if any(len(o["ids"]) for o in obs) else np.zeros(0)
        actions, k = [], 0
        for o in obs:
            n = len(o["ids"])
            a = mean[k : k + n] + rng.normal(0.0, cfg.explore_noise, n)
            actions.append(np.clip(a, -6.0, 3.0))
            k += n
        teacher = env.teacher_actions()
        nxt, rewards, _, truncated, _ = env.step(actions)
        for w, (o, o2) in enumerate(zip(obs, nxt, strict=True)):
            terms, paid = world_reward(rewards, w, o, o2)
            tr = record(terms, o, o2, bool(truncated[w]), actions[w], teacher[w], cfg.gamma)
            if tr is not None:
                buffer.append(tr)
            window["reward"] += float(total_reward(terms, REWARD_WEIGHTS)[paid].sum())
            window["cav_steps"] += int(paid.sum())
            window["collisions"] += int((terms["collision"] < 0).sum())
            cav = o["is_cav"]
            window["speed_ratio"] += float((o["x"][cav, SPEED] / np.maximum(o["x"][cav, V_MAX], 0.1)).sum())
            window["speed_n"] += int(cav.sum())
            for t in REWARD_TERMS:
                window[t] += float(terms[t][paid].sum())
        obs = nxt
        step += 1
        # 2. Learn.
        if len(buffer) >= cfg.warmup:
            batch = random.sample(buffer, cfg.batch)
            s = graphs([b.graph for b in batch], [b.actions for b in batch])
            s2 = graphs([b.next_graph for b in batch])
            r = tensor(np.concatenate([b.reward for b in batch]))
            # Each vertex's row in the next batch (-1: none, no bootstrap).
            ptr = s2.ptr.cpu().numpy()
            after = np.concatenate(
                [np.where(b.next_vertex >= 0, b.next_vertex + ptr[k], -1) for k, b in enumerate(batch)]
            )
            has_next = tensor(after >= 0)
            tail = tensor(np.concatenate([b.tail for b in batch]))
            with torch.no_grad():
                a2 = actor_t(s2)
                a2 = (
                    a2 + (torch.randn_like(a2) * cfg.target_noise).clamp(-cfg.target_clip, cfg.target_clip)
                ).clamp(-6.0, 3.0)
                q_next = torch.min(q1_t(s2, a2), q2_t(s2, a2))
                target = r + cfg.gamma * torch.where(has_next, q_next[tensor(np.maximum(after, 0))], tail)
            cav = s.cav
            critic_loss = ((q1(s, s.action) - target)[cav] ** 2).mean() + (
                (q2(s, s.action) - target)[cav] ** 2
            ).mean()
            opt_critic.zero_grad()
            critic_loss.backward()
            opt_critic.step()
            updates += 1
            if updates % cfg.policy_delay == 0 and updates > cfg.critic_warmup:
                pi = actor(s)
                q = q1(s, pi, straight_through=cfg.straight_through)[cav]
                # The Q term normalised (TD3+BC's scale), plus the teacher's pull while it lasts.
                actor_loss = -q.mean() / q.abs().mean().detach().clamp(min=1e-3)
                if cfg.shield_pull:
                    actor_loss = actor_loss + cfg.shield_pull * over_the_cap(pi, s)
                near = tensor(np.concatenate([b.teacher for b in batch]).astype(np.float32))
                bc = ((pi - near)[cav] ** 2).mean()
                weight = teacher_weight(cfg, step)
                if cfg.log_gradients:
                    params = list(actor.parameters())
                    before = [p.detach().clone() for p in params]
                    for name, term in (("grad_q", actor_loss), ("grad_teacher", weight * bc)):
                        window[name] += gradient_norm(term, params)
                if weight > 0.0:
                    actor_loss = actor_loss + weight * bc
                window["bc"] += float(bc.detach())
                window["actor_updates"] += 1
                opt_actor.zero_grad()
                actor_loss.backward()
                opt_actor.step()
                if cfg.log_gradients:
                    window["actor_step"] += norm(p.detach() - b for p, b in zip(params, before, strict=True))
            if updates % cfg.policy_delay == 0:
                # The critics' targets follow during their warm-up too (towards fixed targets
                # they would fit a standing guess); the actor's is its copy until it moves.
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
                "mean_speed_ratio": window["speed_ratio"] / max(1, window["speed_n"]),
                "teacher_mse": window["bc"] / window["actor_updates"] if window["actor_updates"] else None,
                "teacher_weight": teacher_weight(cfg, step),
                **(
                    {
                        k: window[k] / window["actor_updates"] if window["actor_updates"] else None
                        for k in GRADIENT_COUNTERS
                    }
                    if cfg.log_gradients
                    else {}
                ),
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
                    "updates": updates,
                    "curve": curve,
                    "teacher_reward": teacher_reward,
                    "evaluations": evaluations,
                    "baselines": baselines,
                    "config": asdict(cfg),
                },
                ckpt,
            )
    weights = {k: v.cpu() for k, v in actor.state_dict().items()}
    torch.save({"actor": weights, "config": asdict(cfg), "step": step}, out / "policy.pt")
    # What the planner reads: the actor's weights for the core, no PyTorch needed to plan.
    write_policy(out / "policy.safetensors", weights, cfg.speed_governor)
    (out / "curve.json").write_text(json.dumps(curve) + "\n", encoding="utf-8")
    if curve:
        plot_curve(curve, out / "learning-curve.png", teacher_reward)
    write_held_out(evaluations, baselines, out)
    return {
        "step": step,
        "updates": updates - updates_before,
        "curve": curve,
        "teacher_reward": teacher_reward,
        "held_out": evaluations,
        "baselines": baselines,
    }


def demonstrate(
    env: TrafficVecEnv,
    obs: list[WorldView],
    buffer: deque[Transition],
    cfg: TD3Config,
    actor: Any,
    critics: tuple[Any, Any],
    progress: Progress,
    graphs: Callable[..., Any] = to_batch,
) -> tuple[list[WorldView], float]:
    """Step 0: transitions driven by the shielded teacher into the buffer, then behaviour cloning
    of its actions into the actor and the teacher's discounted returns into the critics (TD from
    zero needs about 1 / (1 - gamma) times the targets' lag in updates to carry the speed term's
    future into Q: 2,000 updates from a random start left Q at -0.03 where the returns average
    2.8, docs/rl.md). Returns the next observations and the teacher's reward per CAV-second."""
    torch, _ = _pyg()
    earned, cav_steps = 0.0, 0
    runs: list[list[tuple[int, Transition]]] = [[] for _ in obs]
    """Each world's transitions with their step, for the returns."""
    for t in range(cfg.demo_steps):
        taken = env.teacher_actions()
        nxt, rewards, _, truncated, _ = env.step(taken)
        for w, (o, o2) in enumerate(zip(obs, nxt, strict=True)):
            terms, paid = world_reward(rewards, w, o, o2)
            tr = record(terms, o, o2, bool(truncated[w]), taken[w], taken[w], cfg.gamma)
            if tr is None:
                continue
            buffer.append(tr)
            earned += float(total_reward(terms, REWARD_WEIGHTS)[paid].sum())
            cav_steps += int(paid.sum())
            runs[w].append((t, tr))
        obs = nxt
    demos = [tr for run in runs for _, tr in run]
    returns = [g for run in runs for g in discounted_returns(run, cfg.gamma)]
    opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
    opt_q = torch.optim.Adam([p for q in critics for p in q.parameters()], lr=1e-3)
    loss, q_loss = torch.zeros(()), torch.zeros(())
    for _ in range(cfg.clone_updates):
        pick = random.sample(range(len(demos)), min(cfg.batch, len(demos)))
        b = graphs([demos[k].graph for k in pick], [demos[k].actions for k in pick])
        loss = ((actor(b) - b.action)[b.cav] ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        g = torch.from_numpy(np.concatenate([returns[k] for k in pick])).to(b.x.device)
        q_loss = torch.stack([(((q(b, b.action) - g)[b.cav]) ** 2).mean() for q in critics]).mean()
        opt_q.zero_grad()
        q_loss.backward()
        opt_q.step()
    if demos:
        progress(
            f"the critics fitted to the teacher's returns (mean {np.concatenate(returns).mean():.2f}):"
            f" MSE {float(q_loss.detach()):.3f}"
        )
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
    if any(c.get("actor_step") is not None for c in curve):
        panels += [
            ("grad_q", "|d Q term / d actor|"),
            ("grad_teacher", "|d teacher term / d actor|"),
            ("actor_step", "|actor update|"),
        ]
    # The teacher drove without exploration noise; the curve's rows have it.
    refs = None if teacher_reward is None else {"reward_per_cav_s": (teacher_reward, "teacher (no noise)")}
    learning_curve(curve, "step", "environment step", panels, "RL planner: TD3 learning curve", path, refs)
