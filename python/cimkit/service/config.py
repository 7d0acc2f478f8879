"""The service file (`cimkit serve --config site.toml`): the sites a service runs, its zenoh
endpoints, mutual TLS and who may say what. Everything is checked on load; problems name the
file and the field (docs/edge.md has the format)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cimkit import _core
from cimkit.errors import ConfigError
from cimkit.service.wire import Tls, key

PERIODS = {"opt": (_core.OPT_PERIOD, _core.OPT_LATENCY), "rl": (_core.RL_PERIOD, _core.RL_LATENCY)}
"""(period, fixed latency) [s] of each planner a site may run: the core's, which the
in-process planners (`cimkit.planners`) read too."""


@dataclass(frozen=True)
class SiteConfig:
    id: int
    map: str = "ulm-lehr"
    planner: str = "opt"
    realtime: bool = False
    """Plan every period on the wall clock and publish the maneuvers (else: on lock-step queries)."""
    reference: tuple[float, float, float] | None = None
    """Where the site's frame lies on the earth for CAMs and CPMs: (latitude, longitude [deg],
    orientation [deg] of x counter-clockwise from east), a tangent plane; None: the map's
    georeference (a map without one reads cimkit's own messages only)."""

    def __post_init__(self) -> None:
        if not 0 <= self.id <= 65535:
            raise ConfigError(f"site id {self.id} is outside 0..65535")
        if self.reference is not None:
            ref = tuple(self.reference)
            if len(ref) != 3 or not all(isinstance(v, int | float) for v in ref):
                raise ConfigError(
                    f"site {self.id}: reference = {list(ref)} is not [latitude, longitude, orientation]"
                )
            object.__setattr__(self, "reference", tuple(float(v) for v in ref))
        if self.planner not in PERIODS:
            raise ConfigError(f"site {self.id}: unknown planner '{self.planner}' (opt, rl)")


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
                    allow(f"s{s}-cam-{sid}", ["put"], ["ingress"], [key(s, "etsi", "cam", sid)]),
                    allow(
                        f"s{s}-cam-route-{sid}",
                        ["declare_subscriber"],
                        ["egress"],
                        [key(s, "etsi", "cam", "*")],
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
                    allow(
                        f"s{s}-perception-{name}",
                        ["put"],
                        ["ingress"],
                        [key(s, "perception", "*"), key(s, "etsi", "cpm", "*")],
                    ),
                    allow(
                        f"s{s}-perception-route-{name}",
                        ["declare_subscriber"],
                        ["egress"],
                        [key(s, "perception", "*"), key(s, "etsi", "cpm", "*")],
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


LOOPBACK = "127.0.0.1:7447"
"""Where a service without `listen` listens (`tcp/` or, with `[tls]`, `tls/`): this machine only,
where zenoh's own default is every interface."""


def _host_port(table: dict[str, Any]) -> tuple[str, int]:
    """`[metrics] listen = "HOST:PORT"` as (host, port)."""
    listen = str(table.get("listen", ""))
    host, _, port = listen.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"[metrics] listen must be HOST:PORT, not '{listen}'")
    return host.strip("[]"), int(port)


def endpoint_host(endpoint: str) -> str:
    """The host of a zenoh endpoint (`tcp/10.0.0.5:7447#iface=eth0` -> `10.0.0.5`)."""
    address = endpoint.split("#", 1)[0].split("/", 1)[-1]
    host = address.rsplit(":", 1)[0] if ":" in address else address
    return host.strip("[]")


def is_loopback(endpoint: str) -> bool:
    host = endpoint_host(endpoint)
    return host == "localhost" or host == "::1" or host.startswith("127.")


def default_listen(tls: Tls | None) -> tuple[str, ...]:
    """`LOOPBACK`, over TLS when there are certificates."""
    return (f"{'tls' if tls else 'tcp'}/{LOOPBACK}",)


def open_without_tls(listen: tuple[str, ...], tls: Tls | None) -> list[str]:
    """Listen endpoints beyond this machine that take peers without a certificate."""
    return [] if tls is not None else [e for e in listen if not is_loopback(e)]


def check_endpoints(
    listen: tuple[str, ...], connect: tuple[str, ...], tls: Tls | None, unauthenticated: bool, allow: str
) -> None:
    """Secure by default, for a service and a router alike: with TLS every endpoint must be
    `tls/`; without, listening beyond this machine only when `unauthenticated` (`allow` says how
    to say so)."""
    if tls is not None:
        plain = [e for e in (*listen, *connect) if not e.startswith("tls/")]
        if plain:
            raise ConfigError(
                f"with [tls] every endpoint must be tls/: {', '.join(plain)} would let peers in"
                " without a certificate"
            )
    elif (wide := open_without_tls(listen, tls)) and not unauthenticated:
        raise ConfigError(
            f"listen {', '.join(wide)} without [tls] lets anyone who reaches it in:"
            f" add [tls], listen on loopback, or {allow}"
        )


@dataclass(frozen=True)
class ServiceConfig:
    sites: tuple[SiteConfig, ...]
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    """Empty: `LOOPBACK` (a peer or router; a client listens nowhere)."""
    connect: tuple[str, ...] = ()
    tls: Tls | None = None
    access: Access | None = None
    unauthenticated: bool = False
    """`[zenoh] unauthenticated = true`: without `[tls]`, listen beyond this machine anyway
    (anyone who reaches the port may publish and ask); said at start."""
    metrics: tuple[str, int] | None = None
    """`[metrics] listen = "HOST:PORT"`: the sites' counts as OpenMetrics text (for Prometheus)
    over HTTP at `/metrics` there."""

    def __post_init__(self) -> None:
        if not self.listen and self.mode != "client":
            object.__setattr__(self, "listen", default_listen(self.tls))
        if self.access is not None and self.tls is None:
            raise ConfigError("[access] names certificate holders: it needs [tls]")
        if self.metrics is not None and not 0 < self.metrics[1] < 65536:
            raise ConfigError(f"[metrics] listen port {self.metrics[1]} is outside 1..65535")
        ids = [s.id for s in self.sites]
        twice = sorted({i for i in ids if ids.count(i) > 1})
        if twice:
            raise ConfigError(f"site id(s) {', '.join(map(str, twice))} configured more than once")
        allow = "set unauthenticated = true in [zenoh]"
        check_endpoints(self.listen, self.connect, self.tls, self.unauthenticated, allow)

    @property
    def open_without_tls(self) -> list[str]:
        """Listen endpoints beyond this machine that take peers without a certificate."""
        return open_without_tls(self.listen, self.tls)

    @classmethod
    def load(cls, path: str | Path) -> ServiceConfig:
        """A service configuration file (TOML): `[zenoh]` mode, listen (default loopback),
        connect, unauthenticated; `[tls]` ca, cert, key (relative to the file); `[access]`;
        `[[site]]` id, map, planner, realtime, reference. Problems name the file and the field."""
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
                unauthenticated=bool(z.get("unauthenticated", False)),
                metrics=_host_port(raw["metrics"]) if "metrics" in raw else None,
                tls=Tls(**{k: str(p.parent / v) for k, v in tls.items()}) if tls else None,
                access=Access(**{k: tuple(v) for k, v in access.items()}) if access else None,
            )
        except (TypeError, ConfigError) as e:
            raise ConfigError(f"{p}: {e}") from None
