"""Training end to end on a tiny budget, plus the pieces it is made of (args, CLI, policy, eval)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

import torch  # noqa: E402

import swarm_env  # noqa: E402
from training.args import TrainArgs, add_dataclass_arguments, field_docs  # noqa: E402
from training.cli import main as cli_main  # noqa: E402
from training.evaluate import (  # noqa: E402
    EPISODE_METRICS,
    evaluate,
    format_table,
)
from training.policy import NeighbourhoodExtractor, PolicyController  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
SUBPROCESS_TIMEOUT_S = 60
SHIPPED = REPO_ROOT / "training" / "checkpoints"
SHIPPED_BUDGET_BYTES = 5 * 2**20
"""The issue's size cap on everything shipped under training/checkpoints/."""


def _tiny_args(out_dir: Path, **overrides: object) -> TrainArgs:
    """A run of a few hundred robot steps that still crosses every code path."""
    fields: dict[str, object] = {
        "out_dir": out_dir,
        "total_timesteps": 384,
        "n_envs": 2,
        "n_agents": (4,),
        "max_steps": 20,
        "n_steps": 16,
        "batch_size": 64,
        "n_epochs": 1,
        "slot_hidden": 8,
        "slot_channels": 2,
        "slot_pooled": 4,
        "net_arch": (16,),
        "eval_every": 128,
        "eval_seeds": 1,
        "eval_max_steps": 10,
        "checkpoint_every": 256,
        "progress_bar": False,
        "tensorboard": False,
        "torch_threads": 1,
    }
    fields.update(overrides)
    return TrainArgs(**fields)  # type: ignore[arg-type]


# -- end to end ------------------------------------------------------------------------------------
@pytest.mark.smoke
def test_train_with_bc_then_evaluate_the_checkpoint(tmp_path: Path) -> None:
    from training.train import train

    args = _tiny_args(tmp_path / "run", bc=True, bc_samples=128, bc_rounds=1, bc_epochs=1)
    path = train(args)
    assert path == tmp_path / "run" / "model.zip" and path.is_file()
    assert (tmp_path / "run" / "bc_model.zip").is_file()
    assert (tmp_path / "run" / "best_model.zip").is_file()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["timesteps"] >= args.total_timesteps
    assert summary["best"]["timesteps"] in {128, 256, 384}
    assert {"bc/action_mse", "bc/value_mse", "bc/expert_agreement_mse"} <= set(summary["bc"])
    assert list((tmp_path / "run" / "checkpoints").glob("model_*.zip"))
    with (tmp_path / "run" / "logs" / "progress.csv").open() as fh:
        columns = set(next(csv.reader(fh)))
    config = swarm_env.EnvConfig()
    for term in config.reward.term_names:
        assert f"reward/{term}" in columns
    for metric in ("compactness", "in_G", "fraction_in_band_triangle", "band_links",
                   "links_lost", "new_links_dropped", "min_distance"):
        assert f"metric/{metric}" in columns
        assert f"eval/N4/{metric}" in columns
    for metric in ("compactness", "in_G", "links_lost"):
        assert f"episode_end/metric/{metric}" in columns
    assert "eval/score" in columns

    report = evaluate(
        [f"ppo:{path}", "zero"], n_agents=(4, 5), seeds=2, max_steps=25,
        out_dir=tmp_path / "eval", plot=True,
    )
    for name in ("eval.json", "eval.md", "eval.png"):
        assert (tmp_path / "eval" / name).is_file()
    table = format_table(report)
    assert f"`ppo:{path}`" in table and "`zero`" in table
    for n in (4, 5):
        cell = report.summary[f"ppo:{path}"][n]
        assert cell["compactness"]["n"] == 2 and math.isfinite(cell["compactness"]["mean"])
    # zero never moves: no link is ever lost or dropped and it converges at once.
    assert report.summary["zero"][4]["links_lost"]["mean"] == 0.0
    assert report.summary["zero"][4]["new_links_dropped"]["mean"] == 0.0
    assert report.summary["zero"][4]["time_to_converge_s"]["mean"] == 0.0


