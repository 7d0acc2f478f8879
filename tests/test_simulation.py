"""The simulator on the paper's scenarios, as the paper describes the traffic (section IV)."""

from dataclasses import replace

import numpy as np
import pytest

import cimkit
from cimkit import edge, scenario_file
from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.metrics import STOP_SPEED


@pytest.fixture(scope="module")
def paper():
    return S.paper_set()


@pytest.fixture(scope="module")
def runs(paper, ulm_lehr):
    return {t: [sim.simulate(s, t, ulm_lehr) for s in paper] for t in ("hdv", "full", "mixed")}


def segment(r, v, m):
    """Rows of vehicle v inside the evaluation segment (60 m before the entry to 15 m after the exit)."""
    d = r.of(v)
    k = (d["s"] >= -60.0) & (d["s"] <= m.route(r.route_of(v)).exit_s + 15.0)
    return {key: a[k] for key, a in d.items()}


@pytest.mark.parametrize("traffic", ["hdv", "full", "mixed"])
def test_all_480_scenarios_finish_without_collision_and_every_vehicle_leaves(runs, paper, traffic):
    for s, r in zip(paper, runs[traffic], strict=True):
        assert r.collisions == [], (s.id, r.collisions)
        assert r.outcome == "completed", s.id
        left = {v for _, v, kind, _, _ in r.events if kind == "left"}
        assert left == {v.id for v in s.vehicles}, s.id


def test_runs_are_bit_identical(paper, ulm_lehr):
    for s in paper[::37]:
        a, b = sim.simulate(s, "mixed", ulm_lehr), sim.simulate(s, "mixed", ulm_lehr)
        for k in a.record:
            assert np.array_equal(a.record[k], b.record[k]), (s.id, k)


def entry_times(r, m):
    return {v: r.reached(v, 0.0) for v in r.vehicles}


def test_reached_is_the_first_step_at_or_past_an_arc_length(ulm_lehr):
    r = sim.simulate(S.by_id("pilot-site"), "full", ulm_lehr)
    d = r.of(0)
    k = int(np.argmax(d["s"] >= 0.0))
    assert d["s"][k - 1] < 0.0 <= d["s"][k] and r.reached(0, 0.0) == d["t"][k]
    assert r.reached(0, d["s"][0]) == d["t"][0] and r.reached(0, 1e6) == float("inf")


def test_in_nc_traffic_the_minor_road_yields_to_the_main_road(ulm_lehr):
    sc = S.Scenario(
        "x", (S.VehicleSpawn(0, "W_to_N", 0, -65.0, 8.0), S.VehicleSpawn(1, "N_to_E", 0, -65.0, 8.0))
    )
    r = sim.simulate(sc, "full", ulm_lehr)
    t = entry_times(r, ulm_lehr)
    assert t[1] < t[0], "the main-road vehicle enters first"
    # ...and the minor-road vehicle enters only once the main-road one has left their conflict zone.
    zone = next(c for c in ulm_lehr.conflicts if set(c.routes) == {"W_to_N", "N_to_E"})
    z_major = zone.zone_on("N_to_E")
    z_minor = zone.zone_on("W_to_N")
    minor, major = r.of(0), r.of(1)
    t_minor_in = minor["t"][np.argmax(minor["s"] >= z_minor[0])]
    t_major_out = major["t"][np.argmax(major["s"] >= z_major[1])]
    assert t_minor_in > t_major_out


