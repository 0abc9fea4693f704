"""The measurements of ``benchmarks/run.py``: a :class:`Plan`, timers, one ``bench_*`` per figure;
:func:`run` returns the ``results.json`` dict that :mod:`report` formats (medians after warm-up)."""

from __future__ import annotations

import gc
import importlib
import importlib.metadata
import importlib.util
import os
import platform
import resource
import sys
import time
import tracemalloc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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
GROWTH_FROM_N = 1_000
"""Smallest N of the growth-exponent fit (the fit runs to the largest N measured)."""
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
FAULTED_ROWS = ((4, 1), (20, 1), (4, 1024))
"""(N, B) at which the step under every fault and the barrier guard is timed on both paths."""
EVERY_FAULT = {
    "barrier_guard": True, "d2_spread": 0.1, "failure_rate": 0.01, "position_noise_std": 0.02,
    "message_loss": 0.2,
}
"""The robustness runs' heaviest configuration: every fault at once, and the barrier guard."""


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
    faulted_rows: tuple[tuple[int, int], ...] = FAULTED_ROWS


def full_plan() -> Plan:
    return Plan(PARALLEL_NS, BATCH_NS, BATCH_SIZES, SCALING_NS, CROSSOVER_NS, MPE2_NS, VMAS_NS,
                FULL)


def quick_plan() -> Plan:
    plan = Plan((4, 20), BATCH_NS, (1, 32), (100, 1_000), (16, 128), MPE2_NS, VMAS_NS, QUICK)
    plan.floor_batch, plan.sb3_copies, plan.cold_start = 32, 4, False
    plan.numpy_rows = ((4, 1),)
    plan.faulted_rows = ((4, 1),)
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


def bench_parallel(n: int, budget: Budget, **config: Any) -> dict[str, Any]:
    """ParallelEnv step at N robots (max_steps past the run, so no episode ends while timed);
    ``config``: further EnvConfig fields."""
    steps = calls_needed(budget)
    env = swarm_env.parallel_env(scenario=SCENARIO, n_agents=n, max_steps=steps + 1, **config)
    env.reset(seed=SEED)
    rng = np.random.default_rng(SEED)
    actions = rng.uniform(-1.0, 1.0, (steps, n, 2)).astype(np.float32)
    action_dicts = [dict(zip(env.possible_agents, a, strict=True)) for a in actions]
    seconds, repeats = median_seconds(lambda t: env.step(action_dicts[t]), budget)
    return {"n": n, "seconds": seconds, "repeats": repeats}


def bench_batch(n: int, batch: int, budget: Budget, **config: Any) -> dict[str, Any]:
    """Batch engine env-steps/s for B copies of N robots; ``config``: further EnvConfig fields."""
    steps = calls_needed(budget)
    engine = BatchEnv(batch, scenario=SCENARIO, n_agents=n, max_steps=steps + 1, **config)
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


def step_seconds(n: int, batch: int, budget: Budget, **config: Any) -> float:
    """Median step (s): the ParallelEnv at B = 1, the batch engine above; ``config``: further
    EnvConfig fields."""
    if batch == 1:
        return bench_parallel(n, budget, **config)["seconds"]
    return bench_batch(n, batch, budget, **config)["seconds"]


def api_name(batch: int) -> str:
    """The API :func:`step_seconds` times at B copies."""
    return "ParallelEnv" if batch == 1 else "BatchEnv"


@contextmanager
def numpy_stages() -> Iterator[None]:
    """Every step inside runs the numpy stages (the kernel's test oracle), not the kernel."""
    from swarm_env import kernels

    kernels.set_enabled(False)
    try:
        yield
    finally:
        kernels.set_enabled(None)


def bench_numpy_path(n: int, batch: int, budget: Budget) -> dict[str, Any]:
    """The batch step through the numpy stages (the kernel's test oracle), for the record."""
    with numpy_stages():
        seconds = step_seconds(n, batch, budget)
    return {"n": n, "batch": batch, "seconds": seconds, "api": api_name(batch)}


def bench_faulted(n: int, batch: int, budget: Budget) -> dict[str, Any]:
    """The step under :data:`EVERY_FAULT`, compiled and through the numpy stages (the fault
    draws are numpy's on both paths)."""
    compiled = step_seconds(n, batch, budget, **EVERY_FAULT)
    with numpy_stages():
        numpy_seconds = step_seconds(n, batch, budget, **EVERY_FAULT)
    return {"n": n, "batch": batch, "api": api_name(batch),
            "compiled_seconds": compiled, "numpy_seconds": numpy_seconds}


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


BUSY_FIELDS = slice(1, 9)
"""Columns user, nice, system, idle, iowait, irq, softirq, steal of /proc/stat's ``cpu`` line (all
but idle and iowait are work)."""


def cpu_clock() -> dict[str, float] | None:
    """Wall time, the machine's busy CPU seconds (all cores, /proc/stat) and this process's CPU
    seconds (its children's included): two readings give the CPU others used in between.
    None where /proc/stat cannot be read."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
    except OSError:
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = map(int, fields[BUSY_FIELDS])
    ticks = os.sysconf("SC_CLK_TCK")
    own = os.times()
    return {
        "wall": time.monotonic(),
        "busy": (user + nice + system + irq + softirq + steal) / ticks,
        "own": own.user + own.system + own.children_user + own.children_system,
    }


def others_load(start: dict[str, float] | None, end: dict[str, float] | None) -> float | None:
    """Mean number of cores other processes kept busy between two :func:`cpu_clock` readings.

    The load average cannot say this at the end of a run: it counts the benchmark's own
    threads, so a one-process run on an idle machine ends near 1 and a run that uses both
    cores near 2."""
    if start is None or end is None or end["wall"] <= start["wall"]:
        return None
    others = (end["busy"] - start["busy"]) - (end["own"] - start["own"])
    return max(others, 0.0) / (end["wall"] - start["wall"])


def log(message: str) -> None:
    print(message, flush=True)


def run(plan: Plan) -> dict[str, Any]:
    budget = plan.budget
    results: dict[str, Any] = {"machine": machine(), "notes": plan.notes}
    clock = cpu_clock()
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
    log("== every fault and the barrier guard, both paths")
    results["faulted"] = [bench_faulted(n, b, budget) for n, b in plan.faulted_rows]
    for r in results["faulted"]:
        log(f"N={r['n']:>3} B={r['batch']:>5}: compiled {r['compiled_seconds'] * MS_PER_S:.3f} ms,"
            f" numpy {r['numpy_seconds'] * MS_PER_S:.3f} ms")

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
    results["others_load"] = others_load(clock, cpu_clock())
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
