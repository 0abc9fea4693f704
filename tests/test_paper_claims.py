"""The paper's claims (Sections 3-6) as tests of the scripted controllers in the env loop.

Each test fails if its outcome is lost. Tolerances come from the convergence criterion, not from
the measured values: a run stops once every commanded speed has stayed below
``convergence_speed`` (1e-3 m/s) for a window, and the gains turn that speed bound into a bound
on the residual error (see each constant). Where a claim does not reproduce, the test asserts
what we measured and says why in a comment.

Measured with the defaults (d1 = 1, d2 = 1.1, eta = 0.08 m, dt = 0.05 s, max_speed = 0.2 m/s;
alpha = 1, gamma 0.3 m^2/s, psi 0.01 m^2/s, lambda = 0.05, K = K* = 1, w = pi/6):

* Thm 3.2, Case 1: no link lost, all links at d1 (1e-4 m). random_cluster N = 7, seeds 0-9:
  no link lost, no confined link leaves its barrier; 8/10 end in F(d1, eta). Seed 8 keeps a new
  link at 1.097 m (psi^h is flat beyond d1 + eta, so nothing pulls it in); seed 9 starts with four
  mutually linked robots (K4), which no planar configuration holds all at d1: dispersion parks a
  square with sides 0.75 m, and the discrete loop chatters there.
* Thm 4.3 / Case 3: equilateral, sides 1.0000 m, angles 60.00 deg.
* Thm 4.2 / Case 4, constant gain: the star, centre angles 119.5-120.5 deg.
* Thm 4.4 / Case 4, variable gain: a rhombus (2 triangles), every robot in a Complete Triplet.
* Thm 4.1 / 5.1: chains of four from I'' (seeds 0-4) end as rhombi: sides 0.991 m, short
  diagonal 1.010 m (the residual 120-degree triplets press on the barriers).
* Table 1: initial neighbour counts match exactly. Case 1: after compaction every robot has >= 2
  robot neighbours and is within 2 hops of the base, but the operator's only link (to agent 1)
  is lost: unreachable. Case 2: dispersion already links the operator (to agent 2, 3 hops);
  after compaction it is still 3 hops away, not 2, and no base–operator link can appear (both are
  static, 6.68 m apart, ranges 5 and 1.75 m).
* Case 5: sequential ends equilateral at d1; our Bishop law reaches pi/3 (+-0.03 deg) in a
  triangle of side 0.124 m = 0.11 d2 (the paper reports ~15 d2: not reproduced, see the test).
* Robustness: star seeds 0-4 (constant: star; variable: escapes), chain seeds 0-4 (G), and the
  outcome is invariant under rotating and translating the start (to 1e-8 m).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import swarm_env
from baselines import Rollout, make_controller, rollout
from swarm_env import graph

CONFIG = swarm_env.EnvConfig()
D1, D2, ETA = CONFIG.d1, CONFIG.d2, CONFIG.eta
TRIANGLE_SIDE_TOL = 1e-3
"""(m) At rest (speed < 1e-3 m/s) a triangle held by psi alone has every side within ~3e-4 m of
d1: psi's slope near d1 gives a robot speed of about 3.1 |side - d1| m/s at psi's default gain."""
TRIANGLE_ANGLE_TOL_DEG = 0.2
"""(deg) Sides within TRIANGLE_SIDE_TOL of d1 keep every angle within ~0.13 deg of 60."""
STAR_ANGLE_TOL_DEG = 1.5
"""(deg) At rest an arm of the star moves at lambda K d1 |da - dc| < 1e-3 m/s, so neighbouring
angle deviations differ by < 0.02 rad = 1.15 deg, and (summing to zero) each is < 0.8 deg."""
BISHOP_ANGLE_TOL_DEG = 0.5
"""(deg) At rest k_B |alpha - pi/3| 2 cos(alpha/2) < 1e-3 m/s: |alpha - pi/3| < 0.33 deg."""
INVARIANCE_TOL = 1e-5
"""(m) Rotating/translating the start must move the end the same way; observations are float32
(relative positions rounded to ~1e-7 m per step), so the runs differ by rounding only."""
ROTATION_DEG = 37.0
TRANSLATION = (5.0, -3.0)
CLUSTER_SEEDS = range(10)
CLUSTER_AGENTS = 7
CLUSTER_BUDGET = 800
"""Steps for a dispersion run from random_cluster; converging seeds stop by step 400."""
CLUSTER_IN_F_MEASURED = 8
"""Seeds of CLUSTER_SEEDS ending in F(d1, eta), measured (the others explained in the test)."""
ROBUST_SEEDS = range(1, 5)
EXTENDED_BUDGET = 2000


def run(scenario: str | None, name: str, *, seed: int = 0, **kwargs: object) -> tuple:
    """The env (with ``kwargs`` as config) and the rollout of controller ``name`` in it."""
    budget = kwargs.pop("max_steps", None)
    env = (
        swarm_env.parallel_env(scenario=scenario, **kwargs)
        if scenario
        else swarm_env.parallel_env(**kwargs)
    )
    return env, rollout(env, make_controller(name, env), seed=seed, max_steps=budget)


def robot_links(positions: np.ndarray) -> dict[tuple[int, int], float]:
    """Robot–robot links (i < j) and their lengths (m)."""
    n = len(positions)
    return {
        (a, b): math.dist(positions[a], positions[b])
        for a, b in itertools.combinations(range(n), 2)
        if math.dist(positions[a], positions[b]) <= D2
    }


def in_complete_triplet(positions: np.ndarray) -> np.ndarray:
    """(N,) bool: robot is a vertex of a Complete Triplet (a triangle of links)."""
    linked = robot_links(positions)
    out = np.zeros(len(positions), bool)
    for tri in itertools.combinations(range(len(positions)), 3):
        if all(pair in linked for pair in itertools.combinations(tri, 2)):
            out[list(tri)] = True
    return out


def angular_gaps_deg(positions: np.ndarray, j: int) -> np.ndarray:
    """Sorted angles (deg) between consecutive robot neighbours around robot j."""
    rel = [positions[k] - positions[j] for k in range(len(positions)) if k != j]
    heading = sorted(math.atan2(v[1], v[0]) for v in rel if math.hypot(*v) <= D2)
    return np.sort(np.degrees(np.diff(heading + [heading[0] + 2 * math.pi])))


def assert_in_g(positions: np.ndarray) -> None:
    """G(d1, d2): every robot in a Complete Triplet, every link inside psi's band."""
    assert in_complete_triplet(positions).all(), robot_links(positions)
    lengths = np.array(list(robot_links(positions).values()))
    assert ((lengths > D1 - ETA) & (lengths < D1 + ETA)).all(), lengths


