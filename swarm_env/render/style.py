"""The look of a frame in the style of the paper's Fig. 9: colours, markers, sizes, draw order.

Colours are matplotlib colour specs. Reds, oranges, yellows and greens are kept far apart in RGB
so that the figure stays readable and pixel tests can tell them apart.
"""

from __future__ import annotations

BASE_NAME = "base"
"""Relay name drawn as the base station."""
OPERATOR_NAME = "operator"
"""Relay name drawn as the human operator."""

ROBOT_COLOR = "black"
D1_COLOR = "#1f3fbf"  # blue, solid: d1/2 (Fig. 9)
D2_COLOR = "#d62728"  # red, dashed: d2/2 (Fig. 9)
LINK_COLOR = "0.6"  # grey
TRAIL_COLOR = "#7f5fa8"  # muted purple, apart from the grey links
TRIANGLE_FACE_COLOR = "#fff59d"  # light yellow: Complete Triplets
TRIANGLE_EDGE_COLOR = "#e6c200"  # yellow
BAND_TRIANGLE_FACE_COLOR = "#b4e5ad"  # light green: triangles of G(d1, d2)
BAND_TRIANGLE_EDGE_COLOR = "#2e8b3e"  # green
BASE_COLOR = "#d62728"  # red
OPERATOR_COLOR = "#ff8c00"  # orange
OTHER_RELAY_COLOR = "0.5"  # grey
BACKGROUND_COLOR = "white"
RELAY_EDGE_COLOR = "black"

BASE_MARKER = "^"
OPERATOR_MARKER = "s"
OTHER_RELAY_MARKER = "D"
ROBOT_LEGEND_MARKER = "o"

# Legend labels: d1 and d2 carry the config's names.
D1_LABEL = "dispersion radius $d_1$ / 2"
D2_LABEL = "sensing radius $d_2$ / 2"
TRIANGLE_LABEL = "Complete Triplet"
BAND_TRIANGLE_LABEL = "$G(d_1, d_2)$ triangle"
LINK_LABEL = "link"
TRAIL_LABEL = "trail"
ROBOT_LABEL = "robot"
BASE_LABEL = "base station"
OPERATOR_LABEL = "operator"
OTHER_RELAY_LABEL = "relay"
X_LABEL = "x (m)"
Y_LABEL = "y (m)"

# Artist ids (matplotlib ``gid``) of the triangle faces, so a reader of the axes can find them.
TRIANGLE_GID = "complete_triplets"
BAND_TRIANGLE_GID = "band_triangles"

# Sizes: marker areas in points^2, line widths and font sizes in points.
ROBOT_MARKER_AREA_PT2 = 16.0
RELAY_MARKER_AREA_PT2 = 90.0
RELAY_EDGE_WIDTH_PT = 0.5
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

# Draw order, bottom to top: shading must not hide links, robots sit above everything; in-band
# triangles sit above the Complete Triplets they are a subset of.
Z_TRIANGLE_FACE = 1.0
Z_BAND_TRIANGLE_FACE = 1.2
Z_TRAIL = 1.5
Z_RANGE = 2.0
Z_LINK = 3.0
Z_TRIANGLE_EDGE = 3.5
Z_BAND_TRIANGLE_EDGE = 3.6
Z_RELAY = 4.0
Z_ROBOT = 5.0
Z_LABEL = 6.0

# Axis limits: fit the nodes, then pad by the larger of a fraction of the span and the robots'
# d2/2 range circle (plus a little), so the robots' own circles are never cut.
MARGIN_FRACTION = 0.08
RANGE_MARGIN_FACTOR = 1.15
EMPTY_HALF_WIDTH_M = 1.0  # view half-width when there is nothing to fit

# Images and multi-panel figures.
DEFAULT_WIDTH_PX = 640
DEFAULT_HEIGHT_PX = 640
DEFAULT_DPI = 100
DEFAULT_GIF_FPS = 10
DEFAULT_WINDOW_FPS = 20
MAX_DEFAULT_COLUMNS = 3
PANEL_SIZE_IN = 4.0
FIGURE_DPI = 100
