"""`cimkit train driver-model`: MLP_gap supervised on gap decisions logged from the simulator's
HDVs, then MLP_acc with PPO in closed loop (every vehicle driven by the policy) on several
junction layouts, and an evaluation against held-out HDV runs. Reads top to bottom:

1. simulate HDV traffic on every layout, extract gap decisions, fit MLP_gap;
2. warm-start MLP_acc by behaviour cloning of an IDM teacher in the training environment, then
   PPO (clipped surrogate, GAE) on the environment's reward;
3. report gap-decision accuracy and the 10 s trajectory error on held-out runs, write the model
   file, a report and the learning curves.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from cimkit import _core

if TYPE_CHECKING:
    from cimkit._core import SceneArrays
from cimkit.driver_model import ACC_INPUTS, GAP_INPUTS
from cimkit.driver_model.gap_data import GapSamples, gap_samples, trajectories
from cimkit.driver_model.nets import ACC_SCALE, HEADING_SCALE, _torch, make_mlp, model_json
from cimkit.map import Arm, JunctionParams, Map
from cimkit.scenarios import Scenario, VehicleKind, VehicleSpawn
from cimkit.simulation import SimConfig, SimResult, simulate

Progress = Callable[[str], None]


@dataclass(frozen=True)
class TrainConfig:
    gap_runs: int = 150
    """Simulated HDV runs per layout for gap decisions."""
    gap_epochs: int = 300
    ppo_iterations: int = 300
    worlds: int = 64
    slots: int = 8
    rollout_steps: int = 64
    warm_start_steps: int = 300
    eval_runs: int = 40
    seed: int = 0
    gap_class_weights: bool = False
    """Weigh MLP_gap's two classes equally (cimkit's choice until 2026-12-18). Off: plain
    cross-entropy, so that its probabilities are how often the modelled drivers go, as the
    paper's MLP_gap, "trained using supervised learning on real driving data", models them."""
    human_driver: str = field(default_factory=lambda: SimConfig().human_driver)
    """The simulated human drivers whose gap decisions MLP_gap learns (`SimConfig.human_driver`):
    the planners' model of the humans they plan around is trained on the humans they meet."""

    @classmethod
    def quick(cls) -> TrainConfig:
        """A few seconds: for tests and to check a setup."""
        return cls(
            gap_runs=8,
            gap_epochs=20,
            ppo_iterations=2,
            worlds=4,
            rollout_steps=16,
            warm_start_steps=30,
            eval_runs=3,
        )


def training_layouts() -> list[Map]:
    """Ulm-Lehr and three generated junctions: a right-angled T, a four-way with a minor road,
    and a skewed T with bends."""
    t = JunctionParams(
        [Arm("E", 0, "major", 13.9), Arm("N", 90, "minor", 8.3), Arm("W", 180, "major", 13.9)], name="train-t"
    )
    four = JunctionParams(
        [
            Arm("E", 0, "major", 11.1),
            Arm("N", 90, "minor", 8.3),
            Arm("W", 180, "major", 11.1),
            Arm("S", 270, "minor", 8.3),
        ],
        name="train-four",
    )
    skew = JunctionParams(
        [
            Arm("E", 10, "major", 11.1, bend_deg=-20),
            Arm("N", 110, "minor", 11.1),
            Arm("W", 200, "major", 11.1, bend_deg=25),
        ],
        name="train-skew",
    )
    return [Map.builtin(), Map.junction(t), Map.junction(four), Map.junction(skew)]


def random_traffic(map_: Map, n: int, seed: int) -> Scenario:
    """n HDVs on random routes entering over 25 s: varied gaps for gap decisions."""
    rng = np.random.default_rng(seed)
    routes = map_.route_ids
    spawns = tuple(
        VehicleSpawn(
            k,
            routes[rng.integers(len(routes))],
            0,
            float(rng.uniform(-90, -50)),
            float(rng.uniform(5.0, 11.0)),
            VehicleKind.HDV,
            float(t),
        )
        for k, t in enumerate(np.sort(rng.uniform(0, 25, n)))
    )
    return Scenario(f"train-{seed}", spawns, seed=seed)


def hdv_runs(map_: Map, runs: int, seed: int, human_driver: str | None = None) -> list[SimResult]:
    cfg = SimConfig(t_max=90.0, human_driver=human_driver or SimConfig().human_driver)
    return [simulate(random_traffic(map_, 8, seed + k), "hdv", map_, config=cfg) for k in range(runs)]


# -- 1. MLP_gap ---------------------------------------------------------------------------------


RELIABILITY_BINS = 10


