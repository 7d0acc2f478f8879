"""`cimkit map import`: junctions of SUMO networks, and of OpenStreetMap and OpenDRIVE files
through netconvert, as cimkit maps; their conflicts against SUMO's foe matrix; the Ulm-Lehr
round trip; real OSM-derived networks from the installed eclipse-sumo wheel; scenarios, both
planners and SUMO on an imported map. Real files, real netconvert."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cimkit import MapError, scenarios
from cimkit.evaluation import EvalConfig, evaluate
from cimkit.map import Map
from cimkit.report import load_rows
from cimkit.report import report as write_report
from cimkit.simulation import simulate
from cimkit.sumo.install import sumo_home
from cimkit.sumo.network import export_network
from cimkit.sumo.network_import import import_network, list_junctions

GAME = sumo_home() / "tools" / "game"
REAL_JUNCTIONS = [
    ("DRT/osm.net.xml", "1560225335", 3),  # a T-junction
    ("bs3d/bs.net.xml", "247378385", 3),  # a T-junction of Braunschweig
    ("bs3d/bs.net.xml", "269964106", 4),  # a four-way junction of Braunschweig
]
"""Unsignalized junctions of the OpenStreetMap-derived networks the eclipse-sumo wheel ships for
its game (read from the installed wheel, never copied here)."""


def osm_file(path: Path, four_way: bool, primary_lanes: int = 2) -> Path:
    """A hand-written OpenStreetMap extract: a primary road west-east (`primary_lanes` in all), a
    residential road to the south (and, four-way, to the north), each arm about 200 m."""
    lat0, lon0 = 48.4000, 9.9000
    dlat, dlon = 200 / 111_320, 200 / (111_320 * math.cos(math.radians(lat0)))
    nodes = {1: (lat0, lon0 - dlon), 2: (lat0, lon0), 3: (lat0, lon0 + dlon), 4: (lat0 - dlat, lon0)}
    if four_way:
        nodes[5] = (lat0 + dlat, lon0)
    ways = [(10, [1, 2, 3], "primary", "Hauptstraße"), (11, [2, 4], "residential", "Südweg")]
    if four_way:
        ways.append((12, [2, 5], "residential", "Nordweg"))
    xml = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="cimkit tests">']
    xml += [f'  <node id="{k}" lat="{la:.7f}" lon="{lo:.7f}" version="1"/>' for k, (la, lo) in nodes.items()]
    for wid, refs, kind, name in ways:
        xml.append(f'  <way id="{wid}" version="1">')
        xml += [f'    <nd ref="{r}"/>' for r in refs]
        xml += [f'    <tag k="highway" v="{kind}"/>', f'    <tag k="name" v="{name}"/>']
        xml += [f'    <tag k="lanes" v="{primary_lanes}"/>'] if kind == "primary" else []
        xml.append("  </way>")
    path.write_text("\n".join([*xml, "</osm>", ""]), encoding="utf-8")
    return path


def opendrive_file(path: Path) -> Path:
    """A hand-written OpenDRIVE T-junction: three straight two-lane roads of 100 m leaving a
    junction whose six connecting roads join every incoming lane to every other road."""
    width = 3.5
    arms = {1: (-10.0, 0.0, math.pi), 2: (10.0, 0.0, 0.0), 3: (0.0, -10.0, -math.pi / 2)}

    def road(rid: int, x: float, y: float, hdg: float, length: float, link: str, junction: int = -1) -> str:
        left = (
            ""
            if junction >= 0
            else (
                f'<left><lane id="1" type="driving" level="false"><link/><width sOffset="0" a="{width}"'
                ' b="0" c="0"'
                ' d="0"/></lane></left>'
            )
        )
        right_link = '<link><predecessor id="1"/><successor id="-1"/></link>' if junction >= 0 else "<link/>"
        return (
            f'<road name="r{rid}" length="{length:.3f}" id="{rid}" junction="{junction}"><link>{link}</link>'
            f'<planView><geometry s="0" x="{x:.3f}" y="{y:.3f}" hdg="{hdg:.6f}" length="{length:.3f}"><line/>'
            f'</geometry></planView><lanes><laneSection s="0">{left}<center><lane id="0" type="none"'
            f' level="false"/></center><right><lane id="-1" type="driving" level="false">{right_link}<width'
            f' sOffset="0" a="{width}" b="0" c="0" d="0"/></lane></right></laneSection></lanes></road>'
        )

    roads = [
        road(r, x, y, h, 100.0, '<predecessor elementType="junction" elementId="100"/>')
        for r, (x, y, h) in arms.items()
    ]
    connections = []
    cid = 10
    for a, (xa, ya, ha) in arms.items():
        for b, (xb, yb, hb) in arms.items():
            if a == b:
                continue
            p = (xa - math.sin(ha) * width / 2, ya + math.cos(ha) * width / 2)  # lane 1 comes in
            q = (xb + math.sin(hb) * width / 2, yb - math.cos(hb) * width / 2)  # lane -1 goes out
            hdg = math.atan2(q[1] - p[1], q[0] - p[0])
            link = (
                f'<predecessor elementType="road" elementId="{a}" contactPoint="start"/>'
                f'<successor elementType="road" elementId="{b}" contactPoint="start"/>'
            )
            ref = (p[0] - math.sin(hdg) * width / 2, p[1] + math.cos(hdg) * width / 2)
            roads.append(road(cid, ref[0], ref[1], hdg, math.dist(p, q), link, junction=100))
            connections.append(
                f'<connection id="{cid}" incomingRoad="{a}" connectingRoad="{cid}" contactPoint="start">'
                '<laneLink from="1" to="-1"/></connection>'
            )
            cid += 1
    doc = '<?xml version="1.0" standalone="yes"?>\n<OpenDRIVE><header revMajor="1" revMinor="4" name="t"/>'
    doc += "".join(roads) + f'<junction name="J" id="100">{"".join(connections)}</junction></OpenDRIVE>\n'
    path.write_text(doc)
    return path


def conflict_set(m: Map) -> set[tuple[frozenset[str], str, str]]:
    return {(frozenset(c.routes), c.priority, c.kind) for c in m.conflicts}


def test_ulm_lehr_round_trips_through_sumo_with_its_six_conflicts_right_of_way_and_centerlines(
    ulm_lehr, tmp_path
):
    network = export_network(ulm_lehr, tmp_path)
    back, report = import_network(network.net)
    assert sorted(back.route_ids) == sorted(ulm_lehr.route_ids)
    assert {a["id"]: a["rank"] for a in back.info()["arms"]} == {
        a["id"]: a["rank"] for a in ulm_lehr.info()["arms"]
    }
    assert len(back.conflicts) == 6
    assert conflict_set(back) == conflict_set(ulm_lehr)
    assert {r.id: r.turn for r in back.routes} == {r.id: r.turn for r in ulm_lehr.routes}
    assert report.agrees, report.lines()
    ox, oy = report.origin
    for r in ulm_lehr.route_ids:
        route = back.route(r)
        # the imported exit may run on straight past the original's end: compare where both are
        s = np.arange(route.s_min, min(route.s_max, ulm_lehr.route(r).s_max) - 20.0, 0.25)
        p = back.route_points(r, s)
        off = ulm_lehr.project_on_route(r, np.asarray(p["x"]) + ox, np.asarray(p["y"]) + oy)["offset"]
        assert np.max(np.abs(off)) < 0.3, (r, float(np.max(np.abs(off))))


@pytest.mark.parametrize("four_way", [False, True], ids=["T", "four-way"])
def test_a_hand_written_osm_junction_imports_through_netconvert_with_the_primary_road_as_major(
    tmp_path, four_way
):
    m, report = import_network(osm_file(tmp_path / "junction.osm", four_way))
    arms = {a["id"]: a["rank"] for a in m.info()["arms"]}
    assert arms == ({"E": "major", "W": "major", "S": "minor"} | ({"N": "minor"} if four_way else {}))
    assert len(m.route_ids) == (12 if four_way else 6)
    assert all(c.yielding.startswith(("S_", "N_")) or c.rule != "minor_yields_to_major" for c in m.conflicts)
    assert m.conflicts and report.junction == "2"
    straight = m.route("W_to_E")
    assert straight.turn == "follow_main_road" and straight.s_min <= -149.0
    assert [(lo, hi) for lo, hi, _ in straight.speed_limits] and max(
        v for *_, v in straight.speed_limits
    ) > 13.0


def test_each_lane_of_a_multi_lane_road_is_its_own_approach_with_its_own_routes(tmp_path):
    m, _ = import_network(osm_file(tmp_path / "junction.osm", four_way=False, primary_lanes=4))
    lanes = {r.id: r.lanes[0] for r in m.routes if r.from_arm == "E" and r.to_arm == "W"}
    assert sorted(lanes) == ["E_to_W_00", "E_to_W_11"] and len(set(lanes.values())) == 2
    assert {"E_in_0", "E_in_1"} <= set(m.lane_ids)


def test_a_hand_written_opendrive_junction_imports_through_netconvert(tmp_path):
    m, report = import_network(opendrive_file(tmp_path / "t.xodr"))
    assert len(m.route_ids) == 6 and len({r.from_arm for r in m.routes}) == 3
    assert len(m.conflicts) >= 3
    assert report.junction_type in ("priority", "right_before_left")


def test_the_junctions_a_file_offers_are_listed_with_their_arms(tmp_path):
    rows = list_junctions(osm_file(tmp_path / "junction.osm", four_way=True))
    assert rows == [
        {"junction": "2", "type": "priority", "arms": 4, "streets": ["Hauptstraße", "Nordweg", "Südweg"]}
    ]
    listed = {r["junction"]: r["arms"] for r in list_junctions(GAME / "bs3d" / "bs.net.xml")}
    assert listed["247378385"] == 3 and listed["269964106"] == 4 and min(listed.values()) >= 3
    done = subprocess.run(
        [sys.executable, "-m", "cimkit.cli", "map", "import", str(GAME / "bs3d" / "bs.net.xml"), "--list"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0 and "247378385\tpriority\t3 arms" in done.stdout
    assert f"{len(listed)} junctions an import can take" in done.stderr


def test_import_errors_name_the_problem(tmp_path):
    net = GAME / "DRT" / "osm.net.xml"
    with pytest.raises(MapError, match="unsignalized junctions; pick one with --junction"):
        import_network(net)
    with pytest.raises(MapError, match="no junction 'nowhere'"):
        import_network(net, "nowhere")
    signalized = GAME / "fkk_in" / "ingolstadt.net.xml.gz"
    with pytest.raises(MapError, match=r"is signalized .*unsignalized junctions only"):
        import_network(signalized, "gneJ21")
    with pytest.raises(MapError, match="not a SUMO network"):
        import_network(tmp_path / "junction.txt")
    bad = tmp_path / "bad.osm"
    bad.write_text("<osm><node id=")
    with pytest.raises(MapError, match="netconvert could not read"):
        import_network(bad)


@pytest.fixture(scope="module")
def real_maps():
    return {f"{f}#{j}": (import_network(GAME / f, j), arms) for f, j, arms in REAL_JUNCTIONS}


def test_real_osm_junctions_from_the_sumo_wheel_import_and_their_differences_from_sumo_are_reported(
    real_maps,
):
    for key, ((m, report), arms) in real_maps.items():
        assert len({r.from_arm for r in m.routes}) == arms, key
        assert len(m.route_ids) == arms * (arms - 1), key
        for a, b in report.only_cimkit + report.only_sumo:
            assert a in m.route_ids and b in m.route_ids
        # a pair SUMO calls foes and cimkit does not is the more serious miss: these have none
        assert not report.only_sumo, (key, report.lines())
        assert report.to_dict()["agrees_with_sumo"] == report.agrees
        for r in (
            m.routes
        ):  # room for the paper's slots (cut back where a turn was redrawn), turns a car can drive
            assert r.s_min <= -140.0
            curvature = np.abs(np.asarray(m.sample_route(r.id, 0.25)["curvature"]))
            assert 1 / curvature.max() > 1.5, (key, r.id)


def test_opt_and_rl_run_generated_scenarios_on_real_junctions_without_a_collision(real_maps, tmp_path):
    for key, ((m, _), _) in real_maps.items():
        path = tmp_path / f"{m.name}.json"
        m.save(path)
        ids = [s.id for s in scenarios.paper_set(m)][::40]
        config = EvalConfig(
            traffic=("full", "mixed"), planners=("opt", "rl"), scenarios=tuple(ids), map=str(path)
        )
        rows = load_rows(evaluate(config, tmp_path / m.name, workers=2, progress=False))
        assert len(rows) == 4 * len(ids)
        assert all(r["collisions"] == 0 for r in rows), (
            key,
            [r["scenario"] for r in rows if r["collisions"]],
        )
        assert sum(r["status"] == "ok" for r in rows) >= 0.9 * len(rows), key
    text = write_report(tmp_path / m.name).read_text()  # the report of the last: tables, no paper claims
    assert "### Criticality (table II)" in text and "## Fidelity to the paper" not in text


def test_the_cli_imports_a_map_generates_its_scenarios_and_runs_one_in_sumo(tmp_path):
    osm = osm_file(tmp_path / "junction.osm", four_way=True)
    cli = [sys.executable, "-m", "cimkit.cli"]
    done = subprocess.run(
        [*cli, "map", "import", str(osm), "-o", str(tmp_path / "j.json")], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout and (tmp_path / "j.import.json").exists()
    assert json.loads((tmp_path / "j.import.json").read_text())["junction"] == "2"
    out = tmp_path / "set.json"
    done = subprocess.run(
        [*cli, "scenarios", "generate", "--map", str(tmp_path / "j.json"), "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    items = json.loads(out.read_text())["scenarios"]
    assert len(items) == 480 and sum(s["id"].startswith("enum-") for s in items) == 280
    run = tmp_path / "run"
    done = subprocess.run(
        [
            *cli,
            "sumo",
            "--map",
            str(tmp_path / "j.json"),
            "--scenario",
            "rand-007",
            "--traffic",
            "mixed",
            "--planner",
            "opt",
            "-o",
            str(run),
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert (run / "map.json").exists() and "0 SUMO collisions" in done.stdout


def test_the_paper_set_on_ulm_lehr_is_unchanged_and_any_map_gets_one_of_the_same_kind(ulm_lehr, tmp_path):
    paper = scenarios.paper_set()
    assert len(paper) == 480 and sum(s.id.startswith("enum-") for s in paper) == 280
    assert scenarios.by_id("enum-279").vehicles == paper[279].vehicles
    m, _ = import_network(osm_file(tmp_path / "junction.osm", four_way=True))
    four = scenarios.paper_set(m)
    assert [s.id for s in four[:2]] == ["enum-000", "enum-001"] and len(four) == 480
    assert four == scenarios.paper_set(m)  # seeded: the same set every time
    assert all(len({v.route for v in s.vehicles}) >= 1 for s in four)
    with pytest.raises(scenarios.ScenarioError, match=r"enum-000\.\.enum-279"):
        scenarios.by_id("pilot-site", m)


@pytest.mark.parametrize("traffic", ["full", "hdv"])
def test_two_standing_vehicles_see_each_others_indicator_instead_of_waiting_for_ever(traffic):
    """At this four-way junction the two left turns NW->NE and SE->SW touch (cimkit's geometry):
    SE->SW yields; NW->NE yields to SE's straight on, which the vehicle there might take. Once
    both stand at the junction, each sees where the other goes, and NW->NE goes first."""
    m, _ = import_network(GAME / "DRT" / "osm.net.xml", "664166211")
    (c,) = [c for c in m.conflicts if set(c.routes) == {"NW_to_NE", "SE_to_SW"}]
    assert c.priority == "NW_to_NE"
    vehicles = tuple(
        scenarios.VehicleSpawn(k, r, 0, -65.0, 8.0) for k, r in enumerate(("NW_to_NE", "SE_to_SW"))
    )
    result = simulate(scenarios.Scenario("indicators", vehicles), traffic, m)
    assert result.outcome == "completed" and result.t_end < 60.0 and not result.collisions
    assert result.reached(0, 0.0) < result.reached(1, 0.0)
