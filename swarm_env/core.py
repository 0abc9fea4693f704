"""The environment's transition as named pure stages on batched arrays (leading batch dim B).

The ParallelEnv (B = 1) and the batch engine both run :func:`reset` and :func:`step`; a step is

    transition (q_dot = u) -> sense (neighbour tables, link memory, triplets, band)
    -> lost links -> observe -> measure (metrics) -> reward -> terminal

and each stage is a function here or in its own module, computed once per step and passed on.
Those numpy stages are the reference; except under the connectivity task
(:func:`swarm_env.kernels.supports`), :func:`reset` and :func:`step` run them as one compiled call
instead (:mod:`swarm_env.kernels`, :func:`compiled`), faults and the barrier guard included, which
gives the same state and outcome (``tests/test_kernels.py``). Either way the fault draws are made
in numpy, from the env's generators (:mod:`swarm_env.faults`), and the kernel reads them. What
they read of the configuration, the :class:`~swarm_env.spec.Spec`, is built once by
:mod:`swarm_env.spec` (re-exported here).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from functools import cached_property

import numpy as np

from swarm_env import faults, kernels, links
from swarm_env.config import PROTECT_CONNECTIVITY, EnvConfig
from swarm_env.dynamics import guard_step, integrate
from swarm_env.faults import StepFaults
from swarm_env.geometry import (
    HopTable,
    NeighborTable,
    Radius,
    Triplets,
    central_triplets,
    slot_reach,
    two_hop,
)
from swarm_env.metrics import (
    Band,
    Connectivity,
    LostLinks,
    band_of,
    connectivity,
    connectivity_metrics,
    lost_links,
    step_metrics,
)
from swarm_env.observations import (
    PHASES,
    ObservationLayout,
    build_local_observations,
    build_observations,
    one_hot_phase,
)
from swarm_env.rewards import compute_rewards, formation_value, potentials
from swarm_env.spatial import neighbor_table_auto

# The start rule, the Spec and its layouts live in swarm_env.spec; callers read them as core.*.
from swarm_env.spec import (  # noqa: F401 (re-exported)
    RESET_OPTIONS,
    Spec,
    StateLayout,
    check_reset_options,
    make_layout,
    make_spec,
    start_batch,
    start_scenario,
)


@dataclass(frozen=True)
class SwarmState:
    """Everything that evolves, for B copies of N robots with R relays, K slots, T potentials."""

    positions: np.ndarray  # (B, N, 2) float64 robot positions (m)
    relay_positions: np.ndarray  # (B, R, 2) float64 static relay positions (m)
    link_ids: np.ndarray  # (B, N, K) int64 neighbour ids of the link memory (EMPTY when none)
    link_phase: np.ndarray  # (B, N, K) int8 phase per slot (swarm_env.links)
    link_initial: np.ndarray  # (B, N, K) bool, the slot's link has been held since reset
    steps: np.ndarray  # (B,) int64 steps since reset
    links_lost: np.ndarray  # (B,) int64 protected robot–robot links lost since reset
    new_links_dropped: np.ndarray  # (B,) int64 distinct unprotected links dropped since reset
    dropped_pairs: np.ndarray  # (M, 3) int64 rows (copy, i, j), i < j, of those links, sorted
    potential: np.ndarray  # (B, T, N) float64 raw potentials (swarm_env.rewards.potentials)
    radii: np.ndarray  # (B, N) float64 robot sensing radii (m): d2, or drawn (d2_spread)
    alive: np.ndarray  # (B, N) bool, the robot has not failed (failure_rate)
    component_labels: np.ndarray  # (B, N + R) int64 smallest node of each node's component
    connectivity_lost: np.ndarray  # (B,) int64 pieces cut off the network since reset

    def radius(self, config: EnvConfig) -> Radius:
        """The sensing radius the geometry reads: d2, or the per-robot radii when drawn."""
        return self.radii if config.d2_spread else config.d2


@dataclass(frozen=True)
class Sensed:
    """What the robots sense of one configuration: the tables every later stage reads."""

    table: NeighborTable
    phase: np.ndarray  # (B, N, K) int8 link phases
    initial: np.ndarray  # (B, N, K) bool, link held since reset
    triplets: Triplets
    hop: HopTable | None  # the two-hop table (two_hop observations only)
    band: Band

    @cached_property
    def protected(self) -> np.ndarray:
        """(B, N, K) bool: the slot's link is protected (:func:`swarm_env.links.protected`)."""
        return links.protected(self.phase, self.initial)


