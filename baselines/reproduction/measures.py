"""What the claims measure on a run or a formation, with the env's own rules.

The measures are the env's (:mod:`swarm_env.metrics`): G(d1, d2) membership is its ``in_G``
(every robot a vertex of a triangle whose three sides lie in psi's band (d1 - eta, d1 + eta)),
"no link lost" (Theorem 3.2) is its protected ``links_lost`` (links held since reset or that
reached CONFINED), and the NEW links that appear and break again are reported beside it as
``new_links_dropped``. "Every final link inside the band" (F(d1, eta)) is stricter than G and
stays a separate check (:func:`all_in_band`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from baselines.reproduction.tolerances import D1, D2, ETA, STAR_ANGLE_TOL_DEG, STAR_DEG
from baselines.rollout import Rollout
from swarm_env import graph, links
from swarm_env.geometry import neighbor_table
from swarm_env.metrics import band_of, in_band

NO_RELAYS = np.zeros((0, 2))
NO_RANGES = np.zeros(0)
"""The claims' geometric helpers look at the robots alone."""

PHASE_NAMES: dict[int, str] = {
    links.NONE: "none",
    links.DISPERSING: "DISPERSING",
    links.CONFINED: "CONFINED",
    links.NEW: "NEW",
}


def robot_links(positions: np.ndarray, d2: float = D2) -> tuple[np.ndarray, np.ndarray]:
    """Robot-robot links ``(E, 2)`` of the d2-graph (i < j, sorted) and their lengths ``(E,)`` (m).

    The links are :func:`swarm_env.graph.node_edges`'s, the env's own rule (``beta_ij <= d2**2``).
    """
    p = np.asarray(positions, dtype=np.float64)
    edges = graph.node_edges(p, NO_RELAYS, NO_RANGES, d2)
    return edges, np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=-1)


def adjacency(positions: np.ndarray, d2: float = D2) -> np.ndarray:
    """(N, N) bool robot-robot links of :func:`robot_links`, symmetric, no self-links."""
    n = len(positions)
    edges, _ = robot_links(positions, d2)
    a = np.zeros((n, n), dtype=bool)
    a[edges[:, 0], edges[:, 1]] = a[edges[:, 1], edges[:, 0]] = True
    return a


def lengths_in_band(lengths: Iterable[float]) -> np.ndarray:
    """(E,) bool: each link length inside psi's band (d1 - eta, d1 + eta).

    The env's own test, :func:`swarm_env.metrics.in_band`, on the squared lengths.
    """
    x = np.asarray(list(lengths), dtype=np.float64)
    return in_band(x * x, np.ones(x.shape, dtype=bool), D1, ETA)


def all_in_band(lengths: Iterable[float]) -> bool:
    """Every link length inside psi's band: F(d1, eta), stricter than G(d1, d2)."""
    return bool(lengths_in_band(lengths).all())


def in_band_triangle(positions: np.ndarray) -> np.ndarray:
    """(N,) bool: robot is a vertex of an in-band triangle (all three sides in the band).

    The env's own test (:func:`swarm_env.metrics.band_of` on a table wide enough to hold every
    neighbour); every robot True is the env's ``in_G`` metric, G(d1, d2) of Section 4.1.
    """
    p = np.asarray(positions, dtype=np.float64)
    n = len(p)
    table = neighbor_table(p[None], NO_RELAYS[None], NO_RANGES, D2, max(n - 1, 1))
    return band_of(table, D1, ETA).triangles_per_robot[0] > 0


def angular_gaps_deg(positions: np.ndarray, j: int, d2: float = D2) -> np.ndarray:
    """Sorted angles (deg) between consecutive robot neighbours around robot ``j``."""
    p = np.asarray(positions, dtype=np.float64)
    rel = p[adjacency(p, d2)[j]] - p[j]
    heading = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
    return np.sort(np.degrees(np.diff(np.append(heading, heading[0] + 2 * math.pi))))


def has_k4(positions: np.ndarray, d2: float = D2) -> bool:
    """Whether four robots are mutually linked (no planar placement holds them all at d1)."""
    a = adjacency(positions, d2)
    quads = np.array(list(itertools.combinations(range(len(a)), 4)), dtype=np.int64)
    if len(quads) == 0:
        return False
    pairs = list(itertools.combinations(range(4), 2))
    return bool(np.all([a[quads[:, s], quads[:, t]] for s, t in pairs], axis=0).any())


def centroid_drift(result: Rollout) -> float:
    """Distance (m) between the swarm's centroid at the start and at the end of a run."""
    centroid = result.positions.mean(axis=1)
    return float(np.linalg.norm(centroid[-1] - centroid[0]))


def extreme(values: np.ndarray, reduce: Callable[[np.ndarray], Any]) -> float:
    """``reduce`` over the finite entries; nan when no step had a CONFINED link."""
    finite = values[np.isfinite(values)]
    return float(reduce(finite)) if finite.size else float("nan")


def run_facts(result: Rollout) -> dict[str, Any]:
    """The facts every claim reads off a run: convergence, links, G(d1, d2), barrier extremes.

    ``links_lost`` is the env's protected count (links held since reset or CONFINED: Theorem
    3.2's claim); ``new_links_dropped`` the NEW links that appeared and broke again.
    """
    m = result.final_metrics
    return {
        "converged": bool(result.converged),
        "steps": int(result.n_steps),
        "links_lost": int(m["links_lost"]),
        "new_links_dropped": int(m["new_links_dropped"]),
        "in_G": bool(m["in_G"]),
        "compactness": float(m["compactness"]),
        # Extremes of the CONFINED links over the whole run: psi's barrier is (d1-eta, d1+eta).
        "confined_min": extreme(result.confined_min, np.min),
        "confined_max": extreme(result.confined_max, np.max),
    }


