"""The centralised critic: the team view, the adapter's critic block, MAPPO end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch  # noqa: E402

import swarm_env  # noqa: E402
from swarm_env.core import StateLayout  # noqa: E402
from swarm_env.vector import BatchEnv  # noqa: E402
from training.args import TrainArgs  # noqa: E402
from training.critic import (  # noqa: E402
    ROW_FEATURES,
    SELF_FEATURES,
    ActorCriticExtractor,
    critic_size,
    team_view,
)
from training.policy import NeighbourhoodExtractor, PolicyController  # noqa: E402
from training.vec_env import SwarmVecEnv  # noqa: E402

ROW = len(ROW_FEATURES)


def _state(layout: StateLayout, **fields: np.ndarray) -> np.ndarray:
    out = np.zeros((1, layout.size), np.float32)
    for name, value in fields.items():
        out[0, layout.slices[name]] = np.asarray(value, np.float32).reshape(-1)
    return out


def test_team_view_of_a_hand_built_three_robot_state() -> None:
    layout = StateLayout(n_agents=3, n_relays=0, radius_bound=1.1)
    phase = np.zeros((3, 3, 3))
    phase[0, 1, 1] = phase[1, 0, 1] = 1.0  # 0-1 CONFINED both ways
    phase[1, 2, 2] = phase[2, 1, 2] = 1.0  # 1-2 NEW
    protected = np.zeros((3, 3))
    protected[0, 1] = protected[1, 0] = 1.0
    state = _state(
        layout,
        robot_pos=[[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]],
        link_phase=phase,
        link_protected=protected,
        alive=[1, 1, 0],
        step_fraction=[0.25],
    )
    view = team_view(layout, state, n_max=4)
    assert view.shape == (1, 3, critic_size(4)) == (1, 3, 3 * ROW + len(SELF_FEATURES))
    rows = view[0, :, : 3 * ROW].reshape(3, 3, ROW)
    own = view[0, :, 3 * ROW :]
    # Robot 0: robot 1 (1 m) first, then robot 2 (sqrt 5 m), then an empty row.
    np.testing.assert_allclose(rows[0, 0], [1, 1, 0, 1, 1, 0, 1, 0, 1, 2, 1])
    np.testing.assert_allclose(rows[0, 1], [1, 1, 2, np.sqrt(5), 0, 0, 0, 0, 0, 1, 0], rtol=1e-6)
    np.testing.assert_array_equal(rows[0, 2], 0.0)
    # Robot 2 (failed): robot 1 first (NEW link, not protected).
    np.testing.assert_allclose(rows[2, 0], [1, 0, -2, 2, 1, 0, 0, 1, 0, 2, 1])
    np.testing.assert_allclose(own, [[1, 1, 1, 0.25, 0.75], [1, 2, 1, 0.25, 0.75],
                                     [0, 1, 0, 0.25, 0.75]])


def test_team_view_is_invariant_to_relabelling() -> None:
    env = BatchEnv(2, swarm_env.EnvConfig(scenario="random_cluster", n_agents=6))
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step(rng.uniform(-1, 1, (2, 6, 2)))
    layout = env.state_layout
    state = env.state()
    perm = rng.permutation(6)
    moved = state.copy()
    for name in ("robot_pos", "alive", "radius"):
        moved[:, layout.slices[name]] = (
            layout.get(state, name)[:, perm].reshape(2, -1)
        )
    for name in ("link_phase", "link_protected"):
        moved[:, layout.slices[name]] = layout.get(state, name)[:, perm][:, :, perm].reshape(2, -1)
    np.testing.assert_allclose(team_view(layout, moved, 8), team_view(layout, state, 8)[:, perm])


def test_team_view_refuses_a_too_small_n_max() -> None:
    layout = StateLayout(n_agents=5, n_relays=0, radius_bound=1.1)
    with pytest.raises(ValueError, match="n_max"):
        team_view(layout, np.zeros((1, layout.size), np.float32), n_max=4)


def test_adapter_appends_the_critic_block_and_keeps_the_observation() -> None:
    configs = [swarm_env.EnvConfig(scenario="random_cluster", n_agents=n, max_steps=7)
               for n in (3, 5)]
    plain = SwarmVecEnv([BatchEnv(2, c) for c in configs])
    central = SwarmVecEnv([BatchEnv(2, c) for c in configs], critic_state=True)
    d = plain.observation_space.shape[0]
    assert central.robot_obs_size == d
    assert central.observation_space.shape == (d + critic_size(5),)
    plain.seed(11)
    central.seed(11)
    a, b = plain.reset(), central.reset()
    np.testing.assert_array_equal(a, b[:, :d])
    rng = np.random.default_rng(1)
    ended = False
    for _ in range(8):
        actions = rng.uniform(-1, 1, (plain.num_envs, 2)).astype(np.float32)
        a, _, done_a, infos_a = plain.step(actions)
        b, _, done_b, infos_b = central.step(actions)
        np.testing.assert_array_equal(a, b[:, :d])
        np.testing.assert_array_equal(done_a, done_b)
        engine = central.engines[1]
        start = central.sub_env_index(1, 0, 0)
        block = b[start : start + 2 * 5, d:]
        expected = team_view(engine.state_layout, engine.state(), 5).reshape(10, -1)
        np.testing.assert_array_equal(block, expected)
        for i in np.flatnonzero(done_b):
            ended = True
            final = infos_b[i]["terminal_observation"]
            assert final.shape == (d + critic_size(5),)
            np.testing.assert_array_equal(final[:d], infos_a[i]["terminal_observation"])
            # The clock of the ended episode's last state, not the new episode's first.
            clock = final[d:][critic_size(5) - len(SELF_FEATURES) + 3]
            assert clock == pytest.approx(1.0)
    assert ended


def test_actor_part_equals_the_plain_extractor_and_ignores_the_block() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=5)
    obs, _ = env.reset(seed=0)
    x = torch.as_tensor(np.stack(list(obs.values())))
    d = x.shape[1]
    space = swarm_env.vector.BatchEnv(1, env.config).single_observation_space
    wide = type(space)(-np.inf, np.inf, (d + 7,), np.float32)
    torch.manual_seed(0)
    joint = ActorCriticExtractor(wide, obs_size=d, hidden=8, channels=2, pooled=4)
    plain = NeighbourhoodExtractor(space, hidden=8, channels=2, pooled=4)
    plain.load_state_dict(joint.actor.state_dict())
    block = torch.randn(x.shape[0], 7)
    out = joint(torch.cat([x, block], 1))
    torch.testing.assert_close(out[:, : joint.actor_dim], plain(x))
    torch.testing.assert_close(out[:, joint.actor_dim :], block)


@pytest.mark.smoke
def test_mappo_trains_with_bc_and_acts_on_the_plain_observation(tmp_path: Path) -> None:
    from training.train import train

    args = TrainArgs(
        out_dir=tmp_path / "run", critic="team", total_timesteps=384, n_envs=2,
        n_agents=(3, 4), max_steps=20, n_steps=16, batch_size=64, n_epochs=1, slot_hidden=8,
        slot_channels=2, slot_pooled=4, net_arch=(16,), eval_every=0, eval_seeds=1,
        eval_max_steps=10, checkpoint_every=0, progress_bar=False, tensorboard=False, bc=True,
        bc_expert="lattice", bc_samples=64, bc_rounds=1, bc_epochs=1,
    )
    path = train(args)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert {"bc/action_mse", "bc/value_mse"} <= set(summary["bc"])
    controller = PolicyController.load(path)
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=6)
    obs, _ = env.reset(seed=1)
    assert controller.obs_dim == env.layout.size
    actions = controller(obs)
    assert set(actions) == set(env.agents)
    assert all(a.shape == (2,) and np.all(np.abs(a) <= 1) for a in actions.values())


def test_team_critic_needs_ppo_with_the_slots_policy() -> None:
    with pytest.raises(ValueError, match="critic='team'"):
        TrainArgs(critic="team", algo="sac")
    with pytest.raises(ValueError, match="critic must be one of"):
        TrainArgs(critic="global")


@pytest.mark.smoke
def test_fine_tuning_with_a_decaying_imitation_term_logs_its_weight(tmp_path: Path) -> None:
    import csv

    from training.train import train

    args = TrainArgs(
        out_dir=tmp_path / "run", total_timesteps=512, n_envs=2, n_agents=(4,), max_steps=20,
        n_steps=16, batch_size=64, n_epochs=1, slot_hidden=8, slot_channels=2, slot_pooled=4,
        net_arch=(16,), eval_every=0, eval_seeds=1, eval_max_steps=10, checkpoint_every=0,
        progress_bar=False, tensorboard=False, bc_expert="lattice", imitation_weight=1.0,
        imitation_samples=32, imitation_batches=2,
    )
    train(args)
    with (tmp_path / "run" / "logs" / "progress.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    weights = [float(r["imitation/weight"]) for r in rows if r.get("imitation/weight")]
    # 4 rollouts of 128 timesteps over a 512-step decay: 1, 0.75, 0.5, 0.25.
    assert weights == pytest.approx([1.0, 0.75, 0.5, 0.25])
    assert all(float(r["imitation/action_mse"]) >= 0 for r in rows if r.get("imitation/action_mse"))
