"""``swarm-env train`` and ``swarm-env evaluate``, registered through the ``swarm_env.commands``
entry-point group (see :mod:`swarm_env.cli`). Without the entry points installed,
``python -m training.cli train ...`` runs the same commands.

Building the parsers imports neither torch nor Stable-Baselines3; the handlers do.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from training.args import add_dataclass_arguments, from_namespace, parse_key_values

DEFAULT_CONTROLLERS: tuple[str, ...] = ("sequential", "dispersion", "zero", "random")
DEFAULT_EVAL_N: tuple[int, ...] = (4, 7, 10)


def _train(ns: argparse.Namespace) -> int:
    from training.train import train

    path = train(from_namespace(ns))
    print(f"model: {path}")
    return 0


def add_train_command(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``train`` (every :class:`training.args.TrainArgs` field is an option)."""
    parser = subparsers.add_parser(
        "train",
        help="train a shared policy with PPO (or SAC) on the batch engine",
        description="Train one policy shared by every robot (Stable-Baselines3 on the batch "
        "engine). Timesteps count robot steps.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter
        if False
        else argparse.HelpFormatter,
    )
    add_dataclass_arguments(parser)
    parser.set_defaults(func=_train)
    return parser


def _evaluate(ns: argparse.Namespace) -> int:
    from training.evaluate import evaluate, format_table, plot_learning_curves

    if ns.threads and any(":" in spec for spec in ns.controller or ()):
        import torch

        torch.set_num_threads(ns.threads)
    env_overrides = parse_key_values(ns.env, "--env")
    report = evaluate(
        ns.controller or list(DEFAULT_CONTROLLERS),
        n_agents=ns.n_agents,
        seeds=ns.seeds,
        scenario=ns.scenario,
        max_steps=ns.max_steps,
        env_overrides=env_overrides,
        out_dir=ns.out,
        plot=not ns.no_plot,
        progress=(lambda line: print(line, file=sys.stderr)) if ns.verbose else None,
    )
    print(format_table(report))
    if ns.out is not None:
        print(f"\nwrote {ns.out / 'eval.json'}, {ns.out / 'eval.md'}"
              + ("" if ns.no_plot else f", {ns.out / 'eval.png'}"))
    if ns.learning_curves:
        runs = parse_key_values(ns.learning_curves, "--learning-curves")
        target = (ns.out or Path(".")) / "learning_curves.png"
        if plot_learning_curves({k: Path(str(v)) for k, v in runs.items()}, target):
            print(f"wrote {target}")
    return 0


def add_evaluate_command(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``evaluate``."""
    from training.evaluate import DEFAULT_MAX_STEPS, DEFAULT_SCENARIO

    parser = subparsers.add_parser(
        "evaluate",
        help="score controllers and checkpoints with the shared rollout loop",
        description="Mean ± 95% CI over seeds of final links, fraction in a triangle, max angle "
        "error, links lost, convergence and distances, per controller and N.",
    )
    parser.add_argument(
        "--controller", action="append", default=None, metavar="SPEC",
        help="a baseline name (sequential, dispersion, zero, random, ...) or ALGO:PATH for a "
        f"checkpoint (ppo:model.zip); repeat it; default {' '.join(DEFAULT_CONTROLLERS)}",
    )
    parser.add_argument("--n-agents", type=int, nargs="+", default=list(DEFAULT_EVAL_N),
                        help="swarm sizes N (default: %(default)s)")
    parser.add_argument("--seeds", type=int, default=10,
                        help="episodes per cell, seeds 0 .. M-1 (default: %(default)s)")
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help="start generator (default: %(default)s)")
    parser.add_argument("--max-steps", type=int, default=DEFAULT_MAX_STEPS,
                        help="step budget per episode (default: %(default)s)")
    parser.add_argument("--env", nargs="*", default=[], metavar="KEY=VALUE",
                        help="other swarm_env.EnvConfig overrides, e.g. d2=1.1")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for eval.json, eval.md and eval.png")
    parser.add_argument("--no-plot", action="store_true", help="skip eval.png")
    parser.add_argument("--learning-curves", nargs="*", default=[], metavar="LABEL=RUN_DIR",
                        help="also plot these training runs' curves into learning_curves.png")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads for checkpoints (default: %(default)s)")
    parser.add_argument("--verbose", action="store_true", help="print each cell as it finishes")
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
