"""The RL planner's environment as others would use it: the batched vector API, Gymnasium's and
PettingZoo's own API checks, and graphs ready for PyTorch Geometric."""

import warnings

import numpy as np
import pytest

import cimkit
from cimkit import rl
from cimkit._core import ACCEL_RANGE
from cimkit.rl import env as E

gymnasium = pytest.importorskip("gymnasium")
pettingzoo = pytest.importorskip("pettingzoo")


def test_the_vector_env_gives_graphs_and_rewards_by_term(ulm_lehr):
    env = E.TrafficVecEnv([ulm_lehr], worlds=3, episode=4.0, seed=2)
    obs, _ = env.reset()
    assert len(obs) == 3
    ended = 0
    for _ in range(45):
        acts = [np.where(o["is_cav"], 0.5, 0.0) for o in obs]
        obs, rewards, terminated, truncated, _ = env.step(acts)
        ended += int(truncated.sum())
        assert set(rewards) == set(rl.REWARD_TERMS)
        for w, o in enumerate(obs):
            n = len(o["ids"])
            assert o["x"].shape == (n, len(rl.NODE_FEATURES)) and o["x"].dtype == np.float32
            assert o["edge_index"].shape[0] == 2 and o["edge_index"].shape[1] == len(o["edge_type"])
            assert o["edge_attr"].shape == (len(o["edge_type"]), len(rl.EDGE_FEATURES))
            assert (o["edge_index"] < n).all() and set(o["edge_type"]) <= {0, 1}
            assert len(rewards["speed"][w]) == len(o["reward_ids"]) == len(terminated[w])
            hdv = ~np.isin(o["reward_ids"], o["ids"][o["is_cav"]]) if not truncated[w] else None
            if hdv is not None:
                assert all((rewards[k][w][hdv] == 0).all() for k in rl.REWARD_TERMS)
    assert ended == 3, "every 4 s episode ended once in 4.5 s and started over"
    with pytest.raises(E.CimkitError, match="2 action lists for 3 worlds"):
        env.step([np.zeros(1)] * 2)


def test_pettingzoo_parallel_api_with_the_defaults_as_agents_come_and_go():
    from pettingzoo.test import parallel_api_test

    parallel_api_test(E.make_parallel_env(), num_cycles=1000)


def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(E.make_gym_env(episode=5.0).unwrapped, skip_render_check=True)


def test_graphs_load_into_pytorch_geometric(ulm_lehr):
    pyg = pytest.importorskip("torch_geometric")
    import torch

    env = E.TrafficVecEnv([ulm_lehr], worlds=2, seed=1)
    obs, _ = env.reset()
    batch = pyg.data.Batch.from_data_list(
        [
            pyg.data.Data(
                x=torch.from_numpy(o["x"]),
                edge_index=torch.from_numpy(o["edge_index"]),
                edge_type=torch.from_numpy(o["edge_type"]),
                edge_attr=torch.from_numpy(o["edge_attr"]),
            )
            for o in obs
        ]
    )
    conv = pyg.nn.RGCNConv(len(rl.NODE_FEATURES), 8, num_relations=2)
    assert conv(batch.x, batch.edge_index, batch.edge_type).shape == (batch.num_nodes, 8)


def test_the_teacher_acts_within_the_shield_and_does_not_crash(ulm_lehr):
    env = E.TrafficVecEnv([ulm_lehr], worlds=2, seed=4)
    obs, _ = env.reset()
    collisions, cut = 0, 0.0
    cap = rl.NODE_FEATURES.index("cap")
    cap_scale = rl.NODE_SCALES[cap]
    for _ in range(100):
        acts = env.teacher_actions()
        for o, a in zip(obs, acts, strict=True):
            assert len(a) == len(o["ids"]) and (a[~o["is_cav"]] == 0).all()
            assert (a[o["is_cav"]] <= o["x"][o["is_cav"], cap] * cap_scale + 1e-4).all(), "within the cap"
        obs, rewards, terminated, _, _ = env.step(acts)
        collisions += sum(int(t.sum()) for t in terminated)
        cut += sum(float(r.sum()) for r in rewards["shield"])
    assert collisions == 0
    assert cut == 0.0, "the shield never had to cut the teacher"
    assert all(np.isfinite(o["x"]).all() for o in obs)


def test_the_shield_breaks_a_circle_of_claims_that_once_stood_for_good():
    # The held-out worlds of training seed 2: in world 3 three CAVs, each held for another's
    # claim, stood from 12 s to the episode's end (the teacher then earned 0.367 per CAV-second
    # there, 0.625 with the circle broken; docs/rl.md).
    env = E.TrafficVecEnv(worlds=4, demand=(200.0, 500.0), seed=1_000_002)
    obs, _ = env.reset()
    speed = rl.NODE_FEATURES.index("speed")
    standing: dict[int, int] = {}
    longest = 0
    for _ in range(450):
        obs, *_ = env.step(env.teacher_actions())
        o = obs[3]
        slow = o["ids"][o["is_cav"] & (o["x"][:, speed] * rl.NODE_SCALES[speed] < 0.1)]
        standing = {int(i): standing.get(int(i), 0) + 1 for i in slow}
        longest = max([longest, *standing.values()])
    assert longest * 0.1 < 15.0, f"a CAV stood {longest * 0.1:.1f} s"


