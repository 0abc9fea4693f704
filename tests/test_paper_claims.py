"""The paper's claims (Sections 3-6) as tests of the scripted controllers in the env loop.

The claim logic (runs, measurements, verdicts) lives once, in the section modules of
:mod:`baselines.reproduction`; each test here calls one claim function and asserts on its
``ClaimResult.measured`` values, so it fails if the outcome is lost. Tolerances come from the
convergence criterion, not from the measured values (see
:mod:`baselines.reproduction.tolerances`). Where a claim does not reproduce, the test asserts
what we measured and says why in a comment. ``paper``-marked tests are the longer sweeps.

Measured with the defaults (d1 = 1, d2 = 1.1, eta = 0.08 m, dt = 0.05 s, max_speed = 0.2 m/s;
alpha = 1, gamma 0.3 m^2/s, psi 0.01 m^2/s, lambda = 0.05, K = K* = 1, w = pi/6):

Measures are the env's (:mod:`swarm_env.metrics`): "no link lost" is its protected
``links_lost`` (links held since reset or CONFINED), G(d1, d2) its ``in_G`` (every robot a vertex
of a triangle with all three sides in psi's band), and "every final link in the band" (F(d1, eta))
is checked apart, being stricter.

* Thm 3.2, Case 1: no link lost, all links at d1 (1e-4 m). random_cluster N = 7, seeds 0-9:
  no protected link lost, no confined link leaves its barrier; 8/10 end in F(d1, eta). Seed 8
  keeps a new link at 1.097 m (psi^h is flat beyond d1 + eta, so nothing pulls it in); seed 9
  starts with four mutually linked robots (K4), which no planar configuration holds all at d1:
  dispersion parks a square with sides 0.75 m, and the discrete loop chatters there.
* Thm 4.3 / Case 3: equilateral, sides 1.0000 m, angles 60.00 deg.
* Thm 4.2 / Case 4, constant gain: the star, centre angles 119.5-120.5 deg.
* Thm 4.4 / Case 4, variable gain: a rhombus (2 in-band triangles), in G, compactness 1.
* Thm 4.1 / 5.1: chains of four from I'' (seeds 0-4) end as rhombi: sides 0.991 m, short
  diagonal 1.010 m (the residual 120-degree triplets press on the barriers).
* Table 1: initial neighbour counts match exactly; after compaction both cases are in G with
  compactness 1 and no protected link lost. Case 2's A2-A3 link (1.044 m at the start, NEW, held
  at reset) is CONFINED at step 2 and kept; its NEW A3-A4 link flaps at d2 (gone at steps 13 and
  16), counted once as a new link dropped. Case 1: after compaction every robot has >= 2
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

from typing import Any

import numpy as np
import pytest

from baselines.reproduction import beyond, measures, section_3, section_4, section_6
from baselines.reproduction.runs import Runs
from baselines.reproduction.tolerances import (
    BISHOP_ANGLE_TOL_DEG,
    CASE_5_SCALE_CHECK,
    D1,
    D2,
    ETA,
    EXTENDED_DRIFT_MAX_M,
    FAITHFUL_DRIFT_MIN_M,
    INVARIANCE_CASES,
    INVARIANCE_TOL,
    ROBUST_SEEDS,
    STAR_ANGLE_TOL_DEG,
    TABLE_1_PAPER_START,
    TRIANGLE_ANGLE_TOL_DEG,
    TRIANGLE_SIDE_TOL,
)
from baselines.reproduction.verdict import ClaimResult

CLUSTER_IN_F_MEASURED = 8
"""Seeds of tolerances.CLUSTER_SEEDS ending in F(d1, eta), measured (the others explained below)."""
TABLE_1_LINKS = {
    # Robot-robot links: start, after dispersion (the dispersion-only run's end, Fig. 9(c)-(d)),
    # after compaction (the sequential run's end, Fig. 9(e)-(f)). Measured; the paper gives no
    # counts past the start, but its figures show the same growth to two triangles.
    "paper_case_1": (3, 3, 5),
    "paper_case_2": (3, 4, 5),
}


def assert_barrier_kept(m: dict[str, Any]) -> None:
    """No CONFINED link left psi's barrier (d1 - eta, d1 + eta) at any step of the run."""
    assert m["confined_min"] > D1 - ETA and m["confined_max"] < D1 + ETA, m


