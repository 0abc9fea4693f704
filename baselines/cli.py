"""``swarm-env run``: the main job, a controller on a scenario, a metrics table and a figure.

Registered through the ``swarm_env.commands`` entry-point group (see :mod:`swarm_env.cli`).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from baselines.protocol import controller_names, make_controller
from baselines.reproduction.figures import frames_of
from baselines.rollout import Rollout, rollout
from swarm_env.cli import (
    CommandLineError,
    add_config_arguments,
    check_output_path,
    config_overrides,
    parse_key_values,
    user_input,
)

TABLE_METRICS: tuple[tuple[str, str], ...] = (
    ("links", "links"),
    ("mean_degree", "mean deg"),
    ("compactness", "compactness"),
    ("in_G", "in G"),
    ("fraction_in_band_triangle", "in band triangle"),
    ("triangle_angle_error_deg", "triangle angle error (deg)"),
    ("algebraic_connectivity", "λ2"),
    ("min_distance", "min dist (m)"),
    ("coverage", "hull area (m²)"),
    ("links_lost", "links lost (protected)"),
    ("new_links_dropped", "new links dropped"),
    ("components", "components"),
    ("relays_reachable", "relays reached"),
    ("connectivity_lost", "connectivity lost"),
)
"""Columns of the printed table: metric key and header. ``in G``: every robot a vertex of an
in-band triangle (G(d1, d2)); ``links lost`` counts protected links (held since reset or
CONFINED), ``new links dropped`` the NEW links that appeared and broke again; ``components`` of
the working robots and relays, the share of relays reached and the pieces cut off the network
since the start (``connectivity lost``)."""
RUN_OWN_FIELDS: dict[str, str] = {"scenario": "--scenario", "n_agents": "--n-agents"}
"""Config fields ``run`` sets with its own options, refused in ``--env``."""
RUN_COUNTERS: tuple[str, ...] = ("links_lost", "new_links_dropped", "connectivity_lost")
"""Metrics counted since the reset: the stage table reads them from the run, not a snapshot."""


def snapshot_metrics(env: Any, positions: np.ndarray) -> dict[str, Any]:
    """All metrics of ``env`` with its robots placed at ``positions`` (for the stage table).

    The env is re-evaluated through its public reset with ``options={"positions": ...}``, so the
    numbers come from exactly the same code as during the run.
    """
    env.reset(options={"positions": positions})
    return env.metrics()


def stage_table(env: Any, result: Rollout) -> list[tuple[str, int, dict[str, Any]]]:
    """(stage, step, metrics) for the start, the end of dispersion and the end of the run."""
    stages = [("initial", 0, result.positions[0])]
    if result.dispersion_positions is not None and result.dispersion_step:
        stages.append(("after dispersion", result.dispersion_step, result.dispersion_positions))
    stages.append(("final", result.n_steps, result.final_positions))
    rows = []
    for name, step, positions in stages:
        metrics = snapshot_metrics(env, positions)
        record = np.searchsorted(result.steps, step)
        for key in RUN_COUNTERS:
            metrics[key] = int(result.metrics[key][record])
        rows.append((name, step, metrics))
    return rows


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.3g}"
    return str(value)


def format_table(rows: list[tuple[str, int, dict[str, Any]]], relay_names: tuple[str, ...]) -> str:
    """A markdown table of the stages, with hops from the base when there is one."""
    headers = ["stage", "step"] + [h for _, h in TABLE_METRICS]
    has_base = any(r[2].get("hops_from_base") is not None for r in rows)
    if has_base:
        headers += ["hops base→robots (max)"] + [f"hops base→{n}" for n in relay_names]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for name, step, m in rows:
        cells = [name, str(step)] + [_fmt(m[key]) for key, _ in TABLE_METRICS]
        if has_base:
            hops = np.asarray(m["hops_from_base"])
            n_robots = len(hops) - len(relay_names)
            robot_hops = hops[:n_robots]
            cells.append("unreachable" if (robot_hops < 0).any() else str(int(robot_hops.max())))
            cells += [str(int(h)) if h >= 0 else "unreachable" for h in hops[n_robots:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run_command(args: argparse.Namespace) -> int:
    """Handler of ``swarm-env run``."""
    import swarm_env

    config = config_overrides(args)
    config["scenario"] = args.scenario
    if args.n_agents is not None:
        config["n_agents"] = args.n_agents
    with user_input():
        extra = parse_key_values(args.env, "--env")
        for key, option in RUN_OWN_FIELDS.items():
            if key in extra:
                raise ValueError(f"--env: set {key} with {option}, not --env {key}=...")
        config.update(extra)
        env = swarm_env.parallel_env(**config)
        controller = make_controller(args.controller, env)
    if args.gif_frames < 1:
        raise CommandLineError(f"--gif-frames must be >= 1, got {args.gif_frames}")
    if args.seed < 0:
        raise CommandLineError(f"--seed must be >= 0, got {args.seed}")
    figure = None
    if args.figure != "none":
        figure = Path(args.figure or f"runs/{args.scenario}-{args.controller}.png")
        check_image_path("--figure", args.figure or str(figure), figure_formats())
    if args.gif:
        check_image_path("--gif", args.gif, (GIF_SUFFIX,))
    result = rollout(env, controller, seed=args.seed)
    final = dict(result.final_metrics)
    rows = stage_table(env, result)
    summary = {
        "scenario": args.scenario,
        "controller": args.controller,
        "steps": result.n_steps,
        "dispersion_step": result.dispersion_step,
        "converged_step": result.converged_step,
    }
    if args.json:
        print(json.dumps({**final, **summary}, default=_json_default))
    else:
        print(
            f"{args.controller} on {args.scenario} (N = {env.n_agents}, seed {args.seed}): "
            f"{result.n_steps} steps, dispersion done at step {result.dispersion_step}, "
            f"converged at step {result.converged_step}"
        )
        print(format_table(rows, env.relay_names))
    if figure is not None or args.gif:
        from swarm_env.render import frame_from_env, save_figure, save_gif

        title = f"{args.scenario} / {args.controller}"
    if figure is not None:
        save_figure(frames_of(env, result, title), figure, same_limits=True)
        if not args.json:
            print(f"figure: {figure}")
    if args.gif:
        gif = Path(args.gif)
        stride = max(1, len(result.positions) // args.gif_frames)
        frames = [
            frame_from_env(env, result.positions[t], title=f"{title}: step {int(result.steps[t])}")
            for t in range(0, len(result.positions), stride)
        ]
        save_gif(frames, gif)
        if not args.json:
            print(f"gif: {gif}")
    return 0


GIF_SUFFIX = "gif"
"""The one format ``--gif`` writes."""


def figure_formats() -> tuple[str, ...]:
    """File suffixes matplotlib can save (without the dot)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(FigureCanvasBase.get_supported_filetypes())


