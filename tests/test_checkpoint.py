"""training.checkpoint: checkpoints load their weights only; nothing in a file runs."""

from __future__ import annotations

import base64
import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

import swarm_env
from swarm_env.cli import USAGE_EXIT_CODE, main
from training.checkpoint import CheckpointError, global_reference, load_training_state
from training.policy import PolicyController

SHIPPED = Path(__file__).resolve().parents[1] / "training" / "checkpoints"
SHIPPED_ZIPS = (
    "ppo_scratch.zip", "ppo_scratch_no_deadband.zip", "ppo_scratch_n4_equivariant.zip",
    "ppo_scratch_equivariant.zip",
)
TINY_EVAL = ["--seeds", "1", "--n-agents", "4", "--max-steps", "2", "--no-plot"]


class _Payload:
    """Unpickling this writes ``marker``: what a malicious checkpoint would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return exec, (f"open({str(self.marker)!r}, 'w').write('ran')",)


def _payload(marker: Path) -> str:
    return base64.b64encode(pickle.dumps(_Payload(marker))).decode()


def _rewrite(source: Path, target: Path, *, data: Any = None, **entries: bytes) -> Path:
    """A copy of the zip ``source`` with ``data`` (edited JSON) and other entries replaced."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as out:
        for name in src.namelist():
            content = src.read(name)
            if name == "data" and data is not None:
                content = json.dumps(data).encode()
            out.writestr(name, entries.get(name.replace(".", "_"), content))
    return target


def _shipped_data() -> dict[str, Any]:
    with zipfile.ZipFile(SHIPPED / SHIPPED_ZIPS[0]) as archive:
        return json.loads(archive.read("data"))


def _evil(tmp_path: Path, where: str) -> tuple[Path, Path]:
    """A crafted copy of the shipped checkpoint whose ``where`` writes a marker when loaded."""
    marker = tmp_path / "marker"
    data = _shipped_data()
    if where == "policy.pth":
        return _rewrite(SHIPPED / SHIPPED_ZIPS[0], tmp_path / "evil.zip",
                        policy_pth=pickle.dumps(_Payload(marker))), marker
    entry = "policy_kwargs" if where == "extractor class" else where
    if where == "extractor class":
        data[entry]["features_extractor_class"] = "<class 'builtins.exec'>"
    data[entry][":serialized:"] = _payload(marker)
    return _rewrite(SHIPPED / SHIPPED_ZIPS[0], tmp_path / "evil.zip", data=data), marker


def test_the_crafted_payload_is_real_sb3s_own_loader_runs_it(tmp_path: Path) -> None:
    # The opt-in (--trust-checkpoint) is SB3's loader: it runs the file's code, as documented.
    path, marker = _evil(tmp_path, "lr_schedule")
    PolicyController.load(path, trust=True)
    assert marker.read_text() == "ran"


