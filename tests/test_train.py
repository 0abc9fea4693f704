"""Tests of training.train: training end to end on a tiny budget (PPO, SAC, BC, curriculum, CLI)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
import torch  # noqa: E402

import swarm_env  # noqa: E402
from training.args import TrainArgs  # noqa: E402
from training.cli import main as cli_main  # noqa: E402
from training.evaluate import (  # noqa: E402
    evaluate,
    format_table,
)
from training.policy import PolicyController  # noqa: E402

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
def test_training_through_the_reach_guard(tmp_path: Path) -> None:
    from training.train import train

    path = train(_tiny_args(tmp_path, reach_guard=True))
    assert path.is_file()
    assert json.loads((tmp_path / "args.json").read_text())["reach_guard"] is True
    assert (tmp_path / "eval_during_training.jsonl").is_file()


def test_episode_steps_reached_counts_whole_rollouts() -> None:
    from training.train import episode_steps_reached

    # 0.5 M timesteps over 735 robots is 681 env steps, rounded up to six 128-step rollouts.
    assert episode_steps_reached(500_000, 735, 128) == 768
    assert episode_steps_reached(500_000, 735, None) == 681
    assert episode_steps_reached(1_102_500, 735, 1500) == 1500


@pytest.mark.smoke
def test_a_stage_shorter_than_an_episode_warns_and_is_recorded(tmp_path: Path) -> None:
    from training.train import train

    # 384 timesteps over 8 robots: 48 steps (three 16-step rollouts) of 200-step episodes.
    with pytest.warns(UserWarning, match="reach step 48 of 200-step episodes"):
        train(_tiny_args(tmp_path, max_steps=200, eval_every=0))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["episode_steps_reached"] == {"0": 48}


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


def test_behaviour_cloning_collects_from_every_engine_with_the_bc_horizon(tmp_path: Path) -> None:
    import numpy as np

    from baselines import make_controller
    from training.bc import collect
    from training.train import bc_engines

    args = _tiny_args(tmp_path, n_agents=(3, 5), bc_max_steps=33)
    engines = bc_engines(args)
    assert [e.n_agents for e in engines] == [3, 5]
    assert all(e.config.max_steps == 33 for e in engines)
    data = collect(engines, make_controller("lattice", engines[0]), None, n_samples=40,
                   stride=1, noise=0.0, gamma=0.9, rng=np.random.default_rng(0), seed=5)
    assert data.obs.shape == (80, engines[0].layout.size)
    assert data.actions.shape == (80, 2) and np.all(np.abs(data.actions) <= 1)


@pytest.mark.smoke
def test_a_zero_budget_with_bc_ships_the_clone(tmp_path: Path) -> None:
    from training.train import train

    path = train(_tiny_args(tmp_path / "run", bc=True, bc_samples=64, bc_rounds=1, bc_epochs=1,
                            total_timesteps=0))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["timesteps"] == 0 and summary["final_eval"]
    clone = PolicyController.load(tmp_path / "run" / "bc_model.zip")
    model = PolicyController.load(path)
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
    obs, _ = env.reset(seed=0)
    a, b = clone(obs), model(obs)
    assert all((a[k] == b[k]).all() for k in a)
    with pytest.raises(ValueError, match="total_timesteps"):
        _tiny_args(tmp_path / "x", total_timesteps=0)


def test_imitation_loss_weights_small_expert_actions_up() -> None:
    from training.bc import action_weights, imitation_loss

    labels = torch.tensor([[0.0, 0.0], [0.6, 0.8]])
    # (1 + s) / (|a*| + s) with s = 0.02: 1.02 / 0.02 at rest, 1.02 / 1.02 at a unit action.
    assert torch.allclose(action_weights(labels, 0.02), torch.tensor([51.0, 1.0]))
    actions = torch.tensor([[0.1, 0.0], [0.6, 0.5]])  # squared errors 0.01 and 0.09
    assert math.isclose(float(imitation_loss(actions, labels)), 0.05, rel_tol=1e-6)
    weighted = (51.0 * 0.01 + 1.0 * 0.09) / 52.0
    assert math.isclose(float(imitation_loss(actions, labels, 0.02)), weighted, rel_tol=1e-6)
    with pytest.raises(ValueError, match="scale must be > 0"):
        action_weights(labels, 0.0)
    with pytest.raises(ValueError, match="bc_small_action_scale must be >= 0"):
        _tiny_args(Path("unused"), bc_small_action_scale=-0.1)