@dataclass(frozen=True)
class Outcome:
    """What a reset or step produces besides the new state."""

    obs: np.ndarray  # (B, N, D) float32 observations
    sensed: Sensed
    metrics: dict[str, np.ndarray]  # name -> (B,) team metrics
    rewards: np.ndarray  # (B, N) total reward (zeros after reset)
    terms: dict[str, np.ndarray]  # name -> (B, N) weighted reward terms
    speeds: np.ndarray  # (B, N) commanded speeds (m/s)
    terminated: np.ndarray  # (B,) bool
    truncated: np.ndarray  # (B,) bool
    failed: np.ndarray | None = None  # (B, N) bool, robots that failed this step (None: none)

    @property
    def table(self) -> NeighborTable:
        """The step's neighbour tables."""
        return self.sensed.table

    @property
    def triplets(self) -> Triplets:
        """The step's triplets."""
        return self.sensed.triplets


# -- global state ---------------------------------------------------------------------------------
def link_matrices(state: SwarmState) -> tuple[np.ndarray, np.ndarray]:
    """The link memory per ordered robot pair: (B, N, N, 3) one-hot phases and (B, N, N) bool
    protected flags; entry [b, i, j] is robot i's memory of its link to robot j."""
    batch, n = state.alive.shape
    ids = state.link_ids
    robot = (ids >= 0) & (ids < n)
    # Relay and empty slots scatter into a spare column n, dropped below.
    columns = np.where(robot, ids, n)
    rows = np.arange(batch)[:, None, None], np.arange(n)[None, :, None]
    phase = np.zeros((batch, n, n + 1, len(PHASES)), np.float32)
    phase[(*rows, columns)] = one_hot_phase(state.link_phase)
    protected = np.zeros((batch, n, n + 1), bool)
    protected[(*rows, columns)] = links.protected(state.link_phase, state.link_initial) & robot
    return phase[:, :, :n], protected[:, :, :n]


def global_state(spec: Spec, state: SwarmState) -> np.ndarray:
    """(B, S) float32 global state of every copy, laid out by ``spec.state_layout``."""
    layout = spec.state_layout
    batch = state.steps.shape[0]
    phase, protected = link_matrices(state)
    values = {
        "robot_pos": state.positions,
        "relay_pos": state.relay_positions,
        "link_phase": phase,
        "link_protected": protected,
        "alive": state.alive,
        "radius": state.radii,
        "step_fraction": state.steps / spec.config.max_steps,
    }
    out = np.empty((batch, layout.size), np.float32)
    for name, sl in layout.slices.items():
        out[:, sl] = np.reshape(values[name], (batch, -1))
    return out


