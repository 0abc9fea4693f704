"""Where a PPO iteration's time goes, and end-to-end training robot-steps/s (issue 19, item 1).

Builds the shipped run's model and adapter (``swarm-env train --n-agents 4 7 10 --deadband 0.1
--max-steps 500``: 16 copies of each N, 336 robot sub-envs, n_steps 128, 5 epochs of minibatches
of 1024) and times, after a warm-up iteration:

* the adapter's step alone (zero actions), the policy's forward pass on every robot at once;
* ``collect_rollouts`` (n_steps steps: env, policy, buffer) and ``train`` (the PPO update);
* end-to-end robot-steps/s = samples of one rollout / (collect + update), the median of
  ``--iterations`` iterations.

The same script runs on an older checkout (``--critic`` only where the checkout has it), so a
before/after pair is the same command on the same machine. The load average is recorded: the
machine must be quiet (load below 1) for a published ratio.

    python benchmarks/training_throughput.py --critic local team \
        --out benchmarks/results/training_throughput.jsonl
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from training.args import TrainArgs
from training.train import build_model, make_vec_env

SHIPPED: dict[str, Any] = {"n_agents": (4, 7, 10), "deadband": 0.1, "max_steps": 500}
"""The shipped run's arguments (training/checkpoints/ppo_scratch.json) besides the defaults."""
STEP_REPEATS: int = 50
"""Adapter steps and policy forward passes timed (their mean)."""


class _Null(BaseCallback):
    def _on_step(self) -> bool:
        return True


def measure(critic: str, iterations: int, threads: int) -> dict[str, Any]:
    """One configuration's timings (seconds) and robot-steps/s."""
    torch.set_num_threads(threads)
    fields = {f.name for f in dataclasses.fields(TrainArgs)}
    extra = {"critic": critic} if "critic" in fields else {}
    if critic != "local" and not extra:
        raise SystemExit(f"this checkout has no critic={critic!r}")
    args = TrainArgs(progress_bar=False, tensorboard=False, eval_every=0, checkpoint_every=0,
                     **SHIPPED, **extra)
    venv = make_vec_env(args)
    model = build_model(args, venv)
    model.set_logger(configure(None, []))
    model._setup_learn(10**9, None)
    callback = _Null()
    callback.init_callback(model)
    zeros = np.zeros((venv.num_envs, 2), np.float32)
    venv.reset()
    started = time.perf_counter()
    for _ in range(STEP_REPEATS):
        venv.step(zeros)
    env_step = (time.perf_counter() - started) / STEP_REPEATS
    obs = torch.as_tensor(venv.reset())
    with torch.no_grad():
        started = time.perf_counter()
        for _ in range(STEP_REPEATS):
            model.policy(obs)
    forward = (time.perf_counter() - started) / STEP_REPEATS
    model._last_obs = venv.reset()
    samples = args.n_steps * venv.num_envs
    collects, updates = [], []
    for k in range(iterations + 1):  # the first is a warm-up
        started = time.perf_counter()
        model.collect_rollouts(venv, callback, model.rollout_buffer, args.n_steps)
        collect = time.perf_counter() - started
        started = time.perf_counter()
        model.train()
        update = time.perf_counter() - started
        if k:
            collects.append(collect)
            updates.append(update)
    iteration = [c + u for c, u in zip(collects, updates, strict=True)]
    return {
        "critic": critic,
        "torch_threads": threads,
        "robots": venv.num_envs,
        "samples_per_iteration": samples,
        "env_step_s": env_step,
        "policy_forward_s": forward,
        "collect_s": statistics.median(collects),
        "update_s": statistics.median(updates),
        "robot_steps_per_s": samples / statistics.median(iteration),
    }


def commit() -> str:
    """The measured checkout's commit (where ``training`` is imported from), marked if its work
    tree differs."""
    import training

    here = Path(training.__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+changes" if dirty.strip() else "")


def markdown(records: list[dict[str, Any]]) -> str:
    """A table of every recorded row, then the medians per (label, critic, threads)."""
    lines = [
        "| label | commit | load (1 min) | critic | torch threads | env step (ms) | policy "
        "forward (ms) | collect (s) | update (s) | robot-steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple[str, str, int], list[float]] = {}
    for r in records:
        for row in r["rows"]:
            lines.append(
                f"| {r['label']} | {r['commit']} | {r['load_before'][0]:.2f} | {row['critic']} | "
                f"{row['torch_threads']} | {row['env_step_s'] * 1e3:.1f} | "
                f"{row['policy_forward_s'] * 1e3:.1f} | {row['collect_s']:.2f} | "
                f"{row['update_s']:.2f} | {row['robot_steps_per_s']:,.0f} |"
            )
            key = (r["label"], row["critic"], row["torch_threads"])
            groups.setdefault(key, []).append(row["robot_steps_per_s"])
    lines += ["", "| label | critic | torch threads | runs | median robot-steps/s |",
              "|---|---|---|---|---|"]
    for (label, critic, threads), rates in groups.items():
        lines.append(f"| {label} | {critic} | {threads} | {len(rates)} | "
                     f"{statistics.median(rates):,.0f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--critic", nargs="+", default=["local"], help="local and/or team")
    parser.add_argument("--iterations", type=int, default=3, help="timed PPO iterations")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--label", default="", help="name of this checkout in the output")
    parser.add_argument("--out", type=Path, help="append the JSON record to this file")
    parser.add_argument("--markdown", type=Path, metavar="JSONL",
                        help="only print the table of the records in this file")
    args = parser.parse_args(argv)
    if args.markdown is not None:
        records = [json.loads(line) for line in args.markdown.read_text().splitlines() if line]
        print(markdown(records), end="")
        return 0
    record = {
        "label": args.label or commit(),
        "commit": commit(),
        "load_before": os.getloadavg(),
        "rows": [measure(c, args.iterations, args.threads) for c in args.critic],
        "load_after": os.getloadavg(),
    }
    text = json.dumps(record)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
