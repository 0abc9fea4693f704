"""Tests of the scripted controllers (baselines.protocol, dispersion, compactness, sequential,
extended, bishop, simple).

The vectorised laws are checked against a naive, loop-per-robot reading of the paper's per-agent
sums written here from the positions and the env's link memory (never from the observation), on
hand-computed cases, and across implementations: the same continuous-time law integrated directly
on positions with a step twenty times finer than the env's must end where the env loop ends.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import swarm_env
from baselines import compactness as cp
from baselines import dispersion
from baselines import potentials as pot
from baselines.bishop import BishopController
from baselines.extended import adjacent
from baselines.protocol import (
    REACH_RESERVE,
    ArrayController,
    Controller,
    ReachGuarded,
    controller_names,
    decode_phase,
    decode_reach,
    guard_reach,
    make_controller,
    read_neighbours,
    read_view,
    velocities_to_actions,
)
from baselines.rollout import rollout
from baselines.sequential import SequentialController
from swarm_env import core
from swarm_env.faults import StepFaults
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE

EXPECTED_NAMES = {
    "sequential",
    "sequential-variable",
    "extended",
    "lattice",
    "lattice-connect",
    "dispersion",
    "bishop",
    "zero",
    "random",
}
CONFIG = swarm_env.EnvConfig()
D1, D2, ETA, TOL = CONFIG.d1, CONFIG.d2, CONFIG.eta, CONFIG.switch_tol
LAW_CONTROLLERS = ("dispersion", "sequential", "sequential-variable", "extended")
TWO_HOP_CONTROLLERS = (
    "sequential", "sequential-variable", "extended", "lattice", "lattice-connect"
)
"""Controllers that read the two-hop fields (nbr_pair_*, hop_*)."""
NEIGHBOUR_CONTROLLERS = ("dispersion", "bishop", "zero", "random")
"""Controllers that read the neighbour slots only: they work on every observation kind."""
WARM_STEPS = 150
"""Steps of the sequential controller before comparing laws: by then links are CONFINED and
compactness triplets are active (asserted), so every term of the law is exercised."""
ORACLE_RTOL = 1e-4
"""Relative agreement of controller and oracle velocities. Observations are float32 (relative
error ~6e-8 on positions); the law amplifies it by at most the psi barrier's log-derivative
times beta, ~1e2 this far (>= 1 cm) from the barrier, hence 1e-4 with a margin."""
ORACLE_ATOL = 1e-7
"""Absolute floor (m/s) for velocity components that vanish."""


# ---------------------------------------------------------------------------------------------
# Naive reading of the laws, one robot, pair and triplet at a time.


def _signed_angle(qi: np.ndarray, qj: np.ndarray, qk: np.ndarray) -> float:
    """theta_ijk at j, from q_ji to q_jk, CCW positive: arccos (eq. 2.3) signed by the cross."""
    a, b = qi - qj, qk - qj
    cosine = float(a @ b) / (math.hypot(*a) * math.hypot(*b))
    magnitude = math.acos(min(1.0, max(-1.0, cosine)))
    return -magnitude if a[0] * b[1] - a[1] * b[0] < 0 else magnitude


def _rot_cw(v: np.ndarray) -> np.ndarray:
    return np.array([v[1], -v[0]])


def _slope(beta: float, phase: int, gamma_scale: float, psi_scale: float) -> float:
    """dV/dbeta of the potential the phase selects (Section 3.2), from the scalar closed forms."""
    value = float(pot.dgamma_dbeta(beta, D1, gamma_scale))
    if phase == CONFINED:
        value += float(pot.dpsi_dbeta(beta, D1, ETA, psi_scale))
    elif phase == NEW:
        value += float(pot.dpsi_h_dbeta(beta, D1, ETA, psi_scale))
    return value


def naive_law(
    positions: np.ndarray, phase: dict[tuple[int, int], int], controller: object, kind: str
) -> np.ndarray:
    """Velocities (m/s) before saturation of ``alpha u1 + lambda u2`` (eq. 5.2).

    Args:
        positions: (N, 2) robot positions.
        phase: link phase of every linked robot pair ``(i, j)`` (both orders).
        controller: gives the gains (alpha, lam, gain, gamma_scale, psi_scale).
        kind: ``dispersion``, ``faithful`` (eq. 4.2 on every triplet) or ``extended``.
    """
    n = len(positions)
    nbrs = [[j for j in range(n) if (i, j) in phase] for i in range(n)]
    u1 = np.zeros((n, 2))
    for i in range(n):
        for j in nbrs[i]:
            d = positions[j] - positions[i]
            coeff = _slope(float(d @ d), phase[i, j], controller.gamma_scale, controller.psi_scale)
            u1[i] += 2.0 * coeff * d
    u2 = np.zeros((n, 2))
    if kind != "dispersion":
        gain = controller.gain
        for j in range(n):
            for i in nbrs[j]:
                others = [k for k in nbrs[j] if k != i]
                angles = {
                    k: _signed_angle(positions[i], positions[j], positions[k]) for k in others
                }
                for k, theta in angles.items():
                    if kind == "extended":
                        ccw = [a for a in angles.values() if a > 0]
                        cw = [a for a in angles.values() if a < 0]
                        is_next = (theta > 0 and theta == min(ccw)) or (
                            theta < 0 and theta == max(cw)
                        )
                        if not is_next:
                            continue
                    gated = phase[j, i] == CONFINED and phase[j, k] == CONFINED
                    if not gated or phase.get((i, k), NONE) == CONFINED:
                        continue
                    k_gain = float(gain(np.array(abs(theta))))
                    chi = k_gain * (theta - math.copysign(math.pi / 3, theta))
                    force = -chi * _rot_cw(positions[i] - positions[j])
                    u2[i] += force
                    if kind == "extended":
                        u2[j] -= force
    lam = getattr(controller, "lam", 0.0)
    return controller.alpha * u1 + lam * u2


def saturate(v: np.ndarray, max_speed: float) -> np.ndarray:
    """Direction-preserving saturation at max_speed, one robot at a time."""
    out = v.copy()
    for i, row in enumerate(v):
        speed = math.hypot(*row)
        if speed > max_speed:
            out[i] = row * (max_speed / speed)
    return out


def env_phases(env: swarm_env.CompactFormationEnv) -> dict[tuple[int, int], int]:
    """The env's link memory as a pair dict (tests may read internals; controllers never do)."""
    st = env.swarm_state
    ids, phases = st.link_ids[0], st.link_phase[0]
    n = env.n_agents
    return {
        (i, int(j)): int(p)
        for i in range(n)
        for j, p in zip(ids[i], phases[i], strict=True)
        if 0 <= j < n and p != NONE
    }


