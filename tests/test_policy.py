"""Tests of training.policy: the feature extractors, the settling policy and the controller."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import swarm_env
from training.args import TrainArgs
from training.policy import (
    LocalNeighbourhoodExtractor,
    NeighbourhoodExtractor,
    PolicyController,
    SettlingPolicy,
    observation_kind,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
SHIPPED = REPO_ROOT / "training" / "checkpoints"
SHIPPED_BUDGET_BYTES = 5 * 2**20
"""The size cap on everything shipped under training/checkpoints/."""


def _tiny_args(out_dir: Path, **overrides: object) -> TrainArgs:
    fields: dict[str, object] = {
        "out_dir": out_dir, "total_timesteps": 256, "n_envs": 2, "n_agents": (4,),
        "max_steps": 20, "n_steps": 16, "batch_size": 64, "n_epochs": 1, "slot_hidden": 8,
        "slot_channels": 2, "slot_pooled": 4, "net_arch": (16,), "eval_every": 0,
        "checkpoint_every": 0, "progress_bar": False, "tensorboard": False,
    }
    fields.update(overrides)
    return TrainArgs(**fields)  # type: ignore[arg-type]


def test_shipped_checkpoint_is_small_loads_and_acts_at_any_n() -> None:
    total = sum(f.stat().st_size for f in SHIPPED.rglob("*") if f.is_file())
    assert total < SHIPPED_BUDGET_BYTES
    card = json.loads((SHIPPED / "ppo_scratch.json").read_text())
    assert card["command"].startswith("swarm-env train ")
    args = TrainArgs.from_json(card["args"])  # the card still describes a valid run
    assert not args.bc  # the headline policy is learned from scratch
    controller = PolicyController.load(SHIPPED / "ppo_scratch.zip")
    for n in (4, 10):
        env = swarm_env.parallel_env(scenario="random_cluster", n_agents=n)
        obs, _ = env.reset(seed=0)
        actions = controller(obs)
        assert set(actions) == set(env.possible_agents)
        assert all(np.isfinite(a).all() and np.abs(a).max() <= 1.0 for a in actions.values())


def test_shipped_clone_of_lattice_loads_with_its_card_and_deadband() -> None:
    card = json.loads((SHIPPED / "dagger_lattice.json").read_text())
    args = TrainArgs.from_json(card["arguments"])
    assert args.bc and args.bc_expert == "lattice"
    controller = PolicyController.load(SHIPPED / "dagger_lattice.zip")
    assert controller.policy.deadband == pytest.approx(0.01)
    for n in (4, 20):
        env = swarm_env.parallel_env(scenario="random_cluster", n_agents=n)
        obs, _ = env.reset(seed=0)
        actions = controller(obs)
        assert set(actions) == set(env.possible_agents)
        assert all(np.isfinite(a).all() and np.abs(a).max() <= 1.0 for a in actions.values())


# -- the policy network ----------------------------------------------------------------------------
def _extractor_and_obs(
    n_agents: int = 6,
) -> tuple[NeighbourhoodExtractor, swarm_env.ObservationLayout, np.ndarray]:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=n_agents)
    obs, _ = env.reset(seed=0)
    torch.manual_seed(0)
    extractor = NeighbourhoodExtractor(env.observation_space(env.possible_agents[0]), 16, 3, 5)
    return extractor, env.layout, np.stack(list(obs.values()))


def _features(extractor: NeighbourhoodExtractor, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return extractor(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)


def test_extractor_is_invariant_to_slot_order_and_ignores_empty_entries() -> None:
    extractor, layout, obs = _extractor_and_obs()
    k = layout.max_neighbors
    base = _features(extractor, obs)
    rng = np.random.default_rng(0)
    perm_s, perm_t = rng.permutation(k), rng.permutation(k)
    shuffled = obs.copy()
    for f in layout.fields:
        x = layout.get(obs, f.name).copy()
        if f.name.startswith("nbr_pair"):
            x = x[:, perm_s][:, :, perm_s]  # both axes are this robot's slots
        elif f.name.startswith("nbr"):
            x = x[:, perm_s]
        else:
            x = x[:, perm_s][:, :, perm_t]  # hop entries: slot s, then neighbour s's slot t
        shuffled[:, layout.slices[f.name]] = x.reshape(obs.shape[0], -1)
    assert np.allclose(_features(extractor, shuffled), base, atol=1e-5)
    garbage = obs.copy()
    empty = layout.get(obs, "hop_valid") < 0.5
    theta = layout.get(garbage, "hop_theta").copy()
    theta[empty] = 2.5
    garbage[:, layout.slices["hop_theta"]] = theta.reshape(obs.shape[0], -1)
    assert empty.any()
    assert np.allclose(_features(extractor, garbage), base, atol=1e-6)


def test_extractor_vectors_rotate_with_the_world() -> None:
    extractor, layout, obs = _extractor_and_obs()
    angle = 0.7
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    turned = obs.copy()
    for name in ("nbr_rel_pos", "hop_rel_pos"):
        x = layout.get(obs, name).astype(np.float64) @ rot.T
        turned[:, layout.slices[name]] = x.reshape(obs.shape[0], -1)
    base, after = _features(extractor, obs), _features(extractor, turned)
    c = extractor.channels
    vectors = 2 * c
    assert np.allclose(after[:, 2 * vectors :], base[:, 2 * vectors :], atol=1e-4)
    expected = (base[:, : 2 * vectors].reshape(-1, vectors, 2) @ rot.T).reshape(-1, 2 * vectors)
    assert np.allclose(after[:, : 2 * vectors], expected, atol=1e-4)


def test_policy_controller_acts_on_the_observation_dict_deterministically(tmp_path: Path) -> None:
    from training.train import build_model, make_vec_env

    args = _tiny_args(tmp_path)
    model = build_model(args, make_vec_env(args))
    controller = PolicyController(model)
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
    obs, _ = env.reset(seed=1)
    first, second = controller(obs), controller(obs)
    assert set(first) == set(obs)
    for agent, action in first.items():
        assert action.shape == (2,) and action.dtype == np.float32
        assert np.all(np.abs(action) <= 1.0)
        assert np.array_equal(action, second[agent])
    with pytest.raises(ValueError, match="another max_neighbors"):
        controller.act(np.zeros((2, 5), np.float32))
    assert controller({}) == {}


# -- the local observation's extractor -------------------------------------------------------
def _local_extractor_and_obs(n_agents: int = 7):
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=n_agents,
                                 observation="local")
    obs, _ = env.reset(seed=2)
    torch.manual_seed(0)
    space = env.observation_space(env.possible_agents[0])
    return LocalNeighbourhoodExtractor(space, 16, 3, 5), env.layout, np.stack(list(obs.values()))


def test_local_extractor_is_invariant_to_slot_order() -> None:
    extractor, layout, obs = _local_extractor_and_obs()
    perm = np.random.default_rng(1).permutation(layout.max_neighbors)
    shuffled = obs.copy()
    for f in layout.fields:
        x = layout.get(obs, f.name)[:, perm]
        shuffled[:, layout.slices[f.name]] = x.reshape(obs.shape[0], -1)
    assert not np.array_equal(shuffled, obs)
    assert np.allclose(_features(extractor, shuffled), _features(extractor, obs), atol=1e-5)


def test_local_extractor_vectors_rotate_with_the_world() -> None:
    extractor, layout, obs = _local_extractor_and_obs()
    angle = -1.1
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    turned = obs.copy()
    x = layout.get(obs, "nbr_rel_pos").astype(np.float64) @ rot.T
    turned[:, layout.slices["nbr_rel_pos"]] = x.reshape(obs.shape[0], -1)
    base, after = _features(extractor, obs), _features(extractor, turned)
    vectors = 2 * extractor.channels
    assert np.allclose(after[:, 2 * vectors :], base[:, 2 * vectors :], atol=1e-4)
    expected = (base[:, : 2 * vectors].reshape(-1, vectors, 2) @ rot.T).reshape(-1, 2 * vectors)
    assert np.allclose(after[:, : 2 * vectors], expected, atol=1e-4)


def test_observation_kind_is_read_from_the_size() -> None:
    for kind in ("two_hop", "local"):
        env = swarm_env.parallel_env(scenario="chain", n_agents=5, observation=kind)
        assert observation_kind(env.layout.size) == kind
    with pytest.raises(ValueError, match="matches the kinds"):
        observation_kind(7)


# -- the settling policy ---------------------------------------------------------------------------
def _policy(tmp_path: Path, deadband: float):
    from training.train import build_model, make_vec_env

    args = _tiny_args(tmp_path, deadband=deadband)
    return build_model(args, make_vec_env(args))


def test_deadband_shrinks_the_mean_action_by_its_norm(tmp_path: Path) -> None:
    plain = _policy(tmp_path / "plain", 0.0).policy
    shrunk = _policy(tmp_path / "shrunk", 0.0).policy
    assert isinstance(shrunk, SettlingPolicy)
    shrunk.load_state_dict(plain.state_dict())
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
    obs, _ = env.reset(seed=0)
    x = torch.as_tensor(np.stack(list(obs.values())))
    with torch.no_grad():
        mean = plain.get_distribution(x).distribution.mean
        norm = torch.linalg.vector_norm(mean, dim=-1, keepdim=True)
        shrunk.deadband = float(norm.median())
        got = shrunk.get_distribution(x).distribution.mean
    expected = mean * torch.clamp(1.0 - shrunk.deadband / norm, min=0.0)
    assert torch.allclose(got, expected, atol=1e-7)
    assert (got[norm[:, 0] <= shrunk.deadband] == 0).all()
    assert (got[norm[:, 0] > shrunk.deadband] != 0).any()


def test_deadband_survives_save_and_load(tmp_path: Path) -> None:
    model = _policy(tmp_path, 0.25)
    model.save(tmp_path / "m.zip")
    controller = PolicyController.load(tmp_path / "m.zip")
    assert isinstance(controller.policy, SettlingPolicy)
    assert controller.policy.deadband == 0.25


def test_a_negative_deadband_is_rejected() -> None:
    with pytest.raises(ValueError, match="deadband must be >= 0"):
        TrainArgs(deadband=-0.1)


def test_a_mean_inside_the_deadband_still_gets_a_gradient(tmp_path: Path) -> None:
    policy = _policy(tmp_path, 0.0).policy
    policy.deadband = 1e3  # every mean is inside: the forward pass is all zeros
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
    obs, _ = env.reset(seed=0)
    x = torch.as_tensor(np.stack(list(obs.values())))
    dist = policy.get_distribution(x)
    assert torch.count_nonzero(dist.distribution.mean) == 0
    dist.log_prob(torch.full((4, 2), 0.5)).sum().backward()
    grad = policy.action_net.weight.grad
    assert grad is not None and torch.count_nonzero(grad) > 0


def _dense_two_hop(ext: NeighbourhoodExtractor, obs: torch.Tensor) -> torch.Tensor:
    """The extractor's sums written over the whole (K, K) hop table, masked afterwards."""
    lay, c, m = ext.layout, ext.channels, obs.shape[0]

    def get(name: str) -> torch.Tensor:
        return obs[:, lay.slices[name]].reshape(m, *lay.shapes[name])

    rel, valid = get("nbr_rel_pos"), get("nbr_valid")[..., None]
    dist = torch.linalg.vector_norm(rel, dim=-1, keepdim=True)
    slot_inv = torch.cat([dist, valid, get("nbr_is_relay")[..., None], get("nbr_phase")], -1)
    k = slot_inv.shape[1]
    mask = get("hop_valid")[..., None]
    theta = get("hop_theta")[..., None]
    pair_inv = torch.cat(
        [slot_inv[:, :, None].expand(-1, -1, k, -1),
         torch.linalg.vector_norm(get("hop_rel_pos"), dim=-1, keepdim=True), mask,
         get("hop_is_self")[..., None], get("hop_is_relay")[..., None],
         get("hop_is_my_neighbor")[..., None], theta, theta.abs(), get("hop_phase"),
         get("hop_my_phase")], -1)
    pair_out = (ext.pair_net(pair_inv) * mask).sum(2)
    slot_out = ext.slot_net(torch.cat([slot_inv, pair_out[..., c:]], -1)) * valid
    rot = torch.stack([rel[..., 1], -rel[..., 0]], -1)
    along = torch.einsum("mkc,mkd->mcd", slot_out[..., :c], rel).reshape(m, -1)
    across = torch.einsum("mkc,mkd->mcd", slot_out[..., c : 2 * c] + pair_out[..., :c], rot)
    return torch.cat([along, across.reshape(m, -1), slot_out[..., 2 * c :].sum(1)], -1)


