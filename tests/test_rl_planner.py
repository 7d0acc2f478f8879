"""TD3 training from the command line (a short run, then resumed), the RL planner in the loop with
the policy it wrote, and the shipped policy on the issue's checks: the pilot-site maneuver over
varied timings, and a sample of the paper's scenarios in fully automated and mixed traffic
against NC (the whole 480 are in docs/rl.md)."""

import json
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from planner_checks import entry_and_exit, steady_demand_completes

from cimkit import _core, cli, edge, metrics
from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.planners.rl import RlPlanner

SAMPLE = [s for k, s in enumerate(S.paper_set()) if k % 24 == 0]


def nu1_and_nu2_first(r: sim.SimResult, ulm_lehr) -> bool:
    t = entry_and_exit(r, ulm_lehr)
    return t[0][0] < t[2][0] and t[1][0] < t[2][0]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    pytest.importorskip("torch_geometric")
    out = tmp_path_factory.mktemp("rl")
    # The teacher's warm start: a policy that drives after a minute's run.
    assert cli.main(["train", "rl", "--quick", "--teacher", "-o", str(out)]) == 0
    return out


def test_train_rl_writes_a_policy_checkpoints_and_a_learning_curve_and_resumes(trained, capsys):
    for f in (
        "policy.safetensors",
        "policy.pt",
        "checkpoint.pt",
        "curve.json",
        "learning-curve.png",
        "held-out.png",
    ):
        assert (trained / f).stat().st_size > 0, f
    # The actor on held-out worlds where training starts, every 60 steps and at the end, the
    # teacher beside it on the same worlds.
    held_out = (trained / "held-out.csv").read_text().splitlines()
    assert held_out[0].startswith("step,policy_reward_per_cav_s,policy_collisions_per_1000_cav_s,teacher_")
    assert "nc_reward_per_cav_s" in held_out[0], "the non-cooperative CAVs beside the teacher"
    assert [row.split(",")[0] for row in held_out[1:]] == ["0", "60", "120"]
    assert len({row.split(",")[3] for row in held_out[1:]}) == 1, "one teacher figure: the same worlds"
    curve = json.loads((trained / "curve.json").read_text())
    assert curve[-1]["step"] == 120 and {"speed_per_cav_s", "collision_per_cav_s"} <= set(curve[-1])
    assert "grad_q" not in curve[-1], "the gradients are logged only when asked"
    resumed = ["train", "rl", "--quick", "--teacher", "--resume", "--steps", "160", "--log-gradients"]
    resumed += ["-o", str(trained)]
    assert cli.main(resumed) == 0
    assert "resumed at step 120" in capsys.readouterr().out
    last = json.loads((trained / "curve.json").read_text())[-1]
    assert last["step"] == 160
    # Both terms pull on the actor while the teacher's weight lasts (it stays in --quick), and
    # every update moves it.
    assert last["grad_q"] > 0 and last["grad_teacher"] > 0 and last["actor_step"] > 0
    steps = [row.split(",")[0] for row in (trained / "held-out.csv").read_text().splitlines()[1:]]
    assert steps == ["0", "60", "120", "160"], "the resumed run goes on with the held-out curve"


def test_training_by_default_starts_from_a_random_actor_with_no_teacher_term(tmp_path, capsys):
    pytest.importorskip("torch_geometric")
    run = ["train", "rl", "--quick", "--log-gradients", "-o", str(tmp_path)]
    assert cli.main(run) == 0
    out = capsys.readouterr().out
    assert "demonstrations" not in out, "no teacher's demonstrations in the replay"
    curve = json.loads((tmp_path / "curve.json").read_text())
    assert curve[-1]["actor_step"] > 0, "the actor learns"
    assert not any(row.get("grad_teacher") for row in curve), "the teacher is in no loss"
    # The teacher is still drawn beside the policy on the held-out worlds.
    assert "teacher_reward_per_cav_s" in (tmp_path / "held-out.csv").read_text().splitlines()[0]
    from cimkit.rl.training import TD3Config

    free = TD3Config().without_teacher()
    assert free.straight_through and free.shield_pull > 0, "its actor learns below the shield's cap"
    assert free.speed_governor == 0.5 and TD3Config().speed_governor is None
    governed = _core.RlPolicy.from_file(tmp_path / "policy.safetensors")
    assert governed.speed_governor == 0.5, "the policy file carries the actor's governor to the core"
    both = ["train", "rl", "--quick", "--no-teacher", "--teacher-until", "0.5", "-o", str(tmp_path / "x")]
    assert cli.main(both) != 0
    assert "--no-teacher has no teacher term" in capsys.readouterr().err


