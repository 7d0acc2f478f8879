"""The experiment runner: a grid of traffic modes x planners x scenarios, run in parallel,
resumable, written as one results table.

Each finished run is appended at once to `journal.jsonl` in the output folder (one JSON line,
flushed and synced), so a killed evaluation loses nothing it finished: started again with the
same configuration it skips what the journal holds. At the end the journal becomes
`results.parquet` (one row per run, vehicle-level metrics as list columns) next to
`config.json` (the resolved configuration and the software versions).

Runs that fail (an exception, a timeout, a collision is *not* a failure but a result) are kept
with their reason; the report leaves their scenarios out of every configuration of that traffic
mode alike, as the paper does.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from cimkit import __version__
from cimkit.demand import Demand, demand_metrics, demand_scenario, free_flow_times, is_demand, run_config
from cimkit.errors import CimkitError
from cimkit.map import DEFAULT_MAP, Map
from cimkit.metrics import CRITICALITY_WINDOWS, criticality, efficiency, efficiency_columns
from cimkit.planners import PLANNERS, PlannerOptions, opened_planner
from cimkit.scenarios import SCENARIO_SET_VERSION, SlotLayout, Traffic, by_id, check_traffic, paper_set
from cimkit.simulation import SimConfig, SimResult, simulate

TRAFFIC_MODES = tuple(t.value for t in Traffic)
SIMULATORS = ("cimkit", "sumo")
"""cimkit's own simulator, or SUMO co-simulation (`cimkit.sumo`, the `sumo` extra)."""
CONTINUOUS_COLUMNS = (
    "flow_vehicle",
    "flow_kind",
    "flow_road",
    "flow_delay",
    "flow_stopped",
    "flow_served",
    "throughput",
    "pet_critical",
    "standstill",
)
"""The columns only continuous-traffic runs fill (`cimkit.demand.demand_metrics`)."""
JOURNAL = "journal.jsonl"
RESULTS = "results.parquet"
CONFIG = "config.json"
LOCK = "lock"


WRITE_UP = ("report/", "plotting/", "cli.py")
"""What reads results and makes nothing of them: left out of the fingerprint, so that a table or a
figure can be written again from finished runs."""


