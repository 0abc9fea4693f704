"""Score controllers and checkpoints with the shared rollout loop; tables, JSON and plots.

Every controller, scripted or learned, runs through :func:`baselines.rollout` on a fresh
:class:`swarm_env.CompactFormationEnv` per (N, seed), with the same seeds, the same budget and the
same convergence rule, so the numbers are comparable row by row. A spec is a baseline name
(``sequential``, ``extended``, ``dispersion``, ``zero``, ``random``, ...) or ``ALGO:PATH`` for a
checkpoint (``ppo:training/checkpoints/ppo_bc_n4.zip``).

The per-episode metrics, their summaries (mean and 95 % Student-t interval) and the validation
score are those of :mod:`baselines.scoring`, which needs no torch; this module adds what a report
needs: checkpoints as controllers, the grid of (controller, N) cells, tables, JSON and plots.

Seeds: by default the held-out report seeds :func:`training.args.report_seeds` (20000 .. 20019),
disjoint from the training seeds (10^9 and up) and the validation seeds that pick a checkpoint
(``eval_seed_offset`` up, 10000 by default); see the seed plan in :mod:`training.args`.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import swarm_env
from baselines import controller_names, make_controller
from baselines.protocol import ArrayController, LeadingFields, ReachGuarded
from baselines.scoring import (
    CONFIDENCE,
    DEFAULT_MAX_STEPS,
    DEFAULT_SCENARIO,
    EPISODE_METRICS,
    HIGHER_IS_BETTER,
    METRIC_RANGE,
    UNITS,
    ControllerFactory,
    score,
    summarise,
)
from baselines.tasks import Progress, process_context, run_tasks
from training.args import TRAIN_SEED_BASE, parse_seeds, report_seeds
from training.threads import INFERENCE_THREADS

SPEC_SEPARATOR = ":"
GUARD_SUFFIX = "+guard"
"""A spec ending in this (``ppo:model.zip+guard``) acts through
:class:`baselines.protocol.ReachGuarded`: the scripted laws' reach guard as a safety layer."""
RLLIB_ALGO = "rllib"
"""``rllib:PATH``: a checkpoint of ``swarm-env train --backend rllib`` (:mod:`training.rllib`)."""
PLOT_COLUMNS: int = 4
PLOT_PANEL_SIZE: tuple[float, float] = (3.6, 2.8)
"""Inches per plot panel."""
PLOT_DPI: int = 120
LEGEND_ROW_FRACTION: float = 0.035
"""Figure height reserved per row of the legend under the panels (fraction of the figure)."""


NOT_MEASURED: Mapping[str, float] = {"mean": math.nan, "ci": math.nan, "n": 0}
"""The summary cell of a metric a stored report does not have (the table shows it as –)."""


