"""The barrier guard in the env (``EnvConfig.barrier_guard``) on the closest paper case.

Under the faithful law (eq. 5.2) Case 2's confined 1-2 link comes within 1.4 mm of psi's inner
barrier at 0.92 m with the default step; a longer step carries it across. The guard keeps every
guarded link on its side by construction (:func:`swarm_env.dynamics.guard_step`); where no step
would cross, it does nothing. At any speed (issue 22), a link that one step promotes to CONFINED
lands inside the band, and no protected link is lost.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarm_env
from baselines.protocol import make_controller
from baselines.rollout import Rollout, rollout
from swarm_env import core, kernels
from swarm_env.links import CONFINED

CONFIG = swarm_env.EnvConfig()
INNER, OUTER = CONFIG.d1 - CONFIG.eta, CONFIG.d1 + CONFIG.eta
FAST = 4 * CONFIG.max_speed
"""Four times the default speed: a link changes by up to 2 * sqrt(2) * max_speed * dt = 11.3 cm
per step, beyond the step rule's 6 cm."""
RULE_SPEED = (CONFIG.eta - CONFIG.switch_tol) / (2 * math.sqrt(2) * CONFIG.dt)
"""The step rule's speed limit at the default radii and step (0.424 m/s)."""


def _case_2(**config: object) -> Rollout:
    env = swarm_env.parallel_env(scenario="paper_case_2", **config)
    return rollout(env, make_controller("sequential", env), seed=0, max_steps=1000)


def test_at_the_default_step_the_guard_never_acts() -> None:
    free, guarded = _case_2(), _case_2(barrier_guard=True)
    assert not guarded.metrics["guarded_robots"].any()
    np.testing.assert_array_equal(free.positions, guarded.positions)
    assert INNER < float(np.nanmin(guarded.confined_min)) < INNER + 0.002  # the 1.4 mm case


def test_a_longer_step_crosses_psi_s_barrier_unless_guarded() -> None:
    fast = {"max_speed": FAST, "enforce_step_rule": False}
    free = _case_2(**fast)
    assert float(np.nanmin(free.confined_min)) < INNER  # the sampled law jumps the barrier
    guarded = _case_2(barrier_guard=True, **fast)
    assert guarded.metrics["guarded_robots"].any()
    assert float(np.nanmin(guarded.confined_min)) > INNER
    assert float(np.nanmax(guarded.confined_max)) < OUTER
    final = guarded.final_metrics
    assert final["links_lost"] == 0 and final["in_G"] == 1.0


def test_the_compiled_guard_equals_the_numpy_one() -> None:
    """The guard runs in the compiled step (where numba is there) and gives the numpy stages'
    trajectory, bit for bit, on the fast Case 2 where it acts."""
    on = core.make_spec(swarm_env.EnvConfig(barrier_guard=True))
    assert core.compiled(on) == kernels.enabled()
    runs = {}
    for compiled in (True, False):
        kernels.set_enabled(compiled)
        try:
            runs[compiled] = _case_2(barrier_guard=True, max_speed=FAST, enforce_step_rule=False)
        finally:
            kernels.set_enabled(None)
    assert runs[False].metrics["guarded_robots"].any()
    np.testing.assert_array_equal(runs[True].positions, runs[False].positions)
    np.testing.assert_array_equal(
        runs[True].metrics["guarded_robots"], runs[False].metrics["guarded_robots"]
    )


@pytest.mark.parametrize("observation", ["two_hop", "local"])
def test_random_actions_at_a_long_step_lose_no_protected_link(observation: str) -> None:
    """Full-speed random actions at 0.9 m/s (twice the step rule's): unguarded, links are lost;
    guarded, none is, and no CONFINED link leaves psi's band."""
    losses = {}
    for guard in (False, True):
        env = swarm_env.parallel_env(
            scenario="random_cluster", n_agents=10, observation=observation, max_speed=0.9,
            enforce_step_rule=False, barrier_guard=guard, max_steps=200,
        )
        env.reset(seed=7)
        rng = np.random.default_rng(7)
        for _ in range(200):
            actions = {a: rng.choice([-1.0, 1.0], 2).astype(np.float32) for a in env.agents}
            _, _, _, _, infos = env.step(actions)
            state = env.swarm_state
            if guard:
                _assert_confined_in_band(state)
        losses[guard] = infos[env.possible_agents[0]]["metric/links_lost"]
    assert losses[False] > 0
    assert losses[True] == 0


