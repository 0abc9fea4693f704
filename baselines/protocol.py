"""The controller protocol, the observation reader the scripted controllers share, the registry.

A controller is anything callable as ``actions = controller(observations)`` on the env's
observation dict (agent -> flat float32 vector), returning an action in ``[-1, 1]^2`` per agent;
``reset(seed)`` is optional for plain callables (a learned policy) and mandatory for the scripted
ones here. Scripted controllers act on observations only: they are built from the env's public
``env.layout`` (where each field sits) and ``env.config`` (radii and ``max_speed``), never from its
state, and they read fields by name through :class:`swarm_env.observations.ObservationLayout`.
The compactness laws (``sequential``, ``sequential-variable``, ``extended``, ``lattice``) read the
two-hop fields and refuse, at construction, a layout of another kind (``observation="local"``);
``dispersion``, ``bishop``, ``zero`` and ``random`` read the neighbour slots only and work on
every kind.

Inside, every scripted controller stacks the agents' observations to ``(N, D)``, computes one
velocity per robot in m/s fully vectorised over robots, slots and triplets, and converts it to an
action with :func:`velocities_to_actions`: divide by ``max_speed`` and scale any vector of norm
above 1 back to norm 1. That saturation keeps the commanded direction (the env's own clip is per
component, which would bend the vector); the env then moves each robot by at most
``max_speed * dt`` per step.

Per-robot radii (``EnvConfig.d2_spread > 0``): the layout then carries each slot's link reach
``min(r_i, r_j)`` (``nbr_reach``), :func:`decode_reach` is its one decoder (``config.d2`` without
the field), and :meth:`ObservationController.act` passes every scripted law's velocities through
:func:`guard_reach`, so no held link grows past its own reach whatever the law's barrier assumes.
Without the field nothing changes.
"""

from __future__ import annotations

import importlib
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from swarm_env import links
from swarm_env.config import EnvConfig
from swarm_env.observations import PHASES, REACH_FIELD, ObservationLayout

BUILTIN_MODULES: tuple[str, ...] = (
    "baselines.simple",
    "baselines.dispersion",
    "baselines.sequential",
    "baselines.extended",
    "baselines.lattice",
    "baselines.connected",
    "baselines.bishop",
)
"""Modules whose import registers the built-in controllers."""


