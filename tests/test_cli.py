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
