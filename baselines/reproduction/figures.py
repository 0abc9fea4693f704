"""The paper-style figures (Figs. 9-12) and the panels of ``swarm-env run``: layout and drawing.

:mod:`baselines.reproduction`'s claims measure and return data; this module draws. Each figure
function takes the :class:`~baselines.reproduction.runs.Runs` memo that the claims filled (a run
missing from it is run here, and runs are deterministic, so it is the same run) and a PNG path,
and returns the path. :data:`DRAWERS` maps a claim id to the figure that illustrates it;
:mod:`baselines.reproduction.reproduce` names the files and the report's template holds the
captions.

matplotlib is imported lazily (here and by :mod:`swarm_env.render`), so importing this module
costs nothing to ``swarm-env run --figure none``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.reproduction.measures import case_number
from baselines.reproduction.runs import Run, Runs
from baselines.reproduction.tolerances import TABLE_1_SCENARIOS
from baselines.rollout import Rollout

FIGURE_MAX_COLUMNS = 3
"""Most panels per row when the figure does not set its own column count."""
PANEL_WIDTH_IN = 4.5
"""Width of one figure panel (in)."""
PANEL_AXES_FRACTION = 0.8
"""Share of a panel's width left to the axes box after the tick labels (dimensionless)."""
PANEL_TITLE_IN = 0.7
"""Height added to a panel for its title and axis labels (in)."""
PANEL_MIN_ASPECT = 0.45
"""Flattest panel (height / width) drawn: keeps axis labels readable for very wide views."""
PANEL_MAX_TICKS = 6
"""Most x ticks per panel."""
FIGURE_DPI = 110
"""Resolution of the report's PNGs; a six-panel figure stays well under 500 kB."""

STAGES_FIG_9: tuple[str, str, str] = (
    "initial",
    "after dispersion (u1 only)",
    "after compaction (sequential)",
)
"""Fig. 9's rows: the start, the dispersion-only run's end, the sequential run's end."""

Drawer = Callable[[Runs, Path], Path]
"""A figure function: the claims' runs and a PNG path in, the path written out."""


def frame(run: Run, positions: np.ndarray, title: str, trails: np.ndarray | None = None) -> Any:
    """One panel of ``run``'s env with its robots at ``positions`` (N, 2) (m)."""
    from swarm_env.render import frame_from_env

    return frame_from_env(run.env, positions, title=title, trails=trails)


def frames_of(env: Any, result: Rollout, title: str) -> list[Any]:
    """Fig. 9-style panels: initial, after dispersion (when reached) and final with trajectories."""
    from swarm_env.render import frame_from_env

    panels = [frame_from_env(env, result.positions[0], title=f"{title}: initial")]
    if result.dispersion_positions is not None and result.dispersion_step:
        label = f"after dispersion (step {result.dispersion_step})"
        panels.append(frame_from_env(env, result.dispersion_positions, title=f"{title}: {label}"))
    panels.append(
        frame_from_env(
            env,
            result.final_positions,
            title=f"{title}: final (step {result.n_steps})",
            trails=result.positions,
        )
    )
    return panels


def save_panels(frames: Sequence[Any], path: Path, *, ncols: int | None = None) -> Path:
    """Panels in reading order on shared limits, each panel sized to the limits' aspect.

    :func:`swarm_env.render.save_figure` uses square panels, which leaves wide blank bands
    between rows when the relays stretch the view sideways (Fig. 9); here the row height follows
    the aspect and only the last panel carries the legend.

    Args:
        frames: the panels (:func:`swarm_env.render.frame_from_env`).
        path: the PNG to write; its folder is created if needed.
        ncols: panels per row; ``None``: as many as fit in :data:`FIGURE_MAX_COLUMNS`.

    Returns:
        ``path``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    from swarm_env.render import BACKGROUND_COLOR, draw, fit_limits

    ncols = min(len(frames), FIGURE_MAX_COLUMNS) if ncols is None else ncols
    nrows = math.ceil(len(frames) / ncols)
    limits = fit_limits(frames)
    aspect = (limits[3] - limits[2]) / (limits[1] - limits[0])
    axes_width = PANEL_WIDTH_IN * PANEL_AXES_FRACTION
    panel_h = axes_width * min(max(aspect, PANEL_MIN_ASPECT), 1.0) + PANEL_TITLE_IN
    fig = Figure(figsize=(PANEL_WIDTH_IN * ncols, panel_h * nrows), dpi=FIGURE_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for k, ax in enumerate(axes):
        if k >= len(frames):
            ax.set_axis_off()
            continue
        draw(ax, frames[k], limits=limits, show_legend=k == len(frames) - 1)
        # Tall views leave narrow axes, where matplotlib's default tick density overlaps.
        ax.xaxis.set_major_locator(MaxNLocator(nbins=PANEL_MAX_TICKS))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", facecolor=BACKGROUND_COLOR, bbox_inches="tight")
    return path


def fig_9_cases_1_2(
    runs: Runs, path: Path, *, scenarios: Sequence[str] = TABLE_1_SCENARIOS
) -> Path:
    """Fig. 9 (claim ``table-1``): one column per case; initial, after dispersion, after compaction.

    After dispersion is the end of the dispersion-only run, after compaction the end of the
    sequential run, both with their trajectories.
    """
    initial, dispersed, compacted = STAGES_FIG_9
    frames = []
    for stage in (initial, dispersed, compacted):
        for s in scenarios:
            title = f"Case {case_number(s)}: {stage}"
            if stage == initial:
                run = runs.get(s, "dispersion")
                frames.append(frame(run, run.result.positions[0], title))
            else:
                run = runs.get(s, "dispersion" if stage == dispersed else "sequential")
                frames.append(frame(run, run.result.final_positions, title, run.result.positions))
    return save_panels(frames, path, ncols=len(scenarios))


def fig_10_case_3(runs: Runs, path: Path) -> Path:
    """Fig. 10 (claim ``thm-4.3``): Case 3 under the sequential controller, the run's stages."""
    run = runs.get("paper_case_3", "sequential")
    return save_panels(frames_of(run.env, run.result, "Case 3 (Fig. 10), sequential"), path)


