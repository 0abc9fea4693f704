"""Speed and scale of swarm_env, side by side with MPE2 and VMAS, in one run.

Usage::

    python benchmarks/run.py                 # the full run (about 20 minutes on 2 cores)
    python benchmarks/run.py --quick         # the CI smoke version (< 30 s)
    python benchmarks/run.py --out DIR       # write results.{md,json} and scaling.png to DIR

Measures, each with warm-up calls and the median of timed calls (actions are generated before the
timer starts): the ParallelEnv ``step`` (full observations, rewards and per-step metrics in infos),
the batch engine's env-steps/s, one env's step time as N grows with the fitted growth exponent,
peak memory of the largest runs, the dense / k-d tree cross-over of the neighbour tables, and the
peers (MPE2 ``simple_spread_v4``, VMAS ``dispersion`` on CPU, random actions) when importable
(``pip install -e ".[bench]"``).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import importlib.metadata
import importlib.util
import json
import os
import platform
import resource
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

try:
    import swarm_env
except ImportError:  # run from a checkout without an install
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import swarm_env

from swarm_env import core, geometry, spatial
from swarm_env.scenarios import make_scenario
from swarm_env.vector import BatchEnv

RESULTS_DIR = Path(__file__).resolve().parent / "results"
SCENARIO = "random_cluster"
"""Starts of every swarm_env run: a connected random cluster (lattice fast path above N = 1000)."""
SEED = 0

PARALLEL_NS = (4, 20, 100)
BATCH_NS = (4, 20)
BATCH_SIZES = (1, 32, 1024, 8192)
SCALING_NS = (100, 1_000, 10_000, 100_000)
CROSSOVER_NS = (16, 32, 48, 64, 80, 96, 128, 192, 256)
MPE2_NS = (3, 20)
VMAS_NS = (4, 20)

MEMORY_LIMIT_BYTES = 8 * 2**30
"""Batch sizes whose estimated peak memory exceeds this (8 GiB) are skipped."""
MEMORY_PROBE_BATCH = 32
"""Batch size at which the per-robot memory of a step is measured for that estimate."""
MEMORY_SAFETY = 1.5
"""Margin on the linear memory estimate (allocator slack, the live state and outputs)."""
BYTES_PER_MIB = 2**20
MS_PER_S = 1e3
US_PER_S = 1e6

# The issue's targets: ratios of peer time (or our throughput) to ours, and absolute bounds.
TARGET_PARALLEL_VS_MPE2 = {4: (3, 5.0), 20: (20, 20.0)}
"""Our N -> (MPE2's N, minimum speed-up of our ParallelEnv step)."""
TARGET_BATCH_VS_VMAS = {(4, 8192): 2.0, (20, 8192): 10.0}
"""(N, B) -> minimum ratio of our env-steps/s to VMAS dispersion's."""
TARGET_LARGE_N = 10_000
TARGET_LARGE_STEP_S = 0.050
"""One env of 10 000 robots steps in under 50 ms."""
TARGET_GROWTH_EXPONENT = 1.1
"""Growth exponent of the step time between N = 1 000 and 100 000 (N log N is about 1.1)."""
GROWTH_FROM_N = 1_000
"""Smallest N of the growth-exponent fit (the fit runs to the largest N measured)."""
TARGET_BANDWIDTH_MULTIPLE = 2.0
"""The two-hop batch step at B = 8192 within this multiple of its memory-bandwidth floor."""
TARGET_ADAPTER_OVERHEAD = 0.20
"""The SB3 adapter's step at most this fraction slower than the raw batch engine's."""
FLOOR_BATCH = 8192
"""B of the floors and of the bandwidth comparison."""
BANDWIDTH_BYTES = 512 * 2**20
"""Buffer written to measure the write bandwidth (larger than any cache)."""
SB3_COPIES = 64
"""Copies (of N = 4 robots: 256 SB3 sub-envs) of the SB3 collection measurement."""
SB3_ROLLOUT_STEPS = 32
"""PPO n_steps of the collection measurement."""
NUMPY_PATH_ROWS = ((4, 1), (20, 1), (4, 1024))
"""(N, B) at which the numpy stages (the kernel's oracle, SWARM_ENV_KERNELS=0) are also timed."""
ISSUE_PEER_REFERENCE = {
    "mpe2 N=3 ms/step": 0.27,
    "mpe2 N=20 ms/step": 6.0,
    "vmas N=4 B=1 ms/step": 1.5,
    "vmas N=4 B=8192 env-steps/s": 1.3e6,
    "vmas N=20 B=8192 env-steps/s": 5.0e4,
    "vmas N=20 B=1 ms/step": 22.0,
}
"""The peers' numbers quoted in the issue (its machine, 2 cores), shown next to ours."""


@dataclass(frozen=True)
class Budget:
    """How long each measurement may take."""

    warmup: int
    min_repeats: int
    max_repeats: int
    seconds: float
    """Timed calls stop after this long, once ``min_repeats`` are done."""


FULL = Budget(warmup=3, min_repeats=5, max_repeats=200, seconds=3.0)
QUICK = Budget(warmup=1, min_repeats=3, max_repeats=20, seconds=0.2)


@dataclass
class Plan:
    """Which sizes a run measures."""

    parallel_ns: tuple[int, ...]
    batch_ns: tuple[int, ...]
    batch_sizes: tuple[int, ...]
    scaling_ns: tuple[int, ...]
    crossover_ns: tuple[int, ...]
    mpe2_ns: tuple[int, ...]
    vmas_ns: tuple[int, ...]
    budget: Budget
    notes: list[str] = field(default_factory=list)
    floor_batch: int = FLOOR_BATCH
    sb3_copies: int = SB3_COPIES
    cold_start: bool = True
    numpy_rows: tuple[tuple[int, int], ...] = NUMPY_PATH_ROWS


def full_plan() -> Plan:
    return Plan(PARALLEL_NS, BATCH_NS, BATCH_SIZES, SCALING_NS, CROSSOVER_NS, MPE2_NS, VMAS_NS,
                FULL)


def quick_plan() -> Plan:
    plan = Plan((4, 20), BATCH_NS, (1, 32), (100, 1_000), (16, 128), MPE2_NS, VMAS_NS, QUICK)
    plan.floor_batch, plan.sb3_copies, plan.cold_start = 32, 4, False
    plan.numpy_rows = ((4, 1),)
    return plan


# -- timing -------------------------------------------------------------------------------------


def median_seconds(call: Callable[[int], Any], budget: Budget) -> tuple[float, int]:
    """Median wall time of ``call(t)`` over timed calls after ``budget.warmup`` untimed ones."""
    for t in range(budget.warmup):
        call(t)
    times: list[float] = []
    start = time.perf_counter()
    t = budget.warmup
    while len(times) < budget.max_repeats and (
        len(times) < budget.min_repeats or time.perf_counter() - start < budget.seconds
    ):
        begin = time.perf_counter()
        call(t)
        times.append(time.perf_counter() - begin)
        t += 1
    return float(np.median(times)), len(times)


def calls_needed(budget: Budget) -> int:
    return budget.warmup + budget.max_repeats


def peak_traced_bytes(call: Callable[[], Any]) -> int:
    """Peak bytes allocated (numpy included) while ``call`` runs, above what was live before."""
    gc.collect()
    tracemalloc.start()
    try:
        call()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def maxrss_bytes() -> int:
    """Peak resident set size of this process so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


# -- swarm_env ----------------------------------------------------------------------------------


def bench_parallel(n: int, budget: Budget) -> dict[str, Any]:
    """ParallelEnv step at N robots (max_steps past the run, so no episode ends while timed)."""
    steps = calls_needed(budget)
    env = swarm_env.parallel_env(scenario=SCENARIO, n_agents=n, max_steps=steps + 1)
    env.reset(seed=SEED)
    rng = np.random.default_rng(SEED)
    actions = rng.uniform(-1.0, 1.0, (steps, n, 2)).astype(np.float32)
    action_dicts = [dict(zip(env.possible_agents, a, strict=True)) for a in actions]
    seconds, repeats = median_seconds(lambda t: env.step(action_dicts[t]), budget)
    return {"n": n, "seconds": seconds, "repeats": repeats}


def bench_batch(n: int, batch: int, budget: Budget) -> dict[str, Any]:
    """Batch engine env-steps/s for B copies of N robots."""
    steps = calls_needed(budget)
    engine = BatchEnv(batch, scenario=SCENARIO, n_agents=n, max_steps=steps + 1)
    begin = time.perf_counter()
    engine.reset(seed=SEED)
    reset_seconds = time.perf_counter() - begin
    rng = np.random.default_rng(SEED)
    action = rng.uniform(-1.0, 1.0, (2, batch, n, 2))
    # Two alternating action arrays: generating (steps, B, N, 2) up front would cost gigabytes at
    # B = 8192, and the engine copies nothing from its input.
    seconds, repeats = median_seconds(lambda t: engine.step(action[t % 2]), budget)
    return {
        "n": n,
        "batch": batch,
        "seconds": seconds,
        "env_steps_per_s": batch / seconds,
        "repeats": repeats,
        "reset_seconds": reset_seconds,
    }


def batch_step_bytes_per_robot(n: int) -> float:
    """Peak traced bytes of one batch step per robot, measured at ``MEMORY_PROBE_BATCH``."""
    engine = BatchEnv(MEMORY_PROBE_BATCH, scenario=SCENARIO, n_agents=n)
    engine.reset(seed=SEED)
    action = np.zeros((MEMORY_PROBE_BATCH, n, 2))
    return peak_traced_bytes(lambda: engine.step(action)) / (MEMORY_PROBE_BATCH * n)


def bench_scaling(n: int, budget: Budget) -> dict[str, Any]:
    """One env at N robots: the ParallelEnv step, the core step alone, construction and memory."""
    steps = calls_needed(budget)
    begin = time.perf_counter()
    env = swarm_env.parallel_env(scenario=SCENARIO, n_agents=n, max_steps=2 * steps + 2)
    env.reset(seed=SEED)
    build_seconds = time.perf_counter() - begin
    rng = np.random.default_rng(SEED)
    actions = rng.uniform(-1.0, 1.0, (2, n, 2)).astype(np.float32)
    action_dicts = [dict(zip(env.possible_agents, a, strict=True)) for a in actions]
    env_seconds, repeats = median_seconds(lambda t: env.step(action_dicts[t % 2]), budget)
    state = env.swarm_state
    batch_actions = actions[:, None].astype(float)
    core_seconds, _ = median_seconds(
        lambda t: core.step(env.spec, state, batch_actions[t % 2]),
        budget,
    )
    peak = peak_traced_bytes(lambda: env.step(action_dicts[0]))
    return {
        "n": n,
        "env_seconds": env_seconds,
        "core_seconds": core_seconds,
        "repeats": repeats,
        "build_reset_seconds": build_seconds,
        "peak_step_bytes": peak,
    }


def bench_crossover(ns: tuple[int, ...], budget: Budget) -> list[dict[str, Any]]:
    """Dense vs k-d tree neighbour tables at B = 1 on random_cluster starts."""
    out = []
    no_relays, no_ranges = np.zeros((1, 0, 2)), np.zeros(0)
    for n in ns:
        config = swarm_env.make_config(scenario=SCENARIO, n_agents=n)
        positions = make_scenario(SCENARIO, n_agents=n, rng=np.random.default_rng(SEED),
                                  d1=config.d1, d2=config.d2).positions[None]
        args = (positions, no_relays, no_ranges, config.d2, config.max_neighbors)
        dense, _ = median_seconds(lambda t, a=args: geometry.neighbor_table(*a), budget)
        tree, _ = median_seconds(lambda t, a=args: spatial.neighbor_table_kdtree(*a), budget)
        out.append({"n": n, "dense_seconds": dense, "kdtree_seconds": tree})
    return out


def bench_batch_into_buffer(n: int, batch: int, budget: Budget) -> dict[str, Any]:
    """The batch step writing into a caller-owned observation buffer (``step(out=...)``, as the
    SB3 adapter does): no fresh (B, N, D) array, hence no first-touch page faults."""
    steps = calls_needed(budget)
    engine = BatchEnv(batch, scenario=SCENARIO, n_agents=n, max_steps=steps + 1)
    engine.reset(seed=SEED)
    action = np.random.default_rng(SEED).uniform(-1.0, 1.0, (2, batch, n, 2))
    out = np.empty((batch, n, engine.layout.size), np.float32)
    seconds, repeats = median_seconds(lambda t: engine.step(action[t % 2], out=out), budget)
    return {"n": n, "batch": batch, "seconds": seconds, "env_steps_per_s": batch / seconds,
            "repeats": repeats}


def bench_floors(n: int, batch: int, budget: Budget) -> dict[str, Any]:
    """What any step of B copies of N robots costs at least, measured the same way.

    ``obs_fresh``: allocating and writing a (B, N, D) float32 array (what a step that returns a
    new observation array must do); ``obs_buffer``: writing the same bytes into an existing one;
    ``bare``: q_dot = u for dt and one k-d tree query of the robot pairs within d2 (all copies in
    one tree, each shifted far from the others), with nothing else.
    """
    from scipy.spatial import cKDTree

    config = swarm_env.make_config(scenario=SCENARIO, n_agents=n)
    size = BatchEnv(1, config).layout.size
    buffer = np.empty((batch, n, size), np.float32)
    fresh, _ = median_seconds(lambda t: np.empty((batch, n, size), np.float32).fill(t), budget)
    into, _ = median_seconds(lambda t: buffer.fill(t), budget)
    rng = np.random.default_rng(SEED)
    starts, _ = core.start_batch(config, [rng] * min(batch, 64))
    positions = np.resize(starts, (batch, n, 2)).copy()
    shift = (np.arange(batch) * (10.0 * config.d2 * n))[:, None, None] * np.array([1.0, 0.0])
    actions = rng.uniform(-1.0, 1.0, (2, batch, n, 2))

    def bare(t: int) -> None:
        moved = positions + config.dt * (config.max_speed * actions[t % 2])
        cKDTree((moved + shift).reshape(-1, 2)).query_pairs(config.d2, output_type="ndarray")

    bare_seconds, _ = median_seconds(bare, budget)
    return {"n": n, "batch": batch, "obs_bytes": buffer.nbytes, "obs_fresh_seconds": fresh,
            "obs_buffer_seconds": into, "bare_seconds": bare_seconds}


def bench_bandwidth(budget: Budget) -> dict[str, Any]:
    """Write bandwidth of this machine: filling a buffer larger than any cache."""
    buffer = np.empty(BANDWIDTH_BYTES // 4, np.float32)
    buffer.fill(0.0)  # first touch outside the timer
    seconds, _ = median_seconds(lambda t: buffer.fill(t), budget)
    return {"bytes": buffer.nbytes, "seconds": seconds, "bytes_per_s": buffer.nbytes / seconds}


def bench_numpy_path(n: int, batch: int, budget: Budget) -> dict[str, Any]:
    """The batch step through the numpy stages (the kernel's test oracle), for the record."""
    from swarm_env import kernels

    kernels.set_enabled(False)
    try:
        if batch == 1:
            return {"n": n, "batch": 1, "seconds": bench_parallel(n, budget)["seconds"],
                    "api": "ParallelEnv"}
        r = bench_batch(n, batch, budget)
        return {"n": n, "batch": batch, "seconds": r["seconds"], "api": "BatchEnv"}
    finally:
        kernels.set_enabled(None)


def bench_sb3(copies: int, budget: Budget) -> dict[str, Any] | None:
    """The SB3 adapter over the batch engine: its step against the raw engine's (the overhead),
    and PPO's rollout collection in env-steps/s (N = 4 robots per copy, one sub-env each)."""
    try:
        from stable_baselines3 import PPO

        from training.vec_env import SwarmVecEnv
    except ImportError:
        return None
    n = 4
    engine = BatchEnv(copies, scenario=SCENARIO, n_agents=n)
    engine.reset(seed=SEED)
    action = np.random.default_rng(SEED).uniform(-1.0, 1.0, (2, copies, n, 2))
    out = np.empty((copies, n, engine.layout.size), np.float32)
    raw, _ = median_seconds(lambda t: engine.step(action[t % 2], out=out), budget)
    venv = SwarmVecEnv(BatchEnv(copies, scenario=SCENARIO, n_agents=n))
    venv.seed(SEED)
    venv.reset()
    flat = action.reshape(2, copies * n, 2).astype(np.float32)

    def adapter(t: int) -> None:
        venv.step_async(flat[t % 2])
        venv.step_wait()

    wrapped, _ = median_seconds(adapter, budget)
    model = PPO("MlpPolicy", venv, n_steps=SB3_ROLLOUT_STEPS, batch_size=copies * n,
                n_epochs=1, device="cpu", seed=SEED, verbose=0)
    model.learn(total_timesteps=1)  # builds the rollout buffer and the logger
    from stable_baselines3.common.callbacks import CallbackList

    callback = CallbackList([])
    callback.init_callback(model)
    begin = time.perf_counter()
    model.collect_rollouts(venv, callback, model.rollout_buffer, SB3_ROLLOUT_STEPS)
    collect = time.perf_counter() - begin
    return {
        "n": n,
        "copies": copies,
        "raw_seconds": raw,
        "adapter_seconds": wrapped,
        "overhead": wrapped / raw - 1.0,
        "ppo_collect_seconds": collect,
        "ppo_env_steps_per_s": SB3_ROLLOUT_STEPS * copies / collect,
        "ppo_robot_steps_per_s": SB3_ROLLOUT_STEPS * copies * n / collect,
    }


FIRST_STEP_CODE = """
import time
begin = time.perf_counter()
import swarm_env
env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
env.reset(seed=0)
env.step({a: [0.0, 0.0] for a in env.agents})
print(time.perf_counter() - begin)
"""


def bench_first_step() -> dict[str, Any]:
    """Seconds from ``import swarm_env`` to the first step done, in a fresh process: with an
    empty numba cache (compilation included) and again with the cache it left."""
    import subprocess
    import tempfile

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold", "cached"):
            done = subprocess.run([sys.executable, "-c", FIRST_STEP_CODE], env=env,
                                  capture_output=True, text=True, check=True)
            out[f"{label}_seconds"] = float(done.stdout.split()[-1])
    return out


# -- peers --------------------------------------------------------------------------------------


def bench_mpe2(n: int, budget: Budget) -> dict[str, Any]:
    """MPE2 simple_spread (v4, else v3), parallel API, random discrete actions drawn before the
    timer."""
    steps = calls_needed(budget)
    env = mpe2_spread().parallel_env(N=n, max_cycles=steps + 1)
    env.reset(seed=SEED)
    for k, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(SEED + k)
    action_dicts = [
        {a: env.action_space(a).sample() for a in env.possible_agents} for _ in range(steps)
    ]
    seconds, repeats = median_seconds(lambda t: env.step(action_dicts[t]), budget)
    return {"n": n, "seconds": seconds, "repeats": repeats}


def mpe2_spread() -> Any:
    """MPE2's simple_spread module: v4 in mpe2 >= 1.2, v3 before."""
    for name in ("simple_spread_v4", "simple_spread_v3"):
        if importlib.util.find_spec(f"mpe2.{name}") is not None:
            return importlib.import_module(f"mpe2.{name}")
    raise ImportError(f"mpe2 {importlib.metadata.version('mpe2')} has no simple_spread module")


def bench_vmas(n: int, batch: int, budget: Budget) -> dict[str, Any]:
    """VMAS dispersion on CPU, B copies, random continuous actions drawn before the timer."""
    import torch
    import vmas

    env = vmas.make_env("dispersion", num_envs=batch, device="cpu", continuous_actions=True,
                        seed=SEED, n_agents=n)
    env.reset()
    generator = torch.Generator().manual_seed(SEED)
    actions = [
        [torch.rand(batch, 2, generator=generator) * 2.0 - 1.0 for _ in range(n)]
        for _ in range(2)
    ]
    seconds, repeats = median_seconds(lambda t: env.step(actions[t % 2]), budget)
    return {
        "n": n,
        "batch": batch,
        "seconds": seconds,
        "env_steps_per_s": batch / seconds,
        "repeats": repeats,
    }


def importable(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


# -- the run ------------------------------------------------------------------------------------


def machine() -> dict[str, Any]:
    versions = {}
    for dist in ("swarm-env", "numpy", "numba", "scipy", "torch", "mpe2", "vmas", "pettingzoo"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = None
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
        "load_average": os.getloadavg(),
    }


def log(message: str) -> None:
    print(message, flush=True)


def run(plan: Plan) -> dict[str, Any]:
    budget = plan.budget
    results: dict[str, Any] = {"machine": machine(), "notes": plan.notes}
    layout = BatchEnv(1, scenario=SCENARIO).layout
    results["slots"], results["obs_size"] = layout.max_neighbors, layout.size

    log("== ParallelEnv step")
    results["parallel"] = []
    for n in plan.parallel_ns:
        r = bench_parallel(n, budget)
        results["parallel"].append(r)
        log(f"N={n:>5}: {r['seconds'] * MS_PER_S:8.3f} ms/step")

    log("== batch engine")
    results["batch"] = []
    for n in plan.batch_ns:
        per_robot = batch_step_bytes_per_robot(n)
        for batch in plan.batch_sizes:
            estimate = MEMORY_SAFETY * per_robot * batch * n
            if estimate > MEMORY_LIMIT_BYTES:
                plan.notes.append(
                    f"batch N={n} B={batch} skipped: estimated {estimate / 2**30:.1f} GiB > "
                    f"{MEMORY_LIMIT_BYTES / 2**30:.0f} GiB"
                )
                log(plan.notes[-1])
                continue
            r = bench_batch(n, batch, budget)
            r["estimated_peak_bytes"] = estimate
            results["batch"].append(r)
            log(f"N={n:>3} B={batch:>5}: {r['env_steps_per_s']:12.0f} env-steps/s "
                f"({r['seconds'] * MS_PER_S:.2f} ms/step, reset {r['reset_seconds']:.2f} s)")
        largest = max(b for b in plan.batch_sizes if MEMORY_SAFETY * per_robot * b * n
                      <= MEMORY_LIMIT_BYTES)
        engine = BatchEnv(largest, scenario=SCENARIO, n_agents=n)
        engine.reset(seed=SEED)
        action = np.zeros((largest, n, 2))
        peak = peak_traced_bytes(lambda e=engine, a=action: e.step(a))
        results.setdefault("batch_memory", []).append(
            {"n": n, "batch": largest, "peak_step_bytes": peak, "bytes_per_robot": per_robot}
        )
        del engine
        log(f"N={n:>3} B={largest:>5}: peak {peak / BYTES_PER_MIB:.0f} MiB per step")

    log("== scaling (one env)")
    results["scaling"] = []
    for n in plan.scaling_ns:
        r = bench_scaling(n, budget)
        results["scaling"].append(r)
        log(f"N={n:>6}: env {r['env_seconds'] * MS_PER_S:9.2f} ms/step, core "
            f"{r['core_seconds'] * MS_PER_S:9.2f} ms, build+reset {r['build_reset_seconds']:.2f} s,"
            f" peak {r['peak_step_bytes'] / BYTES_PER_MIB:.0f} MiB")
    results["growth_exponent"] = growth_exponent(results["scaling"])

    log("== floors, bandwidth, buffer")
    results["floors"] = []
    for n in plan.batch_ns:
        for batch in (1, plan.floor_batch):
            results["floors"].append(bench_floors(n, batch, budget))
    for n in plan.parallel_ns:
        if n not in plan.batch_ns:
            results["floors"].append(bench_floors(n, 1, budget))
    results["bandwidth"] = bench_bandwidth(budget)
    results["batch_buffer"] = [bench_batch_into_buffer(n, plan.floor_batch, budget)
                               for n in plan.batch_ns]
    log(f"write bandwidth {results['bandwidth']['bytes_per_s'] / 2**30:.1f} GiB/s")

    log("== numpy stages (oracle)")
    results["numpy_path"] = [bench_numpy_path(n, b, budget) for n, b in plan.numpy_rows]

    log("== SB3 adapter")
    results["sb3"] = bench_sb3(plan.sb3_copies, budget)
    if results["sb3"] is None:
        plan.notes.append("stable_baselines3 not importable: no SB3 measurement")
    if plan.cold_start:
        log("== first step, cold and cached numba cache")
        results["first_step"] = bench_first_step()

    log("== neighbour-table cross-over (B = 1)")
    results["crossover"] = bench_crossover(plan.crossover_ns, budget)
    for r in results["crossover"]:
        log(f"N={r['n']:>4}: dense {r['dense_seconds'] * US_PER_S:8.1f} us, "
            f"k-d {r['kdtree_seconds'] * US_PER_S:8.1f} us")
    results["kdtree_min_robots"] = spatial.kdtree_min_robots(1)

    results["mpe2"], results["vmas"] = [], []
    if not plan.mpe2_ns:
        pass
    elif importable("mpe2"):
        log("== MPE2 simple_spread")
        for n in plan.mpe2_ns:
            r = bench_mpe2(n, budget)
            results["mpe2"].append(r)
            log(f"N={n:>3}: {r['seconds'] * MS_PER_S:8.3f} ms/step")
    else:
        plan.notes.append("MPE2 not importable: install the bench extra to compare")
    if not plan.vmas_ns:
        pass
    elif importable("vmas"):
        log("== VMAS dispersion (CPU)")
        for n in plan.vmas_ns:
            for batch in plan.batch_sizes:
                r = bench_vmas(n, batch, budget)
                results["vmas"].append(r)
                log(f"N={n:>3} B={batch:>5}: {r['env_steps_per_s']:12.0f} env-steps/s "
                    f"({r['seconds'] * MS_PER_S:.2f} ms/step)")
    else:
        plan.notes.append("VMAS not importable: install the bench extra to compare")
    results["maxrss_bytes"] = maxrss_bytes()
    results["load_average_end"] = os.getloadavg()
    try:
        import numba

        results["numba_threading_layer"] = numba.threading_layer()
    except (ImportError, ValueError):  # no parallel kernel ran
        results["numba_threading_layer"] = None
    return results


def growth_exponent(scaling: list[dict[str, Any]]) -> float | None:
    """Least-squares slope of log(step time) against log(N) from GROWTH_FROM_N to the largest N
    (the two largest when fewer reach it)."""
    rows = [r for r in scaling if r["n"] >= GROWTH_FROM_N]
    if len(rows) < 2:
        rows = scaling[-2:]
    if len(rows) < 2:
        return None
    x = np.log([r["n"] for r in rows])
    y = np.log([r["env_seconds"] for r in rows])
    return float(np.polyfit(x, y, 1)[0])


# -- reports ------------------------------------------------------------------------------------


def _load(values: Any) -> str:
    return "n/a" if not values else ", ".join(f"{x:.1f}" for x in values)


def _find(rows: list[dict[str, Any]], **keys: Any) -> dict[str, Any] | None:
    return next((r for r in rows if all(r.get(k) == v for k, v in keys.items())), None)


def _met(value: float | None, target: float, higher_is_better: bool = True) -> str:
    if value is None:
        return "n/a"
    ok = value >= target if higher_is_better else value <= target
    return "yes" if ok else "**no**"


def markdown(results: dict[str, Any]) -> str:
    m = results["machine"]
    v = m["versions"]
    lines = [
        "# swarm_env benchmarks",
        "",
        f"Machine: {m['cpu']}, {m['cpus']} CPUs; Python {m['python']}; numpy {v['numpy']}, "
        f"numba {v.get('numba')} (threading layer {results.get('numba_threading_layer')}), "
        f"scipy {v['scipy']}, torch {v['torch']}, mpe2 {v['mpe2']}, vmas {v['vmas']}. "
        f"Load average (1, 5, 15 min) at the start {_load(m.get('load_average'))}, at the end "
        f"{_load(results.get('load_average_end'))}: the machine is shared, so compare rows of one "
        "run only. "
        "Medians of timed calls after warm-up; random actions drawn before the timer; swarm_env "
        f"starts from `{SCENARIO}` with the default config (K = {results['slots']} slots, "
        f"{results['obs_size']} floats per robot).",
        "",
        "## ParallelEnv step vs MPE2 simple_spread",
        "",
        "| our N | ours (ms/step) | MPE2 N | MPE2 (ms/step) | speed-up | target | met |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results["parallel"]:
        peer_n, target = TARGET_PARALLEL_VS_MPE2.get(r["n"], (None, None))
        peer = _find(results["mpe2"], n=peer_n) if peer_n else None
        ratio = peer["seconds"] / r["seconds"] if peer else None
        peer_cell = f"{peer['seconds'] * MS_PER_S:.3f} | {ratio:.2f}x" if peer else "- | -"
        target_cell = f"{target:.0f}x | {_met(ratio, target)}" if target else "- | -"
        lines.append(
            f"| {r['n']} | {r['seconds'] * MS_PER_S:.3f} | {peer_n or '-'} | {peer_cell} | "
            f"{target_cell} |"
        )
    lines += [
        "",
        "## Batch engine vs VMAS dispersion (CPU)",
        "",
        "| N | B | ours (env-steps/s) | ours (ms/step) | VMAS (env-steps/s) | ratio | target "
        "| met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results["batch"]:
        peer = _find(results["vmas"], n=r["n"], batch=r["batch"])
        target = TARGET_BATCH_VS_VMAS.get((r["n"], r["batch"]))
        ratio = r["env_steps_per_s"] / peer["env_steps_per_s"] if peer else None
        lines.append(
            f"| {r['n']} | {r['batch']} | {r['env_steps_per_s']:,.0f} | "
            f"{r['seconds'] * MS_PER_S:.2f} | "
            + (f"{peer['env_steps_per_s']:,.0f} | {ratio:.2f}x | " if peer else "- | - | ")
            + (f"{target:.0f}x | {_met(ratio, target)} |" if target else "- | - |")
        )
    lines += [
        "",
        "## One env as N grows",
        "",
        "| N | ParallelEnv step (ms) | core step (ms) | build + reset (s) | peak per step (MiB) |",
        "|---|---|---|---|---|",
    ]
    for r in results["scaling"]:
        lines.append(
            f"| {r['n']:,} | {r['env_seconds'] * MS_PER_S:.2f} | {r['core_seconds'] * MS_PER_S:.2f}"
            f" | {r['build_reset_seconds']:.2f} | {r['peak_step_bytes'] / BYTES_PER_MIB:.0f} |"
        )
    exponent = results["growth_exponent"]
    large = _find(results["scaling"], n=TARGET_LARGE_N)
    lines += [""]
    if exponent is not None:
        fitted = [r["n"] for r in results["scaling"] if r["n"] >= GROWTH_FROM_N]
        a, b = (fitted[0], fitted[-1]) if len(fitted) > 1 else (
            results["scaling"][-2]["n"], results["scaling"][-1]["n"])
        lines.append(
            f"Growth exponent of the ParallelEnv step (least squares) from N = {a:,} to {b:,}: "
            f"**{exponent:.2f}** (target <= {TARGET_GROWTH_EXPONENT}: "
            f"{_met(exponent, TARGET_GROWTH_EXPONENT, higher_is_better=False)})."
        )
    if large:
        lines.append(
            f"N = {TARGET_LARGE_N:,}: {large['env_seconds'] * MS_PER_S:.1f} ms per step "
            f"(target < {TARGET_LARGE_STEP_S * MS_PER_S:.0f} ms: "
            f"{_met(large['env_seconds'], TARGET_LARGE_STEP_S, higher_is_better=False)})."
        )
    lines += floor_lines(results)
    lines += ["", "## Peak memory", ""]
    for r in results.get("batch_memory", []):
        lines.append(
            f"* batch engine N = {r['n']}, B = {r['batch']}: "
            f"{r['peak_step_bytes'] / BYTES_PER_MIB:.0f} MiB allocated during one step "
            f"({r['bytes_per_robot'] / 1024:.1f} KiB per robot)."
        )
    if results["scaling"]:
        r = results["scaling"][-1]
        lines.append(
            f"* one env, N = {r['n']:,}: {r['peak_step_bytes'] / BYTES_PER_MIB:.0f} MiB during one "
            f"step ({r['peak_step_bytes'] / r['n'] / 1024:.1f} KiB per robot)."
        )
    lines.append(f"* process peak RSS: {results['maxrss_bytes'] / BYTES_PER_MIB:.0f} MiB.")
    lines += [
        "",
        "## Neighbour tables: dense vs k-d tree (B = 1)",
        "",
        "| N | dense (us) | k-d tree (us) |",
        "|---|---|---|",
    ]
    for r in results["crossover"]:
        lines.append(f"| {r['n']} | {r['dense_seconds'] * US_PER_S:.0f} | "
                     f"{r['kdtree_seconds'] * US_PER_S:.0f} |")
    lines.append("")
    lines.append(
        f"The dispatcher switches to the tree at N = {results['kdtree_min_robots']} for B = 1 "
        "(lower for larger B: `spatial.KDTREE_MIN_ROBOTS_BY_BATCH`)."
    )
    lines += ["", "## The issue's targets as absolute numbers (from its quoted peer numbers)", ""]
    lines += [
        "| target | bound | ours | met |",
        "|---|---|---|---|",
    ]
    for n, (peer_n, factor) in TARGET_PARALLEL_VS_MPE2.items():
        bound = ISSUE_PEER_REFERENCE[f"mpe2 N={peer_n} ms/step"] / factor
        ours = _find(results["parallel"], n=n)
        value = ours["seconds"] * MS_PER_S if ours else None
        lines.append(
            f"| ParallelEnv N = {n} (ms/step) | <= {bound:.3f} | "
            f"{'-' if value is None else f'{value:.3f}'} | "
            f"{_met(value, bound, higher_is_better=False)} |"
        )
    for (n, batch), factor in TARGET_BATCH_VS_VMAS.items():
        bound = ISSUE_PEER_REFERENCE[f"vmas N={n} B={batch} env-steps/s"] * factor
        ours = _find(results["batch"], n=n, batch=batch)
        value = ours["env_steps_per_s"] if ours else None
        lines.append(
            f"| batch N = {n}, B = {batch} (env-steps/s) | >= {bound:,.0f} | "
            f"{'-' if value is None else f'{value:,.0f}'} | {_met(value, bound)} |"
        )
    value = large["env_seconds"] * MS_PER_S if large else None
    lines.append(
        f"| one env N = {TARGET_LARGE_N:,} (ms/step) | < {TARGET_LARGE_STEP_S * MS_PER_S:.0f} | "
        f"{'-' if value is None else f'{value:.1f}'} | "
        f"{_met(value, TARGET_LARGE_STEP_S * MS_PER_S, higher_is_better=False)} |"
    )
    lines += ["", "## The peers' numbers quoted in the issue (its machine)", ""]
    lines += [f"* {k}: {v:,}" for k, v in ISSUE_PEER_REFERENCE.items()]
    if results["notes"]:
        lines += ["", "## Notes", ""] + [f"* {n}" for n in results["notes"]]
    return "\n".join(lines) + "\n"


def _floor(results: dict[str, Any], n: int, batch: int) -> dict[str, Any] | None:
    return _find(results.get("floors", []), n=n, batch=batch)


def floor_lines(results: dict[str, Any]) -> list[str]:
    """The floors, the bandwidth comparison, the numpy path, SB3 and the first step."""
    lines = [
        "",
        "## Each figure as a multiple of its floor",
        "",
        "Floor = writing the step's observation bytes into a fresh array + a bare q_dot = u step "
        "with one k-d tree query of the pairs within d2 (`bench_floors`).",
        "",
        "| figure | ours (ms) | obs write (ms) | bare step + k-d (ms) | multiple of floor |",
        "|---|---|---|---|---|",
    ]
    rows = [(f"ParallelEnv N = {r['n']}", r["n"], 1, r["seconds"]) for r in results["parallel"]]
    rows += [(f"batch N = {r['n']}, B = {r['batch']}", r["n"], r["batch"], r["seconds"])
             for r in results["batch"]]
    for label, n, batch, seconds in rows:
        f = _floor(results, n, batch)
        if f is None:
            continue
        floor = f["obs_fresh_seconds"] + f["bare_seconds"]
        lines.append(
            f"| {label} | {seconds * MS_PER_S:.3f} | {f['obs_fresh_seconds'] * MS_PER_S:.3f} | "
            f"{f['bare_seconds'] * MS_PER_S:.3f} | {seconds / floor:.1f}x |"
        )
    bw = results.get("bandwidth")
    if bw:
        lines += [
            "",
            "## Two-hop observation vs the memory-bandwidth floor",
            "",
            f"Write bandwidth (filling {bw['bytes'] / 2**20:.0f} MiB): "
            f"{bw['bytes_per_s'] / 2**30:.1f} GiB/s.",
            "",
            "| N | B | obs bytes per step (MiB) | bandwidth floor (ms) | step, fresh array (ms) | "
            "step, into a buffer (ms) | multiple (buffer) | target | met |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in results.get("batch_buffer", []):
            f = _floor(results, r["n"], r["batch"])
            fresh = _find(results["batch"], n=r["n"], batch=r["batch"])
            if f is None:
                continue
            fresh_cell = "-" if fresh is None else f"{fresh['seconds'] * MS_PER_S:.1f}"
            floor = f["obs_bytes"] / bw["bytes_per_s"]
            multiple = r["seconds"] / floor
            lines.append(
                f"| {r['n']} | {r['batch']} | {f['obs_bytes'] / 2**20:.0f} | "
                f"{floor * MS_PER_S:.1f} | "
                f"{fresh_cell} | "
                f"{r['seconds'] * MS_PER_S:.1f} | {multiple:.1f}x | "
                f"<= {TARGET_BANDWIDTH_MULTIPLE:.0f}x | "
                f"{_met(multiple, TARGET_BANDWIDTH_MULTIPLE, higher_is_better=False)} |"
            )
    if results.get("numpy_path"):
        lines += [
            "",
            "## Compiled step vs the numpy stages (the kernel's oracle, same run)",
            "",
            "| API | N | B | numpy stages (ms/step) | compiled (ms/step) | speed-up |",
            "|---|---|---|---|---|---|",
        ]
        for r in results["numpy_path"]:
            if r["batch"] == 1:
                ours = _find(results["parallel"], n=r["n"])
            else:
                ours = _find(results["batch"], n=r["n"], batch=r["batch"])
            if ours is None:
                continue
            lines.append(
                f"| {r['api']} | {r['n']} | {r['batch']} | {r['seconds'] * MS_PER_S:.3f} | "
                f"{ours['seconds'] * MS_PER_S:.3f} | {r['seconds'] / ours['seconds']:.1f}x |"
            )
    sb3 = results.get("sb3")
    if sb3:
        lines += [
            "",
            "## SB3 adapter (training/vec_env.py) over the batch engine",
            "",
            f"N = {sb3['n']}, {sb3['copies']} copies ({sb3['n'] * sb3['copies']} SB3 sub-envs): "
            f"raw `BatchEnv.step(out=)` {sb3['raw_seconds'] * MS_PER_S:.2f} ms, adapter step "
            f"{sb3['adapter_seconds'] * MS_PER_S:.2f} ms: overhead **{sb3['overhead']:.0%}** "
            f"(target <= {TARGET_ADAPTER_OVERHEAD:.0%}: "
            f"{_met(sb3['overhead'], TARGET_ADAPTER_OVERHEAD, higher_is_better=False)}). "
            f"PPO rollout collection (MlpPolicy, n_steps = {SB3_ROLLOUT_STEPS}, policy forward "
            f"passes included): {sb3['ppo_env_steps_per_s']:,.0f} env-steps/s "
            f"({sb3['ppo_robot_steps_per_s']:,.0f} robot-steps/s).",
        ]
    first = results.get("first_step")
    if first:
        lines += [
            "",
            "## First step latency (fresh process: import, build, reset, one step)",
            "",
            f"* empty numba cache (compiles the kernel): {first['cold_seconds']:.1f} s",
            f"* with the cache that run left: {first['cached_seconds']:.2f} s",
        ]
    return lines


def plot(results: dict[str, Any], path: Path) -> bool:
    """Write the scaling figure; False when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    ns = np.array([r["n"] for r in results["scaling"]], float)
    if ns.size:
        env_ms = np.array([r["env_seconds"] for r in results["scaling"]]) * MS_PER_S
        core_ms = np.array([r["core_seconds"] for r in results["scaling"]]) * MS_PER_S
        left.loglog(ns, env_ms, "o-", label="ParallelEnv step")
        left.loglog(ns, core_ms, "s--", label="core step (no dicts)")
        reference = ns * np.log(ns)
        left.loglog(ns, env_ms[0] * reference / reference[0], ":", color="grey",
                    label="N log N (scaled)")
        left.axhline(TARGET_LARGE_STEP_S * MS_PER_S, color="red", lw=0.8, label="50 ms target")
    left.set_xlabel("robots N")
    left.set_ylabel("ms per step")
    left.set_title("one env")
    left.legend()
    for n, marker in zip(BATCH_NS, "os", strict=False):
        ours = [r for r in results["batch"] if r["n"] == n]
        peer = [r for r in results["vmas"] if r["n"] == n]
        if ours:
            right.loglog([r["batch"] for r in ours], [r["env_steps_per_s"] for r in ours],
                         marker + "-", label=f"swarm_env N={n}")
        if peer:
            right.loglog([r["batch"] for r in peer], [r["env_steps_per_s"] for r in peer],
                         marker + "--", label=f"VMAS dispersion N={n}")
    right.set_xlabel("copies B")
    right.set_ylabel("env-steps / s")
    right.set_title("batch engine (CPU)")
    right.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="tiny sizes and budgets: the CI smoke test (< 30 s)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR,
                        help=f"output folder (default {RESULTS_DIR})")
    parser.add_argument("--no-peers", action="store_true", help="skip MPE2 and VMAS")
    parser.add_argument("--from-json", type=Path, default=None,
                        help="re-render results.md and scaling.png from a results.json, no run")
    args = parser.parse_args(argv)
    if args.from_json is not None:
        results = json.loads(args.from_json.read_text())
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "results.md").write_text(markdown(results))
        plot(results, args.out / "scaling.png")
        return 0
    plan = quick_plan() if args.quick else full_plan()
    if args.no_peers:
        plan.mpe2_ns, plan.vmas_ns = (), ()
        plan.notes.append("peers skipped (--no-peers)")
    if args.quick:
        plan.notes.append("quick run: tiny sizes and budgets, not for reporting")
    results = run(plan)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    report = markdown(results)
    (args.out / "results.md").write_text(report)
    if not plot(results, args.out / "scaling.png"):
        log("matplotlib missing: no scaling.png")
    print()
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
