"""The compiled step equals the numpy stages (its oracle): exact, or within the documented bounds.

Every case runs :func:`swarm_env.core.reset` / :func:`swarm_env.core.step` twice from the same
start and actions, once through :mod:`swarm_env.kernels` and once through the numpy stages, and
compares every field of the state and the outcome. Faults and the barrier guard are compared the
same way: each run draws its faults (:mod:`swarm_env.faults`) from fresh generators of the same
seeds, in the env's order, so both paths read the same draws. Only what is computed from
``atan2`` may differ (numpy's vectorised ``arctan2`` and the C library's differ by an ulp): the
bounds are :data:`swarm_env.kernels.THETA_BOUND`, :data:`~swarm_env.kernels.DEGREE_BOUND`,
:data:`~swarm_env.kernels.THETA32_BOUND` and :data:`~swarm_env.kernels.ANGLE_SUM_BOUND`.
"""

from __future__ import annotations

import ast
import inspect
import os
import re
import subprocess
import sys
import textwrap
from contextlib import contextmanager
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env import core, faults, kernels
from swarm_env.config import PROTECT_CONNECTIVITY, make_config
from swarm_env.geometry import NeighborTable, Triplets
from swarm_env.metrics import Band
from swarm_env.scenarios import Relay
from swarm_env.vector import BatchEnv

ANGLE_METRICS = ("triangle_angle_error_deg", "open_triplet_angle_error_deg")
GRID_SIDE = 9
"""Grid starts: n robots on distinct points of a GRID_SIDE x GRID_SIDE grid of spacing d2 / 2."""
HOP_FIELDS = ("rows", "self_slot", "my_slot", "pair_slot", "is_my_neighbor", "theta")
EVERY_FAULT = {
    "barrier_guard": True, "d2_spread": 0.1, "failure_rate": 1.0, "position_noise_std": 0.02,
    "message_loss": 0.2,
}
"""Every fault and the guard at once (1 failure per robot per 20 steps at dt = 0.05 s)."""


@contextmanager
def path(compiled: bool):
    kernels.set_enabled(compiled)
    try:
        yield
    finally:
        kernels.set_enabled(None)


def assert_equal(a: np.ndarray, b: np.ndarray, name: str) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype, f"{name}: {a.dtype} != {b.dtype}"
    assert a.shape == b.shape, f"{name}: {a.shape} != {b.shape}"
    assert np.array_equal(a, b), f"{name}: {np.argwhere(a != b)[:5].tolist()}"


def assert_close(a: np.ndarray, b: np.ndarray, atol: float, name: str) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, name
    finite = np.isfinite(b)
    assert np.array_equal(a[~finite], b[~finite]), name
    assert np.all(np.abs(a[finite] - b[finite]) <= atol), (name, np.abs(a - b).max())


def compare_outcomes(spec: core.Spec, got: core.Outcome, want: core.Outcome) -> None:
    for f in fields(NeighborTable):
        assert_equal(getattr(got.table, f.name), getattr(want.table, f.name), f"table.{f.name}")
    assert_equal(got.sensed.phase, want.sensed.phase, "phase")
    assert_equal(got.sensed.initial, want.sensed.initial, "initial")
    assert_equal(got.sensed.protected, want.sensed.protected, "protected")
    for f in fields(Triplets):
        if f.name == "theta":
            assert_close(got.triplets.theta, want.triplets.theta, kernels.THETA_BOUND, "theta")
        else:
            assert_equal(getattr(got.triplets, f.name), getattr(want.triplets, f.name), f.name)
    for f in fields(Band):
        assert_equal(getattr(got.sensed.band, f.name), getattr(want.sensed.band, f.name), f.name)
    if want.sensed.hop is None:
        assert got.sensed.hop is None
    else:
        for name in HOP_FIELDS:
            a, b = getattr(got.sensed.hop, name), getattr(want.sensed.hop, name)
            if name == "theta":
                assert_close(a, b, kernels.THETA_BOUND, "hop.theta")
            else:
                assert_equal(a, b, f"hop.{name}")
        for name in ("ids", "rel", "valid", "is_self", "phase", "my_phase", "pair_phase"):
            assert_equal(getattr(got.sensed.hop, name), getattr(want.sensed.hop, name), name)
    layout = spec.layout
    for name in layout.slices:
        a, b = layout.get(got.obs, name), layout.get(want.obs, name)
        if name == "hop_theta":
            assert_close(a, b, kernels.THETA32_BOUND, name)
        else:
            assert_equal(a, b, f"obs.{name}")
    assert list(got.metrics) == list(want.metrics)
    for name in want.metrics:
        if name in ANGLE_METRICS:
            assert_close(got.metrics[name], want.metrics[name], kernels.DEGREE_BOUND, name)
        else:
            assert_equal(got.metrics[name], want.metrics[name], name)
    assert_close(got.rewards, want.rewards, kernels.ANGLE_SUM_BOUND, "rewards")
    assert list(got.terms) == list(want.terms)
    for name in want.terms:
        assert_close(got.terms[name], want.terms[name], kernels.ANGLE_SUM_BOUND, name)
    for name in ("speeds", "terminated", "truncated"):
        assert_equal(getattr(got, name), getattr(want, name), name)
    assert (got.failed is None) == (want.failed is None)
    if want.failed is not None:
        assert_equal(got.failed, want.failed, "failed")


