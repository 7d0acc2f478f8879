"""SUMO co-simulation (the `sumo` extra: eclipse-sumo and libsumo 1.28 from PyPI).

- `network`: a cimkit map as a SUMO network (netconvert from the lanes, the junction
  centerlines as internal-lane shapes, priorities and speed limits), checked against the map.
- `routes`: a scenario as SUMO routes (vehicles, types, departure positions and speeds).
- `cosim`: SUMO drives the traffic, cimkit's world drives the CAVs and its planners (or the
  edge service) plan on SUMO's state; SUMO's SSM device on every run.

`cimkit sumo` runs one scenario; `cimkit evaluate --simulator sumo` the grid.
"""

from cimkit.sumo.cosim import Cosimulation, SumoConfig, SumoRun
from cimkit.sumo.network import SumoNetwork, export_network, lane_deviation
from cimkit.sumo.routes import write_routes

__all__ = [
    "Cosimulation",
    "SumoConfig",
    "SumoNetwork",
    "SumoRun",
    "export_network",
    "lane_deviation",
    "write_routes",
]
