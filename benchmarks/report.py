"""The formatting of ``benchmarks/run.py``: ``results.md`` and ``scaling.png`` from the results.

Nothing here measures: :func:`markdown` and :func:`plot` read the dict :func:`measure.run`
returns (or a saved ``results.json``), so ``run.py --from-json`` re-renders a report without a
run. The issue's targets and the peers' numbers it quotes are here, next to the tables that compare
against them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from measure import (
    BATCH_NS,
    BYTES_PER_MIB,
    GROWTH_FROM_N,
    MS_PER_S,
    SB3_ROLLOUT_STEPS,
    SCENARIO,
    US_PER_S,
)

# Issue 21's targets: ratios of peer time (or our throughput) to ours, and absolute bounds.
TARGET_PARALLEL_VS_MPE2 = {4: (3, 5.0), 20: (20, 50.0)}
"""Our N -> (MPE2's N, minimum speed-up of our ParallelEnv step)."""
TARGET_BATCH_VS_VMAS = {(4, 8192): 2.0, (20, 8192): 10.0}
"""(N, B) -> minimum ratio of our env-steps/s to VMAS dispersion's."""
TARGET_LARGE_N = 10_000
TARGET_LARGE_STEP_S = 0.050
"""One env of 10 000 robots steps in under 50 ms."""
TARGET_GROWTH_EXPONENT = 1.1
"""Growth exponent of the step time between N = 1 000 and 100 000 (N log N is about 1.1)."""
TARGET_BANDWIDTH_MULTIPLE = 2.0
"""The two-hop batch step at B = 8192 within this multiple of its memory-bandwidth floor."""
TARGET_ADAPTER_OVERHEAD = 0.20
"""The SB3 adapter's step at most this fraction slower than the raw batch engine's."""
ISSUE_PEER_REFERENCE = {
    "mpe2 N=3 ms/step": 0.27,
    "mpe2 N=20 ms/step": 6.0,
    "vmas N=4 B=1 ms/step": 1.5,
    "vmas N=4 B=8192 env-steps/s": 1.3e6,
    "vmas N=20 B=8192 env-steps/s": 5.0e4,
    "vmas N=20 B=1 ms/step": 22.0,
}
"""The peers' numbers quoted in the issue (its machine, 2 cores), shown next to ours."""


QUIET_LOAD: float = 1.0
"""Largest load of a quiet machine: the 1-minute load average at the start of a run (before it
works) and the mean number of cores other processes kept busy during it (``others_load``). Above
it the peers gain more from the idle cores they lack than we do, so ratios are not comparable."""


def _load(values: Any) -> str:
    return "n/a" if not values else ", ".join(f"{x:.1f}" for x in values)


def _during(results: dict[str, Any]) -> float | None:
    """Others' load over the run; runs that predate its record fall back to the 1-minute load
    average at their end (which counts the run's own threads, so it can only err towards
    "not quiet")."""
    if results.get("others_load") is not None:
        return float(results["others_load"])
    end = results.get("load_average_end")
    return float(end[0]) if end else None


def _load_line(results: dict[str, Any]) -> str:
    others = results.get("others_load")
    during = (
        f"other processes used {others:.2f} cores on average during it"
        if others is not None
        else f"{_load(results.get('load_average_end'))} at its end"
    )
    return f"1-minute load {_load(results['machine'].get('load_average'))} at the start, {during}"


def is_quiet(results: dict[str, Any]) -> bool:
    """Whether the load stayed below :data:`QUIET_LOAD` at the run's start and, from other
    processes, during it (a run without a recorded load is not known to be quiet)."""
    start, during = results["machine"].get("load_average"), _during(results)
    return bool(start) and start[0] < QUIET_LOAD and during is not None and during < QUIET_LOAD


def _find(rows: list[dict[str, Any]], **keys: Any) -> dict[str, Any] | None:
    return next((r for r in rows if all(r.get(k) == v for k, v in keys.items())), None)


def _compiled_row(results: dict[str, Any], row: dict[str, Any]) -> dict[str, Any] | None:
    """The run's fault-free compiled measurement at ``row``'s N and B (the ParallelEnv row at
    B = 1, the batch engine's above), or None when it was not measured."""
    if row["batch"] == 1:
        return _find(results["parallel"], n=row["n"])
    return _find(results["batch"], n=row["n"], batch=row["batch"])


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
        *(
            [] if is_quiet(results) else [
                f"**Not a quiet run** ({_load_line(results)}; limit {QUIET_LOAD:g}): "
                "every ratio below is marked and must not be published or compared with a "
                "quiet run's.",
                "",
            ]
        ),
        f"Machine: {m['cpu']}, {m['cpus']} CPUs; Python {m['python']}; numpy {v['numpy']}, "
        f"numba {v.get('numba')} (threading layer {results.get('numba_threading_layer')}), "
        f"scipy {v['scipy']}, torch {v['torch']}, mpe2 {v['mpe2']}, vmas {v['vmas']}. "
        f"Load: {_load_line(results)} (load average at the end "
        f"{_load(results.get('load_average_end'))}, the run's own threads included); compare "
        "rows of one run only. "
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
            ours = _compiled_row(results, r)
            if ours is None:
                continue
            lines.append(
                f"| {r['api']} | {r['n']} | {r['batch']} | {r['seconds'] * MS_PER_S:.3f} | "
                f"{ours['seconds'] * MS_PER_S:.3f} | {r['seconds'] / ours['seconds']:.1f}x |"
            )
    if results.get("faulted"):
        lines += [
            "",
            "## Every fault and the barrier guard (measure.EVERY_FAULT), both paths, same run",
            "",
            "| API | N | B | numpy stages (ms/step) | compiled (ms/step) | speed-up | compiled, "
            "faulted / fault-free |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in results["faulted"]:
            clean = _compiled_row(results, r)
            ratio = "–" if clean is None else f"{r['compiled_seconds'] / clean['seconds']:.2f}"
            lines.append(
                f"| {r['api']} | {r['n']} | {r['batch']} | {r['numpy_seconds'] * MS_PER_S:.3f} | "
                f"{r['compiled_seconds'] * MS_PER_S:.3f} | "
                f"{r['numpy_seconds'] / r['compiled_seconds']:.1f}x | {ratio} |"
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
