"""The Spec: what the ParallelEnv and the batch engine build once from a configuration.

The start rule (:func:`start_scenario`, :func:`start_batch`), the :class:`Spec` that
:func:`make_spec` probes from it (N, the relays, the observation layout, the global state's
:class:`StateLayout`, the compiled step's constants), and the check of ``reset(options=...)``.
:mod:`swarm_env.core` reads them at every reset and step, and re-exports them under their names.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from swarm_env import kernels
from swarm_env.config import EnvConfig, unknown_key_hints
from swarm_env.observations import PHASES, Field, FieldLayout, ObservationLayout
from swarm_env.scenarios import Relay, Scenario, custom_scenario, make_scenario, make_scenarios


# -- starts ---------------------------------------------------------------------------------------
def start_scenario(config: EnvConfig, rng: np.random.Generator) -> Scenario:
    """The configured start: the user's positions and relays, else the named scenario.

    The one start rule of the ParallelEnv and the batch engine, so that copy b of a batch draws
    what a ParallelEnv with the same generator draws.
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


@dataclass(frozen=True)
class Spec:
    """What the ParallelEnv and the batch engine share: agents, relays, layout and spaces."""

    config: EnvConfig
    n_agents: int
    relay_names: tuple[str, ...]
    relay_ranges: np.ndarray  # (R,) relay ranges (m)
    layout: ObservationLayout
    state_layout: StateLayout

    @cached_property
    def kernel_constants(self) -> kernels.Constants | None:
        """What the compiled step reads of this spec (:func:`swarm_env.kernels.constants`),
        built at its first use; None when the kernel does not model the configuration."""
        return kernels.constants(self.config, self.layout, self.relay_ranges, self.n_agents)


def make_spec(config: EnvConfig) -> Spec:
    """Probe the configured start (with a fixed generator) for N and the relays."""
    probe = start_scenario(config, np.random.default_rng(0))
    ranges = np.array([r.range for r in probe.relays], dtype=float)
    ranges.flags.writeable = False
    return Spec(
        config=config,
        n_agents=probe.n_agents,
        relay_names=tuple(r.name for r in probe.relays),
        relay_ranges=ranges,
        layout=make_layout(config, ranges),
        state_layout=StateLayout(
            n_agents=probe.n_agents, n_relays=len(probe.relays), radius_bound=config.max_d2
        ),
    )


def make_layout(config: EnvConfig, relay_ranges: np.ndarray) -> ObservationLayout:
    """The observation layout for a configuration and its relays."""
    bound = max([config.max_d2, *np.asarray(relay_ranges, float).tolist()])
    return ObservationLayout(
        max_neighbors=config.max_neighbors,
        position_bound=bound,
        kind=config.observation,
        # Only drawn radii add the field: the default layout (the kernel's, the checkpoints')
        # keeps its size, and d2 alone gives every reach otherwise.
        per_robot_reach=config.d2_spread > 0,
    )


# -- global state layout --------------------------------------------------------------------------
@dataclass(frozen=True)
class StateLayout(FieldLayout):
    """Layout of the global state (``env.state()``) for N robots and R relays, float32.

    What a centralised critic needs and a robot's observation lacks: every position in the world
    frame, the link memory of every ordered robot pair (the paper's switching instants, kept as
    env state), which robots are working, their sensing radii and the episode clock. Entry
    ``[i, j]`` of a ``link_*`` field is robot i's memory of its link to robot j (all zeros when j
    is not in i's neighbour table; the diagonal is always zero). Read fields by name with
    :meth:`get`, never by slicing with literals.

    Args:
        n_agents: robots N.
        n_relays: relays R.
        radius_bound: the largest sensing radius a robot can have (m): ``EnvConfig.max_d2``.
    """

    FIELD_KIND = "state"
    ARRAY_NAME = "state"

    n_agents: int
    n_relays: int
    radius_bound: float

    @cached_property
    def fields(self) -> tuple[Field, ...]:
        """The fields, in storage order."""
        n, r, n_ph = self.n_agents, self.n_relays, len(PHASES)
        return (
            Field("robot_pos", (n, 2), -math.inf, math.inf,
                  "robot positions q_i in the world frame (m); the world has no walls"),
            Field("relay_pos", (r, 2), -math.inf, math.inf, "static relay positions (m)"),
            Field("link_phase", (n, n, n_ph), 0.0, 1.0,
                  "one-hot phase DISPERSING/CONFINED/NEW of robot i's link to robot j"),
            Field("link_protected", (n, n), 0.0, 1.0,
                  "1 if i's link to j is protected (held since reset or CONFINED)"),
            Field("alive", (n,), 0.0, 1.0, "1 if robot i has not failed (failure_rate)"),
            Field("radius", (n,), 0.0, self.radius_bound,
                  "robot i's sensing radius (m): d2, or its draw under d2_spread"),
            Field("step_fraction", (1,), 0.0, 1.0, "steps since reset / max_steps"),
        )


# -- reset options --------------------------------------------------------------------------------
RESET_OPTIONS: tuple[str, ...] = ("positions",)
"""Keys that ``reset(options=...)`` understands (the ParallelEnv's and the batch engine's)."""


def check_reset_options(options: object) -> dict:
    """``options`` as a dict (None reads as no options); a non-dict is a named error.

    Keys other than :data:`RESET_OPTIONS` are ignored with a warning that names them (and the
    closest valid key): PettingZoo's ``parallel_api_test`` resets with an arbitrary option and
    expects it to be accepted, so an unknown key cannot be an error.
    """
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
    hints = unknown_key_hints(options, RESET_OPTIONS)
    if hints:
        warnings.warn(
            f"ignoring unknown reset option(s): {hints}; valid options: {', '.join(RESET_OPTIONS)}",
            UserWarning,
            stacklevel=3,
        )
    return options