@runtime_checkable
class Controller(Protocol):
    """What the rollout loop (and any evaluation) calls."""

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One action per agent of ``observations``: float32 arrays of shape (2,) in [-1, 1]."""
        ...

    def reset(self, seed: int | None = None) -> None:
        """Forget any internal state; reseed any generator with ``seed``."""
        ...


def velocities_to_actions(velocities: np.ndarray, max_speed: float) -> np.ndarray:
    """Normalised actions from velocities, with direction-preserving saturation.

    Args:
        velocities: (N, 2) velocities (m/s), finite.
        max_speed: speed (m/s) of an action of norm 1, ``> 0``.

    Returns:
        (N, 2) float32 actions ``v / max_speed``, each vector of norm above 1 scaled back to norm
        1 (its direction kept), so every component lies in [-1, 1].
    """
    v = np.asarray(velocities, dtype=np.float64)
    if v.ndim != 2 or v.shape[-1] != 2:
        raise ValueError(f"velocities must have shape (N, 2), got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"velocities must be finite, got {v[~np.isfinite(v).all(axis=1)]!r}")
    if not max_speed > 0:
        raise ValueError(f"max_speed must be > 0 m/s, got {max_speed!r}")
    a = v / max_speed
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    a = np.where(norm > 1.0, a / np.maximum(norm, 1.0), a)
    # float32 rounding of a norm-1 vector can exceed 1 by an ulp; the action box is closed.
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def decode_phase(one_hot: np.ndarray) -> np.ndarray:
    """int8 link phases (:mod:`swarm_env.links`) from the observation's one-hot columns.

    Args:
        one_hot: (..., len(PHASES)) one-hot in the column order of
            :data:`swarm_env.observations.PHASES`; all zeros means ``NONE``.
    """
    codes = np.asarray(PHASES, dtype=np.int8)
    hot = np.asarray(one_hot) > 0.5
    return np.where(hot.any(axis=-1), codes[np.argmax(hot, axis=-1)], links.NONE).astype(np.int8)


def positive(name: str, value: float, unit: str | None = None) -> float:
    """``value`` as a float, or a ValueError naming ``name`` (and its ``unit``) unless it is a
    finite real number above 0 (a bool is refused): the check of every gain, scale and radius."""
    is_real = isinstance(value, (int, float, np.integer, np.floating))
    if isinstance(value, bool) or not (is_real and math.isfinite(value) and value > 0):
        units = f" ({unit})" if unit else ""
        raise ValueError(f"{name} must be a finite number > 0{units}, got {value!r}")
    return float(value)


TWO_HOP_KIND: str = "two_hop"
"""The observation kind that carries the two-hop fields (``nbr_pair_*``, ``hop_*``)."""


@dataclass(frozen=True)
class NeighbourView:
    """The neighbour-slot fields every observation kind carries, for N robots and K slots.

    Relative positions are float64 copies of the float32 observation (m); flags are bools; phases
    are int8 codes (``NONE`` wherever the slot is empty or a relay).
    """

    nbr_rel: np.ndarray  # (N, K, 2) q_j - q_i of neighbour slot s (m)
    nbr_robot: np.ndarray  # (N, K) bool, slot holds a robot (relay links are not controlled)
    nbr_phase: np.ndarray  # (N, K) int8 phase of link i-j


@dataclass(frozen=True)
class ObsView(NeighbourView):
    """:class:`NeighbourView` plus the two-hop fields the compactness laws read."""

    pair_phase: np.ndarray  # (N, K, K) int8 phase of link s-t as neighbour s has it
    hop_rel: np.ndarray  # (N, K, K, 2) q_k - q_j, k the t-th neighbour of neighbour s (m)
    hop_robot: np.ndarray  # (N, K, K) bool, k is a robot other than this one, j a robot
    hop_theta: np.ndarray  # (N, K, K) signed theta_ijk measured at j (rad)
    hop_phase: np.ndarray  # (N, K, K) int8 phase of link j-k
    hop_my_phase: np.ndarray  # (N, K, K) int8 phase of this robot's link i-k (NONE if none)


def slot_kinds(layout: ObservationLayout, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(robot, relay): (..., K) bool masks of the neighbour slots holding a robot or a relay."""
    valid = layout.get(obs, "nbr_valid") > 0.5
    relay = layout.get(obs, "nbr_is_relay") > 0.5
    return valid & ~relay, valid & relay


MIN_DISTANCE: float = 1e-12
"""Guards a division by a distance or a speed that may be zero."""


REACH_RESERVE: float = 0.005
"""Distance (m) that :func:`guard_reach` keeps each held link below its reach: it covers the
second-order growth of a link whose two ends both move sideways by ``max_speed * dt`` in a step
(0.2 mm at the defaults) and the float32 rounding of the observation, with room to spare."""


def unreported_reach(config: EnvConfig) -> float:
    """Reach (m) a robot assumes for a link whose partner's radius it has not heard (a lost
    report, a failed robot): the smallest radius a draw can give, ``d2 * (1 - d2_spread)``."""
    return config.d2 * (1.0 - config.d2_spread)


def decode_reach(layout: ObservationLayout, obs: np.ndarray, config: EnvConfig) -> np.ndarray:
    """(..., K) float64 reach (m) of each neighbour slot's link, the one decoder of it.

    With the layout's ``nbr_reach`` field (``EnvConfig.d2_spread > 0``) its entries, a robot slot
    that reads 0 (its report did not arrive) taking :func:`unreported_reach`; without it, the
    shared sensing radius ``config.d2`` in every slot (relay slots included: the laws do not
    steer relay links by their range). The laws' barrier margins and :func:`guard_reach` read it
    in place of ``config.d2``.
    """
    robot, _ = slot_kinds(layout, obs)
    if REACH_FIELD not in layout.slices:
        return np.full(robot.shape, float(config.d2))
    reach = layout.get(obs, REACH_FIELD).astype(np.float64)
    return np.where(robot & (reach <= 0.0), unreported_reach(config), reach)


