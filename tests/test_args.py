"""Tests of training.args: TrainArgs validation, docstrings reaching --help, JSON round trip."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from training.args import TrainArgs, add_dataclass_arguments, field_docs

REPO_ROOT = Path(__file__).resolve().parents[1]
SUBPROCESS_TIMEOUT_S = 60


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


# -- issue 22: refused before any run ------------------------------------------------------------
def test_a_gpu_device_this_machine_lacks_is_refused() -> None:
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA GPU")
    with pytest.raises(ValueError, match="torch sees no CUDA GPU"):
        TrainArgs(device="cuda")
    with pytest.raises(ValueError, match="device must be a torch device"):
        TrainArgs(device="gpu0")
    assert TrainArgs(device="cpu").device == "cpu"


def test_an_unknown_bc_expert_is_refused() -> None:
    with pytest.raises(ValueError, match="bc_expert must be a scripted controller"):
        TrainArgs(bc=True, bc_expert="nope")
