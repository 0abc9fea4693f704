"""Headless rendering of swarm frames in the style of the paper's Fig. 9.

Rendering reads only the explicit arrays of a :class:`Frame`; it never touches an env except to
read its state in :func:`frame_from_env`. matplotlib and imageio are optional and imported lazily
inside the functions that need them, so ``import swarm_env.render`` stays cheap and works without
them.

Modules, by concern:

* :mod:`~swarm_env.render.style`: colours, markers, sizes, labels and draw order.
* :mod:`~swarm_env.render.frame`: the :class:`Frame` and the validation of its fields.
* :mod:`~swarm_env.render.from_state`: frames from state arrays; links, Complete Triplets and
  the triangles of G(d1, d2) from swarm_env's own neighbour tables and triangle functions.
* :mod:`~swarm_env.render.drawing`: :func:`draw` into a matplotlib Axes, :func:`fit_limits`.
* :mod:`~swarm_env.render.output`: :func:`render_rgb`, :func:`save_figure`, :func:`save_gif`,
  the ``human`` window (:func:`show`, :func:`close`).
* :mod:`~swarm_env.render.deps`: the lazy imports and :class:`DependencyNotInstalled`.
"""

from swarm_env.render.deps import INSTALL_HINT, DependencyNotInstalled
from swarm_env.render.drawing import Limits, draw, fit_limits
from swarm_env.render.frame import Frame
from swarm_env.render.from_state import frame_from_env, frame_from_state
from swarm_env.render.output import close, render_rgb, save_figure, save_gif, show
from swarm_env.render.style import (
    BACKGROUND_COLOR,
    BAND_TRIANGLE_EDGE_COLOR,
    BAND_TRIANGLE_FACE_COLOR,
    BASE_COLOR,
    D1_COLOR,
    D2_COLOR,
    LINK_COLOR,
    OPERATOR_COLOR,
    OTHER_RELAY_COLOR,
    ROBOT_COLOR,
    TRAIL_COLOR,
    TRIANGLE_EDGE_COLOR,
    TRIANGLE_FACE_COLOR,
)

__all__ = [
    "BACKGROUND_COLOR",
    "BAND_TRIANGLE_EDGE_COLOR",
    "BAND_TRIANGLE_FACE_COLOR",
    "BASE_COLOR",
    "D1_COLOR",
    "D2_COLOR",
    "INSTALL_HINT",
    "LINK_COLOR",
    "OPERATOR_COLOR",
    "OTHER_RELAY_COLOR",
    "ROBOT_COLOR",
    "TRAIL_COLOR",
    "TRIANGLE_EDGE_COLOR",
    "TRIANGLE_FACE_COLOR",
    "DependencyNotInstalled",
    "Frame",
    "Limits",
    "close",
    "draw",
    "fit_limits",
    "frame_from_env",
    "frame_from_state",
    "render_rgb",
    "save_figure",
    "save_gif",
    "show",
]