def assert_in_g_and_f(m: dict[str, Any]) -> None:
    """G(d1, d2) by the env's in_G, and (stricter) every final link inside psi's band."""
    assert m["in_G"], m
    x = np.array(m["link_lengths"])
    assert ((x > D1 - ETA) & (x < D1 + ETA)).all(), x


# ---------------------------------------------------------------------------------------------
# Theorem 3.2: dispersion from I(d1).


def test_thm_3_2_case_1_keeps_every_link_and_ends_in_f() -> None:
    m = section_3.thm_3_2_case_1().measured
    assert m["converged"] and m["links_lost"] == 0
    assert_barrier_kept(m)
    assert len(m["link_lengths"]) == 3
    np.testing.assert_allclose(m["link_lengths"], D1, atol=TRIANGLE_SIDE_TOL)


@pytest.mark.paper
def test_thm_3_2_random_clusters() -> None:
    result = section_3.thm_3_2_random_clusters()
    for s in result.measured["per_seed"]:
        # "Loses no link" and confinement hold on every seed.
        assert s["links_lost"] == 0, s["seed"]
        assert_barrier_kept(s)
        if s["in_f"]:
            assert s["converged"], s["seed"]
            continue
        # The two failure modes we measured, and only these: (a) a link that appeared in
        # (d1 + eta, d2] during dispersion, where psi^h is flat, stays there; (b) the start holds
        # four mutually linked robots, which no planar configuration can keep all at d1, so the
        # theorem's conclusion is impossible (its proof assumes each potential's slope vanishes
        # at rest, not just their sum).
        assert s["has_k4"] or s["parked"], (s["seed"], s["outside"])
    assert result.measured["in_f"] == CLUSTER_IN_F_MEASURED
    assert result.verdict == "partial"


# ---------------------------------------------------------------------------------------------
# Section 4: compactness (Theorems 4.1-4.4) through the sequential controller.


def test_thm_4_3_case_3_ends_equilateral() -> None:
    m = section_4.thm_4_3_case_3().measured
    assert m["converged"] and m["links_lost"] == 0
    assert_barrier_kept(m)
    np.testing.assert_allclose(m["link_lengths"], D1, atol=TRIANGLE_SIDE_TOL)
    for angle in m["angles_deg"]:
        assert abs(angle - 60.0) < TRIANGLE_ANGLE_TOL_DEG, m["angles_deg"]


def assert_star_run(m: dict[str, Any]) -> None:
    assert m["converged"] and m["links_lost"] == 0
    assert_barrier_kept(m)


def test_thm_4_2_case_4_constant_gain_ends_at_the_star() -> None:
    # Case 4's centre is agent 3 (robot 2); after dispersion its three arms are confined at d1.
    m = section_4.thm_4_2_case_4_constant().measured
    assert_star_run(m)
    np.testing.assert_allclose(m["centre_gaps_deg"], 120.0, atol=STAR_ANGLE_TOL_DEG)
    assert m["complete_triplets"] == 0


def test_thm_4_4_case_4_variable_gain_escapes_to_g() -> None:
    m = section_4.thm_4_4_case_4_variable().measured
    assert m["converged"] and m["links_lost"] == 0
    assert_barrier_kept(m)
    assert_in_g_and_f(m)
    assert all(m["in_band_triangle"])
    assert m["band_triangles"] == m["complete_triplets"] == 2
    assert m["compactness"] == 1.0


def assert_chain_of_four(seed: int) -> None:
    (s,) = section_4.thm_4_1_chain_of_four(seeds=(seed,)).measured["per_seed"]
    assert s["converged"] and s["links_lost"] == 0
    assert_barrier_kept(s)
    assert_in_g_and_f(s)


