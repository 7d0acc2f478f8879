"""A zenoh router for spreading sites over several service processes and machines: services
(`[zenoh] mode = "client"`, `connect` to a router) and vehicles reach one another through any
router of a mesh (routers `connect` to each other). The `eclipse-zenoh` wheel's own router, so a
deployment needs nothing beyond `cimkit[edge]`; without TLS, as `cimkit serve`, it listens on
loopback unless told in so many words that it may listen unauthenticated elsewhere."""

from __future__ import annotations

import threading
from typing import Any

from cimkit.errors import ConfigError
from cimkit.service.config import LOOPBACK, is_loopback
from cimkit.service.wire import session


class Router:
    def __init__(
        self, listen: tuple[str, ...] = (), connect: tuple[str, ...] = (), unauthenticated: bool = False
    ) -> None:
        self.listen = listen or (f"tcp/{LOOPBACK}",)
        self.connect = connect
        self.open_without_tls = [e for e in self.listen if not is_loopback(e)]
        if self.open_without_tls and not unauthenticated:
            raise ConfigError(
                f"router listen {', '.join(self.open_without_tls)} lets anyone who reaches it in:"
                " listen on loopback, or pass --unauthenticated"
            )
        self._session: Any = session("router", self.listen, self.connect)
        self._stop = threading.Event()

    def run(self, duration: float | None = None) -> None:
        """Routes until `stop` (or for `duration` seconds)."""
        self._stop.wait(duration)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._session.close()