KIND = {
    "dispersion": "dispersion",
    "sequential": "faithful",
    "sequential-variable": "faithful",
    "extended": "extended",
}


# ---------------------------------------------------------------------------------------------
# Protocol, conversion and registry.


def test_registry_has_the_issue_names() -> None:
    assert set(controller_names()) == EXPECTED_NAMES


def test_unknown_controller_names_the_valid_ones() -> None:
    env = swarm_env.parallel_env()
    with pytest.raises(ValueError, match="unknown controller 'seq'.*sequential"):
        make_controller("seq", env)


def test_unknown_parameter_names_the_controller() -> None:
    env = swarm_env.parallel_env()
    with pytest.raises(TypeError, match="'sequential'.*alhpa"):
        make_controller("sequential", env, alhpa=1.0)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), True])
def test_bad_gain_is_rejected(bad: float) -> None:
    env = swarm_env.parallel_env()
    with pytest.raises(ValueError, match="lam"):
        make_controller("sequential", env, lam=bad)


def test_env_without_layout_is_rejected() -> None:
    with pytest.raises(TypeError, match="layout"):
        make_controller("zero", SimpleNamespace(config=CONFIG))


@pytest.mark.parametrize("name", sorted(EXPECTED_NAMES))
def test_controllers_need_only_the_public_layout_and_config(name: str) -> None:
    env = swarm_env.parallel_env(scenario="paper_case_4")
    obs, _ = env.reset(seed=0)
    public = SimpleNamespace(layout=env.layout, config=env.config)
    a = make_controller(name, public, **({"seed": 3} if name == "random" else {}))
    b = make_controller(name, env, **({"seed": 3} if name == "random" else {}))
    assert isinstance(a, Controller)
    out_a, out_b = a(obs), b(obs)
    assert list(out_a) == list(obs)
    for agent, action in out_a.items():
        assert action.dtype == np.float32 and action.shape == (2,)
        assert np.all(np.abs(action) <= 1.0)
        np.testing.assert_array_equal(action, out_b[agent])


@pytest.mark.parametrize("name", LAW_CONTROLLERS)
def test_u1_controllers_use_the_dispersion_gains_not_the_unit_scale(name: str) -> None:
    params = make_controller(name, swarm_env.parallel_env()).params()
    assert params["gamma_scale"] == dispersion.DEFAULT_GAMMA_SCALE == 0.3
    assert params["psi_scale"] == dispersion.DEFAULT_PSI_SCALE == 0.01
    # The potentials' default is their normalised form, a different concept with its own name.
    assert pot.UNIT_SCALE == 1.0
    assert not hasattr(pot, "DEFAULT_GAMMA_SCALE") and not hasattr(pot, "DEFAULT_PSI_SCALE")


# ---------------------------------------------------------------------------------------------
# Observation kinds: the two-hop laws refuse the "local" layout, the others run on both.


