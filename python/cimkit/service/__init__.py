"""The edge service on the network (zenoh): the service file (`config`), the service that runs
one core site per junction (`server`, `cimkit serve`), the planner slot over the network
(`remote`, `--planner remote`), the vehicle side a CAV stack embeds (`client`) and every CAV of
a simulation as its own client (`fleet`, `--planner clients`). The wire itself (sessions, key
expressions, conversions) is `wire`. Needs the `edge` extra (`pip install 'cimkit[edge]'`).

It runs the core's planners (`_core.EdgeSite`), not the Python ones, so it sits below
`cimkit.planners`, whose registry names `remote` and `clients`.
"""