def fig_11_case_4(runs: Runs, path: Path) -> Path:
    """Fig. 11 (claim ``thm-4.4``): Case 4 initial, constant gain final, variable gain final."""
    run = runs.get("paper_case_4", "sequential-variable")
    r = run.result
    constant = runs.get("paper_case_4", "sequential").result
    frames = [
        frame(run, r.positions[0], "Case 4 (Fig. 11): initial"),
        frame(run, constant.final_positions, "constant gain (4.2): final", constant.positions),
        frame(run, r.final_positions, "variable gain (4.4)-(4.5): final", r.positions),
    ]
    return save_panels(frames, path)


def fig_12_case_5(runs: Runs, path: Path) -> Path:
    """Fig. 12 (claim ``case-5``): Case 5 initial, sequential final, Bishop-style final."""
    seq_run, bishop_run = runs.get("paper_case_5", "sequential"), runs.get("paper_case_5", "bishop")
    seq, bishop = seq_run.result, bishop_run.result
    frames = [
        frame(seq_run, seq.positions[0], "Case 5 (Fig. 12): initial"),
        frame(seq_run, seq.final_positions, "sequential: final", seq.positions),
        frame(bishop_run, bishop.final_positions, "Bishop (2011a)-style: final", bishop.positions),
    ]
    return save_panels(frames, path)


DRAWERS: dict[str, Drawer] = {
    "table-1": fig_9_cases_1_2,
    "thm-4.3": fig_10_case_3,
    "thm-4.4": fig_11_case_4,
    "case-5": fig_12_case_5,
}
"""Claim id -> the figure that illustrates it."""


def fig_final_formations(
    outcomes: Sequence[dict[str, Any]], path: Path, *, agents: Sequence[int] = (20, 100)
) -> Path | None:
    """Final random-cluster formations per controller at each N in ``agents``, and the lattice.

    One row per N: the first recorded seed of each controller (outcomes of
    :func:`baselines.reproduction.beyond.formation_outcome`, which keep ``final_positions``),
    then the densest patch of the triangular lattice at spacing d1
    (:func:`swarm_env.formations.lattice`). Links within d2 are drawn, in psi's band
    (d1 - eta, d1 + eta) dark, others light.

    Returns:
        ``path``, or ``None`` when no outcome of those sizes holds final positions.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from swarm_env.config import EnvConfig
    from swarm_env.formations import lattice
    from swarm_env.metrics import max_unit_pairs

    config = EnvConfig()
    grid: list[list[tuple[str, np.ndarray]]] = []
    for n in agents:
        runs = [
            o
            for o in outcomes
            if o["scenario"] == "random_cluster"
            and o["n_agents"] == n
            and "final_positions" in o
            and o.get("start_filter") is None
        ]
        # The faithful law first, then the others by name, in every row.
        controllers = sorted(
            dict.fromkeys(o["controller"] for o in runs), key=lambda c: (c != "sequential", c)
        )
        row = []
        for name in controllers:
            # The first held-out seed at the shortest budget: the table's main row.
            first = min(
                (o for o in runs if o["controller"] == name),
                key=lambda o: (o["seed"], o.get("budget") or 0),
            )
            title = f"{name}, N = {n}, seed {first['seed']}: compactness {first['compactness']:.2f}"
            row.append((title, np.asarray(first["final_positions"])))
        if row:
            best = f"densest lattice, N = {n}: {max_unit_pairs(n)} links at d1"
            row.append((best, lattice(n, config.d1)))
            grid.append(row)
    if not grid:
        return None
    ncols = max(len(r) for r in grid)
    fig = Figure(figsize=(PANEL_WIDTH_IN * ncols, PANEL_WIDTH_IN * len(grid)), dpi=FIGURE_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(grid), ncols, squeeze=False)
    for r, row in enumerate(grid):
        for c in range(ncols):
            ax = axes[r, c]
            if c >= len(row):
                ax.set_axis_off()
                continue
            title, p = row[c]
            p = p - p.mean(axis=0)
            d = np.linalg.norm(p[:, None] - p[None], axis=-1)
            i, j = np.nonzero(np.triu(d <= config.d2, 1))
            band = np.abs(d[i, j] - config.d1) < config.eta
            for a, b, inside in zip(i, j, band, strict=True):
                ax.plot(*p[[a, b]].T, color="0.15" if inside else "0.75", lw=0.8, zorder=1)
            ax.scatter(p[:, 0], p[:, 1], s=12, color="tab:blue", zorder=2)
            ax.set_aspect("equal")
            ax.set_title(title, fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