def test_the_kinds_split_the_registry() -> None:
    assert set(TWO_HOP_CONTROLLERS) | set(NEIGHBOUR_CONTROLLERS) == EXPECTED_NAMES


@pytest.mark.parametrize("name", TWO_HOP_CONTROLLERS)
def test_two_hop_controllers_refuse_the_local_layout(name: str) -> None:
    env = swarm_env.parallel_env(scenario="paper_case_4", observation="local")
    assert env.layout.kind == "local"
    with pytest.raises(ValueError, match=rf"{name}.*'local'.*observation=\"two_hop\""):
        make_controller(name, env)


def test_direct_construction_refuses_the_local_layout_too() -> None:
    env = swarm_env.parallel_env(observation="local")
    with pytest.raises(ValueError, match="'local' observation layout"):
        SequentialController(env.layout, env.config)


@pytest.mark.parametrize("name", NEIGHBOUR_CONTROLLERS)
def test_neighbour_controllers_act_alike_on_both_kinds(name: str) -> None:
    # Same start, two layouts: a controller that reads only nbr_* must not see the difference.
    actions = []
    for kind in ("two_hop", "local"):
        env = swarm_env.parallel_env(scenario="paper_case_4", observation=kind)
        obs, _ = env.reset(seed=0)
        ctrl = make_controller(name, env)
        ctrl.reset(3)
        actions.append(np.stack(list(ctrl(obs).values())))
    np.testing.assert_array_equal(actions[0], actions[1])
    if name in ("dispersion", "random"):
        assert np.abs(actions[0]).max() > 0.0, "the comparison is vacuous"


def test_neighbour_controllers_roll_out_on_the_local_layout() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1", observation="local")
    run = rollout(env, make_controller("dispersion", env), seed=0)
    assert run.converged and run.final_metrics["links_lost"] == 0


def test_read_view_needs_the_two_hop_layout() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_4", observation="local")
    obs, _ = env.reset(seed=0)
    stacked = np.stack(list(obs.values()))
    with pytest.raises(ValueError, match="read_view.*'local'"):
        read_view(env.layout, stacked)
    near = read_neighbours(env.layout, stacked)
    two_hop = swarm_env.parallel_env(scenario="paper_case_4")
    full = read_view(two_hop.layout, np.stack(list(two_hop.reset(seed=0)[0].values())))
    np.testing.assert_array_equal(near.nbr_rel, full.nbr_rel)
    np.testing.assert_array_equal(near.nbr_robot, full.nbr_robot)
    np.testing.assert_array_equal(near.nbr_phase, full.nbr_phase)


def test_empty_observations_give_empty_actions() -> None:
    env = swarm_env.parallel_env()
    assert make_controller("sequential", env)({}) == {}


def test_wrong_observation_size_is_rejected() -> None:
    env = swarm_env.parallel_env()
    with pytest.raises(ValueError, match="shape"):
        make_controller("sequential", env)({"robot_0": np.zeros(3, np.float32)})


def test_velocities_to_actions_hand_cases() -> None:
    v = np.array([[0.1, 0.0], [0.3, 0.4], [0.0, 0.0], [-0.2, 0.0], [0.0, -0.1999]])
    a = velocities_to_actions(v, max_speed=0.2)
    # 0.1 m/s is half the max; (0.3, 0.4) has norm 2.5 max -> scaled to norm 1, direction kept.
    expected = np.array([[0.5, 0.0], [0.6, 0.8], [0.0, 0.0], [-1.0, 0.0], [0.0, -0.9995]])
    np.testing.assert_allclose(a, expected, atol=1e-7)
    assert a.dtype == np.float32


def test_velocities_to_actions_keeps_direction_and_bounds_norm() -> None:
    rng = np.random.default_rng(0)
    v = rng.normal(scale=1.0, size=(500, 2))
    a = velocities_to_actions(v, max_speed=0.2).astype(np.float64)
    norms = np.linalg.norm(a, axis=1)
    assert norms.max() <= 1.0 + 1e-6
    cross = a[:, 0] * v[:, 1] - a[:, 1] * v[:, 0]
    assert np.abs(cross).max() < 1e-6 * np.abs(v).max()
    assert (np.einsum("nd,nd->n", a, v) > 0).all()


@pytest.mark.parametrize(
    ("velocities", "speed", "match"),
    [
        (np.zeros(2), 0.2, "shape"),
        (np.full((1, 2), np.nan), 0.2, "finite"),
        (np.zeros((1, 2)), 0.0, "max_speed"),
    ],
)
def test_velocities_to_actions_rejects_bad_input(
    velocities: np.ndarray, speed: float, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        velocities_to_actions(velocities, speed)


def test_decode_phase() -> None:
    one_hot = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0]], np.float32)
    np.testing.assert_array_equal(decode_phase(one_hot), [DISPERSING, CONFINED, NEW, NONE])