@functools.cache
def code_fingerprint() -> str:
    """A hash of the installed cimkit code that makes results (its Python files and compiled
    core, not `WRITE_UP`): results made by other code are not mixed into a resumed evaluation."""
    h = hashlib.sha256()
    root = Path(__file__).parent
    for f in sorted(root.rglob("*")):
        name = f.relative_to(root).as_posix()
        if f.is_file() and f.suffix in (".py", ".so", ".pyd", ".json") and not name.startswith(WRITE_UP):
            h.update(name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class EvalConfig:
    traffic: tuple[str, ...] = TRAFFIC_MODES
    planners: tuple[str, ...] = ("none",)
    """Planners for the automated modes; `none` is the NC baseline. HDV traffic has no planner."""
    scenarios: tuple[str, ...] = ()
    """Scenario ids; empty means the paper's 480. `demand-<veh/h>-<seed>` ids are continuous
    traffic of the shape `demand` gives (`cimkit.demand`)."""
    demand: Demand = field(default_factory=Demand)
    map: str = DEFAULT_MAP
    sim: SimConfig = field(default_factory=SimConfig)
    """Every run's settings (timeout, link, the CAVs' follow time and arrival gap), in either
    simulator."""
    planner_options: PlannerOptions = field(default_factory=PlannerOptions)
    """What the planners take (the `opt` margin, the `rl` policy, the service's endpoint)."""
    simulator: str = "cimkit"
    starts: SlotLayout = field(default_factory=SlotLayout)
    """Where the paper's scenarios start their vehicles (an assumption: the paper shows the start
    only as a picture; `cimkit study starts` measures how much it matters)."""
    criticality_window: str = CRITICALITY_WINDOWS[0]
    """Where criticality is measured: on the vehicles' evaluation segments (the paper's) or over
    the whole `run`."""
    scenario_set: str = SCENARIO_SET_VERSION
    cimkit: str = __version__
    code: str = field(default_factory=code_fingerprint)

    def __post_init__(self) -> None:
        if self.simulator not in SIMULATORS:
            raise CimkitError(f"unknown simulator '{self.simulator}' (known: {', '.join(SIMULATORS)})")
        for t in self.traffic:
            check_traffic(t)
        if self.criticality_window not in CRITICALITY_WINDOWS:
            known = " or ".join(CRITICALITY_WINDOWS)
            raise CimkitError(f"criticality window '{self.criticality_window}' is not {known}")
        unknown = [p for p in self.planners if p not in PLANNERS]
        if unknown:
            raise CimkitError(
                f"unknown planner(s) {', '.join(unknown)} (available: {', '.join(sorted(PLANNERS))})"
            )

    def options_for(self, planner: str) -> PlannerOptions:
        """The planner options of one planner: the safety margin is `opt`'s alone."""
        o = self.planner_options
        return o if planner == "opt" else replace(o, margin=0.0)

    def scenario_ids(self) -> list[str]:
        """The runs' scenarios: those given, else the paper's kind of set on the map."""
        return list(self.scenarios) or [s.id for s in paper_set(Map.open(self.map), self.starts)]

    def tasks(self) -> list[tuple[str, str, str]]:
        """(traffic, planner, scenario) for every run of the grid."""
        return list(self.iter_tasks())

    def iter_tasks(self) -> Iterator[tuple[str, str, str]]:
        """The grid's runs one by one (a large grid is never held as a list)."""
        scenarios = self.scenario_ids()
        for traffic in self.traffic:
            for p in ("none",) if traffic == "hdv" else self.planners:
                for s in scenarios:
                    yield traffic, p, s

    def n_tasks(self) -> int:
        n_planners = sum(1 if t == "hdv" else len(self.planners) for t in self.traffic)
        return n_planners * len(self.scenario_ids())

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> EvalConfig:
        """The config `to_json` wrote."""
        d: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(text).items()}
        d["sim"], d["planner_options"] = SimConfig(**d["sim"]), PlannerOptions(**d["planner_options"])
        d["starts"] = SlotLayout(**d.get("starts", {}))
        d["demand"] = Demand(**d.get("demand", {}))
        return cls(**d)


@dataclass
class _Worker:
    """Per-process state: the map and scenarios are built once per worker, not per run."""

    config: EvalConfig
    map: Map | None = None
    scenarios: dict[str, Any] = field(default_factory=dict)
    cosim: Any = None
    """The worker's SUMO co-simulation (its exported network), made on its first SUMO run."""
    free_flow: dict[tuple[str, str], float] | None = None
    """Travel times alone per (route, kind), made on the first continuous-traffic run."""

    def _simulate(
        self, scenario: Any, traffic: str, m: Map, planner: Any, sim: SimConfig
    ) -> tuple[SimResult, dict[str, Any]]:
        """One run in the configured simulator, and the columns only that simulator has."""
        if self.config.simulator == "cimkit":
            return simulate(scenario, traffic, m, planner, sim), {}
        from cimkit.sumo.cosim import Cosimulation, SumoConfig

        if self.cosim is None:
            self.cosim = Cosimulation(m)
        run = self.cosim.run(scenario, traffic, planner, SumoConfig(sim=sim))
        extra = {f"ssm_{k}": v for k, v in run.ssm.items()}
        pets = [[cimkit, ssm] for _, _, cimkit, ssm in run.crossing_pets(m)]
        return run.result, {**extra, "teleports": run.teleports, "crossing_pets": pets}

    def run(self, task: tuple[str, str, str]) -> dict[str, Any]:
        traffic, planner_name, scenario_id = task
        row: dict[str, Any] = {
            "traffic": traffic,
            "planner": planner_name,
            "scenario": scenario_id,
            "simulator": self.config.simulator,
        }
        try:
            if self.map is None:
                self.map = Map.open(self.config.map)
                self.scenarios = {s.id: s for s in paper_set(self.map, self.config.starts)}
            m = self.map
            sim, continuous = self.config.sim, is_demand(scenario_id)
            if continuous:
                scenario = demand_scenario(m, self.config.demand, scenario_id)
                sim = run_config(sim, self.config.demand)
            else:  # the paper's set is generated once per worker; other ids (pilot-site[-N]) by name
                scenario = self.scenarios.get(scenario_id) or by_id(scenario_id, m)
            with opened_planner(planner_name, m, self.config.options_for(planner_name)) as planner:
                started = time.perf_counter()
                r, extra = self._simulate(scenario, traffic, m, planner, sim)
            effs = efficiency(r, m)
            if continuous:  # a queue left at the end is a result of the demand, not a failed run
                if self.free_flow is None:
                    record = replace(self.config.sim, record=True)
                    self.free_flow = free_flow_times(m, lambda s, t: self._simulate(s, t, m, None, record)[0])
                extra.update(demand_metrics(r, scenario.with_traffic(traffic), m, self.free_flow))
            else:
                crit = criticality(r, m, self.config.criticality_window)
                extra.update(ttc_min=crit["ttc_min"], drac_max=crit["drac_max"], pet_min=crit["pet_min"])
            ok = r.outcome == "completed" or continuous
            row.update(
                status="ok" if ok else "failed",
                reason="" if ok else f"timeout after {sim.t_max:.0f} s",
                seconds=time.perf_counter() - started,
                t_end=r.t_end,
                n_vehicles=len(scenario.vehicles),
                collisions=len(r.collisions),
                collided=[list(c) for c in r.collisions],
                **efficiency_columns(effs),
                maneuvers=sum(1 for e in r.events if e[2] == "maneuver_received"),
                **extra,
            )
        except Exception as e:  # a failed run is a result to record, not a crash of the evaluation
            row.update(status="failed", reason=f"{type(e).__name__}: {e}")
        return row


