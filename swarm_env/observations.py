"""Local observations: a robot's neighbourhood plus one communication hop, as a flat float32 vector.

:class:`ObservationLayout` is the one place that knows where each field sits; baselines and users
read fields by name (``layout.get(obs, "hop_theta")``), never by slicing with literals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import gymnasium
import numpy as np

from swarm_env import links
from swarm_env.geometry import HopTable, NeighborTable, Triplets

PHASES: tuple[int, ...] = (links.DISPERSING, links.CONFINED, links.NEW)
"""Link phases in the order of the one-hot columns of ``nbr_phase`` and ``hop_phase``."""


@dataclass(frozen=True)
class Field:
    """One named block of the observation vector."""

    name: str
    shape: tuple[int, ...]
    low: float
    high: float
    doc: str

    @property
    def size(self) -> int:
        """Number of scalars in the block."""
        return math.prod(self.shape)


@dataclass(frozen=True)
class ObservationLayout:
    """Layout of each robot's observation for ``K = max_neighbors`` slots.

    Slot ``s`` is the robot's s-th closest neighbour in range (robot or relay); entry ``(s, t)`` of
    a ``hop_*`` field is what neighbour ``s`` reports of its own t-th neighbour (relays report
    nothing). Empty and invalid entries are zeros. Positions are relative, in metres, in the common
    world orientation.

    Args:
        max_neighbors: slots K.
        position_bound: bound (m) on any relative position component: the largest link range.
    """

    max_neighbors: int
    position_bound: float

    @cached_property
    def fields(self) -> tuple[Field, ...]:
        """The fields, in storage order."""
        k, p, n_ph = self.max_neighbors, self.position_bound, len(PHASES)
        return (
            Field("nbr_rel_pos", (k, 2), -p, p, "q_j - q_i of neighbour j in slot s (m)"),
            Field("nbr_valid", (k,), 0.0, 1.0, "1 if slot s holds a neighbour"),
            Field("nbr_is_relay", (k,), 0.0, 1.0, "1 if the neighbour is a relay"),
            Field("nbr_phase", (k, n_ph), 0.0, 1.0, "one-hot link phase DISPERSING/CONFINED/NEW"),
            Field("nbr_pair_linked", (k, k), 0.0, 1.0, "1 if robot neighbours s and t are linked"),
            Field("nbr_pair_phase", (k, k, n_ph), 0.0, 1.0, "one-hot phase of link s-t, from s"),
            Field("hop_rel_pos", (k, k, 2), -p, p, "q_k - q_j: neighbour s's t-th neighbour k"),
            Field("hop_valid", (k, k), 0.0, 1.0, "1 if neighbour s reports a neighbour in slot t"),
            Field("hop_is_self", (k, k), 0.0, 1.0, "1 if that node k is this robot"),
            Field("hop_is_relay", (k, k), 0.0, 1.0, "1 if that node k is a relay"),
            Field("hop_is_my_neighbor", (k, k), 0.0, 1.0, "1 if k (not self) links to this robot"),
            Field("hop_theta", (k, k), -math.pi, math.pi, "signed theta_ijk measured at j (rad)"),
            Field("hop_phase", (k, k, n_ph), 0.0, 1.0, "one-hot phase of link j-k"),
            Field("hop_my_phase", (k, k, n_ph), 0.0, 1.0, "one-hot phase of own link to k"),
        )

    @cached_property
    def slices(self) -> dict[str, slice]:
        """Flat slice of each field."""
        out, start = {}, 0
        for f in self.fields:
            out[f.name] = slice(start, start + f.size)
            start += f.size
        return out

    @cached_property
    def shapes(self) -> dict[str, tuple[int, ...]]:
        """Shape of each field."""
        return {f.name: f.shape for f in self.fields}

    @property
    def size(self) -> int:
        """Length of the flat observation vector."""
        return sum(f.size for f in self.fields)

    def get(self, obs: np.ndarray, name: str) -> np.ndarray:
        """Field ``name`` of ``obs`` of shape (..., size), reshaped to (..., *shape)."""
        if name not in self.slices:
            raise KeyError(f"unknown observation field {name!r}; fields: {', '.join(self.slices)}")
        obs = np.asarray(obs)
        if obs.shape[-1] != self.size:
            raise ValueError(
                f"obs has last dimension {obs.shape[-1]}, expected {self.size} for this layout"
            )
        return obs[..., self.slices[name]].reshape(obs.shape[:-1] + self.shapes[name])

    def space(self) -> gymnasium.spaces.Box:
        """The observation space (bounds per field)."""
        low = np.concatenate([np.full(f.size, f.low, np.float32) for f in self.fields])
        high = np.concatenate([np.full(f.size, f.high, np.float32) for f in self.fields])
        return gymnasium.spaces.Box(low=low, high=high, dtype=np.float32)

    def describe(self) -> str:
        """A markdown table of the layout (used in the docs)."""
        rows = ["| field | shape | offset | meaning |", "|---|---|---|---|"]
        for f in self.fields:
            rows.append(f"| `{f.name}` | {f.shape} | {self.slices[f.name].start} | {f.doc} |")
        return "\n".join(rows)


def one_hot_phase(phase: np.ndarray) -> np.ndarray:
    """(..., len(PHASES)) float32 one-hot of int8 link phases; NONE is all zeros."""
    return (phase[..., None] == np.asarray(PHASES, dtype=phase.dtype)).astype(np.float32)


def build_observations(
    layout: ObservationLayout,
    table: NeighborTable,
    phase: np.ndarray,
    triplets: Triplets,
    hop: HopTable,
) -> np.ndarray:
    """Every robot's observation.

    Args:
        layout: the layout.
        table: neighbour tables, (B, N, K) slots.
        phase: (B, N, K) int8 link phases.
        triplets: triplets centred on each robot (its neighbour pairs).
        hop: the 2-hop table.

    Returns:
        (B, N, layout.size) float32.
    """
    batch, n = table.ids.shape[:2]
    obs = np.empty((batch, n, layout.size), dtype=np.float32)
    values = {
        "nbr_rel_pos": table.rel,
        "nbr_valid": table.valid,
        "nbr_is_relay": table.is_relay,
        "nbr_pair_linked": triplets.complete,
        "hop_rel_pos": hop.rel,
        "hop_valid": hop.valid,
        "hop_is_self": hop.is_self,
        "hop_is_relay": hop.is_relay,
        "hop_is_my_neighbor": hop.is_my_neighbor,
        "hop_theta": hop.theta,
    }
    phases = {
        "nbr_phase": phase,
        "nbr_pair_phase": hop.pair_phase,
        "hop_phase": hop.phase,
        "hop_my_phase": hop.my_phase,
    }
    for name, sl in layout.slices.items():
        if name in phases:
            # One-hot columns written in place: 3x faster than one_hot_phase's (..., 3) compare
            # and the copy of its result, the same values.
            view = obs[..., sl].reshape(phases[name].shape + (len(PHASES),))
            for column, value in enumerate(PHASES):
                view[..., column] = phases[name] == value
        else:
            obs[..., sl] = values[name].reshape(batch, n, -1)
    return obs
