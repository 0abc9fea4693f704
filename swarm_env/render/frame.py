"""The :class:`Frame`: the explicit arrays one picture is drawn from, checked once on construction.

A frame never refers to an env; it copies what it is given, so the env may move on afterwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def float_array(name: str, value: Any, shape: tuple[int | None, ...], expected: str) -> np.ndarray:
    """Read-only float64 copy of ``value`` with ``shape`` (None: any length), finite."""
    try:
        arr = np.array(value, dtype=np.float64)  # copy: the env may mutate its state afterwards
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"Frame.{name} must be a numeric array of shape {expected}: {err}"
        ) from err
    if arr.size == 0 and arr.ndim != len(shape):
        arr = arr.reshape(tuple(0 if s is None else s for s in shape))
    if arr.ndim != len(shape) or any(
        s is not None and a != s for a, s in zip(arr.shape, shape, strict=True)
    ):
        raise ValueError(f"Frame.{name} must have shape {expected}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Frame.{name} must be finite, got non-finite values")
    arr.setflags(write=False)
    return arr


def _index_array(name: str, value: Any, width: int, n_nodes: int, expected: str) -> np.ndarray:
    """Read-only int64 copy of ``value`` of shape (M, width) with indices in [0, n_nodes)."""
    try:
        arr = np.array(value)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"Frame.{name} must be an integer array of shape {expected}: {err}"
        ) from err
    if arr.size == 0:
        arr = np.empty((0, width), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"Frame.{name} must have shape {expected}, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"Frame.{name} must have an integer dtype, got dtype {arr.dtype}")
    if arr.size and (arr.min() < 0 or arr.max() >= n_nodes):
        raise ValueError(
            f"Frame.{name} indices must lie in [0, {n_nodes}), got range [{arr.min()}, {arr.max()}]"
        )
    arr = arr.astype(np.int64)
    arr.setflags(write=False)
    return arr


def positive_distance(name: str, value: Any) -> float:
    """``value`` as a finite distance > 0 (m), or a ValueError naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"Frame.{name} must be a positive distance in metres, got {value!r}"
        ) from err
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(
            f"Frame.{name} must be a finite positive distance in metres, got {value!r}"
        )
    return x


def _relay_names(value: Any, n_relays: int) -> tuple[str, ...]:
    if isinstance(value, str):
        raise ValueError(
            f"Frame.relay_names must be a sequence of R = {n_relays} strings, "
            f"got the single string {value!r}"
        )
    names = tuple(value)
    if len(names) != n_relays or not all(isinstance(s, str) for s in names):
        raise ValueError(
            f"Frame.relay_names must be a sequence of R = {n_relays} strings, got {names!r}"
        )
    return names


@dataclass(frozen=True, eq=False)
class Frame:
    """Everything needed to draw one frame; arrays are copied, read-only float64/int64.

    Nodes follow the package convention: robots ``0..N-1``, relays ``N..N+R-1``.

    Attributes:
        positions: (N, 2) robot positions (m).
        relay_positions: (R, 2) relay positions (m).
        relay_ranges: (R,) relay communication ranges (m), >= 0.
        relay_names: R names; ``"base"`` is drawn as a red triangle, ``"operator"`` as an orange
            square, any other name as a grey diamond.
        edges: (E, 2) node index pairs of the current links.
        triangles: (T, 3) robot index triples forming Complete Triplets (three links within d2),
            shaded yellow.
        band_triangles: (T_b, 3) robot index triples whose three sides lie in psi's band
            (d1 - eta, d1 + eta): the triangles of G(d1, d2), shaded green over the others.
            Keyword only; none by default.
        d1: dispersion radius (m); drawn as a blue circle of radius d1/2 around each robot.
        d2: sensing radius (m); drawn as a red dashed circle of radius d2/2 around each robot,
            so two robots are linked when their red circles touch.
        trails: (T_steps, N, 2) past robot positions (m), oldest first, or None.
        title: panel title.
    """

    positions: np.ndarray  # (N, 2) float64
    relay_positions: np.ndarray  # (R, 2) float64
    relay_ranges: np.ndarray  # (R,) float64
    relay_names: tuple[str, ...]  # (R,)
    edges: np.ndarray  # (E, 2) int64
    triangles: np.ndarray  # (T, 3) int64
    band_triangles: np.ndarray = field(default=(), kw_only=True)  # (T_b, 3) int64
    d1: float
    d2: float
    trails: np.ndarray | None = None  # (T_steps, N, 2) float64
    title: str = ""

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)  # frozen: normalise once at construction

        positions = float_array("positions", self.positions, (None, 2), "(N, 2)")
        n_robots = positions.shape[0]
        relay_positions = float_array("relay_positions", self.relay_positions, (None, 2), "(R, 2)")
        n_relays = relay_positions.shape[0]
        relay_ranges = float_array(
            "relay_ranges", self.relay_ranges, (n_relays,), f"(R,) = ({n_relays},)"
        )
        if np.any(relay_ranges < 0.0):
            raise ValueError(f"Frame.relay_ranges must be >= 0, got {relay_ranges.tolist()}")
        names = _relay_names(self.relay_names, n_relays)
        n_nodes = n_robots + n_relays
        edges = _index_array(
            "edges", self.edges, 2, n_nodes, f"(E, 2) with indices < N+R = {n_nodes}"
        )
        robots = f"indices < N = {n_robots}"
        triangles = _index_array("triangles", self.triangles, 3, n_robots, f"(T, 3) with {robots}")
        band = _index_array(
            "band_triangles", self.band_triangles, 3, n_robots, f"(T_b, 3) with {robots}"
        )
        put("d1", positive_distance("d1", self.d1))
        put("d2", positive_distance("d2", self.d2))
        if self.trails is not None:
            trails = float_array(
                "trails", self.trails, (None, n_robots, 2), f"(T_steps, N={n_robots}, 2)"
            )
            put("trails", trails)
        if not isinstance(self.title, str):
            raise ValueError(f"Frame.title must be a str, got {type(self.title).__name__}")
        put("positions", positions)
        put("relay_positions", relay_positions)
        put("relay_ranges", relay_ranges)
        put("relay_names", names)
        put("edges", edges)
        put("triangles", triangles)
        put("band_triangles", band)

    @property
    def n_robots(self) -> int:
        """Number of robots N."""
        return int(self.positions.shape[0])

    @property
    def n_relays(self) -> int:
        """Number of relays R."""
        return int(self.relay_positions.shape[0])

    @property
    def node_positions(self) -> np.ndarray:
        """(N + R, 2) positions of all nodes, robots first."""
        return np.concatenate([self.positions, self.relay_positions], axis=0)
