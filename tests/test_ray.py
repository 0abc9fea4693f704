"""Ray: RLlib training (training.rllib), sweeps as Ray tasks (baselines.tasks), the import rule.

Tests that start Ray are marked ``ray`` and share one local Ray of ``num_cpus=2``; all but one are
also ``slow``, so CI (``-m "not slow"``) starts Ray once and runs the short sweep check. Without
Ray installed they skip; the import rule and the refusals run everywhere.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from baselines.tasks import Progress, run_tasks
from swarm_env.cli import CommandLineError
from training.args import TrainArgs

HAVE_RAY = importlib.util.find_spec("ray") is not None
needs_ray = pytest.mark.skipif(not HAVE_RAY, reason="needs the ray extra (pip install .[ray])")
REPO_ROOT = Path(__file__).resolve().parents[1]
RAY_CPUS = 2
SUBPROCESS_TIMEOUT_S = 120
TINY_TRAIN = [
    "--total-timesteps", "800", "--n-steps", "100", "--batch-size", "200", "--n-epochs", "1",
    "--max-steps", "100", "--n-agents", "4", "--env", "observation=local", "--net-arch", "16",
    "--eval-seeds", "2", "--eval-max-steps", "30", "--checkpoint-every", "400",
    "--no-progress-bar", "--num-env-runners", "1", "--envs-per-env-runner", "2",
]
"""A tiny run: one env runner stepping 2 envs for n_steps = 100 env steps per iteration, so an
iteration samples 200 env steps, 800 robot steps at N = 4: 800 timesteps is one iteration, 1600
two (the loop runs whole iterations; a later --total-timesteps overrides this one)."""


@pytest.fixture(scope="module")
def local_ray() -> Iterator[Any]:
    """One local Ray (num_cpus=2) for the module's Ray tests."""
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():
        ray.init(address="local", num_cpus=RAY_CPUS, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _square(x: int, y: int = 0) -> int:
    return x * x + y


# -- run_tasks without Ray ----------------------------------------------------------------------
@pytest.mark.parametrize("workers", [1, 2])
def test_run_tasks_keeps_task_order_and_reports_each(workers: int) -> None:
    seen: list[int] = []
    out = run_tasks(_square, [(k, 1) for k in range(5)], workers=workers,
                    on_done=lambda k, _: seen.append(k))
    assert out == [1, 2, 5, 10, 17]
    assert sorted(seen) == list(range(5))


@pytest.mark.parametrize("workers", [0, -1, True, 1.5])
def test_run_tasks_rejects_bad_workers(workers: Any) -> None:
    with pytest.raises(ValueError, match="workers"):
        run_tasks(_square, [(1,)], workers=workers)


def test_progress_labels_its_bar() -> None:
    import io

    stream = io.StringIO()
    bar = Progress(1, stream=stream, desc="evaluate")
    bar.advance("done")
    bar.close()
    assert "evaluate" in stream.getvalue()


@pytest.mark.skipif(HAVE_RAY, reason="checks the message shown without Ray")
def test_ray_address_without_ray_names_the_extra(tmp_path: Path) -> None:
    from training.cli import main

    with pytest.raises(CommandLineError, match=r"\.\[train,ray\]"):
        main(["evaluate", "--controller", "zero", "--seeds", "1", "--ray-address", "local"])
    with pytest.raises(CommandLineError, match=r"\.\[train,ray\]"):
        main(["train", "--backend", "rllib", "--total-timesteps", "10", "--out-dir",
              str(tmp_path)])


# -- the import rule ----------------------------------------------------------------------------
NO_RAY_SCRIPT = """
import sys
import swarm_env, baselines, baselines.cli, baselines.reproduction.reproduce, baselines.tasks
import training.cli, training.train, training.evaluate, training.vec_env, training.policy
from training.evaluate import evaluate
from training.args import TrainArgs
evaluate(["zero", "sequential"], n_agents=[3], seeds=[0], max_steps=20, plot=False, workers=1)
TrainArgs(total_timesteps=10)
loaded = sorted(m for m in sys.modules if m == "ray" or m.startswith("ray."))
assert not loaded, loaded
print("ok")
"""


def test_swarm_env_baselines_and_the_sb3_path_never_import_ray() -> None:
    result = subprocess.run(
        [sys.executable, "-c", NO_RAY_SCRIPT], cwd=REPO_ROOT, capture_output=True, text=True,
        timeout=SUBPROCESS_TIMEOUT_S, check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().endswith("ok")


# -- TrainArgs for the rllib backend ------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        ({"algo": "sac"}, "algo"),
        ({"bc": True}, "bc"),
        ({"deadband": 0.1}, "deadband"),
        ({"target_kl": 0.02}, "target_kl"),
    ],
)
def test_rllib_backend_refuses_sb3_only_settings(overrides: dict[str, Any], named: str) -> None:
    with pytest.raises(ValueError, match=named):
        TrainArgs(backend="rllib", **overrides)


