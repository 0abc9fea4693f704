"""The paper's claims (Sections 3-6) as functions: run the controllers, measure, judge.

Each claim function runs the scripted controllers through the shared loop
(:func:`baselines.rollout`) with the env's and the controllers' defaults, measures what the claim
is about, and returns a :class:`ClaimResult`. This module is the single source of the claim
logic: ``tests/test_paper_claims.py`` asserts on ``ClaimResult.measured`` and
:mod:`baselines.reproduce` writes the results as the report. Nothing here is tuned per claim.

The verdict follows from named checks on the measured values (``measured["checks"]``): all
hold -> ``reproduced``, some -> ``partial``, none -> ``not reproduced``. Tolerances come from the
convergence criterion, not from the measured values: a run stops once every commanded speed has
stayed below ``convergence_speed`` (1e-3 m/s) for a window, and the gains turn that bound into a
bound on the residual error (see each constant). Every verdict other than ``reproduced`` carries
a ``why`` note built from the measured numbers.

The measures are the env's (:mod:`swarm_env.metrics`): G(d1, d2) membership is its ``in_G``
(every robot a vertex of a triangle whose three sides lie in psi's band (d1 - eta, d1 + eta)),
"no link lost" (Theorem 3.2) is its protected ``links_lost`` (links held since reset or that
reached CONFINED), and the NEW links that appear and break again are reported beside it as
``new_links_dropped``. "Every final link inside the band" (F(d1, eta)) is stricter than G and
stays a separate check.

Claim functions take keyword arguments only: the seeds or budgets they sweep and ``runs`` (a
:class:`Runs` memo shared by the claims of one report, so a rollout used by two claims runs once).
They return data and draw nothing: :mod:`baselines.figures` draws the paper-style figures from
the same memo, and :mod:`baselines.reproduce` writes the report.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

import swarm_env
from baselines.protocol import make_controller
from baselines.rollout import Rollout, rollout
from swarm_env import graph, links
from swarm_env.geometry import neighbor_table
from swarm_env.metrics import band_of, in_band

Verdict = Literal["reproduced", "partial", "not reproduced"]
VERDICTS: tuple[str, ...] = ("reproduced", "partial", "not reproduced")

CONFIG = swarm_env.EnvConfig()
D1, D2, ETA = CONFIG.d1, CONFIG.d2, CONFIG.eta
"""The env defaults every claim runs with (m)."""

TRIANGLE_SIDE_TOL = 1e-3
"""(m) At rest (speed < 1e-3 m/s) a triangle held by psi alone has every side within ~3e-4 m of
d1: psi's slope near d1 gives a robot speed of about 3.1 |side - d1| m/s at the controllers' psi
gain (:data:`baselines.dispersion.DEFAULT_PSI_SCALE`)."""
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
"""Rotation of the start in the invariance claim (deg); any angle off the lattice's symmetries."""
TRANSLATION: tuple[float, float] = (5.0, -3.0)
"""Translation of the start in the invariance claim (m)."""

EQUILATERAL_DEG = 60.0
STAR_DEG = 120.0
PAPER_BISHOP_SCALE = 15.0
"""The paper's Fig. 12(c): Bishop's triangle ends with sides of about 15 d2."""
FAITHFUL_DRIFT_MIN_M = 0.5
"""(m) Drift that counts as "translates": half a d1, far beyond any settling motion."""
EXTENDED_DRIFT_MAX_M = 0.05
"""(m) Drift that counts as "stays in place": the extended forces sum to zero, so only the
direction-preserving saturation of fast robots and float32 rounding can move the centroid."""
TABLE_1_HOP_LIMIT = 2
"""Section 6.1: after compaction the base reaches every agent and the operator within 2 hops."""
TABLE_1_MIN_NEIGHBOURS = 2
TABLE_1_CASE_1_BUSY_AGENTS: tuple[int, ...] = (0, 2)
"""Agents 1 and 3 (0-based): Section 6.1's "up to four neighbours for agents 1 and 3 (including
the BS and the HO) in Case 1"."""
TABLE_1_CASE_1_BUSY_NEIGHBOURS = 4
CASE_5_SCALE_CHECK = "Bishop's triangle grows beyond d2 (paper: about 15 d2)"
"""Section 6.1: after compaction every agent has at least two neighbours."""

CLUSTER_SEEDS: tuple[int, ...] = tuple(range(10))
CLUSTER_AGENTS = 7
CLUSTER_BUDGET = 800
"""Steps for a dispersion run from random_cluster; converging seeds stop by step 400."""
ROBUST_SEEDS: tuple[int, ...] = tuple(range(1, 5))
DRIFT_AGENTS = 7
DRIFT_BUDGET = 2000
"""Steps of the drift claim: 100 s, long enough for the extended law to converge at N = 7."""
INVARIANCE_CASES: tuple[tuple[str, str], ...] = (
    ("paper_case_3", "sequential"),
    ("paper_case_4", "sequential-variable"),
)

TABLE_1_SCENARIOS: tuple[str, ...] = ("paper_case_1", "paper_case_2")
"""The cases of Table 1 and Fig. 9, with the base station and the operator."""
TABLE_1_WATCHED_LINKS: dict[str, tuple[tuple[int, int], ...]] = {
    # Case 2's A2-A3 link (robots 1 and 2) is 1.044 m at the start: outside I(d1) (d1 = 1 m),
    # so the env starts it NEW, under psi^h, which is flat beyond d1 + eta. The report says
    # whether the run kept it, confined it or dropped it.
    "paper_case_2": ((1, 2),),
}
"""Robot pairs (0-based) whose history the Table 1 claim reports, per scenario."""

TABLE_1_PAPER_START: dict[str, dict[str, list[int]]] = {
    # Table 1: neighbours including the base (BS) and the operator (HO) of agents 1-4, BS, HO,
    # e.g. Case 1: (1+1) (2) (2+1) (1), BS, HO. Hops from the base: Case 1's are stated in
    # Section 6.1 (agent 3: 1, agents 2 and 4: 2, agent 1: 3, HO: 4); Case 2's follow from
    # Table 1's positions, the text stating only that the HO is isolated (-1: unreachable).
    "paper_case_1": {"neighbours": [2, 2, 3, 1, 1, 1], "hops": [3, 2, 1, 2, 0, 4]},
    "paper_case_2": {"neighbours": [2, 2, 3, 1, 2, 0], "hops": [1, 2, 1, 3, 0, -1]},
}


@dataclass(frozen=True)
class ClaimResult:
    """One claim as measured.

    Attributes:
        claim_id: stable short id (e.g. ``thm-4.3``).
        claim: what is tested, in a few words.
        paper_statement: the paper's statement, paraphrased, with its section.
        measured: the measured numbers (JSON-friendly), ``checks`` among them.
        summary: the measured numbers in one line, for the report.
        verdict: ``reproduced``, ``partial`` or ``not reproduced``.
        figure: the claim's figure, when one was drawn (:mod:`baselines.reproduce` sets it from
            :mod:`baselines.figures`; a claim function leaves it ``None``).
        why: why the claim did not fully reproduce; required unless ``reproduced``.
    """

    claim_id: str
    claim: str
    paper_statement: str
    measured: dict[str, Any]
    summary: str
    verdict: Verdict
    figure: Path | None = None
    why: str = ""

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")
        if self.verdict != "reproduced" and not self.why.strip():
            raise ValueError(f"claim {self.claim_id!r} is {self.verdict!r}: a why note is required")


