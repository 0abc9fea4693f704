"""The compact-formation PettingZoo ParallelEnv: it only orchestrates the pure modules."""

from __future__ import annotations

import copy
import functools
import operator
import weakref
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseWrapper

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

AGENT_PREFIX = "robot_"
RENDER_FPS = 20
ACTION_REPR_THRESHOLD = 8
"""Largest bad action (in elements) printed whole in an error message; longer ones are elided."""


class CompactFormationEnv(ParallelEnv):
    """Compact deployment of a robot swarm (Rodrigues de Campos et al., IMA J. Math. Control Inf.).

    ## Description
    N planar robots with single-integrator dynamics ``q_dot = u`` (eq. 2.1) sense each other
    within ``d2`` and should spread to link length ``d1`` without losing a link (Section 3), then
    close every inter-agent angle to pi/3 so the swarm becomes a triangular lattice (Sections 4–5).
    Static relays (the base station and the human operator of Section 6.1) are not agents; robots
    in their range observe them and they count in the graph metrics.

    ## Action space
    ``Box(-1, 1, (2,), float32)`` per robot: a velocity, scaled by ``max_speed`` (m/s) and held for
    ``dt`` (s). Components outside [-1, 1] are clipped; float64 and integer arrays are accepted.
    Clipping is per component, so a diagonal action has norm sqrt(2) and a robot moves up to
    ``sqrt(2) * max_speed * dt`` per step; the step rule (``EnvConfig.enforce_step_rule``)
    bounds that, not the unit step.
    A robot missing from the action dict stays still (zero velocity). An unknown agent, a wrong
    shape, a non-numeric value, NaN or inf raise ``ValueError``/``TypeError`` before any state
    changes.

    ## Observation space
    A flat ``float32`` ``Box`` per robot, laid out by :attr:`layout`
    (:class:`swarm_env.observations.ObservationLayout`); read fields by name with
    ``env.layout.get(obs, name)``. ``observation="two_hop"`` (the default, what the paper's
    sequential law reads) gives, with ``K = max_neighbors`` slots, closest first:

    | field | shape | meaning |
    |---|---|---|
    | ``nbr_rel_pos`` | (K, 2) | ``q_j - q_i`` of the neighbour in slot s (m) |
    | ``nbr_valid`` | (K,) | slot holds a neighbour |
    | ``nbr_is_relay`` | (K,) | the neighbour is a relay |
    | ``nbr_phase`` | (K, 3) | one-hot link phase DISPERSING / CONFINED / NEW |
    | ``nbr_pair_linked`` | (K, K) | robot neighbours s and t are linked to each other |
    | ``nbr_pair_phase`` | (K, K, 3) | one-hot phase of link s-t, as neighbour s reports it |
    | ``hop_rel_pos`` | (K, K, 2) | ``q_k - q_j``: neighbour s's t-th neighbour k (m) |
    | ``hop_valid`` | (K, K) | neighbour s reports a node in its slot t |
    | ``hop_is_self`` | (K, K) | that node is this robot |
    | ``hop_is_relay`` | (K, K) | that node is a relay |
    | ``hop_is_my_neighbor`` | (K, K) | that node (not self) is linked to this robot |
    | ``hop_theta`` | (K, K) | signed ``theta_ijk`` measured at j, CCW positive (rad) |
    | ``hop_phase`` | (K, K, 3) | one-hot phase of link j-k |
    | ``hop_my_phase`` | (K, K, 3) | one-hot phase of this robot's own link to k |
    | ``nbr_reach`` | (K,) | link reach ``min(r_i, r_j)`` (m); under ``d2_spread > 0`` only |

    The ``hop_*`` fields are one communication hop: what each robot neighbour measures of its own
    neighbourhood (relays report nothing). ``observation="local"`` (96 floats at K = 8, sized for
    learners) keeps ``nbr_rel_pos``, ``nbr_valid``, ``nbr_is_relay`` and ``nbr_phase`` and adds
    per slot ``nbr_protected`` (the link is protected, see Metrics), ``nbr_shared`` (this robot's
    robot neighbours that neighbour s is linked to) and what neighbour s reports of itself:
    ``nbr_degree``, ``nbr_band_links`` and ``nbr_band_triangles`` (and ``nbr_reach`` last, under
    ``d2_spread > 0``). ``nbr_reach`` is laid out last; robot j's radius travels in its one-hop
    report, so j's entry reads 0 when that report is lost or j has failed, and a relay's entry is
    its range. Without per-robot radii every link's reach is ``d2`` and the layout has no
    ``nbr_reach``, so the default sizes (1144 and 96 floats at K = 8) and the compiled kernel's
    layout are unchanged. Link phases are the per-link
    memory of the paper's hybrid controller (the switching instants t*_ij, t**_ij of Section 3.2;
    triplet (i, j, k) has passed t*_ijk when links j-i and j-k are both CONFINED); the
    environment keeps it as state so every policy acts on its observation alone. Empty entries
    are zeros.

    ## Rewards
    Potential-based shaping of a formation value Phi whose best formation is the compact
    lattice (:mod:`swarm_env.rewards`, ``docs/reward.md``): a robot earns the change of its
    weighted potentials ``band_links`` (+1 per link in psi's band (d1 - eta, d1 + eta)),
    ``spacing`` (finite gamma and psi) and ``angle`` (gaps between angularly adjacent
    neighbours towards pi/3), minus ``links_lost`` per protected link lost (per
    ``connectivity_lost`` event under ``protect="connectivity"``, the task where links may break
    while the network stays connected) and ``effort``, each blended with the team mean by
    ``reward.team_ratio``. ``reward.mode="state"`` pays the
    potentials themselves every step instead. Each weighted term is reported as
    ``infos[agent]["reward/<term>"]``; :meth:`formation_value` gives the team's Phi.

    ## Metrics
    ``infos[agent]["metric/<name>"]`` carries the per-step team metrics of
    :data:`swarm_env.metrics.TEAM_METRICS` plus the robot's own ``degree``: the paper's goal
    (``band_links``, ``compactness`` = band_links / a(N) with Harborth's a(N), ``in_G``,
    ``fraction_in_band_triangle``, ``triangle_angle_error_deg``), links (``links_lost``:
    protected links, those held since reset or CONFINED, that broke; ``new_links_dropped``: NEW
    links that appeared and broke, once per pair), connectivity (``components`` of the working
    robots and relays; ``relays_reachable``, the share of relays connected to a working robot;
    ``connectivity_lost``, events since reset in which a robot, a group of robots or a reachable
    relay was cut off from the rest) and the rest; :meth:`metrics` adds the graph
    metrics (algebraic connectivity, connectivity, hops from the base, coverage).
    ``infos="team"`` (:class:`swarm_env.config.EnvConfig`) keeps the team metrics only, as flat
    ``metric/<name>`` floats in one dict that is every live robot's entry (the same object, built
    once per step: read it, do not mutate it); ``infos="none"`` gives every live robot an empty
    dict. Both skip building the per-robot dicts; rewards and :meth:`metrics` are unchanged.

    ## State
    :meth:`state` is a flat ``float32`` vector in :attr:`state_space` for centralised critics,
    laid out by :attr:`state_layout` (:class:`swarm_env.core.StateLayout`); read fields by name
    with ``env.state_layout.get(state, name)``. With N robots and R relays (4 N^2 + 4 N + 2 R + 1
    floats: 81 at N = 4 without relays, 85 for Case 1's four robots and two relays, 225 at
    N = 7):

    | field | shape | bounds | meaning |
    |---|---|---|---|
    | ``robot_pos`` | (N, 2) | unbounded | robot positions q_i, world frame (m) |
    | ``relay_pos`` | (R, 2) | unbounded | static relay positions (m) |
    | ``link_phase`` | (N, N, 3) | [0, 1] | one-hot phase DISPERSING / CONFINED / NEW of link i-j |
    | ``link_protected`` | (N, N) | [0, 1] | link i-j is protected (held since reset or CONFINED) |
    | ``alive`` | (N,) | [0, 1] | robot i has not failed |
    | ``radius`` | (N,) | [0, d2 (1 + d2_spread)] | robot i's sensing radius (m) |
    | ``step_fraction`` | (1,) | [0, 1] | steps since reset / ``max_steps`` |

    Entry [i, j] of a ``link_*`` field is robot i's memory of its link to robot j, the link
    memory the observations' phases come from; it is zero when j is not in i's neighbour table
    (out of range, or beyond its ``max_neighbors`` slots) and on the diagonal. Every link in the
    table has exactly one phase, so a row of ``link_phase`` sums to i's robot links. The world
    has no walls, so positions are unbounded. After a failure the failed robot's row stays (it
    is still sensed); ``alive`` says it no longer acts.

    ## Starting state
    The configured scenario (:mod:`swarm_env.scenarios`): the paper's Cases 1–5, ``random_cluster``,
    ``chain``, ``star``, or user-given positions; generated ones draw from the env's generator.

    ## Faults
    All off by default (:class:`swarm_env.config.EnvConfig` documents units and ranges):
    ``position_noise_std`` adds Gaussian noise to every observed relative position, the
    neighbours' reports included (angles are measured from the noisy vectors); ``d2_spread``
    draws each robot's sensing radius at reset, a link needing both robots in range;
    ``failure_rate`` makes robots fail: a failing robot stops, reports ``terminated`` once and
    leaves ``agents``, staying in the world as a static obstacle that sends no reports (an
    action given for it is checked, then ignored; ``metric/failed_agents`` counts them).
    ``failed_agents="masked"`` keeps the agent set fixed for wrappers that need it: a failed
    robot stays in ``agents`` until the episode ends with zero observation and reward,
    terminations False until then, and ``infos[agent]["active"]`` False;
    ``message_loss`` drops each neighbour's one-hop report with that probability per step.
    Every draw comes from the env's generator, so seeded episodes replay exactly.

    ## Episode end
    Truncation after ``max_steps``. Optional termination on collision (two robots closer than
    ``collision_distance``) or on convergence (every commanded speed below ``convergence_speed``),
    both off by default, and termination once every robot has failed. The agents list empties
    when the episode ends.

    ## Arguments
    ``CompactFormationEnv(config=None, render_mode=None, **config_fields)``; see
    :class:`swarm_env.config.EnvConfig` for every field, its unit and default.

    ## Version history
    * v0: initial release.
    """

    metadata = {
        "name": "compact_formation_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self, config: EnvConfig | None = None, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        self.config = make_config(config, **kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._rng = np.random.default_rng()
        self.spec = core.make_spec(self.config)
        self.n_agents = self.spec.n_agents
        self.relay_names = self.spec.relay_names
        self.relay_ranges = self.spec.relay_ranges
        self.possible_agents = [f"{AGENT_PREFIX}{i}" for i in range(self.n_agents)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.layout = self.spec.layout
        self._observation_space = self.layout.space()
        self._action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        # PettingZoo's conventional dicts, holding the very objects the methods return.
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._observation_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._action_space)
        self.state_layout = self.spec.state_layout
        self._state: core.SwarmState | None = None
        self._outcome: core.Outcome | None = None
        self._human_figure: Any = None

    # -- spaces ---------------------------------------------------------------------------------
    @functools.cached_property
    def state_space(self) -> gymnasium.spaces.Box:
        """The Box of :meth:`state` (4 N^2 + 4 N + 2 R + 1 floats), built at first access: its
        bounds alone take 3 GiB at N = 10 000 and 112 GiB at N = 100 000, which an env that never
        reads the state should not pay at construction."""
        return self.state_layout.space()

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The observation space of ``agent`` (built once: the same object every call)."""
        self._check_agent(agent)
        return self._observation_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """The action space of ``agent`` (built once: the same object every call)."""
        self._check_agent(agent)
        return self._action_space

    # -- episode --------------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode.

        Args:
            seed: reseeds the env's generator (the only source of randomness).
            options: ``{"positions": (N, 2)}`` overrides the start positions for this episode.
        """
        options = core.check_reset_options(options)
        if seed is not None and (
            isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0
        ):
            raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
        # Draw from a copy, kept only when the reset succeeds: a refused reset (bad options)
        # leaves the generator where it was.
        rng = copy.deepcopy(self._rng) if seed is None else np.random.default_rng(seed)
        scenario = core.start_scenario(self.config, rng)
        positions = scenario.positions
        if options and "positions" in options:
            positions = custom_scenario(options["positions"], scenario.relays).positions
            if positions.shape != (self.n_agents, 2):
                raise ValueError(
                    f"options['positions'] has shape {positions.shape}, "
                    f"expected ({self.n_agents}, 2)"
                )
        relay_positions = np.array([r.position for r in scenario.relays], float).reshape(1, -1, 2)
        rngs = [rng]
        self._state, self._outcome = core.reset(
            self.spec,
            positions[None],
            relay_positions,
            radii=faults.draw_radii(self.config, rngs, self.n_agents),
            draws=faults.draw_step(self.config, rngs, self.n_agents, failures=False),
        )
        self._rng = rng
        self.agents = list(self.possible_agents)
        return self._obs_dict(), self._infos()

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Apply one velocity per robot for ``dt``; see the class docstring for the conventions."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode has ended; call reset()")
        action_array = self._action_array(actions)
        draws = faults.draw_step(self.config, [self._rng], self.n_agents)
        self._state, out = core.step(self.spec, self._state, action_array, draws=draws)
        if self._masked:
            out = core.mask_failed(out, self._state.alive)
        self._outcome = out
        terminated, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        rewards = dict(zip(self.agents, self._live_values(out.rewards[0]), strict=True))
        terminations = dict.fromkeys(self.agents, terminated)
        truncations = dict.fromkeys(self.agents, truncated)
        obs, infos = self._obs_dict(), self._infos()
        if terminated or truncated:
            self.agents = []
        elif out.failed is not None and out.failed.any() and not self._masked:
            # Robots that failed this step report it once, then leave the episode.
            for i in np.flatnonzero(out.failed[0]):
                terminations[self.possible_agents[i]] = True
            alive = self._state.alive[0]
            self.agents = [a for a in self.agents if alive[self._index[a]]]
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Global state for centralised critics, (S,) float32 in :attr:`state_space`.

        Laid out by :attr:`state_layout` (:class:`swarm_env.core.StateLayout`; see the class
        docstring's table); read fields by name with ``env.state_layout.get(state, name)``.
        """
        if self._state is None:
            raise RuntimeError("call reset() before state()")
        return core.global_state(self.spec, self._state)[0]

    def metrics(self) -> dict[str, Any]:
        """All metrics of the current state: the per-step ones and the graph ones (on demand)."""
        if self._outcome is None or self._state is None:
            raise RuntimeError("call reset() before metrics()")
        out = {name: value[0].item() for name, value in self._outcome.metrics.items()}
        out.update(
            graph_metrics(
                self._state.positions[0],
                self._state.relay_positions[0],
                self.relay_ranges,
                self.relay_names,
                self._state.radius(self.config)[0] if self.config.d2_spread else self.config.d2,
                self._state.alive[0],
            )
        )
        return out

    def formation_value(self) -> float:
        """The team's value of the current formation under the configured reward.

        Shaped reward (the default): the potential Phi, so an episode's undiscounted return is
        Phi(final) - Phi(start) less the effort spent. State reward: what the team earns per step
        at rest here. See :func:`swarm_env.rewards.formation_value`.
        """
        if self._state is None:
            raise RuntimeError("call reset() before formation_value()")
        return float(core.team_value(self.spec, self._state)[0])

    @property
    def swarm_state(self) -> core.SwarmState:
        """The current state arrays (for rendering, evaluation and tests; not for policies)."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state

    # -- rendering ------------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """An RGB frame (``rgb_array``) or a window update (``human``), drawn from the state."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; returning None")
            return None
        from swarm_env import render as rendering

        st = self.swarm_state
        frame = rendering.frame_from_state(
            st.positions[0],
            st.relay_positions[0],
            self.relay_ranges,
            self.relay_names,
            self.config.d1,
            self.config.d2,
            eta=self.config.eta,
            title=f"step {int(st.steps[0])}",
        )
        if self.render_mode == "rgb_array":
            return rendering.render_rgb(frame)
        first = self._human_figure is None
        self._human_figure = rendering.show(frame, self._human_figure, fps=RENDER_FPS)
        if first:
            # pyplot keeps every open figure alive: free this env's window with the env too.
            self._figure_finalizer = weakref.finalize(self, rendering.close, self._human_figure)
        return None

    def close(self) -> None:
        """Release the human-mode window, if any."""
        if self._human_figure is not None:
            from swarm_env import render as rendering

            rendering.close(self._human_figure)
            self._human_figure = None
            self._figure_finalizer.detach()

    # -- helpers --------------------------------------------------------------------------------
    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise KeyError(
                f"unknown agent {agent!r}; agents are {AGENT_PREFIX}0 .. "
                f"{AGENT_PREFIX}{self.n_agents - 1}"
            )

    def _action_array(self, actions: dict[str, Any]) -> np.ndarray:
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        out = np.zeros((1, self.n_agents, 2))
        if self._fill_valid_actions(actions, out):
            return out
        for agent, action in actions.items():
            value = self.check_action(agent, action)
            out[0, self._index[agent]] = value
        return out

    def check_action(self, agent: Any, action: Any) -> np.ndarray:
        """One agent's action as a float64 (2,) array, or the named error ``step`` would raise.

        The AEC version calls it as each action is given, so a bad one is refused at once and
        can be retried.
        """
        if agent not in self._index:
            raise ValueError(
                f"actions has a key for unknown agent {agent!r}; expected keys among the live "
                f"agents {', '.join(self.agents)}"
            )
        try:
            a = np.asarray(action)
        except (ValueError, TypeError, RuntimeError) as exc:
            # Ragged lists, and tensors numpy cannot read (bfloat16, requiring grad).
            raise ValueError(
                f"actions[{agent!r}] must be a real numeric array of shape (2,), got "
                f"{action!r} ({exc})"
            ) from None
        if a.dtype.kind not in "fiu" or a.dtype == np.bool_:
            raise TypeError(
                f"actions[{agent!r}] must be a real numeric array of shape (2,), got dtype "
                f"{a.dtype} ({action!r})"
            )
        if a.shape != (2,):
            raise ValueError(
                f"actions[{agent!r}] must have shape (2,), got shape {a.shape} "
                f"({np.array2string(a, threshold=ACTION_REPR_THRESHOLD)})"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"actions[{agent!r}] must be finite, got {a.tolist()}")
        return a.astype(np.float64)

    def _fill_valid_actions(self, actions: dict[str, Any], out: np.ndarray) -> bool:
        """Write ``actions`` into ``out`` at once when they are certainly valid, else False.

        The fast path of :meth:`_action_array`: arrays of one numeric dtype, shape (2,) and
        finite, for known agents. Anything else takes the per-agent checks, which raise the
        named errors; both paths store the same float64 values.
        """
        values = list(actions.values())
        if not values or set(map(type, values)) != _PLAIN_ARRAY or (
            len(set(map(_dtype_of, values))) != 1
        ):
            return False
        kind = values[0].dtype.kind
        if kind not in "fiu":
            return False
        try:
            # np.array builds the (N, 2) block 3x faster than np.stack; a ragged set raises.
            stacked = np.array(values)
        except ValueError:
            return False
        if stacked.shape != (len(values), 2) or (
            kind == "f" and not np.logical_and.reduce(np.isfinite(stacked), axis=None)
        ):
            return False
        agents = list(actions)
        if agents == self.possible_agents:
            # Every agent, in order (the usual dict): the rows are the block itself.
            out[0] = stacked
            return True
        try:
            rows = [self._index[agent] for agent in agents]
        except KeyError:
            return False
        out[0, rows] = stacked
        return True

    def _live_rows(self) -> list[int] | None:
        """Rows of the live agents, or None when every agent is live (rows in order)."""
        if len(self.agents) == self.n_agents:
            return None
        return [self._index[agent] for agent in self.agents]

    def _live_values(self, values: np.ndarray) -> list:
        """``values`` (N,) of the live agents, in ``self.agents`` order, as Python scalars."""
        rows = self._live_rows()
        return values.tolist() if rows is None else values[rows].tolist()

    def _obs_dict(self) -> dict[str, np.ndarray]:
        obs = self._outcome.obs[0]
        rows = self._live_rows()
        if rows is None:
            return dict(zip(self.agents, obs, strict=True))
        return {agent: obs[i] for agent, i in zip(self.agents, rows, strict=True)}

    def _infos(self) -> dict[str, dict[str, Any]]:
        """Each live robot's info dict, as ``config.infos`` says (:attr:`EnvConfig.infos`).

        ``"full"``: its reward terms, the team metrics, its degree. The team metrics are read
        once per step into a template that every robot's dict is a copy of (a C-level copy of
        references: the values are shared, not rebuilt per robot); only the robot's own entries
        are then set. ``"team"``: one dict of the team metrics, the same object for every robot.
        ``"none"``: an empty dict per robot. Under ``failed_agents="masked"`` each dict also
        holds ``"active"`` (``"team"`` then shares one dict per value of it).
        """
        out = self._outcome
        # Under failed_agents="masked" every agent is live until the episode ends.
        active = self._state.alive[0].tolist() if self._masked else None
        if self.config.infos == NO_INFOS:
            if active is None:
                return {agent: {} for agent in self.agents}
            pairs = zip(self.agents, active, strict=True)
            return {agent: {ACTIVE_KEY: alive} for agent, alive in pairs}
        if self.config.infos == TEAM_INFOS:
            # One dict, shared by every robot's entry: the team metrics are read once.
            team = _team_metrics(out.metrics)
            if active is None:
                return dict.fromkeys(self.agents, team)
            shared = {alive: {**team, ACTIVE_KEY: alive} for alive in (True, False)}
            return {agent: shared[alive] for agent, alive in zip(self.agents, active, strict=True)}
        term_keys = self._term_keys
        template = dict.fromkeys(term_keys)
        template.update(_team_metrics(out.metrics))
        own_keys = term_keys + (DEGREE_KEY,)
        # Each robot's own values, one tuple per robot: its reward terms, degree (and "active").
        columns = [v[0].tolist() for v in out.terms.values()]
        columns.append(out.table.degree[0].tolist())
        template[DEGREE_KEY] = None
        if active is not None:
            template[ACTIVE_KEY] = None
            own_keys += (ACTIVE_KEY,)
            columns.append(active)
        own = list(zip(*columns, strict=True))
        live = self._live_rows()
        if live is not None:
            own = [own[i] for i in live]
        infos = {}
        for agent, values in zip(self.agents, own, strict=True):
            info = template.copy()
            info.update(zip(own_keys, values, strict=True))
            infos[agent] = info
        return infos

    @property
    def _masked(self) -> bool:
        return self.config.failed_agents == MASKED_AGENTS

    @property
    def _term_keys(self) -> tuple[str, ...]:
        return _term_keys(self.config.reward.term_names)


DEGREE_KEY = "metric/degree"
"""``infos`` key of the robot's own degree (robot neighbours within d2)."""
_PLAIN_ARRAY = {np.ndarray}
"""The one type of the actions :meth:`CompactFormationEnv._fill_valid_actions` takes at once."""
_dtype_of = operator.attrgetter("dtype")


@functools.lru_cache(maxsize=64)
def _term_keys(names: tuple[str, ...]) -> tuple[str, ...]:
    """``reward/<term>`` keys, built once per set of terms."""
    return tuple(f"reward/{name}" for name in names)


@functools.lru_cache(maxsize=64)
def _metric_keys(names: tuple[str, ...]) -> tuple[str, ...]:
    """``metric/<name>`` keys, built once per set of metrics."""
    return tuple(f"metric/{name}" for name in names)


def _team_metrics(metrics: dict[str, np.ndarray]) -> dict[str, Any]:
    """The team metrics of copy 0 as flat ``metric/<name>`` Python scalars, in their order."""
    return dict(
        zip(_metric_keys(tuple(metrics)), [v.item(0) for v in metrics.values()], strict=True)
    )


def parallel_env(render_mode: str | None = None, **config: Any) -> CompactFormationEnv:
    """The ParallelEnv: ``swarm_env.parallel_env(scenario="paper_case_1", d2=1.1, ...)``."""
    return CompactFormationEnv(render_mode=render_mode, **config)


def env(render_mode: str | None = None, **config: Any) -> Any:
    """The AEC version, through PettingZoo's ``parallel_to_aec`` converter, with each action
    checked as it is given (:meth:`CompactFormationEnv.check_action`): PettingZoo's converter
    stores actions until the last agent's, so a bad first action would surface only there and
    leave the cycle stuck."""
    from pettingzoo.utils.conversions import parallel_to_aec

    par = parallel_env(render_mode=render_mode, **config)
    return CheckedAEC(parallel_to_aec(par), par)


class CheckedAEC(BaseWrapper):
    """The AEC env of :func:`env`: PettingZoo's converter, checking each action as it is given.

    A module-level class, so that the AEC env pickles (a class defined inside :func:`env`
    could not be found by name when unpickling).

    Args:
        aec: ``parallel_to_aec(parallel)``.
        parallel: the ParallelEnv it converts.
    """

    def __init__(self, aec: Any, parallel: CompactFormationEnv) -> None:
        super().__init__(aec)
        self._parallel = parallel
        # The ParallelEnv's dicts themselves: PettingZoo's converter rebuilds them per read,
        # with a deprecation warning.
        self.observation_spaces = parallel.observation_spaces
        self.action_spaces = parallel.action_spaces

    def step(self, action: Any) -> None:
        """Check the selected agent's action (unless it is done), then step."""
        agent = self.agent_selection
        if action is not None and not (self.terminations[agent] or self.truncations[agent]):
            self._parallel.check_action(agent, action)
        super().step(action)