@pytest.mark.parametrize(
    ("major_start", "arrival_gap", "minor_first"),
    [
        (-65.0, 5.0, False),  # the main-road car would arrive 2 s after it: no gap (the paper's "no gaps")
        (-65.0, 0.0, True),  # ...which the 1 s safety time alone would take
        (-125.0, 5.0, True),  # 60 m further out it arrives more than 5 s later: a gap
    ],
)
def test_a_nc_cav_takes_a_gap_only_if_the_prioritized_car_arrives_5_s_after_it(
    ulm_lehr, major_start, arrival_gap, minor_first
):
    """uulm-mrm/tpl's rule: a CAV that must yield goes first only with a lead of 5 s at the zone."""
    sc = S.Scenario(
        "x", (S.VehicleSpawn(0, "W_to_E", 0, -65.0, 8.0), S.VehicleSpawn(1, "N_to_E", 0, major_start, 8.0))
    )
    r = sim.simulate(sc, "full", ulm_lehr, config=sim.SimConfig(arrival_gap=arrival_gap))
    assert r.collisions == [] and r.outcome == "completed"
    t = entry_times(r, ulm_lehr)
    assert (t[0] < t[1]) == minor_first, t


def test_bad_cav_times_are_refused_naming_them(ulm_lehr):
    spawn = sim.spawn_arrays(S.by_id("pilot-site"), ulm_lehr)
    for name in ("follow_time", "arrival_gap"):
        for bad in (-1.0, float("nan"), float("inf")):
            with pytest.raises(cimkit.CimkitError, match=name):
                sim.SimConfig(**{name: bad})
            with pytest.raises(cimkit.CimkitError, match=name):
                cimkit._core.World(ulm_lehr._inner, spawn, **{name: bad})


def test_in_nc_traffic_the_left_turn_from_the_east_yields_to_the_north_arm(ulm_lehr):
    sc = S.Scenario(
        "x", (S.VehicleSpawn(0, "E_to_W", 0, -65.0, 8.0), S.VehicleSpawn(1, "N_to_W", 0, -65.0, 8.0))
    )
    t = entry_times(sim.simulate(sc, "full", ulm_lehr), ulm_lehr)
    assert t[1] < t[0]


def test_the_pilot_site_pair_turns_past_each_other_without_yielding(ulm_lehr):
    sc = S.Scenario(
        "x", (S.VehicleSpawn(0, "E_to_W", 0, -65.0, 8.0), S.VehicleSpawn(1, "W_to_E", 0, -65.0, 8.0))
    )
    r = sim.simulate(sc, "full", ulm_lehr)
    for v in (0, 1):
        assert segment(r, v, ulm_lehr)["speed"].min() > 2.0, "no conflict between E->W and W->E"


def stats(rs, m):
    durations, stops = [], []
    for r in rs:
        for v in r.vehicles:
            d = segment(r, v, m)
            durations.append(d["t"][-1] - d["t"][0])
            stops.append(bool((d["speed"] < STOP_SPEED).any()))
    return float(np.mean(durations)), float(np.mean(stops))


def test_pure_hdv_traffic_stops_more_and_takes_longer_than_nc_traffic(runs, ulm_lehr):
    hdv, nc = stats(runs["hdv"], ulm_lehr), stats(runs["full"], ulm_lehr)
    assert hdv[0] > nc[0] + 0.5, f"mean duration HDV {hdv[0]:.2f} s vs NC {nc[0]:.2f} s"
    assert hdv[1] > nc[1] + 0.05, f"share stopped HDV {hdv[1]:.2f} vs NC {nc[1]:.2f}"


def test_an_hdv_on_the_minor_road_crawls_until_2_m_before_the_intersection(ulm_lehr):
    alone = S.Scenario("x", (S.VehicleSpawn(0, "W_to_E", 0, -65.0, 8.0),))
    hdv = sim.simulate(alone, "hdv", ulm_lehr).of(0)
    cav = sim.simulate(alone, "full", ulm_lehr).of(0)
    front = hdv["s"] + 4.8 / 2
    crawl = hdv["speed"][(front > -4.0) & (front < -2.0)]
    assert crawl.max() < 3.5, "slow in the last metres before it can see"
    assert hdv["speed"][(front > 5.0) & (front < 20.0)].max() > crawl.max() + 1.0, "then it speeds up"
    cav_front = cav["s"] + 5.1 / 2
    assert cav["speed"][(cav_front > -4.0) & (cav_front < -2.0)].min() > crawl.max(), (
        "a CAV sees the junction"
    )