def _assert_confined_in_band(state: core.SwarmState) -> None:
    ids, confined = state.link_ids[0], state.link_phase[0] == CONFINED
    q = state.positions[0]
    i, s = np.nonzero(confined & (ids >= 0) & (ids < q.shape[0]))
    length = np.linalg.norm(q[ids[i, s]] - q[i], axis=-1)
    assert ((length > INNER) & (length < OUTER)).all()


# -- any speed: issue 22 ------------------------------------------------------------------------
def _pulled_apart(max_speed: float, direction: tuple[float, float]) -> list[tuple[float, int]]:
    """Two robots 0.97 m apart (a DISPERSING link held since reset) pulled apart along
    ``direction`` (unit, or diagonal) at full action for three steps: (length, links_lost)."""
    unit = np.asarray(direction) / np.linalg.norm(direction)
    env = swarm_env.parallel_env(
        positions=((0.0, 0.0), tuple(0.97 * unit)), max_speed=max_speed,
        enforce_step_rule=False, barrier_guard=True,
    )
    env.reset(seed=0)
    a, b = env.possible_agents
    out = []
    for _ in range(3):
        action = np.asarray(direction, np.float32)
        _, _, _, _, infos = env.step({a: -action, b: action})
        q = env.swarm_state.positions[0]
        out.append((float(np.linalg.norm(q[1] - q[0])), int(infos[a]["metric/links_lost"])))
        _assert_confined_in_band(env.swarm_state)
    return out


@pytest.mark.parametrize(
    ("max_speed", "direction"), [(1.2, (1.0, 0.0)), (0.8, (1.0, 1.0))], ids=["x", "diagonal"]
)
def test_a_link_promoted_by_a_long_step_is_still_guarded(
    max_speed: float, direction: tuple[float, float]
) -> None:
    """Issue 22's case: the guard used to let 0.97 m -> 1.09 m (promoted to CONFINED outside the
    band, then skipped as already broken) -> 1.21 m (lost). Now the promoting step is shortened
    to land inside the band, and the band holds from then on."""
    for length, lost in _pulled_apart(max_speed, direction):
        assert INNER < length < OUTER
        assert lost == 0


START = st.one_of(
    st.builds(lambda seed: {"scenario": "random_cluster", "seed": seed}, st.integers(0, 2**16)),
    st.builds(
        lambda positions, seed: {"positions": tuple(positions), "seed": seed},
        st.lists(
            st.tuples(st.floats(0.0, 2.4), st.floats(0.0, 2.4)), min_size=2, max_size=6,
            unique_by=lambda p: (round(p[0], 3), round(p[1], 3)),
        ),
        st.integers(0, 2**16),
    ),
)
"""Seeded random clusters (DISPERSING and CONFINED links at reset) and arbitrary starts (links of
every phase at reset, NEW ones held since reset included)."""
ACTION_KINDS = ("diagonal", "uniform", "outward", "inward")
"""Random corners of the action box, uniform actions, and full diagonal steps away from (or
towards) the swarm's centroid, which stretch (or squeeze) every link at once."""


def _actions(kind: str, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if kind == "diagonal":
        return rng.choice([-1.0, 1.0], q.shape)
    if kind == "uniform":
        return rng.uniform(-1.0, 1.0, q.shape)
    away = np.sign(q - q.mean(axis=0))
    return away if kind == "outward" else -away


@settings(max_examples=40, deadline=None)
@given(
    start=START,
    speed=st.floats(0.1, 10.0).map(lambda factor: factor * RULE_SPEED),
    kind=st.sampled_from(ACTION_KINDS),
    d2_spread=st.sampled_from([0.0, 0.05, 0.3]),
    max_neighbors=st.sampled_from([1, 2, 8]),
    n_agents=st.integers(2, 6),
)
def test_the_guard_keeps_every_protected_link_at_any_speed(
    start: dict, speed: float, kind: str, d2_spread: float, max_neighbors: int, n_agents: int
) -> None:
    """Up to 10 times the step rule's speed, diagonal and random actions, per-robot radii and
    overflowing tables (one or two slots): no protected link is lost and every CONFINED link
    stays in psi's band, every step."""
    start = dict(start)
    seed = start.pop("seed")
    if "scenario" in start:
        start["n_agents"] = n_agents
    env = swarm_env.parallel_env(
        **start, max_speed=speed, enforce_step_rule=False, barrier_guard=True,
        d2_spread=d2_spread, max_neighbors=max_neighbors, max_steps=100,
    )
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(12):
        q = env.swarm_state.positions[0]
        actions = _actions(kind, q, rng).astype(np.float32)
        _, _, _, _, infos = env.step(dict(zip(env.agents, actions, strict=True)))
        assert infos[env.agents[0]]["metric/links_lost"] == 0
        _assert_confined_in_band(env.swarm_state)