def reliability(probability: npt.NDArray[np.float64], went: npt.NDArray[np.bool_]) -> dict[str, Any]:
    """How well predicted probabilities of going match how often the drivers went: per bin of
    probability (tenths) the mean prediction, the observed share and the samples; the expected
    calibration error (the bins' |prediction - share| weighed by samples); the share of
    "go" decisions at the 0.5 threshold against the data's."""
    edges = np.linspace(0.0, 1.0, RELIABILITY_BINS + 1)
    k = np.clip(np.digitize(probability, edges) - 1, 0, RELIABILITY_BINS - 1)
    bins = []
    for b in range(RELIABILITY_BINS):
        m = k == b
        if m.any():
            bins.append(
                {
                    "low": float(edges[b]),
                    "high": float(edges[b + 1]),
                    "predicted": float(probability[m].mean()),
                    "observed": float(went[m].mean()),
                    "samples": int(m.sum()),
                }
            )
    n = max(len(went), 1)
    ece = sum(abs(b["predicted"] - b["observed"]) * b["samples"] for b in bins) / n
    return {
        "bins": bins,
        "expected_calibration_error": float(ece),
        "mean_probability": float(probability.mean()) if len(went) else float("nan"),
        "share_predicted_go": float((probability > 0.5).mean()) if len(went) else float("nan"),
        "share_went": float(went.mean()) if len(went) else float("nan"),
    }