def compare_states(got: core.SwarmState, want: core.SwarmState) -> None:
    for f in fields(core.SwarmState):
        a, b = getattr(got, f.name), getattr(want, f.name)
        if f.name == "potential":
            assert_equal(a[:, :2], b[:, :2], "potential band_links/spacing")
            assert_close(a[:, 2], b[:, 2], kernels.ANGLE_SUM_BOUND, "potential angle")
        else:
            assert_equal(a, b, f.name)


def run_both(
    spec, positions, relay_positions, actions, seed: int = 0
) -> tuple[list[core.SwarmState], list[core.Outcome]]:
    """Reset and step both paths from ``positions`` with the (T, B, N, 2) ``actions``, the
    faults drawn from generators seeded ``(seed, copy)``; returns the compiled run."""
    config, batch, n = spec.config, positions.shape[0], positions.shape[1]
    runs = {}
    for compiled in (True, False):
        with path(compiled):
            assert core.compiled(spec) == compiled
            rngs = [np.random.default_rng([seed, b]) for b in range(batch)]
            state, first = core.reset(
                spec, positions, relay_positions, radii=faults.draw_radii(config, rngs, n),
                draws=faults.draw_step(config, rngs, n, failures=False),
            )
            outcomes = [first]
            states = [state]
            for a in actions:
                state, out = core.step(spec, state, a, draws=faults.draw_step(config, rngs, n))
                states.append(state)
                outcomes.append(out)
        runs[compiled] = (states, outcomes)
    for got, want in zip(*(runs[c][1] for c in (True, False)), strict=True):
        compare_outcomes(spec, got, want)
    for got, want in zip(*(runs[c][0] for c in (True, False)), strict=True):
        compare_states(got, want)
    return runs[True]


@st.composite
def cases(draw: st.DrawFn, steps: int = 3):
    batch = draw(st.integers(1, 3))
    n = draw(st.sampled_from([1, 2, 3, 4, 7, 12, 30, 70]))
    r = draw(st.integers(0, 2))
    k = draw(st.integers(1, 10))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    d2 = draw(st.sampled_from([1.0, 1.1, 0.7]))
    grid = draw(st.booleans())
    if grid:  # many pairs at exactly d2 and at equal distances (ties), rel components of 0
        cells = np.stack(np.meshgrid(np.arange(GRID_SIDE), np.arange(GRID_SIDE)), -1)
        cells = cells.reshape(-1, 2) * (d2 / 2)
        positions = np.stack([cells[rng.permutation(len(cells))[:n]] for _ in range(batch)])
    else:
        positions = rng.uniform(0.0, draw(st.floats(0.3, 8.0)) * max(1.0, np.sqrt(n) / 3),
                                (batch, n, 2))
    relay_positions = rng.uniform(-1.0, 3.0, (batch, r, 2))
    relays = [
        Relay(f"relay{m}", tuple(relay_positions[0, m].tolist()), float(rng.uniform(0.5, 3.0)))
        for m in range(r)
    ]
    observation = draw(st.sampled_from(["two_hop", "local"]))
    mode = draw(st.sampled_from(["shaped", "state"]))
    config = make_config(
        positions=positions[0], relays=relays, d2=d2, d1=0.8 * d2, eta=0.1 * d2,
        max_neighbors=k, observation=observation, enforce_step_rule=False,
        reward={"mode": mode, "team_ratio": draw(st.sampled_from([0.0, 0.25, 1.0]))},
    )
    relay_positions = np.repeat(relay_positions[:1], batch, axis=0)
    speed = draw(st.sampled_from([0.0, 1.0, 30.0]))  # large moves break and make links
    actions = rng.uniform(-1, 1, (steps, batch, n, 2)) * min(speed, 1.0)
    if speed > 1.0:
        config = make_config(config, max_speed=speed)
    return core.make_spec(config), positions, relay_positions, actions