def test_the_critic_values_every_vehicle_even_in_a_batch_with_an_empty_scene(ulm_lehr):
    pytest.importorskip("torch_geometric")
    import torch

    from cimkit.rl.nets import make_networks, to_batch

    env = E.TrafficVecEnv([ulm_lehr], worlds=2, seed=1)
    obs, _ = env.reset()
    empty = {k: v[:0] for k, v in obs[0].items() if k in ("x", "edge_type", "edge_attr", "ids", "is_cav")}
    empty["edge_index"] = obs[0]["edge_index"][:, :0]
    graphs = [obs[0], empty, obs[1]]
    actor, critic = (net() for net in make_networks())
    b = to_batch(graphs)
    q = critic(b, actor(b))
    assert q.shape == (len(obs[0]["ids"]) + len(obs[1]["ids"]),)
    assert torch.isfinite(q).all()


def test_the_actors_gradient_passes_the_shields_cap_only_where_asked(ulm_lehr):
    """Above the cap the shield lets the cap through whatever the action: the critic's value is
    flat there but for the cut, and only the straight-through pass tells the actor the slope of
    what is let through."""
    pytest.importorskip("torch_geometric")
    import torch

    from cimkit.rl.nets import make_networks, shield_caps, to_batch

    env = E.TrafficVecEnv([ulm_lehr], worlds=1, seed=1)
    obs, _ = env.reset()
    torch.manual_seed(0)
    _, critic = (net() for net in make_networks())
    b = to_batch(obs)
    cap = shield_caps(b)
    for offset, passes in ((0.5, True), (-0.5, False)):  # above the cap, below it
        grads = []
        for straight in (False, True):
            action = (cap + offset).clone().requires_grad_(True)
            q = critic(b, action, straight_through=straight)
            (g,) = torch.autograd.grad(q[b.cav].sum(), action)
            grads.append((q.detach(), g[b.cav]))
        (q0, g0), (q1, g1) = grads
        assert torch.equal(q0, q1)
        assert (not torch.allclose(g0, g1)) is passes


def test_the_actors_pull_to_the_cap_counts_only_what_the_shield_would_cut_of_the_cavs(ulm_lehr):
    pytest.importorskip("torch_geometric")
    import torch

    from cimkit.rl.nets import shield_caps, to_batch
    from cimkit.rl.training import over_the_cap

    env = E.TrafficVecEnv([ulm_lehr], worlds=1, seed=1)
    obs, _ = env.reset()
    b = to_batch(obs)
    assert b.cav.any() and not b.cav.all(), "a scene of CAVs and HDVs"
    cap = shield_caps(b)
    assert float(over_the_cap(cap - 0.5, b)) == 0.0
    # HDVs far above "their" cap do not count: only what the shield cuts of a CAV's action.
    pi = torch.where(b.cav, cap + 0.5, cap + 9.0)
    assert float(over_the_cap(pi, b)) == pytest.approx(0.25)


def test_the_environments_take_the_human_driver_model_and_refuse_an_unknown_one(ulm_lehr):
    for human in ("gap-acceptance", "predictive"):
        env = E.TrafficVecEnv([ulm_lehr], worlds=1, episode=2.0, seed=3, human_driver=human)
        obs, _ = env.reset()
        for _ in range(5):
            obs, *_ = env.step([np.zeros(len(obs[0]["ids"]))])
    with pytest.raises(cimkit.errors.ConfigError, match="reckless"):
        E.TrafficVecEnv([ulm_lehr], worlds=1, human_driver="reckless")
    gym_env = E.make_gym_env(maps=[ulm_lehr], episode=2.0, human_driver="gap-acceptance")
    assert gym_env.vec.human_driver == "gap-acceptance"


def test_the_node_scales_give_the_features_back_in_metres_and_metres_per_second(ulm_lehr):
    env = E.TrafficVecEnv([ulm_lehr], worlds=1, demand=(500.0, 500.0), seed=5)
    obs, _ = env.reset()
    for _ in range(40):
        before = obs[0]
        obs, *_ = env.step([env.teacher_actions()[0]])
    f = {name: k for k, name in enumerate(rl.NODE_FEATURES)}
    scale = np.array(rl.NODE_SCALES, np.float32)
    now, then = obs[0]["x"] * scale, before["x"] * scale
    limits = np.abs(now[:, f["v_max"], None] - np.array([8.33, 11.11])).min(axis=1)
    assert (limits < 0.01).all(), "the junction's speed limits (30 and 40 km/h)"
    row = {i: k for k, i in enumerate(before["ids"].tolist())}
    both = [(k, row[i]) for k, i in enumerate(obs[0]["ids"].tolist()) if i in row]
    assert len(both) >= 3
    a, b = (np.array(x) for x in zip(*both, strict=True))
    # Over the 0.1 s step each vehicle moves by its mean speed times the step.
    travelled = then[b, f["d_entry"]] - now[a, f["d_entry"]]
    np.testing.assert_allclose(travelled, 0.05 * (then[b, f["speed"]] + now[a, f["speed"]]), atol=1e-3)