def assert_barrier_kept(r: Rollout) -> None:
    assert np.nanmin(r.confined_min) > D1 - ETA and np.nanmax(r.confined_max) < D1 + ETA


def table_1_row(env: swarm_env.CompactFormationEnv, positions: np.ndarray) -> dict:
    """Neighbours (robots; robots + relays) and hops from the base, as Table 1 and Fig. 9 count."""
    relays = env.swarm_state.relay_positions[0]
    edges = graph.node_edges(positions, relays, env.relay_ranges, D2)
    n = env.n_agents + len(relays)
    total = np.bincount(edges.ravel(), minlength=n)
    robot_edges = edges[(edges < env.n_agents).all(axis=1)]
    robots = np.bincount(robot_edges.ravel(), minlength=env.n_agents)
    base = env.n_agents + env.relay_names.index("base")
    return {
        "robot_neighbours": robots.tolist(),
        "neighbours": total.tolist(),
        "hops": graph.hops_from(base, n, edges).tolist(),
    }


# ---------------------------------------------------------------------------------------------
# Theorem 3.2: dispersion from I(d1).


def test_thm_3_2_case_1_keeps_every_link_and_ends_in_f() -> None:
    env, r = run("paper_case_1", "dispersion")
    assert r.converged and r.final_metrics["links_lost"] == 0
    assert_barrier_kept(r)
    lengths = np.array(list(robot_links(r.final_positions).values()))
    assert len(lengths) == 3
    np.testing.assert_allclose(lengths, D1, atol=TRIANGLE_SIDE_TOL)


@pytest.mark.paper
def test_thm_3_2_random_clusters() -> None:
    in_f = 0
    for seed in CLUSTER_SEEDS:
        env, r = run(
            "random_cluster",
            "dispersion",
            seed=seed,
            n_agents=CLUSTER_AGENTS,
            max_steps=CLUSTER_BUDGET,
        )
        # "Loses no link" and confinement hold on every seed.
        assert r.final_metrics["links_lost"] == 0, seed
        assert_barrier_kept(r)
        links = robot_links(r.final_positions)
        outside = {p: d for p, d in links.items() if not D1 - ETA < d < D1 + ETA}
        if not outside:
            assert r.converged, seed
            in_f += 1
            continue
        # The two failure modes we measured, and only these: (a) a link that appeared in
        # (d1 + eta, d2] during dispersion, where psi^h is flat, stays there; (b) the start holds
        # four mutually linked robots, which no planar configuration can keep all at d1, so the
        # theorem's conclusion is impossible (its proof assumes each potential's slope vanishes
        # at rest, not just their sum).
        start = robot_links(r.positions[0])
        has_k4 = any(
            all(p in start for p in itertools.combinations(quad, 2))
            for quad in itertools.combinations(range(CLUSTER_AGENTS), 4)
        )
        parked = all(D1 + ETA <= d <= D2 and p not in start for p, d in outside.items())
        assert has_k4 or parked, (seed, outside)
    assert in_f == CLUSTER_IN_F_MEASURED


