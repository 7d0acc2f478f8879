"""The optimization-based planner in the loop: the pilot-site maneuver, the paper's scenarios in
fully automated and mixed traffic, and the command line."""

import numpy as np
import pytest
from planner_checks import entry_and_exit, steady_demand_completes

from cimkit import cli, edge, metrics
from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.planners.opt import OptPlanner


def test_pilot_site_lets_nu1_and_nu2_go_before_nu3(ulm_lehr):
    sc = S.by_id("pilot-site")
    nc = entry_and_exit(sim.simulate(sc, "full", ulm_lehr), ulm_lehr)
    planner = OptPlanner(ulm_lehr)
    r = sim.simulate(sc, "full", ulm_lehr, planner=planner)
    opt = entry_and_exit(r, ulm_lehr)
    assert r.outcome == "completed" and r.collisions == []
    nu1, nu2, nu3 = 0, 1, 2
    assert opt[nu1][0] < opt[nu3][0] and opt[nu2][0] < opt[nu3][0], opt
    assert nc[nu3][0] < nc[nu1][0], "without cooperation nu_1 waits for nu_3"
    gain = [nc[v][1] - opt[v][1] for v in (nu1, nu2, nu3)]
    assert gain[0] > 2.0 and gain[1] > 2.0, gain
    # nu_3 gives up its right of way: it loses less than the others gain together.
    assert -gain[2] < gain[0] + gain[1] and -gain[2] < 5.0, gain
    assert any(c["chosen"] for c in planner.cycles)
    assert not [e for e in r.events if e[2] == "maneuver_rejected"]


def test_over_varied_pilot_timings_nu1_and_nu2_mostly_cross_first(ulm_lehr):
    first = 0
    for k in range(8):
        r = sim.simulate(S.pilot_site(k), "full", ulm_lehr, planner=OptPlanner(ulm_lehr))
        t = entry_and_exit(r, ulm_lehr)
        assert r.collisions == []
        first += t[0][0] < t[2][0] and t[1][0] < t[2][0]
    assert first >= 6, first


def test_a_favoured_cav_does_not_wait_for_a_gap_behind_the_car_that_waits_for_it(ulm_lehr):
    """enum-154 (N->E, N->W behind it; W->E twice): W->E is favoured over N->E, which stops for
    it; N->W stands behind N->E. A standing car offers no gap to measure: W->E goes by its safety
    time (measuring the stopped N->W's lead against the 5 s arrival gap deadlocked the three)."""
    r = sim.simulate(S.by_id("enum-154"), "full", ulm_lehr, planner=OptPlanner(ulm_lehr))
    assert r.outcome == "completed" and r.collisions == [], r.outcome


def test_a_maneuver_stays_once_its_favoured_cav_cannot_stop(ulm_lehr):
    """enum-041: E->W (1) is favoured over N->E (0), the minor-road W->N (2) and W->E (3) wait for
    N->E. Dropped while E->W entered the junction, the maneuver left E->W yielding inside it to
    N->E, whose route it does not know, and everyone lost; held, E->W and the minor road gain."""
    sc = S.by_id("enum-041")
    durations = {}
    for name, planner in (("none", None), ("opt", OptPlanner(ulm_lehr))):
        r = sim.simulate(sc, "full", ulm_lehr, planner=planner)
        assert r.outcome == "completed" and r.collisions == []
        durations[name] = {e.vehicle: e.duration for e in metrics.efficiency(r, ulm_lehr)}
    nc, opt = durations["none"], durations["opt"]
    assert opt[1] < nc[1] - 2.0 and opt[2] < nc[2] and opt[3] < nc[3], (nc, opt)


