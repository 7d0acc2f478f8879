"""The edge service (`cimkit serve`): one core site (`_core.EdgeSite`: messages decoded, the
environment model kept, the planner run, maneuvers encoded) per configured site, behind zenoh.
Real-time sites plan every period on the wall clock and publish; lock-step sites plan on a
simulator's cycle queries."""

from __future__ import annotations

import json
import os
import re
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from cimkit import _core
from cimkit.errors import CimkitError, ConfigError
from cimkit.map import Map
from cimkit.service.config import PERIODS, ServiceConfig, SiteConfig
from cimkit.service.wire import key, session

SETTLE = 0.5
"""[s] a service that connects to routers waits before it asks who serves its sites."""
LOG_INTERVAL = 10.0
"""[s] between the service's lines about dropped messages."""


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def wall_ms() -> int:
    """The wall clock [ms]: a real-time site's clock."""
    return int(time.time() * 1000)


def _new_core(s: SiteConfig) -> _core.EdgeSite:
    return _core.EdgeSite(s.id, Map.open(s.map)._inner, s.planner, reference=s.reference)


@dataclass
class _Site:
    config: SiteConfig
    core: _core.EdgeSite
    lock: threading.Lock = field(default_factory=threading.Lock)


def openmetrics(sites: dict[int, _Site]) -> str:
    """The sites' counts in the OpenMetrics text format (what Prometheus scrapes)."""
    stats = {}
    for sid, site in sites.items():
        with site.lock:
            stats[sid] = site.core.stats
    lines = []

    def family(name: str, kind: str, help_: str, samples: Sequence[tuple[str, float]]) -> None:
        lines.extend([f"# TYPE cimkit_site_{name} {kind}", f"# HELP cimkit_site_{name} {help_}"])
        suffix = "_total" if kind == "counter" else ""
        lines.extend(f"cimkit_site_{name}{suffix}{{{labels}}} {value}" for labels, value in samples)

    for name, help_ in (
        ("messages_in", "Messages taken off the wire."),
        ("messages_out", "Maneuver messages sent."),
        ("cycles", "Planning cycles run."),
        ("forgotten", "Road users forgotten after the retention."),
    ):
        family(name, "counter", help_, [(f'site="{sid}"', s[name]) for sid, s in stats.items()])  # type: ignore[literal-required]
    family(
        "known",
        "gauge",
        "Road users the site holds.",
        [(f'site="{sid}"', s["known"]) for sid, s in stats.items()],
    )
    dropped = [
        (f'site="{sid}",reason="{r}"', n) for sid, s in stats.items() for r, n in sorted(s["dropped"].items())
    ]
    family("dropped", "counter", "Messages dropped, by reason.", dropped)
    planning = [
        (f'site="{sid}",quantile="{q}"', s[f"planning_{k}"])  # type: ignore[literal-required]
        for sid, s in stats.items()
        for q, k in (("0.5", "p50"), ("0.99", "p99"), ("1", "max"))
        if s[f"planning_{k}"] is not None  # type: ignore[literal-required]
    ]
    family("planning_seconds", "gauge", "Planning time over the last 1,000 cycles [s].", planning)
    return "\n".join([*lines, "# EOF", ""])


class _Metrics(ThreadingHTTPServer):
    daemon_threads = True
    sites: dict[int, _Site]


class _MetricsHandler(BaseHTTPRequestHandler):
    server: _Metrics

    def do_GET(self) -> None:
        if self.path.split("?", 1)[0] != "/metrics":
            self.send_error(404, "the metrics are at /metrics")
            return
        body = openmetrics(self.server.sites).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/openmetrics-text; version=1.0.0; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format: str, *args: Any) -> None:  # a scrape every few seconds: no log line
        return


def _serve_metrics(address: tuple[str, int], sites: dict[int, _Site]) -> _Metrics:
    """The sites' counts at http://HOST:PORT/metrics, served from a thread."""
    try:
        server = _Metrics(address, _MetricsHandler)
    except OSError as e:
        raise ConfigError(f"[metrics] cannot listen on {address[0]}:{address[1]}: {e.strerror}") from None
    server.sites = sites
    threading.Thread(target=server.serve_forever, name="metrics", daemon=True).start()
    return server