# ---------------------------------------------------------------------------------------------
# Gains (eqs. 4.2, 4.4).


def test_constant_gain_and_chi_hand_values() -> None:
    gain = cp.ConstantGain(2.0)
    theta = np.array([math.pi / 2, -math.pi / 2, math.pi / 3, -2 * math.pi / 3])
    # chi = K (theta - sign(theta) pi/3): 2 * (pi/6), 2 * (-pi/6), 0, 2 * (-pi/3).
    np.testing.assert_allclose(
        cp.chi(theta, gain), [math.pi / 3, -math.pi / 3, 0.0, -2 * math.pi / 3]
    )


def test_variable_gain_is_k_prime_over_k_squared() -> None:
    gain = cp.VariableGain(gain=1.5, width=0.4)
    x = np.linspace(0.3, 3.0, 50)
    h = 1e-6
    k_prime = (gain.shape(x + h) - gain.shape(x - h)) / (2 * h)
    np.testing.assert_allclose(k_prime / gain.shape(x) ** 2, gain(x), rtol=1e-6)
    assert (gain.shape(x) > 0).all() and (np.diff(gain.shape(x)) > 0).all()
    assert (gain(x) > 0).all() and (np.diff(gain(x)) < 0).all()
    np.testing.assert_allclose(gain(np.array(2 * math.pi / 3)), 1.5)


@pytest.mark.parametrize(
    ("width", "star_unstable"),
    [
        (cp.DEFAULT_WIDTH, True),
        (0.9 * cp.STAR_STABILITY_WIDTH, True),
        (1.1 * cp.STAR_STABILITY_WIDTH, False),
    ],
)
def test_star_stability_threshold_of_the_variable_gain(width: float, star_unstable: bool) -> None:
    # f(x) = K(x) (x - pi/3); the star is unstable iff f'(2 pi/3) < 0 (compactness docstring).
    gain = cp.VariableGain(width=width)
    x, h = 2 * math.pi / 3, 1e-6
    f = [float(gain(np.array(y))) * (y - math.pi / 3) for y in (x - h, x + h)]
    assert ((f[1] - f[0]) / (2 * h) < 0) == star_unstable


def test_constant_gain_keeps_the_star_stable() -> None:
    gain = cp.ConstantGain()
    x, h = 2 * math.pi / 3, 1e-6
    f = [float(gain(np.array(y))) * (y - math.pi / 3) for y in (x - h, x + h)]
    assert (f[1] - f[0]) / (2 * h) > 0


# ---------------------------------------------------------------------------------------------
# Hand cases through the env's observations.


def _obs_velocities(name: str, positions: list[tuple[float, float]], **params: float) -> np.ndarray:
    env = swarm_env.parallel_env(positions=tuple(positions))
    obs, _ = env.reset(seed=0)
    ctrl = make_controller(name, env, **params)
    return ctrl.velocities(ctrl.stack(obs)[1])


def test_dispersion_of_a_close_pair_matches_the_closed_form() -> None:
    v = _obs_velocities("dispersion", [(0.0, 0.0), (0.5, 0.0)], alpha=2.0, gamma_scale=0.7)
    # u_01 = 2 * alpha * dgamma/dbeta(0.25) * (q_1 - q_0), DISPERSING (gamma only).
    coeff = float(pot.dgamma_dbeta(0.25, D1, 0.7))
    expected = 2.0 * 2.0 * coeff * np.array([[0.5, 0.0], [-0.5, 0.0]])
    np.testing.assert_allclose(v, expected, rtol=1e-6)
    assert v[0, 0] < 0 < v[1, 0]  # repulsion


def test_relay_links_are_not_controlled() -> None:
    relay = swarm_env.Relay("base", (0.3, 0.0), 1.0)
    env = swarm_env.parallel_env(positions=((0.0, 0.0), (5.0, 5.0)), relays=(relay,))
    obs, _ = env.reset(seed=0)
    ctrl = make_controller("sequential", env)
    np.testing.assert_array_equal(ctrl.velocities(ctrl.stack(obs)[1]), 0.0)


def test_compactness_turns_the_ends_towards_each_other() -> None:
    # j at the origin, i at (1, 0), k at 100 degrees CCW: both links exactly d1 (CONFINED at
    # start), i-k at 1.53 m, unlinked. theta_ijk = +100 deg, so i moves CCW (towards +y, to k)
    # at lambda K (100 - 60) deg * d1, k moves CW by symmetry, and j feels no compactness.
    ang = math.radians(100.0)
    k_pos = (math.cos(ang), math.sin(ang))
    lam, gain = 0.05, 1.0
    v = _obs_velocities("sequential", [(1.0, 0.0), (0.0, 0.0), k_pos], lam=lam, gain=gain)
    speed = lam * gain * math.radians(40.0) * D1
    np.testing.assert_allclose(v[0], [0.0, speed], atol=1e-6)
    expected_k = speed * np.array([math.sin(ang), -math.cos(ang)])  # CW tangent at k
    np.testing.assert_allclose(v[2], expected_k, atol=1e-6)
    np.testing.assert_allclose(v[1], 0.0, atol=1e-6)