# ---------------------------------------------------------------------------------------------
# Runs and measurements.


@dataclass
class Run:
    """One rollout and its env (read afterwards for static fields only: layout, relays, config)."""

    env: swarm_env.CompactFormationEnv
    result: Rollout


@dataclass
class Runs:
    """Memo of rollouts, keyed by scenario, controller, seed, budget and config overrides.

    Runs are deterministic, so sharing one between the claims of a report only saves time. Each
    records its link memory (``Rollout.link_phases``: the claims' swarms are small), so a claim
    can say what happened to one named link.
    """

    cache: dict[tuple[Any, ...], Run] = field(default_factory=dict)

    def get(
        self,
        scenario: str | None,
        controller: str,
        *,
        seed: int = 0,
        max_steps: int | None = None,
        **config: Any,
    ) -> Run:
        """The rollout of ``controller`` on ``scenario`` (``None``: ``positions=`` in config)."""
        key = (scenario, controller, seed, max_steps, tuple(sorted(config.items())))
        if key not in self.cache:
            kwargs = dict(config) if scenario is None else {"scenario": scenario, **config}
            env = swarm_env.parallel_env(**kwargs)
            result = rollout(
                env,
                make_controller(controller, env),
                seed=seed,
                max_steps=max_steps,
                record_links=True,
            )
            self.cache[key] = Run(env, result)
        return self.cache[key]


def _runs(runs: Runs | None) -> Runs:
    return Runs() if runs is None else runs


NO_RELAYS = np.zeros((0, 2))
NO_RANGES = np.zeros(0)
"""The claims' geometric helpers look at the robots alone."""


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


def _run_facts(result: Rollout) -> dict[str, Any]:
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
        "confined_min": _extreme(result.confined_min, np.min),
        "confined_max": _extreme(result.confined_max, np.max),
    }


def barrier_margin_mm(confined_min: float, confined_max: float) -> float:
    """Smallest distance (mm) of the CONFINED links to psi's barriers d1 -+ eta (< 0: crossed)."""
    return 1000.0 * min(confined_min - (D1 - ETA), (D1 + ETA) - confined_max)


def _extreme(values: np.ndarray, reduce: Callable[[np.ndarray], Any]) -> float:
    """``reduce`` over the finite entries; nan when no step had a CONFINED link."""
    finite = values[np.isfinite(values)]
    return float(reduce(finite)) if finite.size else float("nan")


def _barrier_kept(facts: dict[str, Any]) -> bool:
    return facts["confined_min"] > D1 - ETA and facts["confined_max"] < D1 + ETA


def _in_band(lengths: Iterable[float]) -> bool:
    """Every link length inside psi's band: F(d1, eta), stricter than G(d1, d2)."""
    return bool(lengths_in_band(lengths).all())


def _links(facts: dict[str, Any]) -> str:
    """``0 protected links lost, 1 new link dropped``."""
    lost, dropped = facts["links_lost"], facts["new_links_dropped"]
    return (
        f"{lost} protected link{'' if lost == 1 else 's'} lost, "
        f"{dropped} new link{'' if dropped == 1 else 's'} dropped"
    )


def _judge(checks: dict[str, bool]) -> Verdict:
    if all(checks.values()):
        return "reproduced"
    return "partial" if any(checks.values()) else "not reproduced"


def _failed(checks: dict[str, bool]) -> str:
    failed = [name for name, ok in checks.items() if not ok]
    return "Failed checks: " + "; ".join(failed) + "." if failed else ""


def _unexpected(checks: dict[str, bool]) -> str:
    """The why note of a claim that reproduced when the suite was written."""
    return (
        f"{_failed(checks)} This claim reproduced when tests/test_paper_claims.py was written; "
        "a change in the controllers or the env has broken it."
    )


def _span(values: Iterable[float]) -> str:
    """``0.745`` when all values round alike, else ``0.745-0.812``."""
    lo, hi = f"{min(values):.3f}", f"{max(values):.3f}"
    return lo if lo == hi else f"{lo}-{hi}"


def _seeds(seeds: Iterable[int], name: str) -> tuple[int, ...]:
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


# ---------------------------------------------------------------------------------------------
# Theorem 3.2: dispersion from I(d1).


def thm_3_2_case_1(*, runs: Runs | None = None) -> ClaimResult:
    """Thm 3.2 on Case 1: dispersion keeps every link and ends with every link at d1."""
    r = _runs(runs).get("paper_case_1", "dispersion").result
    facts = _run_facts(r)
    _, lengths = robot_links(r.final_positions)
    checks = {
        "converged": facts["converged"],
        "no protected link lost": facts["links_lost"] == 0,
        "confined links stay inside (d1-eta, d1+eta)": _barrier_kept(facts),
        "every final link inside (d1-eta, d1+eta)": _in_band(lengths),
    }
    measured = {
        **facts,
        "link_lengths": lengths.tolist(),
        "max_link_error": float(np.abs(lengths - D1).max()),
        "checks": checks,
    }
    verdict = _judge(checks)
    return ClaimResult(
        claim_id="thm-3.2-case-1",
        claim="Thm 3.2, Case 1: dispersion from I(d1)",
        paper_statement="Sec. 3.2: u1 (eq. 3.2) loses no link and every link ends in "
        "(d1 - eta, d1 + eta), at d1 at rest.",
        measured=measured,
        summary=f"{len(lengths)} links, max |length - d1| = {measured['max_link_error']:.1e} m; "
        f"{_links(facts)}; confined links within "
        f"[{facts['confined_min']:.3f}, {facts['confined_max']:.3f}] m; "
        f"converged: {facts['converged']} ({facts['steps']} steps)",
        verdict=verdict,
        why="" if verdict == "reproduced" else _unexpected(checks),
    )