def check_image_path(option: str, raw: str, formats: tuple[str, ...]) -> None:
    """Refuse a folder or an unknown format for an image file now, then create its folder."""
    path = Path(raw)
    if raw.endswith(("/", "\\")) or path.is_dir():
        example = path / f"run.{'png' if 'png' in formats else formats[0]}"
        raise CommandLineError(f"{option}: {raw!r} is a folder; give a file name, e.g. {example}")
    suffix = path.suffix[1:].lower()
    if suffix not in formats and not (suffix == "" and "png" in formats):
        raise CommandLineError(
            f"{option}: cannot write {suffix!r} files ({raw!r}); use one of {', '.join(formats)}"
        )
    check_output_path(option, path)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {value!r}")


def add_run_command(subparsers: Any) -> None:
    """Register ``swarm-env run``."""
    p = subparsers.add_parser(
        "run",
        help="run a controller on a scenario: metrics table and Fig. 9-style figure",
        description="Run a scripted controller to convergence, print the metrics at the start, "
        "after dispersion and at the end, and write a figure.",
    )
    p.add_argument("--scenario", default="paper_case_1", help="scenario name (swarm-env info)")
    p.add_argument(
        "--controller", default="sequential", choices=controller_names(), help="controller"
    )
    p.add_argument("--n-agents", type=int, default=None, help="N for generated scenarios")
    p.add_argument("--seed", type=int, default=0, help="seed of the env and the controller")
    p.add_argument("--json", action="store_true", help="print the final metrics as JSON")
    p.add_argument(
        "--figure",
        default=None,
        help="figure path (default runs/<scenario>-<controller>.png; 'none' to skip)",
    )
    p.add_argument("--gif", default=None,
                   help="also write an animation to this .gif path (with --figure none too)")
    p.add_argument("--gif-frames", type=int, default=60, help="frames in the GIF")
    p.add_argument("--env", nargs="*", default=[], metavar="KEY=VALUE",
                   help="swarm_env.EnvConfig overrides, as evaluate takes them, e.g. "
                   "protect=connectivity (the connectivity task) or d2=1.1")
    add_config_arguments(p)
    p.set_defaults(func=run_command)
