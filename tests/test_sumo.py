"""SUMO co-simulation: the exported network against cimkit's map, the routes, runs of the
pilot-site maneuver with SUMO driving the traffic, SSM next to cimkit's metrics, and the
evaluation on SUMO. Real SUMO (the `sumo` extra, installed by the test setup) and real files."""

import itertools
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import sumolib

from cimkit import CimkitError, scenarios
from cimkit.evaluation import EvalConfig, evaluate
from cimkit.metrics import crossing_order, efficiency
from cimkit.planners import make_planner
from cimkit.report import load_rows, report
from cimkit.scenarios import Scenario, VehicleKind, VehicleSpawn
from cimkit.simulation import SimConfig
from cimkit.sumo.cosim import Cosimulation, SumoConfig, parse_ssm
from cimkit.sumo.network import lane_deviation, route_lanes
from cimkit.sumo.routes import write_routes


@pytest.fixture(scope="module")
def cosim(ulm_lehr, tmp_path_factory):
    return Cosimulation(ulm_lehr, tmp_path_factory.mktemp("sumo"))


def test_sumo_lanes_lie_within_30_cm_of_cimkit_centerlines_and_cover_every_route(ulm_lehr, cosim):
    deviation = lane_deviation(ulm_lehr, cosim.network)
    assert set(deviation) == set(ulm_lehr.route_ids)
    assert max(deviation.values()) < 0.3, deviation
    net = sumolib.net.readNet(str(cosim.network.net), withInternal=True)
    for r in ulm_lehr.routes:
        shapes = [np.asarray(net.getLane(lane).getShape()) for lane in route_lanes(cosim.network, r.id)]
        for a, b in itertools.pairwise(shapes):
            assert np.linalg.norm(a[-1] - b[0]) < 0.05, f"{r.id}: lanes do not join"
        ends = ulm_lehr.project_on_route(
            r.id, [shapes[0][0, 0], shapes[-1][-1, 0]], [shapes[0][0, 1], shapes[-1][-1, 1]]
        )
        assert abs(ends["s"][0] - r.s_min) < 0.5 and abs(ends["s"][1] - r.s_max) < 0.5, (r.id, ends["s"])


def test_sumo_gives_way_as_the_map_says_on_every_conflict(ulm_lehr, cosim):
    net = sumolib.net.readNet(str(cosim.network.net), withInternal=True)
    link = {r: net.getEdge(a).getOutgoing()[net.getEdge(e)][0] for r, (a, e) in cosim.network.edges.items()}
    junction = net.getNode("C")
    for c in ulm_lehr.conflicts:
        assert junction.forbids(link[c.priority], link[c.yielding]), c
        assert not junction.forbids(link[c.yielding], link[c.priority]), c


def test_routes_put_each_vehicle_where_the_scenario_starts_it(ulm_lehr, cosim, tmp_path):
    sc = scenarios.by_id("enum-010").with_traffic("mixed")
    root = ET.parse(write_routes(sc, ulm_lehr, cosim.network, tmp_path / "r.rou.xml")).getroot()
    vehicles = {int(v.get("id")): v for v in root.iter("vehicle")}
    assert set(vehicles) == {v.id for v in sc.vehicles}
    for v in sc.vehicles:
        x = vehicles[v.id]
        assert x.get("type") == ("cav" if v.kind is VehicleKind.CAV else "hdv")
        assert float(x.get("departSpeed")) == pytest.approx(v.speed)
        length = 5.1 if v.kind is VehicleKind.CAV else 4.8
        assert float(x.get("departPos")) == pytest.approx(
            v.s + length / 2 - ulm_lehr.route(v.route).s_min, abs=1e-3
        )
    inside = Scenario("bad", (VehicleSpawn(0, "N_to_E", 0, 5.0, 8.0),))
    with pytest.raises(CimkitError, match=r"route N_to_E: a start at s = 5.0 m is not on the approach lane"):
        write_routes(inside, ulm_lehr, cosim.network, tmp_path / "bad.rou.xml")


def _pilot(cosim, ulm_lehr, planner):
    run = cosim.run(
        scenarios.pilot_site(), "full", make_planner(planner, ulm_lehr) if planner != "none" else None
    )
    return run, crossing_order(efficiency(run.result, ulm_lehr))