def star_facts(result: Rollout, centre: int) -> dict[str, Any]:
    """:func:`run_facts` of a star run, with the angles around ``centre`` and the triangles."""
    return {
        **run_facts(result),
        "centre_gaps_deg": angular_gaps_deg(result.final_positions, centre).tolist(),
        # Any triangle of the d2-graph, whatever its sides (the env's complete_triplets).
        "complete_triplets": int(result.final_metrics["complete_triplets"]),
    }


def at_star(facts: dict[str, Any]) -> bool:
    """The three angles around the centre of :func:`star_facts` at 120 deg, within tolerance."""
    gaps = np.asarray(facts["centre_gaps_deg"])
    return len(gaps) == 3 and bool(np.all(np.abs(gaps - STAR_DEG) <= STAR_ANGLE_TOL_DEG))


def barrier_margin_mm(
    confined_min: float, confined_max: float, d1: float = D1, eta: float = ETA
) -> float:
    """Smallest distance (mm) of the CONFINED links to psi's barriers d1 -+ eta (< 0: crossed)."""
    return 1000.0 * min(confined_min - (d1 - eta), (d1 + eta) - confined_max)


def barrier_kept(facts: dict[str, Any]) -> bool:
    """No CONFINED link of a run (:func:`run_facts`) left psi's band at any step."""
    return facts["confined_min"] > D1 - ETA and facts["confined_max"] < D1 + ETA


def links_text(facts: dict[str, Any]) -> str:
    """``0 protected links lost, 1 new link dropped``."""
    lost, dropped = facts["links_lost"], facts["new_links_dropped"]
    return (
        f"{lost} protected link{'' if lost == 1 else 's'} lost, "
        f"{dropped} new link{'' if dropped == 1 else 's'} dropped"
    )


def span(values: Iterable[float]) -> str:
    """``0.745`` when all values round alike, else ``0.745-0.812``."""
    lo, hi = f"{min(values):.3f}", f"{max(values):.3f}"
    return lo if lo == hi else f"{lo}-{hi}"


def check_seeds(seeds: Iterable[int], name: str) -> tuple[int, ...]:
    """``seeds`` as a tuple of ints; at least one, else ValueError naming the argument."""
    out = tuple(int(s) for s in seeds)
    if not out:
        raise ValueError(f"{name} must hold at least one seed, got {seeds!r}")
    return out


def format_seeds(seeds: Sequence[int]) -> str:
    """``seed 3``, ``seeds 0-4`` for a contiguous run, else ``seeds 1, 5``."""
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    if list(seeds) == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return "seeds " + ", ".join(map(str, seeds))


def case_number(scenario: str) -> str:
    """``paper_case_2`` -> ``2``: the paper's case number of a scenario."""
    return scenario.rsplit("_", 1)[-1]


def agents(pair: Sequence[int]) -> str:
    """``A2-A3``: the paper's 1-based agent names of a robot pair."""
    return "–".join(f"A{k + 1}" for k in pair)


def _held(result: Rollout) -> np.ndarray:
    """(T, N, N) bool: link i-j in either end's table at each recorded step."""
    if result.link_phases is None:
        raise ValueError("the run did not record its links: pass record_links=True to rollout")
    present = result.link_phases != links.NONE
    return present | present.transpose(0, 2, 1)


def link_history(result: Rollout, i: int, j: int) -> dict[str, Any]:
    """What became of the robot link i-j during a run (a run with ``record_links``).

    Returns the lengths (m) and phases at the start and the end, whether the link was held at
    reset (then the env protects it), the first step at which it was CONFINED (``None``: never),
    the steps at which it left both tables (beyond d2), and ``fate``: ``dropped`` when it ever
    left, else ``confined`` when it reached CONFINED, else ``kept``.
    """
    held = _held(result)[:, i, j]
    mine, theirs = result.link_phases[:, i, j], result.link_phases[:, j, i]
    phase = np.where(mine != links.NONE, mine, theirs)
    length = np.linalg.norm(result.positions[:, i] - result.positions[:, j], axis=-1)
    confined = np.flatnonzero(phase == links.CONFINED)
    left = np.flatnonzero(held[:-1] & ~held[1:]) + 1
    fate = "dropped" if left.size else ("confined" if confined.size else "kept")
    return {
        "pair": [i, j],
        "start_length": float(length[0]),
        "start_phase": PHASE_NAMES[int(phase[0])],
        "held_at_reset": bool(held[0]),
        "confined_step": int(result.steps[confined[0]]) if confined.size else None,
        "confined_length": float(length[confined[0]]) if confined.size else None,
        "dropped_steps": result.steps[left].tolist(),
        "min_length": float(length.min()),
        "max_length": float(length.max()),
        "final_length": float(length[-1]),
        "final_phase": PHASE_NAMES[int(phase[-1])],
        "fate": fate,
    }


def dropped_links(result: Rollout) -> list[dict[str, Any]]:
    """Every robot link that left both tables during a run (a run with ``record_links``).

    Returns one entry per departure: the pair (0-based), the step it was gone, its length then
    (m) and its phase the step before (as the end that held it had it).
    """
    held = _held(result)
    t, i, j = np.nonzero(held[:-1] & ~held[1:])
    keep = i < j
    out = []
    for k, a, b in zip(t[keep], i[keep], j[keep], strict=True):
        before = max(int(result.link_phases[k, a, b]), int(result.link_phases[k, b, a]))
        gap = result.positions[k + 1, a] - result.positions[k + 1, b]
        out.append(
            {
                "pair": [int(a), int(b)],
                "step": int(result.steps[k + 1]),
                "length": float(np.linalg.norm(gap)),
                "phase": PHASE_NAMES[before],
            }
        )
    return out
