"""Drawing one :class:`Frame` into a matplotlib Axes, layer by layer, and fitting the view.

Each ``_draw_*`` helper adds one kind of element as a single collection (no per-robot artists,
except the labels) and returns the legend handles of what it drew.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm_env.render import style
from swarm_env.render.deps import Matplotlib, matplotlib
from swarm_env.render.frame import Frame

if TYPE_CHECKING:
    from matplotlib.axes import Axes

Limits = tuple[float, float, float, float]  # (xmin, xmax, ymin, ymax), m


def fit_limits(frames: Frame | Sequence[Frame]) -> Limits:
    """Axis limits fitting the robots, relays and trails of one or several frames with a margin.

    Relay range circles are deliberately not fitted (a base station's range may dwarf the swarm);
    they are clipped by the axes instead.

    Returns:
        (xmin, xmax, ymin, ymax) (m).
    """
    frames = [frames] if isinstance(frames, Frame) else list(frames)
    if not frames:
        raise ValueError("fit_limits needs at least one frame, got an empty sequence")
    points = [f.node_positions for f in frames]
    points += [f.trails.reshape(-1, 2) for f in frames if f.trails is not None]
    pts = np.concatenate(points, axis=0)
    range_margin = style.RANGE_MARGIN_FACTOR * max(f.d2 for f in frames) / 2.0
    if pts.shape[0] == 0:
        half = max(style.EMPTY_HALF_WIDTH_M, range_margin)
        return (-half, half, -half, half)
    lo = pts.min(axis=0)
    hi = pts.max(axis=0)
    margin = max(style.MARGIN_FRACTION * float(np.max(hi - lo)), range_margin)
    return (
        float(lo[0] - margin),
        float(hi[0] + margin),
        float(lo[1] - margin),
        float(hi[1] + margin),
    )


def check_limits(limits: Any) -> Limits:
    """``limits`` as four floats with xmin < xmax and ymin < ymax, or a ValueError."""
    try:
        xmin, xmax, ymin, ymax = (float(v) for v in limits)
    except (TypeError, ValueError) as err:
        raise ValueError(f"limits must be (xmin, xmax, ymin, ymax), got {limits!r}") from err
    if not (
        all(math.isfinite(v) for v in (xmin, xmax, ymin, ymax)) and xmin < xmax and ymin < ymax
    ):
        raise ValueError(f"limits must be finite with xmin < xmax and ymin < ymax, got {limits!r}")
    return (xmin, xmax, ymin, ymax)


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
        limits: (xmin, xmax, ymin, ymax) (m); default :func:`fit_limits` of this frame. Pass the
            limits of a whole sequence to keep the view still across animation frames.
    """
    if not isinstance(frame, Frame):
        raise TypeError(f"draw expects a Frame, got {type(frame).__name__}")
    mpl = matplotlib()
    handles = _draw_triangles(mpl, ax, frame)
    handles += _draw_trails(mpl, ax, frame)
    if show_ranges:
        handles += _draw_ranges(mpl, ax, frame)
    handles += _draw_links(mpl, ax, frame)
    handles += _draw_relays(mpl, ax, frame, show_relay_ranges)
    handles += _draw_robots(mpl, ax, frame)
    _set_view(ax, frame, fit_limits(frame) if limits is None else check_limits(limits))
    if show_legend and handles:
        # Outside the axes, not "best": it must never hide a node (the view is fitted tightly
        # to them) and must not jump between animation frames.
        ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=style.LEGEND_ANCHOR_AXES,
            borderaxespad=0.0,
            fontsize=style.LEGEND_FONT_SIZE_PT,
            framealpha=style.LEGEND_FRAME_ALPHA,
        )


def _circles(
    mpl: Matplotlib,
    ax: Axes,
    centres: np.ndarray,
    radius: np.ndarray | float,
    colors: Any,
    linestyle: str,
) -> None:
    """Unfilled circles in data units (one collection, no per-agent artists)."""
    diameters = np.broadcast_to(2.0 * np.asarray(radius, dtype=np.float64), (centres.shape[0],))
    coll = mpl.collections.EllipseCollection(
        widths=diameters,
        heights=diameters,
        angles=np.zeros_like(diameters),
        units="xy",
        offsets=centres,
        offset_transform=ax.transData,
        facecolors="none",
        edgecolors=colors,
        linewidths=style.RANGE_LINE_WIDTH_PT,
        linestyles=linestyle,
        zorder=style.Z_RANGE,
    )
    ax.add_collection(coll, autolim=False)