class EdgeService:
    """The service: one `_core.EdgeSite` per configured site behind zenoh, and optionally their
    counts as OpenMetrics over HTTP."""

    def __init__(self, config: ServiceConfig) -> None:
        self.config = config
        self.sites = {s.id: _Site(s, _new_core(s)) for s in config.sites}
        access = config.access.rules(tuple(s.id for s in config.sites)) if config.access else None
        self._session = session(config.mode, config.listen, config.connect, config.tls, access)
        self._declared: list[Any] = []
        self._stop = threading.Event()
        self._metrics: _Metrics | None = None
        try:  # what is refused after the session opened closes it again
            self._claim_sites()
            if config.metrics is not None:
                self._metrics = _serve_metrics(config.metrics, self.sites)
        except ConfigError:
            self.close()
            raise
        for site in self.sites.values():
            self._declare(site)

    def _claim_sites(self) -> None:
        """Refuses a site another service within reach already serves (its zenoh liveliness
        token, `cimkit/site/<id>/service/<host>-<pid>`), then holds a token for each own one."""
        if self.config.connect:
            time.sleep(SETTLE)  # let the routers tell us who else is there
        me = re.sub(r"[^A-Za-z0-9._-]", "_", f"{socket.gethostname()}-{os.getpid()}")
        for sid in self.sites:
            replies = self._session.liveliness().get(key(sid, "service", "*"), timeout=1.0)
            others = [str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok is not None]
            if others:
                raise ConfigError(
                    f"site {sid} is already served by {others[0]} within reach: stop that one first"
                )
        for sid in self.sites:
            self._declared.append(self._session.liveliness().declare_token(key(sid, "service", me)))

    def _declare(self, site: _Site) -> None:
        sid, z = site.config.id, self._session

        def receive(sample: Any) -> None:  # a live word: the site's clock is the wall clock
            with site.lock:
                site.core.receive(sample.payload.to_bytes(), wall_ms())

        def receive_own(sample: Any) -> None:  # on a station's own key: it speaks for itself only
            station = str(sample.key_expr).rsplit("/", 1)[-1]
            with site.lock:
                if station.isdigit():
                    site.core.receive(sample.payload.to_bytes(), wall_ms(), int(station))
                else:
                    site.core.receive(sample.payload.to_bytes(), wall_ms())

        def receive_etsi(sample: Any) -> None:  # a CPM, UPER without GeoNetworking
            with site.lock:
                site.core.receive_etsi(sample.payload.to_bytes(), wall_ms())

        def cycle(query: Any) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            t_ms = query.parameters.get("t_ms")
            # A lock-step cycle runs on its own time: the simulator's clock, not the wall's.
            now = int(t_ms) if t_ms and t_ms.isdigit() else None
            with site.lock:
                if query.parameters.get("reset") == "1":  # a new simulation run: a fresh planner
                    site.core = _new_core(site.config)
                try:
                    for m in _core.edge_unframe(payload):
                        site.core.receive(m, wall_ms() if now is None else now)
                except CimkitError:
                    site.core.receive(payload, wall_ms())  # counted as malformed
                # The cycle's messages are the whole picture at t: plan on them alone (no road
                # user who has left lingers as a ghost for stale_after).
                out = site.core.plan(now, 0.0) if now is not None else []
            query.reply(key(sid, "cycle"), _core.edge_frame([m for _, m in out]))

        def info(query: Any) -> None:
            period, latency = PERIODS[site.config.planner]
            with site.lock:
                latest = site.core.latest_ms
            body = {"site": sid, "planner": site.config.planner, "period": period, "latency": latency}
            body["latest_ms"] = latest
            query.reply(key(sid, "info"), json.dumps(body))

        def stats(query: Any) -> None:
            with site.lock:
                body = site.core.stats  # strict JSON: a quantile before the first cycle is null
            query.reply(key(sid, "stats"), json.dumps(body, allow_nan=False))

        self._declared += [
            z.declare_subscriber(key(sid, "status", "*"), receive_own),
            z.declare_subscriber(key(sid, "perception", "*"), receive),
            z.declare_subscriber(key(sid, "etsi", "cam", "*"), receive_own),
            z.declare_subscriber(key(sid, "etsi", "cpm", "*"), receive_etsi),
            z.declare_queryable(key(sid, "cycle"), cycle),
            z.declare_queryable(key(sid, "info"), info),
            z.declare_queryable(key(sid, "stats"), stats),
        ]

    def run(
        self,
        duration: float | None = None,
        log: Callable[[str], None] | None = None,
        log_interval: float = LOG_INTERVAL,
    ) -> None:
        """Serves until stopped (or for `duration` seconds): real-time sites plan every period.
        Every `log_interval` seconds one line per site that dropped messages says how many, by
        reason (to `log`, default stderr): a flood of garbage is a line, not a line a message."""
        started = time.monotonic()
        next_plan = {sid: started for sid in self.sites}
        next_log, logged = started + log_interval, {sid: dict[str, int]() for sid in self.sites}
        while not self._stop.is_set() and (duration is None or time.monotonic() - started < duration):
            now = time.monotonic()
            if now >= next_log:
                for line in self._dropped_lines(logged, log_interval):
                    (log or _stderr)(line)
                next_log += log_interval
            for sid, site in self.sites.items():
                if site.config.realtime and now >= next_plan[sid]:
                    with site.lock:
                        out = site.core.plan(wall_ms())
                    for station, m in out:
                        self._session.put(key(sid, "maneuver", station), m)
                    next_plan[sid] += PERIODS[site.config.planner][0]
            self._stop.wait(0.01)

    def _dropped_lines(self, logged: dict[int, dict[str, int]], interval: float) -> list[str]:
        """Per site, what it dropped since the last call (updating `logged`)."""
        lines = []
        for sid, site in self.sites.items():
            with site.lock:
                dropped = dict(site.core.stats["dropped"])
            new = {r: n - logged[sid].get(r, 0) for r, n in dropped.items() if n > logged[sid].get(r, 0)}
            logged[sid] = dropped
            if new:
                counts = ", ".join(f"{n} {r}" for r, n in sorted(new.items()))
                lines.append(f"site {sid}: dropped in the last {interval:g} s: {counts}")
        return lines

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self.stop()
        if self._metrics is not None:
            self._metrics.shutdown()
            self._metrics.server_close()
        for d in self._declared:
            d.undeclare()
        self._session.close()