# -- stages ---------------------------------------------------------------------------------------
def transition(config: EnvConfig, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
    """q_dot = u held for dt (eq. 2.1)."""
    return integrate(positions, velocities, config.dt)


def sense(
    config: EnvConfig,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    prev: SwarmState | None,
    radius: Radius | None = None,
) -> Sensed:
    """Neighbour tables, the link memory carried from ``prev`` (None at reset), triplets, band.

    ``radius`` is the robots' sensing radius (:data:`swarm_env.geometry.Radius`), d2 when None.
    """
    radius = config.d2 if radius is None else radius
    table = neighbor_table_auto(
        positions, relay_positions, relay_ranges, radius, config.max_neighbors
    )
    if prev is None:
        phase = links.initial_phase(table.beta, table.robot, config.d1, config.switch_tol)
        initial = table.robot.copy()
    else:
        phase, initial = links.carry_links(
            prev.link_ids, prev.link_phase, prev.link_initial, table.ids, table.robot,
            table.beta, config.d1, config.switch_tol,
        )
    hop = None
    if config.observation == "two_hop":
        triplets, hop = two_hop(positions, relay_positions, relay_ranges, table, phase, radius)
    else:
        triplets = central_triplets(positions, table, radius)
    band = band_of(table, config.d1, config.eta)
    return Sensed(table=table, phase=phase, initial=initial, triplets=triplets, hop=hop, band=band)


def observe(
    layout: ObservationLayout,
    sensed: Sensed,
    out: np.ndarray | None = None,
    reach: np.ndarray | None = None,
) -> np.ndarray:
    """(B, N, D) float32 observations of the layout's kind, written into ``out`` when given;
    ``reach`` (:func:`swarm_env.geometry.slot_reach`) fills the layout's ``nbr_reach``."""
    if layout.kind == "two_hop":
        return build_observations(
            layout, sensed.table, sensed.phase, sensed.triplets, sensed.hop, out=out, reach=reach
        )
    return build_local_observations(
        layout, sensed.table, sensed.phase, sensed.protected, sensed.triplets,
        sensed.band.link, sensed.band.triangles_per_robot, out=out, reach=reach,
    )


def observe_with_faults(
    spec: Spec,
    state: SwarmState,
    sensed: Sensed,
    draws: StepFaults | None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`observe` through the faults (:mod:`swarm_env.faults`): each robot's measurements
    carry its noise (angles measured from the noisy vectors), and the reports of lost messages
    and of failed robots read empty (a neighbour's radius is in its report: its ``nbr_reach``
    entry too)."""
    noise = None if draws is None else draws.noise
    if noise is not None:
        table = sensed.table
        seen = replace(
            table, rel=faults.measured(table.rel, table.valid, noise, spec.layout.position_bound)
        )
        triplets, hop = sensed.triplets, sensed.hop
        if spec.layout.kind == "two_hop":
            triplets, hop = two_hop(
                state.positions, state.relay_positions, spec.relay_ranges, seen, sensed.phase,
                state.radius(spec.config),
            )
        sensed = replace(sensed, table=seen, triplets=triplets, hop=hop)
    reach = None
    if spec.layout.per_robot_reach:
        table = sensed.table
        reach = slot_reach(table.ids, table.valid, state.radius(spec.config), spec.relay_ranges)
    obs = observe(spec.layout, sensed, out, reach)
    silent = faults.silent_slots(
        sensed.table.ids, sensed.table.robot, state.alive, None if draws is None else draws.lost
    )
    if silent is not None:
        faults.drop_reports(spec.layout, obs, silent)
    return obs


def _record_drops(
    state: SwarmState, dropped: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Add this step's dropped unprotected links to the episode's set: (counts, pair rows)."""
    if dropped.shape[0] == 0:
        return state.new_links_dropped, state.dropped_pairs
    pairs = np.unique(np.concatenate([state.dropped_pairs, dropped]), axis=0)
    added = np.bincount(pairs[:, 0], minlength=state.steps.shape[0]) - np.bincount(
        state.dropped_pairs[:, 0], minlength=state.steps.shape[0]
    )
    return state.new_links_dropped + added, pairs


def _advance(
    state: SwarmState,
    positions: np.ndarray,
    sensed: Sensed,
    potential: np.ndarray,
    lost: LostLinks,
    alive: np.ndarray,
    network: Connectivity,
) -> SwarmState:
    """The state one step on from ``state``: the step's positions, tables, losses and potentials."""
    dropped_count, dropped_pairs = _record_drops(state, lost.dropped)
    return SwarmState(
        positions=positions,
        relay_positions=state.relay_positions,
        link_ids=sensed.table.ids,
        link_phase=sensed.phase,
        link_initial=sensed.initial,
        steps=state.steps + 1,
        links_lost=state.links_lost + lost.protected,
        new_links_dropped=dropped_count,
        dropped_pairs=dropped_pairs,
        potential=potential,
        radii=state.radii,
        alive=alive,
        component_labels=network.labels,
        connectivity_lost=state.connectivity_lost + network.cut,
    )


def splice(state: SwarmState, start: SwarmState, copies: np.ndarray) -> SwarmState:
    """``state`` with the copies ``copies`` replaced by the fresh ``start`` (their auto-reset)."""
    rows = {}
    for f in fields(SwarmState):
        if f.name == "dropped_pairs":
            continue
        value = getattr(state, f.name).copy()
        value[copies] = getattr(start, f.name)
        rows[f.name] = value
    kept = ~np.isin(state.dropped_pairs[:, 0], copies)
    renumbered = start.dropped_pairs.copy()
    renumbered[:, 0] = np.asarray(copies)[renumbered[:, 0]]
    pairs = np.concatenate([state.dropped_pairs[kept], renumbered])
    rows["dropped_pairs"] = pairs[np.lexsort(pairs.T[::-1])] if pairs.size else pairs
    return replace(state, **rows)


def take(state: SwarmState, copies: np.ndarray) -> SwarmState:
    """The copies ``copies`` of ``state``, in that order, as a state of ``len(copies)`` copies."""
    copies = np.asarray(copies, dtype=np.int64)
    rows = {
        f.name: getattr(state, f.name)[copies]
        for f in fields(SwarmState)
        if f.name != "dropped_pairs"
    }
    position = np.full(state.steps.shape[0], -1, np.int64)
    position[copies] = np.arange(copies.shape[0])
    pairs = state.dropped_pairs[np.isin(state.dropped_pairs[:, 0], copies)].copy()
    pairs[:, 0] = position[pairs[:, 0]]
    rows["dropped_pairs"] = pairs[np.lexsort(pairs.T[::-1])] if pairs.size else pairs
    return SwarmState(**rows)


def terminal(
    config: EnvConfig, metrics: dict[str, np.ndarray], speeds: np.ndarray, steps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(terminated, truncated), each (B,) bool."""
    terminated = np.zeros(steps.shape[0], bool)
    if config.terminate_on_collision:
        terminated |= metrics["min_distance"] < config.collision_distance
    if config.terminate_on_convergence:
        terminated |= (speeds < config.convergence_speed).all(axis=-1)
    if config.failure_rate > 0:
        # Every robot failed: no agent is left to act.
        terminated |= metrics["failed_agents"] >= speeds.shape[-1]
    return terminated, steps >= config.max_steps


# -- reset and step -------------------------------------------------------------------------------
def reset(
    spec: Spec,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    *,
    radii: np.ndarray | None = None,
    draws: StepFaults | None = None,
) -> tuple[SwarmState, Outcome]:
    """Initial state and observations from start positions (B, N, 2) and relays (B, R, 2).

    Args:
        spec: the shared spec.
        positions: (B, N, 2) robot start positions (m).
        relay_positions: (B, R, 2) relay positions (m).
        radii: (B, N) per-robot sensing radii (m) drawn by :func:`swarm_env.faults.draw_radii`;
            None: every robot senses to d2.
        draws: the first observation's fault draws (:func:`swarm_env.faults.draw_step` without
            failures); None when no such fault is on.
    """
    config = spec.config
    positions = np.array(positions, dtype=float)
    relay_positions = np.array(relay_positions, dtype=float)
    batch, n = positions.shape[:2]
    if radii is None:
        radii = np.full((batch, n), config.d2)
    radii = np.array(radii, dtype=float)
    radius = radii if config.d2_spread else config.d2
    const = _kernel_constants(spec)
    if const is not None:
        res = kernels.sense_step(
            const, spec.layout, positions, relay_positions,
            radii=radii if config.d2_spread else None,
            noise=None if draws is None else draws.noise,
            lost=None if draws is None else draws.lost,
        )
        sensed, potential = _sensed_of(res), res.potential
    else:
        sensed = sense(config, positions, relay_positions, spec.relay_ranges, None, radius)
        potential = potentials(sensed.table, sensed.band, sensed.protected, config.d1, config.eta)
    zeros_b = np.zeros(batch, np.int64)
    alive = np.ones((batch, n), bool)
    network = connectivity(
        sensed.table, positions, relay_positions, spec.relay_ranges, radius, alive
    )
    state = SwarmState(
        positions=positions,
        relay_positions=relay_positions,
        link_ids=sensed.table.ids,
        link_phase=sensed.phase,
        link_initial=sensed.initial,
        steps=zeros_b,
        links_lost=zeros_b.copy(),
        new_links_dropped=zeros_b.copy(),
        dropped_pairs=np.zeros((0, 3), np.int64),
        potential=potential,
        radii=radii,
        alive=alive,
        component_labels=network.labels,
        connectivity_lost=zeros_b.copy(),
    )
    if const is not None:
        obs = res.obs
        metrics = kernels.ordered_metrics(res.metrics, state.links_lost, state.new_links_dropped)
    else:
        obs = (
            observe_with_faults(spec, state, sensed, draws)
            if config.faults_on
            else observe(spec.layout, sensed)
        )
        metrics = step_metrics(
            sensed.table, sensed.triplets, sensed.band, state.links_lost, state.new_links_dropped
        )
    metrics.update(connectivity_metrics(network, state.connectivity_lost))
    zeros = np.zeros((batch, n))
    outcome = Outcome(
        obs=obs,
        sensed=sensed,
        metrics=metrics,
        rewards=zeros,
        terms={name: zeros for name in config.reward.term_names},
        speeds=zeros,
        terminated=np.zeros(batch, bool),
        truncated=np.zeros(batch, bool),
    )
    return state, outcome


def compiled(spec: Spec) -> bool:
    """Whether :func:`reset` and :func:`step` run the compiled kernel (:mod:`swarm_env.kernels`)
    for this spec, or the numpy stages (numba missing or switched off, or a configuration
    :func:`swarm_env.kernels.supports` leaves out: the connectivity task)."""
    return _kernel_constants(spec) is not None


def _kernel_constants(spec: Spec) -> kernels.Constants | None:
    # kernels.constants is None for what the kernel does not model (kernels.supports).
    if not kernels.enabled():
        return None
    return spec.kernel_constants


def _sensed_of(res: kernels.StepResult) -> Sensed:
    return Sensed(
        table=res.table, phase=res.phase, initial=res.initial, triplets=res.triplets,
        hop=res.hop, band=res.band,
    )


def step(
    spec: Spec,
    state: SwarmState,
    actions: np.ndarray,
    *,
    obs_out: np.ndarray | None = None,
    draws: StepFaults | None = None,
) -> tuple[SwarmState, Outcome]:
    """Advance every copy by one env step.

    Args:
        spec: the shared spec (configuration, relays, layout).
        state: current state.
        actions: (B, N, 2) finite normalised actions (clipped to [-1, 1] here); failed robots'
            are ignored (they stay still).
        obs_out: optional caller-owned (B, N, D) float32 C-contiguous array the observations are
            written into.
        draws: this step's fault draws (:func:`swarm_env.faults.draw_step`); None when no
            per-step fault is on.
    """
    const = _kernel_constants(spec)
    alive, failed = _failures(state.alive, draws)
    if const is not None:
        return _step_compiled(spec, const, state, actions, obs_out, draws, alive, failed)
    config = spec.config
    actions = np.clip(actions, -1.0, 1.0)
    all_alive = bool(alive.all())
    if not all_alive:
        # A failed robot stops at once, the step it fails included.
        actions = np.where(alive[..., None], actions, 0.0)
    velocities = config.max_speed * actions
    positions = transition(config, state.positions, velocities)
    radius = state.radius(config)
    prev_protected = links.protected(state.link_phase, state.link_initial)
    guarded = None
    if config.barrier_guard:
        positions, guarded = guard_step(
            state.positions, positions, state.link_ids, prev_protected,
            state.link_phase, d1=config.d1, eta=config.eta, d2=radius,
        )
    sensed = sense(config, positions, state.relay_positions, spec.relay_ranges, state, radius)
    prev_robot = (state.link_ids >= 0) & (state.link_ids < positions.shape[1])
    lost: LostLinks = lost_links(positions, state.link_ids, prev_robot, prev_protected, radius)
    potential = potentials(sensed.table, sensed.band, sensed.protected, config.d1, config.eta)
    network = connectivity(
        sensed.table, positions, state.relay_positions, spec.relay_ranges, radius, alive,
        state.component_labels, state.link_ids, state.alive,
    )
    new_state = _advance(state, positions, sensed, potential, lost, alive, network)
    metrics = step_metrics(
        sensed.table, sensed.triplets, sensed.band, new_state.links_lost,
        new_state.new_links_dropped, None if all_alive else (~alive).sum(axis=-1),
        None if guarded is None else guarded.sum(axis=-1),
    )
    metrics.update(connectivity_metrics(network, new_state.connectivity_lost))
    rewards, terms = compute_rewards(
        config.reward,
        potential_before=state.potential,
        potential_after=potential,
        protected_lost_per_robot=lost.protected_per_robot,
        actions=actions,
        connectivity_lost=network.cut if config.protect == PROTECT_CONNECTIVITY else None,
    )
    speeds = np.linalg.norm(velocities, axis=-1)
    terminated, truncated = terminal(config, metrics, speeds, new_state.steps)
    outcome = Outcome(
        obs=(
            observe_with_faults(spec, new_state, sensed, draws, obs_out)
            if config.faults_on
            else observe(spec.layout, sensed, obs_out)
        ),
        sensed=sensed,
        metrics=metrics,
        rewards=rewards,
        terms=terms,
        speeds=speeds,
        terminated=terminated,
        truncated=truncated,
        failed=failed,
    )
    return new_state, outcome


def _failures(
    alive: np.ndarray, draws: StepFaults | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """(alive after this step's failures, the robots that failed this step or None)."""
    if draws is None or draws.failing is None:
        return alive, None
    failed = draws.failing & alive
    return alive & ~failed, failed


def mask_failed(outcome: Outcome, alive: np.ndarray) -> Outcome:
    """``outcome`` with the failed robots' observations, rewards and reward terms zeroed
    (``EnvConfig.failed_agents="masked"``); ``alive`` is the (B, N) mask after the step.

    The observations are zeroed in place: they are the step's own array (or the caller's
    buffer); rewards and terms are new arrays.
    """
    if alive.all():
        return outcome
    outcome.obs[~alive] = 0.0
    return replace(
        outcome,
        rewards=np.where(alive, outcome.rewards, 0.0),
        terms={name: np.where(alive, value, 0.0) for name, value in outcome.terms.items()},
    )


def _step_compiled(
    spec: Spec,
    const: kernels.Constants,
    state: SwarmState,
    actions: np.ndarray,
    obs_out: np.ndarray | None,
    draws: StepFaults | None,
    alive: np.ndarray,
    failed: np.ndarray | None,
) -> tuple[SwarmState, Outcome]:
    """:func:`step` by the compiled kernel, transition, guard and faults included (the same state
    and outcome); ``alive`` and ``failed`` are :func:`_failures` of the state and ``draws``."""
    config = spec.config
    all_alive = bool(alive.all())
    res = kernels.sense_step(
        const, spec.layout, state.positions, state.relay_positions,
        (state.link_ids, state.link_phase, state.link_initial, state.potential), actions, obs_out,
        radii=state.radii if config.d2_spread else None,
        alive=None if all_alive else alive,
        noise=None if draws is None else draws.noise,
        lost=None if draws is None else draws.lost,
    )
    speeds = res.speeds
    sensed = _sensed_of(res)
    network = connectivity(
        res.table, res.positions, state.relay_positions, spec.relay_ranges,
        state.radius(config), alive, state.component_labels, state.link_ids, state.alive,
    )
    new_state = _advance(state, res.positions, sensed, res.potential, res.lost, alive, network)
    metrics = kernels.ordered_metrics(
        res.metrics, new_state.links_lost, new_state.new_links_dropped,
        None if all_alive else alive, res.guarded,
    )
    metrics.update(connectivity_metrics(network, new_state.connectivity_lost))
    terminated, truncated = terminal(config, metrics, speeds, new_state.steps)
    outcome = Outcome(
        obs=res.obs,
        sensed=sensed,
        metrics=metrics,
        rewards=res.rewards,
        terms=res.terms,
        speeds=speeds,
        terminated=terminated,
        truncated=truncated,
        failed=failed,
    )
    return new_state, outcome


def team_value(spec: Spec, state: SwarmState) -> np.ndarray:
    """(B,) :func:`swarm_env.rewards.formation_value` of the current state: the losses it
    charges are the protected links lost, or under ``protect="connectivity"`` the pieces cut off
    the network."""
    charged = (
        state.connectivity_lost
        if spec.config.protect == PROTECT_CONNECTIVITY
        else state.links_lost
    )
    return formation_value(spec.config.reward, state.potential, charged)