def thm_3_2_random_clusters(
    *,
    seeds: Iterable[int] = CLUSTER_SEEDS,
    n_agents: int = CLUSTER_AGENTS,
    max_steps: int = CLUSTER_BUDGET,
    runs: Runs | None = None,
) -> ClaimResult:
    """Thm 3.2 from random_cluster starts: no link lost, final links in F(d1, eta)?

    A seed that does not end in F (every final link in the band) is explained by one of the two
    failure modes measured when the suite was written, else counted as unexplained:
    ``parked`` (every link outside the band appeared during the run and sits in (d1 + eta, d2],
    where psi^h is flat and nothing pulls it in) or ``has_k4`` (the start holds four mutually
    linked robots, which no planar configuration keeps all at d1). "No link lost" is held on the
    env's protected count (links held since reset or CONFINED); NEW links that appear and break
    again are reported beside it (``new_links_dropped``).
    """
    seeds = _seeds(seeds, "seeds")
    memo = _runs(runs)
    per_seed = [
        _cluster_seed(
            seed,
            memo.get(
                "random_cluster", "dispersion", seed=seed, n_agents=n_agents, max_steps=max_steps
            ).result,
        )
        for seed in seeds
    ]
    in_f = [s["seed"] for s in per_seed if s["in_f"]]
    k4 = [s["seed"] for s in per_seed if not s["in_f"] and s["has_k4"]]
    parked_seeds = [s["seed"] for s in per_seed if not s["in_f"] and s["parked"]]
    checks = {
        "no protected link lost on any seed": all(s["links_lost"] == 0 for s in per_seed),
        "no confined link leaves its barrier": all(_barrier_kept(s) for s in per_seed),
        "every seed ends in F(d1, eta)": len(in_f) == len(per_seed),
        "seeds in F converge": all(s["converged"] for s in per_seed if s["in_f"]),
    }
    explained = all(s["in_f"] or s["has_k4"] or s["parked"] for s in per_seed)
    verdict = _judge(checks)
    if verdict == "partial" and not explained:
        verdict = "not reproduced"
    lost = sum(s["links_lost"] for s in per_seed)
    dropped = sum(s["new_links_dropped"] for s in per_seed)
    measured = {
        "seeds": list(seeds),
        "n_agents": n_agents,
        "per_seed": per_seed,
        "in_f": len(in_f),
        "explained": explained,
        "checks": checks,
    }
    why = "" if verdict == "reproduced" else _clusters_why(checks, per_seed, explained)
    return ClaimResult(
        claim_id="thm-3.2-random",
        claim=f"Thm 3.2 on random_cluster, N = {n_agents}, {format_seeds(seeds)} "
        "(beyond the paper)",
        paper_statement="Sec. 3.2: from I(d1), dispersion loses no link and ends in F(d1, eta).",
        measured=measured,
        summary=f"protected links lost: {lost} in total; new links dropped: {dropped} in total; "
        "barrier kept on "
        f"{sum(_barrier_kept(s) for s in per_seed)}/{len(per_seed)}; in F: "
        f"{len(in_f)}/{len(per_seed)}; parked new link: seeds {parked_seeds or 'none'}; "
        f"K4 start: seeds {k4 or 'none'}",
        verdict=verdict,
        why=why,
    )


def _cluster_seed(seed: int, r: Rollout) -> dict[str, Any]:
    """One random_cluster run of the Thm 3.2 claim: its facts, whether it ends in F, and why not.

    ``outside`` holds the final links outside the band (``"a-b"`` -> length, m); ``parked`` is
    True when every one of them appeared during the run and sits in (d1 + eta, d2].
    """
    pairs, lengths = robot_links(r.final_positions)
    start = {tuple(p) for p in robot_links(r.positions[0])[0].tolist()}
    outside = ~lengths_in_band(lengths)
    parked = all(
        D1 + ETA <= d <= D2 and tuple(p) not in start
        for p, d in zip(pairs[outside].tolist(), lengths[outside], strict=True)
    )
    return {
        "seed": seed,
        **_run_facts(r),
        "in_f": not outside.any(),
        "outside": {
            f"{a}-{b}": float(d)
            for (a, b), d in zip(pairs[outside].tolist(), lengths[outside], strict=True)
        },
        "has_k4": has_k4(r.positions[0]),
        "parked": bool(outside.any() and parked),
    }


def _clusters_why(
    checks: dict[str, bool], per_seed: Sequence[dict[str, Any]], explained: bool
) -> str:
    """The why note of the Thm 3.2 random-cluster claim: one sentence per seed outside F."""
    notes = [_failed(checks)]
    for s in per_seed:
        if not s["in_f"] and s["parked"]:
            far = ", ".join(f"{d:.3f} m" for d in s["outside"].values())
            notes.append(
                f"Seed {s['seed']}: a link that formed during dispersion stays at {far}, in "
                f"(d1 + eta, d2] = ({D1 + ETA:g}, {D2:g}] m, where psi^h is constant: nothing "
                "pulls a new link in there (the proof confines the links that come within "
                "d1 + eta; one that first appears further out is under no potential's slope)."
            )
    for s in per_seed:
        if not s["in_f"] and s["has_k4"]:
            off = s["outside"].values()
            notes.append(
                f"Seed {s['seed']}: the start holds four mutually linked robots (K4), and "
                f"{len(off)} links end off d1 ({_span(off)} m); no planar "
                "configuration keeps six links at d1, so the theorem's conclusion is impossible "
                "(its proof needs every potential's slope to vanish at rest, not only their sum)."
            )
    if not explained:
        notes.append("Some seeds end outside F for a reason not measured before.")
    return " ".join(n for n in notes if n)


# ---------------------------------------------------------------------------------------------
# Section 4: compactness (Theorems 4.1-4.4) through the sequential controller.


def thm_4_3_case_3(*, runs: Runs | None = None) -> ClaimResult:
    """Thm 4.3 / Case 3: the three-robot chain ends as an equilateral Complete Triplet (Fig. 10)."""
    r = _runs(runs).get("paper_case_3", "sequential").result
    facts = _run_facts(r)
    p = r.final_positions
    _, lengths = robot_links(p)
    angles = [float(angular_gaps_deg(p, j)[0]) for j in range(len(p))]
    checks = {
        "converged": facts["converged"],
        "no protected link lost": facts["links_lost"] == 0,
        "confined links stay inside (d1-eta, d1+eta)": _barrier_kept(facts),
        "three sides at d1": len(lengths) == 3
        and bool(np.all(np.abs(lengths - D1) <= TRIANGLE_SIDE_TOL)),
        "three angles at 60 deg": all(
            abs(a - EQUILATERAL_DEG) < TRIANGLE_ANGLE_TOL_DEG for a in angles
        ),
    }
    measured = {**facts, "link_lengths": lengths.tolist(), "angles_deg": angles, "checks": checks}
    verdict = _judge(checks)
    return ClaimResult(
        claim_id="thm-4.3",
        claim="Thm 4.3, Case 3: three-robot chain",
        paper_statement="Sec. 4 / 6.2, Fig. 10: the chain ends as an equilateral Complete "
        "Triplet, sides d1, angles pi/3.",
        measured=measured,
        summary="sides "
        + ", ".join(f"{x:.4f}" for x in lengths)
        + " m; angles "
        + ", ".join(f"{a:.2f}" for a in angles)
        + f" deg; in G: {facts['in_G']}; {_links(facts)}",
        verdict=verdict,
        why="" if verdict == "reproduced" else _unexpected(checks),
    )


def _star_facts(run: Run, centre: int) -> dict[str, Any]:
    r = run.result
    p = r.final_positions
    return {
        **_run_facts(r),
        "centre_gaps_deg": angular_gaps_deg(p, centre).tolist(),
        # Any triangle of the d2-graph, whatever its sides (the env's complete_triplets).
        "complete_triplets": int(r.final_metrics["complete_triplets"]),
    }


