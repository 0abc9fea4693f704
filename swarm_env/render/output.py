"""Frames out: an RGB array, a multi-panel image file, a GIF, or a pyplot window.

Images and files are built with ``matplotlib.figure.Figure`` and an Agg canvas, never through
pyplot, so the global backend and pyplot's figure registry of other users are left alone; only
the ``human`` window (:func:`show`) uses pyplot.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.render import style
from swarm_env.render.deps import imageio_v3, matplotlib, pyplot
from swarm_env.render.drawing import Limits, draw, fit_limits
from swarm_env.render.frame import Frame

MS_PER_S = 1000.0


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
    width: int = style.DEFAULT_WIDTH_PX,
    height: int = style.DEFAULT_HEIGHT_PX,
    dpi: int = style.DEFAULT_DPI,
    show_ranges: bool = True,
    show_relay_ranges: bool = True,
    show_legend: bool = True,
    limits: Limits | None = None,
) -> np.ndarray:
    """Render one frame off-screen to an RGB image.

    Args:
        frame: What to draw.
        width: Image width (px).
        height: Image height (px).
        dpi: Dots per inch; scales fonts and line widths relative to the image.
        show_ranges, show_relay_ranges, show_legend, limits: As in :func:`draw`.

    Returns:
        (height, width, 3) uint8 array; identical for identical inputs.
    """
    width = _positive_int("width", width)
    height = _positive_int("height", height)
    dpi = _positive_int("dpi", dpi)
    mpl = matplotlib()
    fig = mpl.Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor=style.BACKGROUND_COLOR)
    canvas = mpl.FigureCanvasAgg(fig)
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
    ncols = min(n, style.MAX_DEFAULT_COLUMNS) if ncols is None else _positive_int("ncols", ncols)
    if titles is not None:
        titles = list(titles)
        if len(titles) != n or not all(isinstance(t, str) for t in titles):
            raise ValueError(f"titles must be {n} strings (one per frame), got {titles!r}")
    mpl = matplotlib()
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    fig = mpl.Figure(
        figsize=(style.PANEL_SIZE_IN * ncols, style.PANEL_SIZE_IN * nrows),
        dpi=style.FIGURE_DPI,
        facecolor=style.BACKGROUND_COLOR,
    )
    mpl.FigureCanvasAgg(fig)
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
            ax.set_title(titles[k], fontsize=style.TITLE_FONT_SIZE_PT)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # bbox "tight" trims the blank bands that equal-aspect panels leave in a fixed grid.
    fig.savefig(
        path,
        format=path.suffix[1:].lower() or "png",
        facecolor=style.BACKGROUND_COLOR,
        bbox_inches="tight",
    )
    return path


def save_gif(
    frames: Sequence[Frame],
    path: str | Path,
    *,
    fps: int = style.DEFAULT_GIF_FPS,
    width: int = style.DEFAULT_WIDTH_PX,
    height: int = style.DEFAULT_HEIGHT_PX,
    dpi: int = style.DEFAULT_DPI,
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
    iio = imageio_v3()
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
    # duration is per frame in milliseconds (pillow plugin); loop=0 repeats forever.
    iio.imwrite(path, images, extension=".gif", duration=MS_PER_S / fps, loop=0)
    return path


def show(frame: Frame, figure: Any = None, *, fps: int = style.DEFAULT_WINDOW_FPS) -> Any:
    """Draw ``frame`` in a pyplot window (``human`` mode) and return the figure to reuse.

    On a non-interactive backend (headless, Agg) this draws off-screen and returns without error.
    """
    plt = pyplot()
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
    pyplot().close(figure)