def train_gap(
    train: GapSamples, test: GapSamples, cfg: TrainConfig, progress: Progress
) -> tuple[Any, dict[str, Any]]:
    torch = _torch()
    torch.manual_seed(cfg.seed)
    gap = make_mlp(GAP_INPUTS)
    x, y = torch.from_numpy(train.x), torch.from_numpy(train.went_first.astype(np.float32))
    weight = None
    if cfg.gap_class_weights:  # most samples wait: weigh the classes equally (not calibrated)
        pos = float(y.mean().clamp(0.01, 0.99))
        weight = torch.where(y > 0.5, 0.5 / pos, 0.5 / (1 - pos))
    opt = torch.optim.Adam(gap.parameters(), lr=3e-3)
    for epoch in range(cfg.gap_epochs):
        opt.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(gap(x), y, weight=weight)
        loss.backward()
        opt.step()
        if (epoch + 1) % max(1, cfg.gap_epochs // 5) == 0:
            progress(f"gap {epoch + 1}/{cfg.gap_epochs}: loss {loss.item():.3f}")
    with torch.no_grad():
        probability = torch.sigmoid(gap(torch.from_numpy(test.x))).numpy().astype(np.float64)
    truth = test.went_first
    pred = probability > 0.5
    acc = float((pred == truth).mean()) if len(truth) else float("nan")
    recall = [
        float((pred[truth == c] == c).mean()) if (truth == c).any() else float("nan") for c in (False, True)
    ]
    shipped = 1.0 / (1.0 + np.exp(-_core.DriverModel.builtin().gap_logit(test.x)))
    return gap, {
        "accuracy": acc,
        "balanced_accuracy": float(np.nanmean(recall)),
        "test_samples": len(truth),
        "train_samples": len(train),
        "share_went_first": float(truth.mean()) if len(truth) else float("nan"),
        "class_weights": cfg.gap_class_weights,
        "reliability": reliability(probability, truth),
        "reliability_of_the_model_shipped_before": reliability(shipped, truth),
    }


def plot_reliability(gap_metrics: dict[str, Any], path: Path) -> None:
    """The reliability diagram: observed share of "went first" against the predicted
    probability, per bin, for the model just trained and the one shipped before it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="calibrated")
    for key, label, style in (
        ("reliability", "trained now", "o-"),
        ("reliability_of_the_model_shipped_before", "shipped before", "s:"),
    ):
        r = gap_metrics[key]
        ax.plot(
            [b["predicted"] for b in r["bins"]],
            [b["observed"] for b in r["bins"]],
            style,
            label=f"{label} (ECE {r['expected_calibration_error']:.3f}, "
            f"go {100 * r['share_predicted_go']:.0f} % vs {100 * r['share_went']:.0f} %)",
        )
    ax.set_xlabel("MLP_gap: predicted probability of going first")
    ax.set_ylabel("share that went first (held-out)")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title("MLP_gap reliability")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# -- 2. MLP_acc -----------------------------------------------------------------------------------


def _value_net(torch: Any) -> Any:
    nn = torch.nn
    scale = torch.tensor([ACC_SCALE.get(n, HEADING_SCALE) for n in ACC_INPUTS])

    class Value(nn.Module):  # type: ignore[misc, name-defined]
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("scale", scale)
            self.net = nn.Sequential(
                nn.Linear(len(ACC_INPUTS), 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 1)
            )

        def forward(self, x: Any) -> Any:
            return self.net(x / self.scale).squeeze(-1)

    return Value()


def warm_start(env: Any, acc: Any, steps: int, progress: Progress) -> float:
    """Behaviour cloning of the environment's IDM teacher, so PPO starts from a sane driver."""
    torch = _torch()
    obs, target = [], []
    o = env.observe()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        m = o["mask"]
        obs.append(o["obs"][m])
        target.append(o["teacher"][m])
        o = env.step(o["teacher"] + rng.normal(0, 0.5, len(m)))
    x = torch.from_numpy(np.concatenate(obs))
    y = torch.from_numpy(np.concatenate(target).astype(np.float32))
    opt = torch.optim.Adam(acc.parameters(), lr=3e-3)
    for _ in range(400):
        idx = torch.randint(0, len(x), (4096,))
        opt.zero_grad()
        loss = ((acc(x[idx]) - y[idx]) ** 2).mean()
        loss.backward()
        opt.step()
    progress(f"warm start: {len(x)} samples, teacher MSE {loss.item():.3f} (m/s^2)^2")
    return float(loss.item())


def ppo(env: Any, acc: Any, cfg: TrainConfig, progress: Progress) -> list[dict[str, float]]:
    """PPO with a Gaussian policy around MLP_acc's output; returns the learning curve."""
    torch = _torch()
    value = _value_net(torch)
    log_std = torch.nn.Parameter(torch.tensor(-0.7))
    opt = torch.optim.Adam([*acc.parameters(), log_std, *value.parameters()], lr=3e-4)
    gamma, lam, clip = 0.99, 0.95, 0.2
    curve = []
    o = env.observe()
    for it in range(cfg.ppo_iterations):
        started = time.perf_counter()
        buf: dict[str, list[npt.NDArray[Any]]] = {
            k: [] for k in ("obs", "act", "logp", "val", "rew", "done", "mask")
        }
        collisions = 0
        for _ in range(cfg.rollout_steps):
            x = torch.from_numpy(o["obs"])
            with torch.no_grad():
                mean, v = acc(x), value(x)
                a = mean + log_std.exp() * torch.randn_like(mean)
                logp = torch.distributions.Normal(mean, log_std.exp()).log_prob(a)
            nxt = env.step(a.numpy().astype(np.float64))
            for k, val in (
                ("obs", o["obs"]),
                ("act", a.numpy()),
                ("logp", logp.numpy()),
                ("val", v.numpy()),
                ("rew", nxt["reward"]),
                ("done", nxt["done"] | ~o["mask"]),
                ("mask", o["mask"]),
            ):
                buf[k].append(val)
            collisions += int(nxt["collided"].sum())
            o = nxt
        with torch.no_grad():
            last = value(torch.from_numpy(o["obs"])).numpy()
        b = {k: np.stack(v) for k, v in buf.items()}
        adv = np.zeros_like(b["rew"])
        running = np.zeros(b["rew"].shape[1], dtype=np.float64)
        for t in reversed(range(cfg.rollout_steps)):
            nv = last if t == cfg.rollout_steps - 1 else b["val"][t + 1]
            live = 1.0 - b["done"][t]
            delta = b["rew"][t] + gamma * nv * live - b["val"][t]
            running = delta + gamma * lam * live * running
            adv[t] = running
        ret = adv + b["val"]
        m = b["mask"].ravel()
        flat = {
            k: torch.from_numpy(np.ascontiguousarray(v.reshape(-1, *v.shape[2:])[m]).astype(np.float32))
            for k, v in (
                ("obs", b["obs"]),
                ("act", b["act"]),
                ("logp", b["logp"]),
                ("adv", adv),
                ("ret", ret),
            )
        }
        flat["adv"] = (flat["adv"] - flat["adv"].mean()) / (flat["adv"].std() + 1e-8)
        n = len(flat["act"])
        for _ in range(4):
            perm = torch.randperm(n)
            for start in range(0, n, 2048):
                idx = perm[start : start + 2048]
                dist = torch.distributions.Normal(acc(flat["obs"][idx]), log_std.exp())
                ratio = (dist.log_prob(flat["act"][idx]) - flat["logp"][idx]).exp()
                a_ = flat["adv"][idx]
                policy_loss = -torch.min(ratio * a_, ratio.clamp(1 - clip, 1 + clip) * a_).mean()
                value_loss = ((value(flat["obs"][idx]) - flat["ret"][idx]) ** 2).mean()
                opt.zero_grad()
                (policy_loss + 0.5 * value_loss).backward()
                torch.nn.utils.clip_grad_norm_([*acc.parameters(), log_std, *value.parameters()], 0.5)
                opt.step()
        speed = b["obs"][..., 1][b["mask"]] / np.maximum(b["obs"][..., 2][b["mask"]], 0.1)
        row = {
            "iteration": it + 1,
            "reward_per_vehicle_s": float(b["rew"][b["mask"]].mean() / env_dt()),
            "collisions_per_1000_vehicle_s": 1000.0 * collisions / max(1.0, m.sum() * env_dt()),
            "mean_speed_ratio": float(speed.mean()),
            "std": float(log_std.detach().exp()),
            "seconds": time.perf_counter() - started,
        }
        curve.append(row)
        progress(
            f"ppo {it + 1}/{cfg.ppo_iterations}: reward {row['reward_per_vehicle_s']:.3f}/s, "
            f"collisions {row['collisions_per_1000_vehicle_s']:.2f} per 1000 vehicle-s, "
            f"v/v_max {row['mean_speed_ratio']:.2f}"
        )
    return curve


def env_dt() -> float:
    return 0.1


# -- 3. Evaluation ----------------------------------------------------------------------------------


def trajectory_error(
    model: _core.DriverModel, map_: Map, runs: list[SimResult], horizon: float = 10.0
) -> dict[str, float]:
    """Predicts held-out HDV runs from t0 = 2 s and 8 s over `horizon` (routes known) and compares
    arc lengths with the record: final (FDE) and average (ADE) displacement, and both for a
    constant-speed prediction as a yardstick."""
    fde, ade, fde_cv, ade_cv = [], [], [], []
    index = {r: i for i, r in enumerate(map_.route_ids)}
    for r in runs:
        trajs = trajectories(r)
        for t0 in (2.0, 8.0):
            here = [tr for tr in trajs if tr.t[0] <= t0 + 1e-9 and tr.t[-1] >= t0 + horizon - 1e-9]
            if not here:
                continue
            s0 = np.array([np.interp(t0, tr.t, tr.s) for tr in here])
            v0 = np.array([np.interp(t0, tr.t, tr.speed) for tr in here])
            scene: SceneArrays = {
                "id": np.array([tr.id for tr in here], dtype=np.uint32),
                "route": np.array([index[tr.route] for tr in here], dtype=np.uint32),
                "s": s0,
                "speed": v0,
                "length": np.full(len(here), 4.6),
                "is_cav": np.zeros(len(here), dtype=bool),
            }
            pred = _core.predict_scene(map_._inner, scene, [], model, horizon, 0.1)
            ts = t0 + np.arange(pred["s"].shape[0]) * 0.1
            for k, tr in enumerate(here):
                truth = np.interp(ts, tr.t, tr.s)
                err = np.abs(pred["s"][:, k] - truth)
                cv = np.abs(s0[k] + v0[k] * (ts - t0) - truth)
                ok = np.isfinite(err)
                if ok[-1]:
                    fde.append(err[-1])
                    fde_cv.append(cv[-1])
                ade.append(err[ok].mean())
                ade_cv.append(cv[ok].mean())

    def stats(x: list[float]) -> float:
        return float(np.median(x)) if x else float("nan")

    return {
        "vehicles": len(ade),
        "fde_median_m": stats(fde),
        "fde_mean_m": float(np.mean(fde)) if fde else float("nan"),
        "ade_median_m": stats(ade),
        "fde_median_constant_speed_m": stats(fde_cv),
        "ade_median_constant_speed_m": stats(ade_cv),
    }


def plot_curves(curve: list[dict[str, float]], path: Path) -> None:
    from cimkit.plotting import learning_curve

    panels = [
        ("reward_per_vehicle_s", "reward per vehicle-second"),
        ("collisions_per_1000_vehicle_s", "collisions per 1000 vehicle-s"),
        ("mean_speed_ratio", "mean v / v_max"),
    ]
    learning_curve(curve, "iteration", "PPO iteration", panels, "MLP_acc: PPO learning curve", path)


@dataclass(frozen=True)
class IndSource:
    """Gap decisions from inD recordings instead of the simulator (the paper's source)."""

    directory: Path
    recordings: tuple[str, ...]
    map: Map
    """A cimkit map of the recorded junction."""
    offset: tuple[float, float] = (0.0, 0.0)
    """Added to inD coordinates to reach the map's [m]."""

    def samples(self) -> GapSamples:
        from cimkit.driver_model import ind

        parts = []
        for rec in self.recordings:
            trajs = ind.on_map(ind.load_recording(self.directory, rec), self.map, self.offset)
            parts.append(gap_samples(trajs, self.map))
        return GapSamples.concat(parts)


def split_by_pair(samples: GapSamples, test_share: float, seed: int) -> tuple[GapSamples, GapSamples]:
    """Held-out decisions: whole pairs, so that no decision is in both sets."""
    rng = np.random.default_rng(seed)
    pairs = np.unique(samples.pair)
    test = rng.random(len(pairs)) < test_share
    is_test = np.isin(samples.pair, pairs[test])

    def take(m: npt.NDArray[np.bool_]) -> GapSamples:
        return GapSamples(samples.x[m], samples.went_first[m], samples.pair[m])

    return take(~is_test), take(is_test)


def train_driver_model(
    output: str | Path,
    cfg: TrainConfig | None = None,
    progress: Progress = print,
    ind: IndSource | None = None,
) -> dict[str, Any]:
    """Trains both networks and writes `driver-model.json`, `report.json` and
    `learning-curve.png` into `output`; returns the report. With `ind`, MLP_gap learns from
    those recordings (a fifth held out) instead of the simulator's HDVs."""
    cfg = cfg or TrainConfig()
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    torch = _torch()
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    started = time.perf_counter()
    layouts = training_layouts()
    progress(f"layouts: {', '.join(m.name for m in layouts)}")
    # 1. Gap decisions: training runs on every layout, held-out runs (other seeds) on Ulm-Lehr.
    train_parts = []
    for k, m in enumerate(layouts):
        for r in hdv_runs(m, cfg.gap_runs, cfg.seed * 100_000 + k * 10_000, cfg.human_driver):
            train_parts.append(gap_samples(trajectories(r), m))
    held_out = hdv_runs(layouts[0], cfg.eval_runs, cfg.seed * 100_000 + 90_000, cfg.human_driver)
    if ind is None:
        test = GapSamples.concat([gap_samples(trajectories(r), layouts[0]) for r in held_out])
        train = GapSamples.concat(train_parts)
    else:
        train, test = split_by_pair(ind.samples(), 0.2, cfg.seed)
    progress(f"gap decisions: {len(train)} training samples, {len(test)} held out")
    gap, gap_metrics = train_gap(train, test, cfg, progress)
    # 2. MLP_acc in closed loop, gap decisions by the MLP_gap just trained.
    gap_only = _core.DriverModel.from_json(model_json(make_mlp(ACC_INPUTS), gap, {}))
    env = _core.DriverEnv([m._inner for m in layouts], cfg.worlds, cfg.slots, gap_only, cfg.seed)
    acc = make_mlp(ACC_INPUTS)
    warm_mse = warm_start(env, acc, cfg.warm_start_steps, progress)
    curve = ppo(env, acc, cfg, progress)
    # 3. Evaluation and files.
    source = f"inD recordings {', '.join(ind.recordings)}" if ind else "simulator HDVs"
    training = {"config": asdict(cfg), "layouts": [m.name for m in layouts], "gap_source": source}
    model = _core.DriverModel.from_json(model_json(acc, gap, training))
    traj = trajectory_error(model, layouts[0], held_out)
    report = {
        "gap": gap_metrics,
        "trajectory_10s": traj,
        "warm_start_mse": warm_mse,
        "ppo_final": curve[-1] if curve else {},
        "seconds": time.perf_counter() - started,
        **training,
    }
    (out / "driver-model.json").write_text(
        model_json(acc, gap, {**training, "report": report}) + "\n", encoding="utf-8"
    )
    (out / "report.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    if curve:
        plot_curves(curve, out / "learning-curve.png")
    plot_reliability(gap_metrics, out / "reliability.png")
    (out / "curve.json").write_text(json.dumps(curve) + "\n", encoding="utf-8")
    progress(
        f"gap accuracy {gap_metrics['accuracy']:.3f} (balanced {gap_metrics['balanced_accuracy']:.3f}, "
        f"expected calibration error {gap_metrics['reliability']['expected_calibration_error']:.3f}) on "
        f"{gap_metrics['test_samples']} held-out samples; 10 s trajectory error: median FDE "
        f"{traj['fde_median_m']:.2f} m, ADE {traj['ade_median_m']:.2f} m (constant speed: "
        f"{traj['fde_median_constant_speed_m']:.2f} / {traj['ade_median_constant_speed_m']:.2f} m) over "
        f"{traj['vehicles']} vehicles; {report['seconds']:.0f} s"
    )
    return report


__all__ = ["IndSource", "TrainConfig", "replace", "train_driver_model", "training_layouts"]