def _at_star(facts: dict[str, Any]) -> bool:
    gaps = np.asarray(facts["centre_gaps_deg"])
    return len(gaps) == 3 and bool(np.all(np.abs(gaps - STAR_DEG) <= STAR_ANGLE_TOL_DEG))


CASE_4_CENTRE = 2
"""Case 4's centre is the paper's agent 3 (robot 2); after dispersion its arms sit at d1."""


def thm_4_2_case_4_constant(*, runs: Runs | None = None) -> ClaimResult:
    """Thm 4.2 / Case 4, constant gain: the star ends at the singular 2 pi/3 equilibrium."""
    facts = _star_facts(_runs(runs).get("paper_case_4", "sequential"), CASE_4_CENTRE)
    checks = {
        "converged": facts["converged"],
        "no protected link lost": facts["links_lost"] == 0,
        "confined links stay inside (d1-eta, d1+eta)": _barrier_kept(facts),
        "three centre angles at 120 deg": _at_star(facts),
        "no Complete Triplet": facts["complete_triplets"] == 0,
    }
    verdict = _judge(checks)
    return ClaimResult(
        claim_id="thm-4.2",
        claim="Thm 4.2, Case 4, constant gain (eq. 4.2)",
        paper_statement="Sec. 4, Fig. 11(b): the four-robot star ends at a singular equilibrium "
        "with the three angles at 2 pi/3.",
        measured={**facts, "checks": checks},
        summary="centre angles "
        + ", ".join(f"{g:.2f}" for g in facts["centre_gaps_deg"])
        + f" deg; Complete Triplets: {facts['complete_triplets']}; {_links(facts)}",
        verdict=verdict,
        why="" if verdict == "reproduced" else _unexpected(checks),
    )


def thm_4_4_case_4_variable(*, runs: Runs | None = None) -> ClaimResult:
    """Thm 4.4 / Case 4, variable gain: escapes the star to G(d1, d2) (Fig. 11 with Thm 4.2)."""
    r = _runs(runs).get("paper_case_4", "sequential-variable").result
    facts = _run_facts(r)
    p = r.final_positions
    in_triangle = in_band_triangle(p)
    _, lengths = robot_links(p)
    checks = {
        "converged": facts["converged"],
        "no protected link lost": facts["links_lost"] == 0,
        "confined links stay inside (d1-eta, d1+eta)": _barrier_kept(facts),
        "in G(d1, d2): every robot in an in-band triangle": facts["in_G"],
        "every final link inside (d1-eta, d1+eta)": _in_band(lengths),
    }
    measured = {
        **facts,
        "in_band_triangle": in_triangle.tolist(),
        "link_lengths": lengths.tolist(),
        "band_triangles": int(r.final_metrics["band_triangles"]),
        "complete_triplets": int(r.final_metrics["complete_triplets"]),
        "triangle_angle_error_deg": float(r.final_metrics["triangle_angle_error_deg"]),
        "checks": checks,
    }
    verdict = _judge(checks)
    return ClaimResult(
        claim_id="thm-4.4",
        claim="Thm 4.4, Case 4, variable gain K(theta) (eqs. 4.4-4.5)",
        paper_statement="Sec. 4, Fig. 11(c): the variable gain avoids the singular star and "
        "reaches a compact formation.",
        measured=measured,
        summary=f"{measured['band_triangles']} in-band triangles, robots in one: "
        f"{int(in_triangle.sum())}/{len(p)} (in G: {facts['in_G']}), compactness "
        f"{facts['compactness']:.2f}; links {lengths.min():.3f}-{lengths.max():.3f} m; "
        f"{_links(facts)}",
        verdict=verdict,
        why="" if verdict == "reproduced" else _unexpected(checks),
    )


def thm_4_1_chain_of_four(*, seeds: Iterable[int] = (0,), runs: Runs | None = None) -> ClaimResult:
    """Thm 4.1 / 5.1: a four-robot chain from I''(d1, d2) ends in G(d1, d2)."""
    seeds = _seeds(seeds, "seeds")
    memo = _runs(runs)
    per_seed = []
    for seed in seeds:
        r = memo.get("chain", "sequential", seed=seed, n_agents=4).result
        _, lengths = robot_links(r.final_positions)
        per_seed.append({"seed": seed, **_run_facts(r), "link_lengths": lengths.tolist()})
    checks = {
        "every run converged": all(s["converged"] for s in per_seed),
        "no protected link lost": all(s["links_lost"] == 0 for s in per_seed),
        "confined links stay inside (d1-eta, d1+eta)": all(_barrier_kept(s) for s in per_seed),
        "every run ends in G(d1, d2)": all(s["in_G"] for s in per_seed),
        "every final link inside (d1-eta, d1+eta)": all(
            _in_band(s["link_lengths"]) for s in per_seed
        ),
    }
    verdict = _judge(checks)
    all_lengths = np.concatenate([s["link_lengths"] for s in per_seed])
    in_g = sum(s["in_G"] for s in per_seed)
    return ClaimResult(
        claim_id="thm-4.1",
        claim=f"Thm 4.1 / 5.1: four-robot chain, {format_seeds(seeds)}",
        paper_statement="Sec. 4-5: from I''(d1, d2) the sequential controller (eq. 5.2) reaches "
        "G(d1, d2): every robot a vertex of a Complete Triplet with sides d1 (here: in the band).",
        measured={"seeds": list(seeds), "per_seed": per_seed, "checks": checks},
        summary=f"in G: {in_g}/{len(per_seed)}; links {all_lengths.min():.3f}-"
        f"{all_lengths.max():.3f} m; protected links lost: "
        f"{sum(s['links_lost'] for s in per_seed)}; new links dropped: "
        f"{sum(s['new_links_dropped'] for s in per_seed)}",
        verdict=verdict,
        why="" if verdict == "reproduced" else _unexpected(checks),
    )


# ---------------------------------------------------------------------------------------------
# Table 1 and Fig. 9: Cases 1 and 2 with the base station and the operator.


def table_1_row(env: swarm_env.CompactFormationEnv, positions: np.ndarray) -> dict[str, Any]:
    """Neighbours (robots; robots + relays) and hops from the base, as Table 1 and Fig. 9 count.

    Nodes are robots then relays; hops are -1 where unreachable.
    """
    relays = env.swarm_state.relay_positions[0]
    edges = graph.node_edges(positions, relays, env.relay_ranges, env.config.d2)
    n = env.n_agents + len(relays)
    robot_edges = edges[(edges < env.n_agents).all(axis=1)]
    base = env.n_agents + env.relay_names.index("base")
    return {
        "robot_neighbours": np.bincount(robot_edges.ravel(), minlength=env.n_agents).tolist(),
        "neighbours": np.bincount(edges.ravel(), minlength=n).tolist(),
        "hops": graph.hops_from(base, n, edges).tolist(),
    }


def case_number(scenario: str) -> str:
    """``paper_case_2`` -> ``2``: the paper's case number of a scenario."""
    return scenario.rsplit("_", 1)[-1]


def _hops(h: int) -> str:
    return "unreachable" if h < 0 else str(h)


