"""The learned driver model: the core evaluates the PyTorch networks exactly, gap decisions come
out of trajectories, the inD loader reads the format, and training runs from the command line."""

import json

import numpy as np
import pytest

from cimkit import _core, cli
from cimkit.driver_model import ACC_INPUTS, GAP_INPUTS, builtin, gap_data, ind, load
from cimkit.errors import ModelError
from cimkit.simulation import SimResult

torch = pytest.importorskip("torch")
from cimkit.driver_model import nets  # noqa: E402  (needs torch)

MODEL = _core.DriverModel


def test_the_core_computes_what_pytorch_computes(tmp_path):
    torch.manual_seed(3)
    acc, gap = nets.make_mlp(ACC_INPUTS), nets.make_mlp(GAP_INPUTS)
    path = tmp_path / "m.json"
    path.write_text(nets.model_json(acc, gap, {"note": "random weights"}))
    core = load(str(path))
    rng = np.random.default_rng(0)
    obs = (rng.normal(size=(500, len(ACC_INPUTS))) * [40, 8, 3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 60, 8]).astype(
        np.float32
    )
    with torch.no_grad():
        expected = acc(torch.from_numpy(obs)).numpy().clip(*nets.ACCEL_RANGE)
        gobs = (rng.normal(size=(500, 4)) * [20, 5, 5, 30]).astype(np.float32)
        gexpected = gap(torch.from_numpy(gobs)).numpy()
    np.testing.assert_allclose(core.accel(obs), expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(core.gap_logit(gobs), gexpected, rtol=1e-5, atol=1e-5)
    # And the file reads back into the same networks.
    acc2, _, notes = nets.read_model(path)
    assert notes == {"note": "random weights"}
    with torch.no_grad():
        np.testing.assert_array_equal(acc2(torch.from_numpy(obs)).numpy(), acc(torch.from_numpy(obs)).numpy())


def test_the_shipped_model_is_the_trained_one():
    m = builtin()
    assert m.accel_range == nets.ACCEL_RANGE
    # Free road at 5 m/s below an 8.3 m/s limit: it speeds up; at 8 m/s towards a stop 15 m and
    # 8 m ahead: it brakes, harder when closer.
    free = [[100, 5, 8.33, 0, 0, 0, 0, 0, 0, 150, 8.33]]
    stop = [[d + 2, 8, 8.33, 0, 0, 0, 0, 0, 0, d, 0] for d in (15, 8)]
    a = m.accel(np.array(free + stop, np.float32))
    assert a[0] > 0.5 and a[1] < -1.0 and a[2] < a[1], a


def test_malformed_model_files_are_refused_with_the_reason():
    with pytest.raises(ModelError, match="not a driver model"):
        MODEL.from_json("{")
    torch.manual_seed(0)
    text = nets.model_json(nets.make_mlp(ACC_INPUTS), nets.make_mlp(GAP_INPUTS), {})
    with pytest.raises(ModelError, match="gap: inputs"):
        MODEL.from_json(text.replace('"d_target"', '"d_goal"'))
    spec = json.loads(text)
    spec["acc"]["layers"][0]["weight"][0] = spec["acc"]["layers"][0]["weight"][0][:3]
    with pytest.raises(ModelError, match="ragged"):
        MODEL.from_json(json.dumps(spec))


def _pair(ulm_lehr, t_minor_extra: float) -> list[gap_data.Trajectory]:
    """A W->E car (yields at the merge) and an N->E car; the minor one is `t_minor_extra` s late."""
    t = np.arange(0, 20, 0.05)
    minor = gap_data.Trajectory(0, "W_to_E", t, -60 + 8 * (t - t_minor_extra), np.full(len(t), 8.0))
    major = gap_data.Trajectory(1, "N_to_E", t, -60 + 8 * t, np.full(len(t), 8.0))
    return [minor, major]


def test_gap_decisions_come_out_of_trajectories_with_the_cores_features(ulm_lehr):
    zone = next(c for c in ulm_lehr.conflicts if set(c.routes) == {"W_to_E", "N_to_E"})
    z = {x.route: x.s for x in zone.zones}
    first = gap_data.gap_samples(_pair(ulm_lehr, -3.0), ulm_lehr)  # minor well ahead: goes first
    later = gap_data.gap_samples(_pair(ulm_lehr, 3.0), ulm_lehr)  # minor behind: goes after
    assert len(first) and len(later)
    assert first.went_first.all() and not later.went_first.any()
    # Features: distance to the (padded) end of its zone, both speeds, the other's distance to its stop line.
    x = first.x[0]
    s_minor = z["W_to_E"][1] + _core.ZONE_PAD - x[0]
    assert z["W_to_E"][0] - _core.ZONE_PAD - _core.COMMIT_RANGE <= s_minor < z["W_to_E"][0]
    assert x[1] == pytest.approx(8.0) and x[2] == pytest.approx(8.0)
    # Samples of one pair share an id, so training can hold out whole decisions.
    assert len(set(first.pair)) == 1


def _write_ind(d, ulm_lehr, bad_row: str | None = None):
    """A two-track recording in the inD format: a car along N->E and a pedestrian."""
    d.mkdir(exist_ok=True)
    (d / "07_recordingMeta.csv").write_text(
        "recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,numVehicles,"
        "numVRUs,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter\n"
        "7,2,25,50.0,monday,8,10.0,2,1,1,50.7,6.0,293487.5,5629619.2,0.0127\n"
    )
    (d / "07_tracksMeta.csv").write_text(
        "recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class\n"
        "7,0,0,249,250,1.8,4.5,car\n7,1,0,49,50,0.0,0.0,pedestrian\n"
    )
    s = -60 + 8 * np.arange(250) / 25
    p = ulm_lehr.route_points("N_to_E", s)
    rows = [
        f"7,0,{k},{k},{p['x'][k] - 10:.3f},{p['y'][k] + 5:.3f},{np.degrees(p['heading'][k]):.3f},1.8,4.5,"
        f"{8 * np.cos(p['heading'][k]):.4f},{8 * np.sin(p['heading'][k]):.4f},0,0,8,0,0,0"
        for k in range(250)
    ]
    rows += [f"7,1,{k},{k},300.0,{k * 0.05:.2f},90.0,0,0,0,1.2,0,0,1.2,0,0,0" for k in range(50)]
    if bad_row:
        rows.append(bad_row)
    (d / "07_tracks.csv").write_text(
        "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,xVelocity,yVelocity,"
        "xAcceleration,yAcceleration,lonVelocity,latVelocity,lonAcceleration,latAcceleration\n"
        + "\n".join(rows)
        + "\n"
    )


def test_the_ind_loader_reads_the_format_and_places_tracks_on_a_map(tmp_path, ulm_lehr):
    _write_ind(tmp_path, ulm_lehr)
    rec = ind.load_recording(tmp_path, "07")
    assert rec.frame_rate == 25 and rec.speed_limit == pytest.approx(50 / 3.6)
    assert [t.kind for t in rec.tracks] == ["car", "pedestrian"] and len(rec.vehicles()) == 1
    car = rec.vehicles()[0]
    assert car.speed == pytest.approx(np.full(250, 8.0), abs=1e-3)
    assert np.all(np.abs(car.heading) <= np.pi + 1e-9), "degrees become radians"
    (traj,) = ind.on_map(rec, ulm_lehr, offset=(10.0, -5.0))
    assert traj.route == "N_to_E" and traj.t[-1] == pytest.approx(249 / 25)
    np.testing.assert_allclose(traj.s, -60 + 8 * traj.t, atol=0.05)
    assert ind.on_map(rec, ulm_lehr) == [], "without the offset the track lies off every route"


def test_bad_ind_files_name_the_file_line_and_column(tmp_path, ulm_lehr):
    _write_ind(tmp_path, ulm_lehr, bad_row="7,0,250,250,abc,0,0,1.8,4.5,0,0,0,0,0,0,0,0")
    with pytest.raises(ind.IndFormatError, match=r"07_tracks.csv:302: xCenter is not a number"):
        ind.load_recording(tmp_path, "07")
    with pytest.raises(ind.IndFormatError, match="no such file"):
        ind.load_recording(tmp_path, "08")
    meta = tmp_path / "07_tracksMeta.csv"
    meta.write_text(meta.read_text().replace("class", "kind"))
    with pytest.raises(ind.IndFormatError, match="missing column"):
        ind.load_recording(tmp_path, "07")


def test_gap_decisions_of_simulated_humans(ulm_lehr):
    from cimkit.driver_model.training import hdv_runs

    runs = hdv_runs(ulm_lehr, 6, seed=1)
    assert all(isinstance(r, SimResult) and r.outcome == "completed" for r in runs)
    samples = gap_data.GapSamples.concat(
        [gap_data.gap_samples(gap_data.trajectories(r), ulm_lehr) for r in runs]
    )
    assert len(samples) > 50 and 0 < samples.went_first.mean() < 1, "both decisions occur"


def test_train_driver_model_runs_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "dm"
    assert cli.main(["train", "driver-model", "--quick", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "gap accuracy" in printed and "trajectory error" in printed
    report = json.loads((out / "report.json").read_text())
    assert 0 <= report["gap"]["accuracy"] <= 1 and report["trajectory_10s"]["vehicles"] > 0
    assert (out / "learning-curve.png").stat().st_size > 0
    assert (out / "reliability.png").read_bytes()[:4] == b"\x89PNG"
    assert report["gap"]["class_weights"] is False and "bins" in report["gap"]["reliability"]
    model = load(str(out / "driver-model.json"))
    assert model.accel(np.zeros((1, len(ACC_INPUTS)), np.float32)).shape == (1,)


def test_reliability_says_how_well_probabilities_match_how_often_drivers_go():
    from cimkit.driver_model.training import reliability

    rng = np.random.default_rng(0)
    p = rng.uniform(0, 1, 20_000)
    calibrated = reliability(p, rng.uniform(0, 1, p.size) < p)
    assert calibrated["expected_calibration_error"] < 0.02
    assert len(calibrated["bins"]) == 10 and sum(b["samples"] for b in calibrated["bins"]) == p.size
    # Saying "go" three times as often as drivers go is far off, and the shares say so.
    overconfident = reliability(np.full(1000, 0.6), np.arange(1000) < 200)
    assert abs(overconfident["expected_calibration_error"] - 0.4) < 1e-9
    assert (overconfident["share_predicted_go"], overconfident["share_went"]) == (1.0, 0.2)


def test_the_shipped_mlp_gap_is_calibrated_and_the_class_weighted_one_is_kept_apart(ulm_lehr):
    """The shipped MLP_gap says "go" about as often as the simulated drivers go; the model
    shipped before it (classes weighed equally) says it far more often."""
    from cimkit.driver_model.training import hdv_runs, reliability

    samples = gap_data.GapSamples.concat(
        [gap_data.gap_samples(gap_data.trajectories(r), ulm_lehr) for r in hdv_runs(ulm_lehr, 6, 777_000)]
    )
    went = samples.went_first

    def share_said_go(m: _core.DriverModel) -> float:
        prob = 1.0 / (1.0 + np.exp(-m.gap_logit(samples.x)))
        return float(reliability(prob, went)["mean_probability"])

    shipped, before = share_said_go(builtin()), share_said_go(_core.DriverModel.class_weighted())
    assert abs(shipped - went.mean()) < 0.08, (shipped, went.mean())
    assert before > went.mean() + 0.08, (before, went.mean())