@pytest.mark.parametrize(
    ("overrides", "named"),
    [({"backend": "jax"}, "backend"), ({"num_env_runners": -1}, "num_env_runners"),
     ({"envs_per_env_runner": 0}, "envs_per_env_runner")],
)
def test_bad_backend_settings_are_named(overrides: dict[str, Any], named: str) -> None:
    with pytest.raises(ValueError, match=named):
        TrainArgs(**overrides)


# -- the RLlib env adapter (no Ray cluster needed) ----------------------------------------------
@needs_ray
def test_adapter_declares_every_robot_and_changes_n_between_episodes() -> None:
    from training.rllib import SwarmMultiAgentEnv, env_stages

    args = TrainArgs(backend="rllib", n_agents=(3, 5), env={"observation": "local"})
    env = SwarmMultiAgentEnv({"stages": env_stages(args), "stage": 0})
    assert env.possible_agents == [f"robot_{i}" for i in range(5)]
    sizes = []
    for episode in range(4):
        obs, _ = env.reset(seed=7 if episode == 0 else None)
        sizes.append(len(obs))
        for agent, o in obs.items():
            assert env.observation_spaces[agent].contains(o)
        actions = {a: env.action_spaces[a].sample() for a in env.agents}
        obs, rewards, terminated, truncated, _ = env.step(actions)
        assert set(rewards) == set(env.agents)
        assert terminated["__all__"] is False and truncated["__all__"] is False
    assert sizes == [3, 5, 3, 5]


@needs_ray
def test_adapter_is_deterministic_given_its_seed_and_moves_stage() -> None:
    from training.rllib import SwarmMultiAgentEnv, env_stages

    args = TrainArgs(backend="rllib", curriculum=(3, 4), n_envs=4)
    stages = env_stages(args)

    def first_obs(seed: int) -> np.ndarray:
        env = SwarmMultiAgentEnv({"stages": stages, "stage": 0})
        obs, _ = env.reset(seed=seed)
        return np.stack(list(obs.values()))

    np.testing.assert_array_equal(first_obs(3), first_obs(3))
    assert not np.array_equal(first_obs(3), first_obs(4))
    env = SwarmMultiAgentEnv({"stages": stages, "stage": 0})
    assert len(env.reset(seed=0)[0]) == 3
    env.set_stage(1)
    assert len(env.reset()[0]) == 4
    with pytest.raises(ValueError, match="stage"):
        env.set_stage(2)


@needs_ray
def test_rllibs_own_wrapper_runs_one_configuration() -> None:
    # The reason for the adapter (training.rllib's docstring): RLlib's wrapper takes its agents
    # from one env, so it works for a single N only.
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import swarm_env

    par_env = swarm_env.parallel_env(scenario="random_cluster", n_agents=3, observation="local")
    env = ParallelPettingZooEnv(par_env)
    obs, _ = env.reset(seed=0)
    assert sorted(obs) == ["robot_0", "robot_1", "robot_2"]
    _, _, terminated, _, _ = env.step({a: np.zeros(2, np.float32) for a in obs})
    assert terminated["__all__"] is False


# -- on a local Ray -----------------------------------------------------------------------------
@needs_ray
@pytest.mark.ray
def test_evaluate_sweep_on_ray_equals_the_local_one(local_ray: Any) -> None:
    from training.evaluate import evaluate

    options = {"n_agents": [3, 4], "seeds": [0, 1], "max_steps": 60, "plot": False}
    local = evaluate(["sequential", "random"], **options)
    on_ray = evaluate(["sequential", "random"], ray_address="local", **options)
    assert on_ray.to_json() == local.to_json()


