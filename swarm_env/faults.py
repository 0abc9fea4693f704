"""Faults: the random draws of :class:`swarm_env.config.EnvConfig`'s fault fields, and what they do
to the robots' observations.

Every draw comes from a copy's own generator, copy by copy in a fixed order (radii at reset; then
per step, failures, measurement noise, lost reports), so copy b of the batch engine replays a
ParallelEnv driven by the same generator. With every fault off nothing is drawn, and the
environment's streams are those of a fault-free build.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from swarm_env.config import EnvConfig
from swarm_env.observations import REACH_FIELD, ObservationLayout

REPORTED_FIELDS: dict[str, tuple[str, ...]] = {
    "two_hop": (
        REACH_FIELD,
        "nbr_pair_linked",
        "nbr_pair_phase",
        "hop_rel_pos",
        "hop_valid",
        "hop_is_self",
        "hop_is_relay",
        "hop_is_my_neighbor",
        "hop_theta",
        "hop_phase",
        "hop_my_phase",
    ),
    "local": (
        "nbr_shared", "nbr_degree", "nbr_band_links", "nbr_band_triangles", REACH_FIELD,
    ),
}
"""Per observation kind, the fields whose row s is what the neighbour in slot s reports (its
one-hop message): they read empty when that report is lost or the neighbour has failed. The
neighbour's radius is in its report, so :data:`~swarm_env.observations.REACH_FIELD` (where the
layout has it) reads 0 then too."""


@dataclass(frozen=True)
class StepFaults:
    """One step's fault draws for B copies of N robots with K slots (None: that fault is off)."""

    failing: np.ndarray | None  # (B, N) bool, the robot fails this step
    noise: np.ndarray | None  # (B, N, K, 2) noise on the robot's measurement in each slot (m)
    lost: np.ndarray | None  # (B, N, K) bool, the report of the neighbour in the slot is lost


def failure_probability(config: EnvConfig) -> float:
    """Probability that a working robot fails during one step: ``1 - exp(-failure_rate * dt)``."""
    return float(-np.expm1(-config.failure_rate * config.dt))


def draw_radii(
    config: EnvConfig, rngs: Sequence[np.random.Generator], n_agents: int
) -> np.ndarray | None:
    """(B, N) per-robot sensing radii ``d2 * (1 + d2_spread * u)``, u ~ U[-1, 1], or None when
    ``d2_spread`` is 0 (every robot then senses to d2)."""
    if config.d2_spread == 0:
        return None
    return np.stack(
        [config.d2 * (1.0 + config.d2_spread * rng.uniform(-1.0, 1.0, n_agents)) for rng in rngs]
    )


def draw_step(
    config: EnvConfig,
    rngs: Sequence[np.random.Generator],
    n_agents: int,
    *,
    failures: bool = True,
) -> StepFaults | None:
    """This step's draws for every copy, or None when no per-step fault is on.

    Args:
        config: the configuration (fault fields).
        rngs: one generator per copy.
        n_agents: robots N.
        failures: draw failures (False for the observation that a reset returns).
    """
    k = config.max_neighbors
    fail_p = failure_probability(config) if failures and config.failure_rate > 0 else 0.0
    std, loss = config.position_noise_std, config.message_loss
    if fail_p == 0 and std == 0 and loss == 0:
        return None
    failing, noise, lost = [], [], []
    for rng in rngs:
        if fail_p > 0:
            failing.append(rng.random(n_agents) < fail_p)
        if std > 0:
            noise.append(rng.normal(0.0, std, (n_agents, k, 2)))
        if loss > 0:
            lost.append(rng.random((n_agents, k)) < loss)
    return StepFaults(
        failing=np.stack(failing) if failing else None,
        noise=np.stack(noise) if noise else None,
        lost=np.stack(lost) if lost else None,
    )


def silent_slots(
    ids: np.ndarray, robot: np.ndarray, alive: np.ndarray, lost: np.ndarray | None
) -> np.ndarray | None:
    """(B, N, K) bool: slots whose neighbour's report does not arrive (lost, or a failed robot
    that sends nothing), or None when every report arrives."""
    dead = ~alive
    silent = None
    if dead.any():
        batch = np.arange(ids.shape[0]).reshape(-1, 1, 1)
        silent = robot & dead[batch, np.where(robot, ids, 0)]
    if lost is not None:
        silent = lost if silent is None else silent | lost
    return silent


def drop_reports(layout: ObservationLayout, obs: np.ndarray, silent: np.ndarray) -> None:
    """Zero, in place, the reported rows (:data:`REPORTED_FIELDS`) of the silent slots.

    Args:
        layout: the observations' layout.
        obs: (B, N, D) float32 observations.
        silent: (B, N, K) bool, the report of the neighbour in the slot does not arrive.
    """
    batch, n, _ = obs.shape
    k = layout.max_neighbors
    for name in REPORTED_FIELDS[layout.kind]:
        if name not in layout.slices:
            continue
        block = obs[..., layout.slices[name]].reshape(batch, n, k, -1)
        block[silent] = 0.0


def measured(rel: np.ndarray, valid: np.ndarray, noise: np.ndarray, bound: float) -> np.ndarray:
    """Relative positions as measured: ``rel + noise`` in the valid slots, each component clipped
    to the observation bound ``bound`` (m), zeros elsewhere."""
    return np.where(valid[..., None], np.clip(rel + noise, -bound, bound), 0.0)
