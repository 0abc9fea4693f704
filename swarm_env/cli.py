"""The ``swarm-env`` command line.

``swarm-env info`` lives here. The other subcommands (``run``, ``reproduce``, ``train``,
``evaluate``, ...) are contributed by the ``baselines`` and ``training`` packages through the
``swarm_env.commands`` entry-point group, so ``swarm_env`` never imports them: each entry point is a
function ``add(subparsers)`` that registers its subparser with ``set_defaults(func=handler)``.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import json
import os
import sys
from collections.abc import Iterator, Sequence
from importlib.metadata import entry_points
from typing import Any

import numpy as np

COMMAND_GROUP = "swarm_env.commands"
USAGE_EXIT_CODE: int = 2
"""Exit status of a command refused for a bad argument (argparse's own)."""
KEY_VALUE_SEPARATOR = "="
"""Between the key and the value of a ``KEY=VALUE`` option item (``--env``, ``--fault``)."""
TRACEBACK_ENV = "SWARM_ENV_TRACEBACK"
"""Set this environment variable to 1 to see the traceback behind a refused argument."""


class CommandLineError(Exception):
    """A value given on the command line that the command cannot use; ``main`` prints it as
    ``swarm-env <command>: error: <message>`` and exits with :data:`USAGE_EXIT_CODE`."""


@contextlib.contextmanager
def user_input() -> Iterator[None]:
    """Turn the named errors that validating a user's values raises into a
    :class:`CommandLineError`. Commands resolve their arguments (config, checkpoints, output
    paths) inside it, before any long run, so a bad value costs one line, not a traceback."""
    try:
        yield
    except (
        ValueError, TypeError, FileNotFoundError, KeyError, argparse.ArgumentTypeError
    ) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        raise CommandLineError(str(message)) from exc


def check_output_path(name: str, path: str | os.PathLike[str]) -> None:
    """Create the folder of an output file now (before the run), or refuse it by name."""
    folder = os.path.dirname(os.fspath(path)) or "."
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise CommandLineError(f"{name}: cannot create the folder {folder!r} ({exc})") from exc
    if not os.access(folder, os.W_OK):
        raise CommandLineError(f"{name}: the folder {folder!r} is not writable")


def _info(args: argparse.Namespace) -> int:
    from swarm_env.config import config_defaults
    from swarm_env.scenarios import SCENARIO_NAMES, make_scenario

    defaults = config_defaults()
    if args.json:
        print(json.dumps({"scenarios": list(SCENARIO_NAMES), "defaults": defaults}, default=str))
        return 0
    print("Scenarios:")
    for name in SCENARIO_NAMES:
        sc = make_scenario(
            name,
            n_agents=None,
            rng=np.random.default_rng(0),
            d1=defaults["d1"],
            d2=defaults["d2"],
        )
        relays = ", ".join(f"{r.name} (range {r.range:g} m)" for r in sc.relays) or "no relays"
        print(f"  {name:<16} N = {sc.n_agents:<3} {relays}")
    print("\nConfig defaults (swarm_env.EnvConfig):")
    for key, value in defaults.items():
        if key == "reward":
            continue
        print(f"  {key:<26} {value!r}")
    print("\nReward weights (swarm_env.RewardConfig):")
    for key, value in defaults["reward"].items():
        print(f"  {key:<26} {value!r}")
    return 0


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Add one ``--<field>`` option per scalar :class:`EnvConfig` field (for subcommands)."""
    from swarm_env.config import EnvConfig

    skip = {"positions", "relays", "reward", "scenario", "n_agents"}
    group = parser.add_argument_group("environment config (swarm_env.EnvConfig)")
    for f in dataclasses.fields(EnvConfig):
        if f.name in skip:
            continue
        default = getattr(EnvConfig(), f.name)
        if isinstance(default, bool):
            group.add_argument(
                f"--{f.name.replace('_', '-')}",
                dest=f.name,
                action=argparse.BooleanOptionalAction,
                default=None,
            )
        else:
            group.add_argument(
                f"--{f.name.replace('_', '-')}",
                dest=f.name,
                type=type(default),
                default=None,
                help=f"default {default!r}",
            )


def config_overrides(args: argparse.Namespace) -> dict[str, object]:
    """The config fields set on the command line by :func:`add_config_arguments`."""
    from swarm_env.config import EnvConfig

    names = {f.name for f in dataclasses.fields(EnvConfig)} - {"positions", "relays", "reward"}
    return {k: v for k, v in vars(args).items() if k in names and v is not None}


def parse_key_values(items: list[str], arg: str) -> dict[str, Any]:
    """``["a=1", "b=x"]`` -> ``{"a": 1, "b": "x"}`` (values read as Python literals if they can).

    Raises:
        argparse.ArgumentTypeError: naming ``arg`` and the item, for an item without ``=`` or
            without a key.
    """
    out = {}
    for item in items:
        key, sep, raw = item.partition(KEY_VALUE_SEPARATOR)
        if not sep or not key:
            raise argparse.ArgumentTypeError(f"{arg} expects KEY=VALUE items, got {item!r}")
        try:
            out[key.replace("-", "_")] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key.replace("-", "_")] = raw
    return out


def build_parser() -> argparse.ArgumentParser:
    """The parser with every installed subcommand."""
    parser = argparse.ArgumentParser(
        prog="swarm-env", description="Compact deployment of robot swarms (swarm_env)."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="list the scenarios and the config defaults")
    info.add_argument("--json", action="store_true", help="print as JSON")
    info.set_defaults(func=_info)
    for ep in sorted(entry_points(group=COMMAND_GROUP), key=lambda e: e.name):
        ep.load()(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``swarm-env`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CommandLineError as exc:
        if os.environ.get(TRACEBACK_ENV) == "1":
            raise
        print(f"{parser.prog} {args.command}: error: {exc}", file=sys.stderr)
        return USAGE_EXIT_CODE


if __name__ == "__main__":
    sys.exit(main())