@pytest.mark.parametrize("planner", ["opt", "rl"])
def test_in_sumo_nu1_and_nu2_cross_before_nu3_with_a_planner(cosim, ulm_lehr, planner):
    run, order = _pilot(cosim, ulm_lehr, planner)
    assert order.index(0) < order.index(2) and order.index(1) < order.index(2), order
    assert run.result.outcome == "completed" and not run.result.collisions and run.teleports == 0
    assert any(e[2] == "maneuver_received" for e in run.result.events)


def test_in_sumo_without_a_planner_nu3_is_not_last_and_the_record_is_sumos(cosim, ulm_lehr):
    run, order = _pilot(cosim, ulm_lehr, "none")
    assert order[-1] != 2, order
    r = run.result
    assert r.config["simulator"] == "sumo" and r.vehicles == [0, 1, 2]
    # Every step of every vehicle, 50 ms apart, until each left SUMO.
    for v in r.vehicles:
        t = r.of(v)["t"]
        assert np.allclose(np.diff(t), 0.05) and t[0] == 0.0
    # SSM ran and logged the encounters; its values are in range.
    assert np.isfinite(run.ssm["ttc_min"]) and np.isfinite(run.ssm["pet_min"]) and run.ssm["drac_max"] > 0
    assert parse_ssm(Path(run.files["ssm"])) == run.ssm
    # PET, defined alike at crossings, agrees pair by pair with SSM's on the same trajectories.
    ((a, b, ours, ssm),) = run.crossing_pets(ulm_lehr)  # nu_1 (E to W) crosses nu_3 (N to E)
    assert (a, b) == (0, 2) and abs(ours - ssm) < 0.5, (ours, ssm)


def test_hdvs_in_sumo_follow_sumos_models_not_cimkits(cosim, ulm_lehr):
    """In pure HDV traffic the world drives nobody: the trajectories are SUMO's own, which differ
    from cimkit's drivers on the same scenario (their speed factors, IDM without reaction time)."""
    from cimkit import simulation

    sc = scenarios.by_id("enum-000")
    sumo = cosim.run(sc, "hdv").result
    own = simulation.simulate(sc, "hdv", ulm_lehr)
    assert not sumo.collisions and sumo.outcome == "completed"
    t_sumo = {v: sumo.of(v)["t"][-1] for v in sumo.vehicles}
    t_own = {v: own.of(v)["t"][-1] for v in own.vehicles}
    assert t_sumo.keys() == t_own.keys() and t_sumo != t_own


def test_later_entries_enter_the_world_when_sumo_inserts_them(cosim):
    """Continuous traffic in co-simulation: SUMO's insertion decides when a later vehicle enters,
    and cimkit's world takes it in then; perception errors are cimkit's simulator's alone."""
    late = Scenario(
        "late",
        (
            VehicleSpawn(0, "N_to_E", 0, -65.0, 8.0),
            VehicleSpawn(1, "W_to_E", 0, -65.0, 8.0, t_spawn=3.0),
            VehicleSpawn(2, "E_to_W", 0, -65.0, 8.0, t_spawn=0.03),  # inserted in SUMO's first step
        ),
    )
    run = cosim.run(late, "full").result
    assert run.outcome == "completed" and not run.collisions
    first = {v: float(run.of(v)["t"][0]) for v in run.vehicles}
    assert first[0] == 0.0 and 3.0 <= first[1] < 3.5 and 0.0 < first[2] < 0.2, first
    with pytest.raises(CimkitError, match="perception errors are simulated in cimkit's simulator"):
        cosim.run(late, config=SumoConfig(sim=SimConfig(message_loss=0.1)))


def test_bad_settings_are_refused_before_sumo_starts():
    with pytest.raises(CimkitError, match="t_max must be a finite time > 0 s"):
        SumoConfig(sim=SimConfig(t_max=-1.0))


