"""The ``swarm-env`` command line: ``info`` and the main job ``run``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm_env.cli import main


def test_info_lists_every_scenario_and_default(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "paper_case_1" in out["scenarios"] and "random_cluster" in out["scenarios"]
    assert out["defaults"]["d1"] == 1.0 and out["defaults"]["d2"] == 1.1


def test_run_case_3_ends_equilateral_and_writes_figure_and_gif(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    figure, gif = tmp_path / "case3.png", tmp_path / "case3.gif"
    code = main(
        [
            "run",
            "--scenario",
            "paper_case_3",
            "--controller",
            "sequential",
            "--json",
            "--figure",
            str(figure),
            "--gif",
            str(gif),
            "--gif-frames",
            "4",
        ]
    )
    assert code == 0
    final = json.loads(capsys.readouterr().out)
    # Theorem 4.3: the chain closes into one in-band triangle, all three robots in it: G(d1, d2),
    # with all a(3) = 3 unit-distance pairs.
    assert final["band_triangles"] == final["complete_triplets"] == 1
    assert final["in_G"] == 1.0 and final["fraction_in_band_triangle"] == 1.0
    assert final["compactness"] == 1.0
    assert final["links_lost"] == 0 and final["new_links_dropped"] == 0
    assert final["converged_step"] is not None
    assert figure.stat().st_size > 0 and gif.stat().st_size > 0


def test_run_accepts_config_fields(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "run",
            "--scenario",
            "chain",
            "--n-agents",
            "4",
            "--max-steps",
            "5",
            "--json",
            "--figure",
            "none",
            "--controller",
            "zero",
        ]
    )
    assert code == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 5


def test_run_takes_env_overrides_like_evaluate(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--scenario", "chain", "--n-agents", "4", "--json", "--figure", "none",
            "--controller", "zero", "--env", "protect=connectivity", "max_steps=5"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["steps"] == 5
    assert (report["components"], report["relays_reachable"], report["connectivity_lost"]) == (
        1, 1.0, 0
    )


def test_run_table_speaks_the_paper_measures(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "--scenario", "paper_case_3", "--figure", "none"])
    assert code == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(line for line in lines if line.startswith("| stage |"))
    cells = [c.strip() for c in header.strip("|").split("|")]
    for column in (
        "compactness",
        "in G",
        "in band triangle",
        "triangle angle error (deg)",
        "links lost (protected)",
        "new links dropped",
    ):
        assert column in cells, cells
    rows = [line for line in lines if line.startswith("| ")][1:]
    final = dict(zip(cells, (c.strip() for c in rows[-1].strip("|").split("|")), strict=True))
    assert final["stage"] == "final" and final["in G"] == "1" and final["compactness"] == "1"


def test_run_rejects_an_unknown_controller() -> None:
    with pytest.raises(SystemExit):
        main(["run", "--controller", "nope"])


# -- bad values: one line, exit 2, before any run ------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["run", "--scenario", "random_cluster", "--n-agents", "-3"], "n_agents"),
        (["run", "--max-steps", "0"], "max_steps"),
        (["run", "--d2", "nan"], "d2"),
        (["run", "--gif-frames", "0", "--gif", "x.gif"], "--gif-frames"),
        (["run", "--figure", "/proc/no/such/folder/f.png"], "--figure"),
        (["run", "--controller", "sequential", "--observation", "local"], "two_hop"),
        (["run", "--env", "protect=link", "--figure", "none"], "protect"),
        (["run", "--env", "d3=1.0", "--figure", "none"], "d3"),
        (["run", "--env", "d1", "--figure", "none"], "'d1'"),
        (["run", "--env", "n_agents=5", "--figure", "none"], "--n-agents"),
        (["reproduce", "--out", "r", "--workers", "0"], "--workers"),
        (["evaluate", "--controller", "ppo:missing.zip"], "missing.zip"),
        (["evaluate", "--n-agents", "0"], "n_agents"),
        (["evaluate", "--env", "d3=1.0"], "d3"),
        (["evaluate", "--fault", "noise=0.1"], "noise"),
        (["evaluate", "--fault", "message_loss=2"], "message_loss"),
        (["train", "--total-timesteps", "0"], "total_timesteps"),
    ],
)
def test_a_bad_value_is_one_line_and_exit_2(
    argv: list[str], named: str, capsys: pytest.CaptureFixture[str], tmp_path, monkeypatch
) -> None:
    from swarm_env.cli import USAGE_EXIT_CODE, main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == USAGE_EXIT_CODE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"swarm-env {argv[0]}: error: ") and named in err[0], err
    assert not list(tmp_path.rglob("*.png")) and not (tmp_path / "r").exists()


def test_the_traceback_is_there_on_request(monkeypatch) -> None:
    from swarm_env.cli import TRACEBACK_ENV, CommandLineError, main

    monkeypatch.setenv(TRACEBACK_ENV, "1")
    with pytest.raises(CommandLineError, match="max_steps"):
        main(["run", "--max-steps", "0"])


# -- issue 22: every case below printed a traceback (exit 1) or failed after the run -------------
SHIPPED_ZIP = Path(__file__).resolve().parents[1] / "training" / "checkpoints" / "ppo_scratch.zip"
TINY_EVAL = ["--seeds", "1", "--n-agents", "4", "--max-steps", "2", "--no-plot"]


def _bad_inputs(folder: Path) -> None:
    """The damaged files the cases below name, in ``folder``."""
    import zipfile

    data = SHIPPED_ZIP.read_bytes()
    (folder / "truncated.zip").write_bytes(data[: len(data) // 2])
    (folder / "corrupt.zip").write_bytes(b"not a zip")
    with zipfile.ZipFile(SHIPPED_ZIP) as src, zipfile.ZipFile(folder / "damaged.zip", "w") as out:
        for name in src.namelist():
            out.writestr(name, b"\x80\x02garbage" if name == "policy.pth" else src.read(name))
    (folder / "rllib").mkdir()
    (folder / "rllib" / "module_state.pkl").write_bytes(b"\x80\x04garbage")
    (folder / "bad.jsonl").write_text('{"scenario": "chain"\n')
    (folder / "figures").mkdir()


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["evaluate", "--controller", f"ppo:{SHIPPED_ZIP}", "--env", "observation=local",
          *TINY_EVAL], "observation='local'"),
        (["evaluate", "--controller", f"ppo:{SHIPPED_ZIP}", "--env", "max_neighbors=6",
          *TINY_EVAL], "max_neighbors=6"),
        (["evaluate", "--controller", f"sac:{SHIPPED_ZIP}", *TINY_EVAL], "not a sac one"),
        (["evaluate", "--controller", "ppo:truncated.zip", *TINY_EVAL], "truncated.zip"),
        (["evaluate", "--controller", "ppo:corrupt.zip", *TINY_EVAL], "corrupt.zip"),
        (["evaluate", "--controller", "ppo:damaged.zip", *TINY_EVAL], "policy.pth"),
        (["evaluate", "--controller", "rllib:rllib", *TINY_EVAL], "rllib"),
        (["evaluate", "--controller", "rllib:rllib", "--trust-checkpoint", *TINY_EVAL], "rllib"),
        (["evaluate", "--controller", "zero", "--scenario", "star", "--n-agents", "2",
          "--seeds", "1", "--max-steps", "2", "--no-plot"], "star needs n_agents >= 4"),
        (["evaluate", "--controller", "zero", "--scenario", "paper_case_1", "--n-agents", "7",
          "--seeds", "1", "--max-steps", "2", "--no-plot"], "paper_case_1 has exactly 4"),
        (["evaluate", "--controller", "sequential", "--env", "observation=local", *TINY_EVAL],
         "two-hop"),
        (["evaluate", "--controller", "zero", "--env", "d1", *TINY_EVAL], "'d1'"),
        (["evaluate", "--controller", "zero", "--env", "n_agents=5", *TINY_EVAL], "--n-agents"),
        (["evaluate", "--controller", f"ppo:{SHIPPED_ZIP}", "--threads", "-1", *TINY_EVAL],
         "--threads"),
        (["run", "--seed", "-1", "--figure", "none"], "--seed"),
        (["run", "--figure", "figures/"], "is a folder"),
        (["run", "--figure", "figures"], "is a folder"),
        (["run", "--figure", "x.xyz"], "'xyz'"),
        (["run", "--figure", "none", "--gif", "x.png"], "--gif"),
        (["reproduce", "--out", "r", "--quick", "--beyond", "bad.jsonl"], "bad.jsonl"),
        (["train", "--bc", "--bc-expert", "nope", "--out-dir", "r"], "bc_expert"),
        (["train", "--resume", "corrupt.zip", "--out-dir", "r"], "corrupt.zip"),
        (["train", "--resume", "damaged.zip", "--out-dir", "r"], "policy.pth"),
    ],
)
def test_each_bad_input_of_issue_22_is_one_line_and_exit_2_before_any_work(
    argv: list[str], named: str, capsys: pytest.CaptureFixture[str], tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from swarm_env.cli import USAGE_EXIT_CODE

    _bad_inputs(tmp_path)
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(argv) == USAGE_EXIT_CODE
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"swarm-env {argv[0]}: error: ") and named in err[0], err
    # Refused before the run: no table, no figure, no report folder.
    assert not captured.out and not list(tmp_path.rglob("*.png"))
    assert not (tmp_path / "r").exists() and not (tmp_path / "runs").exists()


def test_run_writes_the_gif_without_the_figure(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = main(["run", "--scenario", "paper_case_3", "--figure", "none", "--gif", "out/x.gif",
                 "--gif-frames", "3", "--max-steps", "40"])
    assert code == 0
    assert (tmp_path / "out" / "x.gif").stat().st_size > 0
    assert not list(tmp_path.rglob("*.png")) and not (tmp_path / "runs").exists()
