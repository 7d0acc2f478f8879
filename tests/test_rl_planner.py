"""TD3 training from the command line (a short run, then resumed) and the RL planner in the loop
with the policy it wrote. The policy of a short run is not a good driver: these tests check the
pipeline, not the policy's quality (docs/rl.md)."""

import json

import pytest

from cimkit import cli
from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.planners.rl import RlPlanner

pytest.importorskip("torch_geometric")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("rl")
    assert cli.main(["train", "rl", "--quick", "-o", str(out)]) == 0
    return out


def test_train_rl_writes_a_policy_checkpoints_and_a_learning_curve_and_resumes(trained, capsys):
    for f in ("policy.pt", "checkpoint.pt", "curve.json", "learning-curve.png"):
        assert (trained / f).stat().st_size > 0, f
    curve = json.loads((trained / "curve.json").read_text())
    assert curve[-1]["step"] == 120 and {"speed_per_cav_s", "collision_per_cav_s"} <= set(curve[-1])
    assert cli.main(["train", "rl", "--quick", "--resume", "--steps", "160", "-o", str(trained)]) == 0
    assert "resumed at step 120" in capsys.readouterr().out
    assert json.loads((trained / "curve.json").read_text())[-1]["step"] == 160


def test_the_rl_planner_plans_in_the_loop_and_never_over_an_hdv(trained, ulm_lehr):
    for sc, traffic in ((S.by_id("pilot-site"), "full"), (S.by_id("rand-045"), "mixed")):
        planner = RlPlanner(ulm_lehr, policy=trained / "policy.pt")
        sent = []
        real_plan = planner.plan

        def plan(em, real_plan=real_plan, sent=sent):
            out = real_plan(em)
            sent.extend(out)
            return out

        planner.plan = plan  # type: ignore[method-assign]
        r = sim.simulate(sc, traffic, ulm_lehr, planner=planner)
        assert r.outcome == "completed"
        assert not [e for e in r.events if e[2] == "maneuver_rejected"]
        hdvs = {v.id for v in sc.with_traffic(traffic).vehicles if v.kind is S.VehicleKind.HDV}
        assert all(m.vehicle not in hdvs and all(w.following not in hdvs for w in m.waypoints) for m in sent)
        assert planner.runs and all(run["seconds"] < planner.period for run in planner.runs)


def test_without_a_trained_policy_the_rl_planner_says_how_to_get_one(tmp_path, ulm_lehr):
    with pytest.raises(sim.CimkitError, match="cimkit train rl"):
        RlPlanner(ulm_lehr, policy=tmp_path / "missing.pt")


def test_the_command_line_takes_the_policy_from_the_environment(trained, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CIMKIT_RL_POLICY", str(trained / "policy.pt"))
    out = tmp_path / "run"
    assert cli.main(["simulate", "--scenario", "pilot-site", "--planner", "rl", "-o", str(out)]) == 0
    assert "planner rl: completed" in capsys.readouterr().out
