"""The edge service on the network: zenoh carries the messages of `cimkit-edge-v1.asn` (encoded
and planned in the core, `_core.EdgeSite`) between the service, the site's perception and its
CAVs. Key expressions, per site and station:

- `cimkit/site/<site>/status/<station>`: a vehicle's status (vehicle -> service);
- `cimkit/site/<site>/perception/<sender>`: perceived objects (infrastructure -> service);
- `cimkit/site/<site>/maneuver/<station>`: a maneuver for one CAV (service -> vehicle), sent
  every planning period in real-time mode;
- `cimkit/site/<site>/cycle?t_ms=<t>`: lock-step: a query carrying one cycle's messages
  (framed), answered with that cycle's maneuvers (framed), planned at site time t;
- `cimkit/site/<site>/info` and `.../stats`: the site's planner, period and latency; its counts.

Peer to peer on one machine (`listen` on one side, `connect` on the other, multicast scouting
off), or through a zenoh router across machines (both `connect` to it).
"""

from __future__ import annotations

import json
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cimkit import _core
from cimkit.edge.maneuver import Maneuver, Waypoint
from cimkit.edge.model import EnvironmentModel
from cimkit.errors import CimkitError, ConfigError
from cimkit.map import Map
from cimkit.planners import opt, rl

PERIODS = {"opt": (opt.PERIOD, opt.LATENCY), "rl": (rl.PERIOD, rl.LATENCY)}
"""(period, fixed latency) [s] of each planner, the in-process planners' own."""
CYCLE_TIMEOUT = 10.0
"""[s] a lock-step client waits for a cycle's answer before it counts the service as gone."""
PERCEPTION_SENDER = 900
"""Sender id of the simulator's stand-in for the site's perception."""


def _zenoh() -> Any:
    try:
        import zenoh
    except ImportError:
        raise CimkitError("the edge service needs zenoh: pip install 'cimkit[edge]'") from None
    return zenoh


def key(site: int, *parts: object) -> str:
    return "/".join(["cimkit", "site", str(site), *map(str, parts)])


@dataclass(frozen=True)
class SiteConfig:
    id: int
    map: str = "ulm-lehr"
    planner: str = "opt"
    realtime: bool = False
    """Plan every period on the wall clock and publish the maneuvers (else: on lock-step queries)."""

    def __post_init__(self) -> None:
        if not 0 <= self.id <= 65535:
            raise ConfigError(f"site id {self.id} is outside 0..65535")
        if self.planner not in PERIODS:
            raise ConfigError(f"site {self.id}: unknown planner '{self.planner}' (opt, rl)")


@dataclass(frozen=True)
class Tls:
    """Mutual TLS from a site CA (`scripts/site-ca.sh`): this side's certificate and key, and
    the CA every peer's certificate must be signed by. Endpoints are then `tls/<host>:<port>`."""

    ca: str
    cert: str
    key: str

    def __post_init__(self) -> None:
        for name in ("ca", "cert", "key"):
            if not Path(getattr(self, name)).is_file():
                raise ConfigError(f"tls {name}: no file at {getattr(self, name)}")


