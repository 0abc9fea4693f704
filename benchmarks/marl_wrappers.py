"""TorchRL wrapper throughput: env steps/s through TorchRL's ``PettingZooWrapper`` against the bare
ParallelEnv, for each ``EnvConfig.infos`` mode.

Usage::

    python benchmarks/marl_wrappers.py              # ~1 minute on 2 cores; writes results/
    python benchmarks/marl_wrappers.py --quick      # a smoke run (fewer steps)
    python benchmarks/marl_wrappers.py --out DIR

Needs TorchRL (the ``marl`` extra: ``pip install "torch==2.13.0" -e ".[marl]"``). Measured at
N = 7 with the ``local`` observation on ``random_cluster``, random actions in [-1, 1]^2 (drawn
before the timer starts for the bare env, by the wrapper's ``rand_step`` for TorchRL), episodes
of ``MAX_STEPS`` steps, resets inside the timed loop; the median over ``REPEATS`` timed runs
after a warm-up one (numba's compilation, TorchRL's spec building).

* ``bare``: ``env.step`` in a Python loop, ``reset`` when ``env.agents`` empties;
* ``torchrl``: :func:`training.marl.make_torchrl_env` (``return_state=True``, one ``"robot"``
  group), ``env.rollout(steps, break_when_any_done=False)``, which resets itself; every info
  value becomes a tensor of the step's TensorDict, so the ``infos`` mode sets its cost.

A mode the installed ``swarm_env`` does not know (before ``EnvConfig.infos`` existed: only
``"full"``) is reported as missing, not measured. ``results/marl_wrappers.md`` gives the table
with the load average before and after the run (the machine may be shared: compare rows of one
run only); ``results/marl_wrappers.json`` every number.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

try:
    import swarm_env
except ImportError:  # run from a checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import swarm_env
from swarm_env.config import EnvConfig
from training.marl import make_torchrl_env

RESULTS_DIR = Path(__file__).resolve().parent / "results"
RESULTS_NAME = "marl_wrappers"
N_AGENTS = 7
OBSERVATION = "local"
SCENARIO = "random_cluster"
MAX_STEPS = 200
"""Steps per episode: every run crosses several resets."""
INFOS_MODES: tuple[str, ...] = ("full", "team", "none")
STEPS = 2_000
QUICK_STEPS = 200
REPEATS = 3
SEED = 0
ACTION_DIM = 2


def _config(infos: str) -> dict[str, Any]:
    return {
        "n_agents": N_AGENTS,
        "observation": OBSERVATION,
        "scenario": SCENARIO,
        "max_steps": MAX_STEPS,
        "infos": infos,
    }


def supported_infos_modes() -> tuple[str, ...]:
    """The modes of :data:`INFOS_MODES` the installed swarm_env accepts (``"full"`` before the
    ``infos`` field existed, when every step carries the full infos)."""
    if "infos" not in {f.name for f in dataclasses.fields(EnvConfig)}:
        return ("full",)
    from swarm_env.config import INFOS_MODES as known

    return tuple(mode for mode in INFOS_MODES if mode in known)


def _env_kwargs(infos: str) -> dict[str, Any]:
    """The config, without ``infos`` where the installed swarm_env predates the field."""
    config = _config(infos)
    if supported_infos_modes() == ("full",):
        del config["infos"]
    return config


def time_bare(infos: str, steps: int) -> float:
    """Seconds for ``steps`` steps of the bare ParallelEnv with random actions."""
    env = swarm_env.parallel_env(**_env_kwargs(infos))
    rng = np.random.default_rng(SEED)
    actions = rng.uniform(-1.0, 1.0, (steps, N_AGENTS, ACTION_DIM)).astype(np.float32)
    env.reset(seed=SEED)
    start = time.perf_counter()
    for t in range(steps):
        env.step(dict(zip(env.agents, actions[t], strict=False)))
        if not env.agents:
            env.reset()
    return time.perf_counter() - start


def time_torchrl(infos: str, steps: int) -> float:
    """Seconds for ``steps`` steps through TorchRL's PettingZooWrapper with random actions."""
    env = make_torchrl_env(seed=SEED, **_env_kwargs(infos))
    start = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return time.perf_counter() - start


def measure(timer: Any, infos: str, steps: int) -> dict[str, Any]:
    """Median env steps/s of ``timer`` over :data:`REPEATS` runs after a warm-up."""
    timer(infos, max(steps // 10, 1))
    seconds = [timer(infos, steps) for _ in range(REPEATS)]
    return {"steps": steps, "seconds": seconds, "steps_per_s": steps / statistics.median(seconds)}


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("swarm-env", "torchrl", "tensordict", "torch", "pettingzoo", "numpy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "missing"
    return out


def run(steps: int) -> dict[str, Any]:
    modes = supported_infos_modes()
    data: dict[str, Any] = {
        "n_agents": N_AGENTS,
        "observation": OBSERVATION,
        "scenario": SCENARIO,
        "max_steps": MAX_STEPS,
        "repeats": REPEATS,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "versions": versions(),
        "load_average_at_start": os.getloadavg(),
        "rows": [],
    }
    for infos in INFOS_MODES:
        row: dict[str, Any] = {"infos": infos, "supported": infos in modes}
        if row["supported"]:
            row["bare"] = measure(time_bare, infos, steps)
            row["torchrl"] = measure(time_torchrl, infos, steps)
        data["rows"].append(row)
    data["load_average_at_end"] = os.getloadavg()
    return data


def _load(values: Any) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def report(data: dict[str, Any]) -> str:
    lines = [
        "# TorchRL wrapper throughput",
        "",
        f"`python benchmarks/marl_wrappers.py`: N = {data['n_agents']}, "
        f"`observation=\"{data['observation']}\"`, `{data['scenario']}`, random actions, "
        f"{data['max_steps']}-step episodes with resets in the timed loop; env steps/s, the "
        f"median of {data['repeats']} timed runs after a warm-up. TorchRL is "
        f"`training.marl.make_torchrl_env` (`PettingZooWrapper`, `return_state=True`) stepped "
        "by `env.rollout(steps, break_when_any_done=False)`.",
        "",
        f"Machine: {data['machine']['platform']}, {data['machine']['cpus']} CPUs, shared with "
        f"other jobs during the run: load average (1, 5, 15 min) "
        f"{_load(data['load_average_at_start'])} at the start, "
        f"{_load(data['load_average_at_end'])} at the end. Compare rows of one run only.",
        "",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in data["versions"].items()) + ".",
        "",
        "| infos | bare ParallelEnv (env steps/s) | TorchRL PettingZooWrapper (env steps/s) "
        "| wrapper / bare |",
        "|---|---|---|---|",
    ]
    for row in data["rows"]:
        if not row["supported"]:
            lines.append(f"| `{row['infos']}` | – | – | not in this swarm_env |")
            continue
        bare, wrapped = row["bare"]["steps_per_s"], row["torchrl"]["steps_per_s"]
        lines.append(f"| `{row['infos']}` | {bare:,.0f} | {wrapped:,.0f} | {wrapped / bare:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run: fewer steps")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="output folder")
    args = parser.parse_args(argv)
    data = run(QUICK_STEPS if args.quick else STEPS)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{RESULTS_NAME}.json").write_text(json.dumps(data, indent=2) + "\n")
    text = report(data)
    (args.out / f"{RESULTS_NAME}.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
