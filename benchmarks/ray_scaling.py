"""Ray scaling of this project: RLlib sampling with 1 and 2 env runners, the driver's serial share,
and the sweep's per-task overhead, on this machine.

Usage::

    python benchmarks/ray_scaling.py                 # ~3 minutes on 2 cores; writes results/
    python benchmarks/ray_scaling.py --quick         # a smoke run (fewer iterations)
    python benchmarks/ray_scaling.py --out DIR

Needs the ray extra (``pip install "torch==2.13.0" -e ".[train,ray]"``). Starts a local Ray of
``--num-cpus`` logical CPUs (default 2, this machine's cores).

Measured, for PPO on the default training env (``random_cluster``, N = 4, two-hop observations,
500-step episodes, ``n_steps`` = 128 env steps per env per iteration):

* ``env_steps_per_s``: env steps sampled per second of sampling (RLlib's
  ``env_runner_sampling_timer``), with 1 and 2 env runners of ``envs_per_env_runner`` envs each;
  the median over the timed iterations after a warm-up one;
* the iteration: its wall time, the learner update, and the driver's overhead (the iteration's
  wall time minus its sampling: the update, the weight broadcast and the bookkeeping, all in the
  driver and serial whatever the number of runners);
* the bare ParallelEnv in one process (the same env, random actions, no RLlib), the ceiling of
  one env runner;
* the sweep: ``evaluate`` of scripted controllers here and as one Ray task per episode.

``results/ray_scaling.md`` gives the tables and the K-node estimate computed from them;
``results/ray_scaling.json`` every number.
"""

from __future__ import annotations

import argparse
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

RESULTS_DIR = Path(__file__).resolve().parent / "results"
N_AGENTS = 4
MAX_STEPS = 500
N_STEPS = 128
ENVS_PER_RUNNER = 2
RUNNERS = (1, 2)
ITERATIONS = 6
QUICK_ITERATIONS = 2
BARE_STEPS = 2_000
SWEEP_CONTROLLERS = ("sequential", "zero")
SWEEP_SEEDS = 8
SWEEP_MAX_STEPS = 300
NODE_CORES = (2, 16)
"""Cores per node of the worked estimate: this machine's, and a common cluster node."""
NODES = (1, 2, 4, 8, 16, 64)


def bare_env_steps_per_s(steps: int) -> float:
    """Env steps/s of the ParallelEnv alone, random actions drawn before the timer."""
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=N_AGENTS, max_steps=MAX_STEPS)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, N_AGENTS, 2)).astype(np.float32)
    env.reset(seed=0)
    start = time.perf_counter()
    for t in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: actions[t, i] for i, a in enumerate(env.agents)})
    return steps / (time.perf_counter() - start)


def rllib_run(runners: int, iterations: int) -> dict[str, Any]:
    """Timings of ``iterations`` PPO iterations (the first is a warm-up, left out)."""
    import torch

    from training.args import TrainArgs
    from training.rllib import ppo_config

    torch.set_num_threads(1)  # as train_rllib does (TrainArgs.torch_threads)
    args = TrainArgs(
        backend="rllib", n_agents=(N_AGENTS,), max_steps=MAX_STEPS, n_steps=N_STEPS,
        num_env_runners=runners, envs_per_env_runner=ENVS_PER_RUNNER, total_timesteps=1,
        progress_bar=False,
    )
    algo = ppo_config(args).build_algo()
    rows = []
    try:
        for _ in range(iterations + 1):
            result = algo.train()
            timers = result["timers"]
            env_steps = int(result["env_runners"]["num_env_steps_sampled"])
            rows.append({
                "env_steps": env_steps,
                "iteration_s": float(timers["training_iteration"]),
                "sample_s": float(timers["env_runner_sampling_timer"]),
                "learn_s": float(timers["learner_update_timer"]),
            })
    finally:
        algo.stop()
    timed = rows[1:]

    def med(key: str) -> float:
        return statistics.median(r[key] for r in timed)

    sample_s, iteration_s = med("sample_s"), med("iteration_s")
    env_steps = statistics.median(r["env_steps"] for r in timed)
    return {
        "runners": runners,
        "envs_per_env_runner": ENVS_PER_RUNNER,
        "env_steps_per_iteration": env_steps,
        "env_steps_per_s": env_steps / sample_s,
        "iteration_s": iteration_s,
        "sample_s": sample_s,
        "learn_s": med("learn_s"),
        "driver_overhead_s": iteration_s - sample_s,
        "overall_env_steps_per_s": env_steps / iteration_s,
        "iterations": timed,
    }


def sweep(ray_address: str) -> dict[str, Any]:
    """Wall time of one evaluate sweep here and as Ray tasks (the reports are asserted equal)."""
    from training.evaluate import evaluate

    options = {"n_agents": [N_AGENTS], "seeds": list(range(SWEEP_SEEDS)),
               "max_steps": SWEEP_MAX_STEPS, "plot": False}
    start = time.perf_counter()
    local = evaluate(list(SWEEP_CONTROLLERS), **options)
    local_s = time.perf_counter() - start
    start = time.perf_counter()
    on_ray = evaluate(list(SWEEP_CONTROLLERS), ray_address=ray_address, **options)
    ray_s = time.perf_counter() - start
    if on_ray.to_json() != local.to_json():
        raise AssertionError("the Ray sweep differs from the local one")
    tasks = len(SWEEP_CONTROLLERS) * SWEEP_SEEDS
    return {"tasks": tasks, "local_s": local_s, "ray_s": ray_s, "equal": True}