_WORKER: _Worker | None = None


def _init_worker(config_json: str) -> None:
    global _WORKER
    _WORKER = _Worker(EvalConfig.from_json(config_json))


def _run_in_worker(task: tuple[str, str, str]) -> dict[str, Any]:
    assert _WORKER is not None
    return _WORKER.run(task)


def _iter_journal(path: Path) -> Iterator[dict[str, Any]]:
    """The journal's rows, read as they are needed, up to a line cut off by a kill."""
    if not path.exists():
        return
    with path.open("rb") as f:
        for line in f:
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                return  # a line cut off by a kill: that run is simply redone


def _journal_keys(path: Path) -> set[tuple[str, str, str]]:
    """The runs the journal holds; a cut-off last line is cut away, so that appending goes on
    from the last whole row."""
    done, whole = set(), 0
    if path.exists():
        with path.open("rb") as f:
            for line in f:
                try:
                    r = json.loads(line)
                except json.JSONDecodeError:
                    break
                done.add((r["traffic"], r["planner"], r["scenario"]))
                whole += len(line)
        if whole < path.stat().st_size:
            os.truncate(path, whole)
    return done


class Progress:
    """One line on stderr: runs done of all, rate, time elapsed and left. A timer redraws it every
    `interval` seconds whether or not a run finished (a terminal gets the line redrawn in place,
    a log a new line each time), so a long run never looks stuck."""

    def __init__(self, total: int, already: int, interval: float = 1.0) -> None:
        self.total, self.done, self.first = total, already, already
        self.started = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self.interval = interval
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._timer = threading.Thread(target=self._redraw_until_closed, daemon=True)

    def __enter__(self) -> Progress:
        self._draw()
        self._timer.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._timer.join()
        self._draw()
        if self.tty:
            sys.stderr.write("\n")
            sys.stderr.flush()

    def tick(self) -> None:
        with self._lock:
            self.done += 1

    def _redraw_until_closed(self) -> None:
        while not self._stop.wait(self.interval):
            self._draw()

    def line(self) -> str:
        with self._lock:
            done = self.done
        elapsed = time.perf_counter() - self.started
        rate = (done - self.first) / max(elapsed, 1e-9)
        left = f"{(self.total - done) / rate:4.0f} s left" if rate > 0 else "  ?  s left"
        width = 30
        bar = "=" * int(width * done / max(self.total, 1))
        return f"evaluate [{bar:<{width}}] {done}/{self.total} {rate:5.1f} runs/s, {elapsed:5.0f} s, {left}"

    def _draw(self) -> None:
        line = self.line()
        sys.stderr.write(f"\r{line}" if self.tty else f"{line}\n")
        sys.stderr.flush()