def _triangle_layer(
    mpl: Matplotlib,
    ax: Axes,
    polygons: np.ndarray,
    *,
    face: str,
    edge: str,
    z_face: float,
    z_edge: float,
    gid: str,
    label: str,
) -> list[Any]:
    """Shaded triangles (T, 3, 2) with their outline drawn above the links."""
    if not polygons.shape[0]:
        return []
    faces = mpl.collections.PolyCollection(
        polygons, facecolors=face, edgecolors="none", zorder=z_face
    )
    faces.set_gid(gid)
    ax.add_collection(faces, autolim=False)
    ax.add_collection(
        mpl.collections.PolyCollection(
            polygons,
            facecolors="none",
            edgecolors=edge,
            linewidths=style.TRIANGLE_EDGE_WIDTH_PT,
            zorder=z_edge,
        ),
        autolim=False,
    )
    return [mpl.patches.Patch(facecolor=face, edgecolor=edge, label=label)]


def _draw_triangles(mpl: Matplotlib, ax: Axes, frame: Frame) -> list[Any]:
    """Complete Triplets in yellow, and the in-band triangles of G(d1, d2) in green above them."""
    pos = frame.positions
    handles = _triangle_layer(
        mpl,
        ax,
        pos[frame.triangles],
        face=style.TRIANGLE_FACE_COLOR,
        edge=style.TRIANGLE_EDGE_COLOR,
        z_face=style.Z_TRIANGLE_FACE,
        z_edge=style.Z_TRIANGLE_EDGE,
        gid=style.TRIANGLE_GID,
        label=style.TRIANGLE_LABEL,
    )
    return handles + _triangle_layer(
        mpl,
        ax,
        pos[frame.band_triangles],
        face=style.BAND_TRIANGLE_FACE_COLOR,
        edge=style.BAND_TRIANGLE_EDGE_COLOR,
        z_face=style.Z_BAND_TRIANGLE_FACE,
        z_edge=style.Z_BAND_TRIANGLE_EDGE,
        gid=style.BAND_TRIANGLE_GID,
        label=style.BAND_TRIANGLE_LABEL,
    )


def _draw_trails(mpl: Matplotlib, ax: Axes, frame: Frame) -> list[Any]:
    if frame.trails is None or not frame.n_robots:
        return []
    ax.add_collection(
        mpl.collections.LineCollection(
            np.swapaxes(frame.trails, 0, 1),
            colors=style.TRAIL_COLOR,
            linewidths=style.TRAIL_LINE_WIDTH_PT,
            alpha=style.TRAIL_ALPHA,
            zorder=style.Z_TRAIL,
        ),
        autolim=False,
    )
    return [
        mpl.lines.Line2D(
            [], [], color=style.TRAIL_COLOR, lw=style.TRAIL_LINE_WIDTH_PT, label=style.TRAIL_LABEL
        )
    ]


def _draw_ranges(mpl: Matplotlib, ax: Axes, frame: Frame) -> list[Any]:
    """The d1/2 and d2/2 circles around every robot."""
    if not frame.n_robots:
        return []
    _circles(mpl, ax, frame.positions, frame.d1 / 2.0, style.D1_COLOR, "-")
    _circles(mpl, ax, frame.positions, frame.d2 / 2.0, style.D2_COLOR, "--")
    width = style.RANGE_LINE_WIDTH_PT
    return [
        mpl.lines.Line2D([], [], color=style.D1_COLOR, lw=width, ls="-", label=style.D1_LABEL),
        mpl.lines.Line2D([], [], color=style.D2_COLOR, lw=width, ls="--", label=style.D2_LABEL),
    ]