# ---------------------------------------------------------------------------------------------
# Section 4: compactness (Theorems 4.1-4.4) through the sequential controller.


def test_thm_4_3_case_3_ends_equilateral() -> None:
    env, r = run("paper_case_3", "sequential")
    assert r.converged and r.final_metrics["links_lost"] == 0
    assert_barrier_kept(r)
    p = r.final_positions
    np.testing.assert_allclose(list(robot_links(p).values()), D1, atol=TRIANGLE_SIDE_TOL)
    for j in range(3):
        gaps = angular_gaps_deg(p, j)
        assert abs(gaps[0] - 60.0) < TRIANGLE_ANGLE_TOL_DEG, gaps


def _star_outcome(scenario: str, name: str, seed: int, centre: int) -> tuple:
    env, r = run(scenario, name, seed=seed)
    assert r.converged and r.final_metrics["links_lost"] == 0
    assert_barrier_kept(r)
    return r.final_positions, angular_gaps_deg(r.final_positions, centre)


def test_thm_4_2_case_4_constant_gain_ends_at_the_star() -> None:
    # Case 4's centre is agent 3 (robot 2); after dispersion its three arms are confined at d1.
    p, gaps = _star_outcome("paper_case_4", "sequential", 0, centre=2)
    np.testing.assert_allclose(gaps, 120.0, atol=STAR_ANGLE_TOL_DEG)
    assert not in_complete_triplet(p).any()


def test_thm_4_4_case_4_variable_gain_escapes_to_g() -> None:
    env, r = run("paper_case_4", "sequential-variable")
    assert r.converged and r.final_metrics["links_lost"] == 0
    assert_barrier_kept(r)
    assert_in_g(r.final_positions)
    assert r.final_metrics["complete_triplets"] == 2


def test_thm_4_1_5_1_chain_of_four_ends_in_g() -> None:
    env, r = run("chain", "sequential", n_agents=4)
    assert r.converged and r.final_metrics["links_lost"] == 0
    assert_barrier_kept(r)
    assert_in_g(r.final_positions)


# ---------------------------------------------------------------------------------------------
# Table 1 and Fig. 9: Cases 1 and 2 with the base station and the operator.

TABLE_1_LINKS = {
    # Robot-robot links: start, after dispersion (the dispersion-only run's end, Fig. 9(c)-(d)),
    # after compaction (the sequential run's end, Fig. 9(e)-(f)). Measured; the paper gives no
    # counts past the start, but its figures show the same growth to two triangles.
    "paper_case_1": (3, 3, 5),
    "paper_case_2": (3, 4, 5),
}
TABLE_1_START = {
    # Paper: neighbours including BS and HO, (1+1) (2) (2+1) (1), BS, HO.
    "paper_case_1": {"neighbours": [2, 2, 3, 1, 1, 1], "hops": [3, 2, 1, 2, 0, 4]},
    "paper_case_2": {"neighbours": [2, 2, 3, 1, 2, 0], "hops": [1, 2, 1, 3, 0, -1]},
}


@pytest.mark.paper
@pytest.mark.parametrize("scenario", ["paper_case_1", "paper_case_2"])
def test_table_1_neighbours_and_hops(scenario: str) -> None:
    env, disp = run(scenario, "dispersion")
    start = table_1_row(env, disp.positions[0])
    assert {k: start[k] for k in ("neighbours", "hops")} == TABLE_1_START[scenario]
    after_dispersion = table_1_row(env, disp.final_positions)
    env, seq = run(scenario, "sequential")
    after = table_1_row(env, seq.final_positions)
    # Paper: after compaction every agent has at least two neighbours, and the base reaches
    # every agent within two hops. Reproduced in both cases.
    assert min(after["robot_neighbours"]) >= 2
    assert 0 < max(after["hops"][: env.n_agents]) <= 2
    assert all(h > 0 for h in after["hops"][: env.n_agents])
    assert seq.final_metrics["complete_triplets"] == 2
    links = (disp.metrics["links"][0], disp.final_metrics["links"], seq.final_metrics["links"])
    assert links == TABLE_1_LINKS[scenario]
    operator = env.n_agents + env.relay_names.index("operator")
    if scenario == "paper_case_1":
        # Paper: dispersion brings no connectivity gain (four hops to the operator) -- reproduced;
        # then "the base reaches ... the human operator within two hops" -- NOT reproduced: the
        # operator's only link, to agent 1 (1.70 m at the start, range 1.75 m), is lost during
        # compaction because relay links are not governed by the law; the operator ends isolated.
        assert after_dispersion["hops"] == start["hops"]
        assert disp.final_metrics["links_lost"] == 0
        assert after["hops"][operator] == -1
    else:
        # Paper: the operator stays isolated after dispersion, and compaction links it to the
        # swarm and the base within two hops. Measured: dispersion already links it (to agent 2),
        # 3 hops from the base, and compaction keeps it at 3 hops, not 2. A base-operator link
        # cannot appear: both relays are static, 6.68 m apart, with ranges 5 and 1.75 m.
        assert after_dispersion["hops"][operator] == 3
        assert after["hops"][operator] == 3
        assert after["neighbours"][operator] == 1


