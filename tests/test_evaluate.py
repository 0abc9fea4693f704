"""Evaluation: the ``--seeds`` syntax, the held-out seeds, the JSON report and the tables."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_scoring import T_975_DF1, T_975_DF2

import swarm_env
import training.evaluate as evaluate_module
from baselines.scoring import EPISODE_METRICS
from training.args import (
    REPORT_SEED_BASE,
    REPORT_SEED_COUNT,
    TRAIN_SEED_BASE,
    TrainArgs,
    parse_seeds,
    report_seeds,
)
from training.cli import main as cli_main
from training.evaluate import (
    EvalReport,
    evaluate,
    format_table,
    resolve_seeds,
)


# -- --seeds ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("tokens", "seeds"),
    [
        (["10"], list(range(10))),  # a lone integer is a count: the old behaviour
        (["1"], [0]),
        (["100-119"], list(range(100, 120))),
        (["3", "5", "7"], [3, 5, 7]),
        (["100-104", "200"], [100, 101, 102, 103, 104, 200]),
        (["10-10"], [10]),  # a lone seed is a one-seed range
        (["7", "3"], [7, 3]),  # order is kept
        (["3,5", "8-9"], [3, 5, 8, 9]),
        ("100-102 7", [100, 101, 102, 7]),
    ],
)
def test_parse_seeds_reads_counts_seeds_and_ranges(tokens: Any, seeds: list[int]) -> None:
    assert parse_seeds(tokens) == seeds


@pytest.mark.parametrize(
    ("tokens", "match"),
    [
        (["0"], "count of seeds must be >= 1, got '0'"),
        (["abc"], "'abc' is not a seed or a range"),
        (["3", "x7"], "'x7' is not a seed"),
        (["-5"], "'-5' is not a seed"),
        (["1.5", "2"], "'1.5' is not a seed"),
        (["119-100"], "range '119-100' is empty"),
        (["1-2-3", "4"], "'1-2-3' is not a seed"),
        (["3", "3"], "seeds named more than once: 3"),
        (["1-5", "4"], "seeds named more than once: 4"),
        ([], "got nothing"),
    ],
)
def test_parse_seeds_names_the_bad_value(tokens: list[str], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        parse_seeds(tokens)


@pytest.mark.parametrize(
    ("argv", "named"),
    [(["119-100"], "'119-100'"), (["3", "nope"], "'nope'"), (["0"], "'0'")],
)
def test_cli_seeds_errors_are_argparse_errors_naming_the_value(
    argv: list[str], named: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli_main(["evaluate", "--controller", "zero", "--seeds", *argv])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "argument --seeds" in err and named in err


def test_default_seeds_are_held_out_from_training_and_validation() -> None:
    held_out = resolve_seeds(None)
    assert held_out == report_seeds() == list(range(REPORT_SEED_BASE,
                                                    REPORT_SEED_BASE + REPORT_SEED_COUNT))
    assert len(held_out) >= 20
    args = TrainArgs()
    validation = set(range(args.eval_seed_offset, args.eval_seed_offset + args.eval_seeds))
    assert not validation & set(held_out)
    assert max(held_out) < TRAIN_SEED_BASE and max(validation) < TRAIN_SEED_BASE
    # The count form keeps its old meaning, and is disjoint from both too.
    assert not set(resolve_seeds(10)) & (validation | set(held_out))


def test_resolve_seeds_accepts_every_form_and_rejects_bad_ones() -> None:
    assert resolve_seeds(3) == [0, 1, 2]
    assert resolve_seeds("100-101 5") == [100, 101, 5]
    assert resolve_seeds([9, np.int64(4)]) == [9, 4]
    assert resolve_seeds(range(5, 7)) == [5, 6]
    for bad, match in ((0, ">= 1"), ([], "at least one"), ([1, 1], "more than once"),
                       ([-1], "non-negative"), ([True], "non-negative")):
        with pytest.raises(ValueError, match=match):
            resolve_seeds(bad)  # type: ignore[arg-type]
    with pytest.warns(UserWarning, match="training seeds"):
        resolve_seeds([TRAIN_SEED_BASE + 3])


# -- the report ------------------------------------------------------------------------------------
def _episode(**values: float) -> dict[str, float]:
    base = {m: 0.0 for m in EPISODE_METRICS}
    base.update(values)
    return base


HAND_EPISODES: dict[tuple[str, int], list[dict[str, float]]] = {
    ("zero", 4): [
        _episode(compactness=0.2, converged=1.0, time_to_converge_s=0.0),
        _episode(compactness=0.4, converged=1.0, time_to_converge_s=0.0),
        _episode(compactness=0.6, converged=1.0, time_to_converge_s=0.0),
    ],
    ("random", 4): [
        _episode(compactness=1.0, in_G=1.0, links_lost=1.0, converged=0.0,
                 time_to_converge_s=math.nan, triangle_angle_error_deg=2.0),
        _episode(compactness=2.0, in_G=0.0, links_lost=2.0, converged=1.0,
                 time_to_converge_s=5.0, triangle_angle_error_deg=math.nan),
        _episode(compactness=3.0, in_G=1.0, links_lost=3.0, converged=0.0,
                 time_to_converge_s=math.nan, triangle_angle_error_deg=4.0),
    ],
}
"""Made-up episodes (not physical values) whose means and intervals are known by hand."""


@pytest.fixture
def hand_made_scores(monkeypatch: pytest.MonkeyPatch) -> list[tuple[Any, ...]]:
    """``training.evaluate.score`` replaced by :data:`HAND_EPISODES`; records its calls."""
    calls: list[tuple[Any, ...]] = []

    def fake_score(factory: Any, n_agents: int, seeds: Sequence[int], **kwargs: Any) -> Any:
        spec = next(s for s, f in factories.items() if f is factory)
        calls.append((spec, n_agents, list(seeds)))
        print("a stray line a controller printed")  # must not reach stdout under --json
        episodes = HAND_EPISODES[(spec, n_agents)]
        assert len(episodes) == len(seeds)
        return [dict(e) for e in episodes]

    factories: dict[str, Any] = {}

    def fake_factory(spec: str, *, trust: bool = False) -> Any:
        factories[spec] = lambda env: None  # the CLI builds each cell's controller once
        return factories[spec]

    monkeypatch.setattr(evaluate_module, "score", fake_score)
    monkeypatch.setattr(evaluate_module, "controller_factory", fake_factory)
    return calls


def test_json_output_is_the_whole_report_and_nothing_else(
    hand_made_scores: list[tuple[Any, ...]], capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli_main([
        "evaluate", "--controller", "zero", "--controller", "random", "--n-agents", "4",
        "--seeds", "100-101", "7", "--json", "--no-plot", "--verbose",
    ])
    assert code == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)  # stdout is one JSON document
    assert "a stray line" in captured.err and "zero N=4" in captured.err
    assert hand_made_scores == [("zero", 4, [100, 101, 7]), ("random", 4, [100, 101, 7])]
    assert {"controllers", "n_agents", "seeds", "max_steps", "scenario", "confidence",
            "metrics", "higher_is_better", "summary", "episodes"} <= set(data)
    assert data["controllers"] == ["zero", "random"] and data["n_agents"] == [4]
    assert data["seeds"] == [100, 101, 7] and data["confidence"] == 0.95
    assert data["metrics"] == list(EPISODE_METRICS)
    assert set(data["summary"]["zero"]["4"]) == set(EPISODE_METRICS)
    assert len(data["episodes"]["random"]["4"]) == 3

    zero, rand = data["summary"]["zero"]["4"], data["summary"]["random"]["4"]
    half = T_975_DF2 * 0.2 / math.sqrt(3.0)  # values 0.2, 0.4, 0.6: s = 0.2
    assert zero["compactness"]["mean"] == pytest.approx(0.4)
    assert zero["compactness"]["ci"] == pytest.approx(half, rel=1e-9)
    assert zero["links_lost"] == {"mean": 0.0, "ci": 0.0, "n": 3}
    assert rand["compactness"]["mean"] == pytest.approx(2.0)
    assert rand["compactness"]["ci"] == pytest.approx(T_975_DF2 / math.sqrt(3.0), rel=1e-9)
    assert rand["links_lost"]["mean"] == pytest.approx(2.0)
    assert rand["in_G"]["mean"] == pytest.approx(2.0 / 3.0)
    # Means over the finite values only; a single value has no interval (null in JSON).
    assert rand["time_to_converge_s"] == {"mean": 5.0, "ci": None, "n": 1}
    angle = rand["triangle_angle_error_deg"]
    assert angle["n"] == 2 and angle["mean"] == pytest.approx(3.0)
    assert angle["ci"] == pytest.approx(T_975_DF1, rel=1e-9)  # values 2, 4: s / sqrt(2) = 1
    assert data["episodes"]["random"]["4"][0]["time_to_converge_s"] is None

    report = EvalReport.from_json(data)
    assert report.seeds == [100, 101, 7]
    assert math.isnan(report.summary["random"][4]["time_to_converge_s"]["ci"])
    assert math.isnan(report.episodes["random"][4][1]["triangle_angle_error_deg"])


def test_table_output_and_files(
    hand_made_scores: list[tuple[Any, ...]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval"
    code = cli_main([
        "evaluate", "--controller", "zero", "--controller", "random", "--n-agents", "4",
        "--seeds", "3", "--no-plot", "--out", str(out),
    ])
    assert code == 0
    stdout = capsys.readouterr().out
    assert hand_made_scores[0] == ("zero", 4, [0, 1, 2])  # a count: seeds 0 .. M-1
    assert "| 4 | `random` |" in stdout and "wrote" in stdout
    saved = json.loads((out / "eval.json").read_text())
    assert saved["summary"]["random"]["4"]["compactness"]["mean"] == pytest.approx(2.0)
    note = (out / "eval.md").read_text()
    assert "seeds 0..2 (3 per cell)" in note and "held out" not in note


def test_table_says_how_many_episodes_a_cell_averages(
    hand_made_scores: list[tuple[Any, ...]]
) -> None:
    report = evaluate(["zero", "random"], n_agents=(4,), seeds=3, plot=False)
    table = format_table(report)
    header, _, zero_row, random_row = table.splitlines()
    cols = [c.strip() for c in header.strip("|").split("|")]
    cells = dict(zip(cols, (c.strip() for c in random_row.strip("|").split("|")), strict=True))
    assert cells["time_to_converge_s (s)"] == "5.000 (1/3)"
    assert cells["triangle_angle_error_deg (deg)"].endswith("(2/3)")
    assert cells["compactness"].startswith("2.000 ± ")
    zero_cells = dict(zip(cols, (c.strip() for c in zero_row.strip("|").split("|")), strict=True))
    assert zero_cells["triangle_angle_error_deg (deg)"] == "0.000 ± 0.000"


def test_report_on_the_held_out_seeds_says_so(
    hand_made_scores: list[tuple[Any, ...]], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(evaluate_module, "report_seeds", lambda: [20_000, 20_001, 20_002])
    evaluate(["zero"], n_agents=(4,), out_dir=tmp_path, plot=False)
    assert hand_made_scores == [("zero", 4, [20_000, 20_001, 20_002])]
    assert "seeds 20000..20002 (3 per cell, held out)" in (tmp_path / "eval.md").read_text()


def test_json_cli_end_to_end_with_scripted_controllers(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = cli_main([
        "evaluate", "--controller", "zero", "--controller", "dispersion", "--n-agents", "3",
        "--seeds", "3", "5", "--max-steps", "25", "--json", "--no-plot",
    ])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["seeds"] == [3, 5] and data["max_steps"] == 25
    for spec in ("zero", "dispersion"):
        episodes = data["episodes"][spec]["3"]
        assert len(episodes) == 2 and all(set(e) == set(EPISODE_METRICS) for e in episodes)
        cell = data["summary"][spec]["3"]["compactness"]
        values = [e["compactness"] for e in episodes]
        assert cell["n"] == 2 and cell["mean"] == pytest.approx(np.mean(values))
    # zero never moves: no link lost or dropped, settled from the first step.
    zero = data["summary"]["zero"]["3"]
    assert zero["links_lost"]["mean"] == 0.0 and zero["new_links_dropped"]["mean"] == 0.0
    assert zero["converged"]["mean"] == 1.0


def test_fault_option_reaches_the_env(capsys: pytest.CaptureFixture[str]) -> None:
    # A failure rate high enough that robots fail within 40 steps, and they count.
    code = cli_main([
        "evaluate", "--controller", "zero", "--n-agents", "4", "--seeds", "2", "--max-steps",
        "40", "--json", "--no-plot", "--fault", "failure_rate=5", "--fault",
        "position_noise_std=0.01",
    ])
    assert code == 0
    episodes = json.loads(capsys.readouterr().out)["episodes"]["zero"]["4"]
    assert all(e["failed_agents"] > 0 for e in episodes)


def test_a_checkpoint_on_the_wrong_observation_kind_is_named() -> None:
    shipped = Path(__file__).resolve().parents[1] / "training" / "checkpoints" / "ppo_scratch.zip"
    with pytest.raises(ValueError, match=r"observation='local'.*--env observation="):
        evaluate([f"ppo:{shipped}"], n_agents=(3,), seeds=1, max_steps=2, plot=False,
                 env_overrides={"observation": "local"})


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


def test_parallel_workers_give_the_same_report() -> None:
    kwargs = {"n_agents": (3, 4), "seeds": [5, 6], "max_steps": 30, "plot": False}
    serial = evaluate(["dispersion", "zero"], **kwargs)
    parallel = evaluate(["dispersion", "zero"], workers=2, **kwargs)
    assert parallel.to_json() == serial.to_json()
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        evaluate(["zero"], n_agents=(3,), seeds=[1], workers=0)


def test_reports_merge_cell_by_cell_and_refuse_other_episodes(tmp_path: Path) -> None:
    from training.evaluate import EvalReport, evaluate, merge_reports

    a = evaluate(["zero"], n_agents=[3, 4], seeds=[0, 1], max_steps=5)
    b = evaluate(["random"], n_agents=[3], seeds=[0, 1], max_steps=5)
    c = evaluate(["random"], n_agents=[4], seeds=[0, 1], max_steps=5)
    merged = merge_reports([a, b, c])
    assert merged.controllers == ["zero", "random"] and merged.n_agents == [3, 4]
    assert merged.summary["random"][4] == c.summary["random"][4]
    assert merged.episodes["zero"][3] == a.episodes["zero"][3]
    with pytest.raises(ValueError, match="appears in two reports"):
        merge_reports([a, a])
    with pytest.raises(ValueError, match="cells missing"):
        merge_reports([a, b])
    other = evaluate(["random"], n_agents=[3, 4], seeds=[2, 3], max_steps=5)
    with pytest.raises(ValueError, match="seeds"):
        merge_reports([a, other])
    for k, report in enumerate((a, b, c)):
        (tmp_path / f"{k}.json").write_text(json.dumps(report.to_json()))
    paths = [str(tmp_path / f"{k}.json") for k in range(3)]
    assert cli_main(["evaluate", "--merge", *paths, "--out", str(tmp_path / "m"), "--no-plot"]) == 0
    again = EvalReport.from_json(json.loads((tmp_path / "m" / "eval.json").read_text()))
    assert again.controllers == merged.controllers
    from swarm_env.cli import CommandLineError

    with pytest.raises(CommandLineError, match="no report at"):
        cli_main(["evaluate", "--merge", str(tmp_path / "nope.json"), "--out", str(tmp_path / "x")])


def test_a_checkpoint_trained_without_drawn_radii_acts_under_d2_spread_on_its_own_fields() -> None:
    from baselines.protocol import LeadingFields
    from training.evaluate import controller_factory
    from training.policy import PolicyController

    path = Path(__file__).resolve().parents[1] / "training" / "checkpoints" / "ppo_scratch.zip"
    plain = swarm_env.parallel_env(scenario="random_cluster", n_agents=5)
    spread = swarm_env.parallel_env(scenario="random_cluster", n_agents=5, d2_spread=0.1)
    # nbr_reach (K floats) is appended after every field a default-layout policy reads.
    assert spread.layout.size == plain.layout.size + plain.layout.max_neighbors
    assert spread.layout.base_size == plain.layout.size == plain.layout.base_size
    controller = controller_factory(f"ppo:{path}")(spread)
    assert isinstance(controller, LeadingFields)
    obs, _ = spread.reset(seed=3)
    stacked = np.stack([obs[a] for a in obs])
    direct = PolicyController.load(path).act(stacked[:, : plain.layout.size])
    got = controller(obs)
    assert all(np.array_equal(got[a], direct[i]) for i, a in enumerate(obs))
    # Any other size mismatch is still refused by name.
    with pytest.raises(ValueError, match="reads observations of"):
        controller_factory(f"ppo:{path}")(
            swarm_env.parallel_env(scenario="random_cluster", n_agents=5, max_neighbors=6)
        )
    with pytest.raises(ValueError, match="LeadingFields needs a layout"):
        LeadingFields(PolicyController.load(path), plain.layout)


def test_a_guard_suffix_wraps_the_controller_and_names_its_rows() -> None:
    from baselines.protocol import ReachGuarded
    from training.evaluate import controller_factory, evaluate

    path = Path(__file__).resolve().parents[1] / "training" / "checkpoints" / "ppo_scratch.zip"
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=5)
    guarded = controller_factory(f"ppo:{path}+guard")(env)
    assert isinstance(guarded, ReachGuarded) and guarded.name == f"ppo:{path}+guard"
    report = evaluate(["random", "random+guard"], n_agents=[5], seeds=[4], max_steps=300,
                      plot=False)
    assert report.controllers == ["random", "random+guard"]
    # random is unguarded (the reference of chance): on seed 4 it breaks a link, guarded not.
    assert report.episodes["random"][5][0]["links_lost"] == 1
    assert report.episodes["random+guard"][5][0]["links_lost"] == 0
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        controller_factory("nope+guard")