def test_thm_4_1_5_1_chain_of_four_ends_in_g() -> None:
    assert_chain_of_four(0)


# ---------------------------------------------------------------------------------------------
# Table 1 and Fig. 9: Cases 1 and 2 with the base station and the operator.


@pytest.mark.paper
@pytest.mark.parametrize("scenario", ["paper_case_1", "paper_case_2"])
def test_table_1_neighbours_and_hops(scenario: str) -> None:
    m = section_6.table_1(scenarios=(scenario,)).measured[scenario]
    start, after_dispersion, after = m["start"], m["after_dispersion"], m["after_compaction"]
    assert {k: start[k] for k in ("neighbours", "hops")} == TABLE_1_PAPER_START[scenario]
    n = m["n_agents"]
    # Paper: after compaction every agent has at least two neighbours, and the base reaches
    # every agent within two hops. Reproduced in both cases.
    assert min(after["robot_neighbours"]) >= 2
    assert 0 < max(after["hops"][:n]) <= 2
    assert all(h > 0 for h in after["hops"][:n])
    assert m["complete_triplets"] == m["band_triangles"] == 2
    assert m["in_G"] and m["compactness"] == 1.0
    assert m["dispersion_links_lost"] == m["compaction_links_lost"] == 0
    assert tuple(m["links"]) == TABLE_1_LINKS[scenario]
    operator = m["operator"]
    if scenario == "paper_case_1":
        # Paper: dispersion brings no connectivity gain (four hops to the operator) -- reproduced;
        # then "the base reaches ... the human operator within two hops" -- NOT reproduced: the
        # operator's only link, to agent 1 (1.70 m at the start, range 1.75 m), is lost during
        # compaction because relay links are not governed by the law; the operator ends isolated.
        assert after_dispersion["hops"] == start["hops"]
        assert m["dispersion_links_lost"] == 0
        assert after["hops"][operator] == -1
    else:
        # Paper: the operator stays isolated after dispersion, and compaction links it to the
        # swarm and the base within two hops. Measured: dispersion already links it (to agent 2),
        # 3 hops from the base, and compaction keeps it at 3 hops, not 2. A base-operator link
        # cannot appear: both relays are static, 6.68 m apart, with ranges 5 and 1.75 m.
        assert after_dispersion["hops"][operator] == 3
        assert after["hops"][operator] == 3
        assert after["neighbours"][operator] == 1
        # The A2-A3 link starts at 1.044 m, outside I(d1): NEW, but held at reset, so protected.
        # psi^h pulls it to d1 + switch_tol in two steps, where it is CONFINED and then kept.
        (watched,) = m["watched_links"]
        for run in ("dispersion", "compaction"):
            h = watched[run]
            assert h["start_phase"] == "NEW" and h["held_at_reset"], h
            assert h["fate"] == "confined" and h["dropped_steps"] == [], h
            assert D1 - ETA < h["final_length"] < D1 + ETA, h
        # One NEW link (A3-A4) appears near d2 and flaps out twice: one pair, counted once.
        assert m["new_links_dropped"] == [1, 1]
        for run in ("dispersion", "compaction"):
            assert {tuple(d["pair"]) for d in m["dropped_links"][run]} == {(2, 3)}
            assert {d["phase"] for d in m["dropped_links"][run]} == {"NEW"}


# ---------------------------------------------------------------------------------------------
# Section 6.3 / Fig. 12: Case 5, sequential vs Bishop (2011a).


def test_case_5_sequential_ends_equilateral_at_d1() -> None:
    m = section_6.case_5().measured["sequential"]
    assert m["converged"] and m["links_lost"] == 0
    np.testing.assert_allclose(m["link_lengths"], D1, atol=TRIANGLE_SIDE_TOL)


