"""The values a scenario is made of: static relays, the start itself, and the argument checks.

Link rule (docs/architecture.md): two robots are linked when their distance is ``<= d2``; a relay
and any node when their distance is ``<= range`` of that relay; two relays when it is ``<=`` the
larger of their ranges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

COORDINATE_LIMIT_M: float = 1e6
"""Largest |coordinate| or length (m) of a start, a relay or a link radius. float64 resolves
about 1e-10 m at 1e6 m, far below a step (max_speed * dt, centimetres); at 1e15 m a 1 cm step
would vanish in rounding, and lengths beyond float32's 3.4e38 make the observation bounds
infinite. A run can leave this box only by travelling farther than max_speed * dt * max_steps."""


@dataclass(frozen=True)
class Relay:
    """A static relay node (Section 6.1): the base station or a human operator.

    Attributes:
        name: label, e.g. ``"base"`` or ``"operator"``.
        position: ``(x, y)`` (m).
        range: communication range (m), > 0; see the module's link rule.
    """

    name: str
    position: tuple[float, float]
    range: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Relay name must be a non-empty string, got {self.name!r}")
        try:
            x, y = (float(v) for v in self.position)
        except (TypeError, ValueError):
            raise ValueError(
                f"Relay {self.name!r}: position must be a pair (x, y) of numbers in metres, "
                f"got {self.position!r}"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"Relay {self.name!r}: position must be finite, got {self.position!r}")
        if max(abs(x), abs(y)) > COORDINATE_LIMIT_M:
            raise ValueError(
                f"Relay {self.name!r}: position must lie within {COORDINATE_LIMIT_M:g} m of the "
                f"origin per axis (float64 rounding), got {self.position!r}"
            )
        object.__setattr__(self, "position", (x, y))
        if isinstance(self.range, bool) or not isinstance(self.range, (int, float, np.floating)):
            raise TypeError(f"Relay {self.name!r}: range must be a number, got {self.range!r}")
        if not (math.isfinite(self.range) and 0.0 < self.range <= COORDINATE_LIMIT_M):
            raise ValueError(
                f"Relay {self.name!r}: range must be a finite distance > 0 m, at most "
                f"{COORDINATE_LIMIT_M:g} m, got {self.range!r}"
            )
        object.__setattr__(self, "range", float(self.range))


@dataclass(frozen=True, eq=False)
class Scenario:
    """Initial conditions of one episode.

    Attributes:
        name: scenario name (one of :data:`swarm_env.scenarios.SCENARIO_NAMES`, or a user's
            label).
        positions: (N, 2) float64 robot positions (m), read-only; robot ``i`` is node ``i``.
        relays: static relays, nodes ``N .. N + R - 1`` in this order.
    """

    name: str
    positions: np.ndarray  # (N, 2) float64, m
    relays: tuple[Relay, ...] = ()

    def __post_init__(self) -> None:
        positions = validated_positions(self.positions, "positions")
        positions.flags.writeable = False
        object.__setattr__(self, "positions", positions)
        relays = tuple(self.relays)
        for k, relay in enumerate(relays):
            if not isinstance(relay, Relay):
                raise TypeError(f"relays[{k}] must be a Relay, got {type(relay).__name__}")
        object.__setattr__(self, "relays", relays)

    @property
    def n_agents(self) -> int:
        """Number of robots N."""
        return int(self.positions.shape[0])


def validated_positions(positions: ArrayLike, arg: str) -> np.ndarray:
    """Copy of ``positions`` as (N, 2) float64, checked finite and free of coincident robots.

    Args:
        positions: (N, 2) robot positions (m).
        arg: the argument's name, for the error messages.

    Raises:
        ValueError: on a bad shape, a non-finite coordinate or coincident robots; the message
            names the offending robots.
    """
    try:
        array = np.array(positions, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{arg} must be an (N, 2) array of numbers in metres: {err}") from None
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 1:
        raise ValueError(f"{arg} must be an (N, 2) array with N >= 1, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array).all(axis=1))
    if bad.size:
        raise ValueError(
            f"{arg} must be finite; robots {bad.tolist()} have non-finite coordinates "
            f"{array[bad].tolist()}"
        )
    far = np.flatnonzero((np.abs(array) > COORDINATE_LIMIT_M).any(axis=1))
    if far.size:
        raise ValueError(
            f"{arg} must lie within {COORDINATE_LIMIT_M:g} m of the origin per axis (beyond it "
            f"float64 rounding eats the steps); robots {far.tolist()} are at "
            f"{array[far].tolist()}; shift the start towards the origin"
        )
    order = np.lexsort((array[:, 1], array[:, 0]))
    ordered = array[order]
    same = np.flatnonzero((ordered[1:] == ordered[:-1]).all(axis=1))
    if same.size:
        pairs = np.sort(np.stack([order[same], order[same + 1]], axis=1), axis=1)
        listed = ", ".join(f"({i}, {j}) at {tuple(array[i].tolist())}" for i, j in pairs)
        raise ValueError(f"{arg} must not contain coincident robots; robot pairs {listed} coincide")
    return array


def check_n_agents(n_agents: int) -> None:
    """Raise unless ``n_agents`` is an int >= 1."""
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)):
        raise TypeError(f"n_agents must be an int, got {n_agents!r}")
    if n_agents < 1:
        raise ValueError(f"n_agents must be >= 1, got n_agents={n_agents}")


def check_radii(d1: float, d2: float) -> None:
    """Raise unless the dispersion radius d1 and the sensing radius d2 are finite, > 0, d1 <= d2."""
    for arg, value in (("d1", d1), ("d2", d2)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
            raise TypeError(f"{arg} must be a number of metres, got {value!r}")
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{arg} must be a finite distance > 0 m, got {value!r}")
    if d1 > d2:
        raise ValueError(f"need d1 <= d2 (d1 = xi * d2 with 0 < xi <= 1), got d1={d1}, d2={d2}")


def check_rng(rng: object, arg: str = "rng") -> None:
    """Raise unless ``rng`` is a ``numpy.random.Generator``."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"{arg} must be a numpy.random.Generator, got {type(rng).__name__}")