PHASE_NAMES: dict[int, str] = {
    links.NONE: "none",
    links.DISPERSING: "DISPERSING",
    links.CONFINED: "CONFINED",
    links.NEW: "NEW",
}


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


def _agents(pair: Sequence[int]) -> str:
    """``A2-A3``: the paper's 1-based agent names of a robot pair."""
    return "–".join(f"A{k + 1}" for k in pair)


def _link_story(stage: str, h: dict[str, Any]) -> str:
    """One clause on a watched link's fate in one run."""
    if h["fate"] == "dropped":
        steps = ", ".join(map(str, h["dropped_steps"]))
        return f"{stage}: dropped (beyond d2) at step {steps}, ends {h['final_length']:.3f} m"
    if h["fate"] == "confined":
        return (
            f"{stage}: CONFINED at step {h['confined_step']} ({h['confined_length']:.3f} m), kept, "
            f"ends {h['final_length']:.3f} m"
        )
    return f"{stage}: kept {h['final_phase']} (never confined), ends {h['final_length']:.3f} m"


def _table_1_case(memo: Runs, scenario: str) -> dict[str, Any]:
    disp_run = memo.get(scenario, "dispersion")
    seq_run = memo.get(scenario, "sequential")
    env = disp_run.env
    disp, seq = disp_run.result, seq_run.result
    n = env.n_agents
    operator = n + env.relay_names.index("operator")
    base = n + env.relay_names.index("base")
    relays = env.swarm_state.relay_positions[0]
    op_pos, op_range = relays[operator - n], float(env.relay_ranges[operator - n])
    start_dist = np.linalg.norm(disp.positions[0] - op_pos, axis=-1)
    final_dist = np.linalg.norm(seq.final_positions - op_pos, axis=-1)
    return {
        "start": table_1_row(env, disp.positions[0]),
        # After dispersion: the dispersion-only run's end (Fig. 9(c)-(d)); after compaction: the
        # sequential run's end (Fig. 9(e)-(f)).
        "after_dispersion": table_1_row(env, disp.final_positions),
        "after_compaction": table_1_row(env, seq.final_positions),
        "links": [
            int(disp.metrics["links"][0]),
            int(disp.final_metrics["links"]),
            int(seq.final_metrics["links"]),
        ],
        "dispersion_links_lost": int(disp.final_metrics["links_lost"]),
        "compaction_links_lost": int(seq.final_metrics["links_lost"]),
        "new_links_dropped": [
            int(disp.final_metrics["new_links_dropped"]),
            int(seq.final_metrics["new_links_dropped"]),
        ],
        "dropped_links": {"dispersion": dropped_links(disp), "compaction": dropped_links(seq)},
        "watched_links": [
            {"dispersion": link_history(disp, i, j), "compaction": link_history(seq, i, j)}
            for i, j in TABLE_1_WATCHED_LINKS.get(scenario, ())
        ],
        "complete_triplets": int(seq.final_metrics["complete_triplets"]),
        "band_triangles": int(seq.final_metrics["band_triangles"]),
        "compactness": float(seq.final_metrics["compactness"]),
        "in_G": bool(seq.final_metrics["in_G"]),
        "n_agents": n,
        "operator": operator,
        "operator_range": op_range,
        "operator_start_distances": start_dist.tolist(),
        "operator_final_distances": final_dist.tolist(),
        "base_operator_distance": float(np.linalg.norm(relays[base - n] - op_pos)),
        "base_range": float(env.relay_ranges[base - n]),
    }


def _table_1_links_text(m: dict[str, Any]) -> str:
    """The links part of a Table 1 case's summary: G, lost and dropped links, watched links."""
    lost = m["dispersion_links_lost"] + m["compaction_links_lost"]
    text = (
        f"; after compaction in G: {m['in_G']} (compactness {m['compactness']:.2f}); protected "
        f"links lost {lost}; new links dropped (dispersion, compaction) "
        + ", ".join(map(str, m["new_links_dropped"]))
    )
    dropped: dict[tuple[int, int], tuple[set[str], set[int]]] = {}
    for run in ("dispersion", "compaction"):
        for d in m["dropped_links"][run]:
            phases, steps = dropped.setdefault(tuple(d["pair"]), (set(), set()))
            phases.add(d["phase"])
            steps.add(d["step"])
    if dropped:
        text += (
            " ("
            + "; ".join(
                f"{'/'.join(sorted(phases))} link {_agents(pair)} left d2 at "
                f"step{'s' if len(steps) > 1 else ''} "
                + ", ".join(map(str, sorted(steps)))
                + (", counted once" if len(steps) > 1 else "")
                for pair, (phases, steps) in dropped.items()
            )
            + ")"
        )
    for w in m["watched_links"]:
        first = w["dispersion"]
        protected = "held at reset, so protected" if first["held_at_reset"] else "not protected"
        text += (
            f"; the {_agents(first['pair'])} link starts at {first['start_length']:.3f} m, "
            f"outside I(d1), {first['start_phase']} ({protected}): "
            + "; ".join(_link_story(run, w[run]) for run in ("dispersion", "compaction"))
        )
    return text


def _table_1_checks(scenario: str, m: dict[str, Any]) -> dict[str, bool]:
    n, op = m["n_agents"], m["operator"]
    start, disp, after = m["start"], m["after_dispersion"], m["after_compaction"]
    paper = TABLE_1_PAPER_START[scenario]
    case = f"Case {case_number(scenario)}"
    as_paper = {k: start[k] for k in paper} == paper
    two_neighbours = min(after["robot_neighbours"]) >= TABLE_1_MIN_NEIGHBOURS
    agents_near = all(0 < h <= TABLE_1_HOP_LIMIT for h in after["hops"][:n])
    operator_near = 0 < after["hops"][op] <= TABLE_1_HOP_LIMIT
    checks = {
        f"{case}: start neighbours and hops as Table 1 / Fig. 9": as_paper,
        f"{case}: after compaction every agent has >= 2 robot neighbours": two_neighbours,
        f"{case}: after compaction the base reaches every agent within 2 hops": agents_near,
        f"{case}: after compaction the base reaches the operator within 2 hops": operator_near,
    }
    if scenario == "paper_case_1":
        checks[f"{case}: dispersion brings no connectivity gain"] = disp["hops"] == start["hops"]
        busy = [after["neighbours"][k] for k in TABLE_1_CASE_1_BUSY_AGENTS]
        checks[
            f"{case}: after compaction agents 1 and 3 have {TABLE_1_CASE_1_BUSY_NEIGHBOURS} "
            "neighbours (base and operator included)"
        ] = all(b == TABLE_1_CASE_1_BUSY_NEIGHBOURS for b in busy)
    else:
        checks[f"{case}: the operator stays isolated after dispersion"] = disp["hops"][op] < 0
        checks[f"{case}: compaction links the operator to the swarm"] = after["neighbours"][op] > 0
        checks[f"{case}: compaction links the operator to the base"] = after["hops"][op] == 1
    return checks