def test_results_round_trip_through_parquet(tmp_path, ulm_lehr):
    r = sim.simulate(S.by_id("pilot-site"), "full", ulm_lehr)
    r.save(tmp_path / "run")
    back = sim.SimResult.load(tmp_path / "run")
    assert back.outcome == r.outcome and back.events == [tuple(e) for e in r.events]
    for k in r.record:
        assert np.array_equal(back.record[k], r.record[k]), k


class HoldBack(edge.PlannerBase):
    """A planner that asks CAV 2 (N->E) to pass the junction entry only after t = 12 s."""

    name, period, latency = "hold-back", 0.2, 0.05

    def plan(self, em):
        if 2 not in em.id:
            return []
        return [edge.Maneuver(2, 1, 0, (edge.Waypoint(s=0.0, t_min=12.0, t_max=30.0),))]


def test_a_cav_honours_a_maneuver_time_window(ulm_lehr):
    base = sim.simulate(S.by_id("pilot-site"), "full", ulm_lehr)
    held = sim.simulate(S.by_id("pilot-site"), "full", ulm_lehr, planner=HoldBack())
    received = [e for e in held.events if e[2] == "maneuver_received"]
    assert received and received[0][0] == pytest.approx(0.05 + 0.015, abs=0.051), (
        "delivered after the latencies"
    )
    t_base, t_held = entry_times(base, ulm_lehr)[2], entry_times(held, ulm_lehr)[2]
    assert t_base < 12.0 <= t_held + 0.2, (t_base, t_held)
    assert held.collisions == []


class TwoReleasesAtTheEntry(edge.PlannerBase):
    """Two waypoints at CAV 2's junction entry, one per zone, released at 6 s and at 12 s (as
    the RL planner sends them when two vehicles precede it there)."""

    name, period, latency = "two-releases", 0.2, 0.05

    def plan(self, em):
        if 2 not in em.id:
            return []
        early = edge.Waypoint(s=0.0, t_min=6.0, t_max=30.0)
        late = edge.Waypoint(s=0.5, t_min=12.0, t_max=30.0)
        return [edge.Maneuver(2, 1, 0, (early, late))]


def test_a_cav_holds_for_the_latest_of_the_waypoints_at_one_point(ulm_lehr):
    # Held to the first release only, it passed the point before the second's and dropped the
    # maneuver as infeasible (rand-116 with 0.1 s of perception latency: then a collision).
    r = sim.simulate(S.by_id("pilot-site"), "full", ulm_lehr, planner=TwoReleasesAtTheEntry())
    assert not [e for e in r.events if e[2] == "maneuver_infeasible"]
    assert entry_times(r, ulm_lehr)[2] >= 12.0 - 0.2
    assert r.collisions == []


def two_vehicles(
    first: tuple[str, float, S.VehicleKind], second: tuple[str, float, S.VehicleKind]
) -> S.Scenario:
    """Vehicles 0 and 1 at 8 m/s, each given as (route, s, kind)."""
    spawns = tuple(
        S.VehicleSpawn(i, route, 0, s, 8.0, kind) for i, (route, s, kind) in enumerate((first, second))
    )
    return S.Scenario("two-vehicles", spawns)


class ReversedTooLate(edge.PlannerBase):
    """CAV 1 (E->W) waits for CAV 0 (N->E) until CAV 0 is `switch` m from its entry, then is told
    to go first; CAV 0 is told nothing and keeps its right of way (a maneuver late or dropped)."""

    name, period, latency = "reversed-too-late", 0.1, 0.0

    def __init__(self, switch: float):
        self.switch = switch

    def plan(self, em):
        ids = [int(i) for i in em.id]
        if not {0, 1} <= set(ids):
            return []
        late = em.s[ids.index(0)] >= self.switch
        wp = edge.Waypoint(s=30.0, t_min=0.0, t_max=60.0, **({"following": 0} if late else {"preceding": 0}))
        return [edge.Maneuver(1, 1, 0, (wp,))]


