"""The environment's transition as one batched pipeline, shared by the ParallelEnv and batch engine.

``step()`` reads: integrate -> neighbour tables -> link phases -> 2-hop table -> observations ->
metrics -> rewards -> episode end. Everything here acts on arrays with a leading batch dimension.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from swarm_env import links
from swarm_env.config import EnvConfig
from swarm_env.dynamics import integrate
from swarm_env.geometry import NeighborTable, Triplets, two_hop
from swarm_env.metrics import lost_links, step_metrics
from swarm_env.observations import ObservationLayout, build_observations
from swarm_env.rewards import compute_rewards
from swarm_env.scenarios import Relay, Scenario, custom_scenario, make_scenario, make_scenarios
from swarm_env.spatial import neighbor_table_auto


@dataclass(frozen=True)
class SwarmState:
    """Everything that evolves, for B copies of N robots with R relays and K slots."""

    positions: np.ndarray  # (B, N, 2) float64 robot positions (m)
    relay_positions: np.ndarray  # (B, R, 2) float64 static relay positions (m)
    link_ids: np.ndarray  # (B, N, K) int64 neighbour ids of the link memory (EMPTY when none)
    link_phase: np.ndarray  # (B, N, K) int8 phase per slot (swarm_env.links)
    steps: np.ndarray  # (B,) int64 steps since reset
    links_lost: np.ndarray  # (B,) int64 robot–robot links lost since reset


@dataclass(frozen=True)
class Outcome:
    """What a reset or step produces besides the new state."""

    obs: np.ndarray  # (B, N, D) float32 observations
    table: NeighborTable
    triplets: Triplets
    metrics: dict[str, np.ndarray]  # name -> (B,) team metrics
    rewards: np.ndarray  # (B, N) total reward (zeros after reset)
    terms: dict[str, np.ndarray]  # name -> (B, N) weighted reward terms
    speeds: np.ndarray  # (B, N) commanded speeds (m/s)
    terminated: np.ndarray  # (B,) bool
    truncated: np.ndarray  # (B,) bool


OBS_POOL_DEPTH: int = 2
"""Observation arrays an :class:`ObservationPool` keeps: the one a caller holds while it asks for
the next step, and the one before, which a loop like ``obs = env.step(policy(obs))`` has let go."""


def _refcount_at(arrays: list[np.ndarray], i: int) -> int:
    """CPython reference count of ``arrays[i]`` (the one probe, for calibration and checks)."""
    return sys.getrefcount(arrays[i])


class ObservationPool:
    """The observation arrays handed out last, written into again once nothing else holds them.

    A fresh (B, N, D) float32 array per step costs page faults on hundreds of MiB at large B
    (1144 floats per robot at K = 8). The pool keeps the last :data:`OBS_POOL_DEPTH` arrays
    returned; one whose CPython reference count is back to the pool's own (no variable, view,
    dict or tensor of the caller refers to it) is reused by the next step. An array that anyone
    still holds is never written again, so callers see exactly the values and the fresh-array
    semantics they had. Off where ``sys.getrefcount`` does not exist (other interpreters).
    """

    def __init__(self) -> None:
        self._arrays: list[np.ndarray] = []
        probe = [np.empty(0, np.float32)]
        self._alone = _refcount_at(probe, 0) if hasattr(sys, "getrefcount") else None

    def take(self, shape: tuple[int, ...]) -> np.ndarray | None:
        """A kept float32 array of ``shape`` that nothing else references, else ``None``."""
        if self._alone is None:
            return None
        # By index: a loop variable would itself hold a reference.
        for i in range(len(self._arrays)):
            if _refcount_at(self._arrays, i) == self._alone and self._arrays[i].shape == shape:
                return self._arrays.pop(i)
        return None

    def keep(self, array: np.ndarray) -> None:
        """Remember ``array`` (just handed out) for reuse once it is let go."""
        if self._alone is None:
            return
        self._arrays.append(array)
        del self._arrays[:-OBS_POOL_DEPTH]


def start_scenario(config: EnvConfig, rng: np.random.Generator) -> Scenario:
    """The configured start: the user's positions and relays, else the named scenario.

    The one start rule of the ParallelEnv and the batch engine, so that copy b of a batch draws
    what a ParallelEnv with the same generator draws.

    Args:
        config: environment configuration.
        rng: source of randomness of the generated scenarios.
    """
    if config.positions is not None:
        return custom_scenario(config.positions, config.relays or ())
    return make_scenario(
        config.scenario, n_agents=config.n_agents, rng=rng, d1=config.d1, d2=config.d2
    )


def start_batch(
    config: EnvConfig, rngs: Sequence[np.random.Generator]
) -> tuple[np.ndarray, tuple[Relay, ...]]:
    """:func:`start_scenario` for many generators: (M, N, 2) start positions and the relays.

    Copy m is ``start_scenario(config, rngs[m])`` bit for bit, with the same draws from
    ``rngs[m]``; generated clusters grow together (:func:`swarm_env.scenarios.make_scenarios`).
    """
    if config.positions is not None:
        scenario = custom_scenario(config.positions, config.relays or ())
        return np.stack([scenario.positions] * len(rngs)), scenario.relays
    return make_scenarios(
        config.scenario, n_agents=config.n_agents, rngs=rngs, d1=config.d1, d2=config.d2
    )


def make_layout(config: EnvConfig, relay_ranges: np.ndarray) -> ObservationLayout:
    """The observation layout for a configuration and its relays."""
    bound = max([config.d2, *np.asarray(relay_ranges, float).tolist()])
    return ObservationLayout(max_neighbors=config.max_neighbors, position_bound=bound)


def _observe(
    config: EnvConfig,
    layout: ObservationLayout,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    prev: SwarmState | None,
    obs_out: np.ndarray | None = None,
) -> tuple[NeighborTable, np.ndarray, Triplets, np.ndarray]:
    table = neighbor_table_auto(
        positions, relay_positions, relay_ranges, config.d2, config.max_neighbors
    )
    if prev is None:
        phase = links.initial_phase(table.beta, table.robot, config.d1, config.switch_tol)
    else:
        phase = links.carry_phase(
            prev.link_ids,
            prev.link_phase,
            table.ids,
            table.robot,
            table.beta,
            config.d1,
            config.switch_tol,
        )
    triplets, hop = two_hop(positions, relay_positions, relay_ranges, table, phase, config.d2)
    obs = build_observations(layout, table, phase, triplets, hop, out=obs_out)
    return table, phase, triplets, obs


def reset(
    config: EnvConfig,
    layout: ObservationLayout,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
) -> tuple[SwarmState, Outcome]:
    """Initial state and observations from start positions.

    Args:
        config: environment configuration.
        layout: observation layout.
        positions: (B, N, 2) start positions (m).
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).
    """
    positions = np.array(positions, dtype=float)
    relay_positions = np.array(relay_positions, dtype=float)
    table, phase, triplets, obs = _observe(
        config, layout, positions, relay_positions, relay_ranges, None
    )
    batch, n = positions.shape[:2]
    state = SwarmState(
        positions=positions,
        relay_positions=relay_positions,
        link_ids=table.ids,
        link_phase=phase,
        steps=np.zeros(batch, np.int64),
        links_lost=np.zeros(batch, np.int64),
    )
    zeros = np.zeros((batch, n))
    outcome = Outcome(
        obs=obs,
        table=table,
        triplets=triplets,
        metrics=step_metrics(table, triplets, state.links_lost),
        rewards=zeros,
        terms={name: zeros for name in config.reward.term_names},
        speeds=zeros,
        terminated=np.zeros(batch, bool),
        truncated=np.zeros(batch, bool),
    )
    return state, outcome


def step(
    config: EnvConfig,
    layout: ObservationLayout,
    state: SwarmState,
    actions: np.ndarray,
    relay_ranges: np.ndarray,
    *,
    obs_out: np.ndarray | None = None,
) -> tuple[SwarmState, Outcome]:
    """Advance every copy by one env step.

    Args:
        config: environment configuration.
        layout: observation layout.
        state: current state.
        actions: (B, N, 2) finite normalised actions (clipped to [-1, 1] here).
        relay_ranges: (R,) relay ranges (m).
        obs_out: optional (B, N, D) float32 array the observations are written into (see
            :func:`swarm_env.observations.build_observations`).
    """
    actions = np.clip(actions, -1.0, 1.0)
    velocities = config.max_speed * actions
    positions = integrate(state.positions, velocities, config.dt)

    prev_robot = (state.link_ids >= 0) & (state.link_ids < positions.shape[1])
    lost_per_robot, lost_total = lost_links(positions, state.link_ids, prev_robot, config.d2)
    table, phase, triplets, obs = _observe(
        config, layout, positions, state.relay_positions, relay_ranges, state, obs_out
    )
    new_state = replace(
        state,
        positions=positions,
        link_ids=table.ids,
        link_phase=phase,
        steps=state.steps + 1,
        links_lost=state.links_lost + lost_total,
    )
    metrics = step_metrics(table, triplets, new_state.links_lost)
    rewards, terms = compute_rewards(
        config,
        positions=positions,
        relay_positions=state.relay_positions,
        relay_ranges=relay_ranges,
        table=table,
        triplets=triplets,
        lost_per_robot=lost_per_robot,
        actions=actions,
    )
    speeds = np.linalg.norm(velocities, axis=-1)
    terminated = np.zeros(positions.shape[0], bool)
    if config.terminate_on_collision:
        terminated |= metrics["min_distance"] < config.collision_distance
    if config.terminate_on_convergence:
        terminated |= (speeds < config.convergence_speed).all(axis=-1)
    truncated = new_state.steps >= config.max_steps
    outcome = Outcome(
        obs=obs,
        table=table,
        triplets=triplets,
        metrics=metrics,
        rewards=rewards,
        terms=terms,
        speeds=speeds,
        terminated=terminated,
        truncated=truncated,
    )
    return new_state, outcome