def _table_1_why(scenario: str, m: dict[str, Any], checks: dict[str, bool]) -> str:
    failed = [c for c, ok in checks.items() if not ok]
    if not failed:
        return ""
    op = m["operator"]
    start_links = [
        k for k, d in enumerate(m["operator_start_distances"]) if d <= m["operator_range"]
    ]
    notes = [
        f"Case {case_number(scenario)} failed: "
        + "; ".join(c.split(": ", 1)[1] for c in failed)
        + "."
    ]
    after_hops, disp_hops = m["after_compaction"]["hops"][op], m["after_dispersion"]["hops"][op]
    if after_hops < 0 or after_hops > TABLE_1_HOP_LIMIT or disp_hops >= 0:
        names = (
            ", ".join(
                f"agent {k + 1} at {m['operator_start_distances'][k]:.2f} m" for k in start_links
            )
            or "no robot"
        )
        notes.append(
            f"Relay links are not governed by the control law: the operator (range "
            f"{m['operator_range']:g} m) starts linked to {names}; after dispersion it is "
            f"{_hops(disp_hops)} hops from the base, after compaction {_hops(after_hops)} "
            f"(nearest robot {min(m['operator_final_distances']):.2f} m away)."
        )
    if scenario != "paper_case_1" and after_hops != 1:
        notes.append(
            f"A base-operator link cannot appear: both are static, "
            f"{m['base_operator_distance']:.2f} m apart, with ranges {m['base_range']:g} and "
            f"{m['operator_range']:g} m."
        )
    return " ".join(notes)


def table_1(
    *,
    scenarios: Sequence[str] = TABLE_1_SCENARIOS,
    runs: Runs | None = None,
) -> ClaimResult:
    """Cases 1 and 2 (Table 1, Fig. 9): links, neighbours and hops at the three stages.

    ``measured[scenario]`` holds the stages' neighbour counts and hops (robots then base, operator),
    the robot-robot links (start, after dispersion, after compaction) and the operator distances.
    """
    scenarios = tuple(scenarios)
    for s in scenarios:
        if s not in TABLE_1_PAPER_START:
            raise ValueError(f"scenarios must be among {tuple(TABLE_1_PAPER_START)}, got {s!r}")
    memo = _runs(runs)
    measured: dict[str, Any] = {s: _table_1_case(memo, s) for s in scenarios}
    per_case = {s: _table_1_checks(s, measured[s]) for s in scenarios}
    checks = {name: ok for case in per_case.values() for name, ok in case.items()}
    measured["checks"] = checks
    verdict = _judge(checks)
    parts = []
    for s in scenarios:
        m = measured[s]
        op, n = m["operator"], m["n_agents"]
        stages = (m["start"], m["after_dispersion"], m["after_compaction"])
        parts.append(
            f"Case {case_number(s)}: links "
            + "→".join(map(str, m["links"]))
            + "; max hops base→agents "
            + "→".join(
                _hops(max(st["hops"][:n])) if min(st["hops"][:n]) >= 0 else "unreachable"
                for st in stages
            )
            + "; base→operator "
            + "→".join(_hops(st["hops"][op]) for st in stages)
            + f"; min robot neighbours after compaction {min(stages[2]['robot_neighbours'])}"
            + "; neighbours after compaction, relays included (agents 1-4) "
            + ", ".join(map(str, stages[2]["neighbours"][:n]))
            + _table_1_links_text(m)
        )
    return ClaimResult(
        claim_id="table-1",
        claim="Cases 1 and 2 (Table 1, Fig. 9): links, neighbours, hops",
        paper_statement="Sec. 6.1: dispersion alone brings no connectivity gain (Case 1: 4 hops "
        "to the operator; Case 2: operator isolated); after compaction every agent has >= 2 "
        "neighbours and the base reaches all agents and the operator within 2 hops, Case 2's "
        "operator linked to the swarm and the base.",
        measured=measured,
        summary="; ".join(parts),
        verdict=verdict,
        why=" ".join(_table_1_why(s, measured[s], per_case[s]) for s in scenarios).strip(),
    )


# ---------------------------------------------------------------------------------------------
# Section 6.3 / Fig. 12: Case 5, sequential vs Bishop (2011a).


def case_5(*, runs: Runs | None = None) -> ClaimResult:
    """Case 5 (Fig. 12): sequential ends equilateral at d1; Bishop's law does not keep d1."""
    memo = _runs(runs)
    seq = memo.get("paper_case_5", "sequential").result
    bishop = memo.get("paper_case_5", "bishop").result
    seq_facts = _run_facts(seq)
    _, seq_lengths = robot_links(seq.final_positions)
    p = bishop.final_positions
    pairs = np.array(list(itertools.combinations(range(len(p)), 2)))
    sides = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=-1)
    angles = [float(angular_gaps_deg(p, j)[0]) for j in range(len(p))]
    measured = {
        "sequential": {**seq_facts, "link_lengths": seq_lengths.tolist()},
        "bishop": {
            "converged": bool(bishop.converged),
            "steps": int(bishop.n_steps),
            "angles_deg": angles,
            "sides": sides.tolist(),
            "side_over_d2": (sides / D2).tolist(),
            "start_sides": np.linalg.norm(
                bishop.positions[0][pairs[:, 0]] - bishop.positions[0][pairs[:, 1]], axis=-1
            ).tolist(),
        },
    }
    checks = {
        "sequential converges to an equilateral triangle of side d1": seq_facts["converged"]
        and seq_facts["links_lost"] == 0
        and len(seq_lengths) == 3
        and bool(np.all(np.abs(seq_lengths - D1) <= TRIANGLE_SIDE_TOL)),
        "Bishop converges with every angle at pi/3": bool(bishop.converged)
        and all(abs(a - EQUILATERAL_DEG) < BISHOP_ANGLE_TOL_DEG for a in angles),
        "Bishop does not keep the d1 spacing": not _in_band(sides),
        CASE_5_SCALE_CHECK: bool((sides > D2).all()),
    }
    measured["checks"] = checks
    # The claim that distinguishes Case 5 is the scale: without it, nothing of the paper's contrast
    # is reproduced, whatever the shared checks say.
    verdict = _judge(checks) if checks[CASE_5_SCALE_CHECK] else "not reproduced"
    why = ""
    if verdict != "reproduced":
        why = (
            f"{_failed(checks)} The scale is the claim that distinguishes Case 5, so its failure "
            "makes the verdict 'not reproduced', not 'partial'. Our Bishop law "
            "(baselines/bishop.py, derived from Section 6.3's "
            "description; Bishop's paper and its unicycle model are not available to us) is "
            "scale-free: the triangle's final size is whatever its transient leaves, here "
            f"{sides.mean():.3f} m = {sides.mean() / D2:.2f} d2 from a start of "
            f"{min(measured['bishop']['start_sides']):.2f}-"
            f"{max(measured['bishop']['start_sides']):.2f} m. In this env a law acting on "
            "observations cannot reach 15 d2 anyway: a robot beyond d2 leaves its neighbours' "
            "view and they stop. What both share, and what we reproduce, is that nothing fixes "
            "the scale."
        )
    return ClaimResult(
        claim_id="case-5",
        claim="Case 5 (Fig. 12): sequential vs Bishop (2011a)",
        paper_statement="Sec. 6.3: the sequential law ends equilateral with side d1; Bishop's "
        "bearing-only law reaches pi/3 angles but not the spacing, sides about 15 d2.",
        measured=measured,
        summary="sequential sides "
        + ", ".join(f"{x:.4f}" for x in seq_lengths)
        + " m; Bishop angles "
        + ", ".join(f"{a:.2f}" for a in angles)
        + " deg, sides "
        + ", ".join(f"{x:.3f}" for x in sides)
        + f" m = {sides.mean() / D2:.2f} d2 "
        f"(paper: ~{PAPER_BISHOP_SCALE:g} d2)",
        verdict=verdict,
        why=why,
    )