def test_ssm_output_is_read_for_its_extremes_and_na_is_skipped(tmp_path):
    f = tmp_path / "ssm.xml"
    f.write_text(
        '<SSMLog><conflict begin="1" end="3" ego="0" foe="1"><minTTC time="2" value="2.5"/>'
        '<maxDRAC time="2" value="1.5"/><PET time="3" value="NA"/></conflict>'
        '<conflict begin="1" end="3" ego="1" foe="2"><minTTC time="2" value="NA"/>'
        '<maxDRAC time="2" value="0.5"/><PET time="3" value="0.8"/></conflict></SSMLog>'
    )
    assert parse_ssm(f) == {"ttc_min": 2.5, "drac_max": 1.5, "pet_min": 0.8}
    assert parse_ssm(tmp_path / "absent.xml") == {"ttc_min": np.inf, "drac_max": 0.0, "pet_min": np.inf}


GRID = {
    "traffic": ("hdv", "full", "mixed"),
    "planners": ("none", "opt"),
    "scenarios": ("enum-000", "rand-001"),
}


@pytest.fixture(scope="module")
def both_results(tmp_path_factory):
    """The same small grid evaluated in cimkit's simulator and in SUMO."""
    out = {}
    for simulator in ("cimkit", "sumo"):
        d = tmp_path_factory.mktemp(simulator)
        evaluate(EvalConfig(**GRID, simulator=simulator), d, workers=1, progress=False)
        out[simulator] = d
    return out


def test_evaluation_on_sumo_writes_ssm_beside_cimkits_metrics(both_results):
    rows = load_rows(both_results["sumo"])
    assert len(rows) == 10 and all(r["status"] == "ok" and r["simulator"] == "sumo" for r in rows)
    assert all(r["teleports"] == 0 and r["collisions"] == 0 for r in rows)
    assert all(r["ssm_drac_max"] is not None and r["ttc_min"] is not None for r in rows)
    assert json.loads((both_results["sumo"] / "config.json").read_text())["simulator"] == "sumo"
    assert all(
        r["simulator"] == "cimkit" and r["ssm_pet_min"] is None for r in load_rows(both_results["cimkit"])
    )
    with pytest.raises(CimkitError, match="unknown simulator 'vissim'"):
        EvalConfig(simulator="vissim")


def test_report_puts_cimkit_and_sumo_side_by_side(both_results, tmp_path):
    md = report(both_results["cimkit"], tmp_path, sumo=both_results["sumo"]).read_text()
    section = md[md.index("## cimkit's simulator and SUMO side by side") :]
    for mode in ("full", "mixed"):
        assert f"![cimkit](efficiency-{mode}-cimkit.png) | ![SUMO](efficiency-{mode}-sumo.png)" in section
        assert (tmp_path / f"efficiency-{mode}-sumo.png").exists()
    # The deviation counts are those of the two results tables.
    deviates = {}
    for simulator, d in both_results.items():
        rows = load_rows(d)
        nc = {r["scenario"]: r["order"] for r in rows if r["traffic"] == "full" and r["planner"] == "none"}
        deviates[simulator] = sum(
            1
            for r in rows
            if r["traffic"] == "full" and r["planner"] == "opt" and r["order"] != nc[r["scenario"]]
        )
    full = section[section.index("### Fully automated") : section.index("### Mixed")]
    assert f"| Opt | {deviates['cimkit']} / {deviates['sumo']} |" in full
    assert "| sumo | 10 | 0 | 0 | 0 |" in section.replace("SUMO", "sumo")
    assert "| PET |" in section and "same at crossings: compared pair by pair" in section


def test_cimkit_sumo_command_reports_the_pilot_site_order_and_writes_its_files(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "cimkit.cli",
            "sumo",
            "--scenario",
            "pilot-site",
            "--planner",
            "opt",
            "-o",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "crossing order: nu_1, nu_2, nu_3" in out and "0 SUMO collisions" in out
    for name in ("ulm-lehr.net.xml", "pilot-site-full-opt.rou.xml", "pilot-site-full-opt.ssm.xml", "run.png"):
        assert (tmp_path / name).exists(), name
    exported = subprocess.run(
        [
            sys.executable,
            "-m",
            "cimkit.cli",
            "sumo",
            "--scenario",
            "enum-003",
            "--export-only",
            "-o",
            str(tmp_path / "x"),
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert (tmp_path / "x" / "enum-003.rou.xml").exists() and "wrote" in exported