def estimate(runs: list[dict[str, Any]], cores: int) -> list[dict[str, Any]]:
    """Env steps/s of K nodes of ``cores`` cores, from the measured per-runner rate and the serial
    driver time (Amdahl: every runner samples its share in parallel, the driver updates alone).

    Per iteration each of the R = K * cores - 1 runners samples ``n_steps`` from each of its envs;
    sampling takes what one runner takes (they run side by side), the driver then spends its
    overhead, which grows with the batch it learns from (measured per env step of the batch).
    """
    one = next(r for r in runs if r["runners"] == 1)
    per_runner = one["env_steps_per_s"]
    serial_per_step = one["driver_overhead_s"] / one["env_steps_per_iteration"]
    batch_per_runner = one["env_steps_per_iteration"]
    out = []
    for nodes in NODES:
        runners = nodes * cores - 1
        batch = batch_per_runner * runners
        sample_s = batch_per_runner / per_runner
        driver_s = serial_per_step * batch
        out.append({
            "nodes": nodes,
            "cores_per_node": cores,
            "runners": runners,
            "batch_env_steps": batch,
            "sample_s": sample_s,
            "driver_s": driver_s,
            "env_steps_per_s": batch / (sample_s + driver_s),
            "sampling_only_env_steps_per_s": per_runner * runners,
        })
    return out


def markdown(data: dict[str, Any]) -> str:
    lines = [
        "# Ray scaling (benchmarks/ray_scaling.py)",
        "",
        f"Machine: {data['machine']['cpus']} CPUs, Python {data['machine']['python']}, "
        f"ray {data['versions']['ray']}, gymnasium {data['versions']['gymnasium']}; local Ray of "
        f"{data['num_cpus']} logical CPUs. PPO on random_cluster, N = {N_AGENTS}, two-hop "
        f"observations, {MAX_STEPS}-step episodes, {N_STEPS} env steps per env per iteration, "
        f"{ENVS_PER_RUNNER} envs per env runner; medians over {data['iterations']} iterations "
        "after a warm-up one. Load average (1 min) at the start and the end: "
        f"{data['load_average_at_start'][0]:.1f}, {data['load_average_at_end'][0]:.1f} (the "
        "cores are shared with other jobs: compare rows of one run only).",
        "",
        f"Bare ParallelEnv in one process: **{data['bare_env_steps_per_s']:,.0f} env steps/s**.",
        "",
        "| env runners | env steps / iteration | sampling (env steps/s) | iteration (s) | "
        "sampling (s) | learner update (s) | driver overhead (s) | overall (env steps/s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in data["rllib"]:
        lines.append(
            f"| {r['runners']} | {r['env_steps_per_iteration']:.0f} | "
            f"{r['env_steps_per_s']:,.0f} | {r['iteration_s']:.2f} | {r['sample_s']:.2f} | "
            f"{r['learn_s']:.2f} | {r['driver_overhead_s']:.2f} | "
            f"{r['overall_env_steps_per_s']:,.0f} |"
        )
    s = data["sweep"]
    lines += [
        "",
        f"Sweep: `evaluate` of {', '.join(SWEEP_CONTROLLERS)} at N = {N_AGENTS}, {SWEEP_SEEDS} "
        f"seeds, {SWEEP_MAX_STEPS} steps: {s['tasks']} episodes in {s['local_s']:.1f} s here, "
        f"{s['ray_s']:.1f} s as {s['tasks']} Ray tasks (same report).",
        "",
        "Estimate for K nodes (from the 1-runner row: its sampling rate per runner and its driver "
        "overhead per env step of the batch; one core per node left to the driver's share):",
        "",
        "| nodes | cores/node | env runners | batch (env steps) | sampling (s) | driver (s) | "
        "env steps/s | sampling alone (env steps/s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for cores in NODE_CORES:
        for e in data["estimate"][str(cores)]:
            lines.append(
                f"| {e['nodes']} | {e['cores_per_node']} | {e['runners']} | "
                f"{e['batch_env_steps']:,.0f} | {e['sample_s']:.2f} | {e['driver_s']:.2f} | "
                f"{e['env_steps_per_s']:,.0f} | {e['sampling_only_env_steps_per_s']:,.0f} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer iterations (a smoke run)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="output folder")
    parser.add_argument("--num-cpus", type=int, default=2, help="logical CPUs of the local Ray")
    ns = parser.parse_args(argv)
    import importlib.metadata as md

    import ray

    iterations = QUICK_ITERATIONS if ns.quick else ITERATIONS
    ray.init(address="local", num_cpus=ns.num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        data: dict[str, Any] = {
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                        "platform": platform.platform()},
            "versions": {d: md.version(d) for d in ("ray", "gymnasium", "torch", "numpy")},
            "num_cpus": ns.num_cpus,
            "load_average_at_start": os.getloadavg(),
            "iterations": iterations,
            "bare_env_steps_per_s": bare_env_steps_per_s(BARE_STEPS),
            "rllib": [rllib_run(k, iterations) for k in RUNNERS],
            "sweep": sweep("local"),
        }
    finally:
        ray.shutdown()
    data["load_average_at_end"] = os.getloadavg()
    data["estimate"] = {str(c): estimate(data["rllib"], c) for c in NODE_CORES}
    ns.out.mkdir(parents=True, exist_ok=True)
    (ns.out / "ray_scaling.json").write_text(json.dumps(data, indent=1) + "\n")
    (ns.out / "ray_scaling.md").write_text(markdown(data))
    print(markdown(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