def _local(
    config: EvalConfig, tasks: Iterable[tuple[str, str, str]], workers: int
) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        w = _Worker(config)
        yield from (w.run(t) for t in tasks)
        return
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init_worker, initargs=(config.to_json(),)) as pool:
        yield from pool.imap_unordered(_run_in_worker, tasks, chunksize=4)


RAY_BATCH = 32
"""Runs per Ray call at most: enough that the call's overhead is small beside the runs'."""
RAY_BATCHES_PER_ACTOR = 16
"""A smaller grid gets smaller batches, at least this many per actor: runs of very different
lengths (continuous traffic at 300 and at 1,500 veh/h) then spread over the actors instead of
leaving one with a long last batch."""
RAY_IN_FLIGHT = 2
"""Batches each actor holds: one running, one waiting, so it never idles between calls."""


def ray_scheduler(
    tasks: Iterable[Any], actors: list[Any], batch: int = RAY_BATCH, in_flight: int = RAY_IN_FLIGHT
) -> Iterator[Any]:
    """Streams `actor.run.remote(batch)` results over warm actors, at most `in_flight` batches per
    actor out at a time; `tasks` is read as batches are sent, so a million tasks never sit in
    memory, nor their results (the caller writes each away as it comes)."""
    import itertools

    import ray

    source = iter(tasks)
    out: dict[Any, Any] = {}

    def send(actor: Any) -> None:
        chunk = list(itertools.islice(source, batch))
        if chunk:
            out[actor.run.remote(chunk)] = actor

    for actor in actors:
        for _ in range(in_flight):
            send(actor)
    while out:
        (ready,), _ = ray.wait(list(out), num_returns=1)
        actor = out.pop(ready)
        send(actor)
        yield from ray.get(ready)


class _RayWorker:
    """A Ray actor: one warm `_Worker` (map, scenarios, planners' models loaded once) for every
    batch it is given."""

    def __init__(self, config_json: str) -> None:
        self.worker = _Worker(EvalConfig.from_json(config_json))

    def run(self, batch: list[tuple[str, str, str]]) -> list[dict[str, Any]]:
        return [self.worker.run(t) for t in batch]