@pytest.mark.parametrize(
    ("where", "refused"),
    [
        ("policy_class", "policy_class is a pickled object"),
        ("extractor class", "features_extractor_class"),
        ("policy.pth", "policy.pth holds more than tensors"),
        ("lr_schedule", None),  # never read: the checkpoint loads and nothing runs
        ("policy_kwargs", None),  # read from its JSON copy only
        ("observation_space", None),  # shape and dtype from JSON only
    ],
)
def test_a_crafted_checkpoint_runs_nothing(
    where: str, refused: str | None, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    path, marker = _evil(tmp_path, where)
    monkeypatch.chdir(tmp_path)
    code = main(["evaluate", "--controller", f"ppo:{path}", *TINY_EVAL])
    assert not marker.exists()
    err = capsys.readouterr().err.strip().splitlines()
    if refused is None:
        assert code == 0
        return
    assert code == USAGE_EXIT_CODE
    assert len(err) == 1, err
    assert err[0].startswith("swarm-env evaluate: error: checkpoint ")
    assert str(path) in err[0] and refused in err[0], err


def test_resume_refuses_a_crafted_checkpoint_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, marker = _evil(tmp_path, "policy_class")
    out = tmp_path / "run"
    code = main(["train", "--resume", str(path), "--out-dir", str(out), "--total-timesteps", "8"])
    assert code == USAGE_EXIT_CODE and not marker.exists() and not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("swarm-env train: error: checkpoint "), err
    assert "--trust-checkpoint" in err[0]


def test_an_rllib_checkpoint_is_refused_without_the_opt_in(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "rllib"
    folder.mkdir()
    marker = tmp_path / "marker"
    (folder / "module_state.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    code = main(["evaluate", "--controller", f"rllib:{folder}", *TINY_EVAL])
    assert code == USAGE_EXIT_CODE and not marker.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "RLlib checkpoints store pickled" in err[0], err
    assert "--trust-checkpoint" in err[0]


@pytest.mark.parametrize("name", SHIPPED_ZIPS)
def test_the_shipped_checkpoints_act_exactly_as_with_sb3s_loader(name: str) -> None:
    safe = PolicyController.load(SHIPPED / name)
    trusted = PolicyController.load(SHIPPED / name, trust=True)
    assert type(safe.policy) is type(trusted.policy)
    assert safe.obs_dim == trusted.obs_dim
    for n in (4, 7):
        env = swarm_env.parallel_env(scenario="random_cluster", n_agents=n)
        obs, _ = env.reset(seed=n)
        for _ in range(4):
            a, b = safe(obs), trusted(obs)
            assert all(np.array_equal(a[k], b[k]) for k in a)
            obs, *_ = env.step(a)


def test_global_reference_reads_a_class_pickle_without_running_it(tmp_path: Path) -> None:
    from training.policy import SettlingPolicy

    assert global_reference(pickle.dumps(SettlingPolicy)) == "training.policy.SettlingPolicy"
    assert global_reference(pickle.dumps(SettlingPolicy, protocol=2)) == (
        "training.policy.SettlingPolicy"
    )
    assert global_reference(pickle.dumps(_Payload(tmp_path / "m"))) is None
    assert global_reference(pickle.dumps({"a": 1})) is None
    assert global_reference(b"not a pickle") is None
    assert not (tmp_path / "m").exists()


def test_resume_loads_weights_optimiser_and_counters_into_the_built_model(tmp_path: Path) -> None:
    from training.args import TrainArgs
    from training.train import build_model, make_vec_env, save_model

    fields: dict[str, Any] = {
        "out_dir": tmp_path, "n_envs": 2, "n_agents": (4,), "max_steps": 20, "n_steps": 16,
        "batch_size": 64, "slot_hidden": 8, "slot_channels": 2, "slot_pooled": 4,
        "net_arch": (16,), "progress_bar": False, "tensorboard": False,
    }
    args = TrainArgs(**fields)
    venv = make_vec_env(args)
    trained = build_model(args, venv)
    loss = sum(p.square().sum() for p in trained.policy.parameters())
    loss.backward()
    trained.policy.optimizer.step()  # the optimiser now has a state to restore
    trained.num_timesteps, trained._n_updates = 1234, 7
    save_model(trained, tmp_path / "m.zip")

    fresh = build_model(TrainArgs(**fields, seed=5), venv)
    assert load_training_state(fresh, tmp_path / "m.zip", "ppo") == 1234
    assert fresh._n_updates == 7
    mine, theirs = fresh.policy.state_dict(), trained.policy.state_dict()
    assert all(torch.equal(mine[k], theirs[k]) for k in theirs)
    opt_a = fresh.policy.optimizer.state_dict()["state"]
    opt_b = trained.policy.optimizer.state_dict()["state"]
    assert opt_a.keys() == opt_b.keys() and opt_a
    assert all(torch.equal(opt_a[k]["exp_avg"], opt_b[k]["exp_avg"]) for k in opt_b)

    other = build_model(TrainArgs(**{**fields, "slot_hidden": 4}), venv)
    with pytest.raises(CheckpointError, match=r"other policy settings \(features_extractor_kw"):
        load_training_state(other, tmp_path / "m.zip", "ppo")
