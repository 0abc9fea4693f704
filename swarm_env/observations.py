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
from swarm_env.config import OBSERVATION_KINDS
from swarm_env.geometry import HopTable, NeighborTable, Triplets

PHASES: tuple[int, ...] = (links.DISPERSING, links.CONFINED, links.NEW)
"""Link phases in the order of the one-hot columns of ``nbr_phase`` and ``hop_phase``."""
REACH_FIELD: str = "nbr_reach"
"""The field of each slot's link reach (m), laid out last and only when the robots' sensing radii
differ (``EnvConfig.d2_spread > 0``): the default layout, the compiled kernel's and the shipped
checkpoints', does not have it."""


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


class FieldLayout:
    """Named float32 blocks of a flat vector: slices, shapes, bounds and reads by name.

    Subclasses define ``fields`` (:class:`Field` in storage order) and name what they lay out in
    error messages (``FIELD_KIND``, ``ARRAY_NAME``).
    """

    FIELD_KIND = "observation"
    ARRAY_NAME = "obs"

    @property
    def fields(self) -> tuple[Field, ...]:
        """The fields in storage order (defined by each subclass)."""
        raise NotImplementedError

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

    @cached_property
    def size(self) -> int:
        """Length of the flat vector."""
        return sum(f.size for f in self.fields)

    def get(self, values: np.ndarray, name: str) -> np.ndarray:
        """Field ``name`` of ``values`` of shape (..., size), reshaped to (..., *shape)."""
        if name not in self.slices:
            raise KeyError(
                f"unknown {self.FIELD_KIND} field {name!r}; fields: {', '.join(self.slices)}"
            )
        values = np.asarray(values)
        if values.shape[-1] != self.size:
            raise ValueError(
                f"{self.ARRAY_NAME} has last dimension {values.shape[-1]}, expected {self.size} "
                "for this layout"
            )
        return values[..., self.slices[name]].reshape(values.shape[:-1] + self.shapes[name])

    def space(self) -> gymnasium.spaces.Box:
        """The Box of the vector (bounds per field)."""
        low = np.concatenate([np.full(f.size, f.low, np.float32) for f in self.fields])
        high = np.concatenate([np.full(f.size, f.high, np.float32) for f in self.fields])
        return gymnasium.spaces.Box(low=low, high=high, dtype=np.float32)

    def describe(self) -> str:
        """A markdown table of the layout (used in the docs)."""
        rows = ["| field | shape | offset | meaning |", "|---|---|---|---|"]
        for f in self.fields:
            rows.append(f"| `{f.name}` | {f.shape} | {self.slices[f.name].start} | {f.doc} |")
        return "\n".join(rows)


@dataclass(frozen=True)
class ObservationLayout(FieldLayout):
    """Layout of each robot's observation for ``K = max_neighbors`` slots.

    Slot ``s`` is the robot's s-th closest neighbour in range (robot or relay); entry ``(s, t)`` of
    a ``hop_*`` field is what neighbour ``s`` reports of its own t-th neighbour (relays report
    nothing). Empty and invalid entries are zeros. Positions are relative, in metres, in the common
    world orientation.

    Args:
        max_neighbors: slots K.
        position_bound: bound (m) on any relative position component: the largest link range.
        kind: one of :data:`OBSERVATION_KINDS`.
        per_robot_reach: append :data:`REACH_FIELD` (``nbr_reach``, (K,)): the reach of each
            slot's link, ``min(r_i, r_j)`` for a robot (each robot's radius travels in its
            one-hop report, so the entry reads 0 when that report is lost or the robot has
            failed), the relay's range for a relay, 0 for an empty slot. Set when the radii are
            drawn per robot (``EnvConfig.d2_spread > 0``); every other field keeps its offset.
    """

    max_neighbors: int
    position_bound: float
    kind: str = "two_hop"
    per_robot_reach: bool = False

    def __post_init__(self) -> None:
        if self.kind not in OBSERVATION_KINDS:
            raise ValueError(f"observation kind must be one of {OBSERVATION_KINDS}, got "
                             f"{self.kind!r}")

    @cached_property
    def fields(self) -> tuple[Field, ...]:
        """The fields, in storage order (:data:`REACH_FIELD` last, when laid out)."""
        reach = (
            (Field(REACH_FIELD, (self.max_neighbors,), 0.0, self.position_bound,
                   "reach of the link to slot s (m): min(r_i, r_j), a relay's range; 0 if "
                   "empty or unreported"),)
            if self.per_robot_reach
            else ()
        )
        return self._kind_fields() + reach

    @cached_property
    def base_size(self) -> int:
        """Floats of every field but :data:`REACH_FIELD`: the whole vector of the same layout
        without drawn radii. The reach is laid out last, so these lead at the same offsets, and
        a policy trained without ``d2_spread`` reads them unchanged under it."""
        return self.size - (self.max_neighbors if self.per_robot_reach else 0)

    def _kind_fields(self) -> tuple[Field, ...]:
        k, p, n_ph = self.max_neighbors, self.position_bound, len(PHASES)
        if self.kind == "local":
            pairs = k * (k - 1) / 2
            return (
                Field("nbr_rel_pos", (k, 2), -p, p, "q_j - q_i of neighbour j in slot s (m)"),
                Field("nbr_valid", (k,), 0.0, 1.0, "1 if slot s holds a neighbour"),
                Field("nbr_is_relay", (k,), 0.0, 1.0, "1 if the neighbour is a relay"),
                Field("nbr_phase", (k, n_ph), 0.0, 1.0,
                      "one-hot link phase DISPERSING/CONFINED/NEW"),
                Field("nbr_protected", (k,), 0.0, 1.0,
                      "1 if the link is protected (held since reset or CONFINED)"),
                Field("nbr_shared", (k,), 0.0, k - 1,
                      "robot neighbours of this robot that neighbour s is linked to"),
                Field("nbr_degree", (k,), 0.0, k, "robots in neighbour s's table"),
                Field("nbr_band_links", (k,), 0.0, k, "neighbour s's links in (d1-eta, d1+eta)"),
                Field("nbr_band_triangles", (k,), 0.0, pairs,
                      "in-band triangles neighbour s is a vertex of"),
            )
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

