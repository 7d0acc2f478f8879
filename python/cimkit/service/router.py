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

from cimkit.service.config import check_endpoints, default_listen, open_without_tls
from cimkit.service.wire import Tls, session


class Router:
    def __init__(
        self,
        listen: tuple[str, ...] = (),
        connect: tuple[str, ...] = (),
        unauthenticated: bool = False,
        tls: Tls | None = None,
    ) -> None:
        self.listen, self.connect = listen or default_listen(tls), connect
        check_endpoints(self.listen, self.connect, tls, unauthenticated, "pass --unauthenticated")
        self.open_without_tls = open_without_tls(self.listen, tls)
        self._session: Any = session("router", self.listen, self.connect, tls)
        self._stop = threading.Event()

    def run(self, duration: float | None = None) -> None:
        """Routes until `stop` (or for `duration` seconds)."""
        self._stop.wait(duration)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._session.close()
