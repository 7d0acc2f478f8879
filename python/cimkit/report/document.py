"""The evaluation report (`cimkit report`): report.md with the fidelity table, the panels of
figures 5 and 6 and tables II and III, and with SUMO's results the two simulators side by
side."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cimkit.errors import CimkitError
from cimkit.evaluation import CONFIG
from cimkit.map import DEFAULT_MAP
from cimkit.report.fidelity import fidelity_table
from cimkit.report.figures import criticality_table, panels, side_by_side
from cimkit.report.rows import load_rows, mode_rows
from cimkit.scenarios import SlotLayout

HUMAN_DRIVER_TEXT = {
    "predictive": "predictive (each step the most progressing motion that keeps a margin of {margin:g} s on"
    " average to what it predicts of the others, the paper's kind) with the occlusion crawl",
    "gap-acceptance": "gap acceptance (HCM 7th ed. critical gaps, 4.1-6.4 s, with a 1 s safety time) with the"
    " occlusion crawl",
}
"""The simulated human drivers by model (`SimConfig.human_driver`; the paper's are DeepSIL's learned
trajectory prediction)."""


def human_drivers(sim: dict[str, Any]) -> str:
    """The human drivers a run's settings (`SimConfig` as a dict; missing: before the setting
    existed, the gap-acceptance drivers) made."""
    model = sim.get("human_driver", "gap-acceptance")
    return HUMAN_DRIVER_TEXT[model].format(margin=sim.get("human_margin", 1.0))


def assumptions(config: dict[str, Any]) -> str:
    """What the results rest on beyond the paper's words, in one sentence: the starts, the human
    drivers, the planners' driver model, where criticality is measured."""
    starts = config.get("starts", {})
    options = config.get("planner_options", {})
    model = options.get("driver_model") or "the shipped one (MLP_gap calibrated)"
    default = SlotLayout()
    first, spacing = (
        starts.get("first_slot", default.first_slot),
        starts.get("slot_spacing", default.slot_spacing),
    )
    window = "the whole run" if config.get("criticality_window") == "run" else "the evaluation segments"
    return (
        f"Starts: the first slot {first:g} m before the entry, then every {spacing:g} m, at"
        f" {starts.get('initial_speed', default.initial_speed):g} m/s (an assumption: `cimkit study starts`);"
        f" human drivers: {human_drivers(config.get('sim', {}))}; the planners' driver model: {model};"
        f" criticality on {window}."
    )


def write_between(path: str | Path, begin: str, end: str, content: str) -> None:
    """Replaces what lies between the markers `begin` and `end` (each on its own line) in a
    Markdown file with `content`: a generated block in a hand-written page."""
    doc = Path(path)
    text = doc.read_text()
    if begin not in text or end not in text.split(begin, 1)[1]:
        raise CimkitError(f"{doc}: no block between '{begin}' and '{end}' to write into")
    head, rest = text.split(begin, 1)
    tail = rest.split(end, 1)[1]
    doc.write_text(f"{head}{begin}\n{content.rstrip()}\n{end}{tail}")


def report(
    results: str | Path,
    out: str | Path | None = None,
    sumo: str | Path | None = None,
    pilot: str | Path | None = None,
    replays: Sequence[str | Path] = (),
) -> Path:
    """Writes report.md and its figures next to the results (or into `out`): the fidelity table
    (the paper's claims against ours; with `pilot`, a pilot-site study's `pilot.json`, its
    section VI rows too), then the panels and tables; with `sumo`, the results of the same grid
    in SUMO (`cimkit evaluate --simulator sumo`) side by side; `replays` (`cimkit replay` files
    of example runs) are linked at the end."""
    src = Path(results)
    rows = load_rows(src)
    folder = src if src.is_dir() else src.parent
    d = Path(out) if out else folder
    d.mkdir(parents=True, exist_ok=True)
    config = (folder / CONFIG).read_text() if (folder / CONFIG).exists() else "{}"
    parts = [
        "# cimkit evaluation report",
        "",
        f"{len(rows)} runs from `{src}`. {assumptions(json.loads(config))} Configuration:",
        "",
        "```json",
        config.strip(),
        "```",
        "",
    ]
    map_name = json.loads(config).get("map", DEFAULT_MAP)
    if Path(map_name).stem == DEFAULT_MAP:
        parts += [
            "## Fidelity to the paper",
            "",
            "Every claim of the paper's sections V and VI that these results can test: the paper's words"
            " and number, ours, and whether it holds (docs/evaluation.md says why where it does not).",
            "",
            fidelity_table(rows, json.loads(Path(pilot).read_text()) if pilot else None),
            "",
        ]
    else:  # the paper's claims are about its junction: on another map they test nothing
        parts += [f"Map `{map_name}`: the paper's claims are about its junction, so no fidelity table.", ""]
    for mode in ("full", "mixed"):
        runs, excluded = mode_rows(rows, mode)
        if mode not in {r["traffic"] for r in rows}:
            continue
        failed = sorted(excluded)
        parts += [f"## {'Fully automated' if mode == 'full' else 'Mixed'} traffic", ""]
        parts.append(
            f"Left out in every configuration: {len(failed)} scenario(s) with a failed run"
            + (f" ({', '.join(failed[:10])}{'...' if len(failed) > 10 else ''})" if failed else "")
            + "."
        )
        parts.append("")
        if "NC" in runs:
            fig, summary = panels(runs, excluded, mode, d / f"efficiency-{mode}.png")
            parts += [f"![efficiency, {mode}]({fig.name})", "", f"Crossing order against NC: {summary}.", ""]
        parts += [
            f"### Criticality ({'table II' if mode == 'full' else 'table III'})",
            "",
            criticality_table(runs, excluded, mode),
            "",
        ]
    if sumo is not None:
        parts += side_by_side(rows, load_rows(sumo), d)
    if replays:
        parts += [
            "## Example runs",
            "",
            "Each opens in a browser, offline: map, vehicles, maneuvers, speed, TTC / PET.",
            "",
        ]
        for r in map(Path, replays):
            link = os.path.relpath(r.resolve(), d.resolve())
            parts.append(f"- [{r.parent.name}]({link})")
        parts.append("")
    path = d / "report.md"
    path.write_text("\n".join(parts))
    return path
