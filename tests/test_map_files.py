"""Broken map files: one clear line naming the problem, a non-zero exit, never a traceback."""

import json
import subprocess
import sys

import pytest

import cimkit


def good_spec() -> dict:
    return json.loads(cimkit.Map.builtin().to_json())


def broken(kind: str) -> str:
    spec = good_spec()
    lane = spec["lanes"][0]
    match kind:
        case "unknown lane":
            spec["routes"][0]["lanes"][1] = "NO_SUCH_LANE"
        case "gap":
            spec["routes"][0]["lanes"] = [
                spec["routes"][0]["lanes"][0],
                spec["routes"][2]["lanes"][1],
                spec["routes"][0]["lanes"][2],
            ]
        case "non-finite":
            return json.dumps(spec).replace(str(lane["points"][2][0]), "NaN", 1)
        case "zero length":
            lane["points"] = [lane["points"][0], lane["points"][0]]
        case "speed":
            lane["speed_limit"] = 0
        case "version":
            spec["version"] = 99
        case "syntax":
            return json.dumps(spec)[:-20]
    return json.dumps(spec)


CASES = {
    "unknown lane": "unknown lane 'NO_SUCH_LANE'",
    "gap": "has a gap of",
    "non-finite": "not valid JSON|non-finite",
    "zero length": "coincide|zero length",
    "speed": "speed limit must be > 0",
    "version": "version 99 is not supported",
    "syntax": "not valid JSON",
}


@pytest.mark.parametrize("kind", CASES)
def test_a_broken_map_raises_map_error_naming_the_problem(kind):
    with pytest.raises(cimkit.MapError, match=CASES[kind]):
        cimkit.Map.from_json(broken(kind))


@pytest.mark.parametrize("kind", CASES)
def test_the_cli_prints_one_error_line_and_exits_non_zero(tmp_path, kind):
    path = tmp_path / "bad.json"
    path.write_text(broken(kind))
    r = subprocess.run(
        [sys.executable, "-m", "cimkit.cli", "map", "info", "--map", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cimkit: error: ") and str(path) in lines[0], r.stderr


def test_a_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(cimkit.MapError, match="cannot read map file"):
        cimkit.Map.load(tmp_path / "nope.json")