# ---------------------------------------------------------------------------------------------
# Robustness, beyond the paper.


def star_robustness(
    *, seeds: Iterable[int] = ROBUST_SEEDS, runs: Runs | None = None
) -> ClaimResult:
    """Random ``star`` starts: constant gain stays at the star, variable gain escapes to G."""
    seeds = _seeds(seeds, "seeds")
    memo = _runs(runs)
    per_seed = []
    for seed in seeds:
        constant = _star_facts(memo.get("star", "sequential", seed=seed), centre=0)
        r = memo.get("star", "sequential-variable", seed=seed).result
        variable = {**_run_facts(r), "link_lengths": robot_links(r.final_positions)[1].tolist()}
        per_seed.append({"seed": seed, "constant": constant, "variable": variable})
    checks = {
        "constant gain: converged, no protected link lost, barrier kept": all(
            s["constant"]["converged"]
            and s["constant"]["links_lost"] == 0
            and _barrier_kept(s["constant"])
            for s in per_seed
        ),
        "constant gain ends at the 120-degree star": all(_at_star(s["constant"]) for s in per_seed),
        "variable gain: converged, no protected link lost": all(
            s["variable"]["converged"] and s["variable"]["links_lost"] == 0 for s in per_seed
        ),
        "variable gain ends in G(d1, d2)": all(s["variable"]["in_G"] for s in per_seed),
        "variable gain: every final link inside (d1-eta, d1+eta)": all(
            _in_band(s["variable"]["link_lengths"]) for s in per_seed
        ),
    }
    verdict = _judge(checks)
    flat = np.concatenate([s["constant"]["centre_gaps_deg"] for s in per_seed])
    escaped = sum(s["variable"]["in_G"] for s in per_seed)
    both = [s[gain] for s in per_seed for gain in ("constant", "variable")]
    lost, dropped = (sum(f[key] for f in both) for key in ("links_lost", "new_links_dropped"))
    return ClaimResult(
        claim_id="robust-star",
        claim=f"Thm 4.2 / 4.4 on random stars, {format_seeds(seeds)} (beyond the paper)",
        paper_statement="Sec. 4: the constant gain keeps the star at 2 pi/3; the variable gain "
        "escapes it to G(d1, d2).",
        measured={"seeds": list(seeds), "per_seed": per_seed, "checks": checks},
        summary=f"constant: centre angles {flat.min():.2f}-{flat.max():.2f} deg; variable: in G "
        f"{escaped}/{len(per_seed)}; protected links lost: {lost}, new links dropped: {dropped}",
        verdict=verdict,
        why="" if verdict == "reproduced" else _unexpected(checks),
    )


def invariance(
    *, cases: Sequence[tuple[str, str]] = INVARIANCE_CASES, runs: Runs | None = None
) -> ClaimResult:
    """Rotating and translating the start rotates and translates the outcome, step for step."""
    if not cases:
        raise ValueError(f"cases must hold at least one (scenario, controller), got {cases!r}")
    memo = _runs(runs)
    phi = math.radians(ROTATION_DEG)
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    shift = np.array(TRANSLATION)
    per_case = []
    for scenario, name in cases:
        base = memo.get(scenario, name).result
        moved_start = base.positions[0] @ rot.T + shift
        moved = memo.get(None, name, positions=tuple(map(tuple, moved_start.tolist()))).result
        expected = base.final_positions @ rot.T + shift
        per_case.append(
            {
                "scenario": scenario,
                "controller": name,
                "steps": int(base.n_steps),
                "moved_steps": int(moved.n_steps),
                "final_positions": moved.final_positions.tolist(),
                "expected_positions": expected.tolist(),
                "max_deviation": float(np.abs(moved.final_positions - expected).max()),
            }
        )
    checks = {
        "same number of steps": all(c["steps"] == c["moved_steps"] for c in per_case),
        f"final positions agree within {INVARIANCE_TOL:g} m": all(
            c["max_deviation"] <= INVARIANCE_TOL for c in per_case
        ),
    }
    verdict = _judge(checks)
    return ClaimResult(
        claim_id="robust-invariance",
        claim=f"Invariance under rotation ({ROTATION_DEG:g} deg) and translation "
        f"{TRANSLATION} m (beyond the paper)",
        paper_statement="Implicit in Sec. 2-5: the laws use relative positions only, so the "
        "outcome moves with the start.",
        measured={"per_case": per_case, "checks": checks},
        summary="; ".join(
            f"{c['scenario']}/{c['controller']}: steps {c['steps']} vs {c['moved_steps']}, max "
            f"deviation {c['max_deviation']:.1e} m"
            for c in per_case
        ),
        verdict=verdict,
        why="" if verdict == "reproduced" else _unexpected(checks),
    )


SAMPLED_SPEEDS: tuple[float, ...] = (CONFIG.max_speed, 2 * CONFIG.max_speed, 4 * CONFIG.max_speed)
"""max_speed (m/s) of the sampled-barrier claim: the default, then 2 and 4 times it, beyond the
step rule (``EnvConfig.enforce_step_rule``) where one step can jump psi's barrier."""
SAMPLED_SCENARIO = "paper_case_2"
"""The closest paper case: the faithful law's confined 1-2 link comes within 1.4 mm of 0.92 m."""


