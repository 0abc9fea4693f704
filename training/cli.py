"""``swarm-env train`` and ``swarm-env evaluate``, registered through the ``swarm_env.commands``
entry-point group (see :mod:`swarm_env.cli`). Without the entry points installed,
``python -m training.cli train ...`` runs the same commands.

Building the parsers imports neither torch nor Stable-Baselines3; the handlers do.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from swarm_env.cli import CommandLineError, check_output_path, user_input
from training.args import (
    TRAIN_SEED_BASE,
    SeedsAction,
    add_dataclass_arguments,
    from_namespace,
    parse_key_values,
    report_seeds,
)

DEFAULT_CONTROLLERS: tuple[str, ...] = ("sequential", "extended", "dispersion", "zero", "random")
"""The scripted comparison: sequential is the best scripted controller at N = 4, extended beyond."""
DEFAULT_EVAL_N: tuple[int, ...] = (4, 7, 10)


def _train(ns: argparse.Namespace) -> int:
    with user_input():
        args = from_namespace(ns)
        if args.resume is not None and not args.trust_checkpoint:
            from training.checkpoint import check_checkpoint

            check_checkpoint(args.resume, args.algo)  # a damaged or unsafe file: one line
    check_output_path("--out-dir", Path(args.out_dir) / "args.json")
    if args.backend == "rllib":
        require_ray()
        from training.rllib import train_rllib

        path = train_rllib(args)
        print(f"checkpoint: {path}")
        return 0
    from training.checkpoint import CheckpointError
    from training.train import train

    try:
        path = train(args)
    except CheckpointError as exc:  # resume: the checkpoint does not fit these arguments
        raise CommandLineError(str(exc)) from exc
    print(f"model: {path}")
    return 0


def require_ray() -> None:
    """Fail with the install hint when Ray is missing (before any run starts)."""
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise CommandLineError(
            "Ray is not installed: install the ray extra, "
            '`pip install "torch==2.13.0" -e ".[train,ray]"`'
        )


def add_train_command(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``train`` (every :class:`training.args.TrainArgs` field is an option)."""
    parser = subparsers.add_parser(
        "train",
        help="train a shared policy with PPO (or SAC) on the batch engine, or on Ray",
        description="Train one policy shared by every robot (Stable-Baselines3 on the batch "
        "engine, or RLlib's PPO on Ray with --backend rllib). Timesteps count robot steps.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter
        if False
        else argparse.HelpFormatter,
    )
    add_dataclass_arguments(parser)
    parser.set_defaults(func=_train)
    return parser


