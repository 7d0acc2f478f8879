"""The service's wire: zenoh sessions, the key expressions of a site, and the conversions
between the simulator's vocabulary and what the messages carry. Key expressions, per site and
station (the layout is the core's, `cimkit_edge::client::key`, shared with the Rust vehicle
client):

- `cimkit/site/<site>/status/<station>`: a vehicle's status (vehicle -> service);
- `cimkit/site/<site>/perception/<sender>`: perceived objects (infrastructure -> service);
- `cimkit/site/<site>/etsi/cam/<station>` and `.../etsi/cpm/<sender>`: the standard's CAMs and
  CPMs (UPER, no GeoNetworking or BTP header), as an RSU's bridge puts them;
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
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cimkit import _core
from cimkit.edge import EnvironmentModel, Waypoint
from cimkit.errors import CimkitError, ConfigError
from cimkit.map import Map

PERCEPTION_SENDER = 900
"""Sender id of the simulator's stand-in for the site's perception."""


def _zenoh() -> Any:
    try:
        import zenoh
    except ImportError:
        raise CimkitError("the edge service needs zenoh: pip install 'cimkit[edge]'") from None
    return zenoh


@dataclass(frozen=True)
class Tls:
    """Mutual TLS from a site CA (`scripts/site-ca.sh`): this side's certificate and key, and
    the CA every peer's certificate must be signed by. Endpoints are then `tls/<host>:<port>`."""

    ca: str
    cert: str
    key: str

    def __post_init__(self) -> None:
        for name, path in (("ca", self.ca), ("cert", self.cert), ("key", self.key)):
            if not Path(path).is_file():
                raise ConfigError(f"tls {name}: no file at {path}")


def key(site: int, *parts: object) -> str:
    """The key expression of `parts` at `site` (`cimkit/site/<site>/<part>/...`)."""
    return _core.edge_key(site, *map(str, parts))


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
    try:
        return zenoh.open(conf)
    except Exception as e:  # zenoh's own error: a traceback of its build paths, not a reason
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        reason = re.sub(r" at /\S+?:\d+\.?", "", first)  # zenoh's source locations
        raise ConfigError(
            f"zenoh could not open a session on listen {list(listen)}, connect {list(connect)}: {reason}"
        ) from None


def road_user(em: EnvironmentModel, k: int) -> tuple[int, float, float, float, float, float, float]:
    """Road user k of an environment model as the messages carry it: (id, x, y, heading, speed,
    length, width)."""
    fields = (em.x, em.y, em.heading, em.speed, em.length, em.width)
    x, y, heading, speed, length, width = (float(a[k]) for a in fields)
    return int(em.id[k]), x, y, heading, speed, length, width


def waypoints_on_route(m: Map, route: str, waypoints: Any, epoch_ms: int) -> tuple[Waypoint, ...]:
    """A received maneuver's waypoints (positions, arrival windows on the site clock) as the
    simulator's: arc lengths on the CAV's route, seconds since `epoch_ms` (the core's reading of a
    waypoint, the one the in-process planners' maneuvers go through)."""
    return tuple(
        Waypoint(*w) for w in _core.edge_waypoints_on_route(m._inner, route, list(waypoints), epoch_ms)
    )


def route_ahead(m: Map, route: str, s: float) -> list[tuple[float, float]]:
    """A CAV's desired route as its status carries it: up to 12 points every 10 m ahead of arc
    length s, none beyond the route's end (there the route has no lane to match)."""
    ahead_s = s + 10.0 * np.arange(1, 13)
    ahead = m.route_points(route, ahead_s[ahead_s <= m.route(route).s_max])
    return list(zip(ahead["x"].tolist(), ahead["y"].tolist(), strict=True))
