"""The one rollout loop: scripted baselines and learned policies are scored by the same code.

A controller is anything callable on the env's observation dict that returns an action dict; an
optional ``reset(seed)`` is called after the env's reset. The loop records, per recorded step,
the robots' positions (read from ``env.swarm_state``: this is evaluation, not a policy), the team
metrics from ``infos`` (``metric/*``), each robot's degree and reward, and two events derived
from the observations alone:

* ``dispersion_step``: the first step at which no robot–robot link in any observation is
  DISPERSING or NEW, i.e. every link has passed its switching instant (``t*_ij`` or
  ``t**_ij``) and is CONFINED. A NEW link parked beyond ``d1 + eta`` (where psi^h is flat) keeps
  this ``None``.
* ``converged_step``: the first step of a window of ``convergence_window`` consecutive steps in
  which every commanded speed (``max_speed`` times the norm of the clipped action) is below
  ``convergence_speed``; with ``stop_when_converged`` the loop ends when the window completes.

It also tracks the shortest and longest CONFINED link seen in the observations at every step, so
a test can check that no confined link ever leaves psi's barrier ``(d1 - eta, d1 + eta)``. With
``record_links`` it keeps each recorded step's link memory as a robot-by-robot phase matrix (read
from ``env.swarm_state``), so a report can say what happened to one named link.

The loop reads only the neighbour-slot fields of the observation (``nbr_*``), which every
observation kind carries, so it runs learned policies on ``observation="local"`` too.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from baselines.protocol import decode_phase, slot_kinds
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE

DEFAULT_CONVERGENCE_WINDOW: int = 20
"""Consecutive quiet steps (1 s at the default dt) that make a run converged."""
METRIC_PREFIX = "metric/"
PER_ROBOT_METRIC = "degree"
"""The only ``metric/*`` key that differs between robots."""

Policy = Callable[[Mapping[str, np.ndarray]], Mapping[str, Any]]


@dataclass
class Rollout:
    """What :func:`rollout` recorded; ``T`` recorded steps (the reset included), N robots."""

    steps: np.ndarray  # (T,) int env step of each record (0 = after reset)
    positions: np.ndarray  # (T, N, 2) robot positions (m)
    metrics: dict[str, np.ndarray]  # metric name -> (T,) team metric from infos
    degrees: np.ndarray  # (T, N) robot neighbours of each robot
    rewards: np.ndarray  # (T, N) reward of the step that led to each record (0 at reset)
    speeds: np.ndarray  # (n_steps, N) commanded speed (m/s) at every step
    confined_min: np.ndarray  # (n_steps + 1,) shortest CONFINED link at every step (m; nan: none)
    confined_max: np.ndarray  # (n_steps + 1,) longest CONFINED link at every step (m; nan: none)
    n_steps: int  # env steps taken
    dispersion_step: int | None  # first step with no DISPERSING/NEW robot link
    converged_step: int | None  # first step of the quiet window
    terminated: bool
    truncated: bool
    final_metrics: dict[str, Any] = field(default_factory=dict)  # env.metrics() at the end
    dispersion_positions: np.ndarray | None = None  # (N, 2) positions at dispersion_step
    link_phases: np.ndarray | None = None  # (T, N, N) int8 phase of link i-j in i's table

    @property
    def converged(self) -> bool:
        """Whether a quiet window was found."""
        return self.converged_step is not None

    @property
    def final_positions(self) -> np.ndarray:
        """(N, 2) positions at the end of the run (m)."""
        return self.positions[-1]


def link_phase_summary(obs: Mapping[str, np.ndarray], layout: Any) -> tuple[bool, float, float]:
    """From the observations only: (no DISPERSING/NEW robot link, min and max CONFINED length)."""
    stacked = np.stack([np.asarray(o) for o in obs.values()])
    robot, _ = slot_kinds(layout, stacked)
    phase = np.where(robot, decode_phase(layout.get(stacked, "nbr_phase")), 0)
    settled = not np.isin(phase, (DISPERSING, NEW)).any()
    confined = phase == CONFINED
    if not confined.any():
        return settled, float("nan"), float("nan")
    length = np.linalg.norm(layout.get(stacked, "nbr_rel_pos").astype(np.float64), axis=-1)
    return settled, float(length[confined].min()), float(length[confined].max())


def link_matrix(state: Any, n_agents: int) -> np.ndarray:
    """(N, N) int8 phase of each robot link i-j in robot i's table (``NONE`` where absent).

    Args:
        state: the env's :class:`swarm_env.core.SwarmState` (copy 0 is read).
        n_agents: robots N (relay slots are left out).
    """
    ids, phase = state.link_ids[0], state.link_phase[0]
    out = np.full((n_agents, n_agents), NONE, np.int8)
    i, s = np.nonzero((ids >= 0) & (ids < n_agents))
    out[i, ids[i, s]] = phase[i, s]
    return out


def rollout(
    env: Any,
    controller: Policy,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
    stop_when_converged: bool = True,
    convergence_speed: float | None = None,
    convergence_window: int = DEFAULT_CONVERGENCE_WINDOW,
    record_every: int = 1,
    record_links: bool = False,
) -> Rollout:
    """Run one episode of ``controller`` in ``env`` (a :class:`swarm_env.CompactFormationEnv`).

    Args:
        env: the ParallelEnv; it is reset here.
        controller: callable on the observation dict; its ``reset(seed)`` is called if present.
        seed: passed to ``env.reset`` and to the controller's ``reset``.
        options: passed to ``env.reset`` (e.g. ``{"positions": ...}``).
        max_steps: step budget, at most the env's horizon ``config.max_steps``; ``None`` runs
            until the env truncates.
        stop_when_converged: end the run once converged.
        convergence_speed: speed threshold (m/s); ``None`` takes ``env.config.convergence_speed``.
        convergence_window: consecutive quiet steps needed, ``>= 1``.
        record_every: record every this many steps (the first and last are always recorded).
        record_links: also record ``link_phases``, entry ``[t, i, j]`` the phase
            (:mod:`swarm_env.links`) of the link i-j in robot i's table at recorded step t,
            ``NONE`` where i does not hold it: O(N^2) memory per recorded step, hence off by
            default.
    """
    config = env.config
    tolerance, budget = _loop_limits(
        config, max_steps, convergence_speed, convergence_window, record_every
    )
    obs, infos = env.reset(seed=seed, options=options)
    reset = getattr(controller, "reset", None)
    if callable(reset):
        reset(seed)
    agents = list(env.possible_agents)
    recorder = _Recorder(agents, record_links)
    recorder.record(0, env, infos, np.zeros(len(agents)))
    links = _LinkWatch()
    links.observe(0, obs, env)
    quiet = _QuietWindow(agents, config.max_speed, tolerance, convergence_window)
    terminated = truncated = False
    step = 0
    while step < budget and env.agents:
        actions = dict(controller(obs))
        # The env validates the actions (with clear errors) before they are measured here.
        obs, rewards, terminations, truncations, infos = env.step(actions)
        window_done = quiet.update(step, actions)
        step += 1
        # A failed robot terminates alone (EnvConfig.failure_rate): the episode ends with the
        # agents list.
        ended = not env.agents
        terminated = ended and any(terminations.values())
        truncated = ended and any(truncations.values())
        last = terminated or truncated or step >= budget or (window_done and stop_when_converged)
        if step % record_every == 0 or last:
            recorder.record(step, env, infos, np.array([rewards.get(a, 0.0) for a in agents]))
        links.observe(step, obs, env)
        if last:
            break
    return Rollout(
        steps=np.array(recorder.steps),
        positions=np.array(recorder.positions),
        metrics={k: np.array(v) for k, v in recorder.metrics.items()},
        degrees=np.array(recorder.degrees),
        rewards=np.array(recorder.rewards),
        speeds=np.array(quiet.speeds).reshape(-1, len(agents)),
        confined_min=np.array(links.confined_min),
        confined_max=np.array(links.confined_max),
        n_steps=step,
        dispersion_step=links.dispersion_step,
        converged_step=quiet.converged_step,
        terminated=terminated,
        truncated=truncated,
        final_metrics=env.metrics(),
        dispersion_positions=links.dispersion_positions,
        link_phases=np.array(recorder.link_phases, np.int8) if record_links else None,
    )


def _loop_limits(
    config: Any,
    max_steps: int | None,
    convergence_speed: float | None,
    convergence_window: int,
    record_every: int,
) -> tuple[float, int]:
    """The loop's arguments checked: (speed tolerance in m/s, step budget)."""
    for name, value, minimum in (
        ("convergence_window", convergence_window, 1),
        ("record_every", record_every, 1),
        ("max_steps", 1 if max_steps is None else max_steps, 0),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
            raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    tolerance = config.convergence_speed if convergence_speed is None else convergence_speed
    if not tolerance > 0:
        raise ValueError(f"convergence_speed must be > 0 m/s, got {convergence_speed!r}")
    if max_steps is not None and max_steps > config.max_steps:
        # The env truncates at its own horizon: a longer budget would end there silently.
        raise ValueError(
            f"max_steps={max_steps!r} exceeds the env's horizon (EnvConfig.max_steps = "
            f"{config.max_steps}); build the env with max_steps={max_steps}"
        )
    return tolerance, config.max_steps if max_steps is None else int(max_steps)


class _QuietWindow:
    """The commanded speeds of every step, and the first window in which all stayed quiet.

    Args:
        agents: the robots, in the order of the speed columns.
        max_speed: the env's speed at a unit action (m/s).
        tolerance: the speed below which a robot is quiet (m/s).
        window: consecutive quiet steps that make a run converged.
    """

    def __init__(self, agents: list[str], max_speed: float, tolerance: float, window: int) -> None:
        self.agents = agents
        self.max_speed = max_speed
        self.tolerance = tolerance
        self.window = window
        self.speeds: list[np.ndarray] = []
        self.quiet_since: int | None = None
        self.converged_step: int | None = None

    def update(self, step: int, actions: Mapping[str, Any]) -> bool:
        """Take the actions of env step ``step`` (0-based); True when a quiet window ends there."""
        speed = _speeds(actions, self.agents, self.max_speed)
        self.speeds.append(speed)
        if (speed < self.tolerance).all():
            self.quiet_since = step if self.quiet_since is None else self.quiet_since
        else:
            self.quiet_since = None
        done = self.quiet_since is not None and step + 1 - self.quiet_since >= self.window
        if done and self.converged_step is None:
            self.converged_step = self.quiet_since
        return done


class _LinkWatch:
    """The CONFINED extremes of every step and the first step with no DISPERSING/NEW link."""

    def __init__(self) -> None:
        self.confined_min: list[float] = []
        self.confined_max: list[float] = []
        self.dispersion_step: int | None = None
        self.dispersion_positions: np.ndarray | None = None

    def observe(self, step: int, obs: Mapping[str, np.ndarray], env: Any) -> None:
        """Read the observations of env step ``step`` (0: the reset)."""
        settled, lo, hi = link_phase_summary(obs, env.layout)
        self.confined_min.append(lo)
        self.confined_max.append(hi)
        if settled and self.dispersion_step is None:
            self.dispersion_step = step
            self.dispersion_positions = env.swarm_state.positions[0].copy()


def _speeds(actions: Mapping[str, Any], agents: list[str], max_speed: float) -> np.ndarray:
    """(N,) commanded speeds (m/s) as the env applies them (clipped per component)."""
    still = np.zeros(2)
    stacked = np.stack([np.asarray(actions.get(a, still), dtype=np.float64) for a in agents])
    return max_speed * np.linalg.norm(np.clip(stacked, -1.0, 1.0), axis=-1)


class _Recorder:
    """Accumulates the recorded steps."""

    def __init__(self, agents: list[str], record_links: bool) -> None:
        self.agents = agents
        self.record_links = record_links
        self.link_phases: list[np.ndarray] = []
        self.steps: list[int] = []
        self.positions: list[np.ndarray] = []
        self.metrics: dict[str, list[Any]] = {}
        self.degrees: list[list[float]] = []
        self.rewards: list[np.ndarray] = []

    def record(
        self, step: int, env: Any, infos: Mapping[str, Mapping[str, Any]], rewards: np.ndarray
    ) -> None:
        self.steps.append(step)
        self.positions.append(env.swarm_state.positions[0].copy())
        first = next(iter(infos.values()), {})
        for key, value in first.items():
            if key.startswith(METRIC_PREFIX) and key != METRIC_PREFIX + PER_ROBOT_METRIC:
                self.metrics.setdefault(key[len(METRIC_PREFIX) :], []).append(value)
        self.degrees.append(
            [infos.get(a, {}).get(METRIC_PREFIX + PER_ROBOT_METRIC, np.nan) for a in self.agents]
        )
        self.rewards.append(rewards)
        if self.record_links:
            self.link_phases.append(link_matrix(env.swarm_state, len(self.agents)))