def _positive_int(raw: str) -> int:
    try:
        value = int(raw)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an int >= 1, got {raw!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an int >= 1, got {value}")
    return value


def _faults(items: Sequence[str]) -> dict[str, Any]:
    """``--fault NAME=LEVEL`` items as config fields, each named one of the fault fields."""
    from swarm_env.config import FAULT_FIELDS

    faults = parse_key_values(items, "--fault")
    unknown = [name for name in faults if name not in FAULT_FIELDS]
    if unknown:
        raise CommandLineError(
            f"--fault: unknown fault(s) {', '.join(unknown)}; faults: {', '.join(FAULT_FIELDS)}"
        )
    return faults


EVALUATE_OWN_FIELDS: dict[str, str] = {
    "n_agents": "--n-agents",
    "scenario": "--scenario",
    "max_steps": "--max-steps",
}
"""Config fields ``evaluate`` sets from its own options, refused in ``--env``."""


def _check_cells(ns: argparse.Namespace, controllers: Sequence[str],
                 env_overrides: dict[str, Any]) -> None:
    """Build every (controller, N) cell's env and controller once, so that a bad N, scenario,
    env field or controller-env mismatch costs one line before any episode runs."""
    import numpy as np

    import swarm_env
    from swarm_env.scenarios import make_scenario
    from training.evaluate import controller_factory

    for key, option in EVALUATE_OWN_FIELDS.items():
        if key in env_overrides:
            raise ValueError(f"--env: set {key} with {option}, not --env {key}=...")
    factories = [controller_factory(spec, trust=ns.trust_checkpoint) for spec in controllers]
    for n in ns.n_agents:
        env = swarm_env.parallel_env(
            scenario=ns.scenario, n_agents=n, max_steps=ns.max_steps, **env_overrides
        )
        config = env.config
        # Paper cases fix N: a mismatch would surface only when a start is drawn.
        make_scenario(config.scenario, n_agents=config.n_agents, rng=np.random.default_rng(0),
                      d1=config.d1, d2=config.d2)
        for factory in factories:
            factory(env)


def _evaluate(ns: argparse.Namespace) -> int:
    from training.evaluate import evaluate, format_table, plot_learning_curves

    if ns.merge:
        return _merge(ns)
    if ns.threads < 0:
        raise CommandLineError(f"--threads must be >= 0 (0: torch's default), got {ns.threads}")
    if ns.threads and any(":" in spec for spec in ns.controller or ()):
        import torch

        torch.set_num_threads(ns.threads)
    controllers = ns.controller or list(DEFAULT_CONTROLLERS)
    with user_input():
        env_overrides = parse_key_values(ns.env, "--env")
        env_overrides.update(_faults(ns.fault))
        _check_cells(ns, controllers, env_overrides)
        if ns.ray_address is not None:
            from baselines.tasks import connect_ray

            connect_ray(ns.ray_address)
    if ns.out is not None:
        check_output_path("--out", Path(ns.out) / "eval.json")
    # With --json, stdout carries the report alone: anything else printed goes to stderr.
    notes = sys.stderr if ns.json else sys.stdout
    with contextlib.redirect_stdout(sys.stderr) if ns.json else contextlib.nullcontext():
        report = evaluate(
            controllers,
            n_agents=ns.n_agents,
            seeds=ns.seeds,
            scenario=ns.scenario,
            max_steps=ns.max_steps,
            env_overrides=env_overrides,
            out_dir=ns.out,
            plot=not ns.no_plot,
            progress=(lambda line: print(line, file=sys.stderr)) if ns.verbose else None,
            workers=ns.workers,
            ray_address=ns.ray_address,
            progress_bar=True,
            trust_checkpoints=ns.trust_checkpoint,
        )
        curves = None
        if ns.learning_curves:
            runs = parse_key_values(ns.learning_curves, "--learning-curves")
            target = (ns.out or Path(".")) / "learning_curves.png"
            curves = plot_learning_curves({k: Path(str(v)) for k, v in runs.items()}, target)
    if ns.json:
        print(json.dumps(report.to_json(), indent=2, allow_nan=False))
    else:
        print(format_table(report))
    if ns.out is not None:
        print(f"wrote {ns.out / 'eval.json'}, {ns.out / 'eval.md'}"
              + ("" if ns.no_plot else f", {ns.out / 'eval.png'}"), file=notes)
    if curves is not None:
        print(f"wrote {curves}", file=notes)
    return 0


def _merge(ns: argparse.Namespace) -> int:
    """``evaluate --merge A/eval.json B/eval.json --out DIR``: one report, no episode run."""
    from training.evaluate import EvalReport, format_table, merge_reports, write_report

    with user_input():
        if ns.out is None:
            raise ValueError("--merge needs --out, the folder of the merged report")
        check_output_path("--out", Path(ns.out) / "eval.json")
        reports = []
        for path in ns.merge:
            if not Path(path).is_file():
                raise ValueError(f"--merge: no report at {str(path)!r}")
            try:
                reports.append(EvalReport.from_json(json.loads(Path(path).read_text())))
            except (json.JSONDecodeError, KeyError, TypeError) as exc:
                raise ValueError(f"--merge: {str(path)!r} is not an eval.json ({exc})") from None
        report = merge_reports(reports)
    write_report(report, Path(ns.out), plot=not ns.no_plot)
    print(format_table(report))
    return 0


def add_evaluate_command(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``evaluate``."""
    from baselines.scoring import DEFAULT_MAX_STEPS, DEFAULT_SCENARIO

    held_out = report_seeds()
    parser = subparsers.add_parser(
        "evaluate",
        help="score controllers and checkpoints with the shared rollout loop",
        description="Mean ± 95% CI over seeds, per controller and N, of the final compactness, "
        "in_G rate, fraction in an in-band triangle, band links and triangle angle error; "
        "protected links lost and NEW links dropped over the run; whether and when the swarm "
        "settled; final and closest robot distance. The default seeds "
        f"{held_out[0]}-{held_out[-1]} are held out: no training or validation episode starts "
        "there.",
    )
    parser.add_argument(
        "--controller", action="append", default=None, metavar="SPEC",
        help="a baseline name (sequential, extended, dispersion, zero, random, ...) or ALGO:PATH "
        f"for a checkpoint (ppo:model.zip); append +guard (ppo:model.zip+guard) to act "
        "through the scripted laws' reach guard (baselines.protocol.ReachGuarded); repeat it; "
        f"default {' '.join(DEFAULT_CONTROLLERS)}",
    )
    parser.add_argument("--n-agents", type=int, nargs="+", default=list(DEFAULT_EVAL_N),
                        help="swarm sizes N (default: %(default)s)")
    parser.add_argument(
        "--seeds", nargs="+", action=SeedsAction, default=None, metavar="SEEDS",
        help="a count M (seeds 0 .. M-1), or seeds and inclusive ranges: 100-119, 3 5 7, "
        f"100-104 200 (default: the held-out seeds {held_out[0]}-{held_out[-1]}; training "
        f"uses {TRAIN_SEED_BASE} and up, validation eval_seed_offset up, 10000 by default)",
    )
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help="start generator (default: %(default)s)")
    parser.add_argument("--max-steps", type=int, default=DEFAULT_MAX_STEPS,
                        help="step budget per episode (default: %(default)s)")
    parser.add_argument("--env", nargs="*", default=[], metavar="KEY=VALUE",
                        help="other swarm_env.EnvConfig overrides, e.g. d2=1.1 or "
                        "observation=local (for a checkpoint trained on it)")
    parser.add_argument("--fault", action="append", default=[], metavar="NAME=LEVEL",
                        help="a fault and its level, e.g. position_noise_std=0.02, d2_spread=0.1, "
                        "failure_rate=0.01 (1/s) or message_loss=0.3; repeat it to combine")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for eval.json, eval.md and eval.png")
    parser.add_argument("--json", action="store_true",
                        help="print the whole report (summary and every episode) as JSON on "
                        "stdout instead of the table; notes and progress go to stderr")
    parser.add_argument("--no-plot", action="store_true", help="skip eval.png")
    parser.add_argument("--merge", nargs="+", metavar="EVAL_JSON",
                        help="combine earlier reports (same seeds, budget and scenario) into "
                             "--out instead of running episodes")
    parser.add_argument("--learning-curves", nargs="*", default=[], metavar="LABEL=RUN_DIR",
                        help="also plot these training runs' curves into learning_curves.png")
    parser.add_argument("--workers", type=_positive_int, default=1,
                        help="processes scoring (controller, N) cells in parallel; the report "
                        "does not depend on it (default: %(default)s)")
    parser.add_argument("--ray-address", default=None, metavar="ADDRESS",
                        help="score each (controller, N, seed) episode as a Ray task: auto or "
                        "HOST:PORT joins a cluster, local starts Ray here (needs the ray extra; "
                        "the report is the same; --workers is then unused)")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads of this process, 0 for torch's default; a "
                        "checkpoint's own calls act with one (training.threads.INFERENCE_THREADS) "
                        "(default: %(default)s)")
    parser.add_argument("--trust-checkpoint", action="store_true",
                        help="load checkpoints that need their pickled objects (SB3 zips with "
                        "settings outside the known list, every rllib:PATH): this RUNS CODE "
                        "from the files, so only for files you trust; without it an SB3 zip "
                        "gives its weights only (README, Checkpoints)")
    parser.add_argument("--verbose", action="store_true",
                        help="print each cell to stderr as it finishes")
    parser.set_defaults(func=_evaluate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m training.cli {train,evaluate} ...`` without the installed entry points."""
    parser = argparse.ArgumentParser(prog="python -m training.cli")
    sub = parser.add_subparsers(dest="command", required=True)
    add_train_command(sub)
    add_evaluate_command(sub)
    ns = parser.parse_args(argv)
    return int(ns.func(ns) or 0)


if __name__ == "__main__":
    sys.exit(main())