def test_compactness_opens_an_angle_below_sixty_degrees() -> None:
    # Sides d1 at 50 degrees: i-k = 0.845 m is linked but DISPERSING (not CONFINED), so the
    # triplet still acts, with chi < 0: i turns away from k. Dispersion is subtracted out.
    ang = math.radians(50.0)
    v = _obs_velocities("sequential", [(1.0, 0.0), (0.0, 0.0), (math.cos(ang), math.sin(ang))])
    compact = v - _obs_velocities(
        "dispersion", [(1.0, 0.0), (0.0, 0.0), (math.cos(ang), math.sin(ang))]
    )
    assert compact[0, 1] < 0  # i turns CW, away from k


def test_confined_complete_triplet_is_switched_off() -> None:
    # Equilateral, every side exactly d1: all links CONFINED, so no triplet acts and psi is at
    # its minimum: the triangle is at rest.
    tri = [(0.0, 0.0), (1.0, 0.0), (0.5, math.sqrt(3) / 2)]
    np.testing.assert_allclose(_obs_velocities("sequential", tri), 0.0, atol=1e-6)
    np.testing.assert_allclose(_obs_velocities("extended", tri), 0.0, atol=1e-6)


def test_bishop_hand_cases() -> None:
    # Equilateral: every angle is pi/3, no motion at any scale.
    for side in (0.3, 1.0):
        tri = [(0.0, 0.0), (side, 0.0), (side / 2, side * math.sqrt(3) / 2)]
        np.testing.assert_allclose(_obs_velocities("bishop", tri), 0.0, atol=1e-6)
    # Right angle at robot 0 (too wide): it backs away from its neighbours along the bisector.
    v = _obs_velocities("bishop", [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5)], gain=0.1)
    speed = 0.1 * (math.pi / 3 - math.pi / 2)
    np.testing.assert_allclose(v[0], speed * np.array([1.0, 1.0]), atol=1e-6)
    # One neighbour only: still.
    np.testing.assert_allclose(_obs_velocities("bishop", [(0.0, 0.0), (0.5, 0.0)]), 0.0)


def test_bishop_rejects_a_target_of_pi() -> None:
    env = swarm_env.parallel_env()
    with pytest.raises(ValueError, match="target"):
        BishopController(env.layout, env.config, target=math.pi)


def test_adjacent_picks_the_ccw_and_cw_next() -> None:
    theta = np.array([[0.5, 1.0, -0.2, -2.0, 0.1]])
    candidate = np.array([[True, True, True, True, False]])
    np.testing.assert_array_equal(adjacent(theta, candidate), [[True, False, True, False, False]])
    only_positive = np.array([[0.5, 1.0]])
    np.testing.assert_array_equal(adjacent(only_positive, np.ones((1, 2), bool)), [[True, False]])


def test_zero_and_random() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=5)
    obs, _ = env.reset(seed=1)
    zero = make_controller("zero", env)
    assert all(np.all(a == 0) for a in zero(obs).values())
    state = np.random.get_state()  # noqa: NPY002
    rand = make_controller("random", env)
    rand.reset(7)
    first = np.stack(list(rand(obs).values()))
    rand.reset(7)
    np.testing.assert_array_equal(first, np.stack(list(rand(obs).values())))
    rand.reset(8)
    assert not np.array_equal(first, np.stack(list(rand(obs).values())))
    assert np.linalg.norm(first, axis=1).max() <= 1.0
    assert np.all(np.random.get_state()[1] == state[1])  # noqa: NPY002


# ---------------------------------------------------------------------------------------------
# Vectorised law == naive law, on warmed-up random swarms.


@pytest.mark.parametrize("name", LAW_CONTROLLERS)
@pytest.mark.parametrize("seed", [0, 1])
def test_vectorised_law_matches_the_naive_sums(name: str, seed: int) -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
    warm = make_controller("sequential", env)
    obs, _ = env.reset(seed=seed)
    for _ in range(WARM_STEPS):
        obs = env.step(warm(obs))[0]
    ctrl = make_controller(name, env)
    got = ctrl.velocities(ctrl.stack(obs)[1])
    positions = env.swarm_state.positions[0]
    expected = naive_law(positions, env_phases(env), ctrl, KIND[name])
    np.testing.assert_allclose(got, expected, rtol=ORACLE_RTOL, atol=ORACLE_ATOL)
    if name != "dispersion":
        compact = got - make_controller("dispersion", env).velocities(ctrl.stack(obs)[1])
        assert np.abs(compact).max() > 1e-3, "no compactness triplet active: the test is vacuous"