def guard_reach(
    velocity: np.ndarray,
    rel: np.ndarray,
    held: np.ndarray,
    reach: np.ndarray,
    dt: float,
    reserve: float = REACH_RESERVE,
) -> np.ndarray:
    """``velocity`` bent so that no held link grows past ``reach - reserve`` in the step ``dt``.

    Each end of a link may lengthen it by at most half its margin ``reach - reserve - r`` per
    step, so the two ends together keep it inside whatever the other does (both run the guard).
    Per held slot, an outward radial component above that share is removed (the rest of the
    velocity kept); a robot that still exceeds some share after the pass (two links pulling
    opposite ways) has its velocity scaled down until none does. Scaling a velocity down keeps
    the bound, so the actions' saturation cannot undo it.

    Args:
        velocity: (N, 2) velocities (m/s).
        rel: (N, K, 2) relative positions of the neighbour slots (m).
        held: (N, K) bool, the slot's link must be kept.
        reach: (N, K) reach of each slot's link (m) (:func:`decode_reach`).
        dt: the env step (s).
        reserve: distance kept below the reach (m).
    """
    v = np.array(velocity, dtype=np.float64)
    r = np.linalg.norm(rel, axis=-1)
    unit = rel / np.maximum(r, MIN_DISTANCE)[..., None]  # (N, K, 2) towards the neighbour
    allowed = np.maximum(reach - reserve - r, 0.0) / (2.0 * dt)  # (N, K) outward speed (m/s)
    for s in range(rel.shape[1]):
        outward = -np.einsum("nd,nd->n", v, unit[:, s])
        excess = np.where(held[:, s], outward - allowed[:, s], 0.0)
        v += np.maximum(excess, 0.0)[:, None] * unit[:, s]
    outward = -np.einsum("nd,nkd->nk", v, unit)
    over = held & (outward > allowed)
    scale = np.where(over, allowed / np.maximum(outward, MIN_DISTANCE), 1.0).min(
        axis=-1, initial=1.0
    )
    return v * scale[:, None]


def guard_observed(
    velocity: np.ndarray,
    layout: ObservationLayout,
    obs: np.ndarray,
    config: EnvConfig,
    held: np.ndarray,
) -> np.ndarray:
    """:func:`guard_reach` of ``velocity`` (N, 2, m/s) for the ``held`` (N, K) links, each
    robot's link positions and reaches read from its observation ``obs`` (N, layout.size)."""
    return guard_reach(
        velocity,
        layout.get(obs, "nbr_rel_pos").astype(np.float64),
        held,
        decode_reach(layout, obs, config),
        config.dt,
    )


def silent_neighbours(layout: ObservationLayout, obs: np.ndarray) -> np.ndarray:
    """(..., K) bool: robot slots whose one-hop report is empty this step.

    A working robot always reports something (it lists the robot observing it, the link being
    symmetric), so an empty report means a failed robot (``EnvConfig.failure_rate``: it stays in
    the world, sensed, and sends nothing) or a report lost this step (``message_loss``). Read from
    ``hop_valid`` in a two-hop layout, ``nbr_degree`` in a local one.
    """
    robot, _ = slot_kinds(layout, obs)
    if layout.kind == TWO_HOP_KIND:
        return robot & ~(layout.get(obs, "hop_valid") > 0.5).any(axis=-1)
    return robot & ~(layout.get(obs, "nbr_degree") > 0.5)


def read_neighbours(layout: ObservationLayout, obs: np.ndarray) -> NeighbourView:
    """Decode stacked observations (N, layout.size) of any kind into a :class:`NeighbourView`."""
    nbr_robot, _ = slot_kinds(layout, obs)
    return NeighbourView(
        nbr_rel=layout.get(obs, "nbr_rel_pos").astype(np.float64),
        nbr_robot=nbr_robot,
        nbr_phase=np.where(
            nbr_robot, decode_phase(layout.get(obs, "nbr_phase")), np.int8(links.NONE)
        ),
    )