@pytest.mark.smoke
def test_training_is_seeded_and_resumable(tmp_path: Path) -> None:
    from training.train import train

    a = train(_tiny_args(tmp_path / "a", eval_every=0))
    b = train(_tiny_args(tmp_path / "b", eval_every=0))
    c = train(_tiny_args(tmp_path / "c", eval_every=0, seed=1))
    pa, pb, pc = (PolicyController.load(p).policy.state_dict() for p in (a, b, c))
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    assert not all(torch.equal(pa[k], pc[k]) for k in pa)

    resumed = train(
        _tiny_args(tmp_path / "a", eval_every=0, total_timesteps=640, resume=a)
    )
    summary = json.loads((tmp_path / "a" / "summary_resumed.json").read_text())
    assert summary["resumed_at"] == 384 and summary["timesteps"] >= 640
    assert resumed.is_file()


@pytest.mark.smoke
def test_curriculum_trains_every_stage_on_its_n(tmp_path: Path) -> None:
    from training.train import train

    args = _tiny_args(tmp_path, curriculum=(2, 4), n_envs=2, total_timesteps=256,
                      n_steps=8, batch_size=16, eval_every=0)
    train(args)
    with (tmp_path / "eval_during_training.jsonl").open() as fh:
        final = json.loads(fh.readlines()[-1])
    # The end-of-run evaluation covers every N trained on.
    assert set(final["summary"]) == {"2", "4"}
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["timesteps"] >= 256


@pytest.mark.smoke
def test_sac_trains_and_loads_as_a_controller(tmp_path: Path) -> None:
    from training.train import train

    path = train(
        _tiny_args(tmp_path, algo="sac", total_timesteps=160, learning_starts=64,
                   buffer_size=256, batch_size=32, eval_every=0, bc=True, bc_samples=64,
                   bc_rounds=1, bc_epochs=1)
    )
    report = evaluate([f"sac:{path}"], n_agents=(3,), seeds=1, max_steps=5, plot=False)
    assert report.summary[f"sac:{path}"][3]["compactness"]["n"] == 1


@pytest.mark.smoke
def test_cli_train_and_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    code = cli_main([
        "train", "--out-dir", str(run), "--total-timesteps", "128", "--n-envs", "1",
        "--max-steps", "10", "--n-steps", "16", "--batch-size", "32", "--n-epochs", "1",
        "--slot-hidden", "8", "--net-arch", "8", "--eval-every", "0", "--eval-seeds", "1",
        "--eval-max-steps", "5", "--no-progress-bar", "--no-tensorboard", "--torch-threads", "1",
        "--reward", "angle=1.0", "--env", "d2=1.1",
    ])
    assert code == 0
    saved = json.loads((run / "args.json").read_text())
    assert saved["reward"] == {"angle": 1.0} and saved["env"] == {"d2": 1.1}
    code = cli_main([
        "evaluate", "--controller", f"ppo:{run / 'model.zip'}", "--controller", "random",
        "--n-agents", "3", "--seeds", "1", "--max-steps", "5", "--no-plot",
        "--out", str(tmp_path / "eval"),
    ])
    assert code == 0
    assert "| 3 | `random` |" in capsys.readouterr().out


def test_shipped_checkpoint_is_small_loads_and_acts_at_any_n() -> None:
    total = sum(f.stat().st_size for f in SHIPPED.rglob("*") if f.is_file())
    assert total < SHIPPED_BUDGET_BYTES
    card = json.loads((SHIPPED / "ppo_bc_n4.json").read_text())
    assert card["command"].startswith("swarm-env train ")
    controller = PolicyController.load(SHIPPED / "ppo_bc_n4.zip")
    for n in (4, 10):
        env = swarm_env.parallel_env(scenario="random_cluster", n_agents=n)
        obs, _ = env.reset(seed=0)
        actions = controller(obs)
        assert set(actions) == set(env.possible_agents)
        assert all(np.isfinite(a).all() and np.abs(a).max() <= 1.0 for a in actions.values())