@pytest.mark.parametrize("switch", [-8.0, -6.0, -4.0])
def test_a_cav_given_priority_waits_for_one_that_can_no_longer_stop(ulm_lehr, switch):
    # demand-900-0 (RL, 2026-12-25): CAV 38, 0.3 m past its entry at 6.6 m/s, could not stop for
    # the plan that reversed its order with CAV 37, which started into their zone from 1.1 m/s.
    # Told to go first only then, CAV 1 used to collide here at each switch.
    sc = two_vehicles(("N_to_E", -90.0, S.VehicleKind.CAV), ("E_to_W", -65.0, S.VehicleKind.CAV))
    r = sim.simulate(sc, "full", ulm_lehr, planner=ReversedTooLate(switch))
    assert r.collisions == [] and r.outcome == "completed"
    exits = {v: r.reached(v, ulm_lehr.route(r.route_of(v)).exit_s) for v in (0, 1)}
    assert exits[0] < exits[1], ("CAV 0, which could not stop, is through first", exits)


class OnlyOneKnows(edge.PlannerBase):
    """Tells CAV 1 (E->W) to go before CAV 0 (N->W) from the start; CAV 0 is told nothing (its
    maneuver lost) and keeps its right of way."""

    name, period, latency = "only-one-knows", 0.2, 0.0

    def plan(self, em):
        if 1 not in [int(i) for i in em.id]:
            return []
        return [edge.Maneuver(1, 1, 0, (edge.Waypoint(s=30.0, t_min=0.0, t_max=60.0, following=0),))]


def test_a_cav_given_priority_yields_to_one_that_is_not_stopping_for_it(ulm_lehr):
    # Both 65 m out at 8 m/s: CAV 0 does not brake for CAV 1 and collided with it at 9.2 s while
    # CAV 1 yielded only to one that could no longer stop at all.
    sc = two_vehicles(("N_to_W", -65.0, S.VehicleKind.CAV), ("E_to_W", -65.0, S.VehicleKind.CAV))
    r = sim.simulate(sc, "full", ulm_lehr, planner=OnlyOneKnows())
    assert r.collisions == [] and r.outcome == "completed"
    exits = {v: r.reached(v, ulm_lehr.route(r.route_of(v)).exit_s) for v in (0, 1)}
    assert exits[0] < exits[1], ("CAV 0, which did not stop for CAV 1, is through first", exits)


class Bogus(edge.PlannerBase):
    name, period, latency = "bogus", 1.0, 0.0

    def plan(self, em):
        three = (edge.Waypoint(0.0, 1.0, 2.0),) * 3
        return [edge.Maneuver(99, 1, 0, (edge.Waypoint(0.0, 1.0, 2.0),)), edge.Maneuver(0, 2, 0, three)]


def test_garbage_maneuvers_are_rejected_with_a_reason_and_the_run_goes_on(ulm_lehr):
    r = sim.simulate(S.by_id("pilot-site"), "full", ulm_lehr, planner=Bogus())
    reasons = {e[4] for e in r.events if e[2] == "maneuver_rejected"}
    assert any("unknown vehicle 99" in x for x in reasons) and any(
        "at most 2 waypoints" in x for x in reasons
    )
    assert r.outcome == "completed"


class GreedyOverHdv(edge.PlannerBase):
    name, period, latency = "greedy", 0.5, 0.0

    def plan(self, em):
        hdv = [int(i) for i, c in zip(em.id, em.is_cav, strict=True) if not c]
        cav = [int(i) for i, c in zip(em.id, em.is_cav, strict=True) if c]
        if not (hdv and cav):
            return []
        return [edge.Maneuver(cav[0], 7, 0, (edge.Waypoint(0.0, 0.0, 60.0, following=hdv[0]),))]


