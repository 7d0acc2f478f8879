"""A cimkit scenario as SUMO routes: one route per cimkit route used, one vehicle per spawn (its
departure position on the approach edge, its speed), an HDV and a CAV vehicle type.

HDVs are SUMO's own drivers: IDM with the literature's urban values (Treiber; those of
cimkit's HDVs, without their per-driver spread: SUMO draws its own speed factor) and SUMO's
junction model with impatience (gap acceptance that loosens with waiting time). CAVs carry the
research vehicle's size; their speed is commanded from cimkit every step, so their SUMO
car-following values never act.
"""

from __future__ import annotations

from pathlib import Path

from cimkit import _core
from cimkit.errors import CimkitError
from cimkit.map import Map
from cimkit.scenarios import Scenario, VehicleKind
from cimkit.sumo.network import SumoNetwork

HDV_TYPE = "hdv"
CAV_TYPE = "cav"
HDV_IMPATIENCE = 0.5
"""SUMO's `impatience`: how far a waiting driver comes to accept smaller gaps (0 none, 1 forcing)."""


def vehicle_types() -> list[str]:
    (hl, hw), (cl, cw) = _core.HDV_SIZE, _core.CAV_SIZE
    return [
        f'  <vType id="{HDV_TYPE}" length="{hl}" width="{hw}" minGap="2.0" accel="1.4" decel="1.8"'
        ' tau="1.3" delta="4" carFollowModel="IDM" speedFactor="normc(1.0,0.05,0.9,1.1)"'
        f' impatience="{HDV_IMPATIENCE}" color="0.6,0.6,0.6"/>',
        f'  <vType id="{CAV_TYPE}" length="{cl}" width="{cw}" minGap="1.0" accel="2.0" decel="3.0"'
        ' emergencyDecel="9.0" carFollowModel="IDM" color="0.1,0.4,0.9"/>',
    ]


def departure(m: Map, route: str, s_center: float, length: float) -> float:
    """SUMO's departure position (of the front, on the approach edge) for a vehicle whose centre
    is at arc length `s_center` of `route`."""
    r = m.route(route)
    pos = s_center + 0.5 * length - r.s_min
    if not 0.0 < pos < -r.s_min - 1.0:
        raise CimkitError(
            f"route {route}: a start at s = {s_center:.1f} m is not on the approach lane"
            f" ([{r.s_min + length:.1f}, -1] m), where SUMO vehicles depart"
        )
    return pos


def write_routes(scenario: Scenario, m: Map, network: SumoNetwork, path: str | Path) -> Path:
    """Writes the scenario (vehicle kinds as set, see `Scenario.with_traffic`) as a `.rou.xml`.
    Vehicles at t = 0 start where and how fast the scenario says, without SUMO's insertion checks
    (the paper's starts are 15 m apart at 8 m/s, closer than SUMO's drivers would choose); later
    entries (continuous traffic) enter when SUMO's insertion checks find room, as its own traffic
    does."""
    size = {VehicleKind.HDV: _core.HDV_SIZE, VehicleKind.CAV: _core.CAV_SIZE}
    used = sorted({v.route for v in scenario.vehicles})
    lines = vehicle_types()
    lines += [f'  <route id="{r}" edges="{" ".join(network.edges[r])}"/>' for r in used]
    for v in sorted(scenario.vehicles, key=lambda v: (v.t_spawn, v.id)):
        kind = CAV_TYPE if v.kind is VehicleKind.CAV else HDV_TYPE
        pos = departure(m, v.route, v.s, size[v.kind][0])
        checks = ' insertionChecks="none"' if v.t_spawn <= 0 else ""
        lines.append(
            f'  <vehicle id="{v.id}" type="{kind}" route="{v.route}" depart="{v.t_spawn:.2f}"'
            f' departLane="0" departPos="{pos:.3f}" departSpeed="{v.speed:.3f}"{checks}/>'
        )
    out = Path(path)
    out.write_text("<routes>\n" + "\n".join(lines) + "\n</routes>\n")
    return out