@dataclass
class EvalReport:
    """What :func:`evaluate` measured."""

    controllers: list[str]
    n_agents: list[int]
    seeds: list[int]
    max_steps: int
    scenario: str
    episodes: dict[str, dict[int, list[dict[str, float]]]]  # spec -> N -> per-seed metrics
    summary: dict[str, dict[int, dict[str, dict[str, float]]]] = field(default_factory=dict)
    # spec -> N -> metric -> {"mean", "ci", "n"}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> EvalReport:
        """Inverse of :meth:`to_json` (null back to NaN)."""

        def cells(d: Mapping[str, Any]) -> dict[int, Any]:
            return {int(n): v for n, v in d.items()}

        def filled(d: Mapping[str, Any]) -> dict[int, Any]:
            # A report written before a metric existed reads as "not measured" (NaN, n = 0).
            return {n: {m: v.get(m, NOT_MEASURED) for m in EPISODE_METRICS}
                    for n, v in cells(d).items()}

        return cls(
            controllers=list(data["controllers"]),
            n_agents=[int(n) for n in data["n_agents"]],
            seeds=[int(s) for s in data["seeds"]],
            max_steps=int(data["max_steps"]),
            scenario=data["scenario"],
            episodes={c: cells(e) for c, e in _none_to_nan(data["episodes"]).items()},
            summary={c: filled(s) for c, s in _none_to_nan(data["summary"]).items()},
        )

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict (NaN as null)."""
        return _nan_to_none(
            {
                "controllers": self.controllers,
                "n_agents": self.n_agents,
                "seeds": self.seeds,
                "max_steps": self.max_steps,
                "scenario": self.scenario,
                "confidence": CONFIDENCE,
                "metrics": list(EPISODE_METRICS),
                "higher_is_better": dict(HIGHER_IS_BETTER),
                "units": dict(UNITS),
                "summary": {c: {str(n): v for n, v in s.items()} for c, s in self.summary.items()},
                "episodes": {
                    c: {str(n): v for n, v in e.items()} for c, e in self.episodes.items()
                },
            }
        )


def resolve_seeds(seeds: int | str | Sequence[int] | None) -> list[int]:
    """The seed list of :func:`evaluate`: ``None`` the held-out report seeds, an int M seeds
    ``0 .. M-1``, a string the ``--seeds`` syntax (:func:`training.args.parse_seeds`), or the
    seeds themselves (non-negative, each once)."""
    if seeds is None:
        out = report_seeds()
    elif isinstance(seeds, str):
        out = parse_seeds(seeds)
    elif isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ValueError(f"seeds must be >= 1 (a count) or a list of seeds, got {seeds}")
        out = list(range(int(seeds)))
    else:
        out = []
        for s in seeds:
            if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
                raise ValueError(f"seeds must be non-negative ints, got {s!r}")
            out.append(int(s))
        if not out:
            raise ValueError("seeds must name at least one seed, got none")
        twice = sorted({s for s in out if out.count(s) > 1})
        if twice:
            raise ValueError(f"seeds named more than once: {twice}")
    if max(out) >= TRAIN_SEED_BASE:
        warnings.warn(
            f"seeds from {TRAIN_SEED_BASE} up are the training seeds: a learned policy has seen "
            "those starts, so its scores there are not held out",
            stacklevel=3,
        )
    return out


def controller_factory(
    spec: str, *, trust: bool = False, threads: int | None = INFERENCE_THREADS
) -> ControllerFactory:
    """``env -> controller`` for a baseline name or ``ALGO:PATH`` (a checkpoint, loaded once).

    Either may end in :data:`GUARD_SUFFIX`: the controller then acts through
    :class:`baselines.protocol.ReachGuarded`, so that no robot link it holds outgrows its reach.
    A checkpoint loads its weights only (:mod:`training.checkpoint`); ``trust`` also accepts
    one that needs its pickled objects, which runs code from the file (RLlib checkpoints
    always do, so they need ``trust``). A checkpoint acts with ``threads`` torch threads
    (``None``: torch's setting).
    """
    if spec.endswith(GUARD_SUFFIX):
        inner = controller_factory(spec[: -len(GUARD_SUFFIX)], trust=trust, threads=threads)
        return lambda env: ReachGuarded(inner(env), env.layout, env.config)
    algo, sep, path = spec.partition(SPEC_SEPARATOR)
    if sep and algo == RLLIB_ALGO:
        if not trust:
            from training.checkpoint import refuse_rllib_checkpoint

            refuse_rllib_checkpoint(path)
        return _rllib_factory(spec, path, threads)
    if sep:
        from training.policy import ALGORITHMS, PolicyController

        if algo not in ALGORITHMS:
            raise ValueError(
                f"controller {spec!r}: a checkpoint spec is ALGO:PATH with ALGO in "
                f"{sorted(ALGORITHMS)}, got ALGO={algo!r}"
            )
        return _checked(
            PolicyController.load(path, algo=algo, name=spec, trust=trust, threads=threads)
        )
    if spec not in controller_names():
        raise ValueError(
            f"unknown controller {spec!r}; use one of {', '.join(controller_names())} or "
            "ALGO:PATH for a checkpoint"
        )
    return lambda env: make_controller(spec, env)


def _trained_layout(size: int) -> str:
    """``", e.g. --env ..."``: the observation fields whose vector has ``size`` floats."""
    from training.policy import layout_for, observation_kind

    try:
        kind = observation_kind(size)
        layout = layout_for(size, kind)
    except ValueError:
        return ""
    return f", e.g. --env observation={kind} max_neighbors={layout.max_neighbors}"


def _rllib_factory(spec: str, path: str, threads: int | None) -> ControllerFactory:
    """``env -> controller`` for ``rllib:PATH`` (an RLlib checkpoint, loaded once; needs Ray)."""
    try:
        from training.rllib import RLlibController
    except ImportError as err:
        raise ValueError(
            f"controller {spec!r} needs Ray's RLlib ({err}); install the ray extra, "
            '`pip install "torch==2.13.0" -e ".[train,ray]"`'
        ) from err
    try:
        # The caller checked trust.
        policy = RLlibController.load(path, name=spec, trust=True, threads=threads)
    except FileNotFoundError:
        raise
    except Exception as exc:  # noqa: BLE001 - a damaged folder fails in many ways inside Ray
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ValueError(
            f"controller {spec!r}: cannot load the RLlib checkpoint ({type(exc).__name__}: "
            f"{first})"
        ) from exc

    return _checked(policy)


def _checked(policy: ArrayController) -> ControllerFactory:
    """``env -> policy`` that first checks the env's observation size against the policy's."""

    def checked(env: swarm_env.CompactFormationEnv) -> ArrayController:
        layout = env.layout
        if layout.size != policy.obs_dim and layout.base_size == policy.obs_dim:
            # d2_spread appends each link's reach: the policy reads what it was trained on.
            return LeadingFields(policy, layout)
        policy.check_layout(layout, who=f"checkpoint {policy.name!r}",
                            hint=_trained_layout(policy.obs_dim))
        return policy

    return checked


def evaluate(
    controllers: Sequence[str],
    n_agents: Sequence[int] = (4, 7, 10),
    seeds: int | str | Sequence[int] | None = None,
    *,
    scenario: str = DEFAULT_SCENARIO,
    max_steps: int = DEFAULT_MAX_STEPS,
    env_overrides: Mapping[str, Any] | None = None,
    out_dir: str | Path | None = None,
    plot: bool = True,
    progress: Callable[[str], None] | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    progress_bar: bool = False,
    trust_checkpoints: bool = False,
) -> EvalReport:
    """Score every controller at every N over the same seeds.

    Args:
        controllers: specs (baseline names or ``ALGO:PATH``).
        n_agents: swarm sizes.
        seeds: ``None`` for the held-out report seeds (20000 .. 20019), M for seeds
            ``0 .. M-1``, a ``--seeds`` string (``"100-119"``) or the seeds themselves.
        scenario: start generator (a generated one, so that N varies).
        max_steps: step budget per episode (also the env's horizon).
        env_overrides: other :class:`swarm_env.EnvConfig` fields (the physics the policy knows).
        out_dir: write ``eval.json``, ``eval.md`` and ``eval.png`` there.
        plot: write the plot (needs matplotlib).
        progress: called with a line per (controller, N) finished.
        workers: processes scoring (controller, N) cells at once; every episode is seeded, so
            the report is the same for any count.
        ray_address: score each (controller, N, seed) episode as one Ray task there instead
            (``auto``, ``HOST:PORT`` or ``local``: :func:`baselines.tasks.run_tasks`); the
            report is the same as here. Needs the ``ray`` extra.
        progress_bar: with ``ray_address``, a bar over the finished episodes on stderr.
        trust_checkpoints: load checkpoints with their pickled objects, which runs code from
            the files (:func:`controller_factory`); only for files you trust.
    """
    seed_list = resolve_seeds(seeds)
    if not controllers:
        raise ValueError("controllers must name at least one controller")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    trust = bool(trust_checkpoints)
    factories = {  # named errors first
        spec: controller_factory(spec, trust=trust) for spec in controllers
    }
    report = EvalReport(
        controllers=list(controllers),
        n_agents=[int(n) for n in n_agents],
        seeds=seed_list,
        max_steps=int(max_steps),
        scenario=scenario,
        episodes={},
    )
    cells = [(spec, n) for spec in factories for n in report.n_agents]
    for spec in factories:
        report.episodes[spec], report.summary[spec] = {}, {}

    def record(spec: str, n: int, eps: list[dict[str, float]]) -> None:
        report.episodes[spec][n] = eps
        report.summary[spec][n] = summarise(eps)
        if progress is not None:
            progress(f"{spec} N={n}: {_row_text(report.summary[spec][n])}")

    options = {"scenario": scenario, "max_steps": max_steps, "env_overrides": env_overrides}
    if ray_address is not None:
        jobs = [(spec, n, seed, options, trust) for spec, n in cells for seed in seed_list]
        bar = Progress(len(jobs), enabled=progress_bar, desc="evaluate")
        try:
            episodes = run_tasks(
                _score_episode, jobs, ray_address=ray_address,
                on_done=lambda k, _: bar.advance(f"{jobs[k][0]} N={jobs[k][1]} seed {jobs[k][2]}"),
            )
        finally:
            bar.close()
        for c, (spec, n) in enumerate(cells):
            record(spec, n, episodes[c * len(seed_list) : (c + 1) * len(seed_list)])
    elif workers == 1:
        for spec, n in cells:
            record(spec, n, score(factories[spec], n, seed_list, **options))
    else:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(workers, len(cells)),
                                 mp_context=process_context()) as pool:
            futures = {
                cell: pool.submit(_score_cell, cell[0], cell[1], seed_list, options, trust)
                for cell in cells
            }
            for (spec, n), future in futures.items():
                record(spec, n, future.result())
    if out_dir is not None:
        write_report(report, Path(out_dir), plot=plot)
    return report


def _score_cell(
    spec: str, n: int, seeds: list[int], options: dict[str, Any], trust: bool = False
) -> list[dict[str, float]]:
    """:func:`score` of one (controller, N) cell in a worker process (a checkpoint acts with
    one torch thread, :func:`controller_factory`'s default)."""
    return score(controller_factory(spec, trust=trust), n, seeds, **options)


def _score_episode(
    spec: str, n: int, seed: int, options: dict[str, Any], trust: bool = False
) -> dict[str, float]:
    """:func:`score` of one (controller, N, seed) episode, as one Ray task (a one-thread torch)."""
    return _score_cell(spec, n, [seed], options, trust)[0]


def _fmt(cell: Mapping[str, float], episodes: int | None = None) -> str:
    """``mean ± ci``; with ``episodes``, also how many of them had a finite value if not all."""
    mean, ci = cell["mean"], cell["ci"]
    if not math.isfinite(mean):
        return "–"
    digits = 3 if abs(mean) < 10 else 1
    text = f"{mean:.{digits}f}" if not math.isfinite(ci) else f"{mean:.{digits}f} ± {ci:.{digits}f}"
    if episodes is not None and cell["n"] < episodes:
        text += f" ({cell['n']}/{episodes})"
    return text


def _row_text(summary: Mapping[str, Mapping[str, float]]) -> str:
    return ", ".join(f"{k} {_fmt(summary[k])}" for k in EPISODE_METRICS)


def _header(metric: str) -> str:
    unit = UNITS.get(metric)
    return f"{metric} ({unit})" if unit else metric


def format_table(report: EvalReport) -> str:
    """A markdown table: one row per (N, controller), mean ± 95 % CI per metric.

    A cell averaged over fewer episodes than the seeds says how many in brackets, ``(7/20)``:
    ``time_to_converge_s`` averages the converged episodes only and
    ``triangle_angle_error_deg`` those that end with an in-band triangle.
    """
    cols = ["N", "controller", *(_header(m) for m in EPISODE_METRICS)]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for n in report.n_agents:
        for spec in report.controllers:
            s = report.summary[spec][n]
            episodes = len(report.episodes[spec][n])
            cells = [_fmt(s[m], episodes) for m in EPISODE_METRICS]
            lines.append("| " + " | ".join([str(n), f"`{spec}`", *cells]) + " |")
    return "\n".join(lines)


def _seed_text(seeds: Sequence[int]) -> str:
    """``20000..20019`` for a run of consecutive seeds, else the list."""
    if list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}..{seeds[-1]}"
    return ", ".join(map(str, seeds))


def merge_reports(reports: Sequence[EvalReport]) -> EvalReport:
    """One report of several runs' cells (e.g. scripted controllers scored once, checkpoints
    later), in order; they must share seeds, step budget and scenario, and no (controller, N)
    cell may appear twice."""
    if not reports:
        raise ValueError("merge_reports needs at least one report")
    first = reports[0]
    for k, r in enumerate(reports[1:], 1):
        for name in ("seeds", "max_steps", "scenario"):
            if getattr(r, name) != getattr(first, name):
                raise ValueError(
                    f"report {k} has {name}={getattr(r, name)!r}, report 0 has "
                    f"{getattr(first, name)!r}: only runs on the same episodes merge"
                )
    out = EvalReport(controllers=[], n_agents=[], seeds=list(first.seeds),
                     max_steps=first.max_steps, scenario=first.scenario, episodes={})
    for r in reports:
        for spec in r.controllers:
            if spec not in out.controllers:
                out.controllers.append(spec)
                out.episodes[spec], out.summary[spec] = {}, {}
            for n, eps in r.episodes[spec].items():
                if n in out.episodes[spec]:
                    raise ValueError(f"cell ({spec!r}, N = {n}) appears in two reports")
                out.episodes[spec][n] = eps
                out.summary[spec][n] = r.summary[spec][n]
        out.n_agents += [n for n in r.n_agents if n not in out.n_agents]
    out.n_agents.sort()
    missing = [(c, n) for c in out.controllers for n in out.n_agents if n not in out.episodes[c]]
    if missing:
        raise ValueError(f"cells missing from every report: {missing}")
    return out


def write_report(report: EvalReport, out_dir: Path, *, plot: bool = True) -> dict[str, Path]:
    """``eval.json`` (summary + every episode), ``eval.md`` (the table) and ``eval.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "eval.json", "markdown": out_dir / "eval.md"}
    paths["json"].write_text(json.dumps(report.to_json(), indent=2) + "\n")
    held_out = set(report.seeds) <= set(report_seeds())
    note = (
        f"Scenario `{report.scenario}`, seeds {_seed_text(report.seeds)} "
        f"({len(report.seeds)} per cell{', held out' if held_out else ''}), {report.max_steps} "
        f"steps per episode; mean ± {CONFIDENCE:.0%} CI (Student t). `links_lost` counts "
        "protected links (held since reset or CONFINED), `new_links_dropped` NEW links that "
        "broke; `converged`: every commanded speed stayed below `convergence_speed` for the "
        "window. A bracket `(k/M)` says a cell averages k of the M episodes: the converged ones "
        "for `time_to_converge_s`, those ending with an in-band triangle for "
        "`triangle_angle_error_deg`.\n\n"
    )
    paths["markdown"].write_text(note + format_table(report) + "\n")
    if plot:
        png = plot_report(report, out_dir / "eval.png")
        if png is not None:
            paths["plot"] = png
    return paths


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        warnings.warn(
            "matplotlib is missing, so no plot was written; install it with "
            "`pip install -e \".[render]\"`",
            stacklevel=3,
        )
        return None
    return plt


def plot_report(report: EvalReport, path: Path) -> Path | None:
    """Bar charts per metric: groups by N, one bar per controller, 95 % CI error bars (clipped to
    :data:`METRIC_RANGE`); a metric with no finite value in a cell has no bar."""
    plt = _pyplot()
    if plt is None:
        return None
    rows = math.ceil(len(EPISODE_METRICS) / PLOT_COLUMNS)
    fig, axes = plt.subplots(
        rows, PLOT_COLUMNS,
        figsize=(PLOT_PANEL_SIZE[0] * PLOT_COLUMNS, PLOT_PANEL_SIZE[1] * rows),
        squeeze=False,
    )
    x = np.arange(len(report.n_agents))
    width = 0.8 / len(report.controllers)
    for ax, metric in zip(axes.flat, EPISODE_METRICS, strict=False):
        for c, spec in enumerate(report.controllers):
            cells = [report.summary[spec][n][metric] for n in report.n_agents]
            means = np.array([cell["mean"] for cell in cells])
            half = np.array([cell["ci"] if math.isfinite(cell["ci"]) else 0.0 for cell in cells])
            # The t interval can pass a metric's natural bounds (a rate below 0): draw it clipped.
            lo, hi = METRIC_RANGE.get(metric, (-math.inf, math.inf))
            below = means - np.maximum(means - half, lo)
            above = np.minimum(means + half, hi) - means
            errs = np.nan_to_num(np.stack([below, above]))
            ax.bar(x + (c - (len(report.controllers) - 1) / 2) * width, means, width,
                   yerr=errs, capsize=2, label=spec)
        arrow = "higher is better" if HIGHER_IS_BETTER[metric] else "lower is better"
        ax.set_title(f"{_header(metric)}\n({arrow})", fontsize=9)
        ax.set_xticks(x, [f"N={n}" for n in report.n_agents])
    for ax in list(axes.flat)[len(EPISODE_METRICS):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), PLOT_COLUMNS),
               fontsize=8, frameon=False)
    fig.suptitle(
        f"{report.scenario}, {len(report.seeds)} seeds, {report.max_steps} steps "
        f"(mean ± {CONFIDENCE:.0%} CI)", fontsize=10,
    )
    legend_rows = math.ceil(len(labels) / PLOT_COLUMNS)
    fig.tight_layout(rect=(0.0, LEGEND_ROW_FRACTION * legend_rows, 1.0, 1.0))
    fig.savefig(path, dpi=PLOT_DPI)
    plt.close(fig)
    return path


LEARNING_CURVE_COLUMNS: tuple[str, ...] = (
    "rollout/ep_rew_mean",
    "episode_end/metric/compactness",
    "episode_end/metric/in_G",
    "episode_end/metric/links_lost",
    "episode_end/metric/min_distance",
    "eval/score",
)
"""progress.csv columns drawn by :func:`plot_learning_curves`, against time/total_timesteps."""
TIMESTEPS_COLUMN = "time/total_timesteps"


def read_progress(run_dir: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``<run>/logs/progress.csv`` as float arrays (missing cells NaN)."""
    import csv

    path = Path(run_dir) / "logs" / "progress.csv"
    if not path.is_file():
        raise FileNotFoundError(f"no training log at {str(path)!r}")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    keys = rows[0].keys() if rows else []
    return {
        k: np.array([float(r[k]) if r.get(k) not in (None, "") else math.nan for r in rows])
        for k in keys
    }


def plot_learning_curves(
    runs: Mapping[str, str | Path],
    path: str | Path,
    columns: Sequence[str] = LEARNING_CURVE_COLUMNS,
) -> Path | None:
    """One panel per column, one line per run (label -> run folder), against timesteps."""
    plt = _pyplot()
    if plt is None:
        return None
    data = {label: read_progress(run) for label, run in runs.items()}
    fig, axes = plt.subplots(1, len(columns), figsize=(PLOT_PANEL_SIZE[0] * len(columns), 3.0),
                             squeeze=False)
    for ax, column in zip(axes.flat, columns, strict=True):
        for label, cols in data.items():
            if column in cols and TIMESTEPS_COLUMN in cols:
                keep = np.isfinite(cols[column])
                ax.plot(cols[TIMESTEPS_COLUMN][keep], cols[column][keep], label=label)
        ax.set_title(column, fontsize=9)
        ax.set_xlabel("timesteps (robot steps)", fontsize=8)
    if axes.flat[0].get_legend_handles_labels()[0]:  # a run whose episodes never ended has none
        axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=PLOT_DPI)
    plt.close(fig)
    return path


def _none_to_nan(value: Any) -> Any:
    if value is None:
        return math.nan
    if isinstance(value, dict):
        return {k: _none_to_nan(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_none_to_nan(v) for v in value]
    return value


def _nan_to_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_to_none(v) for v in value]
    return value