@needs_ray
@pytest.mark.ray
@pytest.mark.slow
def test_rllib_trains_two_iterations_and_its_checkpoint_evaluates(
    local_ray: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from training.cli import main

    run = tmp_path / "rllib"
    assert main(["train", "--backend", "rllib", "--out-dir", str(run), *TINY_TRAIN,
                 "--total-timesteps", "1600"]) == 0
    lines = (run / "results.jsonl").read_text().splitlines()
    assert len(lines) == 2
    records = [json.loads(line) for line in lines]
    assert [r["timesteps"] for r in records] == [800, 1600]
    assert (run / "checkpoints" / "iter_800").is_dir()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["timesteps"] == 1600 and summary["env_steps"] == 400
    assert set(summary["final_eval"]) == {"4"}
    capsys.readouterr()
    assert main(["evaluate", "--controller", f"rllib:{run / 'checkpoint'}", "--n-agents", "4",
                 "--seeds", "2", "--max-steps", "30", "--env", "observation=local", "--json",
                 "--ray-address", "local", "--trust-checkpoint"]) == 0
    report = json.loads(capsys.readouterr().out)
    (spec,) = report["controllers"]
    assert len(report["episodes"][spec]["4"]) == 2
    with pytest.raises(CommandLineError, match="no RLlib policy"):
        main(["evaluate", "--controller", f"rllib:{tmp_path / 'nothing'}", "--seeds", "1",
              "--trust-checkpoint"])
    # The checkpoint restores the whole algorithm, which trains on from its step count.
    from ray.rllib.algorithms.algorithm import Algorithm

    from training.rllib import robot_steps

    algo = Algorithm.from_checkpoint(str(run / "checkpoint"))
    try:
        assert robot_steps(algo.train()) == 2400
    finally:
        algo.stop()


@needs_ray
@pytest.mark.ray
@pytest.mark.slow
def test_rllib_checkpoint_scores_the_same_here_and_on_ray(local_ray: Any, tmp_path: Path) -> None:
    from training.cli import main
    from training.evaluate import evaluate

    run = tmp_path / "rllib"
    assert main(["train", "--backend", "rllib", "--out-dir", str(run), *TINY_TRAIN]) == 0
    spec = f"rllib:{run}"
    options = {"n_agents": [4], "seeds": [0, 1], "max_steps": 40, "plot": False,
               "env_overrides": {"observation": "local"}, "trust_checkpoints": True}
    assert evaluate([spec], ray_address="local", **options).to_json() == evaluate(
        [spec], **options
    ).to_json()


@needs_ray
@pytest.mark.ray
@pytest.mark.slow
def test_quick_reproduce_on_ray_equals_the_local_one(local_ray: Any, tmp_path: Path) -> None:
    from baselines.reproduction.reproduce import JSON_NAME, reproduce

    reproduce(tmp_path / "local", quick=True, progress=False)
    reproduce(tmp_path / "ray", quick=True, progress=False, ray_address="local")
    local = json.loads((tmp_path / "local" / JSON_NAME).read_text())
    on_ray = json.loads((tmp_path / "ray" / JSON_NAME).read_text())
    assert on_ray == local
    figures = sorted(p.name for p in (tmp_path / "ray").glob("*.png"))
    assert figures == sorted(p.name for p in (tmp_path / "local").glob("*.png"))
    assert "as Ray tasks" in (tmp_path / "ray" / "REPRODUCTION.md").read_text()


@needs_ray
@pytest.mark.ray
@pytest.mark.slow
def test_rllib_curriculum_moves_the_env_runners_to_the_next_n(
    local_ray: Any, tmp_path: Path
) -> None:
    from training.cli import main

    run = tmp_path / "curriculum"
    argv = [arg for arg in TINY_TRAIN if arg not in ("--n-agents", "4")]
    assert main(["train", "--backend", "rllib", "--out-dir", str(run), *argv,
                 "--curriculum", "3", "4", "--n-envs", "4", "--total-timesteps", "1400",
                 "--eval-n-agents", "4"]) == 0
    records = [json.loads(line) for line in (run / "results.jsonl").read_text().splitlines()]
    assert records[0]["stage"] == 0 and records[0]["robots_sampled"] == 3
    assert records[-1]["robots_sampled"] == 4