@dataclass(frozen=True)
class Access:
    """Who may say what, by the common name of the peer's site certificate (with `[tls]`):
    `station-<id>` for each id in `stations` may publish only its own status and hear only its
    own maneuvers; the names in `perception` may publish perceived objects; those in
    `simulators` may run lock-step cycles. Everything else is refused (zenoh's access control)."""

    stations: tuple[int, ...] = ()
    perception: tuple[str, ...] = ()
    simulators: tuple[str, ...] = ()

    def rules(self, sites: tuple[int, ...]) -> dict[str, Any]:
        """zenoh's `access_control` configuration for these sites."""
        rules, subjects, policies = [], [], []

        def allow(rule: str, messages: list[str], flows: list[str], keys: list[str]) -> str:
            rules.append(
                {"id": rule, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": keys}
            )
            return rule

        def grant(name: str, granted: list[str]) -> None:
            subjects.append({"id": name, "cert_common_names": [name]})
            policies.append({"rules": granted, "subjects": [name]})

        for sid in self.stations:
            granted = []
            for s in sites:
                granted += [
                    allow(f"s{s}-status-{sid}", ["put"], ["ingress"], [key(s, "status", sid)]),
                    allow(
                        f"s{s}-status-route-{sid}",
                        ["declare_subscriber"],
                        ["egress"],
                        [key(s, "status", "*")],
                    ),
                    allow(
                        f"s{s}-maneuver-{sid}",
                        ["put", "declare_subscriber"],
                        ["ingress", "egress"],
                        [key(s, "maneuver", sid)],
                    ),
                ]
            grant(f"station-{sid}", granted)
        for name in self.perception:
            granted = []
            for s in sites:
                granted += [
                    allow(f"s{s}-perception-{name}", ["put"], ["ingress"], [key(s, "perception", "*")]),
                    allow(
                        f"s{s}-perception-route-{name}",
                        ["declare_subscriber"],
                        ["egress"],
                        [key(s, "perception", "*")],
                    ),
                ]
            grant(name, granted)
        for name in self.simulators:
            keys = [key(s, q) for s in sites for q in ("cycle", "info", "stats")]
            grant(
                name,
                [
                    allow(f"query-{name}", ["query"], ["ingress"], keys),
                    allow(f"reply-{name}", ["reply", "declare_queryable"], ["egress"], keys),
                ],
            )
        return {
            "enabled": True,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        }


@dataclass(frozen=True)
class ServiceConfig:
    sites: tuple[SiteConfig, ...]
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    tls: Tls | None = None
    access: Access | None = None

    def __post_init__(self) -> None:
        if self.access is not None and self.tls is None:
            raise ConfigError("[access] names certificate holders: it needs [tls]")

    @classmethod
    def load(cls, path: str | Path) -> ServiceConfig:
        """A service configuration file (TOML): `[zenoh]` mode, listen, connect; `[tls]` ca,
        cert, key (relative to the file); `[[site]]` id, map, planner, realtime. Problems name
        the file and the field."""
        p = Path(path)
        try:
            raw = tomllib.loads(p.read_text(encoding="utf-8"))
        except OSError as e:
            raise ConfigError(f"{p}: cannot read: {e.strerror}") from None
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{p}: not valid TOML: {e}") from None
        z = raw.get("zenoh", {})
        tls, access = raw.get("tls"), raw.get("access")
        sites = raw.get("site")
        if not isinstance(sites, list) or not sites:
            raise ConfigError(f"{p}: needs at least one [[site]] with an id")
        try:
            return cls(
                sites=tuple(SiteConfig(**s) for s in sites),
                mode=str(z.get("mode", "peer")),
                listen=tuple(z.get("listen", ())),
                connect=tuple(z.get("connect", ())),
                tls=Tls(**{k: str(p.parent / v) for k, v in tls.items()}) if tls else None,
                access=Access(**{k: tuple(v) for k, v in access.items()}) if access else None,
            )
        except TypeError as e:
            raise ConfigError(f"{p}: {e}") from None


def session(
    mode: str = "peer",
    listen: tuple[str, ...] = (),
    connect: tuple[str, ...] = (),
    tls: Tls | None = None,
    access: dict[str, Any] | None = None,
) -> Any:
    """A zenoh session on exactly the given endpoints (multicast scouting off); with `tls`, its
    TLS links demand a certificate from the site CA of every peer (mutual TLS)."""
    zenoh = _zenoh()
    if mode not in ("peer", "client", "router"):
        raise ConfigError(f"zenoh mode '{mode}' is not peer, client or router")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if tls is not None:
        link = {
            "root_ca_certificate": tls.ca,
            "enable_mtls": True,
            "listen_certificate": tls.cert,
            "listen_private_key": tls.key,
            "connect_certificate": tls.cert,
            "connect_private_key": tls.key,
        }
        conf.insert_json5("transport/link/tls", json.dumps(link))
    if access is not None:
        conf.insert_json5("access_control", json.dumps(access))
    return zenoh.open(conf)


def _new_core(s: SiteConfig) -> _core.EdgeSite:
    return _core.EdgeSite(s.id, Map.open(s.map)._inner, s.planner)


@dataclass
class _Site:
    config: SiteConfig
    core: _core.EdgeSite
    lock: threading.Lock = field(default_factory=threading.Lock)


class EdgeService:
    """The service: one `_core.EdgeSite` per configured site behind zenoh."""

    def __init__(self, config: ServiceConfig) -> None:
        self.config = config
        self.sites = {s.id: _Site(s, _new_core(s)) for s in config.sites}
        access = config.access.rules(tuple(s.id for s in config.sites)) if config.access else None
        self._session = session(config.mode, config.listen, config.connect, config.tls, access)
        self._declared: list[Any] = []
        self._stop = threading.Event()
        for site in self.sites.values():
            self._declare(site)

    def _declare(self, site: _Site) -> None:
        sid, z = site.config.id, self._session

        def receive(sample: Any) -> None:
            with site.lock:
                site.core.receive(sample.payload.to_bytes())

        def cycle(query: Any) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            t_ms = query.parameters.get("t_ms")
            with site.lock:
                if query.parameters.get("reset") == "1":  # a new simulation run: a fresh planner
                    site.core = _new_core(site.config)
                try:
                    for m in _core.edge_unframe(payload):
                        site.core.receive(m)
                except CimkitError:
                    site.core.receive(payload)  # counted as malformed
                # The cycle's messages are the whole picture at t: plan on them alone (no road
                # user who has left lingers as a ghost for stale_after).
                out = site.core.plan(int(t_ms), 0.0) if t_ms and t_ms.isdigit() else []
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
                body = site.core.stats
            query.reply(key(sid, "stats"), json.dumps(body))

        self._declared += [
            z.declare_subscriber(key(sid, "status", "*"), receive),
            z.declare_subscriber(key(sid, "perception", "*"), receive),
            z.declare_queryable(key(sid, "cycle"), cycle),
            z.declare_queryable(key(sid, "info"), info),
            z.declare_queryable(key(sid, "stats"), stats),
        ]

    def run(self, duration: float | None = None) -> None:
        """Serves until stopped (or for `duration` seconds): real-time sites plan every period."""
        started = time.monotonic()
        next_plan = {sid: started for sid in self.sites}
        while not self._stop.is_set() and (duration is None or time.monotonic() - started < duration):
            now = time.monotonic()
            for sid, site in self.sites.items():
                if site.config.realtime and now >= next_plan[sid]:
                    with site.lock:
                        out = site.core.plan(int(time.time() * 1000))
                    for station, m in out:
                        self._session.put(key(sid, "maneuver", station), m)
                    next_plan[sid] += PERIODS[site.config.planner][0]
            self._stop.wait(0.01)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self.stop()
        for d in self._declared:
            d.undeclare()
        self._session.close()


def road_user(em: EnvironmentModel, k: int) -> tuple[int, float, float, float, float, float, float]:
    """Road user k of an environment model as the messages carry it: (id, x, y, heading, speed,
    length, width)."""
    fields = (em.x, em.y, em.heading, em.speed, em.length, em.width)
    x, y, heading, speed, length, width = (float(a[k]) for a in fields)
    return int(em.id[k]), x, y, heading, speed, length, width


def waypoints_on_route(m: Map, route: str, waypoints: Any, epoch_ms: int) -> tuple[Waypoint, ...]:
    """A received maneuver's waypoints (positions, arrival windows on the site clock) as the
    simulator's: arc lengths on the CAV's route, seconds since `epoch_ms`."""
    out = []
    for x, y, t_min, t_max, preceding, following in waypoints:
        s = float(m.project_on_route(route, [x], [y])["s"][0])
        out.append(
            Waypoint(s, (t_min - epoch_ms) / 1000.0, (t_max - epoch_ms) / 1000.0, preceding, following)
        )
    return tuple(out)


def route_ahead(m: Map, route: str, s: float) -> list[tuple[float, float]]:
    """A CAV's desired route as its status carries it: 12 points every 10 m ahead of arc length s."""
    ahead = m.route_points(route, s + 10.0 * np.arange(1, 13))
    return list(zip(ahead["x"].tolist(), ahead["y"].tolist(), strict=True))


class RemotePlanner:
    """The planner slot over the network, lock-step: each period the environment model goes to
    the service as the site's messages (CAV statuses with their routes ahead as desired
    waypoints; the HDVs as the perception's objects), and the cycle's maneuvers come back; the
    simulator applies the service's planner latency in simulated time."""

    name = "remote"

    def __init__(
        self, map_: Map, endpoint: str, site: int = 1, timeout: float = CYCLE_TIMEOUT, tls: Tls | None = None
    ) -> None:
        self.map, self.site, self.timeout = map_, site, timeout
        self.reached = False
        self._fresh = True
        self.silent_cycles = 0
        """Cycles the service did not answer (killed, cut off): the CAVs kept what they had."""

        self._session = session("peer", connect=(endpoint,), tls=tls)
        info = self._query(key(site, "info"), None, {})
        if info is None:
            raise CimkitError(f"no edge service answers for site {site} at {endpoint}")
        meta = json.loads(info)
        # Simulated time runs on the site's clock from after the latest word the site has heard
        # (the service drops what is older than what it knows): a later run's words are newer.
        self.epoch_ms = max(int(time.time() * 1000), int(meta.get("latest_ms", 0)) + 1000)
        self.period, self.latency, self.planner = (
            float(meta["period"]),
            float(meta["latency"]),
            meta["planner"],
        )

    def _query(self, selector: str, payload: bytes | None, params: dict[str, str]) -> bytes | None:
        if params:
            selector += "?" + ";".join(f"{k}={v}" for k, v in params.items())
        # A new session's first queries may go out before the service's route is known: retry
        # those; once the service has answered, a silent cycle is a silent service.
        for _ in range(1 if self.reached else 3):
            replies = self._session.get(selector, payload=payload, timeout=self.timeout)
            for reply in replies:
                if reply.ok is not None:
                    self.reached = True
                    data: bytes = reply.ok.payload.to_bytes()
                    return data
            time.sleep(0.1)
        self.silent_cycles += 1
        return None

    def site_ms(self, t: float) -> int:
        """Simulated time [s] on the site's clock [ms]."""
        return self.epoch_ms + round(t * 1000)

    def messages(self, em: EnvironmentModel) -> list[bytes]:
        t_ms = self.site_ms(em.t)
        out, hdvs = [], []
        for k in range(len(em.id)):
            user = road_user(em, k)
            if em.is_cav[k] and em.route[k] >= 0:
                route = self.map.route_ids[int(em.route[k])]
                out.append(
                    _core.edge_status(
                        self.site, t_ms, user, True, route_ahead(self.map, route, float(em.s[k]))
                    )
                )
            else:
                hdvs.append(user)
        out.append(_core.edge_objects(self.site, t_ms, PERCEPTION_SENDER, hdvs))
        return out

    def plan(self, em: EnvironmentModel) -> list[Maneuver]:
        t_ms = self.site_ms(em.t)
        params = {"t_ms": str(t_ms)}
        if self._fresh:  # this planner's first cycle: the site starts this run afresh
            params["reset"] = "1"
            self._fresh = False
        reply = self._query(key(self.site, "cycle"), _core.edge_frame(self.messages(em)), params)
        if reply is None:
            return []  # the service is silent: the CAVs keep what they have, then fall back
        routes = {
            int(em.id[k]): self.map.route_ids[int(em.route[k])] for k in range(len(em.id)) if em.route[k] >= 0
        }
        out = []
        for raw in _core.edge_unframe(reply):
            target, maneuver_id, update_id, _, waypoints, _ = _core.edge_read_maneuver(raw)
            route = routes.get(target)
            if route is None:
                continue
            wps = waypoints_on_route(self.map, route, waypoints, self.epoch_ms)
            out.append(Maneuver(target, maneuver_id, update_id, wps))
        return out

    def stats(self) -> dict[str, Any]:
        raw = self._query(key(self.site, "stats"), None, {})
        result: dict[str, Any] = json.loads(raw) if raw else {}
        return result

    def close(self) -> None:
        self._session.close()