def test_the_teacher_is_asked_for_by_its_flag_or_one_of_its_weights():
    from cimkit.rl.training import TD3Config

    def config(*flags: str) -> TD3Config:
        return cli.rl_training_config(cli.build_parser().parse_args(["train", "rl", *flags]))

    assert config() == config("--no-teacher") == TD3Config().without_teacher(), "the shipped policy's"
    assert config("--teacher") == TD3Config()
    assert config("--teacher-weight", "0") == replace(TD3Config(), bc_weight=0.0), "a cloned start"
    assert config("--quick", "--teacher-until", "0.5") == replace(TD3Config.quick(), bc_until=0.5)
    assert config("--quick", "--seed", "3") == replace(TD3Config.quick().without_teacher(), seed=3)


def test_each_cav_is_credited_with_its_own_reward_and_its_vertex_in_the_next_graph():
    from cimkit.rl.training import credit

    o = {"ids": np.array([7, 3, 5]), "is_cav": np.array([True, False, True])}
    # Vehicle 7 left during the step (rewarded, not in the next graph); 9 arrived.
    o2 = {"ids": np.array([5, 3, 9]), "reward_ids": np.array([7, 3, 5])}
    terms = {"speed": np.array([0.1, 0.08, 0.05]), "collision": np.array([0.0, 0.0, -10.0])}
    r, after, tail = credit(terms, o, o2, ended=False, gamma=0.98)
    assert np.allclose(r, [0.1, 0.0, -9.95]), "its own terms, not the CAVs' mean; nothing to an HDV"
    assert after.tolist() == [-1, 1, 0]
    # The road goes on: the CAV that left drives on at its speed; the one that collided is done.
    assert np.allclose(tail, [0.1 / 0.02, 0.0, 0.0])
    r, after, tail = credit(terms, o, o2, ended=True, gamma=0.98)
    assert after.tolist() == [-1, -1, -1], "no bootstrap into a new episode"
    assert np.allclose(tail, [5.0, 0.0, 0.0]), "the time limit ends the episode, not the CAV's road"


def test_the_critics_warm_start_is_each_cavs_discounted_return_with_the_road_going_on():
    from cimkit.rl.training import Transition, discounted_returns

    def tr(reward, next_vertex, tail):
        z = np.zeros(len(reward), np.float32)
        return Transition(
            {}, z, np.array(reward, np.float32), {}, np.array(next_vertex), np.array(tail, np.float32), z
        )

    # Vehicle a (vertex 0, then 1) stays for two steps and leaves in the third; b leaves at once.
    run = [
        (0, tr([0.1, 0.2], [1, -1], [0.0, 4.0])),
        (1, tr([0.3, 0.1], [-1, 0], [9.0, 5.0])),
        (2, tr([0.5], [-1], [2.0])),
    ]
    g = discounted_returns(run, gamma=0.5)
    assert np.allclose(g[2], [0.5 + 0.5 * 2.0])
    assert np.allclose(g[1], [0.3 + 0.5 * 9.0, 0.1 + 0.5 * g[2][0]])
    assert np.allclose(g[0], [0.1 + 0.5 * g[1][1], 0.2 + 0.5 * 4.0])
    # A skipped step breaks the chain: the tail stands in for what follows.
    assert np.allclose(discounted_returns([run[0], (5, run[2][1])], 0.5)[0], [0.1, 0.2 + 0.5 * 4.0])


def test_the_teachers_weight_stays_or_falls_to_zero_by_the_given_fraction_of_the_training():
    from cimkit.rl.training import TD3Config, teacher_free_from, teacher_weight

    cfg = TD3Config(steps=1000, bc_weight=2.0, bc_until=0.4)
    assert [teacher_weight(cfg, k) for k in (0, 200, 400, 999)] == [2.0, 1.0, 0.0, 0.0]
    assert teacher_free_from(cfg) == 400.0
    assert teacher_weight(TD3Config(bc_weight=0.0), 0) == 0.0, "plain TD3 from the cloned start"
    assert teacher_free_from(TD3Config(bc_weight=0.0, bc_until=0.5)) == 0.0
    assert teacher_weight(TD3Config(bc_weight=2.5), 11_999) == 2.5, "TD3+BC throughout by default"
    assert teacher_free_from(TD3Config()) is None


