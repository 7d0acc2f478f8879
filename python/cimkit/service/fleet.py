"""Every CAV of a simulation as its own vehicle-side client of a real-time site, and the HDVs as
the infrastructure's perception: the simulator then talks to the edge service exactly as the
vehicles and sensors at a junction do. Each CAV publishes its status on its own key and hears
only its own maneuvers (`cimkit.service.client.Client`), falls back to the priority rules when the
service is silent, and the service plans on its own wall-clock period.

It fills the planner slot on the real-time clock (`SimConfig(realtime=1.0)`,
`cimkit simulate --planner clients --realtime`): each call publishes the world's statuses and
returns what changed in the maneuvers the CAVs hold (new revisions; a withdrawal where a CAV's
maneuver ended or the service fell silent). Simulated time is the site's clock from the start.
"""

from __future__ import annotations

import time
from typing import Any

from cimkit import _core
from cimkit.edge import EnvironmentModel, Maneuver, PlannerBase
from cimkit.map import Map
from cimkit.service.client import Client
from cimkit.service.wire import (
    PERCEPTION_SENDER,
    Tls,
    key,
    road_user,
    route_ahead,
    session,
    waypoints_on_route,
)

STATUS_PERIOD = 0.1
"""How often each CAV and the perception publish [s] (10 Hz, a CAM's top rate)."""


class ClientFleet(PlannerBase):
    name = "clients"
    wall_clock = True
    """The service plans on its own wall-clock period: this runs only in real time."""
    period = STATUS_PERIOD
    latency = 0.0
    """None modelled: on the real-time clock the latency is what the network and the service take."""

    def __init__(self, map_: Map, endpoint: str, site: int = 1, tls: Tls | None = None) -> None:
        self.map, self.endpoint, self.site, self.tls = map_, endpoint, site, tls
        self.epoch_ms: int | None = None
        """The site clock [ms] at simulated t = 0: set at the first cycle, not here, so that the
        time a simulator takes to start (SUMO's seconds) does not age every status past the
        service's `stale_after` before the first is sent."""
        self.clients: dict[int, Client] = {}
        self.opened = 0
        """Clients opened so far: one per CAV that appeared."""
        self._held: dict[int, tuple[int, int]] = {}
        """(maneuver id, update id) each CAV was last handed."""
        self._perception = session("peer", connect=(endpoint,), tls=tls)

    def plan(self, em: EnvironmentModel) -> list[Maneuver]:
        if self.epoch_ms is None:
            self.epoch_ms = int(time.time() * 1000) - round(em.t * 1000)
        epoch = self.epoch_ms
        now = epoch + round(em.t * 1000)
        out, hdvs, present = [], [], set()
        for k in range(len(em.id)):
            user = road_user(em, k)
            vid = user[0]
            if not (em.is_cav[k] and em.route[k] >= 0):
                hdvs.append(user)
                continue
            present.add(vid)
            route = self.map.route_ids[int(em.route[k])]
            client = self.clients.get(vid)
            if client is None:
                client = self.clients[vid] = Client(self.endpoint, self.site, vid, tls=self.tls)
                self.opened += 1
            client.publish(now, *user[1:], route=route_ahead(self.map, route, float(em.s[k])))
            m = client.maneuver(now)
            held = self._held.get(vid)
            if m is not None and (m.maneuver_id, m.update_id) != held:
                client.answer(m, "accept")
                wps = waypoints_on_route(self.map, route, m.waypoints, epoch)
                out.append(Maneuver(vid, m.maneuver_id, m.update_id, wps))
                self._held[vid] = (m.maneuver_id, m.update_id)
            elif m is None and held is not None:  # ended, or the service fell silent: priority rules
                out.append(Maneuver(vid, held[0], held[1], ()))
                del self._held[vid]
        self._perception.put(
            key(self.site, "perception", PERCEPTION_SENDER),
            _core.edge_objects(self.site, now, PERCEPTION_SENDER, hdvs),
        )
        for vid in set(self.clients) - present:  # left the junction
            self.clients.pop(vid).close()
            self._held.pop(vid, None)
        return out

    def stats(self) -> dict[str, Any]:
        return {"clients": len(self.clients), "dropped": sum(c.dropped for c in self.clients.values())}

    def close(self) -> None:
        for c in self.clients.values():
            c.close()
        self.clients.clear()
        self._perception.close()