def test_packed_extractor_equals_the_dense_sums_in_value_and_gradient() -> None:
    # The extractor runs its MLPs on the filled entries only; the dense sums are the reference.
    extractor, _, obs = _extractor_and_obs(n_agents=9)
    x = torch.as_tensor(obs)
    packed, dense = extractor(x), _dense_two_hop(extractor, x)
    torch.testing.assert_close(packed, dense, rtol=1e-5, atol=1e-5)
    grads = []
    for out in (packed, dense):
        extractor.zero_grad()
        (out**2).sum().backward(retain_graph=True)
        grads.append([p.grad.clone() for p in extractor.parameters()])
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


def test_packed_local_extractor_equals_the_dense_pair_sums() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=8, observation="local")
    obs, _ = env.reset(seed=2)
    torch.manual_seed(1)
    ext = LocalNeighbourhoodExtractor(env.observation_space("robot_0"), 16, 3, 5)
    x = torch.as_tensor(np.stack(list(obs.values())))
    lay, m = ext.layout, x.shape[0]
    rel = x[:, lay.slices["nbr_rel_pos"]].reshape(m, -1, 2)
    valid = x[:, lay.slices["nbr_valid"]]
    captured = {}

    def record(module: torch.nn.Module, inputs: tuple[torch.Tensor], output: torch.Tensor) -> None:
        captured["rows"] = inputs[0].shape[0]

    handle = ext.pair_net.register_forward_hook(record)
    ext(x)
    handle.remove()
    filled = valid.sum(1)
    # One pair MLP row per ordered pair of distinct filled slots, no more.
    assert captured["rows"] == int((filled * (filled - 1)).sum())
    assert rel.shape[1] == lay.max_neighbors