def test_training_on_a_gpu_where_pytorch_sees_one_and_a_clear_refusal_where_not(tmp_path, ulm_lehr, capsys):
    torch = pytest.importorskip("torch")
    pytest.importorskip("torch_geometric")
    if not torch.cuda.is_available():
        assert cli.main(["train", "rl", "--quick", "--device", "cuda", "-o", str(tmp_path)]) != 0
        assert "--device cuda: PyTorch sees no GPU" in capsys.readouterr().err
        pytest.skip("no GPU here: the refusal is checked, training on one is not")
    assert cli.main(["train", "rl", "--quick", "--teacher", "--device", "cuda", "-o", str(tmp_path)]) == 0
    # Written from the GPU, read by the core on the CPU.
    rl = RlPlanner(ulm_lehr, policy=tmp_path / "policy.safetensors")
    assert sim.simulate(S.by_id("pilot-site"), "full", ulm_lehr, planner=rl).outcome == "completed"


def test_the_rl_planner_plans_in_the_loop_and_never_over_an_hdv(trained, ulm_lehr):
    for sc, traffic in ((S.by_id("pilot-site"), "full"), (S.by_id("rand-045"), "mixed")):
        rl = RlPlanner(ulm_lehr, policy=trained / "policy.safetensors")
        planner = edge.Recorder(rl)
        r = sim.simulate(sc, traffic, ulm_lehr, planner=planner)
        assert r.outcome == "completed"
        assert not [e for e in r.events if e[2] == "maneuver_rejected"]
        hdvs = {v.id for v in sc.with_traffic(traffic).vehicles if v.kind is S.VehicleKind.HDV}
        sent = planner.sent
        assert all(m.vehicle not in hdvs and all(w.following not in hdvs for w in m.waypoints) for m in sent)
        assert rl.runs and all(run["seconds"] < rl.period for run in rl.runs)


def test_without_a_trained_policy_the_rl_planner_says_how_to_get_one(tmp_path, ulm_lehr):
    with pytest.raises(sim.CimkitError, match="cimkit train rl"):
        RlPlanner(ulm_lehr, policy=tmp_path / "missing.pt")


def test_the_command_line_takes_the_policy_from_its_flag_or_the_environment(
    trained, tmp_path, monkeypatch, capsys
):
    policy = str(trained / "policy.safetensors")
    run = ["simulate", "--scenario", "pilot-site", "--planner", "rl", "-o", str(tmp_path / "run")]
    assert cli.main([*run, "--rl-policy", policy]) == 0
    assert "planner rl: completed" in capsys.readouterr().out
    assert cli.main([*run, "--rl-policy", str(tmp_path / "missing.safetensors")]) == 2
    assert "missing.safetensors" in capsys.readouterr().err
    monkeypatch.setenv("CIMKIT_RL_POLICY", policy)
    assert cli.main(run) == 0
    assert "planner rl: completed" in capsys.readouterr().out


def test_a_short_training_run_already_gives_a_policy_that_lets_nu1_and_nu2_go_first(trained, ulm_lehr):
    first = 0
    for k in range(4):
        r = sim.simulate(
            S.pilot_site(k),
            "full",
            ulm_lehr,
            planner=RlPlanner(ulm_lehr, policy=trained / "policy.safetensors"),
        )
        assert r.outcome == "completed" and r.collisions == []
        first += nu1_and_nu2_first(r, ulm_lehr)
    assert first >= 3, first


def test_the_shipped_policy_lets_nu1_and_nu2_cross_first_over_varied_timings(ulm_lehr):
    first = 0
    for k in range(8):
        r = sim.simulate(S.pilot_site(k), "full", ulm_lehr, planner=RlPlanner(ulm_lehr))
        assert r.outcome == "completed" and r.collisions == []
        first += nu1_and_nu2_first(r, ulm_lehr)
    assert first >= 5, first


def test_a_reversed_order_is_encoded_before_those_the_right_of_way_gives_anyway(ulm_lehr):
    # Steady demand at 900 veh/h ended in a circle of waits with the E->W CAV's two follower
    # slots spent on pairs the right of way orders the same way (docs/studies.md): the reversed
    # pair fell back to the rule. With the reversed orders first, the run completes.
    steady_demand_completes(ulm_lehr, "demand-900-0", RlPlanner(ulm_lehr))


def test_a_cav_with_more_reversed_orders_than_slots_gets_the_soonest(ulm_lehr):
    # demand-1200-4 stood in a circle: the first N->E CAV's two preceding slots held W->N and
    # W->E CAVs further out, so its order after the E->W CAV inside the junction (the one the
    # rollout realised soonest) fell back to the rule: the E->W CAV yielded to it, it waited for
    # the W->N one, and that one for the E->W queue.
    steady_demand_completes(ulm_lehr, "demand-1200-4", RlPlanner(ulm_lehr))


