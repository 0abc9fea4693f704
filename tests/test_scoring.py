"""baselines.scoring: the confidence interval, the validation score, one episode's metrics."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from baselines.rollout import Rollout
from baselines.scoring import (
    EPISODE_METRICS,
    HIGHER_IS_BETTER,
    METRIC_RANGE,
    episode_metrics,
    mean_ci,
    validation_score,
)

T_975_DF2 = 4.302652729911275
"""Student t quantile 0.975 with 2 degrees of freedom (tables: 4.303)."""
T_975_DF1 = 12.706204736174707
"""Student t quantile 0.975 with 1 degree of freedom (tables: 12.71)."""


# -- statistics ------------------------------------------------------------------------------------
def test_mean_ci_matches_a_hand_computed_student_t_interval() -> None:
    # Values 1, 2, 3: mean 2, s = 1, half-width t_{0.975, 2} * 1 / sqrt(3).
    cell = mean_ci([1.0, 2.0, 3.0])
    assert cell["mean"] == pytest.approx(2.0)
    assert cell["ci"] == pytest.approx(T_975_DF2 / math.sqrt(3.0), rel=1e-9)
    assert cell["n"] == 3
    # Two values 0 and 1: s = 1/sqrt(2), half-width t_{0.975, 1} * s / sqrt(2) = t / 2.
    assert mean_ci([0.0, 1.0])["ci"] == pytest.approx(T_975_DF1 / 2.0, rel=1e-9)
    # A 90 % interval is narrower: t_{0.95, 2} = 2.919986.
    assert mean_ci([1.0, 2.0, 3.0], confidence=0.9)["ci"] == pytest.approx(
        2.919986 / math.sqrt(3.0), rel=1e-6
    )
    # Constant values: zero width.
    assert mean_ci([4.0, 4.0, 4.0]) == {"mean": 4.0, "ci": 0.0, "n": 3}


def test_mean_ci_skips_missing_values_and_says_how_many_it_used() -> None:
    cell = mean_ci([1.0, math.nan, 3.0, None, math.inf, 2.0])  # type: ignore[list-item]
    assert cell["n"] == 3 and cell["mean"] == pytest.approx(2.0)
    one = mean_ci([5.0, math.nan])
    assert one["mean"] == 5.0 and math.isnan(one["ci"]) and one["n"] == 1
    none = mean_ci([math.nan])
    assert math.isnan(none["mean"]) and math.isnan(none["ci"]) and none["n"] == 0
    assert mean_ci([])["n"] == 0


def _summary(**means: float) -> dict[str, dict[str, float]]:
    return {k: {"mean": v, "ci": 0.0, "n": 4} for k, v in means.items()}


def test_validation_score_rewards_compactness_and_in_g_and_penalises_lost_links() -> None:
    summary = {
        4: _summary(compactness=0.8, in_G=0.5, links_lost=0.25),
        7: _summary(compactness=1.0, in_G=1.0, links_lost=0.0),
    }
    assert validation_score(summary) == pytest.approx(
        ((0.8 + 0.5 - 3 * 0.25) + (1.0 + 1.0 - 0.0)) / 2
    )
    # One protected link lost per episode outweighs a perfect lattice.
    perfect_but_lossy = {4: _summary(compactness=1.0, in_G=1.0, links_lost=1.0)}
    loose_but_intact = {4: _summary(compactness=0.0, in_G=0.0, links_lost=0.0)}
    assert validation_score(perfect_but_lossy) < validation_score(loose_but_intact)
    # Other things equal, more compact and more often in G score higher.
    assert validation_score({4: _summary(compactness=0.9, in_G=0.5, links_lost=0.0)}) > (
        validation_score({4: _summary(compactness=0.8, in_G=0.5, links_lost=0.0)})
    )
    assert validation_score({4: _summary(compactness=0.8, in_G=0.6, links_lost=0.0)}) > (
        validation_score({4: _summary(compactness=0.8, in_G=0.5, links_lost=0.0)})
    )
    with pytest.raises(ValueError, match="at least one N"):
        validation_score({})


def test_every_metric_has_a_direction_and_a_range() -> None:
    assert set(HIGHER_IS_BETTER) == set(EPISODE_METRICS) == set(METRIC_RANGE)
    for retired in ("fraction_in_triangle", "max_angle_error_deg", "links"):
        assert retired not in EPISODE_METRICS


# -- one episode -----------------------------------------------------------------------------------
def _rollout(converged_step: int | None, band_triangles: Sequence[int]) -> Rollout:
    t = len(band_triangles)
    metrics = {
        "compactness": np.linspace(0.2, 0.8, t),
        "in_G": np.r_[np.zeros(t - 1), 1.0],
        "fraction_in_band_triangle": np.linspace(0.0, 1.0, t),
        "band_links": np.arange(t, dtype=float),
        "band_triangles": np.asarray(band_triangles, dtype=float),
        "triangle_angle_error_deg": np.zeros(t),  # the metric reads 0 without triangles
        "links_lost": np.r_[np.zeros(t - 1), 1.0],
        "new_links_dropped": np.r_[np.zeros(t - 1), 2.0],
        "connectivity_lost": np.r_[np.zeros(t - 1), 3.0],
        "components": np.r_[np.ones(t - 1), 2.0],
        "relays_reachable": np.r_[np.ones(t - 1), 0.5],
        "min_distance": np.array([0.9, 0.5, 0.95][:t]),
        "failed_agents": np.r_[np.zeros(t - 1), 1.0],
    }
    if band_triangles[-1]:
        metrics["triangle_angle_error_deg"][-1] = 3.5
    return Rollout(
        steps=np.arange(t), positions=np.zeros((t, 3, 2)), metrics=metrics,
        degrees=np.zeros((t, 3)), rewards=np.zeros((t, 3)), speeds=np.zeros((t - 1, 3)),
        confined_min=np.full(t, np.nan), confined_max=np.full(t, np.nan), n_steps=t - 1,
        dispersion_step=None, converged_step=converged_step, terminated=False, truncated=False,
        final_metrics={"working_robots_connected": False},
    )


def test_episode_metrics_reads_the_final_step_and_the_run() -> None:
    episode = episode_metrics(_rollout(converged_step=40, band_triangles=[0, 0, 1]), dt=0.05)
    assert set(episode) == set(EPISODE_METRICS)
    assert episode["compactness"] == pytest.approx(0.8)
    assert episode["in_G"] == 1.0 and episode["fraction_in_band_triangle"] == 1.0
    assert episode["band_links"] == 2.0
    assert episode["triangle_angle_error_deg"] == 3.5
    assert episode["links_lost"] == 1.0 and episode["new_links_dropped"] == 2.0
    assert episode["connectivity_lost"] == 3.0 and episode["components"] == 2.0
    assert episode["relays_reachable"] == 0.5
    assert episode["connected"] == 0.0 and episode["failed_agents"] == 1.0
    assert episode["converged"] == 1.0 and episode["time_to_converge_s"] == pytest.approx(2.0)
    assert episode["min_distance"] == 0.95 and episode["closest_approach"] == 0.5


def test_episode_metrics_leaves_out_what_did_not_happen() -> None:
    episode = episode_metrics(_rollout(converged_step=None, band_triangles=[1, 1, 0]), dt=0.05)
    assert episode["converged"] == 0.0
    assert math.isnan(episode["time_to_converge_s"])
    # No in-band triangle at the end: no angle to score, not a perfect 0.
    assert math.isnan(episode["triangle_angle_error_deg"])
