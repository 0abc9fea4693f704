"""The optional rendering dependencies (matplotlib, imageio), imported only when a frame is drawn.

``import swarm_env.render`` never imports them, so it stays cheap and works without them; a
missing one raises :class:`DependencyNotInstalled` with the install command.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any, NamedTuple

INSTALL_HINT = 'pip install "swarm-env[render]"'


class DependencyNotInstalled(ImportError):
    """Raised when an optional rendering dependency (matplotlib, imageio) is missing."""


class Matplotlib(NamedTuple):
    """The parts of matplotlib that rendering uses: no pyplot, so no global figure registry."""

    Figure: Any  # matplotlib.figure.Figure
    FigureCanvasAgg: Any  # matplotlib.backends.backend_agg.FigureCanvasAgg
    collections: ModuleType
    patches: ModuleType
    lines: ModuleType


def import_error(package: str, err: ImportError) -> DependencyNotInstalled:
    """The error to raise when ``package`` failed to import with ``err``."""
    return DependencyNotInstalled(
        f"{package} is required for rendering but could not be imported ({err}); "
        f"install it with: {INSTALL_HINT}"
    )


def matplotlib() -> Matplotlib:
    """Import matplotlib's object-oriented API lazily."""
    try:
        from matplotlib import collections, lines, patches
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:
        raise import_error("matplotlib", err) from err
    return Matplotlib(Figure, FigureCanvasAgg, collections, patches, lines)


def pyplot() -> ModuleType:
    """Import ``matplotlib.pyplot`` lazily (only the ``human`` window uses it)."""
    try:
        import matplotlib.pyplot as plt
    except ImportError as err:  # pragma: no cover - exercised only without matplotlib
        raise import_error("matplotlib", err) from err
    return plt


def imageio_v3() -> ModuleType:
    """Import ``imageio.v3`` lazily (GIF output)."""
    try:
        import imageio.v3 as iio
    except ImportError as err:
        raise import_error("imageio", err) from err
    return iio