@settings(max_examples=150, deadline=None)
@given(cases())
def test_kernel_equals_numpy_on_random_configurations(case) -> None:
    run_both(*case)


@st.composite
def fault_cases(draw: st.DrawFn):
    """:func:`cases` over six steps with any mix of the faults and the barrier guard."""
    spec, positions, relay_positions, actions = draw(cases(steps=6))
    fields = {
        "barrier_guard": draw(st.booleans()),
        "d2_spread": draw(st.sampled_from([0.0, 0.05, 0.3])),
        # 4 / s fails a robot with probability 0.18 per step: most fail within the six steps.
        "failure_rate": draw(st.sampled_from([0.0, 0.5, 4.0])),
        # 1 m of noise is clipped at the observation bound.
        "position_noise_std": draw(st.sampled_from([0.0, 0.02, 1.0])),
        "message_loss": draw(st.sampled_from([0.0, 0.3, 1.0])),
    }
    spec = core.make_spec(make_config(spec.config, **fields))
    return spec, positions, relay_positions, actions, draw(st.integers(0, 2**32 - 1))


@settings(max_examples=150, deadline=None)
@given(fault_cases())
def test_kernel_equals_numpy_with_faults_and_the_guard(case) -> None:
    run_both(*case)


@pytest.mark.parametrize("observation", ["two_hop", "local"])
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("n", [7, 20])
def test_kernel_equals_numpy_while_robots_fail_and_the_guard_acts(
    observation: str, seed: int, n: int
) -> None:
    """Forty fast steps of three copies with every fault: robots fail mid-episode (the failed
    ones stop and send no report) and the guard shortens steps, on both paths alike."""
    config = make_config(scenario="random_cluster", n_agents=n, observation=observation,
                         max_speed=0.9, enforce_step_rule=False, **EVERY_FAULT)
    spec = core.make_spec(config)
    rng = np.random.default_rng(seed)
    starts, _ = core.start_batch(config, [rng] * 3)
    actions = rng.choice([-1.0, 1.0], (40, 3, n, 2))
    states, outcomes = run_both(spec, starts, np.zeros((3, 0, 2)), actions, seed)
    failed = np.array([o.metrics["failed_agents"] for o in outcomes])
    assert failed[-1].any() and (failed[len(failed) // 2] < failed[-1]).any()
    assert any(o.metrics["guarded_robots"].any() for o in outcomes)
    assert not states[-1].alive.all()


@pytest.mark.parametrize("name", ["paper_case_1", "paper_case_2", "paper_case_3",
                                  "paper_case_4", "paper_case_5"])
@pytest.mark.parametrize("observation", ["two_hop", "local"])
def test_kernel_equals_numpy_on_the_paper_cases(name: str, observation: str) -> None:
    config = make_config(scenario=name, observation=observation)
    spec = core.make_spec(config)
    positions, relays = core.start_batch(config, [np.random.default_rng(0)])
    relay_positions = np.array([x.position for x in relays], float).reshape(1, -1, 2)
    actions = np.random.default_rng(1).uniform(-1, 1, (10, 1, spec.n_agents, 2))
    run_both(spec, positions, relay_positions, actions)


@pytest.mark.parametrize("fields", [{}, EVERY_FAULT], ids=["exact", "faults"])
@pytest.mark.parametrize("n", [80, 300])
def test_kernel_grid_equals_the_kdtree_path(n: int, fields: dict) -> None:
    """Large swarms: the kernel's grid search against the numpy k-d tree path (with per-robot
    radii, the grid's cells are as wide as the copy's largest radius)."""
    config = make_config(scenario="random_cluster", n_agents=n, **fields)
    spec = core.make_spec(config)
    rng = np.random.default_rng(n)
    starts, _ = core.start_batch(config, [rng, rng])
    starts[1, 0] += 50.0  # an isolated robot: its nearest distance comes from the fallback
    actions = rng.uniform(-1, 1, (4, 2, n, 2))
    run_both(spec, starts, np.zeros((2, 0, 2)), actions)


@pytest.mark.parametrize("name", ["paper_case_2", "paper_case_4"])
@pytest.mark.parametrize("observation", ["two_hop", "local"])
def test_kernel_equals_numpy_on_the_paper_cases_with_faults(name: str, observation: str) -> None:
    """The paper's cases (relays included) under every fault, at a speed the guard acts at."""
    config = make_config(scenario=name, observation=observation, max_speed=0.9,
                         enforce_step_rule=False, **EVERY_FAULT)
    spec = core.make_spec(config)
    positions, relays = core.start_batch(config, [np.random.default_rng(0)])
    relay_positions = np.array([x.position for x in relays], float).reshape(1, -1, 2)
    actions = np.random.default_rng(1).uniform(-1, 1, (20, 1, spec.n_agents, 2))
    run_both(spec, positions, relay_positions, actions, seed=3)


def test_kernel_searches_densely_when_the_swarm_spans_too_many_grid_cells() -> None:
    """Two clusters 1e12 m apart: more cells than the grid takes, so the copy is searched pair by
    pair (kernels._copies.GRID_MAX_CELLS_PER_AXIS); the tables still equal numpy's."""
    n = 70
    config = make_config(scenario="random_cluster", n_agents=n)
    spec = core.make_spec(config)
    rng = np.random.default_rng(3)
    starts, _ = core.start_batch(config, [rng])
    starts[0, n // 2:, 0] += 1e12
    actions = rng.uniform(-1, 1, (3, 1, n, 2))
    run_both(spec, starts, np.zeros((1, 0, 2)), actions)


@pytest.mark.parametrize("fields", [{}, EVERY_FAULT], ids=["exact", "faults"])
def test_auto_resets_equal_numpy(fields: dict) -> None:
    """Batch engine with episodes ending inside the run: obs, rewards and infos agree."""
    runs = {}
    for compiled in (True, False):
        with path(compiled):
            env = BatchEnv(4, scenario="random_cluster", n_agents=5, max_steps=3, **fields)
            obs, infos = env.reset(seed=7)
            rng = np.random.default_rng(0)
            log = [(obs.copy(), infos)]
            for _ in range(8):
                out = env.step(rng.uniform(-1, 1, (4, 5, 2)))
                log.append((out[0].copy(), out[1], out[2], out[3], out[4]))
        runs[compiled] = log
    layout = core.make_spec(make_config(scenario="random_cluster", n_agents=5, **fields)).layout
    theta = layout.slices["hop_theta"]
    for got, want in zip(runs[True], runs[False], strict=True):
        rest = [s for s in range(layout.size) if not theta.start <= s < theta.stop]
        assert_equal(got[0][..., rest], want[0][..., rest], "obs")
        assert_close(got[0][..., theta], want[0][..., theta], kernels.THETA32_BOUND, "hop_theta")
        infos_got, infos_want = got[-1], want[-1]
        assert set(infos_got) == set(infos_want)
        if len(got) > 2:
            assert_close(got[1], want[1], kernels.ANGLE_SUM_BOUND, "rewards")
            assert_equal(got[2], want[2], "terminated")
            assert_equal(got[3], want[3], "truncated")


@pytest.mark.parametrize("fields", [{}, EVERY_FAULT], ids=["exact", "faults"])
@pytest.mark.parametrize("observation", ["two_hop", "local"])
def test_the_parallel_driver_equals_the_serial_one(
    observation: str, fields: dict, monkeypatch
) -> None:
    """The two compilations of the one driver body give the same bits (the other tests' swarms
    are below kernels.PARALLEL_MIN_ROWS robots, so they run the serial one)."""
    runs = {}
    for parallel in (False, True):
        monkeypatch.setattr(kernels, "PARALLEL_MIN_ROWS", 0 if parallel else 10**9)
        env = BatchEnv(3, scenario="random_cluster", n_agents=70, observation=observation,
                       max_steps=3, **fields)
        log = [env.reset(seed=5)[0]]
        rng = np.random.default_rng(2)
        for _ in range(4):
            obs, rewards, *_ = env.step(rng.uniform(-1, 1, (3, 70, 2)))
            log += [obs, rewards, env.swarm_state.link_phase, env.swarm_state.potential]
        runs[parallel] = log
    for got, want in zip(runs[True], runs[False], strict=True):
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes()


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def test_the_argument_groups_are_named_as_in_the_interface() -> None:
    """The driver unpacks, and kernels.sense_step builds, each group of
    kernels.interface.GROUPS as variables named as its fields, in their order."""
    from swarm_env.kernels import _step, interface

    fields_of = {_snake(g.__name__): g._fields for g in interface.GROUPS}
    drive = ast.parse(textwrap.dedent(inspect.getsource(_step._drive))).body[0]
    assert [a.arg for a in drive.args.args] == [*fields_of, "obs"]
    unpacked = {
        node.value.id: tuple(t.id for t in node.targets[0].elts)
        for node in ast.walk(drive)
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Name)
        and isinstance(node.targets[0], ast.Tuple)
    }
    assert unpacked == fields_of
    sense = ast.parse(textwrap.dedent(inspect.getsource(kernels.sense_step))).body[0]
    built = {
        node.targets[0].id: tuple(e.id for e in node.value.elts)
        for node in ast.walk(sense)
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name)
        and node.targets[0].id in fields_of and isinstance(node.value, ast.Tuple)
    }
    assert built == {name: f for name, f in fields_of.items() if name != "static"}
    static = kernels.constants(make_config(), core.make_spec(make_config()).layout,
                               np.zeros(0), 4)
    assert static.args == tuple(static.static) and type(static.static) is interface.Static


def test_the_kernel_reads_the_constants_by_name() -> None:
    """kernels.interface names each entry of the params and offsets vectors."""
    from swarm_env.kernels import interface

    config = make_config(scenario="paper_case_2", observation="local",
                         reward={"mode": "state", "team_ratio": 0.25})
    spec = core.make_spec(config)
    static = spec.kernel_constants.static
    assert tuple(static) == spec.kernel_constants.args
    assert static.params[interface.P_D1] == config.d1
    assert static.params[interface.P_D2SQ] == config.d2**2
    assert static.params[interface.P_TEAM_RATIO] == 0.25
    assert static.params[interface.P_SHAPED] == 0.0
    assert static.params[interface.P_DT] == config.dt
    weights = static.params[interface.P_W0:]
    assert weights[interface.T_EFFORT] == config.reward.effort
    assert static.offsets[interface.O_NBR_BAND_TRIANGLES] == (
        spec.layout.slices["nbr_band_triangles"].start
    )
    two_hop = core.make_spec(make_config(scenario="paper_case_2"))
    offsets = two_hop.kernel_constants.static.offsets
    assert offsets[interface.O_HOP_THETA] == two_hop.layout.slices["hop_theta"].start
    assert offsets[interface.O_NBR_PHASE] == two_hop.layout.slices["nbr_phase"].start


def test_import_does_not_load_numba_or_compile() -> None:
    code = (
        "import sys, swarm_env, swarm_env.core, swarm_env.vector, swarm_env.kernels;"
        "bad = [m for m in ('numba', 'swarm_env.kernels._step', 'swarm_env.kernels._rows',"
        " 'swarm_env.kernels._copies', 'swarm_env.kernels._sums', 'torch') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_environment_switch_selects_the_numpy_stages() -> None:
    code = (
        "from swarm_env import core; from swarm_env.config import make_config;"
        "import sys; sys.exit(1 if core.compiled(core.make_spec(make_config())) else 0)"
    )
    env = {**os.environ, kernels.ENV_SWITCH: "0"}
    assert subprocess.run([sys.executable, "-c", code], env=env).returncode == 0


def test_faults_and_the_guard_take_the_compiled_path() -> None:
    assert kernels.supports(make_config())
    for fault in ({"position_noise_std": 0.01}, {"d2_spread": 0.1}, {"failure_rate": 0.01},
                  {"message_loss": 0.1}, {"barrier_guard": True}, EVERY_FAULT):
        spec = core.make_spec(make_config(**fault))
        assert core.compiled(spec), fault
    connectivity = make_config(protect=PROTECT_CONNECTIVITY, **EVERY_FAULT)
    assert not kernels.supports(connectivity)
    assert not core.compiled(core.make_spec(connectivity))
