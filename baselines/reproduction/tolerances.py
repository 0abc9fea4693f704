"""The constants every claim runs and judges with: env defaults, tolerances, seeds, budgets.

Tolerances come from the convergence criterion, not from the measured values: a run stops once
every commanded speed has stayed below ``convergence_speed`` (1e-3 m/s) for a window, and the
gains turn that bound into a bound on the residual error (see each constant).
"""

from __future__ import annotations

import swarm_env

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
"""Section 6.1: after compaction every agent has at least two neighbours."""
TABLE_1_CASE_1_BUSY_AGENTS: tuple[int, ...] = (0, 2)
"""Agents 1 and 3 (0-based): Section 6.1's "up to four neighbours for agents 1 and 3 (including
the BS and the HO) in Case 1"."""
TABLE_1_CASE_1_BUSY_NEIGHBOURS = 4
CASE_5_SCALE_CHECK = "Bishop's triangle grows beyond d2 (paper: about 15 d2)"
"""The check that distinguishes Case 5: its failure makes the verdict ``not reproduced``."""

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

CASE_4_CENTRE = 2
"""Case 4's centre is the paper's agent 3 (robot 2); after dispersion its arms sit at d1."""

SAMPLED_SPEEDS: tuple[float, ...] = (CONFIG.max_speed, 2 * CONFIG.max_speed, 4 * CONFIG.max_speed)
"""max_speed (m/s) of the sampled-barrier claim: the default, then 2 and 4 times it. Twice the
default is just inside the step rule (``EnvConfig.enforce_step_rule``: 0.424 m/s at dt = 0.05),
which bounds one step's change of a link, not a run's drift across psi's barrier; four times is
beyond it, where a single step can jump the barrier."""
SAMPLED_SCENARIO = "paper_case_2"
"""The closest paper case: the faithful law's confined 1-2 link comes nearest psi's barrier."""