def test_a_cav_let_go_first_does_not_yield_to_one_stuck_behind_a_sibling_that_waits_for_it(ulm_lehr):
    # demand-1200-3 stood in a circle: an N->E CAV inside the junction let an E->W one go first;
    # an N->W CAV behind it (still stuck behind it where their paths part) was taken by the E->W
    # one as a possible N->W it must yield to. It cannot come before the N->E one moves.
    steady_demand_completes(ulm_lehr, "demand-1200-3", RlPlanner(ulm_lehr))


def test_each_planning_run_says_how_often_the_shield_overrode_the_policy_and_why(ulm_lehr):
    from cimkit.planners.rl import OVERRIDE_REASONS

    planner = RlPlanner(ulm_lehr)
    r = sim.simulate(S.by_id("rand-045"), "full", ulm_lehr, planner=planner)
    assert r.outcome == "completed" and planner.runs
    for run in planner.runs:
        o = run["overrides"]
        assert set(o) == {*OVERRIDE_REASONS, "actions", "cut"}
        assert sum(o[k] for k in OVERRIDE_REASONS) <= o["actions"] and o["cut"] >= 0.0
    stats = planner.stats()
    assert stats["actions"] == sum(run["overrides"]["actions"] for run in planner.runs) > 0
    assert set(stats["overridden"]) == set(OVERRIDE_REASONS)
    assert 0.0 <= sum(stats["overridden"].values()) <= 1.0


@dataclass
class Comparison:
    """rl against NC over SAMPLE."""

    deviating: int = 0
    minor_delta: list[float] = field(default_factory=list)
    """Minor-road durations, rl - NC [s], every scenario."""
    stops: dict[str, int] = field(default_factory=lambda: {"none": 0, "rl": 0})
    collisions: dict[str, int] = field(default_factory=lambda: {"none": 0, "rl": 0})
    over_hdv: list[edge.Maneuver] = field(default_factory=list)
    """Maneuvers that gave a CAV priority over an HDV (or moved one)."""


def compare_with_nc(traffic: str, ulm_lehr) -> Comparison:
    c = Comparison()
    for sc in SAMPLE:
        hdvs = {v.id for v in sc.with_traffic(traffic).vehicles if v.kind is S.VehicleKind.HDV}
        runs = {}
        for name, planner in (("none", None), ("rl", edge.Recorder(RlPlanner(ulm_lehr)))):
            r = sim.simulate(sc, traffic, ulm_lehr, planner=planner)
            assert r.outcome == "completed", (sc.id, name)
            c.collisions[name] += len(r.collisions)
            runs[name] = {e.vehicle: e for e in metrics.efficiency(r, ulm_lehr)}
            c.stops[name] += sum(e.stopped for e in runs[name].values() if e.road == "minor")
            if planner is not None:
                c.over_hdv += [
                    m
                    for m in planner.sent
                    if m.vehicle in hdvs or any(w.following in hdvs for w in m.waypoints)
                ]
        order = {k: metrics.crossing_order(list(v.values())) for k, v in runs.items()}
        c.deviating += order["rl"] != order["none"]
        c.minor_delta += [
            e.duration - runs["none"][v].duration for v, e in runs["rl"].items() if e.road == "minor"
        ]
    return c


def test_in_automated_traffic_the_shipped_policy_reorders_and_helps_the_minor_road(ulm_lehr):
    c = compare_with_nc("full", ulm_lehr)
    assert c.deviating >= 0.25 * len(SAMPLE), c.deviating
    assert np.mean(c.minor_delta) < 0 and c.stops["rl"] <= c.stops["none"], c
    assert c.collisions["rl"] <= c.collisions["none"], c


def test_in_mixed_traffic_the_shipped_policy_helps_the_minor_road_and_never_plans_over_an_hdv(ulm_lehr):
    c = compare_with_nc("mixed", ulm_lehr)
    assert c.over_hdv == [], c.over_hdv
    # No longer on average, to within one simulation step: this sample reorders 3 of its 20
    # mixed scenarios; over its 42 minor-road vehicles the gains (-5.8 to -0.05 s) and losses
    # (up to +4.8 s) sum to +0.07 s, a mean of +0.002 s (2026-12-25); over all 480 the
    # minor-road CAVs gain a mean 0.5 s (docs/rl.md).
    assert np.mean(c.minor_delta) <= sim.DT, c
    assert c.collisions["rl"] <= c.collisions["none"], c
