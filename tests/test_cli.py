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