# ---------------------------------------------------------------------------------------------
# Section 6.3 / Fig. 12: Case 5, sequential vs Bishop (2011a).


def test_case_5_sequential_ends_equilateral_at_d1() -> None:
    env, r = run("paper_case_5", "sequential")
    assert r.converged and r.final_metrics["links_lost"] == 0
    np.testing.assert_allclose(
        list(robot_links(r.final_positions).values()), D1, atol=TRIANGLE_SIDE_TOL
    )


def test_case_5_bishop_reaches_sixty_degrees_without_keeping_d1() -> None:
    env, r = run("paper_case_5", "bishop")
    assert r.converged
    p = r.final_positions
    for j in range(3):
        assert abs(angular_gaps_deg(p, j)[0] - 60.0) < BISHOP_ANGLE_TOL_DEG
    sides = np.array([math.dist(p[a], p[b]) for a, b in itertools.combinations(range(3), 2)])
    # Bearing-only control does not keep the d1 spacing: reproduced. The paper's triangle grew to
    # ~15 d2; ours contracts (measured side 0.124 m = 0.11 d2 from a start of 0.10-0.27 m), and in
    # this env a law on observations could never exceed d2 anyway: a robot beyond d2 leaves its
    # neighbours' view and they stop. The final scale is a by-product of each law's transient.
    assert (sides < D1 - ETA).all()
    assert (sides < D2).all()


# ---------------------------------------------------------------------------------------------
# Robustness, beyond the paper.


@pytest.mark.paper
@pytest.mark.parametrize("seed", ROBUST_SEEDS)
def test_star_seeds(seed: int) -> None:
    _, gaps = _star_outcome("star", "sequential", seed, centre=0)
    np.testing.assert_allclose(gaps, 120.0, atol=STAR_ANGLE_TOL_DEG)
    env, r = run("star", "sequential-variable", seed=seed)
    assert r.converged and r.final_metrics["links_lost"] == 0
    assert_in_g(r.final_positions)


@pytest.mark.paper
@pytest.mark.parametrize("seed", ROBUST_SEEDS)
def test_chain_seeds(seed: int) -> None:
    env, r = run("chain", "sequential", seed=seed, n_agents=4)
    assert r.converged and r.final_metrics["links_lost"] == 0
    assert_barrier_kept(r)
    assert_in_g(r.final_positions)


@pytest.mark.paper
@pytest.mark.parametrize(
    ("scenario", "name"), [("paper_case_3", "sequential"), ("paper_case_4", "sequential-variable")]
)
def test_outcome_is_invariant_under_rotation_and_translation(scenario: str, name: str) -> None:
    _, base = run(scenario, name)
    phi = math.radians(ROTATION_DEG)
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    moved = base.positions[0] @ rot.T + np.array(TRANSLATION)
    _, r = run(None, name, positions=tuple(map(tuple, moved)))
    assert r.n_steps == base.n_steps
    expected = base.final_positions @ rot.T + np.array(TRANSLATION)
    np.testing.assert_allclose(r.final_positions, expected, atol=INVARIANCE_TOL)


@pytest.mark.paper
def test_extended_does_not_drift_where_the_faithful_law_does() -> None:
    # The faithful law's triplet forces have a non-zero resultant and the centre takes no
    # reaction, so a seven-robot chain's formation translates forever (measured: 2 m in 150 s);
    # the extended law's forces sum to zero and it converges in place.
    drift = {}
    for name in ("sequential", "extended"):
        env, r = run("chain", name, n_agents=7, max_steps=EXTENDED_BUDGET)
        centroid = r.positions.mean(axis=1)
        drift[name] = float(np.linalg.norm(centroid[-1] - centroid[0]))
        if name == "extended":
            assert r.converged
            assert r.final_metrics["fraction_in_triangle"] == 1.0
    assert drift["sequential"] > 0.5
    assert drift["extended"] < 0.05