# -- arguments and CLI -----------------------------------------------------------------------------
def test_every_train_arg_has_a_docstring_that_reaches_help() -> None:
    import argparse
    import dataclasses

    docs = field_docs(TrainArgs)
    missing = [f.name for f in dataclasses.fields(TrainArgs) if not docs.get(f.name)]
    assert not missing
    parser = argparse.ArgumentParser()
    add_dataclass_arguments(parser)
    text = parser.format_help()
    assert "Swarm copies per batch engine" in " ".join(text.split())


@pytest.mark.parametrize(
    ("overrides", "error", "match"),
    [
        ({"algo": "a2c"}, ValueError, "algo must be one of"),
        ({"scenarios": ("nowhere",)}, ValueError, "scenarios must be names"),
        ({"n_envs": 0}, ValueError, "n_envs must be >= 1"),
        ({"gamma": 1.5}, ValueError, r"gamma must lie in \(0, 1\]"),
        ({"reward": {"angel": 1.0}}, TypeError, "did you mean 'reward.angle'"),
        ({"env": {"d3": 1.0}}, TypeError, "unknown config key"),
        ({"curriculum": (4, 7), "n_envs": 4}, ValueError, r"N = \[7\] do not divide"),
        ({"scenarios": ("paper_case_1",), "n_agents": (6,)}, ValueError, "exactly 4 robots"),
        ({"resume": "missing.zip"}, FileNotFoundError, "resume checkpoint"),
        ({"policy": "cnn"}, ValueError, "policy must be one of"),
        ({"eval_seed_offset": 19_990, "eval_seeds": 20}, ValueError, "held-out report seeds"),
        ({"eval_seed_offset": 10**9 - 4}, ValueError, "reach the training seeds"),
        ({"reward": {"mode": "greedy"}}, ValueError, "reward.mode must be one of"),
    ],
)
def test_bad_train_args_raise_named_errors(
    overrides: dict[str, object], error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        TrainArgs(**overrides)  # type: ignore[arg-type]


def test_curriculum_keeps_the_robot_count_and_splits_the_budget() -> None:
    args = TrainArgs(curriculum=(4, 8, 2), n_envs=4, total_timesteps=1000)
    stages = args.stages()
    assert [steps for _, steps in stages] == [333, 333, 334]
    assert [[(c.n_agents, copies) for c, copies in engines] for engines, _ in stages] == [
        [(4, 4)], [(8, 2)], [(2, 8)]
    ]
    assert args.training_n_agents() == (4, 8, 2)


def test_args_round_trip_through_json() -> None:
    args = TrainArgs(
        n_agents=(4, 5), reward={"angle": 2.0, "mode": "state"}, env={"observation": "local"}
    )
    assert TrainArgs.from_json(json.loads(json.dumps(args.to_json()))) == args


def test_building_the_cli_imports_neither_torch_nor_sb3() -> None:
    code = (
        "import argparse, sys, training.cli as c; p = argparse.ArgumentParser(); "
        "s = p.add_subparsers(); c.add_train_command(s); c.add_evaluate_command(s); "
        "bad = {'torch', 'stable_baselines3'} & set(sys.modules); assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, check=True,
                   timeout=SUBPROCESS_TIMEOUT_S)


# -- evaluation ----------------------------------------------------------------------------------
def test_evaluate_rejects_unknown_controllers() -> None:
    with pytest.raises(ValueError, match="unknown controller 'seqential'"):
        evaluate(["seqential"], n_agents=(3,), seeds=1)
    with pytest.raises(ValueError, match="ALGO='dqn'"):
        evaluate(["dqn:model.zip"], n_agents=(3,), seeds=1)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        evaluate(["ppo:missing.zip"], n_agents=(3,), seeds=1)


def test_evaluation_uses_the_shared_rollout_loop_metrics() -> None:
    from baselines import make_controller, rollout

    report = evaluate(["dispersion"], n_agents=(4,), seeds=[3], max_steps=40, plot=False)
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4, max_steps=40)
    run = rollout(env, make_controller("dispersion", env), seed=3, max_steps=40)
    episode = report.episodes["dispersion"][4][0]
    for metric in ("compactness", "in_G", "fraction_in_band_triangle", "band_links",
                   "links_lost", "new_links_dropped", "min_distance"):
        assert episode[metric] == run.metrics[metric][-1], metric
    assert episode["closest_approach"] == np.min(run.metrics["min_distance"])
    assert episode["converged"] == float(run.converged)
    assert set(episode) == set(EPISODE_METRICS)