def read_view(layout: ObservationLayout, obs: np.ndarray) -> ObsView:
    """Decode stacked two-hop observations (N, layout.size) into an :class:`ObsView`.

    Raises:
        ValueError: when the layout is not of the ``two_hop`` kind (it has no ``hop_*`` fields).
    """
    check_two_hop(layout, "read_view")
    get = layout.get
    near = read_neighbours(layout, obs)
    hop_robot = (
        near.nbr_robot[..., :, None]
        & (get(obs, "hop_valid") > 0.5)
        & ~(get(obs, "hop_is_self") > 0.5)
        & ~(get(obs, "hop_is_relay") > 0.5)
    )
    none = np.int8(links.NONE)
    return ObsView(
        nbr_rel=near.nbr_rel,
        nbr_robot=near.nbr_robot,
        nbr_phase=near.nbr_phase,
        pair_phase=decode_phase(get(obs, "nbr_pair_phase")),
        hop_rel=get(obs, "hop_rel_pos").astype(np.float64),
        hop_robot=hop_robot,
        hop_theta=get(obs, "hop_theta").astype(np.float64),
        hop_phase=np.where(hop_robot, decode_phase(get(obs, "hop_phase")), none),
        hop_my_phase=np.where(hop_robot, decode_phase(get(obs, "hop_my_phase")), none),
    )


def check_two_hop(layout: ObservationLayout, who: str) -> None:
    """Raise a ValueError naming ``who`` unless ``layout`` carries the two-hop fields."""
    if layout.kind != TWO_HOP_KIND:
        raise ValueError(
            f"{who} reads the two-hop observation fields (nbr_pair_*, hop_*), which the "
            f"{layout.kind!r} observation layout does not have; build the env with "
            f'observation="{TWO_HOP_KIND}" (the default)'
        )


class ArrayController(ABC):
    """Base of every controller that acts on stacked observations: stack the dict, act, unstack.

    The scripted controllers (:class:`ObservationController`) and the learned policies
    (``training.policy.PolicyController``, ``training.rllib.RLlibController``) all act on an
    (M, :attr:`obs_dim`) array of the robots' observations; this base turns the env's observation
    dict into that array and the (M, 2) actions back into a dict, and holds the one check of the
    observation size (:meth:`check_obs` per call, :meth:`check_layout` against an env's layout).
    """

    name: str = ""
    obs_dim: int
    """Floats in one robot's observation vector."""
    size_hint: str = ""
    """Appended to a size error: the likely cause (a policy trained on another layout)."""

    @abstractmethod
    def act(self, obs: np.ndarray) -> np.ndarray:
        """(M, 2) float32 actions in [-1, 1] for stacked observations (M, :attr:`obs_dim`)."""

    def reset(self, seed: int | None = None) -> None:  # noqa: B027 (a no-op by design)
        """Memoryless by default (the link memory is in the observation): nothing to reset."""

    def check_obs(self, obs: np.ndarray) -> None:
        """Raise a ValueError unless ``obs`` has shape (M, :attr:`obs_dim`)."""
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(
                f"observations must have shape (M, {self.obs_dim}) for "
                f"{self.name or type(self).__name__!r}, got {obs.shape}{self.size_hint}"
            )

    def check_layout(self, layout: ObservationLayout, *, who: str = "", hint: str = "") -> None:
        """Raise a ValueError unless ``layout`` (an env's) gives :attr:`obs_dim` floats a robot.

        Args:
            layout: the env's observation layout (``env.layout``).
            who: how the message names this controller (default: by its name).
            hint: appended to the message, e.g. the env fields of a matching layout.
        """
        if layout.size != self.obs_dim:
            who = who or f"controller {self.name or type(self).__name__!r}"
            raise ValueError(
                f"{who} reads observations of {self.obs_dim} "
                f"floats, but the env gives {layout.size} (observation={layout.kind!r}, "
                f"max_neighbors={layout.max_neighbors}); pass the env fields it was trained "
                f"with{hint}"
            )

    def stack(self, observations: Mapping[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
        """Agent names and their observations stacked to (N, :attr:`obs_dim`), in dict order."""
        if not isinstance(observations, Mapping):
            raise TypeError(
                f"observations must be a mapping agent -> observation, got "
                f"{type(observations).__name__}"
            )
        agents = list(observations)
        if not agents:
            return agents, np.zeros((0, self.obs_dim), np.float32)
        obs = np.stack([np.asarray(observations[a]) for a in agents])
        self.check_obs(obs)
        return agents, obs

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One action per agent of the observation dict: float32 arrays of shape (2,)."""
        agents, obs = self.stack(observations)
        if not agents:
            return {}
        return dict(zip(agents, self.act(obs), strict=True))


class ObservationController(ArrayController):
    """Base of the scripted controllers: stack, compute velocities, saturate.

    Args:
        layout: the env's observation layout (``env.layout``).
        config: the env's configuration (``env.config``); only radii, gains and ``max_speed``
            are read.

    Raises:
        ValueError: when the controller reads the two-hop fields (:attr:`needs_two_hop`) and
            ``layout`` is of another kind.
    """

    needs_two_hop: bool = False
    """Whether the controller reads the two-hop fields (``nbr_pair_*``, ``hop_*``); those that do
    not work on every observation kind."""
    guards_reach: bool = True
    """Whether :meth:`act` keeps the :meth:`held_links` inside their reach by
    :func:`guard_reach` when the layout carries each link's reach (``nbr_reach``, under
    ``EnvConfig.d2_spread > 0``): the laws' own barriers are built on the shared ``d2`` and psi's
    band edge ``d1 + eta``, which a pair of smaller radii does not reach. Without the field the
    guard is off and the laws are exactly as written."""

    def __init__(self, layout: ObservationLayout, config: EnvConfig) -> None:
        if not isinstance(layout, ObservationLayout):
            raise TypeError(f"layout must be an ObservationLayout, got {type(layout).__name__}")
        if not isinstance(config, EnvConfig):
            raise TypeError(f"config must be an EnvConfig, got {type(config).__name__}")
        if self.needs_two_hop:
            check_two_hop(layout, f"controller {self.name or type(self).__name__!r}")
        self.layout = layout
        self.config = config

    @property
    def obs_dim(self) -> int:  # type: ignore[override]
        """Floats in one robot's observation (``layout.size``)."""
        return self.layout.size

    @abstractmethod
    def velocities(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) velocities (m/s) from stacked observations (N, layout.size)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) float32 actions: :meth:`velocities` (through :func:`guard_reach` where the
        layout carries the reach, :attr:`guards_reach`) saturated by
        :func:`velocities_to_actions`."""
        v = self.velocities(obs)
        if self.guards_reach and REACH_FIELD in self.layout.slices:
            v = guard_observed(v, self.layout, obs, self.config, self.held_links(obs))
        return velocities_to_actions(v, self.config.max_speed)

    def held_links(self, obs: np.ndarray) -> np.ndarray:
        """(N, K) bool: the links :func:`guard_reach` keeps, every robot link by default (a law
        that lets some go, ``lattice-connect``, narrows it)."""
        robot, _ = slot_kinds(self.layout, obs)
        return robot

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({params})"

    def params(self) -> dict[str, Any]:
        """The controller's parameters (for reports)."""
        return {}