def one_hot_phase(phase: np.ndarray) -> np.ndarray:
    """(..., len(PHASES)) float32 one-hot of int8 link phases; NONE is all zeros."""
    return (phase[..., None] == np.asarray(PHASES, dtype=phase.dtype)).astype(np.float32)


OBS_BLOCK_ROWS: int = 128
"""Robots whose observations are assembled at a time (speed only): a block's gathered fields
(about 5 KiB per robot at K = 8, next to its 4.5 KiB observation row) then stay in the CPU cache
between their gather and their copy into the observation rows. Chosen by hand measurement (no
benchmark measures it yet): ``benchmarks/results/observation_blocks.md``."""


def _check_out(out: np.ndarray | None, expected: tuple[int, ...]) -> None:
    if out is not None and (
        not isinstance(out, np.ndarray)
        or out.shape != expected
        or out.dtype != np.float32
        or not out.flags.c_contiguous
    ):
        got = f"{out.dtype} {out.shape}" if isinstance(out, np.ndarray) else type(out).__name__
        raise ValueError(f"out must be a C-contiguous float32 array of shape {expected}, got {got}")


def _check_reach(layout: ObservationLayout, reach: np.ndarray | None) -> None:
    if layout.per_robot_reach and reach is None:
        raise ValueError(
            f"this layout has the {REACH_FIELD!r} field (per-robot radii, d2_spread > 0): pass "
            "reach=swarm_env.geometry.slot_reach(...)"
        )
    if reach is not None and not layout.per_robot_reach:
        raise ValueError(
            f"reach was given, but this layout has no {REACH_FIELD!r} field (build it with "
            "per_robot_reach=True)"
        )


def build_local_observations(
    layout: ObservationLayout,
    table: NeighborTable,
    phase: np.ndarray,
    protected: np.ndarray,
    triplets: Triplets,
    band_link: np.ndarray,
    band_triangles: np.ndarray,
    *,
    out: np.ndarray | None = None,
    reach: np.ndarray | None = None,
) -> np.ndarray:
    """Every robot's ``local`` observation (:data:`swarm_env.config.OBSERVATION_KINDS`).

    A robot's own summaries are not stored: its slots already tell them (its degree is its robot
    slots, its band links the slots in the band, its triangles the ``nbr_shared`` entries).

    Args:
        layout: a ``local`` layout.
        table: neighbour tables, (B, N, K) slots.
        phase: (B, N, K) int8 link phases.
        protected: (B, N, K) bool, the slot's link is protected.
        triplets: triplets centred on each robot.
        band_link: (B, N, K) bool, the slot's link lies in the band.
        band_triangles: (B, N) in-band triangles of each robot.
        out: optional (B, N, layout.size) float32 array to write into.
        reach: (B, N, K) link reach of each slot (m, :func:`swarm_env.geometry.slot_reach`);
            needed exactly when the layout has :data:`REACH_FIELD`.
    """
    batch, n, k = table.ids.shape
    _check_out(out, (batch, n, layout.size))
    _check_reach(layout, reach)
    robot = table.robot
    # Each robot's summaries, gathered by its neighbours (zeros for relays and empty slots).
    own = np.stack(
        [robot.sum(axis=-1), band_link.sum(axis=-1), band_triangles], axis=-1
    ).astype(np.float32)
    padded = np.concatenate([own, np.zeros((batch, 1, own.shape[-1]), np.float32)], axis=1)
    rows = np.where(robot, table.ids, n)
    told = np.take_along_axis(padded, rows.reshape(batch, n * k, 1), axis=1)
    told = told.reshape(batch, n, k, -1)
    values = {
        "nbr_rel_pos": table.rel,
        "nbr_valid": table.valid,
        "nbr_is_relay": table.is_relay,
        "nbr_phase": one_hot_phase(phase),
        "nbr_protected": protected & robot,
        "nbr_shared": triplets.complete.sum(axis=-1),
        "nbr_degree": told[..., 0],
        "nbr_band_links": told[..., 1],
        "nbr_band_triangles": told[..., 2],
        REACH_FIELD: reach,
    }
    if out is None:
        out = np.empty((batch, n, layout.size), dtype=np.float32)
    for name, sl in layout.slices.items():
        out[..., sl] = np.reshape(values[name], (batch, n, -1))
    return out