def _draw_links(mpl: Matplotlib, ax: Axes, frame: Frame) -> list[Any]:
    if not frame.edges.shape[0]:
        return []
    ax.add_collection(
        mpl.collections.LineCollection(
            frame.node_positions[frame.edges],
            colors=style.LINK_COLOR,
            linewidths=style.LINK_LINE_WIDTH_PT,
            zorder=style.Z_LINK,
        ),
        autolim=False,
    )
    return [
        mpl.lines.Line2D(
            [], [], color=style.LINK_COLOR, lw=style.LINK_LINE_WIDTH_PT, label=style.LINK_LABEL
        )
    ]


def _relay_kinds(names: tuple[str, ...]) -> list[tuple[np.ndarray, str, str, str]]:
    """(mask, colour, marker, legend label) for each relay kind; a loop over kinds, not relays."""
    arr = np.asarray(names, dtype=object)
    is_base = arr == style.BASE_NAME
    is_operator = arr == style.OPERATOR_NAME
    return [
        (is_base, style.BASE_COLOR, style.BASE_MARKER, style.BASE_LABEL),
        (is_operator, style.OPERATOR_COLOR, style.OPERATOR_MARKER, style.OPERATOR_LABEL),
        (
            ~(is_base | is_operator),
            style.OTHER_RELAY_COLOR,
            style.OTHER_RELAY_MARKER,
            style.OTHER_RELAY_LABEL,
        ),
    ]


def _draw_relays(mpl: Matplotlib, ax: Axes, frame: Frame, show_ranges: bool) -> list[Any]:
    handles = []
    for mask, color, marker, label in _relay_kinds(frame.relay_names):
        if not np.any(mask):
            continue
        rel = frame.relay_positions[mask]
        if show_ranges:
            _circles(mpl, ax, rel, frame.relay_ranges[mask], color, "--")
        ax.scatter(
            rel[:, 0],
            rel[:, 1],
            s=style.RELAY_MARKER_AREA_PT2,
            c=color,
            marker=marker,
            edgecolors=style.RELAY_EDGE_COLOR,
            linewidths=style.RELAY_EDGE_WIDTH_PT,
            zorder=style.Z_RELAY,
        )
        handles.append(
            mpl.lines.Line2D(
                [],
                [],
                color=color,
                marker=marker,
                ls="none",
                markeredgecolor=style.RELAY_EDGE_COLOR,
                markeredgewidth=style.RELAY_EDGE_WIDTH_PT,
                label=label,
            )
        )
    return handles


def _draw_robots(mpl: Matplotlib, ax: Axes, frame: Frame) -> list[Any]:
    """Robot dots with their one-based labels (agent 1 is robot 0, as in the paper's tables)."""
    if not frame.n_robots:
        return []
    pos = frame.positions
    ax.scatter(
        pos[:, 0],
        pos[:, 1],
        s=style.ROBOT_MARKER_AREA_PT2,
        c=style.ROBOT_COLOR,
        zorder=style.Z_ROBOT,
    )
    # matplotlib has no vectorised text; labels are a drawing cost only, not a hot path.
    for i, (x, y) in enumerate(pos.tolist()):
        ax.annotate(
            str(i + 1),
            (x, y),
            xytext=style.LABEL_OFFSET_PT,
            textcoords="offset points",
            fontsize=style.LABEL_FONT_SIZE_PT,
            color=style.ROBOT_COLOR,
            zorder=style.Z_LABEL,
        )
    marker = style.ROBOT_LEGEND_MARKER
    return [
        mpl.lines.Line2D(
            [], [], color=style.ROBOT_COLOR, marker=marker, ls="none", label=style.ROBOT_LABEL
        )
    ]


def _set_view(ax: Axes, frame: Frame, limits: Limits) -> None:
    xmin, xmax, ymin, ymax = limits
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    # "box" shrinks the axes to the limits' aspect, so the fitted limits are kept exactly.
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(style.X_LABEL, fontsize=style.AXIS_FONT_SIZE_PT)
    ax.set_ylabel(style.Y_LABEL, fontsize=style.AXIS_FONT_SIZE_PT)
    ax.tick_params(labelsize=style.AXIS_FONT_SIZE_PT)
    if frame.title:
        ax.set_title(frame.title, fontsize=style.TITLE_FONT_SIZE_PT)
