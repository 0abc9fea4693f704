"""Tests of the any-N compactness controller (baselines.lattice): its pair coefficient by phase,
the barrier safeguard (Theorem 3.2's margin kept in one sampled step, by construction), the
stiffness damping, and short rollouts on the closest paper case and on tuning seeds."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from baselines import lattice
from baselines.potentials import dgamma_dbeta, dpsi_dbeta
from baselines.protocol import make_controller, read_view
from baselines.rollout import rollout
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE
from swarm_env.observations import PHASES, one_hot_phase

CONFIG = swarm_env.EnvConfig()
D1, D2, ETA, TOL = CONFIG.d1, CONFIG.d2, CONFIG.eta, CONFIG.switch_tol
CASE_2_SEQUENTIAL_CLOSEST_M = 0.9214
"""Closest approach of a confined link to psi's inner barrier under the faithful law, Case 2 (m):
1.4 mm inside 0.92; the lattice law must keep a wider margin there."""


def _coeff(beta: float, phase: int) -> float:
    c = lattice.LatticeController(swarm_env.parallel_env().layout, CONFIG)
    return float(c._coefficient(np.array([beta]), np.array([phase], np.int8))[0])


def test_registered_and_refuses_the_local_layout() -> None:
    env = swarm_env.parallel_env()
    assert isinstance(make_controller("lattice", env), lattice.LatticeController)
    with pytest.raises(ValueError, match="'local'"):
        make_controller("lattice", swarm_env.parallel_env(observation="local"))


@pytest.mark.parametrize(
    ("name", "value"), [("lam", 0.0), ("k_new", -1.0), ("safety", 1.0), ("deadband", -1.0)]
)
def test_bad_parameters_are_rejected(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        make_controller("lattice", swarm_env.parallel_env(), **{name: value})


def test_pair_coefficient_by_phase() -> None:
    c = make_controller("lattice", swarm_env.parallel_env())
    # NONE: nothing; NEW beyond d1 + eta (psi^h flat there): the spring still pulls in.
    assert _coeff(1.0, NONE) == 0.0
    far = 1.09**2
    assert _coeff(far, NEW) == pytest.approx(c.k_new * (far / D1**2 - 1.0))
    # CONFINED: eq. (3.2)'s gamma + psi, plus the spring, zero at d1.
    assert _coeff(D1**2, CONFINED) == pytest.approx(0.0, abs=1e-12)
    b = 1.05**2
    expected = dpsi_dbeta(b, D1, ETA, c.psi_scale) + c.k_new * (b - 1.0)
    assert _coeff(b, CONFINED) == pytest.approx(float(expected))
    # DISPERSING: gamma's pair speed capped, plus the outward push.
    b = 0.3**2
    g = float(dgamma_dbeta(b, D1, c.gamma_scale))
    capped = max(g, -c.gamma_speed / (2 * 0.3))
    assert capped > g
    assert _coeff(b, DISPERSING) == pytest.approx(capped + c.k_dispersing * (b - 1.0))


def _pair_view(length: float, phase: int) -> tuple[lattice.LatticeController, np.ndarray]:
    """A two-robot start with the link at ``length``, its phase forced, and the observations."""
    env = swarm_env.parallel_env(positions=((0.0, 0.0), (length, 0.0)))
    obs, _ = env.reset(seed=0)
    ctrl = make_controller("lattice", env)
    stacked = np.stack([obs[a] for a in env.agents]).copy()
    sl = env.layout.slices["nbr_phase"]
    phases = stacked[:, sl].reshape(len(stacked), -1, len(PHASES))
    phases[:, 0] = one_hot_phase(np.array(phase, np.int8))
    stacked[:, sl] = phases.reshape(len(stacked), -1)
    return ctrl, stacked


@pytest.mark.parametrize("length", [D1 - ETA + 0.004, D1 + ETA - 0.004])
def test_safeguard_keeps_half_the_barrier_margin_per_step(length: float) -> None:
    ctrl, stacked = _pair_view(length, CONFINED)
    margin = min(length - (D1 - ETA), (D1 + ETA) - length)
    v = ctrl.velocities(stacked)
    step = np.minimum(np.linalg.norm(v, axis=-1), CONFIG.max_speed) * CONFIG.dt
    assert (step <= (1 - ctrl.safety) * margin / 2 + 1e-12).all()
    assert (step > 0).all()
    # Without the safeguard the same state would move each end by more.
    unguarded = make_controller("lattice", swarm_env.parallel_env(), safeguard=False, damping=False)
    raw = np.linalg.norm(unguarded.velocities(stacked), axis=-1)
    assert (np.minimum(raw, CONFIG.max_speed) * CONFIG.dt > step).all()


def test_damping_divides_by_the_link_stiffness() -> None:
    ctrl, stacked = _pair_view(D1 + ETA - 0.01, CONFINED)
    pair, stiffness = ctrl.pair_velocity(read_view(ctrl.layout, stacked))
    assert (2 * CONFIG.dt * stiffness > 1).all()  # this close to the barrier the link is stiff
    free = make_controller("lattice", swarm_env.parallel_env(), safeguard=False, deadband=0.0)
    v = free.velocities(stacked)
    expected = pair * ctrl.alpha / (2 * CONFIG.dt * ctrl.alpha * stiffness)[:, None]
    np.testing.assert_allclose(v, expected, rtol=1e-9)


def test_case_2_keeps_a_wider_barrier_margin_than_the_faithful_law() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_2")
    r = rollout(env, make_controller("lattice", env), seed=0)
    closest = float(np.nanmin(r.confined_min))
    assert closest > CASE_2_SEQUENTIAL_CLOSEST_M + 0.01
    assert float(np.nanmax(r.confined_max)) < D1 + ETA
    m = r.final_metrics
    assert m["links_lost"] == 0 and m["in_G"] and m["compactness"] == 1.0
    assert r.converged


@pytest.mark.parametrize("seed", [1002, 1003])
def test_tuning_seeds_of_seven_reach_g_without_chatter(seed: int) -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
    r = rollout(env, make_controller("lattice", env), seed=seed)
    m = r.final_metrics
    assert m["in_G"] and m["links_lost"] == 0 and m["new_links_dropped"] == 0
    assert r.converged
    assert float(np.nanmin(r.confined_min)) > D1 - ETA
    assert float(np.nanmax(r.confined_max)) < D1 + ETA


@pytest.mark.slow
def test_a_hundred_robots_keep_every_protected_link() -> None:
    # Held-out seed 5000 (benchmarks/beyond_the_paper.py): compactness 0.77, no barrier crossed.
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=100)
    r = rollout(env, make_controller("lattice", env), seed=5000)
    m = r.final_metrics
    assert m["links_lost"] == 0 and m["compactness"] > 0.75
    assert float(np.nanmin(r.confined_min)) > D1 - ETA
    assert float(np.nanmax(r.confined_max)) < D1 + ETA


@pytest.mark.slow
def test_a_chain_of_ten_ends_in_g() -> None:
    env = swarm_env.parallel_env(scenario="chain", n_agents=10)
    r = rollout(env, make_controller("lattice", env), seed=5000)
    assert r.final_metrics["in_G"] and r.final_metrics["links_lost"] == 0 and r.converged


def test_far_side_max_by_hand() -> None:
    # Two unit spokes 2 asin(0.54) = 65.367 degrees apart end 1.08 m apart: the band's edge.
    far = lattice.far_side_max(D1, ETA)
    assert np.degrees(far) == pytest.approx(65.3673, abs=1e-4)
    assert 2 * D1 * np.sin(far / 2) == pytest.approx(D1 + ETA)


def test_nearer_side_keeps_the_nearer_triplet_unless_both_are_close() -> None:
    far, near = lattice.far_side_max(D1, ETA), np.radians(84.0)
    theta = np.radians(
        [[70.6, -108.4, 0.0], [62.0, -63.0, 0.0], [100.0, 0.0, 0.0], [112.9, -126.8, 0.0]]
    )
    active = np.array([[True, True, False], [True, True, False], [True, False, False]] * 1
                      + [[True, True, False]])
    kept = lattice.nearer_side(np.abs(theta), active, far, near)
    assert kept.tolist() == [
        [True, False, False],  # a sector of 179 degrees: close the 70.6 degree side only
        [True, True, False],  # both within 65.4 degrees: both triangles can be in the band
        [True, False, False],  # a single triplet stays, however wide
        [True, True, False],  # neither side closing: both act, their pulls nearly cancel
    ]


def test_an_end_in_a_wide_sector_closes_the_nearer_triangle() -> None:
    """Tuning seed 1007, N = 10: pulled both ways, robot 9 rests on one link in a sector of about
    pi and the run ends outside G; pulled to the nearer side only, it closes the triangle."""
    outcomes = {}
    for one_side in (False, True):
        env = swarm_env.parallel_env(scenario="random_cluster", n_agents=10, barrier_guard=True)
        r = rollout(env, make_controller("lattice", env, one_side=one_side), seed=1007)
        assert r.converged and r.final_metrics["links_lost"] == 0
        outcomes[one_side] = r.final_metrics
    assert outcomes[False]["in_G"] == 0.0 and outcomes[True]["in_G"] == 1.0
    assert outcomes[True]["compactness"] > outcomes[False]["compactness"]