def build_observations(
    layout: ObservationLayout,
    table: NeighborTable,
    phase: np.ndarray,
    triplets: Triplets,
    hop: HopTable,
    *,
    out: np.ndarray | None = None,
    reach: np.ndarray | None = None,
) -> np.ndarray:
    """Every robot's observation.

    Args:
        layout: the layout.
        table: neighbour tables, (B, N, K) slots.
        phase: (B, N, K) int8 link phases.
        triplets: triplets centred on each robot (its neighbour pairs).
        hop: the 2-hop table.
        out: optional C-contiguous (B, N, layout.size) float32 array to write into (every entry
            is overwritten); a new array when ``None``.
        reach: (B, N, K) link reach of each slot (m, :func:`swarm_env.geometry.slot_reach`);
            needed exactly when the layout has :data:`REACH_FIELD`.

    Returns:
        (B, N, layout.size) float32: ``out`` when given.
    """
    batch, n, k = table.ids.shape
    expected = (batch, n, layout.size)
    _check_out(out, expected)
    _check_reach(layout, reach)
    rows = batch * n
    n_ph = len(PHASES)
    # Each robot's own fields as float32 rows plus a zero sentinel row: the nbr_* fields are a
    # robot's own rows and the hop_* fields its neighbours' rows, gathered whole and already in
    # float32. One contiguous source per field keeps every copy into obs a long run.
    source = {}
    for name, value in (("rel_pos", table.rel), ("valid", table.valid),
                        ("is_relay", table.is_relay)):
        value = value.reshape(rows, -1)
        source[name] = np.zeros((rows + 1, value.shape[1]), np.float32)
        source[name][:-1] = value
    # One-hot phases by slot + 1, so a slot lookup (0 = absent) reads zeros or the phase's row.
    by_slot = np.zeros((rows + 1, k + 1, n_ph), np.float32)
    for column, value in enumerate(PHASES):
        by_slot[:-1, 1:, column] = phase.reshape(rows, k) == value
    source["phase"] = np.ascontiguousarray(by_slot[:, 1:]).reshape(rows + 1, n_ph * k)
    by_slot = by_slot.reshape(-1, n_ph)
    eye = np.eye(k + 1, k, -1, dtype=np.float32)  # row slot + 1 is that slot's indicator
    first = np.arange(rows).reshape(rows, 1, 1) * (k + 1)  # row 0 of each robot's by_slot
    hop_rows = hop.rows.reshape(rows, k)
    # name -> (lo, hi) -> that block's (hi - lo, ...) values.
    fields = {
        "nbr_rel_pos": lambda lo, hi: source["rel_pos"][lo:hi],
        "nbr_valid": lambda lo, hi: source["valid"][lo:hi],
        "nbr_is_relay": lambda lo, hi: source["is_relay"][lo:hi],
        "nbr_phase": lambda lo, hi: source["phase"][lo:hi],
        "nbr_pair_linked": lambda lo, hi: triplets.complete.reshape(rows, -1)[lo:hi],
        "nbr_pair_phase": lambda lo, hi: by_slot.take(
            hop_rows[lo:hi, :, None] * (k + 1) + hop.pair_slot.reshape(rows, k, k)[lo:hi], axis=0
        ),
        "hop_rel_pos": lambda lo, hi: source["rel_pos"].take(hop_rows[lo:hi], axis=0),
        "hop_valid": lambda lo, hi: source["valid"].take(hop_rows[lo:hi], axis=0),
        "hop_is_self": lambda lo, hi: eye.take(hop.self_slot.reshape(rows, k)[lo:hi], axis=0),
        "hop_is_relay": lambda lo, hi: source["is_relay"].take(hop_rows[lo:hi], axis=0),
        "hop_is_my_neighbor": lambda lo, hi: hop.is_my_neighbor.reshape(rows, -1)[lo:hi],
        "hop_theta": lambda lo, hi: hop.theta.reshape(rows, -1)[lo:hi],
        "hop_phase": lambda lo, hi: source["phase"].take(hop_rows[lo:hi], axis=0),
        "hop_my_phase": lambda lo, hi: by_slot.take(
            first[lo:hi] + hop.my_slot.reshape(rows, k, k)[lo:hi], axis=0
        ),
        REACH_FIELD: lambda lo, hi: np.reshape(reach, (rows, k))[lo:hi],
    }
    if out is None:
        out = np.empty(expected, dtype=np.float32)
    obs = out.reshape(rows, layout.size)  # a view: out is C-contiguous
    for lo in range(0, rows, OBS_BLOCK_ROWS):
        hi = min(lo + OBS_BLOCK_ROWS, rows)
        for name, sl in layout.slices.items():
            obs[lo:hi, sl] = fields[name](lo, hi).reshape(hi - lo, -1)
    return out
