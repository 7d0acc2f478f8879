"""The Ulm-Lehr map as the paper describes it, seen through the Python API."""

import csv
from collections import defaultdict

import numpy as np
import pytest

import cimkit
from conftest import SHARED

REFERENCE_CONFLICTS = {
    frozenset({"N_to_E", "E_to_W"}): ("crossing", "E_to_W"),
    frozenset({"N_to_E", "W_to_N"}): ("crossing", "W_to_N"),
    frozenset({"N_to_E", "W_to_E"}): ("merging", "W_to_E"),
    frozenset({"N_to_W", "E_to_W"}): ("merging", "E_to_W"),
    frozenset({"E_to_N", "W_to_N"}): ("merging", "W_to_N"),
    frozenset({"E_to_W", "W_to_N"}): ("crossing", "W_to_N"),
}


def test_exactly_the_six_conflicting_pairs_with_their_types_and_who_yields(ulm_lehr):
    got = {frozenset(c.routes): (c.kind, c.yielding) for c in ulm_lehr.conflicts}
    assert got == REFERENCE_CONFLICTS


def test_the_left_turn_off_the_main_road_yields_to_the_north_arm(ulm_lehr):
    rules = {frozenset(c.routes): c.rule for c in ulm_lehr.conflicts}
    assert rules[frozenset({"N_to_E", "E_to_W"})] == "left_turn_yields_to_oncoming"
    assert rules[frozenset({"N_to_W", "E_to_W"})] == "left_turn_yields_to_oncoming"


def test_west_and_east_do_not_conflict_so_the_pilot_site_pair_can_pass_each_other(ulm_lehr):
    assert frozenset({"E_to_W", "W_to_E"}) not in {frozenset(c.routes) for c in ulm_lehr.conflicts}


def test_speed_limits_of_the_paper(ulm_lehr):
    limits = {a["id"]: a["speed_limit"] for a in ulm_lehr.info()["arms"]}
    assert limits == pytest.approx({"N": 8.3333, "E": 11.1111, "W": 11.1111}, abs=1e-3)
    ranks = {a["id"]: a["rank"] for a in ulm_lehr.info()["arms"]}
    assert ranks == {"N": "major", "E": "major", "W": "minor"}


def test_routes_of_one_approach_share_their_approach_lane(ulm_lehr):
    pairs = {frozenset(p) for p in ulm_lehr.info()["shared_approach"]}
    assert pairs == {
        frozenset({"N_to_E", "N_to_W"}),
        frozenset({"E_to_N", "E_to_W"}),
        frozenset({"W_to_E", "W_to_N"}),
    }


def test_a_pose_projects_back_onto_the_route_it_was_sampled_from(ulm_lehr):
    for route in ulm_lehr.route_ids:
        p = ulm_lehr.route_points(route, [-60.0])
        lateral = 0.4
        x = p["x"] - np.sin(p["heading"]) * lateral
        y = p["y"] + np.cos(p["heading"]) * lateral
        on_route = ulm_lehr.project_on_route(route, x, y)
        assert on_route["s"][0] == pytest.approx(-60.0, abs=0.05)
        assert on_route["offset"][0] == pytest.approx(lateral, abs=0.02)
        # Free projection with the heading picks the lane of that direction, not the opposite one.
        free = ulm_lehr.project(x, y, p["heading"])
        assert free["lane"][0] == ulm_lehr.route(route).lanes[0]


def test_bad_queries_name_the_problem(ulm_lehr):
    with pytest.raises(cimkit.QueryError, match="unknown route 'S_to_N'"):
        ulm_lehr.route_points("S_to_N", [0.0])
    with pytest.raises(cimkit.QueryError, match="non-finite"):
        ulm_lehr.project([np.nan], [0.0])
    with pytest.raises(cimkit.QueryError, match="no lane within"):
        ulm_lehr.project([5000.0], [0.0])


@pytest.mark.skipif(not (SHARED / "data/ulm-lehr/routes.csv").exists(), reason="../shared not present")
def test_the_map_matches_the_reference_centerlines_within_30_cm(ulm_lehr):
    ref: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
    with open(SHARED / "data/ulm-lehr/routes.csv") as f:
        for row in csv.DictReader(f):
            ref[row["route"]].append((float(row["s_m"]), float(row["x_m"]), float(row["y_m"])))
    for route, pts in ref.items():
        window = np.array([(x, y) for s, x, y in pts if -200.0 <= s <= 100.0])
        ours = ulm_lehr.project_on_route(route, window[:, 0], window[:, 1])
        assert ours["distance"].max() <= 0.3, route


def test_saving_and_loading_round_trips(tmp_path, ulm_lehr):
    path = tmp_path / "m.json"
    ulm_lehr.save(path)
    again = cimkit.Map.load(path)
    assert again.info() == ulm_lehr.info()


def test_a_generated_four_way_junction_has_the_rules_of_the_road():
    arms = [
        cimkit.map.Arm("E", 0.0, "major", 13.9),
        cimkit.map.Arm("N", 90.0, "minor", 8.3),
        cimkit.map.Arm("W", 180.0, "major", 13.9),
        cimkit.map.Arm("S", 270.0, "minor", 8.3),
    ]
    m = cimkit.Map.junction(cimkit.map.JunctionParams(arms=arms, name="x"))
    by_pair = {frozenset(c.routes): c for c in m.conflicts}
    straight = by_pair[frozenset({"S_to_N", "E_to_W"})]
    assert (straight.kind, straight.yielding) == ("crossing", "S_to_N")
    assert all(
        not c.yielding.startswith(("E", "W")) or c.rule != "minor_yields_to_major" for c in m.conflicts
    )
