"""Headless rendering of swarm frames in the style of the paper's Fig. 9.

Rendering reads only the explicit arrays of a :class:`Frame`; it never touches an env. matplotlib
and imageio are optional and imported lazily inside the functions that need them, so
``import swarm_env.render`` stays cheap and works without them. Figures are built with
``matplotlib.figure.Figure`` and an Agg canvas, never through pyplot, so the global backend and
pyplot's figure registry of other users are left alone.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "DependencyNotInstalled",
    "Frame",
    "INSTALL_HINT",
    "draw",
    "fit_limits",
    "render_rgb",
    "save_figure",
    "save_gif",
]

INSTALL_HINT = 'pip install "swarm-env[render]"'

BASE_NAME = "base"
OPERATOR_NAME = "operator"

# Colours (matplotlib colour specs). Reds/oranges/yellows are kept far apart in RGB so that the
# figure stays readable and pixel tests can tell them apart.
ROBOT_COLOR = "black"
D1_COLOR = "#1f3fbf"  # blue, solid: d1/2 (Fig. 9)
D2_COLOR = "#d62728"  # red, dashed: d2/2 (Fig. 9)
LINK_COLOR = "0.6"  # grey
TRAIL_COLOR = "#7f5fa8"  # muted purple, apart from the grey links
TRIANGLE_FACE_COLOR = "#fff59d"  # light yellow
TRIANGLE_EDGE_COLOR = "#e6c200"  # yellow
BASE_COLOR = "#d62728"  # red
OPERATOR_COLOR = "#ff8c00"  # orange
OTHER_RELAY_COLOR = "0.5"  # grey
BACKGROUND_COLOR = "white"

BASE_MARKER = "^"
OPERATOR_MARKER = "s"
OTHER_RELAY_MARKER = "D"

# Sizes: marker areas in points^2, line widths and font sizes in points.
ROBOT_MARKER_AREA_PT2 = 16.0
RELAY_MARKER_AREA_PT2 = 90.0
RANGE_LINE_WIDTH_PT = 0.8
LINK_LINE_WIDTH_PT = 0.9
TRIANGLE_EDGE_WIDTH_PT = 1.4
TRAIL_LINE_WIDTH_PT = 0.6
TRAIL_ALPHA = 0.7
LABEL_FONT_SIZE_PT = 6.0
LABEL_OFFSET_PT = (3.0, 3.0)
LEGEND_FONT_SIZE_PT = 6.0
LEGEND_FRAME_ALPHA = 0.85
LEGEND_ANCHOR_AXES = (1.02, 1.0)  # just right of the axes' top-right corner, axes fraction
TITLE_FONT_SIZE_PT = 9.0
AXIS_FONT_SIZE_PT = 7.0

# Draw order, bottom to top: shading must not hide links, robots sit above everything.
Z_TRIANGLE_FACE = 1.0
Z_TRAIL = 1.5
Z_RANGE = 2.0
Z_LINK = 3.0
Z_TRIANGLE_EDGE = 3.5
Z_RELAY = 4.0
Z_ROBOT = 5.0
Z_LABEL = 6.0

# Axis limits: fit the nodes, then pad by the larger of a fraction of the span and the robots'
# d2/2 range circle (plus a little), so the robots' own circles are never cut.
MARGIN_FRACTION = 0.08
RANGE_MARGIN_FACTOR = 1.15
EMPTY_HALF_WIDTH_M = 1.0  # view half-width when there is nothing to fit

# Multi-panel figures.
MAX_DEFAULT_COLUMNS = 3
PANEL_SIZE_IN = 4.0
FIGURE_DPI = 100

Limits = tuple[float, float, float, float]  # (xmin, xmax, ymin, ymax), metres


class DependencyNotInstalled(ImportError):
    """Raised when an optional rendering dependency (matplotlib, imageio) is missing."""


def _import_error(package: str, err: ImportError) -> DependencyNotInstalled:
    return DependencyNotInstalled(
        f"{package} is required for rendering but could not be imported ({err}); "
        f"install it with: {INSTALL_HINT}"
    )


def _matplotlib() -> tuple[Any, Any, Any, Any, Any]:
    """Import matplotlib lazily: (Figure, FigureCanvasAgg, collections, patches, lines)."""
    try:
        from matplotlib import collections, lines, patches
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:
        raise _import_error("matplotlib", err) from err
    return Figure, FigureCanvasAgg, collections, patches, lines


def _imageio_v3() -> Any:
    try:
        import imageio.v3 as iio
    except ImportError as err:
        raise _import_error("imageio", err) from err
    return iio


# --------------------------------------------------------------------------------------------
# Frame
# --------------------------------------------------------------------------------------------


def _float_array(name: str, value: Any, shape: tuple[int | None, ...], expected: str) -> np.ndarray:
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


def _positive(name: str, value: Any) -> float:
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


@dataclass(frozen=True, eq=False)
class Frame:
    """Everything needed to draw one frame; arrays are copied, read-only float64/int64.

    Nodes follow the package convention: robots ``0..N-1``, relays ``N..N+R-1``.

    Attributes:
        positions: (N, 2) robot positions [m].
        relay_positions: (R, 2) relay positions [m].
        relay_ranges: (R,) relay communication ranges [m], >= 0.
        relay_names: R names; ``"base"`` is drawn as a red triangle, ``"operator"`` as an orange
            square, any other name as a grey diamond.
        edges: (E, 2) node index pairs of the current links.
        triangles: (T, 3) robot index triples forming Complete Triplets (shaded).
        d1: Desired inter-agent distance [m]; drawn as a blue circle of radius d1/2.
        d2: Communication range [m]; drawn as a red dashed circle of radius d2/2.
        trails: (T_steps, N, 2) past robot positions [m], oldest first, or None.
        title: Panel title.
    """

    positions: np.ndarray  # (N, 2) float64
    relay_positions: np.ndarray  # (R, 2) float64
    relay_ranges: np.ndarray  # (R,) float64
    relay_names: tuple[str, ...]  # (R,)
    edges: np.ndarray  # (E, 2) int64
    triangles: np.ndarray  # (T, 3) int64
    d1: float
    d2: float
    trails: np.ndarray | None = None  # (T_steps, N, 2) float64
    title: str = ""

    def __post_init__(self) -> None:
        def put(field: str, value: Any) -> None:
            object.__setattr__(self, field, value)  # frozen: normalise once at construction

        positions = _float_array("positions", self.positions, (None, 2), "(N, 2)")
        n_robots = positions.shape[0]
        relay_positions = _float_array("relay_positions", self.relay_positions, (None, 2), "(R, 2)")
        n_relays = relay_positions.shape[0]
        relay_ranges = _float_array(
            "relay_ranges", self.relay_ranges, (n_relays,), f"(R,) = ({n_relays},)"
        )
        if np.any(relay_ranges < 0.0):
            raise ValueError(f"Frame.relay_ranges must be >= 0, got {relay_ranges.tolist()}")
        if isinstance(self.relay_names, str):
            raise ValueError(
                f"Frame.relay_names must be a sequence of R = {n_relays} strings, "
                f"got the single string {self.relay_names!r}"
            )
        names = tuple(self.relay_names)
        if len(names) != n_relays or not all(isinstance(s, str) for s in names):
            raise ValueError(
                f"Frame.relay_names must be a sequence of R = {n_relays} strings, got {names!r}"
            )
        n_nodes = n_robots + n_relays
        edges = _index_array(
            "edges", self.edges, 2, n_nodes, f"(E, 2) with indices < N+R = {n_nodes}"
        )
        triangles = _index_array(
            "triangles", self.triangles, 3, n_robots, f"(T, 3) with indices < N = {n_robots}"
        )
        put("d1", _positive("d1", self.d1))
        put("d2", _positive("d2", self.d2))
        if self.trails is not None:
            trails = _float_array(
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


# --------------------------------------------------------------------------------------------
# Drawing
# --------------------------------------------------------------------------------------------


def fit_limits(frames: Frame | Sequence[Frame]) -> Limits:
    """Axis limits fitting the robots, relays and trails of one or several frames with a margin.

    Relay range circles are deliberately not fitted (a base station's range may dwarf the swarm);
    they are clipped by the axes instead.

    Returns:
        (xmin, xmax, ymin, ymax) in metres.
    """
    frames = [frames] if isinstance(frames, Frame) else list(frames)
    if not frames:
        raise ValueError("fit_limits needs at least one frame, got an empty sequence")
    points = [f.node_positions for f in frames]
    points += [f.trails.reshape(-1, 2) for f in frames if f.trails is not None]
    pts = np.concatenate(points, axis=0)
    range_margin = RANGE_MARGIN_FACTOR * max(f.d2 for f in frames) / 2.0
    if pts.shape[0] == 0:
        half = max(EMPTY_HALF_WIDTH_M, range_margin)
        return (-half, half, -half, half)
    lo = pts.min(axis=0)
    hi = pts.max(axis=0)
    margin = max(MARGIN_FRACTION * float(np.max(hi - lo)), range_margin)
    return (
        float(lo[0] - margin),
        float(hi[0] + margin),
        float(lo[1] - margin),
        float(hi[1] + margin),
    )


def _relay_style(names: tuple[str, ...]) -> list[tuple[np.ndarray, str, str, str]]:
    """(mask, colour, marker, legend label) for each relay kind; a loop over kinds, not relays."""
    arr = np.asarray(names, dtype=object)
    is_base = arr == BASE_NAME
    is_operator = arr == OPERATOR_NAME
    return [
        (is_base, BASE_COLOR, BASE_MARKER, "base station"),
        (is_operator, OPERATOR_COLOR, OPERATOR_MARKER, "operator"),
        (~(is_base | is_operator), OTHER_RELAY_COLOR, OTHER_RELAY_MARKER, "relay"),
    ]


def _circles(
    collections: Any,
    ax: Axes,
    centres: np.ndarray,
    radius: np.ndarray | float,
    colors: Any,
    linestyle: str,
    zorder: float,
) -> Any:
    """Unfilled circles in data units (one collection, no per-agent artists)."""
    diameters = np.broadcast_to(2.0 * np.asarray(radius, dtype=np.float64), (centres.shape[0],))
    coll = collections.EllipseCollection(
        widths=diameters,
        heights=diameters,
        angles=np.zeros_like(diameters),
        units="xy",
        offsets=centres,
        offset_transform=ax.transData,
        facecolors="none",
        edgecolors=colors,
        linewidths=RANGE_LINE_WIDTH_PT,
        linestyles=linestyle,
        zorder=zorder,
    )
    ax.add_collection(coll, autolim=False)
    return coll


def draw(
    ax: Axes,
    frame: Frame,
    *,
    show_ranges: bool = True,
    show_relay_ranges: bool = True,
    show_legend: bool = True,
    limits: Limits | None = None,
) -> None:
    """Draw one frame into a matplotlib Axes in the style of the paper's Fig. 9.

    Args:
        ax: Target axes; only this axes is modified.
        frame: What to draw.
        show_ranges: Draw the d1/2 (blue, solid) and d2/2 (red, dashed) circles around robots.
        show_relay_ranges: Draw each relay's communication range as a dashed circle in its colour.
        show_legend: Add a small legend of the element kinds present.
        limits: (xmin, xmax, ymin, ymax) [m]; default :func:`fit_limits` of this frame. Pass the
            limits of a whole sequence to keep the view still across animation frames.
    """
    if not isinstance(frame, Frame):
        raise TypeError(f"draw expects a Frame, got {type(frame).__name__}")
    _, _, collections, patches, lines = _matplotlib()
    handles: list[Any] = []
    nodes = frame.node_positions
    pos = frame.positions

    if frame.triangles.shape[0]:
        polys = pos[frame.triangles]  # (T, 3, 2)
        ax.add_collection(
            collections.PolyCollection(
                polys,
                facecolors=TRIANGLE_FACE_COLOR,
                edgecolors="none",
                zorder=Z_TRIANGLE_FACE,
            ),
            autolim=False,
        )
        ax.add_collection(
            collections.PolyCollection(
                polys,
                facecolors="none",
                edgecolors=TRIANGLE_EDGE_COLOR,
                linewidths=TRIANGLE_EDGE_WIDTH_PT,
                zorder=Z_TRIANGLE_EDGE,
            ),
            autolim=False,
        )
        handles.append(
            patches.Patch(
                facecolor=TRIANGLE_FACE_COLOR,
                edgecolor=TRIANGLE_EDGE_COLOR,
                label="Complete Triplet",
            )
        )

    if frame.trails is not None and frame.n_robots:
        ax.add_collection(
            collections.LineCollection(
                np.swapaxes(frame.trails, 0, 1),
                colors=TRAIL_COLOR,
                linewidths=TRAIL_LINE_WIDTH_PT,
                alpha=TRAIL_ALPHA,
                zorder=Z_TRAIL,
            ),
            autolim=False,
        )
        handles.append(
            lines.Line2D([], [], color=TRAIL_COLOR, lw=TRAIL_LINE_WIDTH_PT, label="trail")
        )

    if show_ranges and frame.n_robots:
        _circles(collections, ax, pos, frame.d1 / 2.0, D1_COLOR, "-", Z_RANGE)
        _circles(collections, ax, pos, frame.d2 / 2.0, D2_COLOR, "--", Z_RANGE)
        handles.append(
            lines.Line2D([], [], color=D1_COLOR, lw=RANGE_LINE_WIDTH_PT, ls="-", label="$d_1/2$")
        )
        handles.append(
            lines.Line2D([], [], color=D2_COLOR, lw=RANGE_LINE_WIDTH_PT, ls="--", label="$d_2/2$")
        )

    if frame.edges.shape[0]:
        ax.add_collection(
            collections.LineCollection(
                nodes[frame.edges],
                colors=LINK_COLOR,
                linewidths=LINK_LINE_WIDTH_PT,
                zorder=Z_LINK,
            ),
            autolim=False,
        )
        handles.append(lines.Line2D([], [], color=LINK_COLOR, lw=LINK_LINE_WIDTH_PT, label="link"))

    for mask, color, marker, label in _relay_style(frame.relay_names):
        if not np.any(mask):
            continue
        rel = frame.relay_positions[mask]
        if show_relay_ranges:
            _circles(collections, ax, rel, frame.relay_ranges[mask], color, "--", Z_RANGE)
        ax.scatter(
            rel[:, 0],
            rel[:, 1],
            s=RELAY_MARKER_AREA_PT2,
            c=color,
            marker=marker,
            edgecolors="black",
            linewidths=0.5,
            zorder=Z_RELAY,
        )
        handles.append(
            lines.Line2D(
                [],
                [],
                color=color,
                marker=marker,
                ls="none",
                markeredgecolor="black",
                markeredgewidth=0.5,
                label=label,
            )
        )

    if frame.n_robots:
        ax.scatter(pos[:, 0], pos[:, 1], s=ROBOT_MARKER_AREA_PT2, c=ROBOT_COLOR, zorder=Z_ROBOT)
        handles.append(
            lines.Line2D([], [], color=ROBOT_COLOR, marker="o", ls="none", label="robot")
        )
        # matplotlib has no vectorised text; labels are a drawing cost only, not a hot path.
        for i, (x, y) in enumerate(pos.tolist()):
            ax.annotate(
                str(i + 1),
                (x, y),
                xytext=LABEL_OFFSET_PT,
                textcoords="offset points",
                fontsize=LABEL_FONT_SIZE_PT,
                color=ROBOT_COLOR,
                zorder=Z_LABEL,
            )

    xmin, xmax, ymin, ymax = fit_limits(frame) if limits is None else _check_limits(limits)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    # "box" shrinks the axes to the limits' aspect, so the fitted limits are kept exactly.
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]", fontsize=AXIS_FONT_SIZE_PT)
    ax.set_ylabel("y [m]", fontsize=AXIS_FONT_SIZE_PT)
    ax.tick_params(labelsize=AXIS_FONT_SIZE_PT)
    if frame.title:
        ax.set_title(frame.title, fontsize=TITLE_FONT_SIZE_PT)
    if show_legend and handles:
        # Outside the axes, not "best": it must never hide a node (the view is fitted tightly
        # to them) and must not jump between animation frames.
        ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=LEGEND_ANCHOR_AXES,
            borderaxespad=0.0,
            fontsize=LEGEND_FONT_SIZE_PT,
            framealpha=LEGEND_FRAME_ALPHA,
        )


def _check_limits(limits: Any) -> Limits:
    try:
        xmin, xmax, ymin, ymax = (float(v) for v in limits)
    except (TypeError, ValueError) as err:
        raise ValueError(f"limits must be (xmin, xmax, ymin, ymax), got {limits!r}") from err
    if not (
        all(math.isfinite(v) for v in (xmin, xmax, ymin, ymax)) and xmin < xmax and ymin < ymax
    ):
        raise ValueError(f"limits must be finite with xmin < xmax and ymin < ymax, got {limits!r}")
    return (xmin, xmax, ymin, ymax)


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return int(value)


def _frames(frames: Any, caller: str) -> list[Frame]:
    frames = list(frames)
    if not frames:
        raise ValueError(f"{caller} needs at least one frame, got an empty sequence")
    for k, f in enumerate(frames):
        if not isinstance(f, Frame):
            raise TypeError(f"{caller}: frames[{k}] must be a Frame, got {type(f).__name__}")
    return frames


def render_rgb(
    frame: Frame,
    *,
    width: int = 640,
    height: int = 640,
    dpi: int = 100,
    show_ranges: bool = True,
    show_relay_ranges: bool = True,
    show_legend: bool = True,
    limits: Limits | None = None,
) -> np.ndarray:
    """Render one frame off-screen to an RGB image.

    Args:
        frame: What to draw.
        width: Image width [px].
        height: Image height [px].
        dpi: Dots per inch; scales fonts and line widths relative to the image.
        show_ranges, show_relay_ranges, show_legend, limits: As in :func:`draw`.

    Returns:
        (height, width, 3) uint8 array; identical for identical inputs.
    """
    width = _positive_int("width", width)
    height = _positive_int("height", height)
    dpi = _positive_int("dpi", dpi)
    Figure, FigureCanvasAgg, _, _, _ = _matplotlib()
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor=BACKGROUND_COLOR)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw(
        ax,
        frame,
        show_ranges=show_ranges,
        show_relay_ranges=show_relay_ranges,
        show_legend=show_legend,
        limits=limits,
    )
    with warnings.catch_warnings():
        # Very small images cannot fit every decoration; the untightened layout is still valid.
        warnings.filterwarnings("ignore", message="Tight layout not applied", category=UserWarning)
        fig.tight_layout()
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    if rgba.shape[:2] != (height, width):
        raise RuntimeError(
            f"Agg produced an image of shape {rgba.shape[:2]}, expected ({height}, {width}); "
            f"try a dpi that divides width and height"
        )
    return np.ascontiguousarray(rgba[..., :3])


def save_figure(
    frames: Sequence[Frame],
    path: str | Path,
    *,
    ncols: int | None = None,
    titles: Sequence[str] | None = None,
    show_ranges: bool = True,
    show_relay_ranges: bool = True,
    same_limits: bool = False,
) -> Path:
    """Save several frames side by side as one image (e.g. initial / after dispersion / final).

    Args:
        frames: Panels in reading order.
        path: Output file; the format follows the suffix (PNG when there is none). Parent
            directories are created.
        ncols: Panels per row; default ``min(len(frames), 3)``.
        titles: One title per panel, overriding each frame's own title.
        show_ranges, show_relay_ranges: As in :func:`draw`.
        same_limits: Give every panel the limits fitting all frames (comparable scales).

    Returns:
        The path written.
    """
    frames = _frames(frames, "save_figure")
    n = len(frames)
    ncols = min(n, MAX_DEFAULT_COLUMNS) if ncols is None else _positive_int("ncols", ncols)
    if titles is not None:
        titles = list(titles)
        if len(titles) != n or not all(isinstance(t, str) for t in titles):
            raise ValueError(f"titles must be {n} strings (one per frame), got {titles!r}")
    Figure, FigureCanvasAgg, _, _, _ = _matplotlib()
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    fig = Figure(
        figsize=(PANEL_SIZE_IN * ncols, PANEL_SIZE_IN * nrows),
        dpi=FIGURE_DPI,
        facecolor=BACKGROUND_COLOR,
    )
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    limits = fit_limits(frames) if same_limits else None
    for k, ax in enumerate(axes):
        if k >= n:
            ax.set_axis_off()
            continue
        draw(
            ax,
            frames[k],
            show_ranges=show_ranges,
            show_relay_ranges=show_relay_ranges,
            limits=limits,
        )
        if titles is not None:
            ax.set_title(titles[k], fontsize=TITLE_FONT_SIZE_PT)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # bbox "tight" trims the blank bands that equal-aspect panels leave in a fixed grid.
    fig.savefig(
        path,
        format=path.suffix[1:].lower() or "png",
        facecolor=BACKGROUND_COLOR,
        bbox_inches="tight",
    )
    return path


def save_gif(
    frames: Sequence[Frame],
    path: str | Path,
    *,
    fps: int = 10,
    width: int = 640,
    height: int = 640,
    dpi: int = 100,
    show_ranges: bool = True,
    show_relay_ranges: bool = True,
) -> Path:
    """Save frames as a looping GIF animation through imageio.

    All frames share the limits fitting the whole sequence, so the camera stays still.

    Args:
        frames: Animation frames in time order.
        path: Output ``.gif`` file; parent directories are created.
        fps: Frames per second.
        width, height, dpi, show_ranges, show_relay_ranges: As in :func:`render_rgb`.

    Returns:
        The path written.
    """
    frames = _frames(frames, "save_gif")
    fps = _positive_int("fps", fps)
    iio = _imageio_v3()
    limits = fit_limits(frames)
    images = np.stack(
        [
            render_rgb(
                f,
                width=width,
                height=height,
                dpi=dpi,
                show_ranges=show_ranges,
                show_relay_ranges=show_relay_ranges,
                limits=limits,
            )
            for f in frames
        ]
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ms_per_s = 1000.0
    # duration is per frame in milliseconds (pillow plugin); loop=0 repeats forever.
    iio.imwrite(path, images, extension=".gif", duration=ms_per_s / fps, loop=0)
    return path


def triangles_of(positions: np.ndarray, d2: float) -> np.ndarray:
    """(T, 3) sorted robot triples mutually within d2 (Complete Triplets), each triangle once."""
    import scipy.sparse

    from swarm_env import graph

    n = positions.shape[0]
    edges = graph.node_edges(positions, np.zeros((0, 2)), np.zeros(0), d2)
    if len(edges) == 0:
        return np.zeros((0, 3), np.int64)
    i, j = edges[:, 0], edges[:, 1]
    ones = np.ones(len(edges), bool)
    adj = scipy.sparse.csr_matrix((np.r_[ones, ones], (np.r_[i, j], np.r_[j, i])), shape=(n, n))
    # Common neighbours k > j of each edge (i < j) close the triangle (i, j, k).
    common = adj[i].multiply(adj[j]).tocoo()
    keep = common.col > j[common.row]
    return np.stack([i[common.row[keep]], j[common.row[keep]], common.col[keep]], axis=1)


def frame_from_state(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    relay_names: Sequence[str],
    d1: float,
    d2: float,
    *,
    trails: np.ndarray | None = None,
    title: str = "",
) -> Frame:
    """A :class:`Frame` of one environment copy, derived from its state arrays alone.

    Args:
        positions: (N, 2) robot positions (m).
        relay_positions: (R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).
        relay_names: R relay names.
        d1: dispersion radius (m).
        d2: sensing radius (m).
        trails: optional (T_steps, N, 2) past positions.
        title: panel title.
    """
    from swarm_env import graph

    return Frame(
        positions=positions,
        relay_positions=relay_positions,
        relay_ranges=relay_ranges,
        relay_names=tuple(relay_names),
        edges=graph.node_edges(positions, relay_positions, relay_ranges, d2),
        triangles=triangles_of(positions, d2),
        d1=d1,
        d2=d2,
        trails=trails,
        title=title,
    )


def show(frame: Frame, figure: Any = None, *, fps: int = 20) -> Any:
    """Draw ``frame`` in a pyplot window (``human`` mode) and return the figure to reuse.

    On a non-interactive backend (headless, Agg) this draws off-screen and returns without error.
    """
    try:
        import matplotlib.pyplot as plt
    except ImportError as err:  # pragma: no cover - exercised only without matplotlib
        raise _import_error("matplotlib", err) from err
    if figure is None:
        figure = plt.figure()
    figure.clf()
    draw(figure.add_subplot(), frame)
    figure.canvas.draw_idle()
    if plt.get_backend().lower() != "agg":
        plt.pause(1.0 / fps)
    return figure


def close(figure: Any) -> None:
    """Close a figure opened by :func:`show`."""
    import matplotlib.pyplot as plt

    plt.close(figure)


def frame_from_env(
    env: Any, positions: np.ndarray, *, title: str = "", trails: np.ndarray | None = None
) -> Frame:
    """A :class:`Frame` of ``env``'s relays and radii with the robots at ``positions``.

    Args:
        env: a :class:`swarm_env.CompactFormationEnv` after ``reset``.
        positions: (N, 2) robot positions (m), e.g. a recorded step of a rollout.
        title: panel title.
        trails: optional (T_steps, N, 2) past positions.
    """
    return frame_from_state(
        positions,
        env.swarm_state.relay_positions[0],
        env.relay_ranges,
        env.relay_names,
        env.config.d1,
        env.config.d2,
        trails=trails,
        title=title,
    )
