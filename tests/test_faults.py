"""Faults (EnvConfig's fault fields): each changes what it should, and nothing else."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

import swarm_env
from swarm_env import core, faults, graph, kernels
from swarm_env.config import make_config
from swarm_env.geometry import neighbor_table, signed_angle
from swarm_env.metrics import lost_links
from swarm_env.spatial import neighbor_table_kdtree
from swarm_env.vector import ACTIVE_KEY, BatchEnv

CLUSTER = {"scenario": "random_cluster", "n_agents": 10}


def assert_same_infos(clean: dict, faulty: dict) -> None:
    """The same infos, within the atan2 ulps of the angle terms (swarm_env.kernels.ANGLE_SUM_BOUND:
    either env may run the compiled step or the numpy stages)."""
    assert clean.keys() == faulty.keys()
    for agent, info in clean.items():
        assert info.keys() == faulty[agent].keys()
        for key, value in info.items():
            assert value == pytest.approx(faulty[agent][key], abs=kernels.ANGLE_SUM_BOUND), key

NOISE_STD = 0.03  # m
SPREAD = 0.2
SEED = 5


def _zero(env: swarm_env.CompactFormationEnv) -> dict[str, np.ndarray]:
    return {a: np.zeros(2) for a in env.agents}


def _random_actions(env: swarm_env.CompactFormationEnv, rng: np.random.Generator) -> dict:
    return {a: rng.uniform(-1, 1, 2) for a in env.agents}


# -- configuration ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"position_noise_std": -0.1}, "position_noise_std must be >= 0"),
        ({"position_noise_std": math.nan}, "position_noise_std must be finite"),
        ({"d2_spread": 1.0}, r"d2_spread must lie in \[0, 1\)"),
        ({"d2_spread": -0.2}, "d2_spread must be >= 0"),
        ({"failure_rate": -1.0}, "failure_rate must be >= 0"),
        ({"message_loss": 1.5}, r"message_loss must lie in \[0, 1\]"),
        ({"message_loss": "x"}, "message_loss must be a real number"),
    ],
)
def test_bad_fault_values_are_named(fields: dict[str, Any], match: str) -> None:
    with pytest.raises((ValueError, TypeError), match=match):
        make_config(**fields)


def test_faults_are_off_by_default_and_draw_nothing() -> None:
    config = make_config()
    assert not config.faults_on
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    assert faults.draw_radii(config, [rng], 7) is None
    assert faults.draw_step(config, [rng], 7) is None
    assert rng.bit_generator.state == state


def test_step_rule_is_enforced_unless_waived() -> None:
    # 2 * sqrt(2) * max_speed * dt = 0.14 m > eta - switch_tol = 0.06 m.
    with pytest.raises(ValueError, match="2 \\* sqrt\\(2\\) \\* max_speed \\* dt must be smaller"):
        make_config(max_speed=1.0)
    config = make_config(max_speed=1.0, enforce_step_rule=False)
    assert config.max_speed == 1.0
    # The default step sits inside the rule: 0.028 m < 0.06 m.
    c = make_config()
    assert c.max_link_step < c.eta - c.switch_tol


def test_failure_probability_per_step() -> None:
    config = make_config(failure_rate=2.0)
    assert faults.failure_probability(config) == pytest.approx(1 - math.exp(-2.0 * config.dt))


# -- position noise -----------------------------------------------------------------------------
def _twin_envs(observation: str = "two_hop", **fault: Any) -> tuple[Any, Any]:
    clean = swarm_env.parallel_env(**CLUSTER, observation=observation)
    noisy = swarm_env.parallel_env(**CLUSTER, observation=observation, **fault)
    return clean, noisy


def test_noise_changes_the_observed_positions_only() -> None:
    clean, noisy = _twin_envs(position_noise_std=NOISE_STD)
    obs_c, infos_c = clean.reset(seed=SEED)
    obs_n, infos_n = noisy.reset(seed=SEED)
    layout = clean.layout
    errors = []
    rng = np.random.default_rng(1)
    for _ in range(60):
        for agent in clean.agents:
            valid = layout.get(obs_c[agent], "nbr_valid") > 0
            true = layout.get(obs_c[agent], "nbr_rel_pos")[valid]
            seen = layout.get(obs_n[agent], "nbr_rel_pos")[valid]
            errors.append(seen - true)
            # Flags, phases and the linked structure are not measurements: they stay exact.
            for name in ("nbr_valid", "nbr_phase", "hop_valid", "hop_is_self", "hop_phase"):
                assert np.array_equal(layout.get(obs_c[agent], name),
                                      layout.get(obs_n[agent], name)), name
        assert_same_infos(infos_c, infos_n)  # metrics and rewards read the true positions
        actions = _random_actions(clean, rng)
        obs_c, _, _, _, infos_c = clean.step(actions)
        obs_n, _, _, _, infos_n = noisy.step(actions)
    errors = np.concatenate(errors)
    # Thousands of draws: the sample std is within a few per cent of the configured one.
    assert errors.shape[0] > 1000
    assert np.std(errors) == pytest.approx(NOISE_STD, rel=0.05)
    assert abs(np.mean(errors)) < 5 * NOISE_STD / math.sqrt(errors.size)


def test_noisy_reports_are_the_neighbours_own_measurements() -> None:
    env = swarm_env.parallel_env(**CLUSTER, position_noise_std=NOISE_STD)
    obs, _ = env.reset(seed=SEED)
    obs, *_ = env.step(_random_actions(env, np.random.default_rng(2)))
    layout = env.layout
    table = env.swarm_state.link_ids[0]
    for i, agent in enumerate(env.possible_agents):
        o = obs[agent]
        hop_rel = layout.get(o, "hop_rel_pos")
        hop_valid = layout.get(o, "hop_valid") > 0
        is_self = layout.get(o, "hop_is_self") > 0
        theta = layout.get(o, "hop_theta")
        for s, j in enumerate(table[i]):
            if j < 0 or j >= env.n_agents:
                continue
            # Neighbour j's row is what j itself observes, noise included, bit for bit.
            own = obs[env.possible_agents[j]]
            assert np.array_equal(hop_rel[s], layout.get(own, "nbr_rel_pos"))
            # theta_ijk is measured at j from j's noisy vectors to i and to k.
            (u,) = np.flatnonzero(is_self[s])
            for t in np.flatnonzero(hop_valid[s] & ~is_self[s]):
                want = signed_angle(hop_rel[s, u].astype(float), hop_rel[s, t].astype(float))
                assert theta[s, t] == pytest.approx(want, abs=1e-6)


def test_noisy_observations_stay_in_the_space() -> None:
    env = swarm_env.parallel_env(scenario="chain", n_agents=5, position_noise_std=0.5)
    obs, _ = env.reset(seed=0)
    space = env.observation_space("robot_0")
    assert all(space.contains(o) for o in obs.values())


# -- radii spread -------------------------------------------------------------------------------
def test_radii_are_drawn_in_the_spread() -> None:
    env = swarm_env.parallel_env(**CLUSTER, d2_spread=SPREAD)
    env.reset(seed=SEED)
    radii = env.swarm_state.radii[0]
    d2 = env.config.d2
    assert np.all((radii >= d2 * (1 - SPREAD)) & (radii <= d2 * (1 + SPREAD)))
    assert np.unique(radii).size == env.n_agents
    # The observation bound covers the largest radius.
    assert env.layout.position_bound == pytest.approx(d2 * (1 + SPREAD))


def _brute_force_links(points: np.ndarray, radii: np.ndarray) -> set[tuple[int, int]]:
    n = points.shape[0]
    return {
        (i, j)
        for i in range(n)
        for j in range(n)
        if i != j and math.dist(points[i], points[j]) <= min(radii[i], radii[j])
    }


@pytest.mark.parametrize("n", [6, 40])
def test_a_link_needs_both_robots_in_range(n: int) -> None:
    rng = np.random.default_rng(n)
    points = rng.uniform(0, 0.5 * math.sqrt(n), (2, n, 2))
    radii = rng.uniform(0.6, 1.4, (2, n))
    no_relays = np.zeros((2, 0, 2))
    dense = neighbor_table(points, no_relays, np.zeros(0), radii, n)
    tree = neighbor_table_kdtree(points, no_relays, np.zeros(0), radii, n)
    for name in ("ids", "rel", "beta", "valid", "degree", "n_in_range", "nearest"):
        assert np.array_equal(getattr(dense, name), getattr(tree, name)), name
    for b in range(2):
        links = {(i, int(j)) for i in range(n) for j in dense.ids[b, i] if j >= 0}
        assert links == _brute_force_links(points[b], radii[b])
        edges = {tuple(e) for e in graph.node_edges(points[b], np.zeros((0, 2)), [], radii[b])}
        assert edges == {(i, j) for i, j in links if i < j}
        # nearest ignores radii: the closest other robot, linked or not.
        d = np.linalg.norm(points[b][:, None] - points[b][None], axis=-1)
        np.fill_diagonal(d, np.inf)
        assert np.allclose(dense.nearest[b], d.min(axis=1))


def test_a_link_breaks_at_the_weaker_radius() -> None:
    # Robots 0 and 1 at 1.0 m; radii 1.2 and 0.9: no link, whatever robot 0 could reach.
    positions = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    ids = np.array([[[1], [0]]])
    held = np.ones((1, 2, 1), bool)
    lost = lost_links(positions, ids, held, held, np.array([[1.2, 0.9]]))
    assert lost.protected.tolist() == [1]
    lost = lost_links(positions, ids, held, held, np.array([[1.2, 1.05]]))
    assert lost.protected.tolist() == [0]


# -- message loss -------------------------------------------------------------------------------
@pytest.mark.parametrize("observation", ["two_hop", "local"])
def test_lost_messages_empty_the_reported_fields(observation: str) -> None:
    clean, lossy = _twin_envs(message_loss=1.0, observation=observation)
    obs_c, infos_c = clean.reset(seed=SEED)
    obs_l, infos_l = lossy.reset(seed=SEED)
    rng = np.random.default_rng(3)
    layout = clean.layout
    reported = faults.REPORTED_FIELDS[observation]
    for _ in range(5):
        for agent in clean.agents:
            for name in layout.slices:
                got, want = layout.get(obs_l[agent], name), layout.get(obs_c[agent], name)
                if name in reported:
                    assert not got.any(), name
                else:
                    assert np.array_equal(got, want), name
        assert_same_infos(infos_c, infos_l)
        # The link memory survives the lost messages.
        assert np.array_equal(clean.swarm_state.link_phase, lossy.swarm_state.link_phase)
        actions = _random_actions(clean, rng)
        obs_c, _, _, _, infos_c = clean.step(actions)
        obs_l, _, _, _, infos_l = lossy.step(actions)


def test_message_loss_drops_about_its_share_of_reports() -> None:
    env = swarm_env.parallel_env(**CLUSTER, message_loss=0.4)
    clean = swarm_env.parallel_env(**CLUSTER)
    obs, _ = env.reset(seed=SEED)
    obs_c, _ = clean.reset(seed=SEED)
    layout = env.layout
    arrived = total = 0
    for _ in range(100):
        for agent in env.agents:
            robot = (layout.get(obs_c[agent], "nbr_valid") > 0) & (
                layout.get(obs_c[agent], "nbr_is_relay") == 0
            )
            reports = layout.get(obs[agent], "hop_valid").any(axis=-1)
            arrived += int(reports[robot].sum())
            total += int(robot.sum())
        obs, *_ = env.step(_zero(env))
        obs_c, *_ = clean.step(_zero(clean))
    share = 1 - arrived / total
    # Binomial: a standard error of about 0.01 over these reports.
    assert total > 2000
    assert share == pytest.approx(0.4, abs=0.03)


# -- failures -----------------------------------------------------------------------------------
FAILING = {"scenario": "random_cluster", "n_agents": 8, "failure_rate": 2.0, "max_steps": 200}


def test_failed_robots_stop_and_leave_the_agents_list() -> None:
    env = swarm_env.parallel_env(**FAILING)
    env.reset(seed=SEED)
    rng = np.random.default_rng(4)
    gone: dict[str, np.ndarray] = {}
    while env.agents:
        live = list(env.agents)
        obs, rewards, terminations, truncations, infos = env.step(_random_actions(env, rng))
        # Every live agent reports this step, the failing ones with terminated = True.
        assert set(obs) == set(rewards) == set(terminations) == set(infos) == set(live)
        for agent in live:
            i = env.possible_agents.index(agent)
            if terminations[agent] and env.agents:
                assert agent not in env.agents
                gone[agent] = env.swarm_state.positions[0, i].copy()
        for agent, where in gone.items():
            # A failed robot stays in the world, still.
            i = env.possible_agents.index(agent)
            assert np.array_equal(env.swarm_state.positions[0, i], where)
        if env.agents:
            failed = env.n_agents - len(env.agents)
            assert infos[live[0]]["metric/failed_agents"] == failed
    assert gone, "the rate should fail robots within the episode"


def test_an_action_for_a_failed_robot_is_ignored() -> None:
    env = swarm_env.parallel_env(**FAILING)
    env.reset(seed=SEED)
    while len(env.agents) == env.n_agents:
        env.step(_zero(env))
    (left,) = sorted(set(env.possible_agents) - set(env.agents))[:1]
    i = env.possible_agents.index(left)
    where = env.swarm_state.positions[0, i].copy()
    env.step({a: np.ones(2) for a in env.possible_agents})
    assert np.array_equal(env.swarm_state.positions[0, i], where)
    with pytest.raises(ValueError, match=f"actions\\['{left}'\\] must be finite"):
        env.step({left: np.array([np.nan, 0.0])})  # checked all the same


def test_a_failed_robot_sends_no_reports() -> None:
    env = swarm_env.parallel_env(**FAILING)
    obs, _ = env.reset(seed=SEED)
    while len(env.agents) == env.n_agents:
        obs, *_ = env.step(_zero(env))
    dead = np.flatnonzero(~env.swarm_state.alive[0])
    ids = env.swarm_state.link_ids[0]
    seen = 0
    for agent in env.agents:
        i = env.possible_agents.index(agent)
        hop_valid = env.layout.get(obs[agent], "hop_valid")
        for s, j in enumerate(ids[i]):
            if j in dead:
                seen += 1
                assert not hop_valid[s].any()
                assert env.layout.get(obs[agent], "nbr_valid")[s] == 1  # still sensed
    assert seen, "some live robot should neighbour the failed one"


def test_the_episode_ends_when_every_robot_has_failed() -> None:
    env = swarm_env.parallel_env(scenario="chain", n_agents=3, failure_rate=50.0)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, terminations, truncations, _ = env.step(_zero(env))
        steps += 1
    assert steps < env.config.max_steps
    assert env.swarm_state.alive.sum() == 0


# parallel_api_test resets with an arbitrary option, which the env names in a warning.
@pytest.mark.filterwarnings("ignore:ignoring unknown reset option:UserWarning")
def test_api_conformance_with_every_fault() -> None:
    parallel_api_test(
        swarm_env.parallel_env(
            scenario="random_cluster", n_agents=6, failure_rate=1.0, position_noise_std=0.02,
            d2_spread=0.1, message_loss=0.3, max_steps=60,
        ),
        num_cycles=60,
    )


@pytest.mark.filterwarnings("ignore:ignoring unknown reset option:UserWarning")
def test_aec_conformance_while_robots_fail() -> None:
    env = swarm_env.env(scenario="random_cluster", n_agents=6, failure_rate=2.0, max_steps=80)
    api_test(env, num_cycles=80)


def test_batch_copies_replay_parallel_envs_with_failures() -> None:
    config = {**FAILING, "max_steps": 30, "position_noise_std": 0.01, "message_loss": 0.2}
    batch = BatchEnv(3, **config)
    envs = [swarm_env.parallel_env(**config) for _ in range(3)]
    obs, infos = batch.reset(seed=SEED)
    env_obs = [env.reset(seed=SEED + b)[0] for b, env in enumerate(envs)]
    rng = np.random.default_rng(6)
    ended = 0
    for _ in range(70):
        actions = rng.uniform(-1, 1, (3, batch.n_agents, 2))
        live_before = [list(env.agents) for env in envs]
        obs, rewards, terminated, truncated, infos = batch.step(actions)
        for b, env in enumerate(envs):
            step_actions = {a: actions[b, env.possible_agents.index(a)] for a in env.agents}
            env_obs, env_rew, env_term, _, env_infos = env.step(step_actions)
            done = terminated[b] or truncated[b]
            rows = infos["final_obs"][b] if done else obs[b]
            for agent in live_before[b]:
                i = env.possible_agents.index(agent)
                assert np.array_equal(rows[i], env_obs[agent])
                assert rewards[b, i] == env_rew[agent]
            if not done:
                alive = infos[ACTIVE_KEY][b].tolist()
                assert alive == [a in env.agents for a in env.possible_agents]
            if done:
                ended += 1
                env.reset()
    assert ended >= 3


# -- failed_agents="masked" ---------------------------------------------------------------------
MASKED = {**FAILING, "max_steps": 60, "failed_agents": "masked"}


def test_masked_failed_robots_stay_with_zero_outputs_in_the_same_world() -> None:
    # The same seeds and actions as "leave": the world and the live robots' outputs agree.
    masked = swarm_env.parallel_env(**MASKED)
    leave = swarm_env.parallel_env(**{**MASKED, "failed_agents": "leave"})
    _, infos = masked.reset(seed=SEED)
    leave.reset(seed=SEED)
    assert all(info["active"] is True for info in infos.values())
    rng = np.random.default_rng(4)
    failed_seen = False
    while masked.agents:
        actions = {a: rng.uniform(-1, 1, 2) for a in masked.possible_agents}
        live = list(leave.agents)
        obs, rewards, terminations, truncations, infos = masked.step(actions)
        l_obs, l_rewards, _, _, l_infos = leave.step({a: actions[a] for a in live})
        assert np.array_equal(masked.swarm_state.positions, leave.swarm_state.positions)
        ended = not masked.agents
        assert not leave.agents if ended else masked.agents == masked.possible_agents
        assert set(obs) == set(rewards) == set(infos) == set(masked.possible_agents)
        alive = masked.swarm_state.alive[0]
        for i, agent in enumerate(masked.possible_agents):
            assert infos[agent]["active"] is bool(alive[i])
            if not ended:  # a failed robot too: it is masked, not terminated
                assert terminations[agent] is False and truncations[agent] is False
            if alive[i]:
                assert np.array_equal(obs[agent], l_obs[agent])
                assert rewards[agent] == l_rewards[agent]
                assert infos[agent] == {**l_infos[agent], "active": True}
            else:
                failed_seen = True
                assert not obs[agent].any() and rewards[agent] == 0.0
                assert all(v == 0.0 for k, v in infos[agent].items() if k.startswith("reward/"))
                assert masked.observation_space(agent).contains(obs[agent])
    assert failed_seen, "the rate should fail robots within the episode"


@pytest.mark.parametrize("mode", ["team", "none"])
def test_masked_infos_carry_active_under_every_infos_mode(mode: str) -> None:
    env = swarm_env.parallel_env(**MASKED, infos=mode)
    env.reset(seed=SEED)
    while len(env.agents) and env.swarm_state.alive.all():
        infos = env.step(_zero(env))[-1]
    assert env.agents == env.possible_agents
    alive = env.swarm_state.alive[0]
    for i, agent in enumerate(env.possible_agents):
        assert infos[agent]["active"] is bool(alive[i])
        if mode == "none":
            assert infos[agent] == {"active": bool(alive[i])}
        else:
            # One shared dict per value of the flag.
            assert infos[agent] is infos[env.possible_agents[int(np.argmax(alive == alive[i]))]]
            assert "metric/compactness" in infos[agent]


def test_masked_batch_copies_replay_masked_parallel_envs() -> None:
    config = {**MASKED, "max_steps": 30}
    batch = BatchEnv(3, **config)
    envs = [swarm_env.parallel_env(**config) for _ in range(3)]
    batch.reset(seed=SEED)
    for b, env in enumerate(envs):
        env.reset(seed=SEED + b)
    rng = np.random.default_rng(6)
    ended = 0
    for _ in range(70):
        actions = rng.uniform(-1, 1, (3, batch.n_agents, 2))
        obs, rewards, terminated, truncated, infos = batch.step(actions)
        for b, env in enumerate(envs):
            env_obs, env_rew, _, _, env_infos = env.step(
                {a: actions[b, i] for i, a in enumerate(env.possible_agents)}
            )
            done = terminated[b] or truncated[b]
            rows = infos["final_obs"][b] if done else obs[b]
            step_infos = infos["final_info"] if done else infos
            for i, agent in enumerate(env.possible_agents):
                assert np.array_equal(rows[i], env_obs[agent])
                assert rewards[b, i] == env_rew[agent]
                assert step_infos[ACTIVE_KEY][b, i] == env_infos[agent]["active"]
            if done:
                ended += 1
                env.reset()
    assert ended >= 3


def test_the_compiled_kernel_fills_the_reach_field_of_drawn_radii() -> None:
    # Drawn radii run compiled, and the kernel fills nbr_reach as the numpy stages do.
    config = make_config(scenario="random_cluster", n_agents=5, d2_spread=0.05)
    spec = core.make_spec(config)
    assert "nbr_reach" in spec.layout.slices and core.compiled(spec) == kernels.enabled()
    obs = {}
    for compiled in (True, False):
        kernels.set_enabled(compiled)
        try:
            env = swarm_env.parallel_env(**CLUSTER, d2_spread=SPREAD)
            env.reset(seed=SEED)
            for _ in range(5):
                out, *_ = env.step(_zero(env))
            obs[compiled] = np.stack([out[a] for a in env.agents])
        finally:
            kernels.set_enabled(None)
    reach = env.layout.get(obs[False], "nbr_reach")
    assert reach.any()
    np.testing.assert_array_equal(env.layout.get(obs[True], "nbr_reach"), reach)
    # A layout with the field handed to a kernel without drawn radii is refused by name, not
    # misread (and a layout without it under drawn radii).
    plain = make_config(scenario="random_cluster", n_agents=5)
    with pytest.raises(RuntimeError, match="nbr_reach"):
        kernels.constants(plain, spec.layout, np.zeros(0), 5)
    with pytest.raises(RuntimeError, match="nbr_reach"):
        kernels.constants(config, core.make_spec(plain).layout, np.zeros(0), 5)
