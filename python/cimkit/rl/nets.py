"""The RL planner's networks (the paper's section III-D.2), PyTorch Geometric: encoders (MLPs)
for vertex and edge features, relational graph convolutions and graph attention interleaved for
message passing, an actor that maps every vertex to an acceleration (used for the CAVs), and a
critic that gives every vertex, from its features after message passing over the scene with
everyone's actions and from the scene's pooled features, its own Q-value (the CAVs' credit)."""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np

from cimkit._core import ACCEL_RANGE
from cimkit.errors import CimkitError
from cimkit.rl import EDGE_FEATURES, NODE_FEATURES, NODE_SCALES

if TYPE_CHECKING:
    from cimkit._core import SceneGraph

HIDDEN = 64
EDGE_HIDDEN = 32
HEADS = 2
"""Attention heads of the GAT layer (averaged)."""
ACCEL_MIN, ACCEL_MAX = ACCEL_RANGE
CAP = NODE_FEATURES.index("cap")
CAP_SCALE = NODE_SCALES[CAP]
"""The graph's `cap` feature is the shield's cap over this [m/s^2]."""
SPEED, V_MAX = NODE_FEATURES.index("speed"), NODE_FEATURES.index("v_max")
"""The features the actor's speed governor reads (and the training curve's mean v / v_max;
both in the same scale)."""


def _pyg() -> tuple[Any, Any]:
    try:
        import torch
        import torch_geometric
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise CimkitError("the RL planner needs PyTorch Geometric: pip install 'cimkit[rl]'") from e
    return torch, torch_geometric


def to_batch(graphs: Sequence[SceneGraph], actions: list[np.ndarray] | None = None) -> Any:
    """Scene graphs (the environment's dicts) as one PyG batch; with `actions`, one per vertex."""
    torch, pyg = _pyg()
    data = []
    for k, g in enumerate(graphs):
        d = pyg.data.Data(
            x=torch.from_numpy(np.ascontiguousarray(g["x"])),
            edge_index=torch.from_numpy(np.ascontiguousarray(g["edge_index"])),
            edge_type=torch.from_numpy(np.ascontiguousarray(g["edge_type"])),
            edge_attr=torch.from_numpy(np.ascontiguousarray(g["edge_attr"])),
            cav=torch.from_numpy(np.ascontiguousarray(g["is_cav"])),
        )
        if actions is not None:
            d.action = torch.as_tensor(actions[k], dtype=torch.float32)
        data.append(d)
    return pyg.data.Batch.from_data_list(data)


def one_graph(g: SceneGraph) -> Any:
    """One scene graph for the actor alone, without PyG's batching (a third of a planning run's
    time otherwise): the tensors the actor reads."""
    torch, _ = _pyg()
    return SimpleNamespace(
        x=torch.from_numpy(np.ascontiguousarray(g["x"])),
        edge_index=torch.from_numpy(np.ascontiguousarray(g["edge_index"])),
        edge_type=torch.from_numpy(np.ascontiguousarray(g["edge_type"])),
        edge_attr=torch.from_numpy(np.ascontiguousarray(g["edge_attr"])),
    )


def shield_caps(b: Any) -> Any:
    """Each vertex's shield cap [m/s^2], read back from the batch's `cap` feature."""
    return b.x[:, CAP] * CAP_SCALE


def limit_straight_through(applied: Any, raw: Any) -> Any:
    """`applied` (a limit of `raw`: the shield's cap, the speed governor) whose gradient is
    `raw`'s, as if the limit were not there: above it the actor still learns whether less would
    be better, instead of feeling nothing and riding the limit (docs/rl.md)."""
    return applied.detach() + raw - raw.detach()


