"""The batch engine: B copies of the environment stepped together on arrays.

Every copy runs through the same :func:`swarm_env.core.reset` / :func:`swarm_env.core.step` as the
ParallelEnv (which is this pipeline at B = 1), so dynamics, geometry, observations, metrics and
rewards exist once; this module only seeds, draws starts, validates actions and auto-resets.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np

from swarm_env import core, faults
from swarm_env.config import (
    ACTIVE_KEY,
    MASKED_AGENTS,
    NO_INFOS,
    TEAM_INFOS,
    EnvConfig,
    make_config,
)
from swarm_env.metrics import graph_metrics
from swarm_env.scenarios import custom_scenario

FINAL_OBS_KEY = "final_obs"
"""``infos`` key of the last observations of the episodes that ended this step."""
FINAL_INFO_KEY = "final_info"
"""``infos`` key of the infos of the step that ended those episodes."""
MASK_PREFIX = "_"
"""Prefix of the (B,) bool mask that goes with ``final_obs`` / ``final_info`` /
``final_state`` (Gymnasium's)."""
FINAL_STATE_KEY = "final_state"
"""``infos`` key of the last global states (:meth:`BatchEnv.state` rows) of the episodes that
ended this step, for a centralised critic's bootstrap."""
ACTION_DIM: int = 2
"""A robot's action: a planar velocity."""

ArraySeed = int | Sequence[int | None] | None


class BatchEnv:
    """``num_envs`` independent copies of the compact-formation environment, on batched arrays.

    ## Description
    The environment of :class:`swarm_env.env.CompactFormationEnv` (see its docstring for the
    task, the observation fields, the reward terms and the metrics), B copies at a time. All copies
    share one configuration, hence the same N robots, R relays and observation layout; each has its
    own generator, start and episode clock.

    ## Spaces
    ``single_observation_space`` / ``single_action_space`` are one robot's spaces (those of the
    ParallelEnv). Observations come as a (B, N, D) float32 array, actions go in as a (B, N, 2)
    array of normalised velocities in [-1, 1] (clipped per component, as in the ParallelEnv, so
    an action's norm reaches sqrt(2) and the step rule counts it; any real dtype; NaN/inf
    rejected).

    ## Returns
    ``reset`` -> ``(obs, infos)``; ``step`` -> ``(obs, rewards, terminated, truncated, infos)``
    with ``rewards`` (B, N) float64 and ``terminated`` / ``truncated`` (B,) bool. ``infos`` is a
    dict of arrays with the ParallelEnv's keys: ``"reward/<term>"`` (B, N), ``"metric/<name>"``
    (B,) for the team metrics and ``"metric/degree"`` (B, N); ``EnvConfig.infos="team"`` keeps
    the team metrics only and ``"none"`` none of these (the auto-reset keys below and ``active``
    stay). With ``failure_rate > 0`` (or ``failed_agents="masked"``), ``infos["active"]`` is the
    (B, N) bool mask of the robots that have not failed; under ``failed_agents="masked"`` their
    ``obs`` rows, rewards and reward terms are zeros, as in the ParallelEnv. Each step's ``obs`` is
    a new array unless the caller passes its own buffer as ``step(actions, out=buffer)``.

    ## Global state
    :meth:`state` gives the (B, S) float32 global state for a centralised critic, row b being
    the ParallelEnv's ``state()`` of copy b (fields by name: ``state_layout.get(state, name)``;
    one row's space: ``single_state_space``).

    ## Auto-reset (Gymnasium's "same-step" mode)
    A copy whose episode ends (terminated or truncated) is reset inside the same ``step``: its row
    of ``obs`` and ``infos`` is already the first of its next episode, while ``rewards``,
    ``terminated`` and ``truncated`` belong to the step that ended the old one. That step's own
    outputs are then under ``infos["final_obs"]`` (a (B,) object array holding the (N, D) final
    observation of each ended copy, ``None`` elsewhere), ``infos["final_info"]`` (the step's
    infos, a dict of (B, ...) arrays) and ``infos["final_state"]`` (the (S,) last global state of
    each ended copy, ``None`` elsewhere), with (B,) bool masks ``infos["_final_obs"]``,
    ``infos["_final_info"]`` and ``infos["_final_state"]``. These six keys appear only on steps
    where some copy ended.

    ## Seeding
    ``reset(seed=s)`` gives copy b the generator ``np.random.default_rng(s + b)`` (a list gives
    copy b ``default_rng(seed[b])``), so copy b replays a ParallelEnv reset with that seed, and
    its auto-resets replay that env's later ``reset()`` calls. Without a seed, each copy keeps
    its generator (independent streams spawned from fresh entropy at construction).

    ## Arguments
    ``BatchEnv(num_envs, config=None, **config_fields)``; see :class:`swarm_env.config.EnvConfig`.
    """

    metadata = {"autoreset_mode": "same_step"}

    def __init__(self, num_envs: int, config: EnvConfig | None = None, **config_fields: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an int, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        if config_fields or config is None:
            self.config = make_config(config, **config_fields)
        else:
            self.config = config
        self.spec = core.make_spec(self.config)
        self.n_agents = self.spec.n_agents
        self.relay_names = self.spec.relay_names
        self.relay_ranges = self.spec.relay_ranges
        self.layout = self.spec.layout
        self.single_observation_space = self.layout.space()
        self.single_action_space = gymnasium.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.state_layout = self.spec.state_layout
        self._rngs = [
            np.random.default_rng(s) for s in np.random.SeedSequence().spawn(self.num_envs)
        ]
        self._state: core.SwarmState | None = None

    @functools.cached_property
    def single_state_space(self) -> gymnasium.spaces.Box:
        """The Box of one row of :meth:`state`, built at first access (its bounds grow as N^2:
        see :attr:`swarm_env.CompactFormationEnv.state_space`)."""
        return self.state_layout.space()

    # -- episode --------------------------------------------------------------------------------
    def reset(
        self, seed: ArraySeed = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reset every copy.

        Args:
            seed: an int ``s`` (copy b uses ``s + b``), one seed per copy (``None`` entries keep
                that copy's generator), or ``None`` (every copy keeps its generator).
            options: ``{"positions": (N, 2) or (B, N, 2)}`` overrides the start positions.

        Returns:
            ``obs`` (B, N, D) float32 and ``infos`` (dict of arrays).
        """
        options = core.check_reset_options(options)
        # Draw from copies, kept only when the reset succeeds: a refused reset (bad options)
        # leaves every generator where it was.
        previous = self._rngs
        self._rngs = [
            copy.deepcopy(rng) if s is None else np.random.default_rng(s)
            for rng, s in zip(previous, self._copy_seeds(seed), strict=True)
        ]
        try:
            return self._reset_all(options)
        except BaseException:
            self._rngs = previous
            raise

    def _reset_all(
        self, options: dict[str, Any] | None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        override = None
        if options and "positions" in options:
            override = np.asarray(options["positions"], dtype=float)
            if override.shape == (self.n_agents, ACTION_DIM):
                override = np.broadcast_to(override, (self.num_envs, *override.shape))
            elif override.shape != (self.num_envs, self.n_agents, ACTION_DIM):
                raise ValueError(
                    f"options['positions'] has shape {override.shape}, expected "
                    f"({self.n_agents}, 2) or ({self.num_envs}, {self.n_agents}, 2)"
                )
        copies = np.arange(self.num_envs)
        self._state, first = self._reset_copies(copies, override)
        return first.obs, self._info_arrays(first, self._state)

    def step(
        self, actions: np.ndarray, *, out: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every copy by ``dt``; copies whose episode ends are reset (see the class doc).

        Args:
            actions: (B, N, 2) normalised velocities.
            out: optional caller-owned C-contiguous (B, N, D) float32 array the observations are
                written into (and returned as ``obs``), so a loop that consumes each observation
                before the next step can skip a fresh allocation; a new array when ``None``.

        Returns:
            ``obs`` (B, N, D) float32, ``rewards`` (B, N), ``terminated`` (B,), ``truncated``
            (B,) and ``infos``.
        """
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        action_array = self._check_actions(actions)
        draws = faults.draw_step(self.config, self._rngs, self.n_agents)
        state, result = core.step(self.spec, self._state, action_array, obs_out=out, draws=draws)
        if self.config.failed_agents == MASKED_AGENTS:
            result = core.mask_failed(result, state.alive)
        obs, infos = result.obs, self._info_arrays(result, state)
        done = result.terminated | result.truncated
        if done.any():
            copies = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_state = np.full(self.num_envs, None, dtype=object)
            ended_states = core.global_state(self.spec, core.take(state, copies))
            for b, rows, row in zip(copies, obs[copies], ended_states, strict=True):
                final_obs[b] = rows
                final_state[b] = row
            final_info = infos
            start, first = self._reset_copies(copies, None)
            state = core.splice(state, start, copies)
            obs[copies] = first.obs  # this step's own array (or the caller's buffer)
            infos = {}
            for key, value in self._info_arrays(first, start).items():
                infos[key] = final_info[key].copy()
                infos[key][copies] = value
            infos[FINAL_OBS_KEY] = final_obs
            infos[MASK_PREFIX + FINAL_OBS_KEY] = done
            infos[FINAL_INFO_KEY] = final_info
            infos[MASK_PREFIX + FINAL_INFO_KEY] = done
            infos[FINAL_STATE_KEY] = final_state
            infos[MASK_PREFIX + FINAL_STATE_KEY] = done
        self._state = state
        return obs, result.rewards, result.terminated, result.truncated, infos

    def state(self) -> np.ndarray:
        """(B, S) float32 global state of every copy, row b in :attr:`single_state_space`.

        Row b is what ``CompactFormationEnv.state()`` returns for copy b (the same layout,
        :attr:`state_layout`); after an auto-reset, the new episode's start (the ended episode's
        last state is in ``infos["final_state"]``).
        """
        if self._state is None:
            raise RuntimeError("call reset() before state()")
        return core.global_state(self.spec, self._state)

    def graph_metrics(self, copy: int) -> dict[str, Any]:
        """The on-demand graph metrics (algebraic connectivity, hops, coverage) of copy ``copy``."""
        if self._state is None:
            raise RuntimeError("call reset() before graph_metrics()")
        if not 0 <= copy < self.num_envs:
            raise IndexError(f"copy must lie in [0, {self.num_envs}), got {copy}")
        s = self._state
        return graph_metrics(
            s.positions[copy], s.relay_positions[copy], self.relay_ranges, self.relay_names,
            s.radii[copy] if self.config.d2_spread else self.config.d2, s.alive[copy],
        )

    @property
    def swarm_state(self) -> core.SwarmState:
        """The current state arrays (B leading); after an auto-reset, the new episodes' starts."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state

    # -- helpers --------------------------------------------------------------------------------
    def _reset_copies(
        self, copies: np.ndarray, override: np.ndarray | None
    ) -> tuple[core.SwarmState, core.Outcome]:
        """Fresh episodes for ``copies``: their starts, then their fault draws, copy by copy."""
        positions, relay_positions = self._starts(copies, override)
        rngs = [self._rngs[b] for b in copies]
        return core.reset(
            self.spec,
            positions,
            relay_positions,
            radii=faults.draw_radii(self.config, rngs, self.n_agents),
            draws=faults.draw_step(self.config, rngs, self.n_agents, failures=False),
        )

    def _info_arrays(self, out: core.Outcome, state: core.SwarmState) -> dict[str, np.ndarray]:
        infos = _info_arrays(out, self.config.infos)
        if self.config.failure_rate > 0 or self.config.failed_agents == MASKED_AGENTS:
            # (B, N) bool, the robots that have not failed: a failed robot's actions are
            # ignored and its rows are a static obstacle's.
            infos[ACTIVE_KEY] = state.alive
        return infos

    def _starts(
        self, copies: np.ndarray, override: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(M, N, 2) robot and (M, R, 2) relay start positions of ``copies``, drawn per copy."""
        r = self.relay_ranges.shape[0]
        # Each copy draws from its own generator, as a ParallelEnv with it would.
        positions, relays = core.start_batch(self.config, [self._rngs[b] for b in copies])
        ranges = np.array([x.range for x in relays], dtype=float)
        if not np.array_equal(ranges, self.relay_ranges):
            raise ValueError(
                f"the scenario has relay ranges {ranges.tolist()}, but every copy must share "
                f"the first one's {self.relay_ranges.tolist()}"
            )
        if override is not None:
            positions = np.stack([custom_scenario(override[b], relays).positions for b in copies])
        relay_positions = np.array([x.position for x in relays], dtype=float).reshape(1, r, 2)
        return positions, np.repeat(relay_positions, copies.shape[0], axis=0)

    def _copy_seeds(self, seed: ArraySeed) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            if seed < 0:
                raise ValueError(f"seed must be a non-negative int, a sequence or None, got {seed}")
            return [int(seed) + b for b in range(self.num_envs)]
        if isinstance(seed, Sequence) and not isinstance(seed, str):
            if len(seed) != self.num_envs:
                raise ValueError(
                    f"seed must hold one entry per copy ({self.num_envs}), got {len(seed)}"
                )
            for s in seed:
                if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer))):
                    raise TypeError(f"seed entries must be ints or None, got {s!r}")
                if s is not None and s < 0:
                    raise ValueError(f"seed entries must be non-negative ints or None, got {s}")
            return [None if s is None else int(s) for s in seed]
        raise TypeError(f"seed must be an int, a sequence of ints or None, got {seed!r}")

    def _check_actions(self, actions: Any) -> np.ndarray:
        a = np.asarray(actions)
        if a.dtype.kind not in "fiu" or a.dtype == np.bool_:
            raise TypeError(f"actions must be a real numeric array, got dtype {a.dtype}")
        expected = (self.num_envs, self.n_agents, ACTION_DIM)
        if a.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {a.shape}")
        a = a.astype(np.float64, copy=False)
        finite = np.isfinite(a).all(axis=-1)
        if not finite.all():
            b, i = np.argwhere(~finite)[0]
            raise ValueError(
                f"actions must be finite, got {a[b, i].tolist()} at copy {b}, robot {i}"
            )
        return a


def _info_arrays(out: core.Outcome, mode: str) -> dict[str, np.ndarray]:
    """The ParallelEnv's per-agent infos as arrays, as ``mode`` (``EnvConfig.infos``) says:
    ``"full"`` reward terms, team metrics and degree; ``"team"`` the team metrics; ``"none"``
    nothing."""
    if mode == NO_INFOS:
        return {}
    infos = {} if mode == TEAM_INFOS else {
        f"reward/{name}": value for name, value in out.terms.items()
    }
    infos.update({f"metric/{name}": value for name, value in out.metrics.items()})
    if mode != TEAM_INFOS:
        infos["metric/degree"] = out.table.degree
    return infos