def _ray(
    config: EvalConfig,
    tasks: Iterable[tuple[str, str, str]],
    count: int,
    address: str | None,
    workers: int | None,
) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise CimkitError("the ray executor needs Ray: pip install 'cimkit[ray]'") from None
    ray.init(address=address, ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)
    n = workers or max(int(ray.cluster_resources().get("CPU", 1)), 1)
    actor = ray.remote(num_cpus=1)(_RayWorker)
    actors = [actor.remote(config.to_json()) for _ in range(n)]
    batch = max(1, min(RAY_BATCH, count // (RAY_BATCHES_PER_ACTOR * n)))
    try:
        yield from ray_scheduler(tasks, actors, batch)
    finally:
        for a in actors:
            ray.kill(a)  # type: ignore[arg-type]


@contextlib.contextmanager
def _holding(d: Path) -> Iterator[None]:
    """Holds the results folder for this process, as a database holds its files: a second
    evaluation on it is refused, naming the process that has it. The operating system lets go of
    the lock when the process ends, however it ends (a kill included), so it never goes stale."""
    import fcntl

    with (d / LOCK).open("a+") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            raise CimkitError(
                f"{d} is in use by {holder}: wait for that evaluation to end, or use another folder"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(f"process {os.getpid()} (cimkit evaluate, started {time.strftime('%Y-%m-%d %H:%M:%S')})\n")
        f.flush()
        try:
            yield
        finally:
            f.truncate(0)


def evaluate(
    config: EvalConfig,
    out: str | Path,
    workers: int | None = None,
    executor: str = "local",
    address: str | None = None,
    progress: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> Path:
    """Runs the grid into `out`, continuing an interrupted run of the same configuration. While it
    runs it holds `out`: a second evaluation on the same folder is refused."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    with _holding(d):
        return _evaluate_into(d, config, workers, executor, address, progress, on_row)


def _evaluate_into(
    d: Path,
    config: EvalConfig,
    workers: int | None,
    executor: str,
    address: str | None,
    progress: bool,
    on_row: Callable[[dict[str, Any]], None] | None,
) -> Path:
    cfg_path = d / CONFIG
    if cfg_path.exists():
        try:
            old = json.loads(cfg_path.read_text())
        except json.JSONDecodeError:
            raise CimkitError(f"{cfg_path}: not valid JSON; remove the folder to start afresh") from None
        new = json.loads(config.to_json())
        if old.get("code") != new["code"] and {**old, "code": None} == {**new, "code": None}:
            raise CimkitError(f"{d} holds results made by other cimkit code; use another folder or remove it")
        if old != new:
            raise CimkitError(f"{d} holds results of another configuration; use another folder or remove it")
    else:
        cfg_path.write_text(config.to_json() + "\n")
    journal = d / JOURNAL
    done = _journal_keys(journal)
    total = config.n_tasks()
    if len(done) < total:
        todo = (t for t in config.iter_tasks() if t not in done)
        if executor == "local":
            rows: Iterable[dict[str, Any]] = _local(config, todo, workers or os.cpu_count() or 1)
        elif executor == "ray":
            rows = _ray(config, todo, total - len(done), address, workers)
        else:
            raise CimkitError(f"unknown executor '{executor}' (local, ray)")
        bar = Progress(total, len(done)) if progress else None
        with journal.open("a") as f, bar or contextlib.nullcontext():
            for row in rows:
                f.write(json.dumps(row) + "\n")
                f.flush()
                os.fsync(f.fileno())
                if bar:
                    bar.tick()
                if on_row:
                    on_row(row)
    write_results(d)
    return d / RESULTS


def _results_schema() -> Any:
    import pyarrow as pa

    f, i, text, flag = pa.float64(), pa.int64(), pa.string(), pa.bool_()
    scalars = {k: text for k in ("traffic", "planner", "scenario", "simulator", "status", "reason")}
    scalars |= {
        k: f for k in ("seconds", "t_end", "ttc_min", "drac_max", "pet_min", "throughput", "standstill")
    }
    scalars |= {k: f for k in ("ssm_ttc_min", "ssm_drac_max", "ssm_pet_min")}
    scalars |= {k: i for k in ("n_vehicles", "collisions", "maneuvers", "teleports", "pet_critical")}
    lists = {k: pa.list_(i) for k in ("order", "vehicle", "flow_vehicle")}
    lists |= {k: pa.list_(text) for k in ("route", "road", "kind", "flow_kind", "flow_road")}
    lists |= {k: pa.list_(f) for k in ("duration", "avg_speed", "flow_delay")}
    lists |= {k: pa.list_(flag) for k in ("stopped", "flow_stopped", "flow_served")}
    lists |= {k: pa.list_(pa.list_(f)) for k in ("crossing_pets", "collided")}
    return pa.schema([*scalars.items(), *lists.items()]), set(lists)


RESULTS_PART = 5000
"""Rows per Parquet row group: the results are written part by part, never held whole."""


def write_results(d: Path) -> Path:
    """The journal as `results.parquet`, written a row group at a time."""
    import itertools

    import pyarrow as pa
    import pyarrow.parquet as pq

    schema, lists = _results_schema()
    rows = _iter_journal(d / JOURNAL)
    with pq.ParquetWriter(d / RESULTS, schema) as out:
        while part := list(itertools.islice(rows, RESULTS_PART)):
            cols = {k: [r.get(k, [] if k in lists else None) for r in part] for k in schema.names}
            out.write_table(pa.table(cols, schema=schema))
    return d / RESULTS