def test_extended_forces_sum_to_zero() -> None:
    # Every triplet's forces sum to zero and dispersion forces are antisymmetric, so the swarm's
    # velocities sum to zero (no centroid drift) -- unlike the faithful law.
    env = swarm_env.parallel_env(scenario="chain", n_agents=7)
    warm = make_controller("sequential", env)
    obs, _ = env.reset(seed=0)
    for _ in range(WARM_STEPS):
        obs = env.step(warm(obs))[0]
    ext, seq = make_controller("extended", env), make_controller("sequential", env)
    stacked = ext.stack(obs)[1]
    v_ext, v_seq = ext.velocities(stacked), seq.velocities(stacked)
    scale = np.abs(v_ext).max()
    assert np.abs(v_ext.sum(axis=0)).max() < 1e-5 * scale
    assert np.abs(v_seq.sum(axis=0)).max() > 1e-3 * np.abs(v_seq).max()


# ---------------------------------------------------------------------------------------------
# Cross-implementation: the continuous-time law integrated directly on positions.

FINE_SUBSTEPS = 20
"""The direct integration uses dt / 20."""
CROSS_POSITION_TOL = 5e-3
"""Final positions (m) of the env loop and of the fine integration agree within 5 mm (measured:
1.9 mm). The paths differ by the env's zero-order hold (each action held 0.05 s instead of
2.5 ms), an O(dt) offset that slightly shifts and turns the final triangle; a wrong sign, gate or
saturation ends metres or a different shape away. The shape must agree closer (CROSS_SHAPE_TOL)."""
CROSS_SHAPE_TOL = 1e-3
"""Sides (m) of the two final triangles: both sit at psi's minimum (all sides d1) to within the
convergence criterion: a speed below 1e-3 m/s leaves a side at most ~3e-4 m off d1 (measured:
1e-4 m for the fine run, which stops at the env run's step count)."""


def integrate_fine(positions: np.ndarray, ctrl: object, kind: str, n_steps: int) -> np.ndarray:
    """Euler with h = dt / FINE_SUBSTEPS of the saturated law, with its own link memory."""
    q = np.array(positions, dtype=float)
    n = len(q)
    h = CONFIG.dt / FINE_SUBSTEPS
    phase: dict[tuple[int, int], int] = {}
    for _ in range(n_steps * FINE_SUBSTEPS + 1):
        memory = {}
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                dist = math.dist(q[i], q[j])
                if dist > D2:
                    continue
                old = phase.get((i, j))
                if old is None:
                    new = DISPERSING if dist < D1 - TOL else (CONFINED if dist <= D1 + TOL else NEW)
                elif old == DISPERSING and dist >= D1 - TOL or old == NEW and dist <= D1 + TOL:
                    new = CONFINED
                else:
                    new = old
                memory[i, j] = new
        phase = memory
        q = q + h * saturate(naive_law(q, phase, ctrl, kind), CONFIG.max_speed)
    return q


def _sides(q: np.ndarray) -> np.ndarray:
    return np.array([math.dist(q[a], q[b]) for a in range(len(q)) for b in range(a + 1, len(q))])


def test_env_loop_matches_a_fine_integration_of_the_law_on_case_3() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_3")
    ctrl = make_controller("sequential", env)
    run = rollout(env, ctrl, seed=0)
    assert run.converged
    fine = integrate_fine(run.positions[0], ctrl, "faithful", run.n_steps)
    np.testing.assert_allclose(_sides(fine), _sides(run.final_positions), atol=CROSS_SHAPE_TOL)
    np.testing.assert_allclose(_sides(fine), D1, atol=CROSS_SHAPE_TOL)
    np.testing.assert_allclose(fine, run.final_positions, atol=CROSS_POSITION_TOL)


# -- per-robot reach (EnvConfig.d2_spread) -------------------------------------------------------
def _run_core(config, positions, radii, name: str, steps: int, failing=None):
    """Run controller ``name`` on the core stages from ``positions`` with the given radii;
    ``failing`` (N,) bool fails those robots at the first step. Returns the final state and
    outcome."""
    spec = core.make_spec(config)
    pos = np.asarray(positions, float)[None]
    state, out = core.reset(
        spec, pos, np.zeros((1, 0, 2)), radii=None if radii is None else np.asarray(radii)[None]
    )
    controller = make_controller(name, SimpleNamespace(layout=spec.layout, config=config))
    controller.reset(0)
    n = pos.shape[1]
    for step in range(steps):
        live = np.flatnonzero(state.alive[0])
        actions = controller({str(i): out.obs[0, i] for i in live})
        stacked = np.zeros((1, n, 2))
        for i in live:
            stacked[0, i] = actions[str(i)]
        draws = None
        if failing is not None and step == 0:
            draws = StepFaults(failing=np.asarray(failing)[None], noise=None, lost=None)
        state, out = core.step(spec, state, stacked, draws=draws)
    return state, out


