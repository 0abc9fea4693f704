"""Scoring: the per-episode metrics of a rollout, their confidence intervals, the validation score.

Every controller, scripted or learned, is scored by :func:`score` through the one rollout loop
(:func:`baselines.rollout`) on a fresh :class:`swarm_env.CompactFormationEnv` per (N, seeds), with
the same budget and the same convergence rule, so the numbers are comparable row by row. Nothing
here imports torch: ``training`` (the evaluation report, the validation of a training run) and
``benchmarks`` take their scores from this module.

Per episode (:data:`EPISODE_METRICS`), at the last step of the run: ``compactness`` (in-band links
over the most an N-robot formation can have), ``in_G`` (1 when every robot is a vertex of an
in-band triangle, the paper's G(d1, d2)), ``fraction_in_band_triangle``, ``band_links`` and
``triangle_angle_error_deg`` (the largest | |theta| - 60° | inside in-band triangles; NaN, so left
out of the mean, when the run ends with none); over the run: ``links_lost`` (protected links,
those held since reset or CONFINED, that broke: Theorem 3.2's claim), ``connectivity_lost``
(events in which a working robot or a reachable relay was cut off from the rest), ``components``
and ``relays_reachable`` (final: connected components of the working robots and relays, and the
share of relays connected to a working robot), ``new_links_dropped`` (NEW
links that appeared and broke, each pair once); ``converged`` (the swarm settled: every commanded
speed below ``convergence_speed`` for a window, the rule of :mod:`baselines.rollout`);
``time_to_converge_s`` (only for the episodes that converged); ``min_distance`` (final) and
``closest_approach`` (the smallest robot distance over the run); ``connected`` (1 when the
robots that have not failed form one connected d2-graph at the end) and ``failed_agents`` (robots
failed by the end, under ``failure_rate``). Summaries (:func:`summarise`) are the mean and the
half-width of a two-sided 95 % Student-t confidence interval over the episodes where the value is
finite (:func:`mean_ci`, ``n`` counts them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

import swarm_env
from baselines.rollout import Policy, Rollout, rollout

DEFAULT_SCENARIO = "random_cluster"
DEFAULT_MAX_STEPS: int = 1_500
"""Evaluation budget (env steps, 75 s at dt = 0.05 s). Fixed before any learned policy was scored:
the sequential controller's metrics stop changing by about 1000 steps on random clusters of
N = 4 to 10, and 3000 (the env's horizon) would triple the cost for the same numbers."""
CONFIDENCE: float = 0.95
"""Two-sided confidence of :func:`mean_ci`'s interval."""
EPISODE_METRICS: tuple[str, ...] = (
    "compactness",
    "in_G",
    "fraction_in_band_triangle",
    "band_links",
    "triangle_angle_error_deg",
    "links_lost",
    "connectivity_lost",
    "components",
    "relays_reachable",
    "new_links_dropped",
    "converged",
    "time_to_converge_s",
    "min_distance",
    "closest_approach",
    "connected",
    "failed_agents",
)
"""Per-episode metrics, in table order."""
HIGHER_IS_BETTER: dict[str, bool] = {
    "compactness": True,
    "in_G": True,
    "fraction_in_band_triangle": True,
    "band_links": True,
    "triangle_angle_error_deg": False,
    "links_lost": False,
    "connectivity_lost": False,
    "components": False,
    "relays_reachable": True,
    "new_links_dropped": False,
    "converged": True,
    "time_to_converge_s": False,
    "min_distance": True,
    "closest_approach": True,
    "connected": True,
    "failed_agents": False,
}
"""Direction of improvement of each metric (for the report's reading, not for any tuning)."""
UNITS: dict[str, str] = {
    "triangle_angle_error_deg": "deg",
    "time_to_converge_s": "s",
    "min_distance": "m",
    "closest_approach": "m",
}
METRIC_RANGE: dict[str, tuple[float, float]] = {
    **dict.fromkeys(("compactness", "in_G", "fraction_in_band_triangle", "converged",
                     "connected", "relays_reachable"), (0.0, 1.0)),
    "components": (1.0, math.inf),
    **dict.fromkeys(("band_links", "triangle_angle_error_deg", "links_lost", "connectivity_lost",
                     "new_links_dropped",
                     "time_to_converge_s", "min_distance", "closest_approach", "failed_agents"),
                    (0.0, math.inf)),
}
"""Values each metric can take; the plot clips its error bars to them (the table does not)."""
VALIDATION_WEIGHTS: dict[str, float] = {"compactness": 1.0, "in_G": 1.0, "links_lost": -3.0}
"""Weights of the episode means in :func:`validation_score`. Compactness and the in-G rate each
lie in [0, 1], so one protected link lost per episode (weight 3) outweighs their whole range (2):
the selected model first keeps its links (Theorem 3.2), then is the most compact."""

ControllerFactory = Callable[[swarm_env.CompactFormationEnv], Policy]
"""``env -> controller``: builds (or hands back) the controller that acts in ``env``."""


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> dict[str, float]:
    """Mean and half-width of the two-sided Student-t interval of the finite ``values``.

    The one confidence interval of the project: missing values (None, NaN, inf) are left out and
    ``n`` says how many were used. The half-width is NaN with fewer than two values (no spread to
    measure, rather than a misleading 0), the mean NaN with none.

    Returns:
        ``{"mean", "ci", "n"}``.
    """
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"mean": math.nan, "ci": math.nan, "n": 0}
    if x.size == 1:
        return {"mean": float(x[0]), "ci": math.nan, "n": 1}
    t = stats.t.ppf(0.5 + confidence / 2.0, df=x.size - 1)
    half = float(t * x.std(ddof=1) / math.sqrt(x.size))
    return {"mean": float(x.mean()), "ci": half, "n": int(x.size)}