def test_a_favoured_cav_does_not_wait_for_a_car_queued_behind_the_one_that_lets_it_go(ulm_lehr):
    """enum-152 (N->E, N->W 15 m behind it; W->E): W->E is favoured over N->E. It does not know
    N->W's route and would yield to it as a possible N->E, but N->W cannot pass the N->E that
    waits for W->E (one lane): W->E goes at once, and N->E rolls in behind it without a stop (it
    stopped, and all three lost against NC, while W->E waited for N->W)."""
    sc = S.by_id("enum-152")
    runs = {}
    for name, planner in (("none", None), ("opt", OptPlanner(ulm_lehr))):
        r = sim.simulate(sc, "full", ulm_lehr, planner=planner)
        assert r.outcome == "completed" and r.collisions == []
        runs[name] = {e.vehicle: e for e in metrics.efficiency(r, ulm_lehr)}
    nc, opt = runs["none"], runs["opt"]
    assert not opt[0].stopped and opt[2].duration < nc[2].duration - 4.0, (nc, opt)
    assert sum(e.duration for e in opt.values()) < sum(e.duration for e in nc.values())


SAMPLE = [s for k, s in enumerate(S.paper_set()) if k % 7 == 0]


def test_in_automated_traffic_it_changes_the_order_and_helps_the_minor_road(ulm_lehr):
    deviating, minor_delta, stops = 0, [], {"none": 0, "opt": 0}
    for sc in SAMPLE:
        runs = {}
        for name, planner in (("none", None), ("opt", OptPlanner(ulm_lehr))):
            r = sim.simulate(sc, "full", ulm_lehr, planner=planner)
            assert r.outcome == "completed" and r.collisions == [], (sc.id, name)
            runs[name] = {e.vehicle: e for e in metrics.efficiency(r, ulm_lehr)}
            stops[name] += sum(e.stopped for e in runs[name].values() if e.road == "minor")
        order = {k: metrics.crossing_order(list(v.values())) for k, v in runs.items()}
        if order["opt"] != order["none"]:
            # As the paper's figure 5 (b): durations over the scenarios where the order changed.
            deviating += 1
            minor_delta += [
                e.duration - runs["none"][v].duration for v, e in runs["opt"].items() if e.road == "minor"
            ]
    assert deviating >= 0.3 * len(SAMPLE), deviating
    assert np.median(minor_delta) < 0 and stops["opt"] < stops["none"], (np.median(minor_delta), stops)


def test_in_mixed_traffic_no_cav_is_given_priority_over_an_hdv(ulm_lehr):
    for sc in SAMPLE:
        mixed = sc.with_traffic("mixed")
        hdvs = {v.id for v in mixed.vehicles if v.kind is S.VehicleKind.HDV}
        planner = edge.Recorder(OptPlanner(ulm_lehr))
        r = sim.simulate(sc, "mixed", ulm_lehr, planner=planner)
        assert r.outcome == "completed" and r.collisions == [], sc.id
        assert not [e for e in r.events if e[2] == "maneuver_rejected"], sc.id
        for m in planner.sent:
            assert m.vehicle not in hdvs and all(w.following not in hdvs for w in m.waypoints), (sc.id, m)


def test_simulate_with_the_opt_planner_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["simulate", "--scenario", "pilot-site", "--planner", "opt", "-o", str(out)]) == 0
    assert "planner opt: completed" in capsys.readouterr().out
    r = sim.SimResult.load(out)
    assert r.planner == "opt" and r.collisions == []


def test_the_planner_refuses_a_broken_environment_model(ulm_lehr):
    world = sim._core.World(
        ulm_lehr._inner, sim.spawn_arrays(S.by_id("pilot-site"), ulm_lehr), 0, 60.0, 0.015, False
    )
    em = edge.EnvironmentModel.from_snapshot(world.snapshot())
    em.speed[1] = np.nan
    with pytest.raises(sim.CimkitError, match="vehicle 1: speed = NaN is not finite"):
        OptPlanner(ulm_lehr).plan(em)