def sampled_barrier(
    *, speeds: Sequence[float] = SAMPLED_SPEEDS, runs: Runs | None = None
) -> ClaimResult:
    """Beyond the paper: Theorem 3.2 in the sampled loop, Case 2 with and without the env's
    barrier guard (``EnvConfig.barrier_guard``), at the default step and at longer ones."""
    if not speeds:
        raise ValueError(f"speeds must hold at least one max_speed, got {speeds!r}")
    memo = _runs(runs)
    rows = []
    for speed in speeds:
        extra = (
            {} if speed == CONFIG.max_speed else {"max_speed": speed, "enforce_step_rule": False}
        )
        free = memo.get(SAMPLED_SCENARIO, "sequential", **extra).result
        guarded = memo.get(SAMPLED_SCENARIO, "sequential", barrier_guard=True, **extra).result
        facts = _run_facts(guarded)
        rows.append(
            {
                "max_speed": speed,
                **facts,
                "guarded_steps": int((guarded.metrics["guarded_robots"] > 0).sum()),
                "same_run_as_unguarded": bool(
                    free.positions.shape == guarded.positions.shape
                    and np.array_equal(free.positions, guarded.positions)
                ),
                "unguarded_margin_mm": barrier_margin_mm(
                    _extreme(free.confined_min, np.min), _extreme(free.confined_max, np.max)
                ),
                "unguarded_links_lost": int(free.final_metrics["links_lost"]),
                "unguarded_in_G": bool(free.final_metrics["in_G"]),
            }
        )
    default = [r for r in rows if r["max_speed"] == CONFIG.max_speed]
    checks = {
        "guarded: no CONFINED link crosses psi's barrier at any step": all(
            _barrier_kept(r) for r in rows
        ),
        "guarded: no protected link lost": all(r["links_lost"] == 0 for r in rows),
        "guarded: ends in G(d1, d2)": all(r["in_G"] for r in rows),
        "default step: the guard never acts (the run is the unguarded one)": all(
            r["guarded_steps"] == 0 and r["same_run_as_unguarded"] for r in default
        ),
    }
    verdict = _judge(checks)
    return ClaimResult(
        claim_id="sampled-barrier",
        claim="Thm 3.2 in the sampled loop, Case 2, max_speed "
        + ", ".join(f"{v:g}" for v in speeds)
        + " m/s, with and without the barrier guard (beyond the paper)",
        paper_statement="Sec. 3.2: psi's barrier keeps every CONFINED link in (d1 - eta, "
        "d1 + eta) and no link is lost (continuous time); the env's explicit step must keep it.",
        measured={"per_speed": rows, "checks": checks},
        summary="; ".join(
            f"{r['max_speed']:g} m/s: unguarded barrier {r['unguarded_margin_mm']:.1f} mm"
            f" ({r['unguarded_links_lost']} lost, in G {r['unguarded_in_G']}), guarded "
            f"{barrier_margin_mm(r['confined_min'], r['confined_max']):.1f} mm "
            f"({r['guarded_steps']} steps shortened, {r['links_lost']} lost, in G {r['in_G']})"
            for r in rows
        ),
        verdict=verdict,
        why="" if verdict == "reproduced" else _unexpected(checks),
    )


def formation_outcome(
    scenario: str,
    controller: str,
    n_agents: int,
    seed: int,
    max_steps: int | None = None,
    barrier_guard: bool = True,
) -> dict[str, Any]:
    """One run's outcome for the extended-vs-faithful table (a top-level function: picklable).

    The env integrates with its barrier guard (``EnvConfig.barrier_guard``) unless
    ``barrier_guard`` is False, so Theorem 3.2's invariant holds in every sampled step whatever
    the law commands; ``guarded_steps`` says in how many steps the guard shortened a robot's step.

    Returns the final compactness, ``in_G`` (every robot in an in-band triangle), the fraction
    of robots in an in-band triangle, the largest angle error inside in-band triangles (deg), mean
    degree, protected links lost, new links dropped, centroid drift (m) and time to converge (s;
    ``None`` when the run did not converge within its budget).
    """
    guard = {"barrier_guard": True} if barrier_guard else {}
    run = Runs().get(
        scenario, controller, seed=seed, max_steps=max_steps, n_agents=n_agents, **guard
    )
    r, dt = run.result, run.env.config.dt
    m = r.final_metrics
    return {
        "scenario": scenario,
        "controller": controller,
        "n_agents": n_agents,
        "seed": seed,
        "budget": run.env.config.max_steps if max_steps is None else int(max_steps),
        "barrier_guard": bool(barrier_guard),
        "guarded_steps": int((r.metrics["guarded_robots"] > 0).sum()),
        "steps": int(r.n_steps),
        "compactness": float(m["compactness"]),
        "in_G": float(m["in_G"]),
        "fraction_in_band_triangle": float(m["fraction_in_band_triangle"]),
        "triangle_angle_error_deg": float(m["triangle_angle_error_deg"]),
        "mean_degree": float(m["mean_degree"]),
        "links_lost": int(m["links_lost"]),
        "new_links_dropped": int(m["new_links_dropped"]),
        "centroid_drift": centroid_drift(r),
        "converge_time_s": None if r.converged_step is None else r.converged_step * dt,
        "confined_min_m": _nan_to_none(np.nanmin(r.confined_min, initial=np.inf)),
        "confined_max_m": _nan_to_none(np.nanmax(r.confined_max, initial=-np.inf)),
        "start_clique_of_four": has_k4(r.positions[0]),
        "final_positions": r.final_positions.tolist(),
    }


def _nan_to_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def extended_no_drift(
    *, n_agents: int = DRIFT_AGENTS, max_steps: int = DRIFT_BUDGET, runs: Runs | None = None
) -> ClaimResult:
    """Beyond the paper: the faithful law drifts on a chain of N = 7; the extended law does not."""
    memo = _runs(runs)
    out: dict[str, Any] = {"n_agents": n_agents, "max_steps": max_steps}
    for name in ("sequential", "extended"):
        r = memo.get("chain", name, n_agents=n_agents, max_steps=max_steps).result
        out[name] = {
            **_run_facts(r),
            "drift": centroid_drift(r),
            "fraction_in_band_triangle": float(r.final_metrics["fraction_in_band_triangle"]),
        }
    seq, ext = out["sequential"], out["extended"]
    faithful_drifts = seq["drift"] > FAITHFUL_DRIFT_MIN_M
    extended_stays = ext["drift"] < EXTENDED_DRIFT_MAX_M
    checks = {
        f"faithful law's centroid drifts > {FAITHFUL_DRIFT_MIN_M:g} m": faithful_drifts,
        "extended law converges": ext["converged"],
        "extended law ends in G(d1, d2): every robot in an in-band triangle": ext["in_G"],
        f"extended law's centroid drifts < {EXTENDED_DRIFT_MAX_M:g} m": extended_stays,
    }
    out["checks"] = checks
    verdict = _judge(checks)
    return ClaimResult(
        claim_id="extended-drift",
        claim=f"Extended law vs faithful on a chain of N = {n_agents}, {max_steps} steps "
        "(beyond the paper)",
        paper_statement="Not in the paper (theory stops at N = 4). Issue: the faithful triplet "
        "force has a non-zero resultant, so unbalanced formations translate; the extended law "
        "adds a reaction on the central agent.",
        measured=out,
        summary=f"drift: faithful {seq['drift']:.3f} m (converged: {seq['converged']}), extended "
        f"{ext['drift']:.4f} m (converged: {ext['converged']}, in G: {ext['in_G']}, in an "
        f"in-band triangle {ext['fraction_in_band_triangle']:.2f}, compactness "
        f"{ext['compactness']:.2f}, {_links(ext)})",
        verdict=verdict,
        why="" if verdict == "reproduced" else _drift_why(checks, max_steps),
    )


def _drift_why(checks: dict[str, bool], max_steps: int) -> str:
    if max_steps < DRIFT_BUDGET:
        return (
            f"{_failed(checks)} The budget of {max_steps} steps is shorter than the "
            f"{DRIFT_BUDGET} steps this claim is stated for: the faithful formation has not "
            "translated far yet and the extended law has not settled."
        )
    return _unexpected(checks)
