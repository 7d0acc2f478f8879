"""The RL-based planner's environment (the paper's section III-D): a batched multi-agent traffic
environment over the simulator's world whose observations are scene graphs, with a
Gymnasium-style vector API (`TrafficVecEnv`), a single-world Gymnasium environment
(`TrafficGymEnv`) and a PettingZoo parallel environment (`TrafficParallelEnv`), so that others
can train their own agents on it (`pip install 'cimkit[rl]'`)."""

from cimkit._core import EDGE_FEATURES, EDGE_TYPES, NODE_FEATURES, NODE_SCALES, REWARD_TERMS

__all__ = ["EDGE_FEATURES", "EDGE_TYPES", "NODE_FEATURES", "NODE_SCALES", "REWARD_TERMS"]
