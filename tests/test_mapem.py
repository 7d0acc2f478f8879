"""`cimkit map export --mapem` and `cimkit map import FILE.mapem`: the junction as the standard's
MAP extended message and back, through the CLI a user runs (crates/cimkit-edge/tests/etsi.rs
checks the centerlines to the centimetre)."""

import json
import subprocess
import sys
from pathlib import Path

from cimkit import Map


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cimkit.cli", *args], cwd=cwd, capture_output=True, text=True, timeout=120
    )


def test_the_cli_writes_ulm_lehr_as_a_mapem_and_reads_it_back_with_its_conflicts(tmp_path):
    p = _cli("map", "export", "--mapem", "-o", "ul.mapem", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "ul.mapem").read_bytes()[:2] == bytes([2, 5])  # ItsPduHeader: version 2, MAPEM
    p = _cli("map", "import", "ul.mapem", "-o", "back.json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    original, back = Map.builtin("ulm-lehr"), Map.load(tmp_path / "back.json")

    def conflicts(m: Map) -> list[tuple[tuple[str, ...], str, str]]:
        return sorted((tuple(sorted(c.routes)), c.kind, c.yielding) for c in m.conflicts)

    assert back.route_ids == original.route_ids
    assert conflicts(back) == conflicts(original)
    assert back.georeference is not None and back.georeference["epsg"] == 32632


def test_a_map_without_a_georeference_needs_a_reference_for_a_mapem(tmp_path):
    spec = Map.builtin("ulm-lehr").to_json()
    no_geo = json.loads(spec)
    del no_geo["georeference"]
    (tmp_path / "m.json").write_text(json.dumps(no_geo))
    p = _cli("map", "export", "--mapem", "--map", "m.json", cwd=tmp_path)
    assert p.returncode != 0 and "no georeference" in p.stderr, p.stderr
    p = _cli("map", "export", "--mapem", "--map", "m.json", "--reference", "48.42,9.95", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    p = _cli("map", "import", "ulm-lehr.mapem", "--reference", "48.42,9.95", "-o", "b.json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert Map.load(tmp_path / "b.json").georeference is None
