"""The experiment runner and the report, as a user runs them."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

import cimkit
from cimkit import evaluation as E
from cimkit import report as R
from cimkit.simulation import SimConfig

SOME = ("enum-000", "enum-036", "enum-100", "rand-003", "rand-045", "pilot-site")


def small(**kw):
    return E.EvalConfig(scenarios=SOME, **kw)


def test_a_grid_runs_into_one_results_table(tmp_path):
    path = E.evaluate(small(), tmp_path, workers=1, progress=False)
    rows = R.load_rows(path)
    assert {(r["traffic"], r["planner"]) for r in rows} == {
        ("hdv", "none"),
        ("full", "none"),
        ("mixed", "none"),
    }
    assert len(rows) == 3 * len(SOME) and all(r["status"] == "ok" for r in rows)
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["scenarios"] == list(SOME) and cfg["cimkit"] == cimkit.__version__


def _rows_by_key(rows):
    return {
        (r["traffic"], r["planner"], r["scenario"]): {k: v for k, v in r.items() if k != "seconds"}
        for r in rows
    }


MANY = tuple(f"enum-{k:03d}" for k in range(0, 280, 7))  # 40 scenarios, 120 runs: a few seconds


def _evaluate_many(out: Path) -> list[str]:
    """`cimkit evaluate` of MANY into `out`, in one worker, as a user starts it."""
    return [
        sys.executable,
        "-m",
        "cimkit.cli",
        "evaluate",
        "-o",
        str(out),
        "--workers",
        "1",
        "--scenario",
        *MANY,
    ]


def test_killing_the_evaluation_half_way_and_restarting_gives_the_same_results(tmp_path):
    config = E.EvalConfig(scenarios=MANY)
    reference = _rows_by_key(R.load_rows(E.evaluate(config, tmp_path / "ref", workers=1, progress=False)))
    out = tmp_path / "killed"
    proc = subprocess.Popen(_evaluate_many(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    journal = out / E.JOURNAL
    deadline = time.time() + 60
    while time.time() < deadline and (not journal.exists() or len(journal.read_text().splitlines()) < 10):
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = [json.loads(line) for line in journal.read_text().splitlines() if line.endswith("}")]
    assert 10 <= len(finished) < len(config.tasks()), "killed half way"
    seen = []
    E.evaluate(config, out, workers=1, progress=False, on_row=seen.append)
    redone = {(r["traffic"], r["planner"], r["scenario"]) for r in seen}
    assert not redone & {(r["traffic"], r["planner"], r["scenario"]) for r in finished}, (
        "nothing finished is recomputed"
    )
    assert len(redone) == len(config.tasks()) - len(finished)
    assert _rows_by_key(R.load_rows(out)) == reference


def test_a_second_evaluation_on_a_folder_in_use_is_refused_naming_the_first(tmp_path):
    out = tmp_path / "busy"
    cmd = _evaluate_many(out)
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not (out / E.JOURNAL).exists():
            time.sleep(0.01)
        assert first.poll() is None, "the first evaluation is still running"
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert second.returncode == 2
        assert f"in use by process {first.pid} (cimkit evaluate" in second.stderr
    finally:
        first.kill()
        first.wait()
    # Killed, the first lets go of the folder: the next evaluation resumes it.
    E.evaluate(E.EvalConfig(scenarios=MANY), out, workers=1, progress=False)
    assert len(R.load_rows(out)) == len(E.EvalConfig(scenarios=MANY).tasks())


def test_another_configuration_in_the_same_folder_is_refused(tmp_path):
    E.evaluate(small(traffic=("hdv",)), tmp_path, workers=1, progress=False)
    with pytest.raises(cimkit.CimkitError, match="another configuration"):
        E.evaluate(small(traffic=("full",)), tmp_path, workers=1, progress=False)


def test_results_of_other_code_are_not_resumed(tmp_path):
    E.evaluate(small(traffic=("hdv",)), tmp_path, workers=1, progress=False)
    cfg = json.loads((tmp_path / E.CONFIG).read_text())
    assert cfg["code"] == E.code_fingerprint()
    (tmp_path / E.CONFIG).write_text(json.dumps({**cfg, "code": "0123456789abcdef"}))
    with pytest.raises(cimkit.CimkitError, match="made by other cimkit code"):
        E.evaluate(small(traffic=("hdv",)), tmp_path, workers=1, progress=False)


def test_bad_configurations_and_results_name_the_problem(tmp_path):
    with pytest.raises(cimkit.CimkitError, match="unknown planner"):
        E.EvalConfig(planners=("magic",))
    with pytest.raises(cimkit.CimkitError, match="unknown traffic"):
        E.EvalConfig(traffic=("rush-hour",))
    (tmp_path / "results.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(cimkit.CimkitError, match="not a readable results table"):
        R.load_rows(tmp_path)
    (tmp_path / "config.json").write_text("{broken")
    with pytest.raises(cimkit.CimkitError, match="not valid JSON"):
        E.evaluate(small(), tmp_path, workers=1, progress=False)
    r = subprocess.run(
        [sys.executable, "-m", "cimkit.cli", "report", str(tmp_path)], capture_output=True, text=True
    )
    assert (
        r.returncode == 2
        and r.stderr.startswith("cimkit: error: ")
        and len(r.stderr.strip().splitlines()) == 1
    )


def test_a_failed_run_is_recorded_with_its_reason_and_left_out_of_the_report(tmp_path):
    path = E.evaluate(small(sim=SimConfig(t_max=3.0)), tmp_path, workers=1, progress=False)
    rows = R.load_rows(path)
    assert all(r["status"] == "failed" and "timeout" in r["reason"] for r in rows)
    text = R.report(tmp_path).read_text()
    assert f"Left out in every configuration: {len(SOME)} scenario(s)" in text


def test_the_report_has_every_panel_and_table_with_the_papers_numbers(tmp_path):
    E.evaluate(small(), tmp_path, workers=2, progress=False)
    path = R.report(tmp_path)
    text = path.read_text()
    for mode in ("full", "mixed"):
        png = tmp_path / f"efficiency-{mode}.png"
        assert png.read_bytes()[:4] == b"\x89PNG" and f"({png.name})" in text
    assert "table II" in text and "table III" in text
    assert "(4.5)" in text and "(3.2)" in text, "the paper's NC values beside ours"
    assert "Starts: the first slot 65 m before the entry, then every 15 m" in text
    assert "human drivers: predictive" in text and "criticality on the evaluation segments" in text
    assert "| HDV |" in text


def test_the_ray_executor_gives_the_local_results_or_names_its_extra(tmp_path):
    config = E.EvalConfig(scenarios=SOME[:2], traffic=("full",))
    try:
        import ray  # noqa: F401
    except ImportError:
        with pytest.raises(cimkit.CimkitError, match=r"cimkit\[ray\]"):
            E.evaluate(config, tmp_path, executor="ray", progress=False)
        return
    via_ray = R.load_rows(E.evaluate(config, tmp_path / "ray", executor="ray", progress=False))
    local = R.load_rows(E.evaluate(config, tmp_path / "local", workers=1, progress=False))
    assert _rows_by_key(via_ray) == _rows_by_key(local)


def test_the_progress_line_is_redrawn_on_a_timer_even_while_no_run_finishes(capsys):
    with E.Progress(total=10, already=2, interval=0.05) as bar:
        time.sleep(0.32)  # no run finishes meanwhile
        bar.tick()
        time.sleep(0.12)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) >= 6, lines
    assert lines[0].startswith("evaluate [") and "2/10" in lines[0] and "? " in lines[0]
    assert "3/10" in lines[-1] and "runs/s" in lines[-1] and "s left" in lines[-1]


def test_the_margin_study_writes_its_figure_and_one_row_per_margin_and_traffic(tmp_path):
    from cimkit.report.studies import margin_sweep

    md = margin_sweep(
        tmp_path, margins=(0.0, 2.0), workers=1, progress=False, scenarios=("enum-010", "rand-003")
    )
    text = md.read_text()
    assert (tmp_path / "margin.png").exists() and "![margin sweep](margin.png)" in text
    rows = [line for line in text.splitlines() if line.startswith(("| full |", "| mixed |"))]
    assert len(rows) == 4 and rows[0].startswith("| full | 0 |") and rows[-1].startswith("| mixed | 2 |")
    assert json.loads((tmp_path / "margin-2" / "config.json").read_text())["planner_options"]["margin"] == 2.0


def test_the_report_tests_the_papers_claims_against_the_results_and_the_pilot_study(tmp_path):
    """The fidelity table: one row per claim of sections V and VI, its numbers taken from the
    results (here a small grid) and from a pilot-site study, holds or not."""
    from cimkit.report.fidelity import claims
    from cimkit.report.studies import pilot_site_study

    grid = E.EvalConfig(traffic=("hdv", "full", "mixed"), planners=("none", "opt", "rl"), scenarios=SOME)
    rows = R.load_rows(E.evaluate(grid, tmp_path / "ev", workers=1, progress=False))
    pilot = pilot_site_study(tmp_path / "pilot", {"baseline": 2, "opt": 2, "rl": 2})
    summary = json.loads(pilot.read_text())
    assert set(summary["median_gain"]) == {"opt", "rl"} and (tmp_path / "pilot" / "pilot-site.png").exists()
    found = claims(rows, summary)
    assert all(c.holds is not None for c in found), [c for c in found if c.holds is None]
    nc = {r["scenario"]: r["order"] for r in rows if r["traffic"] == "full" and r["planner"] == "none"}
    opt = [r for r in rows if r["traffic"] == "full" and r["planner"] == "opt"]
    share = 100.0 * sum(r["order"] != nc[r["scenario"]] for r in opt) / len(opt)
    (majority,) = [c for c in found if "vast majority" in c.says]
    assert majority.ours.startswith(f"Opt {share:.0f} %")
    speed = next(c for c in found if "mean speed" in c.says)
    assert f"opt {summary['mean_speed']['opt']:.1f}" in speed.ours

    # Table III's p_DRAC as the paper prints it: Opt above NC, RL (printed below NC) near NC.
    def table_iii_drac(drac: dict[str, float]) -> bool | None:
        changed = [
            {**r, "drac_max": drac[r["planner"]]} if r["traffic"] == "mixed" and r["planner"] in drac else r
            for r in rows
        ]
        (c,) = [
            c
            for c in claims(changed, summary)
            if c.section == "V-B, table III" and "than NC (p_DRAC)" in c.says
        ]
        assert "as printed: Opt > NC and RL within 5 points of NC" in c.says
        return c.holds

    assert table_iii_drac({"none": 0.0, "opt": 5.0, "rl": 0.0}) is True
    assert table_iii_drac({"none": 0.0, "opt": 5.0, "rl": 5.0}) is False, "RL far above NC"
    assert table_iii_drac({"none": 0.0, "opt": 0.0, "rl": 0.0}) is False, "Opt not above NC"
    (duration,) = [c for c in found if c.says == "the cooperation leads to a reduction in median duration"]
    assert "per scenario; pooled per vehicle" in duration.ours
    md = R.report(tmp_path / "ev", tmp_path / "rep", pilot=pilot).read_text()
    table = md[md.index("## Fidelity to the paper") :]
    assert table.count("\n| V") >= 15 and "| VI-B |" in table


def test_the_docs_fidelity_table_is_generated_and_its_count_is_the_tables():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "evaluation.md").read_text()
    begin = doc.index("<!-- fidelity table: generated by scripts/docs_fidelity.py")
    block = doc[begin : doc.index("<!-- end of the generated fidelity table -->")]
    rows = [line for line in block.splitlines() if line.startswith("| V")]
    held = sum(line.endswith("| yes |") for line in rows)
    assert f"\n{held} of the {len(rows)} rows hold.\n" in block


def test_an_evaluation_records_its_starts_and_where_it_measures_criticality(tmp_path):
    from cimkit.scenarios import SlotLayout

    layout = SlotLayout(first_slot=70.0, slot_spacing=20.0)
    cfg = E.EvalConfig(traffic=("full",), scenarios=("enum-010",), starts=layout, criticality_window="run")
    assert E.EvalConfig.from_json(cfg.to_json()) == cfg
    rows = R.load_rows(E.evaluate(cfg, tmp_path / "run", workers=1, progress=False))
    on_segments = R.load_rows(
        E.evaluate(replace(cfg, criticality_window="segments"), tmp_path / "seg", workers=1, progress=False)
    )
    # The start 70 m out and 20 m apart: a follower far back is more than its segment away.
    assert rows[0]["drac_max"] >= on_segments[0]["drac_max"]
    assert rows[0]["order"] == on_segments[0]["order"]
    with pytest.raises(cimkit.CimkitError, match="criticality window 'all'"):
        E.EvalConfig(criticality_window="all")


def test_the_starts_study_writes_its_figure_and_a_row_per_layout(tmp_path):
    from cimkit.report.starts import starts_sweep

    md = starts_sweep(
        tmp_path, (60.0, 65.0), (15.0, 20.0), workers=1, progress=False, scenarios=("enum-010",)
    )
    text = md.read_text()
    assert (tmp_path / "starts.png").read_bytes()[:4] == b"\x89PNG" and "![starts](starts.png)" in text
    rows = [line for line in text.splitlines() if line.startswith("| 6")]
    assert [r.split(" | ")[:2] for r in rows] == [["| 60", "15"], ["| 65", "15"], ["| 65", "20"]]
    spawns = json.loads((tmp_path / "first-60-spacing-15" / "config.json").read_text())["starts"]
    assert spawns["first_slot"] == 60.0


def test_the_ablation_runs_each_change_alone_and_all_and_writes_its_table_into_a_doc(tmp_path):
    from cimkit.report.ablation import BEGIN, END, ablation, variants

    doc = tmp_path / "doc.md"
    doc.write_text(f"before\n{BEGIN}\nSTALE TABLE\n{END}\nafter\n")
    md = ablation(
        tmp_path / "ab",
        workers=1,
        progress=False,
        scenarios=("enum-010",),
        docs=doc,
        pilot_drives={"baseline": 1, "opt": 1, "rl": 1},
    )
    table = md.read_text()
    assert [v.name for v in variants()] == [
        "none",
        "closure alone",
        "segments alone",
        "calibrated alone",
        "predictive alone",
        "all",
    ]
    header = "| none | closure alone | segments alone | calibrated alone | predictive alone | all |"
    assert f"| § | the paper says {header}" in table
    assert "rows that hold" in table and table.count("\n| V") >= 20
    text = doc.read_text()
    assert text.startswith("before\n") and text.endswith("after\n") and "STALE TABLE" not in text
    cfg = json.loads((tmp_path / "ab" / "none" / "config.json").read_text())
    assert cfg["planner_options"]["closure"] is False and cfg["criticality_window"] == "run"
    assert cfg["planner_options"]["driver_model"] == "class-weighted"
    assert cfg["sim"]["human_driver"] == "gap-acceptance"
    all_on = json.loads((tmp_path / "ab" / "all" / "config.json").read_text())
    assert all_on["sim"]["human_driver"] == "predictive" and all_on["planner_options"]["closure"] is True


def test_the_report_names_the_human_drivers_that_made_its_results():
    from cimkit.report.document import assumptions

    gap = assumptions({"sim": {"human_driver": "gap-acceptance"}})
    assert "human drivers: gap acceptance (HCM 7th ed. critical gaps" in gap
    predictive = assumptions({"sim": {"human_driver": "predictive", "human_margin": 0.5}})
    assert "human drivers: predictive" in predictive and "0.5 s" in predictive
    assert "gap acceptance" in assumptions({}), "results from before the setting: the first drivers"