_REGISTRY: dict[str, type[ObservationController]] = {}


def register(name: str) -> Callable[[type[ObservationController]], type[ObservationController]]:
    """Class decorator: make ``cls`` available as ``make_controller(name, env, **params)``."""

    def wrap(cls: type[ObservationController]) -> type[ObservationController]:
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise ValueError(f"controller name {name!r} is already registered")
        _REGISTRY[name] = cls
        cls.name = name
        return cls

    return wrap


def _load_builtins() -> None:
    for module in BUILTIN_MODULES:
        importlib.import_module(module)


def controller_names() -> tuple[str, ...]:
    """Names accepted by :func:`make_controller`."""
    _load_builtins()
    return tuple(_REGISTRY)


def make_controller(name: str, env: Any, **params: Any) -> ObservationController:
    """Build a registered controller for ``env`` from its public ``layout`` and ``config``.

    Args:
        name: one of :func:`controller_names` (``sequential``, ``sequential-variable``,
            ``extended``, ``lattice``, ``dispersion``, ``bishop``, ``zero``, ``random``).
        env: anything with ``layout`` (:class:`ObservationLayout`) and ``config``
            (:class:`EnvConfig`) attributes, e.g. a :class:`swarm_env.CompactFormationEnv`.
        **params: the controller's own keyword parameters (gains); unknown ones raise.
    """
    _load_builtins()
    if name not in _REGISTRY:
        raise ValueError(f"unknown controller {name!r}; valid names: {', '.join(_REGISTRY)}")
    for attr in ("layout", "config"):
        if not hasattr(env, attr):
            raise TypeError(
                f"env must expose a public {attr!r} attribute (a CompactFormationEnv does), got "
                f"{type(env).__name__}"
            )
    try:
        return _REGISTRY[name](env.layout, env.config, **params)
    except TypeError as err:
        raise TypeError(f"controller {name!r}: {err}") from None


