"""A zenoh router for spreading sites over several service processes and machines: services
(`[zenoh] mode = "client"`, `connect` to a router) and vehicles reach one another through any
router of a mesh (routers `connect` to each other). The `eclipse-zenoh` wheel's own router, so a
deployment needs nothing beyond `cimkit[edge]`. Secure by default, as `cimkit serve`: with the
site's certificates (`Tls`) every link is mutual TLS and every endpoint must be `tls/`; without
them it listens on loopback unless told in so many words that it may listen unauthenticated
elsewhere."""

from __future__ import annotations

import threading
from typing import Any

from cimkit.errors import ConfigError
from cimkit.service.config import LOOPBACK, is_loopback
from cimkit.service.wire import Tls, session


class Router:
    def __init__(
        self,
        listen: tuple[str, ...] = (),
        connect: tuple[str, ...] = (),
        unauthenticated: bool = False,
        tls: Tls | None = None,
    ) -> None:
        self.listen = listen or (f"{'tls' if tls else 'tcp'}/{LOOPBACK}",)
        self.connect = connect
        if tls is not None:
            plain = [e for e in (*self.listen, *self.connect) if not e.startswith("tls/")]
            if plain:
                raise ConfigError(
                    f"router with TLS: {', '.join(plain)} would let peers in without a certificate;"
                    " every endpoint must be tls/"
                )
        self.open_without_tls = [] if tls else [e for e in self.listen if not is_loopback(e)]
        if self.open_without_tls and not unauthenticated:
            raise ConfigError(
                f"router listen {', '.join(self.open_without_tls)} lets anyone who reaches it in:"
                " listen on loopback, or pass --unauthenticated"
            )
        self._session: Any = session("router", self.listen, self.connect, tls)
        self._stop = threading.Event()

    def run(self, duration: float | None = None) -> None:
        """Routes until `stop` (or for `duration` seconds)."""
        self._stop.wait(duration)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._session.close()