def test_case_5_bishop_reaches_sixty_degrees_without_keeping_d1() -> None:
    m = section_6.case_5().measured["bishop"]
    assert m["converged"]
    for angle in m["angles_deg"]:
        assert abs(angle - 60.0) < BISHOP_ANGLE_TOL_DEG
    sides = np.array(m["sides"])
    # Bearing-only control does not keep the d1 spacing: reproduced. The paper's triangle grew to
    # ~15 d2; ours contracts (measured side 0.124 m = 0.11 d2 from a start of 0.10-0.27 m), and in
    # this env a law on observations could never exceed d2 anyway: a robot beyond d2 leaves its
    # neighbours' view and they stop. The final scale is a by-product of each law's transient.
    assert (sides < D1 - ETA).all()
    assert (sides < D2).all()


def test_case_5_scale_is_not_reproduced() -> None:
    # The scale (about 15 d2 in the paper) is what distinguishes Case 5: its failure decides.
    result = section_6.case_5()
    assert not result.measured["checks"][CASE_5_SCALE_CHECK]
    assert result.verdict == "not reproduced"
    assert "0.11 d2" in result.summary and "15 d2" in result.summary


@pytest.mark.paper
def test_case_1_neighbour_counts_of_agents_1_and_3() -> None:
    # Sec. 6.1: "up to four neighbours for agents 1 and 3 (including the BS and the HO) in Case 1".
    # Measured after compaction, relays included: agents 1-4 have 3, 3, 4, 2. Agent 3 has four;
    # agent 1 has three: the operator link it starts with (1.70 m, range 1.75 m) is not governed
    # by the law and is gone (Table 1's note).
    m = section_6.table_1(scenarios=("paper_case_1",)).measured
    after = m["paper_case_1"]["after_compaction"]["neighbours"]
    assert after[:4] == [3, 3, 4, 2]
    name = "Case 1: after compaction agents 1 and 3 have 4 neighbours (base and operator included)"
    assert m["checks"][name] is False


# ---------------------------------------------------------------------------------------------
# Robustness, beyond the paper.


@pytest.mark.paper
@pytest.mark.parametrize("seed", ROBUST_SEEDS)
def test_star_seeds(seed: int) -> None:
    (s,) = beyond.star_robustness(seeds=(seed,)).measured["per_seed"]
    assert_star_run(s["constant"])
    np.testing.assert_allclose(s["constant"]["centre_gaps_deg"], 120.0, atol=STAR_ANGLE_TOL_DEG)
    v = s["variable"]
    assert v["converged"] and v["links_lost"] == 0
    assert_in_g_and_f(v)


@pytest.mark.paper
@pytest.mark.parametrize("seed", ROBUST_SEEDS)
def test_chain_seeds(seed: int) -> None:
    assert_chain_of_four(seed)


@pytest.mark.paper
@pytest.mark.parametrize(("scenario", "name"), INVARIANCE_CASES)
def test_outcome_is_invariant_under_rotation_and_translation(scenario: str, name: str) -> None:
    (c,) = beyond.invariance(cases=((scenario, name),)).measured["per_case"]
    assert c["moved_steps"] == c["steps"]
    np.testing.assert_allclose(c["final_positions"], c["expected_positions"], atol=INVARIANCE_TOL)


@pytest.mark.paper
def test_extended_does_not_drift_where_the_faithful_law_does() -> None:
    # The faithful law's triplet forces have a non-zero resultant and the centre takes no
    # reaction, so a seven-robot chain's formation translates forever (measured: 2 m in 150 s);
    # the extended law's forces sum to zero and it converges in place.
    m = beyond.extended_no_drift().measured
    assert m["extended"]["converged"]
    assert m["extended"]["in_G"] and m["extended"]["fraction_in_band_triangle"] == 1.0
    assert m["extended"]["links_lost"] == 0
    assert m["sequential"]["drift"] > FAITHFUL_DRIFT_MIN_M
    assert m["extended"]["drift"] < EXTENDED_DRIFT_MAX_M


