"""The SB3 adapter equals SB3's DummyVecEnv over single-robot views of separate ParallelEnvs."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecMonitor  # noqa: E402

import swarm_env  # noqa: E402
from swarm_env.vector import BatchEnv  # noqa: E402
from training.vec_env import (  # noqa: E402
    TERMINAL_OBS_KEY,
    TIME_LIMIT_KEY,
    SwarmVecEnv,
)

SEED = 321
N_STEPS = 13
# Actions beyond [-1, 1] exercise the clipping; the scale makes collisions likely.
ACTION_SCALE = 1.5
CASES: dict[str, list[tuple[int, dict[str, Any]]]] = {
    # (copies, config) per engine; short horizons so every run crosses two auto-resets.
    "one_engine": [(3, {"scenario": "random_cluster", "n_agents": 4, "max_steps": 5})],
    "relays": [(2, {"scenario": "paper_case_1", "max_steps": 4})],
    "local_observation": [
        (2, {"scenario": "random_cluster", "n_agents": 4, "max_steps": 5, "observation": "local"}),
        (1, {"scenario": "chain", "n_agents": 3, "max_steps": 4, "observation": "local"}),
    ],
    "mixture": [
        (2, {"scenario": "random_cluster", "n_agents": 3, "max_steps": 4}),
        (1, {"scenario": "chain", "n_agents": 5, "max_steps": 6}),
    ],
    "termination": [
        (
            3,
            {
                "scenario": "random_cluster",
                "n_agents": 5,
                "max_steps": 40,
                "terminate_on_collision": True,
                "collision_distance": 0.65,
            },
        )
    ],
}


class SingleRobotView(gymnasium.Env):
    """One robot of its own ParallelEnv replica, as a gymnasium env (the test's oracle).

    The robots of one swarm copy each own an identical replica seeded alike; each replica is
    stepped with the copy's joint action, read from ``joint`` (the test fills it before every
    vectorised step), so all replicas of a copy follow one trajectory.
    """

    metadata: dict[str, Any] = {"render_modes": []}
    render_mode = None

    def __init__(self, config: dict[str, Any], robot: int, joint: dict[str, Any]) -> None:
        self.env = swarm_env.parallel_env(**config)
        self.robot = robot
        self.agent = self.env.possible_agents[robot]
        self.joint = joint
        self.observation_space = self.env.observation_space(self.agent)
        self.action_space = self.env.action_space(self.agent)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        # SB3 hands sub-env i the seed s + i; the copy is seeded by its first robot's.
        copy_seed = None if seed is None else seed - self.robot
        obs, infos = self.env.reset(seed=copy_seed, options=options)
        return obs[self.agent], infos[self.agent]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        joint = self.joint["actions"]
        assert np.array_equal(joint[self.agent], action)
        obs, rew, term, trunc, infos = self.env.step(joint)
        a = self.agent
        return obs[a], rew[a], term[a], trunc[a], infos[a]


def _pair(
    case: list[tuple[int, dict[str, Any]]], *, full_infos: bool
) -> tuple[SwarmVecEnv, DummyVecEnv, list[dict[str, Any]], list[tuple[int, int]]]:
    """The adapter, the oracle, a joint-action slot per copy, (copy slot, robot) per sub-env."""
    engines = [BatchEnv(copies, **config) for copies, config in case]
    adapter = SwarmVecEnv(engines, full_infos=full_infos)
    joints: list[dict[str, Any]] = []
    fns, where = [], []
    for copies, config in case:
        n = swarm_env.parallel_env(**config).n_agents
        for _ in range(copies):
            joint: dict[str, Any] = {}
            joints.append(joint)
            for robot in range(n):
                fns.append(lambda c=config, r=robot, j=joint: SingleRobotView(c, r, j))
                where.append((len(joints) - 1, robot))
    return adapter, DummyVecEnv(fns), joints, where


def _assert_infos_equal(mine: dict[str, Any], ref: dict[str, Any], full: bool) -> None:
    if full:
        assert set(mine) == set(ref)
    else:
        assert set(mine) == set(ref) & {TIME_LIMIT_KEY, TERMINAL_OBS_KEY}
    for key in mine:
        if key == TERMINAL_OBS_KEY:
            assert mine[key].dtype == ref[key].dtype
            assert np.array_equal(mine[key], ref[key])
        else:
            assert mine[key] == ref[key], key
            assert type(mine[key]) is type(ref[key]), key


@pytest.mark.parametrize("full_infos", [False, True])
@pytest.mark.parametrize("name", list(CASES))
def test_equals_dummy_vec_env_across_auto_resets(name: str, full_infos: bool) -> None:
    adapter, dummy, joints, where = _pair(CASES[name], full_infos=full_infos)
    assert adapter.num_envs == dummy.num_envs
    assert adapter.seed(SEED) == dummy.seed(SEED)
    obs, ref_obs = adapter.reset(), dummy.reset()
    assert obs.dtype == ref_obs.dtype == np.float32
    assert np.array_equal(obs, ref_obs)
    if full_infos:
        assert adapter.reset_infos == dummy.reset_infos
    rng = np.random.default_rng(0)
    ended = truncations = terminations = 0
    for _ in range(N_STEPS):
        actions = rng.uniform(-ACTION_SCALE, ACTION_SCALE, (adapter.num_envs, 2))
        for joint in joints:
            joint["actions"] = {}
        for (slot, robot), action in zip(where, actions, strict=True):
            joints[slot]["actions"][f"robot_{robot}"] = action
        obs, rew, done, infos = adapter.step(actions)
        ref_obs, ref_rew, ref_done, ref_infos = dummy.step(actions)
        assert np.array_equal(obs, ref_obs)
        assert rew.dtype == ref_rew.dtype and np.array_equal(rew, ref_rew)
        assert done.dtype == ref_done.dtype and np.array_equal(done, ref_done)
        assert len(infos) == len(ref_infos)
        for mine, ref in zip(infos, ref_infos, strict=True):
            _assert_infos_equal(mine, ref, full_infos)
        ended += int(done.sum())
        truncations += sum(i[TIME_LIMIT_KEY] for i in ref_infos)
        ends = zip(done, ref_infos, strict=True)
        terminations += sum(d and not i[TIME_LIMIT_KEY] for d, i in ends)
        if full_infos:
            assert adapter.reset_infos == dummy.reset_infos
    assert ended >= adapter.num_envs, f"{name}: too few auto-resets to test them"
    if name == "termination":
        assert terminations > 0
    else:
        assert truncations > 0


def test_vec_check_nan_runs_clean_across_resets() -> None:
    engine = BatchEnv(2, scenario="random_cluster", n_agents=4, max_steps=3)
    venv = VecCheckNan(SwarmVecEnv(engine), raise_exception=True, check_inf=True)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(1)
    for _ in range(7):
        venv.step(rng.uniform(-1.0, 1.0, (venv.num_envs, 2)).astype(np.float32))


def test_a_single_robot_view_passes_sb3_check_env() -> None:
    # The oracle itself must be a valid gymnasium env, or the equality above proves nothing.
    joint: dict[str, Any] = {}
    view = SingleRobotView({"scenario": "paper_case_3"}, 0, joint)
    joint["actions"] = {a: np.zeros(2, np.float32) for a in view.env.possible_agents}

    class Everyone(SingleRobotView):
        def step(self, action: np.ndarray) -> Any:
            self.joint["actions"][self.agent] = action
            return super().step(action)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(Everyone({"scenario": "paper_case_3"}, 0, joint), warn=False)


def test_seed_is_applied_at_the_next_reset_only() -> None:
    config = {"scenario": "random_cluster", "n_agents": 3, "max_steps": 50}
    a, b = SwarmVecEnv(BatchEnv(2, **config)), SwarmVecEnv(BatchEnv(2, **config))
    a.seed(5)
    b.seed(5)
    first = a.reset()
    assert np.array_equal(first, b.reset())
    # A pending seed changes nothing before the next reset.
    a.seed(99)
    actions = np.full((a.num_envs, 2), 0.3)
    assert np.array_equal(a.step(actions)[0], b.step(actions)[0])
    assert not np.array_equal(a.reset(), b.reset())
    # Seeds are used once: the next reset continues each copy's generator.
    a.seed(5)
    assert np.array_equal(a.reset(), first)
    assert not np.array_equal(a.reset(), first)
    # Copy b takes the seed of its first robot, s + b * N: a lone copy seeded s + 3 is copy 1.
    single = SwarmVecEnv(BatchEnv(1, **config))
    single.seed(5 + 3)
    assert np.array_equal(single.reset(), first[3:])


def test_seed_none_draws_fresh_seeds_without_the_global_generator() -> None:
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    venv = SwarmVecEnv(BatchEnv(1, scenario="paper_case_3"))
    seeds = venv.seed(None)
    assert len(seeds) == venv.num_envs and all(isinstance(s, int) for s in seeds)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_returned_buffers_are_never_written_later() -> None:
    venv = SwarmVecEnv(BatchEnv(2, scenario="random_cluster", n_agents=3, max_steps=2))
    venv.seed(0)
    kept = [venv.reset()]
    copies = [kept[0].copy()]
    rng = np.random.default_rng(2)
    for _ in range(5):
        out = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)))
        terminal = [i[TERMINAL_OBS_KEY] for i in out[3] if TERMINAL_OBS_KEY in i]
        kept += [out[0], out[1], out[2], *terminal]
        copies += [x.copy() for x in (out[0], out[1], out[2], *terminal)]
    assert all(np.array_equal(k, c) for k, c in zip(kept, copies, strict=True))


def test_attribute_access_and_methods_per_sub_env() -> None:
    engine = BatchEnv(2, scenario="random_cluster", n_agents=3)
    venv = SwarmVecEnv(engine)
    venv.seed(0)
    venv.reset()
    assert venv.get_attr("render_mode") == [None] * 6
    assert venv.get_attr("copy") == [0, 0, 0, 1, 1, 1]
    assert venv.get_attr("agent", indices=[1, 5]) == ["robot_1", "robot_2"]
    assert venv.get_attr("config", indices=0) == [engine.config]
    assert venv.has_attr("layout") and not venv.has_attr("no_such_attribute")
    venv.set_attr("tag", "x", indices=[2])
    assert venv.get_attr("tag", indices=2) == ["x"]
    with pytest.raises(AttributeError):
        venv.get_attr("tag", indices=1)
    graph = venv.env_method("graph_metrics", indices=[0, 3])
    assert graph == [engine.graph_metrics(0), engine.graph_metrics(1)]
    assert venv.env_is_wrapped(gymnasium.Wrapper) == [False] * 6
    with pytest.raises(IndexError, match="sub-env index 6"):
        venv.get_attr("copy", indices=6)


def test_logged_terms_are_the_means_of_the_full_infos() -> None:
    config = {"scenario": "random_cluster", "n_agents": 4, "max_steps": 3}
    venv = SwarmVecEnv(BatchEnv(2, **config), full_infos=True)
    venv.seed(3)
    venv.reset()
    rng = np.random.default_rng(4)
    seen: dict[str, list[float]] = {}
    ended: dict[str, list[float]] = {}
    for _ in range(4):
        _, _, done, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)))
        for n, (d, info) in enumerate(zip(done, infos, strict=True)):
            for key, value in info.items():
                if key.startswith("reward/") or key == "metric/degree":
                    seen.setdefault(key, []).append(value)
                elif key.startswith("metric/") and n % 4 == 0:  # team metric: once per copy
                    seen.setdefault(key, []).append(value)
                    if d:
                        ended.setdefault(key, []).append(value)
                if key == "metric/degree" and d:
                    ended.setdefault(key, []).append(value)
    logged = venv.pop_log_terms()
    expected = {k: float(np.mean(v)) for k, v in seen.items()}
    expected.update({f"episode_end/{k}": float(np.mean(v)) for k, v in ended.items()})
    assert set(logged) == set(expected)
    for key, value in expected.items():
        assert logged[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
    assert venv.pop_log_terms() == {}


def test_vec_monitor_reports_episodes_per_robot() -> None:
    venv = VecMonitor(SwarmVecEnv(BatchEnv(1, scenario="paper_case_3", max_steps=4)))
    venv.seed(0)
    venv.reset()
    returns = np.zeros(venv.num_envs)
    for _ in range(4):
        _, rew, done, infos = venv.step(np.zeros((venv.num_envs, 2), np.float32))
        returns += rew
    assert done.all()
    assert [i["episode"]["l"] for i in infos] == [4] * venv.num_envs
    assert np.allclose([i["episode"]["r"] for i in infos], returns, atol=1e-5)


def test_bad_input_raises_named_errors() -> None:
    with pytest.raises(ValueError, match="at least one BatchEnv"):
        SwarmVecEnv([])
    with pytest.raises(TypeError, match=r"engines\[0\] must be a BatchEnv"):
        SwarmVecEnv(["not an engine"])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="one observation layout"):
        SwarmVecEnv(
            [
                BatchEnv(1, scenario="paper_case_3", max_neighbors=4),
                BatchEnv(1, scenario="paper_case_3", max_neighbors=6),
            ]
        )
    with pytest.raises(ValueError, match=r"observation kind.*'local'.*'two_hop'"):
        SwarmVecEnv(
            [
                BatchEnv(1, scenario="paper_case_3", observation="local"),
                BatchEnv(1, scenario="paper_case_3"),
            ]
        )
    venv = SwarmVecEnv(BatchEnv(2, scenario="paper_case_3"))
    venv.reset()
    with pytest.raises(ValueError, match=r"shape \(6, 2\).*got \(3, 2\)"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(TypeError, match="seed must be an int"):
        venv.seed(1.5)  # type: ignore[arg-type]
    venv.set_options({"positions": [[0, 0], [0.8, 0], [0.4, 0.6]]})
    venv.set_options([{"positions": [[0, 0], [0.8, 0], [0.4, 0.6]]}] + [{}] * 5)
    with pytest.raises(ValueError, match="every copy of engine 0 needs"):
        venv.reset()


def test_options_set_start_positions() -> None:
    venv = SwarmVecEnv(BatchEnv(2, scenario="paper_case_3"))
    start = np.array([[0.0, 0.0], [0.8, 0.0], [0.4, 0.6]])
    venv.set_options({"positions": start})
    venv.reset()
    assert np.array_equal(venv.engines[0].swarm_state.positions, np.stack([start, start]))


@pytest.mark.parametrize("observation", ["two_hop", "local"])
def test_engines_write_observations_into_the_steps_own_array(
    observation: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    engines = [
        BatchEnv(2, scenario="random_cluster", n_agents=3, max_steps=2, observation=observation),
        BatchEnv(1, scenario="chain", n_agents=4, max_steps=3, observation=observation),
    ]
    venv = SwarmVecEnv(engines)
    assert venv.observation_space.shape == engines[0].single_observation_space.shape
    buffers: list[np.ndarray] = []
    for engine in engines:
        step = engine.step

        def spy(actions: np.ndarray, *, out: np.ndarray | None = None, step: Any = step) -> Any:
            assert out is not None, "the adapter must hand the engine its own buffer"
            buffers.append(out)
            return step(actions, out=out)

        monkeypatch.setattr(engine, "step", spy)
    venv.seed(0)
    venv.reset()
    previous = None
    for _ in range(4):  # crosses auto-resets of both engines
        buffers.clear()
        obs, _, _, infos = venv.step(np.full((venv.num_envs, 2), 0.5))
        assert len(buffers) == len(engines)
        assert all(np.shares_memory(b, obs) for b in buffers)
        assert previous is None or not np.shares_memory(obs, previous)  # a fresh array per step
        for info in infos:
            if TERMINAL_OBS_KEY in info:
                assert not np.shares_memory(info[TERMINAL_OBS_KEY], obs)
        previous = obs
        assert engines[0].single_observation_space.contains(obs[0])


@pytest.mark.parametrize("mode", ["team", "none"])
@pytest.mark.parametrize("full_infos", [False, True])
def test_runs_under_each_infos_mode(mode: str, full_infos: bool) -> None:
    # EnvConfig.infos thins the engine's info arrays; the adapter copies what is there.
    config = {"scenario": "random_cluster", "n_agents": 4, "max_steps": 3, "infos": mode}
    venv = SwarmVecEnv(BatchEnv(2, **config), full_infos=full_infos)
    venv.seed(3)
    venv.reset()
    for _ in range(4):
        _, _, done, infos = venv.step(np.zeros((venv.num_envs, 2), np.float32))
        for d, info in zip(done, infos, strict=True):
            assert TIME_LIMIT_KEY in info and (TERMINAL_OBS_KEY in info) == d
            extra = set(info) - {TIME_LIMIT_KEY, TERMINAL_OBS_KEY}
            if mode == "none" or not full_infos:
                assert not extra, extra
            else:  # the team metrics only
                assert extra and all(k.startswith("metric/") for k in extra), extra
                assert "metric/degree" not in extra
    logged = venv.pop_log_terms()
    assert (not logged) if mode == "none" else "metric/compactness" in logged


def test_the_reach_guard_steps_the_guarded_actions() -> None:
    from baselines.protocol import guard_actions

    config = {"scenario": "random_cluster", "n_agents": 5, "max_steps": 400}
    guarded = SwarmVecEnv(BatchEnv(2, **config), reach_guard=True)
    plain = SwarmVecEnv(BatchEnv(2, **config))
    rng = np.random.default_rng(0)
    for venv in (guarded, plain):
        venv.seed(SEED)
    obs, obs_plain = guarded.reset(), plain.reset()
    engine = guarded.engines[0]
    lost = {True: 0, False: 0}
    for _ in range(300):
        actions = rng.uniform(-ACTION_SCALE, ACTION_SCALE, (guarded.num_envs, 2))
        want = guard_actions(actions, engine.layout, obs, engine.config)
        # The plain adapter stepped with the guarded actions by hand lands where the guard does.
        obs, *_ = guarded.step(actions)
        obs_plain, *_ = plain.step(want)
        assert np.array_equal(engine.swarm_state.positions, plain.engines[0].swarm_state.positions)
        assert np.array_equal(obs, obs_plain)
    lost[True] = int(engine.swarm_state.links_lost.sum())
    unguarded = SwarmVecEnv(BatchEnv(2, **config))
    unguarded.seed(SEED)
    unguarded.reset()
    rng = np.random.default_rng(0)
    for _ in range(300):
        unguarded.step(rng.uniform(-ACTION_SCALE, ACTION_SCALE, (unguarded.num_envs, 2)))
    lost[False] = int(unguarded.engines[0].swarm_state.links_lost.sum())
    assert lost[True] == 0 < lost[False]


def test_the_reach_guard_needs_a_reset_first() -> None:
    venv = SwarmVecEnv(BatchEnv(1, scenario="paper_case_3"), reach_guard=True)
    with pytest.raises(RuntimeError, match="reset\\(\\) before step\\(\\)"):
        venv.step(np.zeros((venv.num_envs, 2)))
