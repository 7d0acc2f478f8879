"""The map commands as a user runs them."""

import csv
import io
import json
import subprocess
import sys

import numpy as np


def cimkit(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cimkit.cli", *args], capture_output=True, text=True, check=True
    )


def test_map_info_json_lists_routes_conflicts_and_speed_limits():
    info = json.loads(cimkit("map", "info", "--json").stdout)
    assert len(info["routes"]) == 6 and len(info["conflicts"]) == 6
    c = next(c for c in info["conflicts"] if set(c["routes"]) == {"N_to_E", "E_to_W"})
    assert c["kind"] == "crossing" and c["yielding"] == "E_to_W" and c["priority"] == "N_to_E"
    assert all(z["s"][0] < z["s"][1] for z in c["zones"])


def test_map_sample_csv_starts_each_route_at_s_zero_on_its_entry():
    rows = list(csv.DictReader(io.StringIO(cimkit("map", "sample", "--step", "0.5", "--csv").stdout)))
    assert set(rows[0]) == {"route", "s", "x", "y", "heading", "curvature", "speed_limit"}
    by_route: dict[str, list[float]] = {}
    for r in rows:
        by_route.setdefault(r["route"], []).append(float(r["s"]))
    for s in by_route.values():
        s_arr = np.array(s)
        assert s_arr[0] < -150 and s_arr[-1] > 100
        assert np.isclose(s_arr, 0.0, atol=0.25).any()
        assert np.allclose(np.diff(s_arr)[:-1], 0.5)


def test_map_show_writes_a_png(tmp_path):
    out = tmp_path / "m.png"
    cimkit("map", "show", "-o", str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 50_000


def test_map_generate_writes_a_loadable_map(tmp_path):
    out = tmp_path / "t.json"
    cimkit(
        "map",
        "generate",
        "--arm",
        "A:0:major:13.9",
        "--arm",
        "B:180:major:13.9",
        "--arm",
        "C:270:minor:8.3",
        "-o",
        str(out),
    )
    info = json.loads(cimkit("map", "info", "--json", "--map", str(out)).stdout)
    assert len(info["conflicts"]) == 6


def _generated_map(folder) -> str:
    arms = ["--arm", "A:0:major:13.9", "--arm", "B:180:major:13.9", "--arm", "C:270:minor:8.3"]
    cimkit("map", "generate", *arms, "-o", str(folder / "t.json"))
    return "t.json"


def _scenario(folder, map_field: str | None) -> str:
    doc = {"format": "cimkit-scenario", "version": 1, "id": "on-t", "seed": 1}
    if map_field:
        doc["map"] = map_field
    doc["vehicles"] = [
        {"id": 0, "route": "C_to_A", "slot": 0, "kind": "cav"},
        {"id": 1, "route": "A_to_B", "slot": 0, "kind": "cav"},
        {"id": 2, "route": "B_to_C", "slot": 1, "kind": "cav"},
    ]
    path = folder / f"scenario-{map_field or 'none'}.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_a_scenario_on_a_generated_map_runs_from_the_cli_with_and_without_a_planner(tmp_path):
    (tmp_path / "maps").mkdir()
    _generated_map(tmp_path / "maps")
    # The scenario file names its map relative to itself...
    named = _scenario(tmp_path / "maps", "t.json")
    # ...or names none, and --map gives it.
    unnamed = _scenario(tmp_path, None)
    runs = [
        (named, [], "none"),
        (named, [], "opt"),
        (unnamed, ["--map", str(tmp_path / "maps" / "t.json")], "none"),
        (unnamed, ["--map", str(tmp_path / "maps" / "t.json")], "opt"),
    ]
    for scenario, extra, planner in runs:
        out = tmp_path / f"run-{planner}-{len(extra)}"
        p = cimkit("simulate", "--scenario", scenario, *extra, "--planner", planner, "-o", str(out))
        assert "completed" in p.stdout and "3/3 vehicles left, 0 collisions" in p.stdout, p.stdout
        assert json.loads((out / "run.json").read_text())["config"]["map"] == "generated"


def test_a_scenario_naming_an_unknown_route_names_the_map_it_was_read_against(tmp_path):
    unnamed = _scenario(tmp_path, None)
    p = subprocess.run(
        [sys.executable, "-m", "cimkit.cli", "simulate", "--scenario", unnamed],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "unknown route 'C_to_A' (map ulm-lehr has" in p.stderr