@pytest.mark.paper
def test_sampled_barrier_unguarded_long_steps_cross_and_the_guard_keeps_every_barrier() -> None:
    rows = beyond.sampled_barrier().measured["per_speed"]
    default, *long_steps = rows
    assert default["guarded_steps"] == 0 and default["same_run_as_unguarded"]
    assert default["unguarded_margin_mm"] > 0
    # At 2 and 4 times the default speed the faithful law's sampled loop crosses psi's barrier
    # (measured: -9.6 mm at 0.4 m/s, just inside the step rule's 0.424 m/s, which bounds one
    # step, not a run; -32.7 mm at 0.8 m/s); the guard keeps it.
    assert all(r["unguarded_margin_mm"] < 0 for r in long_steps)
    for r in rows:
        assert measures.barrier_margin_mm(r["confined_min"], r["confined_max"]) > 0
        assert r["links_lost"] == 0 and r["in_G"]
    assert all(r["guarded_steps"] > 0 for r in long_steps)


# ---------------------------------------------------------------------------------------------
# The measurement helpers of baselines.reproduction.measures, on hand-computed configurations.

EQUILATERAL = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, np.sqrt(3) / 2]])
UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
"""Side 1 m < d2, diagonal 1.414 m > d2: a 4-cycle without triangles."""
STAR = np.array([[0.0, 0.0], [1.0, 0.0], [-0.5, np.sqrt(3) / 2], [-0.5, -np.sqrt(3) / 2]])


def test_robot_links_and_band_triangles_by_hand() -> None:
    pairs, lengths = measures.robot_links(UNIT_SQUARE)
    assert pairs.tolist() == [[0, 1], [0, 3], [1, 2], [2, 3]]
    np.testing.assert_allclose(lengths, 1.0)
    assert measures.adjacency(UNIT_SQUARE).sum() == 8
    assert not measures.in_band_triangle(UNIT_SQUARE).any()
    assert measures.in_band_triangle(EQUILATERAL).all()
    # A squeezed triangle is a Complete Triplet, but its sides are outside the band: not in G.
    assert not measures.in_band_triangle(EQUILATERAL / 2).any()
    # A triangle plus a pendant robot 1 m beyond vertex 1: only the pendant is outside.
    pendant = np.vstack([EQUILATERAL, [[2.0, 0.0]]])
    assert measures.in_band_triangle(pendant).tolist() == [True, True, True, False]


def test_lengths_in_band_is_open_at_both_ends() -> None:
    inside = measures.lengths_in_band([D1, D1 - ETA, D1 + ETA, D1 - ETA / 2, D1 + 0.99 * ETA])
    assert inside.tolist() == [True, False, False, True, True]


def test_angular_gaps_by_hand() -> None:
    np.testing.assert_allclose(measures.angular_gaps_deg(STAR, 0), [120.0, 120.0, 120.0])
    np.testing.assert_allclose(measures.angular_gaps_deg(EQUILATERAL, 0), [60.0, 300.0])


def test_has_k4_by_hand() -> None:
    assert not measures.has_k4(UNIT_SQUARE)
    assert measures.has_k4(UNIT_SQUARE / 2)  # diagonal 0.707 m < d2: all six pairs linked
    assert not measures.has_k4(EQUILATERAL)  # fewer than four robots


def test_claim_result_rejects_bad_verdicts_and_missing_why() -> None:
    fields = {"claim_id": "x", "claim": "c", "paper_statement": "p", "measured": {}, "summary": ""}
    with pytest.raises(ValueError, match="verdict must be one of"):
        ClaimResult(**fields, verdict="maybe")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="why note is required"):
        ClaimResult(**fields, verdict="partial")
    assert ClaimResult(**fields, verdict="partial", why="because").why == "because"


def test_runs_memo_runs_each_key_once() -> None:
    runs = Runs()
    first = runs.get("paper_case_5", "zero", max_steps=3)
    assert runs.get("paper_case_5", "zero", max_steps=3) is first
    assert runs.get("paper_case_5", "zero", max_steps=4) is not first
    assert first.result.n_steps == 3


def test_claims_reject_empty_seed_lists() -> None:
    with pytest.raises(ValueError, match="seeds must hold at least one seed"):
        section_4.thm_4_1_chain_of_four(seeds=())
    with pytest.raises(ValueError, match="scenarios must be among"):
        section_6.table_1(scenarios=("paper_case_3",))