def test_a_maneuver_giving_a_cav_priority_over_an_hdv_is_refused(ulm_lehr):
    sc = two_vehicles(("W_to_N", -65.0, S.VehicleKind.CAV), ("N_to_E", -65.0, S.VehicleKind.HDV))
    r = sim.simulate(sc, "mixed", ulm_lehr, planner=GreedyOverHdv())
    assert any("may not take priority over HDV" in e[4] for e in r.events if e[2] == "maneuver_rejected")


@pytest.mark.parametrize(
    ("vehicles", "message"),
    [
        ([{"route": "S_to_N", "slot": 0}], "unknown route 'S_to_N'"),
        ([{"route": "W_to_N", "slot": 0}, {"id": 1, "route": "W_to_E", "s": -63.0}], "overlap"),
        (
            [{"route": "W_to_N", "slot": 0, "speed": -1}],
            r"speed -1.0 m/s is outside the plausible range \[0, 40\]",
        ),
        (
            [{"route": "W_to_N", "slot": 0, "speed": 1e9}],
            r"speed 1000000000.0 m/s is outside the plausible range",
        ),
        ([{"route": "W_to_N", "slot": 20}], "too many vehicles for the slots"),
        (
            [{"route": "W_to_N", "s": -900}],
            r"s = -900.0 m lies before the start of route W_to_N \(s must be in",
        ),
        ([{"route": "W_to_N", "s": 500}], "s = 500.0 m lies past the exit of route W_to_N"),
        ([{"route": "W_to_N"}], "exactly one of 's' and 'slot'"),
        ([{"route": "W_to_N", "slot": 0, "colour": "red"}], "unknown field"),
        ([{"route": "W_to_N", "s": "far", "speed": 8}], "must be numbers"),
    ],
)
def test_bad_scenario_files_name_the_problem(vehicles, message):
    text = scenario_file.dump(S.pilot_site())
    doc = __import__("json").loads(text)
    doc["vehicles"] = vehicles
    with pytest.raises(cimkit.CimkitError, match=message):
        scenario_file.parse(__import__("json").dumps(doc))


def test_a_dumped_scenario_file_runs_like_the_original(tmp_path, ulm_lehr):
    sc = S.by_id("rand-017")
    path = tmp_path / "s.json"
    path.write_text(scenario_file.dump(sc))
    a = sim.simulate(sc, "mixed", ulm_lehr)
    b = sim.simulate(scenario_file.load(path), "mixed", ulm_lehr)
    assert np.array_equal(a.record["x"], b.record["x"])


def test_a_vehicle_entering_later_appears_then_and_waits_for_a_free_start(ulm_lehr):
    sc = S.Scenario(
        "x",
        (
            S.VehicleSpawn(0, "W_to_N", 0, -65.0, 8.0),
            S.VehicleSpawn(1, "W_to_N", 0, -65.0, 8.0, t_spawn=0.5),
            S.VehicleSpawn(2, "N_to_E", 0, -65.0, 8.0, t_spawn=5.0),
        ),
    )
    r = sim.simulate(sc, "full", ulm_lehr)
    assert r.of(2)["t"][0] == pytest.approx(5.05)
    # Vehicle 1's start is still covered by vehicle 0 at 0.5 s: it enters once that is clear.
    assert r.of(1)["t"][0] > 0.5 and r.collisions == [] and r.outcome == "completed"


class HoldThenWithdraw(HoldBack):
    """Holds CAV 2 back until t = 12 s, then withdraws the maneuver at t = 3 s."""

    name = "hold-then-withdraw"

    def plan(self, em):
        if em.t < 2.9:
            return super().plan(em)
        return [edge.Maneuver(2, 1, 1, ())] if 2 in em.id and em.t < 3.1 else []