def episode_metrics(run: Rollout, dt: float) -> dict[str, float]:
    """The :data:`EPISODE_METRICS` of one rollout (``dt`` in s converts steps to seconds)."""
    m = run.metrics
    converged = run.converged_step is not None
    final = {name: float(m[name][-1]) for name in (
        "compactness", "in_G", "fraction_in_band_triangle", "band_links", "links_lost",
        "connectivity_lost", "components", "relays_reachable", "new_links_dropped",
        "min_distance",
    )}
    # With no in-band triangle the metric's 0 would read as a perfect angle: leave it out.
    angle = float(m["triangle_angle_error_deg"][-1]) if m["band_triangles"][-1] > 0 else math.nan
    return {
        **final,
        "triangle_angle_error_deg": angle,
        "converged": float(converged),
        "time_to_converge_s": float(run.converged_step * dt) if converged else math.nan,
        "closest_approach": float(np.min(m["min_distance"])),
        "connected": float(run.final_metrics["working_robots_connected"]),
        "failed_agents": float(m["failed_agents"][-1]),
    }


def validation_score(summary: Mapping[int, Mapping[str, Mapping[str, float]]]) -> float:
    """Mean over the validation N of ``compactness + in_G - 3 links_lost`` (episode means).

    The score that picks ``best_model.zip`` during training (:data:`VALIDATION_WEIGHTS`).

    Args:
        summary: N -> :func:`summarise` of that N's episodes.
    """
    if not summary:
        raise ValueError("validation_score needs the summary of at least one N, got none")
    values = [
        sum(w * cell[metric]["mean"] for metric, w in VALIDATION_WEIGHTS.items())
        for cell in summary.values()
    ]
    return float(sum(values) / len(values))


def score(
    factory: ControllerFactory,
    n_agents: int,
    seeds: Sequence[int],
    *,
    scenario: str = DEFAULT_SCENARIO,
    max_steps: int = DEFAULT_MAX_STEPS,
    env_overrides: Mapping[str, Any] | None = None,
) -> list[dict[str, float]]:
    """Per-seed :data:`EPISODE_METRICS` of one controller at one N, through the shared loop.

    Args:
        factory: ``env -> controller``, called once on the (N, scenario) env.
        n_agents: swarm size N.
        seeds: start seeds, one episode each.
        scenario: start generator.
        max_steps: step budget per episode (also the env's horizon).
        env_overrides: other :class:`swarm_env.EnvConfig` fields.
    """
    config = {"max_steps": max_steps, **(env_overrides or {})}
    env = swarm_env.parallel_env(scenario=scenario, n_agents=n_agents, **config)
    controller = factory(env)
    out = []
    for seed in seeds:
        run = rollout(env, controller, seed=int(seed), max_steps=max_steps)
        out.append(episode_metrics(run, env.config.dt))
    return out


def summarise(episodes: Sequence[Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """:func:`mean_ci` of each of the :data:`EPISODE_METRICS` over ``episodes``."""
    return {k: mean_ci([e[k] for e in episodes]) for k in EPISODE_METRICS}
