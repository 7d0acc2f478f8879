"""The policy network in the core against PyTorch Geometric's, on graphs recorded from real
rollouts and on random ones, and the policy file's checks."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from cimkit import _core, errors
from cimkit import scenarios as S
from cimkit import simulation as sim
from cimkit.edge import EnvironmentModel
from cimkit.rl import policy_file


def recorded_graphs(ulm_lehr, scenario: str, traffic: str, steps: int = 40) -> list[_core.SceneGraph]:
    """The scene graphs of an RL planning run from the scenario's state after 1 s."""
    w = _core.World(ulm_lehr._inner, sim.spawn_arrays(S.by_id(scenario).with_traffic(traffic), ulm_lehr))
    w.run_until(1.0)
    em = EnvironmentModel.from_snapshot(w.snapshot())
    planner, policy = _core.RlPlanner(ulm_lehr._inner), _core.RlPolicy.builtin()
    planner.begin(em.arrays(), em.t)
    graphs = []
    for _ in range(steps):
        g = planner.graph()
        graphs.append(g)
        planner.step(policy.accelerations(g).astype(np.float64))
    return graphs


def test_the_cores_forward_pass_equals_pytorchs_on_recorded_graphs(tmp_path, ulm_lehr):
    torch = pytest.importorskip("torch")
    pytest.importorskip("torch_geometric")
    from cimkit.rl.nets import make_networks, one_graph

    graphs = [
        g for sc in ("pilot-site", "rand-045", "rand-101") for g in recorded_graphs(ulm_lehr, sc, "mixed")
    ]
    assert max(len(g["x"]) for g in graphs) >= 6 and max(g["edge_index"].shape[1] for g in graphs) >= 6
    torch.manual_seed(0)
    fresh = make_networks()[0]()  # untrained weights exercise every layer, not only the trained regime
    path = policy_file.write_policy(tmp_path / "fresh.safetensors", fresh.state_dict())
    governed = make_networks()[0](speed_governor=0.5)
    governed.load_state_dict(fresh.state_dict())
    governed_path = policy_file.write_policy(tmp_path / "governed.safetensors", governed.state_dict(), 0.5)
    for actor, policy in (
        (
            policy_file.load_actor(policy_file.shipped(tmp_path / "shipped.safetensors")),
            _core.RlPolicy.builtin(),
        ),
        (fresh.eval(), _core.RlPolicy.from_file(path)),
        (policy_file.load_actor(governed_path), _core.RlPolicy.from_file(governed_path)),
    ):
        with torch.inference_mode():
            for g in graphs:
                expected = actor(one_graph(g)).numpy()
                np.testing.assert_allclose(policy.accelerations(g), expected, atol=1e-5, rtol=0)


def test_a_graph_without_edges_or_vertices_gets_its_accelerations():
    policy = _core.RlPolicy.builtin()
    empty = {
        "x": np.zeros((0, len(_core.NODE_FEATURES)), np.float32),
        "edge_index": np.zeros((2, 0), np.int64),
        "edge_type": np.zeros(0, np.int64),
        "edge_attr": np.zeros((0, len(_core.EDGE_FEATURES)), np.float32),
    }
    assert policy.accelerations(empty).shape == (0,)
    lone = {**empty, "x": np.ones((1, len(_core.NODE_FEATURES)), np.float32)}
    (a,) = policy.accelerations(lone)
    assert policy.accel_range[0] <= a <= policy.accel_range[1]
    with pytest.raises(errors.QueryError, match="edge 0 names a vertex beyond the 1 there are"):
        policy.accelerations(
            {
                **lone,
                "edge_index": np.array([[0], [3]]),
                "edge_type": np.zeros(1, np.int64),
                "edge_attr": np.zeros((1, len(_core.EDGE_FEATURES)), np.float32),
            }
        )


def _rewrite_metadata(src, dst, **changes):
    tensors, meta = policy_file.read_safetensors(src)
    return policy_file.write_safetensors(dst, tensors, {**meta, **changes})


def test_a_policy_file_for_another_graph_or_format_is_refused_naming_why(tmp_path):
    shipped = policy_file.shipped(tmp_path / "shipped.safetensors")
    cases = [
        ({"node_features": json.dumps(["speed"])}, r'node_features \["speed"\], this cimkit\'s graph has'),
        ({"format": "something-else"}, 'format "something-else" version "1" is not "cimkit-rl-policy"'),
        ({"architecture": "mlp"}, 'architecture "mlp", this cimkit runs'),
        (
            {"hidden": "48"},
            r"tensor 'body\.[\w.]+' has shape \[128, 32\], expected \[96, 32\]",
        ),
    ]
    for k, (change, message) in enumerate(cases):
        bad = _rewrite_metadata(shipped, tmp_path / f"bad{k}.safetensors", **change)
        with pytest.raises(errors.ModelError, match=message):
            _core.RlPolicy.from_file(bad)
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(struct.pack("<Q", 10**9) + b"{}")
    with pytest.raises(errors.ModelError, match="not a safetensors file"):
        _core.RlPolicy.from_file(garbage)
    with pytest.raises(errors.ModelError, match="cannot read"):
        _core.RlPolicy.from_file(tmp_path / "missing.safetensors")
    from cimkit.planners.rl import load_policy

    with pytest.raises(errors.ModelError, match="a PyTorch checkpoint"):
        load_policy(tmp_path / "policy.pt")


def test_a_governed_policy_asks_for_no_more_than_reaching_the_speed_limit(tmp_path, ulm_lehr):
    torch = pytest.importorskip("torch")
    pytest.importorskip("torch_geometric")
    from cimkit.rl.nets import make_networks

    torch.manual_seed(1)
    raw = make_networks()[0]()
    path = policy_file.write_policy(tmp_path / "raw.safetensors", raw.state_dict())
    governed_path = policy_file.write_policy(tmp_path / "governed.safetensors", raw.state_dict(), 0.5)
    plain, governed = _core.RlPolicy.from_file(path), _core.RlPolicy.from_file(governed_path)
    assert plain.speed_governor is None and governed.speed_governor == 0.5
    speed, v_max = (_core.NODE_FEATURES.index(f) for f in ("speed", "v_max"))
    bound_held = bound_binding = 0
    rng = np.random.default_rng(0)
    for g in recorded_graphs(ulm_lehr, "rand-045", "full"):
        # Speeds around the limit, so that the governor binds for some vertices and not others.
        x = g["x"].copy()
        limit = x[:, v_max] * _core.NODE_SCALES[v_max]
        x[:, speed] = limit * rng.uniform(0.9, 1.05, len(x)) / _core.NODE_SCALES[speed]
        g = {**g, "x": x}
        x = x.astype(np.float64)
        bound = (x[:, v_max] * _core.NODE_SCALES[v_max] - x[:, speed] * _core.NODE_SCALES[speed]) / 0.5
        a, b = plain.accelerations(g), governed.accelerations(g)
        np.testing.assert_allclose(b, np.minimum(a, bound), atol=1e-5)
        bound_held += int((a <= bound).sum())
        bound_binding += int((a > bound + 1e-3).sum())
    assert bound_held and bound_binding, "both sides of the governor were exercised"
