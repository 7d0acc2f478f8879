"""The planner slot over the network, lock-step: the simulator as a client of an edge service."""

from __future__ import annotations

import json
import time
from typing import Any

from cimkit import _core
from cimkit.edge import EnvironmentModel, Maneuver, PlannerBase
from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.service.wire import (
    PERCEPTION_SENDER,
    Tls,
    key,
    road_user,
    route_ahead,
    session,
    waypoints_on_route,
)

V2X = ("cimkit", "etsi")
"""What a lock-step client may send: cimkit's own module, or the ETSI messages (`cimkit_edge::etsi`)."""
PERCEPTION_AT = (0.0, 0.0)
"""Where the simulated roadside sensor's CPMs say it stands: the map's origin [m]."""

CYCLE_TIMEOUT = 10.0
"""[s] a lock-step client waits for a cycle's answer before it counts the service as gone."""


class RemotePlanner(PlannerBase):
    """The planner slot over the network, lock-step: each period the environment model goes to
    the service as the site's messages (CAV statuses with their routes ahead as desired
    waypoints; the HDVs as the perception's objects), and the cycle's maneuvers come back; the
    simulator applies the service's planner latency in simulated time."""

    name = "remote"

    def __init__(
        self,
        map_: Map,
        endpoint: str,
        site: int = 1,
        timeout: float = CYCLE_TIMEOUT,
        tls: Tls | None = None,
        v2x: str = "cimkit",
    ) -> None:
        if v2x not in V2X:
            raise CimkitError(f"unknown --v2x '{v2x}' ({', '.join(V2X)})")
        if v2x == "etsi" and map_.georeference is None:
            raise CimkitError(
                f"--v2x etsi needs a map with a georeference (CAMs and CPMs carry WGS84 positions); "
                f"map '{map_.name}' has none"
            )
        self.map, self.site, self.timeout, self.v2x = map_, site, timeout, v2x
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
        etsi = self.v2x == "etsi"
        for k in range(len(em.id)):
            user = road_user(em, k)
            if em.is_cav[k] and em.route[k] >= 0:
                route = self.map.route_ids[int(em.route[k])]
                if etsi:  # its state in a CAM; its route (which a CAM cannot carry) in its status
                    out.append(_core.etsi_cam(self.map._inner, t_ms, user))
                out.append(
                    _core.edge_status(
                        self.site, t_ms, user, True, route_ahead(self.map, route, float(em.s[k]))
                    )
                )
            else:
                hdvs.append(user)
        if etsi:
            out.append(_core.etsi_cpm(self.map._inner, t_ms, PERCEPTION_SENDER, PERCEPTION_AT, hdvs))
        else:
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
