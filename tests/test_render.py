"""Tests for swarm_env.render: what is drawn where (pixels, patches), triangles from swarm_env's
own tables, shapes, lazy imports, files, validation."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from swarm_env.render import (
    BAND_TRIANGLE_FACE_COLOR,
    BASE_COLOR,
    INSTALL_HINT,
    OPERATOR_COLOR,
    ROBOT_COLOR,
    TRIANGLE_FACE_COLOR,
    DependencyNotInstalled,
    Frame,
    draw,
    fit_limits,
    frame_from_state,
    render_rgb,
    save_figure,
    save_gif,
)
from swarm_env.render.style import BAND_TRIANGLE_GID, TRIANGLE_GID

pytest.importorskip("matplotlib")
from matplotlib.colors import to_rgb  # noqa: E402  (after the skip: matplotlib is optional)

REPO_ROOT = Path(__file__).resolve().parents[1]
SQRT3_2 = math.sqrt(3.0) / 2.0
SMALL = {"width": 320, "height": 260, "dpi": 80}  # keeps the colour tests fast
# Per-channel tolerance for "this pixel is that colour". Antialiased blends of two other colours
# in the palette (e.g. orange over white) stay farther than this from the yellow fill.
COLOR_TOL = 12
# The two test triplets cover ~0.87 m^2, several hundred pixels at SMALL size less the lines on top.
MIN_FILL_PIXELS = 100
MIN_MARKER_PIXELS = 20  # a relay marker at SMALL size covers about 40 pixels
D1, D2, ETA = 1.0, 1.1, 0.08
"""The config's default radii (m): in-band sides lie in (0.92, 1.08) m."""
SQUEEZED_SIDE = 0.85
"""Two sides (m) of the hand formation's third triangle: within d2, below the band."""
PIXEL_TOL = 1
GRID_GROWTH = 1.8
"""Least growth of a figure's side from one panel to two along it."""
"""Pixels around a point's pixel searched for its colour (antialiased edges, rounding)."""


def _rgb255(color: str) -> np.ndarray:
    return np.round(np.array(to_rgb(color)) * 255.0).astype(int)


def _count_near(img: np.ndarray, color: str, tol: int = COLOR_TOL) -> int:
    diff = np.abs(img.astype(int) - _rgb255(color))
    return int(np.all(diff <= tol, axis=-1).sum())


def _count_red(img: np.ndarray) -> int:
    px = img.astype(int)
    return int(((px[..., 0] > 170) & (px[..., 1] < 90) & (px[..., 2] < 90)).sum())


def _frame(
    *,
    relays: tuple[str, ...] = ("base", "operator", "drone"),
    triangles: bool = True,
    band: bool = False,
    trails: bool = False,
) -> Frame:
    """Five robots (two triplets, both in band when ``band``), up to three relays, links to the
    relays."""
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.87], [1.5, 0.87], [2.2, 0.3]])
    all_relays = {"base": [-1.5, -0.5], "operator": [4.0, 1.5], "drone": [2.0, -1.5]}
    rel = np.array([all_relays[name] for name in relays]).reshape(-1, 2)
    n = pos.shape[0]
    robot_edges = [[0, 1], [1, 2], [0, 2], [1, 3], [2, 3], [3, 4]]
    relay_edges = [[0, n + k] for k in range(len(relays))]
    tris = np.array([[0, 1, 2], [1, 2, 3]]) if triangles else np.empty((0, 3), dtype=int)
    band_tris = tris if band else np.empty((0, 3), dtype=int)
    trail = np.stack([pos * s for s in np.linspace(0.5, 1.0, 6)]) if trails else None
    return Frame(
        positions=pos,
        relay_positions=rel,
        relay_ranges=np.full(len(relays), 1.2),
        relay_names=relays,
        edges=np.array(robot_edges + relay_edges),
        triangles=tris,
        band_triangles=band_tris,
        d1=1.0,
        d2=1.1,
        trails=trail,
        title="test",
    )