def test_policy_controller_acts_with_one_torch_thread_and_restores_the_callers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from training.train import build_model, make_vec_env

    args = _tiny_args(tmp_path)
    model = build_model(args, make_vec_env(args))
    seen: list[int] = []
    predict = model.policy.predict

    def recording(*a: object, **k: object) -> object:
        seen.append(torch.get_num_threads())
        return predict(*a, **k)

    monkeypatch.setattr(model.policy, "predict", recording)
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
    obs, _ = env.reset(seed=1)
    callers = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        PolicyController(model)(obs)
        PolicyController(model, threads=None)(obs)
        assert seen == [1, 2] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(callers)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="threads must be an int >= 1 or None"):
            PolicyController(model, threads=bad)  # type: ignore[arg-type]


# -- the equivariant action head -------------------------------------------------------------------
def _turned(layout: swarm_env.ObservationLayout, obs: np.ndarray, angle: float) -> np.ndarray:
    """The stacked observations of the same swarm rotated by ``angle`` about any point."""
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    turned = obs.copy()
    for name in ("nbr_rel_pos", "hop_rel_pos"):
        x = layout.get(obs, name).astype(np.float64) @ rot.T
        turned[:, layout.slices[name]] = x.reshape(obs.shape[0], -1)
    return turned


def _mean_actions(policy: SettlingPolicy, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        x = torch.as_tensor(obs, dtype=torch.float32)
        return policy.get_distribution(x).distribution.mean.numpy().astype(np.float64)


@pytest.mark.parametrize("critic", ["local", "team"])
def test_the_equivariant_head_rotates_the_action_with_the_world(
    tmp_path: Path, critic: str
) -> None:
    from training.train import build_model, make_vec_env

    heads = {}
    for head in ("linear", "equivariant"):
        args = _tiny_args(tmp_path / head, action_head=head, critic=critic)
        heads[head] = build_model(args, make_vec_env(args)).policy
    policy = heads["equivariant"]
    assert [name for name, _ in policy.action_net.named_parameters()] == ["weight"]  # no bias
    with torch.no_grad():  # weights of the size a trained policy has
        policy.action_net.weight.copy_(torch.linspace(-1.0, 1.0, policy.action_net.vectors))
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=6)
    obs = np.stack(list(env.reset(seed=0)[0].values()))
    angle = 0.7
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    # The team critic's block is appended after the observation; the actor ignores it.
    width = policy.observation_space.shape[0]
    pad = np.zeros((obs.shape[0], width - obs.shape[1]), np.float32)
    plain, turned = (np.hstack([o, pad]) for o in (obs, _turned(env.layout, obs, angle)))
    base = _mean_actions(policy, plain)
    assert np.abs(base).max() > 0.05  # the check below is not on actions of zero
    np.testing.assert_allclose(_mean_actions(policy, turned), base @ rot.T, atol=1e-4)
    # SB3's linear head mixes x and y and adds a bias: it does not rotate with the world.
    linear = heads["linear"]
    with torch.no_grad():
        linear.action_net.weight.normal_(0.0, 1.0)
    moved = _mean_actions(linear, turned) - _mean_actions(linear, plain) @ rot.T
    assert np.abs(moved).max() > 0.05


def test_the_equivariant_head_survives_save_and_load(tmp_path: Path) -> None:
    from training.train import build_model, make_vec_env

    args = _tiny_args(tmp_path, action_head="equivariant", deadband=0.01)
    model = build_model(args, make_vec_env(args))
    model.save(tmp_path / "m.zip")
    controller = PolicyController.load(tmp_path / "m.zip")
    assert controller.policy.action_head == "equivariant"
    torch.testing.assert_close(
        controller.policy.action_net.weight, model.policy.action_net.weight
    )
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
    obs, _ = env.reset(seed=1)
    # One batched forward against one per robot: equal up to float32 summation order.
    np.testing.assert_allclose(
        np.stack(list(controller(obs).values())),
        np.stack([model.predict(o, deterministic=True)[0] for o in obs.values()]).clip(-1, 1),
        atol=1e-6,
    )


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"action_head": "spin"}, "action_head must be one of"),
        ({"action_head": "equivariant", "policy": "mlp"}, "needs algo='ppo' and policy='slots'"),
        ({"action_head": "equivariant", "algo": "sac"}, "needs algo='ppo' and policy='slots'"),
    ],
)
def test_a_bad_action_head_is_rejected(overrides: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrainArgs(**overrides)  # type: ignore[arg-type]
