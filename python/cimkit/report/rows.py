"""The results table as the report reads it: rows by traffic mode and configuration, the
scenarios left out, per-vehicle figures; the helpers every part of the report shares."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from cimkit.errors import CimkitError
from cimkit.evaluation import RESULTS

NAMES = {"none": "NC", "opt": "Opt", "rl": "RL"}
REQUIRED = {
    "traffic",
    "planner",
    "scenario",
    "status",
    "order",
    "vehicle",
    "road",
    "duration",
    "stopped",
    "ttc_min",
    "drac_max",
    "pet_min",
}


def load_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results table (a results.parquet file or the folder holding it)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = Path(path)
    if p.is_dir():
        p = p / RESULTS
    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowInvalid) as e:
        raise CimkitError(f"{p}: not a readable results table: {e}") from None
    missing = REQUIRED - set(table.column_names)
    if missing:
        raise CimkitError(f"{p}: results table lacks column(s) {', '.join(sorted(missing))}")
    rows: list[dict[str, Any]] = table.to_pylist()
    return rows


def label(row: dict[str, Any]) -> str:
    return "HDV" if row["traffic"] == "hdv" else NAMES.get(row["planner"], row["planner"])


def per_vehicle(row: dict[str, Any]) -> dict[int, tuple[str, float, bool]]:
    return {
        v: (road, d, st)
        for v, road, d, st in zip(row["vehicle"], row["road"], row["duration"], row["stopped"], strict=True)
    }


def mode_rows(rows: list[dict[str, Any]], mode: str) -> tuple[dict[str, dict[str, dict[str, Any]]], set[str]]:
    """Runs of one traffic mode (plus HDV) by configuration label and scenario, and the excluded
    scenarios (a failed run in this mode or in HDV traffic)."""
    runs: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    failed: set[str] = set()
    for r in rows:
        if r["traffic"] not in (mode, "hdv"):
            continue
        if r["status"] != "ok":
            failed.add(r["scenario"])
        runs[label(r)][r["scenario"]] = r
    return runs, failed


def median(values: list[float]) -> float:
    """The median, NaN for no values."""
    return float(np.median(values)) if values else float("nan")


def finite(rows: list[dict[str, Any]], key: str) -> list[float]:
    """The finite values of `key` over `rows`."""
    return [r[key] for r in rows if r.get(key) is not None and np.isfinite(r[key])]
