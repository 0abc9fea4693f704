"""Tests of baselines.tasks: the local pool after the parent has loaded torch."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
POOL_TIMEOUT_S = 120
"""Far above the few seconds the script takes; a hung pool (the bug) runs into it."""

SCRIPT = textwrap.dedent(
    """
    import sys
    import torch
    from baselines.tasks import process_context, run_tasks
    from training.policy import PolicyController

    CHECKPOINT = sys.argv[1]

    def act(seed):
        import swarm_env
        policy = PolicyController.load(CHECKPOINT)
        env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
        obs, _ = env.reset(seed=seed)
        for _ in range(3):
            obs, *_ = env.step(policy(obs))
        return seed

    if __name__ == "__main__":
        # Building a policy with two torch threads starts torch's thread pool here: children
        # forked from this process hung at their first parallel torch op.
        torch.set_num_threads(2)
        PolicyController.load(CHECKPOINT)
        print(process_context().get_start_method())
        print(run_tasks(act, [(0,), (1,)], workers=2))
    """
)


def test_a_local_pool_runs_torch_tasks_after_the_parent_loaded_torch(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    script = tmp_path / "pool.py"
    script.write_text(SCRIPT)
    checkpoint = REPO_ROOT / "training" / "checkpoints" / "ppo_scratch.zip"
    done = subprocess.run(
        [sys.executable, str(script), str(checkpoint)], cwd=REPO_ROOT, capture_output=True,
        text=True, timeout=POOL_TIMEOUT_S,
        env={"PYTHONPATH": str(REPO_ROOT), "PATH": "/usr/bin:/bin"},
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["forkserver", "[0,", "1]"]


def test_without_torch_the_pool_forks() -> None:
    code = ("import sys; from baselines.tasks import process_context; "
            "assert 'torch' not in sys.modules; print(process_context().get_start_method())")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=POOL_TIMEOUT_S, env={"PYTHONPATH": str(REPO_ROOT)})
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "fork"