# -- the policy network ----------------------------------------------------------------------------
def _extractor_and_obs(
    n_agents: int = 6,
) -> tuple[NeighbourhoodExtractor, swarm_env.ObservationLayout, np.ndarray]:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=n_agents)
    obs, _ = env.reset(seed=0)
    torch.manual_seed(0)
    extractor = NeighbourhoodExtractor(env.observation_space(env.possible_agents[0]), 16, 3, 5)
    return extractor, env.layout, np.stack(list(obs.values()))


def _features(extractor: NeighbourhoodExtractor, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return extractor(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)


def test_extractor_is_invariant_to_slot_order_and_ignores_empty_entries() -> None:
    extractor, layout, obs = _extractor_and_obs()
    k = layout.max_neighbors
    base = _features(extractor, obs)
    rng = np.random.default_rng(0)
    perm_s, perm_t = rng.permutation(k), rng.permutation(k)
    shuffled = obs.copy()
    for f in layout.fields:
        x = layout.get(obs, f.name).copy()
        if f.name.startswith("nbr_pair"):
            x = x[:, perm_s][:, :, perm_s]  # both axes are this robot's slots
        elif f.name.startswith("nbr"):
            x = x[:, perm_s]
        else:
            x = x[:, perm_s][:, :, perm_t]  # hop entries: slot s, then neighbour s's slot t
        shuffled[:, layout.slices[f.name]] = x.reshape(obs.shape[0], -1)
    assert np.allclose(_features(extractor, shuffled), base, atol=1e-5)
    garbage = obs.copy()
    empty = layout.get(obs, "hop_valid") < 0.5
    theta = layout.get(garbage, "hop_theta").copy()
    theta[empty] = 2.5
    garbage[:, layout.slices["hop_theta"]] = theta.reshape(obs.shape[0], -1)
    assert empty.any()
    assert np.allclose(_features(extractor, garbage), base, atol=1e-6)


def test_extractor_vectors_rotate_with_the_world() -> None:
    extractor, layout, obs = _extractor_and_obs()
    angle = 0.7
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    turned = obs.copy()
    for name in ("nbr_rel_pos", "hop_rel_pos"):
        x = layout.get(obs, name).astype(np.float64) @ rot.T
        turned[:, layout.slices[name]] = x.reshape(obs.shape[0], -1)
    base, after = _features(extractor, obs), _features(extractor, turned)
    c = extractor.channels
    vectors = 2 * c
    assert np.allclose(after[:, 2 * vectors :], base[:, 2 * vectors :], atol=1e-4)
    expected = (base[:, : 2 * vectors].reshape(-1, vectors, 2) @ rot.T).reshape(-1, 2 * vectors)
    assert np.allclose(after[:, : 2 * vectors], expected, atol=1e-4)


def test_policy_controller_acts_on_the_observation_dict_deterministically(tmp_path: Path) -> None:
    from training.train import build_model, make_vec_env

    args = _tiny_args(tmp_path)
    model = build_model(args, make_vec_env(args))
    controller = PolicyController(model)
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
    obs, _ = env.reset(seed=1)
    first, second = controller(obs), controller(obs)
    assert set(first) == set(obs)
    for agent, action in first.items():
        assert action.shape == (2,) and action.dtype == np.float32
        assert np.all(np.abs(action) <= 1.0)
        assert np.array_equal(action, second[agent])
    with pytest.raises(ValueError, match="another max_neighbors"):
        controller.act(np.zeros((2, 5), np.float32))
    assert controller({}) == {}