def make_networks(extra_node_inputs: int = 0) -> Any:
    torch, pyg = _pyg()
    nn = torch.nn
    conv = pyg.nn

    class Body(nn.Module):  # type: ignore[misc, name-defined]
        """Encoders, then RGCN - GAT - RGCN message passing over the scene graph."""

        def __init__(self, node_inputs: int) -> None:
            super().__init__()
            self.node = nn.Sequential(nn.Linear(node_inputs, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, HIDDEN))
            self.edge = nn.Sequential(nn.Linear(len(EDGE_FEATURES), EDGE_HIDDEN), nn.ReLU())
            self.rgcn1 = conv.RGCNConv(HIDDEN, HIDDEN, num_relations=2)
            self.gat = conv.GATConv(HIDDEN, HIDDEN, heads=HEADS, concat=False, edge_dim=EDGE_HIDDEN)
            self.rgcn2 = conv.RGCNConv(HIDDEN, HIDDEN, num_relations=2)

        def forward(self, x: Any, b: Any) -> Any:
            h = torch.relu(self.node(x))
            e = self.edge(b.edge_attr)
            h = torch.relu(self.rgcn1(h, b.edge_index, b.edge_type)) + h
            h = torch.relu(self.gat(h, b.edge_index, e)) + h
            return torch.relu(self.rgcn2(h, b.edge_index, b.edge_type)) + h

    class Actor(nn.Module):  # type: ignore[misc, name-defined]
        def __init__(self, speed_governor: float | None = None) -> None:
            """`speed_governor` tau [s]: the acceleration is at most (v_max - v) / tau, what
            reaches the speed limit within tau (None: no governor)."""
            super().__init__()
            self.speed_governor = speed_governor
            self.body = Body(len(NODE_FEATURES))
            self.head = nn.Sequential(nn.Linear(HIDDEN, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 1))
            # Start near zero acceleration rather than the range's middle (-1.5 m/s^2).
            with torch.no_grad():
                self.head[-1].bias.fill_(
                    float(np.arctanh(-(ACCEL_MIN + ACCEL_MAX) / (ACCEL_MAX - ACCEL_MIN)))
                )

        def forward(self, b: Any) -> Any:
            """An acceleration per vertex [m/s^2], in [ACCEL_MIN, ACCEL_MAX]."""
            u = torch.tanh(self.head(self.body(b.x, b)).squeeze(-1))
            a = ACCEL_MIN + (u + 1.0) * 0.5 * (ACCEL_MAX - ACCEL_MIN)
            if self.speed_governor is None:
                return a
            v, v_max = b.x[:, SPEED] * NODE_SCALES[SPEED], b.x[:, V_MAX] * NODE_SCALES[V_MAX]
            return limit_straight_through(torch.minimum(a, (v_max - v) / self.speed_governor), a)

    class Critic(nn.Module):  # type: ignore[misc, name-defined]
        def __init__(self) -> None:
            super().__init__()
            self.body = Body(len(NODE_FEATURES) + 2)
            self.head = nn.Sequential(nn.Linear(3 * HIDDEN, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 1))

        def forward(self, b: Any, action: Any, straight_through: bool = False) -> Any:
            """Q of every vertex (its own return; read for the CAVs): its features after message
            passing with the CAVs' actions as inputs, beside the scene's mean and max. An action
            enters as what the shield lets through, min(action, cap), and what it cuts off: above
            the cap only the shield's penalty changes, and a critic told the raw action alone
            would have to learn that flat stretch from noise (and the actor drift along it).
            `straight_through`: for the actor's gradient, min(action, cap) passes the gradient
            on above the cap too, so that an actor cut by the shield still learns whether less
            than the cap would be better (otherwise it only feels the small shield penalty, and
            rides the cap: docs/rl.md)."""
            cap = shield_caps(b)
            shielded = torch.minimum(action, cap)
            if straight_through:
                shielded = limit_straight_through(shielded, action)
            let_through = shielded / ACCEL_MAX
            cut_off = torch.relu(action - cap) / ACCEL_MAX
            a = torch.where(b.cav.unsqueeze(-1), torch.stack([let_through, cut_off], -1), 0.0)
            h = self.body(torch.cat([b.x, a], dim=-1), b)
            n = b.num_graphs
            pooled = torch.cat(
                [conv.global_mean_pool(h, b.batch, n), conv.global_max_pool(h, b.batch, n)], dim=-1
            )
            return self.head(torch.cat([h, pooled[b.batch]], dim=-1)).squeeze(-1)

    return Actor, Critic


__all__ = ["EDGE_HIDDEN", "HEADS", "HIDDEN", "make_networks", "one_graph", "shield_caps", "to_batch"]