class LeadingFields(ArrayController):
    """A controller trained on a layout's leading fields, acting in a layout that appends more.

    Under ``d2_spread`` the observation appends ``nbr_reach`` after every other field
    (:attr:`swarm_env.observations.ObservationLayout.base_size`); a policy trained without it
    reads the first ``inner.obs_dim`` floats, exactly the vector it was trained on, and acts
    as it did before the field existed (the radii it never saw stay unseen).

    Args:
        inner: the controller, reading ``layout.base_size`` floats.
        layout: the env's layout, with the appended field.
    """

    def __init__(self, inner: ArrayController, layout: ObservationLayout) -> None:
        if layout.base_size != inner.obs_dim or layout.size == inner.obs_dim:
            raise ValueError(
                f"LeadingFields needs a layout that appends fields to {inner.obs_dim} floats, "
                f"got size {layout.size} with base size {layout.base_size}"
            )
        self.inner = inner
        self.obs_dim = layout.size
        self.name = inner.name
        self.size_hint = inner.size_hint

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The inner controller's actions on the leading ``inner.obs_dim`` floats."""
        obs = np.asarray(obs, dtype=np.float32)
        self.check_obs(obs)
        return self.inner.act(obs[:, : self.inner.obs_dim])

    def reset(self, seed: int | None = None) -> None:
        """Reset the inner controller."""
        self.inner.reset(seed)


def guard_actions(
    actions: np.ndarray, layout: ObservationLayout, obs: np.ndarray, config: EnvConfig
) -> np.ndarray:
    """(M, 2) float32 normalised ``actions`` (clipped to the action box first, as the env
    does) bent by :func:`guard_reach` so that no robot link in each robot's table outgrows its
    reach in the step; ``obs`` (M, ``layout.size``) are the observations they answer."""
    speed = config.max_speed
    a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    robot, _ = slot_kinds(layout, obs)
    a = guard_observed(a * speed, layout, obs, config, robot) / speed
    # Scaling down keeps guard_reach's bound (a per-component clip would not).
    a = a / np.maximum(np.abs(a).max(axis=-1, keepdims=True, initial=0.0), 1.0)
    return a.astype(np.float32)


class ReachGuarded(ArrayController):
    """Any controller's actions bent by :func:`guard_reach`, so that no robot link it holds
    grows past its reach: the scripted laws' guard, as a safety layer for a learned policy.

    Every robot link in a robot's table is held (as :meth:`ObservationController.held_links`
    by default): both ends run the guard, so a link inside its reach at the start of a step is
    inside it at the end, whatever the policy wanted. The guard only removes (or scales down)
    motion that would stretch a link within ``2 * sqrt(2) * max_speed * dt`` of its reach, so
    away from that edge the actions are the inner controller's own.

    Args:
        inner: the controller (a learned policy, typically), on the same layout.
        layout: the env's observation layout (``env.layout``).
        config: the env's configuration; ``dt``, ``max_speed``, ``d2`` and ``d2_spread`` are
            read.
    """

    def __init__(self, inner: ArrayController, layout: ObservationLayout,
                 config: EnvConfig) -> None:
        if not isinstance(inner, ArrayController):
            raise TypeError(f"inner must be an ArrayController, got {type(inner).__name__}")
        if layout.size != inner.obs_dim:
            raise ValueError(
                f"ReachGuarded needs the inner controller's layout ({inner.obs_dim} floats), "
                f"got one of {layout.size}"
            )
        self.inner, self.layout, self.config = inner, layout, config
        self.obs_dim = layout.size
        self.name = f"{inner.name}+guard"
        self.size_hint = inner.size_hint

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The inner actions, through :func:`guard_actions`."""
        obs = np.asarray(obs, dtype=np.float32)
        self.check_obs(obs)
        return guard_actions(self.inner.act(obs), self.layout, obs, self.config)

    def reset(self, seed: int | None = None) -> None:
        """Reset the inner controller."""
        self.inner.reset(seed)
