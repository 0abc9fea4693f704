"""Robustness table: controllers under each fault at three levels, on held-out seeds.

For each controller, fault and level (plus the fault-free row), every episode is scored by
:func:`baselines.scoring.score` (the one rollout loop) with that fault as an env override; only a
checkpoint row (``ppo:PATH``, the default's last three; ``+guard`` acts through
:class:`baselines.protocol.ReachGuarded`) imports ``training`` (and torch) to load it, so a table
of scripted controllers never does. The table gives the mean ± 95 % CI of the final
compactness, the in_G rate, the protected links lost and whether the working robots' graph is
connected at the end, plus the first level at which each controller loses a protected link.

    python benchmarks/robustness.py                      # the README's table (~55 min, 2 cores)
    python benchmarks/robustness.py --seeds 2 --levels 1 --max-steps 200 --out /tmp/r  # smoke
    python benchmarks/robustness.py --controller lattice --merge     # add one controller's rows
    python benchmarks/robustness.py --controller lattice --fault d2_spread --merge  # one fault

Writes ``robustness.json`` (every episode) and ``robustness.md`` into ``--out``
(default ``benchmarks/results/``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from baselines import controller_names, make_controller
from baselines.scoring import ControllerFactory, score, summarise
from baselines.seeds import report_seeds
from baselines.tasks import run_tasks

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DEFAULT_CONTROLLERS = (
    "sequential",
    "extended",
    f"ppo:{ROOT / 'training' / 'checkpoints' / 'ppo_scratch.zip'}",
    f"ppo:{ROOT / 'training' / 'checkpoints' / 'ppo_scratch_equivariant.zip'}",
    f"ppo:{ROOT / 'training' / 'checkpoints' / 'ppo_scratch_equivariant.zip'}+guard",
)
FAULT_LEVELS: dict[str, tuple[float, ...]] = {
    "position_noise_std": (0.005, 0.02, 0.05),  # m: 0.5, 2 and 5 % of d1
    "d2_spread": (0.02, 0.05, 0.1),  # fraction of d2: 0.1 m = the whole d2 - d1 margin
    "failure_rate": (0.0005, 0.002, 0.01),  # 1/s: over 150 s, 0.075 .. 1.5 failures per robot
    "message_loss": (0.1, 0.3, 0.6),  # probability per report and step
}
"""Three levels per fault, mild to severe."""
COLUMNS = ("compactness", "in_G", "links_lost", "connected", "failed_agents")
N_AGENTS = 7
SEED_COUNT = 10
"""Episodes per row: the first SEED_COUNT held-out report seeds
(:func:`baselines.seeds.report_seeds`, which ``swarm-env evaluate`` reports)."""
CHECKPOINT_SEPARATOR = ":"
"""A controller spec with it is a checkpoint, ``ALGO:PATH``; without, a scripted controller."""


def _label(spec: str) -> str:
    return spec.split(":", 1)[0] + (f":{Path(spec.split(':', 1)[1]).name}" if ":" in spec else "")


def _cell(summary: dict[str, Any]) -> str:
    mean, ci = summary["mean"], summary["ci"]
    if not math.isfinite(mean):
        return "–"
    return f"{mean:.2f}" if not math.isfinite(ci) else f"{mean:.2f} ± {ci:.2f}"


def _factory(spec: str) -> ControllerFactory:
    """``env -> controller``: a scripted controller by name, or a checkpoint through
    ``training.evaluate``, imported here and only for one (it loads torch)."""
    if CHECKPOINT_SEPARATOR in spec:
        from training.evaluate import controller_factory

        return controller_factory(spec)
    if spec not in controller_names():
        raise ValueError(
            f"unknown controller {spec!r}; use one of {', '.join(controller_names())} or "
            "ALGO:PATH for a checkpoint"
        )
    return lambda env: make_controller(spec, env)


def _score_row(
    spec: str, seeds: list[int], max_steps: int, overrides: dict[str, float]
) -> list[dict[str, float]]:
    """Per-episode metrics of one controller under one fault setting (a checkpoint acts with one
    torch thread, ``controller_factory``'s default, in a worker as here)."""
    return score(_factory(spec), N_AGENTS, seeds, max_steps=max_steps, env_overrides=overrides)


def run(
    controllers: list[str],
    seeds: list[int],
    levels: int,
    max_steps: int,
    workers: int,
    faults: list[str] | None = None,
) -> dict[str, Any]:
    """Every controller under every setting: the fault-free row and each fault of ``faults``
    (default: all of :data:`FAULT_LEVELS`) at its first ``levels`` levels."""
    unknown = sorted(set(faults or ()) - {"none", *FAULT_LEVELS})
    if unknown:
        raise ValueError(f"unknown fault(s) {unknown}; use none or {', '.join(FAULT_LEVELS)}")
    rows = []
    specs = list(dict.fromkeys(controllers))
    for spec in specs:  # named errors (an unknown name, a missing checkpoint) before any episode
        _factory(spec)
    settings: list[tuple[str, float]] = [("none", 0.0)] if not faults or "none" in faults else []
    for fault, values in FAULT_LEVELS.items():
        if not faults or fault in faults:
            settings += [(fault, v) for v in values[:levels]]
    for fault, level in settings:
        start = time.perf_counter()
        overrides = {} if fault == "none" else {fault: level}
        jobs = [(spec, seeds, max_steps, overrides) for spec in specs]
        episodes = dict(zip(specs, run_tasks(_score_row, jobs, workers=workers), strict=True))
        for spec in controllers:
            summary = summarise(episodes[spec])
            rows.append({
                "controller": _label(spec),
                "fault": fault,
                "level": level,
                "summary": {m: summary[m] for m in COLUMNS},
                "episodes": episodes[spec],
            })
        print(f"{fault}={level}: {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return {"n_agents": N_AGENTS, "seeds": seeds, "max_steps": max_steps, "rows": rows}


def first_loss(rows: list[dict[str, Any]], controller: str, fault: str) -> str:
    """The smallest level at which the controller loses a protected link in some episode."""
    for row in rows:
        mine = row["controller"] == controller and row["fault"] == fault
        if mine and any(e["links_lost"] > 0 for e in row["episodes"]):
            return f"{row['level']:g}"
    tried = [r["level"] for r in rows if r["controller"] == controller and r["fault"] == fault]
    return f"none up to {max(tried):g}" if tried else "–"


def to_markdown(result: dict[str, Any]) -> str:
    controllers = list(dict.fromkeys(r["controller"] for r in result["rows"]))
    order = ["none", *FAULT_LEVELS]
    rows = sorted(result["rows"], key=lambda r: (
        order.index(r["fault"]), r["level"], controllers.index(r["controller"])
    ))
    seeds = result["seeds"]
    lines = [
        f"N = {result['n_agents']}, random_cluster starts, {result['max_steps']}-step budget, "
        f"{len(seeds)} held-out seeds {seeds[0]}–{seeds[-1]}; mean ± 95 % CI over episodes. "
        "links_lost counts protected links; connected: the working robots form one d2-graph "
        "at the end.",
        "",
        "| controller | fault | level | " + " | ".join(COLUMNS) + " |",
        "|---|---|---|" + "---|" * len(COLUMNS),
    ]
    for row in rows:
        cells = [_cell(row["summary"][m]) for m in COLUMNS]
        level = "–" if row["fault"] == "none" else f"{row['level']:g}"
        lines.append(f"| `{row['controller']}` | {row['fault']} | {level} | " + " | ".join(cells)
                     + " |")
    faults = [f for f in FAULT_LEVELS if any(r["fault"] == f for r in rows)]
    lines += ["", "First level at which a protected link is lost (in any episode):", "",
              "| controller | fault-free | " + " | ".join(faults) + " |",
              "|---|---|" + "---|" * len(faults)]
    for c in controllers:
        base = first_loss(rows, c, "none")
        free = "loses one" if base == "0" else "none"
        lines.append(f"| `{c}` | {free} | " + " | ".join(first_loss(rows, c, f) for f in faults)
                     + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", action="append", default=None)
    parser.add_argument("--seeds", type=int, default=SEED_COUNT,
                        help="the first SEEDS held-out report seeds (default: %(default)s)")
    parser.add_argument("--levels", type=int, default=3, choices=(1, 2, 3))
    parser.add_argument("--max-steps", type=int, default=3000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=HERE / "results")
    parser.add_argument("--fault", action="append", default=None,
                        choices=("none", *FAULT_LEVELS),
                        help="run only these faults (repeatable; default: the fault-free row "
                        "and every fault)")
    parser.add_argument("--merge", action="store_true",
                        help="keep the other rows of an existing robustness.json (same seeds "
                        "and budget) and replace or add these controllers' rows of the faults "
                        "run")
    ns = parser.parse_args(argv)
    seeds = report_seeds()[: ns.seeds]
    result = run(ns.controller or list(DEFAULT_CONTROLLERS), seeds, ns.levels, ns.max_steps,
                 ns.workers, ns.fault)
    ns.out.mkdir(parents=True, exist_ok=True)
    if ns.merge and (ns.out / "robustness.json").exists():
        old = json.loads((ns.out / "robustness.json").read_text())
        if (old["seeds"], old["max_steps"]) != (result["seeds"], result["max_steps"]):
            parser.error("--merge: the existing robustness.json has other seeds or budget")
        mine = {(row["controller"], row["fault"]) for row in result["rows"]}
        kept = [r for r in old["rows"] if (r["controller"], r["fault"]) not in mine]
        result["rows"] = kept + result["rows"]
    (ns.out / "robustness.json").write_text(json.dumps(result, indent=1, allow_nan=True) + "\n")
    text = to_markdown(result)
    (ns.out / "robustness.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