def _hand_formation() -> np.ndarray:
    """A unit rhombus (robots 0-3: two in-band triangles) and robot 4 at SQUEEZED_SIDE from robots
    1 and 3 (a third Complete Triplet, not in band); robot 4 is beyond d2 of robots 0 and 2."""
    rhombus = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, SQRT3_2], [1.5, SQRT3_2]])
    side = rhombus[3] - rhombus[1]
    outward = np.array([side[1], -side[0]])  # unit normal of side 1-3, away from robot 2
    apex = 0.5 * (rhombus[1] + rhombus[3]) + math.sqrt(SQUEEZED_SIDE**2 - 0.25) * outward
    return np.vstack([rhombus, apex])


def _hand_frame(relays: bool = True) -> Frame:
    relay_positions, ranges, names = ([[-1.0, 0.0]], [1.2], ("base",)) if relays else ([], [], ())
    return frame_from_state(
        _hand_formation(), relay_positions, ranges, names, D1, D2, eta=ETA, title="hand"
    )


def _drawn(frame: Frame, **kwargs: object):
    """(axes, (H, W, 3) image) of ``frame`` drawn into a fresh Agg figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 4.0), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw(ax, frame, **kwargs)
    canvas.draw()
    return ax, np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _color_at(ax, img: np.ndarray, xy, color: str) -> bool:
    """Whether a pixel within PIXEL_TOL of data point ``xy`` has ``color``."""
    x, y = ax.transData.transform(np.asarray(xy, float))
    row, col = int(img.shape[0] - y), int(x)
    patch = img[row - PIXEL_TOL : row + PIXEL_TOL + 1, col - PIXEL_TOL : col + PIXEL_TOL + 1]
    return bool(np.all(np.abs(patch.astype(int) - _rgb255(color)) <= COLOR_TOL, axis=-1).any())


def _collection(ax, gid: str):
    found = [c for c in ax.collections if c.get_gid() == gid]
    assert len(found) <= 1
    return found[0] if found else None


def _run_python(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


# ---------------------------------------------------------------------------------- render_rgb


@pytest.mark.parametrize(
    ("width", "height", "dpi"), [(640, 640, 100), (320, 200, 100), (123, 457, 72), (301, 97, 50)]
)
def test_render_rgb_shape_and_dtype(width: int, height: int, dpi: int) -> None:
    img = render_rgb(_frame(), width=width, height=height, dpi=dpi)
    assert img.shape == (height, width, 3)
    assert img.dtype == np.uint8
    assert img.flags.c_contiguous


def test_render_rgb_is_not_blank() -> None:
    img = render_rgb(_frame(trails=True), **SMALL)
    # Coarse quantisation so antialiasing shades do not count as distinct colours.
    distinct = np.unique(img.reshape(-1, 3) // 32, axis=0)
    assert distinct.shape[0] >= 6
    assert (img.reshape(-1, 3) == 255).all(axis=1).mean() < 0.98  # not all white


def test_red_present_iff_base_drawn() -> None:
    # Ranges off: the d2/2 circles are red too and would mask the base station.
    with_base = render_rgb(_frame(relays=("base",)), show_ranges=False, **SMALL)
    without = render_rgb(_frame(relays=("operator", "drone")), show_ranges=False, **SMALL)
    assert _count_red(with_base) >= MIN_MARKER_PIXELS
    assert _count_red(without) == 0
    assert _count_near(with_base, BASE_COLOR) >= MIN_MARKER_PIXELS


def test_red_present_from_ranges_without_relays() -> None:
    img = render_rgb(_frame(relays=()), show_ranges=True, **SMALL)
    assert _count_red(img) > 0


def test_yellow_present_iff_triangles_given() -> None:
    shaded = render_rgb(_frame(triangles=True), **SMALL)
    plain = render_rgb(_frame(triangles=False), **SMALL)
    assert _count_near(shaded, TRIANGLE_FACE_COLOR) >= MIN_FILL_PIXELS
    assert _count_near(plain, TRIANGLE_FACE_COLOR) == 0


def test_render_is_deterministic() -> None:
    frame = _frame(trails=True)
    np.testing.assert_array_equal(render_rgb(frame, **SMALL), render_rgb(frame, **SMALL))


def test_minimal_frame_one_robot_no_relays_no_edges() -> None:
    frame = Frame(
        positions=np.array([[0.3, -0.2]]),
        relay_positions=np.empty((0, 2)),
        relay_ranges=np.empty(0),
        relay_names=(),
        edges=np.empty((0, 2), dtype=int),
        triangles=np.empty((0, 3), dtype=int),
        d1=1.0,
        d2=1.2,
    )
    img = render_rgb(frame, **SMALL)
    assert img.shape == (SMALL["height"], SMALL["width"], 3)
    assert (img < 64).all(axis=-1).any()  # the black robot dot is drawn
    assert _count_near(img, TRIANGLE_FACE_COLOR) == 0


def test_empty_lists_are_accepted_for_empty_fields() -> None:
    frame = Frame(np.zeros((1, 2)), [], [], (), [], [], d1=1.0, d2=1.0)
    assert frame.relay_positions.shape == (0, 2)
    assert frame.edges.shape == (0, 2)
    assert frame.triangles.shape == (0, 3)
    render_rgb(frame, **SMALL)


@pytest.mark.parametrize("bad", [0, -5, 2.5, True, "640"])
def test_render_rgb_rejects_bad_size(bad: object) -> None:
    with pytest.raises(ValueError, match="width"):
        render_rgb(_frame(), width=bad)  # type: ignore[arg-type]


# ------------------------------------------------------------------- triangles from the tables


def test_frame_from_state_finds_complete_and_in_band_triangles_by_hand() -> None:
    frame = _hand_frame()
    assert frame.triangles.tolist() == [[0, 1, 2], [1, 2, 3], [1, 3, 4]]
    assert frame.band_triangles.tolist() == [[0, 1, 2], [1, 2, 3]]
    robot_links = {(0, 1), (0, 2), (1, 2), (1, 3), (2, 3), (1, 4), (3, 4)}
    assert {tuple(e) for e in frame.edges.tolist()} == robot_links | {(0, 5)}  # base reaches 0


def test_a_squeezed_rhombus_keeps_its_triplets_but_leaves_the_band() -> None:
    squeezed = frame_from_state(0.85 * _hand_formation()[:4], [], [], (), D1, D2, eta=ETA)
    assert squeezed.triangles.tolist() == [[0, 1, 2], [1, 2, 3]]
    assert squeezed.band_triangles.shape == (0, 3)
    # eta wide enough to take in 0.85 m sides brings them back.
    wide = frame_from_state(0.85 * _hand_formation()[:4], [], [], (), D1, 1.3, eta=0.2)
    assert wide.band_triangles.tolist() == [[0, 1, 2], [1, 2, 3]]


def test_frame_from_state_of_fewer_than_three_robots_has_no_triangles() -> None:
    frame = frame_from_state([[0.0, 0.0], [0.5, 0.0]], [], [], (), D1, D2)
    assert frame.triangles.shape == frame.band_triangles.shape == (0, 3)
    assert frame.edges.tolist() == [[0, 1]]


def test_frame_from_state_rejects_a_bad_shape_by_name() -> None:
    with pytest.raises(ValueError, match=r"positions must have shape \(N, 2\)"):
        frame_from_state(np.zeros((4, 3)), [], [], (), D1, D2)


# ------------------------------------------------------------------------ what is drawn where


def test_one_patch_per_triangle_of_each_kind() -> None:
    ax, _ = _drawn(_hand_frame())
    assert len(_collection(ax, TRIANGLE_GID).get_paths()) == 3
    assert len(_collection(ax, BAND_TRIANGLE_GID).get_paths()) == 2
    ax, _ = _drawn(frame_from_state(0.85 * _hand_formation()[:4], [], [], (), D1, D2, eta=ETA))
    assert len(_collection(ax, TRIANGLE_GID).get_paths()) == 2
    assert _collection(ax, BAND_TRIANGLE_GID) is None
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "Complete Triplet" in labels and not any("G(" in t for t in labels)


def test_pixels_show_robots_relays_and_both_kinds_of_triangle() -> None:
    frame = _hand_frame()
    ax, img = _drawn(frame, show_ranges=False, show_relay_ranges=False, show_legend=False)
    for xy in frame.positions:
        assert _color_at(ax, img, xy, ROBOT_COLOR), xy
    assert _color_at(ax, img, frame.relay_positions[0], BASE_COLOR)
    pos = frame.positions
    for tri in frame.band_triangles:
        assert _color_at(ax, img, pos[tri].mean(axis=0), BAND_TRIANGLE_FACE_COLOR), tri
    assert _color_at(ax, img, pos[[1, 3, 4]].mean(axis=0), TRIANGLE_FACE_COLOR)
    assert not _color_at(ax, img, pos[[1, 3, 4]].mean(axis=0), BAND_TRIANGLE_FACE_COLOR)
    # Off the formation: background, and neither face colour anywhere near.
    empty = pos[[0, 4]].mean(axis=0) + [0.0, -0.3]
    assert _color_at(ax, img, empty, "white")


def test_green_present_iff_band_triangles_given() -> None:
    banded = render_rgb(_frame(band=True), **SMALL)
    plain = render_rgb(_frame(band=False), **SMALL)
    assert _count_near(banded, BAND_TRIANGLE_FACE_COLOR) >= MIN_FILL_PIXELS
    assert _count_near(plain, BAND_TRIANGLE_FACE_COLOR) == 0


def test_operator_marker_drawn_in_orange_only_with_an_operator() -> None:
    with_op = render_rgb(_frame(relays=("operator",)), show_ranges=False, **SMALL)
    without = render_rgb(_frame(relays=("base",)), show_ranges=False, **SMALL)
    assert _count_near(with_op, OPERATOR_COLOR) >= MIN_MARKER_PIXELS
    assert _count_near(without, OPERATOR_COLOR) == 0


# ----------------------------------------------------------------------------------- draw


def test_draw_into_given_axes_with_one_based_labels_and_fitted_limits() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    frame = _frame()
    fig = Figure()
    canvas = FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2)
    draw(left, frame)
    draw(right, frame, show_ranges=False, show_relay_ranges=False, show_legend=False)
    canvas.draw()
    assert [t.get_text() for t in left.texts] == ["1", "2", "3", "4", "5"]
    xmin, xmax, ymin, ymax = fit_limits(frame)
    assert left.get_xlim() == pytest.approx((xmin, xmax))
    assert left.get_ylim() == pytest.approx((ymin, ymax))
    assert left.get_legend() is not None
    assert right.get_legend() is None
    # Range circles are collections; turning them off leaves strictly fewer.
    assert len(right.collections) < len(left.collections)


def test_fit_limits_hand_case_ignores_relay_range() -> None:
    frame = Frame(
        positions=np.array([[0.0, 0.0], [2.0, 0.0]]),
        relay_positions=np.array([[0.0, 1.0]]),
        relay_ranges=np.array([100.0]),  # huge: must not widen the view
        relay_names=("base",),
        edges=[],
        triangles=[],
        d1=0.8,
        d2=1.0,
    )
    # span 2 m -> margin = max(0.08 * 2, 1.15 * 1.0 / 2) = 0.575 m
    assert fit_limits(frame) == pytest.approx((-0.575, 2.575, -0.575, 1.575))


def test_fit_limits_covers_trails_and_all_frames() -> None:
    a = _frame(relays=())
    b = Frame(a.positions + 10.0, [], [], (), [], [], d1=1.0, d2=1.1)
    xmin, xmax, ymin, ymax = fit_limits([a, b])
    pts = np.concatenate([a.positions, b.positions])
    assert xmin < pts[:, 0].min() and xmax > pts[:, 0].max()
    assert ymin < pts[:, 1].min() and ymax > pts[:, 1].max()
    t = _frame(relays=(), trails=True)
    assert fit_limits(t)[0] <= t.trails[..., 0].min()


# ----------------------------------------------------------------------------------- files


def test_save_figure_writes_readable_png(tmp_path: Path) -> None:
    import imageio.v3 as iio

    frames = [_frame(triangles=False), _frame(trails=True), _frame()]
    out = save_figure(frames, tmp_path / "sub" / "fig.png", titles=["initial", "mid", "final"])
    assert out == tmp_path / "sub" / "fig.png"
    img = iio.imread(out)
    assert img.ndim == 3 and img.shape[1] > 2 * img.shape[0]  # three panels side by side


def test_save_figure_grid_and_bad_titles(tmp_path: Path) -> None:
    import imageio.v3 as iio

    def shape(n: int, ncols: int) -> tuple[int, int]:
        out = save_figure([_frame()] * n, tmp_path / f"{n}x{ncols}", ncols=ncols, same_limits=True)
        return iio.improps(out, extension=".png").shape[:2]

    one_h, one_w = shape(1, 1)
    row_h, row_w = shape(2, 2)
    grid_h, grid_w = shape(4, 2)
    # Two columns, then two rows: each doubles its side ("tight" trims only blank bands).
    assert row_w > GRID_GROWTH * one_w and abs(grid_w - row_w) <= PIXEL_TOL
    assert grid_h > GRID_GROWTH * row_h
    with pytest.raises(ValueError, match="titles"):
        save_figure([_frame()] * 2, tmp_path / "x.png", titles=["only one"])
    with pytest.raises(ValueError, match="at least one frame"):
        save_figure([], tmp_path / "y.png")


def test_save_gif_writes_all_frames(tmp_path: Path) -> None:
    import imageio.v3 as iio

    base = _frame(relays=("base",))
    # Distinct frames: identical consecutive GIF frames may be merged by the encoder.
    frames = [
        Frame(
            base.positions + [0.2 * k, 0.0],
            base.relay_positions,
            base.relay_ranges,
            base.relay_names,
            base.edges,
            base.triangles,
            base.d1,
            base.d2,
        )
        for k in range(3)
    ]
    out = save_gif(frames, tmp_path / "anim.gif", fps=10, width=160, height=120, dpi=40)
    props = iio.improps(out)
    assert props.shape == (3, 120, 160, 3)
    assert iio.immeta(out)["duration"] == pytest.approx(100.0)
    with pytest.raises(ValueError, match="fps"):
        save_gif(frames, tmp_path / "bad.gif", fps=0)


# ----------------------------------------------------------------------------- lazy imports


def test_import_does_not_load_matplotlib_or_imageio() -> None:
    result = _run_python(
        """
        import sys
        import swarm_env.render
        loaded = [m for m in ("matplotlib", "imageio") if m in sys.modules]
        assert not loaded, loaded
        """
    )
    assert result.returncode == 0, result.stderr


def test_rendering_does_not_touch_pyplot() -> None:
    result = _run_python(
        """
        import sys
        import numpy as np
        from swarm_env.render import Frame, render_rgb
        render_rgb(Frame(np.zeros((1, 2)), [], [], (), [], [], d1=1.0, d2=1.0), width=64, height=64)
        assert "matplotlib.pyplot" not in sys.modules
        """
    )
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize(
    ("blocked", "call"),
    [
        ("matplotlib", "render_rgb(f)"),
        ("imageio", "save_gif([f], 'never.gif')"),
    ],
)
def test_missing_dependency_gives_install_hint(blocked: str, call: str) -> None:
    # A None entry in sys.modules makes `import <blocked>` raise ImportError.
    result = _run_python(
        f"""
        import sys
        sys.modules[{blocked!r}] = None
        import numpy as np
        from swarm_env.render import DependencyNotInstalled, Frame, render_rgb, save_gif
        f = Frame(np.zeros((1, 2)), [], [], (), [], [], d1=1.0, d2=1.0)
        try:
            {call}
        except DependencyNotInstalled as err:
            assert isinstance(err, ImportError)
            print(err)
        else:
            raise SystemExit("no error raised")
        """
    )
    assert result.returncode == 0, result.stderr + result.stdout
    assert INSTALL_HINT in result.stdout
    assert blocked in result.stdout
    assert INSTALL_HINT == 'pip install "swarm-env[render]"'
    assert issubclass(DependencyNotInstalled, ImportError)


# ------------------------------------------------------------------------------ validation


def _kwargs() -> dict[str, object]:
    f = _frame()
    return {
        "positions": f.positions,
        "relay_positions": f.relay_positions,
        "relay_ranges": f.relay_ranges,
        "relay_names": f.relay_names,
        "edges": f.edges,
        "triangles": f.triangles,
        "d1": f.d1,
        "d2": f.d2,
    }


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("positions", np.zeros((5, 3)), r"positions must have shape \(N, 2\), got shape \(5, 3\)"),
        ("positions", np.zeros(10), r"positions must have shape \(N, 2\)"),
        ("positions", np.full((5, 2), np.nan), "positions must be finite"),
        ("relay_positions", np.zeros((3, 3)), "relay_positions must have shape"),
        ("relay_ranges", np.ones(2), r"relay_ranges must have shape \(R,\) = \(3,\)"),
        ("relay_ranges", -np.ones(3), "relay_ranges must be >= 0"),
        ("relay_names", ("base", "operator"), "relay_names must be a sequence of R = 3"),
        ("relay_names", "base", "relay_names"),
        ("edges", np.zeros((4, 3), dtype=int), r"edges must have shape \(E, 2\)"),
        ("edges", np.zeros((4, 2)), "edges must have an integer dtype"),
        ("edges", np.array([[0, 8]]), r"edges indices must lie in \[0, 8\)"),
        ("edges", np.array([[-1, 2]]), "edges indices"),
        ("edges", [[0, 1], [2]], "edges must be an integer array"),
        ("triangles", np.zeros((2, 2), dtype=int), r"triangles must have shape \(T, 3\)"),
        ("triangles", np.array([[0, 1, 5]]), r"triangles indices must lie in \[0, 5\)"),
        ("band_triangles", np.zeros((2, 4), dtype=int), r"band_triangles must have shape"),
        ("band_triangles", np.array([[0, 1, 5]]), r"band_triangles indices must lie in \[0, 5\)"),
        ("d1", 0.0, "d1 must be a finite positive"),
        ("d2", float("inf"), "d2 must be a finite positive"),
        ("d2", "far", "d2"),
        ("trails", np.zeros((4, 6, 2)), r"trails must have shape \(T_steps, N=5, 2\)"),
        ("title", 3, "title must be a str"),
    ],
)
def test_bad_fields_raise_value_error_naming_field(field: str, value: object, message: str) -> None:
    kwargs = _kwargs()
    kwargs[field] = value
    with pytest.raises(ValueError, match=message):
        Frame(**kwargs)  # type: ignore[arg-type]


def test_frame_copies_and_freezes_inputs() -> None:
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    frame = Frame(pos, [], [], (), [[0, 1]], [], d1=1.0, d2=1.0)
    pos[0, 0] = 99.0  # the env mutating its state after the snapshot
    assert frame.positions[0, 0] == 0.0
    assert frame.positions.dtype == np.float64 and frame.edges.dtype == np.int64
    with pytest.raises(ValueError):
        frame.positions[0, 0] = 1.0  # read-only
    assert frame.node_positions.shape == (2, 2)
    assert (frame.n_robots, frame.n_relays) == (2, 0)


def test_draw_rejects_non_frame() -> None:
    from matplotlib.figure import Figure

    with pytest.raises(TypeError, match="Frame"):
        draw(Figure().add_subplot(), {"positions": np.zeros((1, 2))})  # type: ignore[arg-type]