def test_platoon_episodes_start_as_the_papers_scenarios_with_the_arrivals_after(ulm_lehr):
    f = {name: k for k, name in enumerate(rl.NODE_FEATURES)}
    scale = np.array(rl.NODE_SCALES, np.float32)
    env = E.TrafficVecEnv([ulm_lehr], worlds=8, platoons=1.0, seed=3)
    obs, _ = env.reset()
    for o in obs:
        x = o["x"] * scale
        assert 2 <= len(x) <= 8
        # 65 m before the entry, then every 15 m, at 8 m/s: no gaps.
        slots = sorted({round(float(d)) for d in x[:, f["d_entry"]]})
        assert slots == [65, 80, 95, 110][: len(slots)], slots
        np.testing.assert_allclose(x[:, f["speed"]], 8.0, atol=1e-6)
    first = [set(o["ids"].tolist()) for o in obs]
    for _ in range(140):
        obs, *_ = env.step(env.teacher_actions())
    assert all(set(o["ids"].tolist()) <= ids for o, ids in zip(obs, first, strict=True)), (
        "no arrival before 15 s"
    )
    continuous = E.TrafficVecEnv([ulm_lehr], worlds=8, seed=3)
    assert all(len(o["x"]) == 3 for o in continuous.reset()[0]), "continuous: one per approach at t = 0"


def test_the_flat_observation_has_the_nearest_vehicles_first_and_a_presence_column(ulm_lehr):
    env = E.TrafficVecEnv([ulm_lehr], worlds=1, demand=(700.0, 700.0), seed=5)
    obs, _ = env.reset()
    for _ in range(80):  # 8 s: vehicles on every approach, some inside the junction
        obs, *_ = env.step([env.teacher_actions()[0]])
    g = obs[0]
    n = len(g["ids"])
    flat, order = E.flat_observation(g, vehicles=n + 3)
    assert flat.dtype == np.float32 and flat.shape == (n + 3, len(E.KINEMATICS))
    assert (flat[:n, 0] == 1).all() and (flat[n:] == 0).all() and (order[n:] == -1).all()
    assert sorted(order[:n]) == list(range(n)), "every vehicle once"
    d_entry = flat[:n, E.KINEMATICS.index("d_entry")]
    ahead = d_entry[d_entry > 0]
    assert (np.diff(ahead) >= 0).all(), "before the entry: nearest first"
    np.testing.assert_allclose(flat[:n, 5:], g["x"][order[:n]])
    assert np.abs(flat[:n, 1:3]).max() < 300.0 / E.POSITION_SCALE, "positions around the junction"
    few, _ = E.flat_observation(g, vehicles=2)
    np.testing.assert_array_equal(few, flat[:2])
    np.testing.assert_allclose(E.scaled_accelerations([-1.0, 1.0, 7.0]), [*ACCEL_RANGE, ACCEL_RANGE[1]])


def test_stable_baselines3_ppo_trains_on_the_flat_observation_and_check_env_warns_of_nothing(ulm_lehr):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    env = E.make_gym_env(observation="kinematics", maps=[ulm_lehr], episode=10.0, seed=3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []
    model = sb3.PPO("MlpPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=0, device="cpu")
    model.learn(2048)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
    _, reward, _, _, info = env.step(action)
    assert np.isfinite(reward) and set(info["reward_terms"]) == set(rl.REWARD_TERMS)
    with pytest.raises(cimkit.errors.CimkitError, match="observation"):
        E.make_gym_env(observation="pixels")


def test_the_cavs_own_planners_step_as_the_baseline_and_poses_follow_the_episode(ulm_lehr):
    env = E.TrafficVecEnv([ulm_lehr], worlds=2, episode=1.0, seed=6)
    obs, _ = env.reset()
    ended = 0
    for k in range(25):  # over two episode ends
        obs, rewards, _, truncated, _ = env.step_own_planners() if k % 2 else env.step(env.teacher_actions())
        ended += int(truncated.sum())
        for g in obs:
            assert g["pose"].shape == (len(g["ids"]), 3), "one pose per vehicle of this episode's graph"
            E.flat_observation(g)
        assert all(np.isfinite(v).all() for terms in rewards.values() for v in terms)
        assert all((r == 0).all() for r in rewards["shield"]) or k % 2 == 0, "nothing cut for own planners"
    assert ended >= 2