def test_decode_reach_reads_the_field_or_d2() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=5, d2_spread=0.1)
    obs, _ = env.reset(seed=1)
    stacked = np.stack([obs[a] for a in env.agents])
    reach = decode_reach(env.layout, stacked, env.config)
    assert np.array_equal(reach, env.layout.get(stacked, "nbr_reach").astype(np.float64))
    # An unreported robot slot takes the smallest radius a draw can give.
    silent = stacked.copy()
    env.layout.get(silent, "nbr_reach")[...] = 0.0  # a view into the copy
    robot = env.layout.get(stacked, "nbr_valid") > 0.5
    want = np.where(robot, 1.1 * 0.9, 0.0)
    assert np.allclose(decode_reach(env.layout, silent, env.config), want)
    plain = swarm_env.parallel_env(scenario="random_cluster", n_agents=5)
    obs, _ = plain.reset(seed=1)
    stacked = np.stack([obs[a] for a in plain.agents])
    assert (decode_reach(plain.layout, stacked, plain.config) == plain.config.d2).all()


def test_guard_reach_bounds_each_ends_share_of_the_margin() -> None:
    dt, reach = 0.05, 1.15
    # Neighbour 1 m ahead (+x): each end may lengthen the link by (1.15 - 0.005 - 1) / 2 a step.
    rel = np.array([[[1.0, 0.0], [0.0, 0.0]]])
    held = np.array([[True, False]])
    share = (reach - REACH_RESERVE - 1.0) / (2 * dt)  # 1.45 m/s
    away = np.array([[-3.0, 0.5]])
    guarded = guard_reach(away, rel, held, np.array([[reach, 0.0]]), dt)
    assert guarded[0] == pytest.approx([-share, 0.5])  # outward part cut, the sideways one kept
    towards = np.array([[0.2, 0.1]])
    assert np.array_equal(guard_reach(towards, rel, held, np.array([[reach, 0.0]]), dt), towards)
    # Two held links pulling opposite ways, both at their reach: the robot stays still.
    rel = np.array([[[1.0, 0.0], [-1.0, 0.0]]])
    stuck = guard_reach(np.array([[0.1, 0.0]]), rel, np.ones((1, 2), bool),
                        np.full((1, 2), 1.0 + REACH_RESERVE), dt)
    assert stuck[0] == pytest.approx([0.0, 0.0])


FLOAT32_POSITION_M = 1e-6
"""Rounding (m) of a float32 relative position near 1 m, with room (its ulp is 1.2e-7)."""


class _Away(ArrayController):
    """Each robot at ``speed`` (normalised) straight away from its first neighbour slot."""

    def __init__(self, layout: swarm_env.ObservationLayout, speed: float = 1.0) -> None:
        self.layout, self.obs_dim, self.speed, self.name = layout, layout.size, speed, "away"

    def act(self, obs: np.ndarray) -> np.ndarray:
        rel = self.layout.get(obs, "nbr_rel_pos")[:, 0].astype(np.float64)
        norm = np.maximum(np.linalg.norm(rel, axis=-1, keepdims=True), 1e-12)
        return (-self.speed * rel / norm).astype(np.float32)


def _run(env: swarm_env.CompactFormationEnv, controller: ArrayController, steps: int,
         seed: int = 0) -> list[float]:
    """Distances between robots 0 and 1 over ``steps`` steps of ``controller``."""
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(steps):
        obs, *_ = env.step(controller(obs))
        out.append(float(np.linalg.norm(env.swarm_state.positions[0, 1]
                                        - env.swarm_state.positions[0, 0])))
    return out


def test_reach_guarded_keeps_a_link_the_policy_pulls_apart() -> None:
    env = swarm_env.parallel_env(positions=((0.0, 0.0), (1.05, 0.0)))
    away = _Away(env.layout)
    plain = _run(env, away, 20)
    assert max(plain) > env.config.d2  # unguarded, the pair breaks its link
    guarded = _run(env, ReachGuarded(away, env.layout, env.config), 200)
    # The guard reads float32 observations: the reserve holds to their rounding (~1e-7 m).
    assert max(guarded) <= env.config.d2 - REACH_RESERVE + FLOAT32_POSITION_M
    assert env.swarm_state.links_lost[0] == 0
    assert guarded[-1] > 1.09  # it still moved out as far as the guard allows