def test_a_maneuver_without_waypoints_withdraws_it(ulm_lehr):
    sc = S.by_id("pilot-site")
    base = entry_times(sim.simulate(sc, "full", ulm_lehr), ulm_lehr)[2]
    held = entry_times(sim.simulate(sc, "full", ulm_lehr, planner=HoldBack()), ulm_lehr)[2]
    freed = entry_times(sim.simulate(sc, "full", ulm_lehr, planner=HoldThenWithdraw()), ulm_lehr)[2]
    assert freed < 12.0 <= held + 0.2 and abs(freed - base) < 1.0, (base, held, freed)


def test_a_real_time_run_is_paced_to_the_wall_clock_with_the_planner_beside_it(ulm_lehr):
    """Paced four times as fast as the wall clock, the planner in its own thread: the run takes
    at least its simulated time over the pace, each cycle's maneuvers apply when they come back
    (a measured latency of at least one step), and the pilot-site order holds."""
    import time

    from cimkit.metrics import crossing_order, efficiency
    from cimkit.planners import make_planner

    started = time.perf_counter()
    r = sim.simulate(
        S.pilot_site(), "full", ulm_lehr, make_planner("opt", ulm_lehr), sim.SimConfig(realtime=4.0)
    )
    wall = time.perf_counter() - started
    clock = r.config["clock"]
    assert wall >= 0.95 * r.t_end / 4.0, (wall, r.t_end)
    assert clock["pace"] == 4.0 and clock["cycles"] >= 0.9 * r.t_end / 0.2
    assert clock["latency_p50"] >= sim.DT - 1e-9
    order = crossing_order(efficiency(r, ulm_lehr))
    assert order.index(0) < order.index(2) and order.index(1) < order.index(2), order
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(cimkit.CimkitError, match="realtime pace must be a finite factor > 0"):
            sim.SimConfig(realtime=bad)


@pytest.mark.parametrize("variation", [1, 2])
def test_a_left_turner_standing_short_of_the_zone_does_not_block_the_oncoming_car(ulm_lehr, variation):
    """pilot_site(1) and (2) with NC CAVs: nu_1, turning left, brakes late and stands in the
    zone's padding, short of the geometric zone; the oncoming nu_3 with the right of way goes
    (it used to wait for nu_1 while nu_1 waited for it, until the timeout)."""
    r = sim.simulate(S.pilot_site(variation), "full", ulm_lehr)
    assert r.outcome == "completed" and r.collisions == [], (r.outcome, r.collisions)


def test_a_cav_told_to_let_others_go_first_keeps_its_follow_time_after_them(ulm_lehr):
    """nu_3 lets nu_1 and nu_2 go first (opt), all three starting 65 m out; with the default
    follow time of 0 it enters as soon as the plan allows, with 1 s its own safety time later."""
    from cimkit.planners import make_planner

    abreast = S.Scenario("abreast", tuple(replace(v, s=-65.0) for v in S.by_id("pilot-site").vehicles))

    def nu_3_entry(follow_time: float) -> float:
        config = sim.SimConfig(follow_time=follow_time)
        r = sim.simulate(abreast, "full", ulm_lehr, make_planner("opt", ulm_lehr), config)
        assert r.collisions == [] and r.outcome == "completed"
        return entry_times(r, ulm_lehr)[2]

    plan_alone, own_time = nu_3_entry(0.0), nu_3_entry(1.0)
    assert plan_alone + 0.5 < own_time, (plan_alone, own_time)


def test_the_gap_accepting_human_drivers_stay_selectable_and_collision_free(paper, ulm_lehr):
    """Every fourth paper scenario with cimkit's first human drivers (HCM critical gaps), beside
    the default predictive ones of the `runs` fixture."""
    config = sim.SimConfig(human_driver="gap-acceptance")
    for s in paper[::4]:
        for traffic in ("hdv", "mixed"):
            r = sim.simulate(s, traffic, ulm_lehr, config=config)
            assert r.collisions == [] and r.outcome == "completed", (s.id, traffic)
            assert r.config["human_driver"] == "gap-acceptance"
