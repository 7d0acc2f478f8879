"""Cooperative planners for the simulator's planner slot (`cimkit.simulation.Planner`), by name
in `cimkit.simulation.PLANNERS`:

- `opt` (`planners.opt`): the optimization-based planner, priority assignment search over
  scene predictions with the learned driver model (the paper's section III-C);
- `rl` (`planners.rl`): the RL-based planner, a rollout driven by a trained graph policy
  (section III-D); it needs a policy from `cimkit train rl` (none ships yet).
"""
