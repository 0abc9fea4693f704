"""Frozen configuration of the compact-formation environment.

Defaults follow the paper (Sections 2.2, 3.1 and 6.1) and are derived in the field docstrings.
Every field is validated on construction; :func:`make_config` rejects unknown keys by name.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm_env.scenarios import SCENARIO_NAMES, Relay
from swarm_env.scenarios.types import COORDINATE_LIMIT_M

CUSTOM_SCENARIO = "custom"
"""Scenario name used when the robots' start positions are given directly."""
DEFAULT_SCENARIO = "paper_case_1"


MAX_ACTION_NORM: float = math.sqrt(2.0)
"""Largest norm of an action: the Box [-1, 1]^2 is clipped per component, so a diagonal action
(1, 1) has norm sqrt(2) and moves a robot by sqrt(2) * max_speed * dt; the step rule
(:attr:`EnvConfig.max_link_step`) must bound that step, not a unit one."""
REWARD_WEIGHT_LIMIT: float = 1e6
"""Largest |weight| of a reward term: a squeezed blob's potential is ~1e4, so larger weights
would only serve to overflow float64 rewards."""
SCALE_LIMIT: float = 1e150
"""Largest |value| of a length, speed or time field (m, m/s, s): squared distances and products of
two such values must stay finite in float64 (about 1.8e308)."""
MAX_NEIGHBORS_LIMIT: int = 64
"""Largest ``max_neighbors``: the two-hop observation holds 14 K^2 + 7 K floats per robot (57 792 at
K = 64), and the policy networks search layouts up to this size."""
REWARD_MODES: tuple[str, ...] = ("shaped", "state")
"""How the reward pays the formation value (see :class:`RewardConfig`)."""
OBSERVATION_KINDS: tuple[str, ...] = ("two_hop", "local")
"""``two_hop``: the neighbourhood and what each neighbour measures of its own (1144 floats at
K = 8), everything the paper's sequential law reads. ``local``: the neighbourhood and a few
summaries each neighbour reports (96 floats at K = 8), sized for learners
(:class:`swarm_env.observations.ObservationLayout`)."""
INFOS_MODES: tuple[str, ...] = ("full", "team", "none")
"""What each step's ``infos`` carry (see :attr:`EnvConfig.infos`)."""
TEAM_INFOS = "team"
"""The :data:`INFOS_MODES` entry that reports the team metrics only."""
NO_INFOS = "none"
"""The :data:`INFOS_MODES` entry that reports nothing."""
FAILED_AGENTS_MODES: tuple[str, ...] = ("leave", "masked")
"""What a failed robot is to the agent API (see :attr:`EnvConfig.failed_agents`)."""
MASKED_AGENTS = "masked"
"""The :data:`FAILED_AGENTS_MODES` entry that keeps failed robots in ``env.agents``."""
ACTIVE_KEY = "active"
"""``infos`` key saying which robots have not failed: per agent under
``failed_agents="masked"``, and the batch engine's (B, N) bool mask."""
PROTECT_LINKS = "links"
"""The :data:`PROTECT_MODES` entry of the paper's task: every protected link must survive."""
PROTECT_CONNECTIVITY = "connectivity"
"""The :data:`PROTECT_MODES` entry of the connectivity task: the network must stay connected."""
PROTECT_MODES: tuple[str, ...] = (PROTECT_LINKS, PROTECT_CONNECTIVITY)
"""What the task protects (see :attr:`EnvConfig.protect`)."""


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the named reward terms and how they are paid (see :mod:`swarm_env.rewards`).

    The formation value Phi sums the weighted potentials ``band_links``, ``spacing`` and
    ``angle``; ``links_lost`` and ``effort`` are paid per step. Each term is blended with its team
    mean by ``team_ratio``; ``infos[agent]["reward/<term>"]`` reports the weighted, blended
    contribution, and the reward is their sum. ``env.formation_value()`` gives Phi. The weights
    are derived, and the formations they rank measured, in ``docs/reward.md``.
    """

    mode: str = "shaped"
    """``"shaped"``: a robot earns phi_i(s') - phi_i(s) (potential-based shaping, which leaves
    the optimal policies unchanged; the undiscounted return is Phi(final) - Phi(start)).
    ``"state"``: it earns phi_i(s') every step."""
    team_ratio: float = 0.25
    """Share of the team mean in each robot's reward, in [0, 1] (PettingZoo MPE's ``local_ratio``
    read the other way round). A quarter keeps credit mostly local, which eases learning, while the
    shared part rewards the formation as a whole."""
    band_links: float = 1.0
    """Value per robot link in psi's band (d1 - eta, d1 + eta) (1/link): the unit of Phi, so that
    Phi grows with the compactness score and the lattice (a(N) band links) is worth most."""
    spacing: float = 1.0
    """Penalty on ((|q_ij| - d1) / eta)^2 (1/unit) per link shorter than d1 (the dispersion
    potential, a finite gamma) and per protected link longer than d1 (a finite psi, which warns
    before d2). One link squeezed to d1 - eta costs what an in-band link earns."""
    angle: float = 0.5
    """Penalty on (g - pi/3)^2 (1/rad^2) over the gaps g between angularly adjacent neighbours
    (the compactness potential V_c of eq. 5.3 on adjacent pairs). Half: a right angle (0.27 rad^2)
    then costs 0.14 links, so a square never outranks a formation with one more band link."""
    links_lost: float = 5.0
    """Penalty per protected link lost (1/link): a link held since reset or CONFINED, the links
    Theorem 3.2 keeps. Five band links: no reshaping pays for breaking one."""
    effort: float = 0.01
    """Penalty on ||a||^2 of the normalised action (1/unit): small, it only breaks ties and makes
    the swarm settle."""

    def __post_init__(self) -> None:
        if self.mode not in REWARD_MODES:
            raise ValueError(f"reward.mode must be one of {REWARD_MODES}, got {self.mode!r}")
        for f in dataclasses.fields(self):
            if f.name == "mode":
                continue
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise TypeError(f"reward.{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"reward.{f.name} must be finite, got {value!r}")
            if abs(value) > REWARD_WEIGHT_LIMIT:
                raise ValueError(
                    f"reward.{f.name} must lie in [-{REWARD_WEIGHT_LIMIT:g}, "
                    f"{REWARD_WEIGHT_LIMIT:g}], got {value!r}"
                )
        if not 0.0 <= self.team_ratio <= 1.0:
            raise ValueError(f"reward.team_ratio must lie in [0, 1], got {self.team_ratio!r}")

    @property
    def term_names(self) -> tuple[str, ...]:
        """Names of the reward terms, in reporting order (``mode`` and ``team_ratio`` excluded)."""
        return _term_names(type(self))


_NOT_TERMS = ("mode", "team_ratio")


@functools.cache
def _term_names(cls: type) -> tuple[str, ...]:
    """:attr:`RewardConfig.term_names` of a reward class: its fields are fixed, so they are read
    once per class rather than every step."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.name not in _NOT_TERMS)


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of :class:`swarm_env.env.CompactFormationEnv`.

    Radii: Table 1's neighbour counts hold exactly only for ``d2`` in [1.044, 1.118) m (Case 2's
    2–3 and 3–4 links), the base range in [4.798, 5.142) m and the operator range in
    [1.697, 1.836) m (see :mod:`swarm_env.scenarios`). We take d1 = 1.0 m (the paper's
    "d1 ≃ d2 ≃ 1"), d2 = 1.1 m and eta = 0.08 m, so that d1 + eta < d2 with a 2 cm margin.
    """

    scenario: str | None = None
    """Initial condition: one of :data:`swarm_env.scenarios.SCENARIO_NAMES`, or ``"custom"`` with
    ``positions``. ``None`` means ``"custom"`` when ``positions`` is given, else
    ``paper_case_1``."""
    n_agents: int | None = None
    """Number of robots N for the generated scenarios (``random_cluster``, ``chain``, ``star``);
    ``None`` takes the scenario's default. Paper cases fix N."""
    positions: tuple[tuple[float, float], ...] | None = None
    """A user's own start: robot positions (m), one (x, y) pair per robot."""
    relays: tuple[Relay, ...] | None = None
    """Relays for a custom start (static nodes with their own range); ``None`` means none."""
    d1: float = 1.0
    """Dispersion radius (m): links are driven to length d1 (Section 3)."""
    d2: float = 1.1
    """Sensing radius (m): j is a neighbour of i when beta_ij <= d2^2 (Section 2.2)."""
    eta: float = 0.08
    """Confinement half-width (m): psi keeps confined links in (d1 - eta, d1 + eta)
    (Section 3.1)."""
    switch_tol: float = 0.02
    """Switching tolerance (m) for t*_ij and t**_ij: a C^2 gamma reaches d1 only asymptotically, so
    "beta = d1^2" is read as "within switch_tol of d1"; must be below eta."""
    dt: float = 0.05
    """Environment step (s): the action is held for dt (zero-order hold of q_dot = u, eq. 2.1)."""
    max_speed: float = 0.2
    """Speed (m/s) of a unit-norm action: u = max_speed * a, with a clipped to [-1, 1] per
    component, so a diagonal action moves a robot at up to sqrt(2) * max_speed
    (:data:`MAX_ACTION_NORM`). With dt it bounds a link's change per step to
    2 * sqrt(2) * max_speed * dt = 2.83 cm (:attr:`max_link_step`), inside the barrier margin
    eta - switch_tol = 6 cm."""
    observation: str = "two_hop"
    """Observation kind (:data:`OBSERVATION_KINDS`): ``two_hop``, what the
    paper's sequential law reads (1144 floats per robot at K = 8), or ``local``, the neighbourhood
    with per-neighbour summaries (96 floats at K = 8), sized for learners."""
    max_neighbors: int = 8
    """Neighbour-table slots K per robot: the triangular lattice's 6 plus two relays. Nodes in range
    beyond K (the farthest) are left out of the observation and counted in ``metric/overflow``."""
    max_steps: int = 3000
    """Truncation horizon (steps); PettingZoo's ``max_cycles`` is accepted as its alias by
    :func:`make_config` (so ``parallel_env(max_cycles=...)`` works)."""
    terminate_on_collision: bool = False
    """End the episode (terminated) when two robots come closer than ``collision_distance``."""
    collision_distance: float = 0.05
    """Safety distance (m) for collision termination; below Case 2's closest pair (0.1 m) so the
    paper's starts are not collisions."""
    terminate_on_convergence: bool = False
    """End the episode (terminated) once every robot's commanded speed is below
    ``convergence_speed``."""
    convergence_speed: float = 1e-3
    """Speed threshold (m/s) for convergence."""
    enforce_step_rule: bool = True
    """Refuse configurations with ``2 * sqrt(2) * max_speed * dt >= eta - switch_tol``
    (:attr:`max_link_step`, both ends of a link moving at the largest action norm): beyond it one
    step can carry a link CONFINED within ``switch_tol`` of d1 across psi's barrier, and Theorem
    3.2's guarantee (no link lost) no longer holds for the sampled system. False allows such
    steps (e.g. to study link loss, or with ``barrier_guard``)."""
    barrier_guard: bool = False
    """Keep Theorem 3.2's invariant in the sampled step by construction, at any step length
    (:func:`swarm_env.dynamics.guard_step`): a step that would carry a protected link (held since
    reset or CONFINED) beyond its pair's ``d2``, a CONFINED link across psi's barrier
    ``d1 -+ eta``, or a DISPERSING or NEW link that this step promotes past the band's far side,
    is halved for both ends of that link until it does not (a robot is held still after
    ``GUARD_HALVINGS`` halvings). So no protected link held in a table is lost and every CONFINED
    link stays in psi's band. ``metric/guarded_robots`` counts the robots whose step was
    shortened. Off, the commanded step is integrated as given and only the step rule bounds it."""
    protect: str = PROTECT_LINKS
    """What the task protects, one of :data:`PROTECT_MODES`. ``"links"`` (the paper's Theorem
    3.2): every protected link (held since reset or CONFINED) must survive, and the reward's
    ``links_lost`` weight is charged per protected link lost. ``"connectivity"``: a link may
    break as long as the network of working robots and reachable relays stays connected; the
    ``links_lost`` weight is charged per ``connectivity_lost`` event (a robot, a group of robots
    or a reachable relay cut off, split evenly over the robots) instead, and ``links_lost`` is
    still reported. The compiled step charges protected links only, so ``"connectivity"`` runs
    the numpy stages."""
    position_noise_std: float = 0.0
    """Fault: standard deviation (m) of the Gaussian noise on every relative position a robot
    observes, its own measurements and those its neighbours report (the paper's "noise on
    position measurements", Section 7); angles in the observation are measured from the noisy
    vectors. Links, metrics and rewards use the true positions. 0 turns it off."""
    d2_spread: float = 0.0
    """Fault: robot i's sensing radius is drawn at reset as ``d2 * (1 + d2_spread * u_i)`` with
    u_i uniform on [-1, 1] (the paper's "agents with varying radii", Section 7); a robot link
    needs both robots in range, so it exists when ``|q_ij| <= min(r_i, r_j)`` (sensing is
    symmetric by that rule: the weaker robot decides). Each robot's radius travels in its one-hop
    report, so the observation gains ``nbr_reach`` (each slot's ``min(r_i, r_j)``, laid out last)
    and the scripted laws guard each pair's own reach. In [0, 1); 0 turns it off."""
    failure_rate: float = 0.0
    """Fault: failures per robot per second (1/s). Each step a working robot fails with
    probability ``1 - exp(-failure_rate * dt)``; it stops, its last step reports it terminated
    and it leaves ``env.agents`` for the rest of the episode (PettingZoo's agents-leave
    convention), staying in the world as a static obstacle: others still sense it, it sends no
    one-hop reports, and the metrics count it (``metric/failed_agents`` says how many). 0 turns
    it off."""
    message_loss: float = 0.0
    """Fault: probability in [0, 1] that a neighbour's one-hop report to a robot is lost in a
    step: the fields that neighbour reports (the ``hop_*`` rows and its pair links in
    ``two_hop``; ``nbr_shared``, ``nbr_degree``, ``nbr_band_*`` in ``local``) read empty for that
    step. The link memory survives. 0 turns it off."""
    infos: str = "full"
    """What each step's ``infos`` carry, one of :data:`INFOS_MODES`. ``"full"``: every live
    robot's dict holds its weighted reward terms ``reward/<term>``, the team metrics
    ``metric/<name>`` (:data:`swarm_env.metrics.TEAM_METRICS`) and its own ``metric/degree``.
    ``"team"``: the team metrics only, ``metric/<name>`` as flat float entries, in one dict that
    every live robot's entry is (the same object, built once per step, so do not mutate it):
    flat so that wrappers turning each info value into a tensor (TorchRL's
    ``PettingZooWrapper``) read it, per agent so that PettingZoo's API checks pass. ``"none"``:
    every live robot's dict is empty ``{}``. The batch engine's info arrays follow the same
    choice, keeping its auto-reset keys (``final_obs``, ``final_info``, their masks and
    ``active``). Rewards, terminations and :meth:`metrics` are unaffected."""
    failed_agents: str = "leave"
    """What a failed robot (``failure_rate``) is to the agent API, one of
    :data:`FAILED_AGENTS_MODES`. ``"leave"``: it reports ``terminated`` once and leaves
    ``env.agents`` (PettingZoo's agents-leave convention). ``"masked"``, for wrappers that assume
    a fixed agent set (TorchRL, skrl): it stays in ``env.agents`` until the episode ends, its
    observation, reward and reward terms are zeros from the step it fails on, its terminations
    stay False until the episode ends, its actions are checked and ignored, and every robot's
    info holds ``"active"`` (False once failed) whatever ``infos`` says. The batch engine zeroes
    the failed robots' observation rows and rewards alike. The world is the same either way: the
    failed robot stays a static obstacle."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights."""

    def __post_init__(self) -> None:
        if isinstance(self.reward, Mapping):
            object.__setattr__(self, "reward", make_reward_config(**self.reward))
        if not isinstance(self.reward, RewardConfig):
            raise TypeError(f"reward must be a RewardConfig or a dict, got {self.reward!r}")
        for name in (
            "d1",
            "d2",
            "eta",
            "switch_tol",
            "dt",
            "max_speed",
            "collision_distance",
            "convergence_speed",
        ):
            _check_real(name, getattr(self, name))
        for name in ("d1", "d2", "eta", "switch_tol", "collision_distance"):
            if abs(getattr(self, name)) > COORDINATE_LIMIT_M:
                raise ValueError(
                    f"{name} must be at most {COORDINATE_LIMIT_M:g} m (float64 rounding of the "
                    f"positions, float32 observation bounds), got {getattr(self, name)!r}"
                )
        _check_positive("d1", self.d1)
        _check_positive("eta", self.eta)
        _check_positive("switch_tol", self.switch_tol)
        _check_positive("dt", self.dt)
        _check_positive("max_speed", self.max_speed)
        _check_positive("convergence_speed", self.convergence_speed)
        if self.collision_distance < 0:
            raise ValueError(f"collision_distance must be >= 0 m, got {self.collision_distance!r}")
        if not self.d1 < self.d2:
            raise ValueError(f"d1 must be smaller than d2, got d1={self.d1!r}, d2={self.d2!r}")
        if not self.d1 + self.eta < self.d2:
            raise ValueError(
                f"d1 + eta must be smaller than d2 (Section 3.1), got d1={self.d1!r}, "
                f"eta={self.eta!r}, d2={self.d2!r}"
            )
        if not self.eta < self.d1:
            raise ValueError(f"eta must be smaller than d1, got eta={self.eta!r}, d1={self.d1!r}")
        if not self.switch_tol < self.eta:
            raise ValueError(
                f"switch_tol must be smaller than eta, got switch_tol={self.switch_tol!r}, "
                f"eta={self.eta!r}"
            )
        _check_int("max_neighbors", self.max_neighbors, minimum=1)
        if self.max_neighbors > MAX_NEIGHBORS_LIMIT:
            raise ValueError(
                f"max_neighbors must be <= {MAX_NEIGHBORS_LIMIT} (the two-hop observation grows as "
                f"14 K^2 floats per robot), got {self.max_neighbors!r}"
            )
        _check_int("max_steps", self.max_steps, minimum=1)
        if self.n_agents is not None:
            _check_int("n_agents", self.n_agents, minimum=1)
        if self.observation not in OBSERVATION_KINDS:
            raise ValueError(
                f"observation must be one of {OBSERVATION_KINDS}, got {self.observation!r}"
            )
        self._check_faults()
        if self.infos not in INFOS_MODES:
            raise ValueError(
                f"infos must be one of {INFOS_MODES}, got {self.infos!r}; 'full' (the default) "
                "keeps every reward term and metric"
            )
        if self.failed_agents not in FAILED_AGENTS_MODES:
            raise ValueError(
                f"failed_agents must be one of {FAILED_AGENTS_MODES}, got {self.failed_agents!r}; "
                "'masked' keeps failed robots in env.agents"
            )
        if self.protect not in PROTECT_MODES:
            raise ValueError(
                f"protect must be one of {PROTECT_MODES}, got {self.protect!r}; 'links' (the "
                "default, the paper's Theorem 3.2) keeps every protected link, 'connectivity' "
                "keeps the network connected"
            )
        if self.enforce_step_rule and not self.max_link_step < self.eta - self.switch_tol:
            raise ValueError(
                f"2 * sqrt(2) * max_speed * dt must be smaller than eta - switch_tol (a diagonal "
                f"action has norm sqrt(2), and a step must not carry a confined link across psi's "
                f"barrier, Theorem 3.2), got max_speed={self.max_speed!r}, dt={self.dt!r}: "
                f"{self.max_link_step:g} >= {self.eta - self.switch_tol:g}; lower max_speed or "
                "dt, or pass enforce_step_rule=False"
            )
        for name in (
            "terminate_on_collision", "terminate_on_convergence", "enforce_step_rule",
            "barrier_guard",
        ):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        self._check_scenario()

    def _check_faults(self) -> None:
        for name in FAULT_FIELDS:
            _check_real(name, getattr(self, name))
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.d2_spread < 1:
            raise ValueError(
                f"d2_spread must lie in [0, 1) (a fraction of d2), got {self.d2_spread!r}"
            )
        if not self.message_loss <= 1:
            raise ValueError(
                f"message_loss must lie in [0, 1] (a probability), got {self.message_loss!r}"
            )

    @property
    def faults_on(self) -> bool:
        """Any fault field is non-zero."""
        return any(getattr(self, name) != 0 for name in FAULT_FIELDS)

    @property
    def max_link_step(self) -> float:
        """The most a link's length changes in one step (m): 2 * sqrt(2) * max_speed * dt, both
        ends moving apart (or together) at the largest action norm :data:`MAX_ACTION_NORM`."""
        return 2.0 * MAX_ACTION_NORM * self.max_speed * self.dt

    @property
    def max_d2(self) -> float:
        """The largest robot sensing radius d2 can be drawn to (m): d2 * (1 + d2_spread)."""
        return self.d2 * (1.0 + self.d2_spread)

    def _check_scenario(self) -> None:
        if self.positions is not None:
            if self.scenario not in (None, CUSTOM_SCENARIO):
                raise ValueError(
                    f"positions are given, so scenario must be None or {CUSTOM_SCENARIO!r}, "
                    f"got scenario={self.scenario!r}"
                )
            # Validates shape, finiteness and coincident points with named errors.
            from swarm_env.scenarios import custom_scenario

            positions = custom_scenario(self.positions, self.relays or ()).positions
            object.__setattr__(self, "positions", tuple(map(tuple, positions.tolist())))
            object.__setattr__(self, "scenario", CUSTOM_SCENARIO)
            if self.n_agents is not None and self.n_agents != len(positions):
                raise ValueError(
                    f"n_agents={self.n_agents!r} disagrees with the {len(positions)} positions "
                    "given"
                )
            return
        if self.scenario is None:
            object.__setattr__(self, "scenario", DEFAULT_SCENARIO)
        if self.scenario == CUSTOM_SCENARIO:
            raise ValueError("scenario='custom' needs positions=((x, y), ...)")
        if self.scenario not in SCENARIO_NAMES:
            raise ValueError(
                f"unknown scenario {self.scenario!r}; valid scenarios: "
                f"{', '.join(SCENARIO_NAMES + (CUSTOM_SCENARIO,))}"
            )
        if self.relays is not None:
            raise ValueError("relays can only be given with positions (a custom start)")


def _check_real(name: str, value: Any) -> None:
    if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, bool):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if abs(value) > SCALE_LIMIT:
        raise ValueError(
            f"{name} must lie in [-{SCALE_LIMIT:g}, {SCALE_LIMIT:g}] (its square must stay "
            f"finite), got {value!r}"
        )


def _check_positive(name: str, value: float) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def _check_int(name: str, value: Any, *, minimum: int) -> None:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")


def unknown_key_hints(keys: Iterable[Any], valid: Sequence[str], prefix: str = "") -> str:
    """``'key' (did you mean 'close'?), ...`` for each of ``keys`` not in ``valid`` (or ``""``)."""
    hints = []
    for key in keys:
        if key in valid:
            continue
        close = difflib.get_close_matches(str(key), valid, n=1)
        hint = f" (did you mean {prefix + close[0]!r}?)" if close else ""
        hints.append(f"{prefix + str(key)!r}{hint}")
    return ", ".join(hints)


def _reject_unknown(cls: type, kwargs: Mapping[str, Any], prefix: str = "") -> None:
    valid = [f.name for f in dataclasses.fields(cls)]
    hints = unknown_key_hints(kwargs, valid, prefix)
    if hints:
        raise TypeError(f"unknown config key(s): {hints}; valid keys: {', '.join(valid)}")


FAULT_FIELDS: tuple[str, ...] = ("position_noise_std", "d2_spread", "failure_rate", "message_loss")
"""The fault fields of :class:`EnvConfig`, all off (0) by default."""

MAX_CYCLES_ALIAS = "max_cycles"
"""PettingZoo's name for the truncation horizon, accepted by :func:`make_config` for
``max_steps``."""


def make_reward_config(**kwargs: Any) -> RewardConfig:
    """Build a :class:`RewardConfig`, naming any unknown key."""
    _reject_unknown(RewardConfig, kwargs, prefix="reward.")
    return RewardConfig(**kwargs)


def make_config(config: EnvConfig | None = None, **kwargs: Any) -> EnvConfig:
    """Build an :class:`EnvConfig` from keyword arguments, naming any unknown key.

    Overriding the start on a base configuration replaces it whole: ``positions`` without
    ``scenario`` makes the start custom, and a named ``scenario`` without ``positions`` drops the
    base's custom positions and relays.

    Args:
        config: an optional base configuration that the keyword arguments override.
        **kwargs: fields of :class:`EnvConfig`; ``reward`` may be a dict of
            :class:`RewardConfig` fields.
    """
    if config is not None and not isinstance(config, EnvConfig):
        raise TypeError(f"config must be an EnvConfig or None, got {type(config).__name__}")
    if MAX_CYCLES_ALIAS in kwargs:
        cycles = kwargs.pop(MAX_CYCLES_ALIAS)
        if "max_steps" in kwargs and kwargs["max_steps"] != cycles:
            raise ValueError(
                f"max_cycles={cycles!r} (PettingZoo's name for max_steps) disagrees with "
                f"max_steps={kwargs['max_steps']!r}; give one of them"
            )
        kwargs["max_steps"] = cycles
    _reject_unknown(EnvConfig, kwargs)
    if isinstance(kwargs.get("reward"), Mapping):
        kwargs["reward"] = make_reward_config(**kwargs["reward"])
    if config is None:
        return EnvConfig(**kwargs)
    if not kwargs:
        return config
    # The base's normalised start (scenario "paper_case_1" or "custom" + positions) would
    # otherwise clash with an override of the other half of the pair.
    if kwargs.get("positions") is not None and "scenario" not in kwargs:
        kwargs["scenario"] = None
    if kwargs.get("scenario") not in (None, CUSTOM_SCENARIO) and "positions" not in kwargs:
        kwargs.setdefault("positions", None)
        kwargs.setdefault("relays", None)
    return dataclasses.replace(config, **kwargs)


def config_defaults() -> dict[str, Any]:
    """The default value of every field, reward weights nested under ``reward``."""
    base = EnvConfig()
    out = {f.name: getattr(base, f.name) for f in dataclasses.fields(EnvConfig)}
    out["reward"] = dataclasses.asdict(base.reward)
    return out
