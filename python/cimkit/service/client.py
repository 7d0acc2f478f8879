"""The vehicle side of the edge service, for a CAV stack to embed: publish the vehicle's status,
receive the maneuvers addressed to it, answer them, and fall back to the priority rules when
the service has been silent for longer than `silence_timeout` (the service re-sends a CAV's
maneuver every planning period, so silence means it is gone or cut off).

    client = Client("tcp/<edge>:7447", site=1, station=3)
    client.publish(t_ms, x, y, heading, speed, length, width, route=[(x1, y1), ...])
    m = client.maneuver(t_ms)      # the maneuver to follow, or None: drive by priority rules
    client.answer(m, "accept")     # goes out with the next status
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

from cimkit import _core
from cimkit.service.wire import Tls, key, session

SILENCE_TIMEOUT = _core.EDGE_SILENCE_TIMEOUT_MS / 1000.0
"""[s] without a word from the service after which a CAV drops its maneuver (five opt periods;
the core's, which the Rust vehicle client `cimkit-vehicle` uses too)."""


@dataclass(frozen=True)
class ReceivedManeuver:
    """A maneuver as it arrived: waypoints as positions [m] with arrival windows [ms, site clock]."""

    maneuver_id: int
    update_id: int
    participants: tuple[int, ...]
    waypoints: tuple[tuple[float, float, int, int, int | None, int | None], ...]
    """(x, y, min arrival, max arrival, preceding, following)."""
    received_ms: int


def held_after(
    old: ReceivedManeuver | None, message: ReceivedManeuver, ends: bool
) -> ReceivedManeuver | None:
    """The maneuver a CAV holds after `message` (`ends`: a withdrawal or termination): a newer
    revision replaces the held one, an end ends it, an older revision arriving late is ignored,
    and so is the end of a maneuver it no longer holds (a planner sends a withdrawal in several
    cycles), as the Rust vehicle client and the simulator's CAVs do."""
    if old is not None and old.maneuver_id == message.maneuver_id and old.update_id > message.update_id:
        return old
    if ends:
        return None if old is None or old.maneuver_id == message.maneuver_id else old
    return message


class Client:
    def __init__(
        self,
        endpoint: str,
        site: int,
        station: int,
        silence_timeout: float = SILENCE_TIMEOUT,
        clock_ms: Any = None,
        tls: Tls | None = None,
    ) -> None:
        """`clock_ms` gives the site clock [ms] when a maneuver arrives (default: the clock of
        the last `publish`)."""
        self.site, self.station, self.silence_timeout = site, station, silence_timeout
        self._lock = threading.Lock()
        self._current: ReceivedManeuver | None = None
        self._heard_ms: int | None = None
        self._now_ms = 0
        self._clock_ms = clock_ms or (lambda: self._now_ms)
        self._response: tuple[int, int, str] | None = None
        self.dropped = 0
        """Messages for this station that could not be read (counted, never raised)."""
        self._session = session("peer", connect=(endpoint,), tls=tls)
        self._subscriber = self._session.declare_subscriber(key(site, "maneuver", station), self._receive)

    def _receive(self, sample: Any) -> None:
        try:
            target, mid, uid, participants, waypoints, termination = _core.edge_read_maneuver(
                sample.payload.to_bytes()
            )
        except _core.CimkitError:
            with self._lock:
                self.dropped += 1
            return
        if target != self.station:
            return
        now = int(self._clock_ms())
        message = ReceivedManeuver(mid, uid, tuple(participants), tuple(waypoints), now)
        with self._lock:
            self._heard_ms = now
            self._current = held_after(self._current, message, termination is not None or not waypoints)

    def publish(
        self,
        now_ms: int,
        x: float,
        y: float,
        heading: float,
        speed: float,
        length: float,
        width: float,
        route: list[tuple[float, float]],
    ) -> None:
        """The vehicle's status now [m, rad, m/s], with its desired route ahead as waypoints."""
        with self._lock:
            self._now_ms = now_ms
            response, self._response = self._response, None
        vehicle = (self.station, x, y, heading, speed, length, width)
        message = _core.edge_status(self.site, now_ms, vehicle, True, route, response)
        self._session.put(key(self.site, "status", self.station), message)

    def answer(self, maneuver: ReceivedManeuver, answer: str) -> None:
        """accept, reject or pending: sent with the next status."""
        if answer not in ("accept", "reject", "pending"):
            raise _core.QueryError(f"answer '{answer}' is not accept, reject or pending")
        with self._lock:
            self._response = (maneuver.maneuver_id, maneuver.update_id, answer)

    def maneuver(self, now_ms: int) -> ReceivedManeuver | None:
        """The maneuver to follow now; None when there is none, it was withdrawn or terminated, or
        the service has been silent for longer than `silence_timeout` (then: priority rules)."""
        with self._lock:
            if self._heard_ms is None or now_ms - self._heard_ms > self.silence_timeout * 1000:
                return None
            return self._current

    def close(self) -> None:
        self._subscriber.undeclare()
        self._session.close()