def test_reach_guarded_leaves_actions_away_from_the_edge_alone() -> None:
    env = swarm_env.parallel_env(positions=((0.0, 0.0), (1.0, 0.0)))
    obs, _ = env.reset(seed=0)
    stacked = np.stack([obs[a] for a in env.agents])
    away = _Away(env.layout, speed=0.7)
    want = away.act(stacked)
    got = ReachGuarded(away, env.layout, env.config).act(stacked)
    assert np.array_equal(got, want)
    assert ReachGuarded(away, env.layout, env.config).name == "away+guard"


def test_reach_guarded_random_actions_lose_no_link() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7, max_steps=400)

    class Uniform(ArrayController):
        def __init__(self) -> None:
            self.obs_dim, self.name, self.rng = env.layout.size, "uniform", np.random.default_rng(0)

        def act(self, obs: np.ndarray) -> np.ndarray:
            return self.rng.uniform(-1.0, 1.0, (obs.shape[0], 2)).astype(np.float32)

    lost = {}
    for guard in (False, True):
        policy: ArrayController = Uniform()
        if guard:
            policy = ReachGuarded(policy, env.layout, env.config)
        run = rollout(env, policy, seed=3, max_steps=400, stop_when_converged=False)
        lost[guard] = int(run.final_metrics["links_lost"])
    assert lost[False] > 0 and lost[True] == 0


def test_reach_guarded_refuses_another_layout() -> None:
    env = swarm_env.parallel_env(positions=((0.0, 0.0), (1.0, 0.0)))
    local = swarm_env.parallel_env(positions=((0.0, 0.0), (1.0, 0.0)), observation="local")
    with pytest.raises(ValueError, match="ReachGuarded needs the inner controller's layout"):
        ReachGuarded(_Away(env.layout), local.layout, local.config)
    with pytest.raises(TypeError, match="inner must be an ArrayController"):
        ReachGuarded(object(), env.layout, env.config)  # type: ignore[arg-type]


REACH_PAIR_M = 1.101
"""A link held at reset beyond d2 = 1.1 m, inside its pair's reach (issue 20, item 4)."""


@pytest.mark.parametrize("name", ["lattice", "extended", "sequential", "dispersion"])
def test_a_link_held_at_reset_inside_its_reach_is_kept(name: str) -> None:
    # Robot 2 sits between 0 and 1, close to both: its dispersion pushes them apart, so every
    # law pulls the 0-1 link (1.101 m, reach min(1.2, 1.15) = 1.15 m) past d2 and, unguarded,
    # past its reach.
    positions = [(0.0, 0.0), (REACH_PAIR_M, 0.0), (0.6, 0.05)]
    config = swarm_env.make_config(positions=positions, d2_spread=0.1)
    state, _ = _run_core(config, positions, [1.2, 1.15, 1.2], name, 300)
    assert state.links_lost[0] == 0
    assert np.linalg.norm(state.positions[0, 1] - state.positions[0, 0]) <= 1.15


@pytest.mark.parametrize("name", ["lattice", "extended", "sequential", "dispersion"])
def test_a_link_whose_reach_is_below_d1_is_kept(name: str) -> None:
    # Two robots 0.9 m apart whose reach min(1.0, 0.995) lies below d1: every law drives the
    # link to d1 = 1 m (psi's band reaches d1 + eta = 1.08 m), past its reach unless guarded.
    positions = [(0.0, 0.0), (0.9, 0.0)]
    config = swarm_env.make_config(positions=positions, d2_spread=0.1)
    state, _ = _run_core(config, positions, [1.0, 0.995], name, 300)
    assert state.links_lost[0] == 0
    assert np.linalg.norm(state.positions[0, 1] - state.positions[0, 0]) <= 0.995


FAILED_HUBS = {
    "chain": [(0.0, 0.0), (-1.0, 0.0), (1.0, 0.0)],
    "star": [(0.0, 0.0), (1.0, 0.0), (-0.5, 0.866), (-0.5, -0.866)],
}
"""Starts whose robot 0 joins all the others: once it fails the working robots are cut apart."""


@pytest.mark.parametrize("shape", sorted(FAILED_HUBS))
@pytest.mark.parametrize(
    ("name", "protect"), [("lattice", "links"), ("lattice-connect", "connectivity")]
)
def test_the_working_robots_close_the_network_round_a_failed_one(
    shape: str, name: str, protect: str
) -> None:
    positions = FAILED_HUBS[shape]
    config = swarm_env.make_config(positions=positions, failure_rate=0.01, protect=protect)
    failing = np.arange(len(positions)) == 0
    state, out = _run_core(config, positions, None, name, 400, failing=failing)
    assert not state.alive[0, 0] and state.alive[0, 1:].all()
    assert out.metrics["components"][0] == 1  # the working robots form one network again
    assert state.links_lost[0] == 0
    assert out.metrics["min_distance"][0] > 0.3  # nobody ran into the failed robot
