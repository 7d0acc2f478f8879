"""`cimkit replay`: a run as one self-contained HTML file (checked in a real headless Chromium
where one is installed), and as an MCAP file read back with the `mcap` reader."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from cimkit import scenarios
from cimkit.planners import make_planner
from cimkit.plotting.mcap_file import write_mcap
from cimkit.plotting.replay import KIND_COLOR, browse_replay, find_browser, write_replay
from cimkit.simulation import SimResult, simulate

CHROMIUM = find_browser()


@pytest.fixture(scope="module")
def pilot_run(ulm_lehr, tmp_path_factory):
    result = simulate(scenarios.pilot_site(), "full", ulm_lehr, make_planner("opt", ulm_lehr))
    d = tmp_path_factory.mktemp("pilot-opt")
    result.save(d)
    return d, result


def figure_of(page: str) -> dict:
    found = re.search(r'<script id="figure" type="application/json">(.*?)</script>', page, re.S)
    assert found
    return json.loads(found.group(1).replace("<\\/", "</"))


def test_the_run_keeps_every_planner_cycle_and_its_maneuvers_on_disk(pilot_run):
    d, result = pilot_run
    assert len(result.cycles) > 50 and result.cycles[0]["t"] == 0.0
    assert any(m["waypoints"] for c in result.cycles for m in c["maneuvers"])
    assert SimResult.load(d).cycles == json.loads(json.dumps(result.cycles))


def test_the_replay_is_one_offline_file_under_5_mb_with_vehicles_maneuvers_speed_and_ttc(
    pilot_run, ulm_lehr, tmp_path
):
    _, result = pilot_run
    out = write_replay(result, ulm_lehr, tmp_path / "replay.html")
    page = out.read_text()
    assert out.stat().st_size < 5e6
    assert not re.search(r'<script[^>]+src=|<link[^>]+href="http', page), "the page must load nothing"
    fig = figure_of(page)
    names = {t.get("name") for t in fig["data"]}
    assert {"crossing zone", "merging zone", "stop line", "CAV", "lowest 2-D TTC", "PET"} <= names
    frames = fig["frames"]
    assert len(frames) == len(np.arange(0.0, result.t_end + 1e-9, 0.2))
    # every frame moves the boxes (one per vehicle), their labels and the waypoints
    assert all(len(f["data"]) == len(result.vehicles) + 2 for f in frames)
    middle = frames[len(frames) // 2]
    assert sum(1 for d in middle["data"][:3] if d["x"]) == 3
    waypoints = middle["data"][-1]
    assert waypoints["x"] and "within [" in waypoints["hovertext"][0]
    assert "before" in middle["layout"]["annotations"][0]["text"]
    assert len(fig["layout"]["sliders"][0]["steps"]) == len(frames)


def test_a_run_without_a_planner_replays_without_maneuvers(ulm_lehr, tmp_path):
    result = simulate(scenarios.by_id("rand-045"), "mixed", ulm_lehr)
    fig = figure_of(write_replay(result, ulm_lehr, tmp_path / "r.html").read_text())
    assert all(not f["data"][-1]["x"] for f in fig["frames"])
    assert {t["name"] for t in fig["data"] if t.get("showlegend", True)} >= {"CAV", "HDV"}


@pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium installed (scripts/test.sh installs Debian's where it can)"
)
def test_the_replay_opens_offline_in_headless_chromium_without_console_errors(pilot_run, ulm_lehr, tmp_path):
    _, result = pilot_run
    page_file = write_replay(result, ulm_lehr, tmp_path / "replay.html")
    shot = tmp_path / "replay.png"
    seen = browse_replay(page_file, shot, frame=40)
    assert seen["problems"] == []
    assert seen["frames"] == len(figure_of(page_file.read_text())["frames"]) and seen["slider"] == 40
    pixels = imread(shot)[..., :3]
    orange = np.array([int(KIND_COLOR[True][k : k + 2], 16) / 255 for k in (1, 3, 5)])
    assert np.sum(np.all(np.abs(pixels - orange) < 0.03, axis=-1)) > 200, "the CAVs' boxes are drawn"
    lane_grey = np.sum(np.all(np.abs(pixels - 0xD9 / 255) < 0.02, axis=-1))
    assert lane_grey > 5000, "the lanes are drawn"


def test_the_mcap_file_reads_back_with_foxglove_scenes_states_and_maneuvers(pilot_run, ulm_lehr, tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    _, result = pilot_run
    path = write_mcap(result, ulm_lehr, tmp_path / "run.mcap")
    steps = np.unique(result.record["t"])
    topics: dict[str, list] = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        schemas = {
            c.topic: reader.get_summary().schemas[c.schema_id].name
            for c in reader.get_summary().channels.values()
        }
        for schema, channel, message in reader.iter_messages():
            topics.setdefault(channel.topic, []).append((schema, message))
    assert schemas["/vehicles"] == schemas["/map"] == "foxglove.SceneUpdate"
    assert len(topics["/map"]) == 1 and len(topics["/vehicles"]) == len(steps)
    assert len(topics["/maneuvers"]) == len(result.cycles)
    decode = DecoderFactory().decoder_for("protobuf", topics["/vehicles"][0][0])
    first = decode(topics["/vehicles"][0][1].data)
    assert len(first.entities) == 3 and first.entities[0].cubes[0].size.x == pytest.approx(
        result.record["length"][0]
    )
    state = json.loads(topics["/vehicle_state"][-1][1].data)
    assert state["t"] == pytest.approx(steps[-1]) and {"route", "s", "speed", "kind"} <= set(
        state["vehicles"][0]
    )
    assert topics["/vehicles"][-1][1].log_time == round(steps[-1] * 1e9)


def test_the_cli_replays_a_run_folder_and_refuses_a_map_it_cannot_find(pilot_run, tmp_path):
    d, _ = pilot_run
    cli = [sys.executable, "-m", "cimkit.cli"]
    done = subprocess.run(
        [*cli, "replay", str(d), "-o", str(tmp_path / "r.html"), "--mcap", str(tmp_path / "r.mcap")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "r.html").stat().st_size > 1e6 and (tmp_path / "r.mcap").exists()
    meta = json.loads((d / "run.json").read_text())
    other = tmp_path / "other"
    shutil.copytree(d, other)
    (other / "run.json").write_text(json.dumps({**meta, "config": {**meta["config"], "map": "my-junction"}}))
    done = subprocess.run([*cli, "replay", str(other)], capture_output=True, text=True)
    assert done.returncode != 0 and "ran on map 'my-junction', which is not built in" in done.stderr
    assert not Path(other / "replay.html").exists()
