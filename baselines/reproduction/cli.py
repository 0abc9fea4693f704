"""``swarm-env reproduce``: the command line of the paper's reproduction.

Registered through the ``swarm_env.commands`` entry-point group (see :mod:`swarm_env.cli`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm_env.cli import CommandLineError, check_output_path, user_input


def reproduce_command(args: argparse.Namespace) -> int:
    """Handler of ``swarm-env reproduce``."""
    # Imported here: the report pulls in matplotlib, which `swarm-env --help` avoids.
    from baselines.reproduction.reproduce import REPORT_NAME, reproduce

    if args.workers < 1:
        raise CommandLineError(f"--workers must be >= 1, got {args.workers}")
    if args.beyond is not None and not args.beyond.is_file():
        raise CommandLineError(f"--beyond must be a recorded outcomes file, got {args.beyond}")
    if args.beyond is not None:
        from baselines.reproduction.tables import load_outcomes

        with user_input():
            load_outcomes(args.beyond)  # every line read before any claim runs
    check_output_path("--out", Path(args.out) / REPORT_NAME)
    if args.ray_address is not None:
        from baselines.tasks import connect_ray

        with user_input():
            connect_ray(args.ray_address)
    report = reproduce(
        args.out,
        quick=args.quick,
        progress=not args.no_progress,
        workers=args.workers,
        ray_address=args.ray_address,
        beyond=args.beyond,
    )
    print(f"report: {report}")
    return 0


def add_reproduce_command(subparsers: Any) -> None:
    """Register ``swarm-env reproduce``."""
    p = subparsers.add_parser(
        "reproduce",
        help="run every claim of the paper and write REPRODUCTION.md with figures",
        description="Run every claim of the paper's Sections 3-6 with the default parameters, "
        "then the extended-vs-faithful comparison, and write DIR/REPRODUCTION.md (claim, the "
        "paper's statement, measured numbers, verdict), claims.json and the Fig. 9-12 figures.",
    )
    p.add_argument("--out", required=True, type=Path, help="output folder (created if needed)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="fewer seeds, N = 5 and short budgets: a pipeline check, labelled as quick",
    )
    p.add_argument("--workers", type=int, default=1, help="processes for the extended table's runs")
    p.add_argument(
        "--beyond",
        type=Path,
        default=None,
        help="JSON-lines outcomes (benchmarks/beyond_the_paper.py) for the 'beyond the paper' "
        "table instead of running its cells",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="run each claim and each extended-table run as a Ray task: auto or HOST:PORT joins "
        "a cluster, local starts Ray here (needs the ray extra; the numbers are the same; "
        "--workers is then unused)",
    )
    p.set_defaults(func=reproduce_command)