def test_the_safety_margin_delays_the_entry_window_and_bad_margins_are_refused(ulm_lehr):
    """The planner's margin (time kept between a prioritized CAV leaving a zone and the CAV it
    goes before entering it): 0 s is the paper's planner; with 1 s, the yielding CAV's entry
    waypoint opens 1 s later after the same predicted leave. (Over the 480 scenarios that no
    longer lowers the share of PETs under 1 s: a CAV that arrives on its window finds a late
    favoured one still in the zone and waits for it to leave, the margin's second gone;
    docs/planners.md, the margin sweep.)"""
    from cimkit import CimkitError
    from cimkit.planners import PlannerOptions, make_planner

    world = sim._core.World(
        ulm_lehr._inner, sim.spawn_arrays(S.by_id("pilot-site"), ulm_lehr), 0, 60.0, 0.015, False
    )
    em = edge.EnvironmentModel.from_snapshot(world.snapshot())
    entry = {}
    for margin in (0.0, 1.0):
        sent = make_planner("opt", ulm_lehr, PlannerOptions(margin=margin)).plan(em)
        entry[margin] = {(m.vehicle, w.preceding): w.t_min for m in sent for w in m.waypoints if w.preceding}
    assert entry[0.0] and entry[0.0].keys() == entry[1.0].keys(), entry
    for key, t_min in entry[0.0].items():
        assert entry[1.0][key] - t_min == pytest.approx(1.0, abs=1e-6), (key, entry)
    for bad in (-0.5, float("nan"), 11.0):
        with pytest.raises(CimkitError, match=r"safety margin .* is not within \[0, 10\] s"):
            make_planner("opt", ulm_lehr, PlannerOptions(margin=bad))
    with pytest.raises(CimkitError, match="a safety margin applies to the opt planner, not to rl"):
        make_planner("rl", ulm_lehr, PlannerOptions(margin=1.0))


def test_a_reversal_comes_with_the_assignments_the_queue_behind_needs(ulm_lehr):
    """enum-106: changing the order pays only with the CAV queued behind the one that yields
    reordered too. One assignment per change (the search before 2026-12-18) keeps NC's order;
    with the closures the planner deviates, without a collision, and says when the limit of 100
    left candidates out."""
    scenario = S.by_id("enum-106")
    nc = metrics.crossing_order(metrics.efficiency(sim.simulate(scenario, "full", ulm_lehr), ulm_lehr))
    orders = {}
    for closure in (False, True):
        planner = OptPlanner(ulm_lehr, closure=closure)
        r = sim.simulate(scenario, "full", ulm_lehr, planner=planner)
        assert r.collisions == []
        orders[closure] = metrics.crossing_order(metrics.efficiency(r, ulm_lehr))
        assert all(c["candidates"] <= 100 and isinstance(c["capped"], bool) for c in planner.cycles)
    assert orders[False] == nc and orders[True] != nc, (nc, orders)
    # A limit below what a cycle builds is reported, cycle by cycle and in the planner's stats.
    few = OptPlanner(ulm_lehr, max_candidates=3)
    sim.simulate(scenario, "full", ulm_lehr, planner=few)
    assert few.stats()["capped"] > 0 and all(c["candidates"] <= 3 for c in few.cycles)
    assert OptPlanner(ulm_lehr).stats() == {"cycles": 0, "cooperative": 0, "capped": 0}


def test_an_order_neither_cav_realises_in_the_horizon_is_not_kept(ulm_lehr):
    # demand-1500-3 (fully automated) stood still from t = 315 s: an N->W CAV inside its zone
    # was told to let an E->W CAV go first that was queued behind E->W CAVs waiting for the N->W
    # one. The prediction saw neither through in its 15 s and counted that as the order kept, so
    # the window slid 15 s on every cycle (rollout.rs, `Prediction::is_valid`).
    steady_demand_completes(ulm_lehr, "demand-1500-3", OptPlanner(ulm_lehr))


def test_the_change_the_prediction_turns_down_can_be_taken_to_judge_it(ulm_lehr):
    """enum-000 (E->N and W->N merging): reversing their order gains less than its 1 s cost in
    the prediction, so opt keeps NC's order; `always_change` (the experiment of
    studies/opt_ceiling.py) takes the change anyway, and the simulator shows what it costs."""
    scenario = S.by_id("enum-000")
    runs = {
        name: sim.simulate(scenario, "full", ulm_lehr, planner=planner)
        for name, planner in (
            ("none", None),
            ("opt", OptPlanner(ulm_lehr)),
            ("always", OptPlanner(ulm_lehr, always_change=True)),
        )
    }
    orders = {k: metrics.crossing_order(metrics.efficiency(r, ulm_lehr)) for k, r in runs.items()}
    assert all(r.collisions == [] for r in runs.values())
    assert orders["opt"] == orders["none"] != orders["always"], orders
