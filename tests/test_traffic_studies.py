"""Continuous traffic, traffic modes at any CAV share, perception errors, and the studies built on
them (docs/studies.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cimkit import CimkitError, edge, evaluation, scenarios
from cimkit.demand import Demand, demand_scenario, parse_id
from cimkit.planners.opt import OptPlanner
from cimkit.report.rows import load_rows
from cimkit.simulation import SimConfig, simulate


def test_demand_arrivals_are_poisson_at_the_volume_split_as_asked(ulm_lehr):
    demand = Demand(duration=3600.0, arm_shares={"N": 1.0, "E": 3.0, "W": 0.0})
    sc = demand_scenario(ulm_lehr, demand, "demand-800-4")
    assert sc == demand_scenario(ulm_lehr, demand, "demand-800-4"), "the id and the shape fix the arrivals"
    arms = [ulm_lehr.route(v.route).from_arm for v in sc.vehicles]
    assert arms.count("W") == 0 and 0.2 < arms.count("N") / len(arms) < 0.3
    assert 720 < len(sc.vehicles) < 880, "800 veh/h over an hour"
    t = np.array([v.t_spawn for v in sc.vehicles if ulm_lehr.route(v.route).from_arm == "E"])
    gaps = np.diff(t)
    assert abs(gaps.mean() - 3600 / 600) < 0.6 and abs(gaps.std() / gaps.mean() - 1.0) < 0.15, "exponential"
    for bad, match in (
        ("demand-0-1", "volume must be > 0"),
        ("demand-x-1", "not demand-<veh/h>-<seed>"),
        ("demand-600", "not demand-<veh/h>-<seed>"),
    ):
        with pytest.raises(CimkitError, match=match):
            parse_id(bad)
    with pytest.raises(CimkitError, match="unknown arm Q"):
        demand_scenario(ulm_lehr, Demand(arm_shares={"Q": 1.0}), "demand-600-0")
    with pytest.raises(CimkitError, match="warmup < duration"):
        Demand(duration=60.0, warmup=60.0)


def test_penetration_modes_nest_and_hit_their_share():
    sc = scenarios.by_id("rand-007")
    cavs = {
        p: {v.id for v in sc.with_traffic(scenarios.penetration(p)).vehicles if v.kind.value == "cav"}
        for p in range(0, 101, 10)
    }
    assert cavs[0] == set() and cavs[100] == {v.id for v in sc.vehicles}
    assert all(cavs[a] <= cavs[a + 10] for a in range(0, 100, 10)), "a higher share only adds CAVs"
    shares = [
        sum(v.kind.value == "cav" for v in s.with_traffic("cav-30").vehicles) / len(s.vehicles)
        for s in scenarios.paper_set()
    ]
    assert abs(np.mean(shares) - 0.3) < 0.02
    with pytest.raises(CimkitError, match="unknown traffic mode 'cav-101'"):
        sc.with_traffic("cav-101")


def test_a_continuous_run_measures_delay_throughput_and_unserved_vehicles():
    config = evaluation.EvalConfig(
        traffic=("full",), planners=("none",), demand=Demand(duration=150.0, warmup=30.0, drain=5.0)
    )
    worker = evaluation._Worker(config)
    light, heavy = (worker.run(("full", "none", f"demand-{v}-0")) for v in (300, 3000))
    for row in (light, heavy):
        assert row["status"] == "ok" and row["collisions"] == 0
        assert len(row["flow_delay"]) == len(row["flow_served"]) > 0
    assert all(light["flow_served"]) and 200 < light["throughput"] < 400
    assert np.mean(light["flow_delay"]) < 5.0, "at 300 veh/h a vehicle is hardly held up"
    assert not all(heavy["flow_served"]), "at 3,000 veh/h the queue outlasts the run"
    assert np.mean(heavy["flow_delay"]) > 5 * np.mean(light["flow_delay"])
    assert light["standstill"] is None and heavy["standstill"] is None, "the queue still crawls"


def test_a_circle_of_waits_under_steady_demand_is_broken_by_one_of_its_drivers():
    """Mixed NC traffic at 1,200 veh/h, seed 1, stood in a circle of four from t = 234 s
    (docs/studies.md): a W->N car inside its crossing zones yielded at its merge to an E->N car
    queued behind a left turner, which waited for an N->E car, which waited for the W->N car.
    The yielding driver with the smallest id on such a circle now goes (sim/interaction.rs)."""
    row = evaluation._Worker(evaluation.EvalConfig()).run(("mixed", "none", "demand-1200-1"))
    assert row["standstill"] is None and all(row["flow_served"]), row["standstill"]
    assert row["collisions"] == 0


class _HoldAtTheEntry(edge.PlannerBase):
    """Tells every CAV not to enter the junction before t = 10,000 s."""

    name, period, latency = "hold", 0.2, 0.0

    def plan(self, em: edge.EnvironmentModel) -> list[edge.Maneuver]:
        return [
            edge.Maneuver(int(v), int(v), 0, (edge.Waypoint(0.0, 1e4, 1e4 + 1.0),))
            for v, cav in zip(em.id, em.is_cav, strict=True)
            if cav
        ]


def test_a_run_in_which_everything_stopped_is_reported_as_a_standstill(ulm_lehr):
    from cimkit.demand import STANDSTILL, demand_metrics, free_flow_times, run_config

    demand = Demand(duration=60.0, warmup=0.0, drain=60.0)
    sc = demand_scenario(ulm_lehr, demand, "demand-600-0")
    r = simulate(sc, "full", ulm_lehr, _HoldAtTheEntry(), run_config(SimConfig(), demand))
    free = free_flow_times(ulm_lehr, lambda s, traffic: simulate(s, traffic, ulm_lehr))
    row = demand_metrics(r, sc, ulm_lehr, free)
    assert row["standstill"] is not None and r.t_end - row["standstill"] >= STANDSTILL
    assert not any(row["flow_served"]), "no CAV entered"


class _Seen(edge.PlannerBase):
    name, period, latency = "seen", 0.2, 0.0

    def __init__(self) -> None:
        self.models: list[edge.EnvironmentModel] = []

    def plan(self, em: edge.EnvironmentModel) -> list[edge.Maneuver]:
        self.models.append(em)
        return []


def test_the_planner_sees_the_world_late_noisy_and_with_updates_lost(ulm_lehr):
    sc = scenarios.by_id("rand-003")

    def seen(**error: float) -> list[edge.EnvironmentModel]:
        p = _Seen()
        simulate(sc, "full", ulm_lehr, p, SimConfig(**error))
        return p.models

    truth = seen()
    late = seen(perception_latency=0.5)
    assert [round(m.t, 2) for m in truth[:4]] == [0.0, 0.2, 0.4, 0.6]
    assert [round(m.t, 2) for m in late[:6]] == [0.0, 0.0, 0.0, 0.1, 0.3, 0.5], "the world 0.5 s before"
    noisy = seen(perception_noise=1.0)
    err = np.concatenate([np.hypot(n.x - t.x, n.y - t.y) for n, t in zip(noisy, truth, strict=False)])
    assert 0.6 < err.mean() < 1.0, "|N(0, 1 m)| has a mean of 0.8 m"
    lossy = seen(message_loss=0.5)
    stale = [
        (k, int(i))
        for k, (a, b) in enumerate(zip(lossy, truth, strict=False))
        for i, x, y in zip(a.id, a.x, b.x, strict=False)
        if x != y
    ]
    assert stale, "lost updates leave the model with a vehicle's old state"
    assert seen(message_loss=0.5)[10].x.tolist() == lossy[10].x.tolist(), "seeded: the same draws again"
    with pytest.raises(CimkitError, match="0 <= loss < 1"):
        SimConfig(message_loss=1.0)
    with pytest.raises(CimkitError, match="lock-step runs"):
        SimConfig(perception_noise=0.5, realtime=1.0)


def test_lost_maneuvers_leave_cavs_with_the_maneuver_they_had(ulm_lehr):
    sc = scenarios.by_id("enum-010")
    sent = []
    for loss in (0.0, 0.5):
        planner = edge.Recorder(OptPlanner(ulm_lehr))
        r = simulate(sc, "full", ulm_lehr, planner, SimConfig(message_loss=loss))
        received = sum(1 for e in r.events if e[2] == "maneuver_received")
        sent.append((len(planner.sent), received))
    (sent0, got0), (sent5, got5) = sent
    assert got0 == sent0 > 0 and got5 < 0.75 * sent5


def test_the_studies_write_their_tables_and_figures(tmp_path):
    from cimkit.report.traffic_studies import Run, demand_study, penetration_study, perception_study

    run = Run(workers=2, progress=False)
    shape = Demand(duration=90.0, warmup=20.0, drain=30.0)
    md = demand_study(tmp_path / "d", (300.0, 900.0), 2, ("full",), ("none", "opt"), shape, run=run)
    text = md.read_text()
    assert (tmp_path / "d" / "demand.png").exists() and "| full | Opt | 900 |" in text and "capacity" in text
    assert len(load_rows(tmp_path / "d" / "runs")) == 2 * 2 * 3, "HDV, NC and opt at 2 volumes, 2 seeds"
    ids = ("enum-010", "rand-003")
    md = penetration_study(tmp_path / "p", (0, 50, 100), ("none", "rl"), 1, 300.0, ids, shape, run)
    assert "| 100 | RL |" in md.read_text() and (tmp_path / "p" / "penetration.png").exists()
    axes = {"loss": ("message_loss", (0.0, 0.5), "message loss")}
    md = perception_study(tmp_path / "c", axes, ("opt",), ("full",), ids, run)
    text = md.read_text()
    assert "| loss | 0.5 | full | Opt |" in text and "What breaks first" in text
    cfg = json.loads((tmp_path / "c" / "message_loss-0.5" / "config.json").read_text())
    assert cfg["sim"]["message_loss"] == 0.5


def test_ray_runs_continuous_traffic_and_penetration_modes_as_the_local_executor(tmp_path):
    pytest.importorskip("ray")
    config = evaluation.EvalConfig(
        traffic=("cav-30", "full"),
        planners=("none", "opt"),
        scenarios=("enum-010", "demand-600-0"),
        demand=Demand(duration=60.0, warmup=10.0),
    )
    keyed = [
        {
            (r["traffic"], r["planner"], r["scenario"]): {k: v for k, v in r.items() if k != "seconds"}
            for r in rows
        }
        for rows in (
            load_rows(
                evaluation.evaluate(config, tmp_path / "ray", executor="ray", workers=2, progress=False)
            ),
            load_rows(evaluation.evaluate(config, tmp_path / "local", workers=1, progress=False)),
        )
    ]
    assert len(keyed[0]) == 8 and keyed[0] == keyed[1]


def test_the_scheduler_keeps_a_bounded_number_of_batches_in_flight():
    ray = pytest.importorskip("ray")
    ray.init(ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)

    @ray.remote(num_cpus=0)
    class Echo:
        def __init__(self) -> None:
            self.calls = 0

        def run(self, batch: list[int]) -> list[int]:
            self.calls += 1
            return batch

    taken = []

    def tasks():
        for k in range(1000):
            taken.append(k)
            yield k

    actors = [Echo.remote() for _ in range(2)]
    stream = evaluation.ray_scheduler(tasks(), actors, batch=10, in_flight=2)
    first = next(stream)
    assert first in range(40) and len(taken) <= 2 * 2 * 10 + 10, "only the batches in flight are read"
    rest = list(stream)
    assert sorted([first, *rest]) == list(range(1000))
