"""Metric values on cases computed by hand, through the public API."""

import math

import numpy as np
import pytest

from cimkit import metrics as M
from cimkit import scenarios as S
from cimkit import simulation as sim


def ttc(a, b):
    return float(M.ttc_2d(*a, *b))


def car(x, y, vx, vy, heading=None, length=4.0, width=2.0):
    h = heading if heading is not None else math.atan2(vy, vx)
    return (x, y, vx, vy, math.cos(h), math.sin(h), length, width)


def test_head_on_rear_end_and_right_angle_crossing():
    assert ttc(car(0, 0, 5, 0), car(14, 0, -5, 0)) == pytest.approx(1.0)
    assert ttc(car(0, 0, 10, 0), car(20, 0, 6, 0)) == pytest.approx(4.0)
    # Crossing at right angles: a east at 10 m/s, b north at 10 m/s, both 20 m from the point.
    # a's front-left corner meets b's right side when 20 - 2 - 1 = 17 m are closed on each axis.
    assert ttc(car(-20, 0, 10, 0), car(0, -20, 0, 10)) == pytest.approx(1.7)


def test_parallel_diverging_and_overlapping_boxes():
    assert ttc(car(0, 0, 10, 0), car(0, 3, 10, 0)) == math.inf
    assert ttc(car(0, 0, 10, 0), car(0, 3, 10, 2)) == math.inf
    assert ttc(car(0, 0, 10, 0), car(30, 0, 12, 0)) == math.inf
    assert ttc(car(0, 0, 1, 0), car(1, 1, 0, 1)) == M.TTC_OVERLAPPING


def test_ttc_is_vectorised_and_refuses_nan():
    n = 1000
    out = M.ttc_2d(np.zeros(n), 0, np.linspace(1, 10, n), 0, 1, 0, 4, 2, 20, 0, 0, 0, 1, 0, 4, 2)
    assert out.shape == (n,) and np.allclose(out, 16.0 / np.linspace(1, 10, n))
    with pytest.raises(Exception, match="non-finite"):
        M.ttc_2d(np.nan, 0, 1, 0, 1, 0, 4, 2, 20, 0, 0, 0, 1, 0, 4, 2)


def test_efficiency_of_a_lone_cav_matches_its_trajectory(ulm_lehr):
    r = sim.simulate(S.Scenario("x", (S.VehicleSpawn(0, "W_to_E", 0, -65.0, 8.0),)), "full", ulm_lehr)
    (e,) = M.efficiency(r, ulm_lehr)
    exit_s = ulm_lehr.route("W_to_E").exit_s
    d = r.of(0)
    t0, t1 = np.interp([-60.0, exit_s + 15.0], d["s"], d["t"])
    assert e.duration == pytest.approx(t1 - t0)
    assert e.avg_speed == pytest.approx((exit_s + 75.0) / (t1 - t0))
    assert (e.road, e.kind, e.stopped) == ("minor", "cav", False)
    segment = M.on_segment(d["s"], ulm_lehr.route("W_to_E"))
    assert e.min_speed == pytest.approx(d["speed"][segment].min()) and e.min_speed > M.STOP_SPEED


def test_crossing_order_follows_the_right_of_way(ulm_lehr):
    sc = S.Scenario(
        "x", (S.VehicleSpawn(0, "W_to_N", 0, -65.0, 8.0), S.VehicleSpawn(1, "N_to_E", 0, -65.0, 8.0))
    )
    effs = M.efficiency(sim.simulate(sc, "full", ulm_lehr), ulm_lehr)
    assert M.crossing_order(effs) == (1, 0)
    # The minor-road car slows for the main road without stopping: its lowest speed says how far.
    yields, goes = sorted(effs, key=lambda e: e.vehicle)
    assert M.STOP_SPEED < yields.min_speed < goes.min_speed - 2.0 and not yields.stopped


def test_pet_of_the_crossing_is_the_gap_between_leaving_and_entering(ulm_lehr):
    sc = S.Scenario(
        "x", (S.VehicleSpawn(0, "W_to_N", 0, -65.0, 8.0), S.VehicleSpawn(1, "N_to_E", 0, -65.0, 8.0))
    )
    r = sim.simulate(sc, "full", ulm_lehr)
    crit = M.criticality(r, ulm_lehr)
    zone = next(c for c in ulm_lehr.conflicts if set(c.routes) == {"W_to_N", "N_to_E"})
    z = {z.route: z.s for z in zone.zones}
    leave = np.interp(z["N_to_E"][1], r.of(1)["s"], r.of(1)["t"])
    enter = np.interp(z["W_to_N"][0], r.of(0)["s"], r.of(0)["t"])
    assert crit["pets"] == [(1, 0, pytest.approx(enter - leave, abs=1e-6))]
    assert crit["pet_min"] == pytest.approx(enter - leave, abs=1e-6)


def test_median_and_share_of_critical_scenarios():
    assert M.median_and_share([0.5, 2.0, 3.0, math.inf], 1.5, True) == (2.5, 25.0)
    assert M.median_and_share([1.0, 4.0], 3.4, False) == (2.5, 50.0)
