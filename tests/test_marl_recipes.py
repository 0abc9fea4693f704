"""The README's "Other MARL libraries" recipes, each run with a tiny budget, and training.marl.

Each recipe test takes its code block from README.md (the block whose first line is
``# recipe: <name>``), rewrites its budget constants (N = 4, 50-step episodes, a few thousand
frames) and runs it in a subprocess, so the README cannot drift from what works. They need the
``marl`` extra (BenchMARL: the ``benchmarl`` extra, in its own environment), skip without it and
are marked ``slow``. The import tests run everywhere, without the optional libraries.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
README = REPO_ROOT / "README.md"
RECIPE_TIMEOUT_S = 600
OUTPUT_TAIL = 6_000
"""Characters of a failed recipe's stdout and stderr shown."""
RECIPE_BLOCK = re.compile(r"```python\n# recipe: (?P<name>[\w-]+)\n(?P<code>.*?)```", re.DOTALL)
TINY = {"N_AGENTS": "4", "MAX_STEPS": "50"}
"""Every recipe at N = 4 with 50-step episodes."""
BUDGETS: dict[str, dict[str, str]] = {
    "torchrl": {"TOTAL_FRAMES": "1_000", "FRAMES_PER_BATCH": "500", "EPOCHS": "2"},
    "benchmarl": {"MAX_FRAMES": "2_000", "FRAMES_PER_BATCH": "1_000", "N_ENVS": "2",
                  "MINIBATCH_ITERS": "2"},
    "skrl": {"TIMESTEPS": "1_000", "ROLLOUTS": "100"},
    "agilerl": {"NUM_ENVS": "2", "TOTAL_STEPS": "400", "LEARN_STEP": "100"},
    "supersuit": {"COPIES": "2", "TIMESTEPS": "2_048", "N_STEPS": "128"},
}
"""Each recipe's tiny budget: 1,000-2,000 env steps of N = 4 robots (4,000-8,000 robot steps).
AgileRL's is 400 env steps over 2 copies, two updates (its loop took 120 s for 1,000 here).
SuperSuit's counts robot steps (SB3's sub-envs): 2,048, two PPO updates of 2 copies x 4 robots
x 128 steps."""
TORCHRL_RECIPE_VERSION = "0.13"
"""The TorchRL the recipe is written for (``torchrl.collectors.Collector``)."""
INFOS_KEYWORD = 'infos="none"'
"""Where a test adds env keywords to a recipe: every recipe passes it to its env once."""
MASKED_FAILURES = ', failure_rate=2.0, failed_agents="masked"'
"""Robots fail often (2/s: about one in ten per 0.05 s step) and stay in the agent set."""
MARL_HINT = '".[marl]"'
BENCHMARL_HINT = '".[benchmarl]"'


def hide(monkeypatch: pytest.MonkeyPatch, package: str) -> None:
    """Make ``package`` and its loaded submodules unimportable (None in sys.modules)."""
    for name in [package, *(n for n in sys.modules if n.startswith(f"{package}."))]:
        monkeypatch.setitem(sys.modules, name, None)


def recipe(name: str, **constants: str) -> str:
    """The README's recipe ``name`` with each ``NAME = value`` line given in ``constants``
    replaced (each must be there: a renamed constant fails here, not silently)."""
    blocks = {m["name"]: m["code"] for m in RECIPE_BLOCK.finditer(README.read_text())}
    assert name in blocks, f"README has no '# recipe: {name}' block (has {sorted(blocks)})"
    code = blocks[name]
    for constant, value in constants.items():
        code, count = re.subn(rf"^{constant} = .*$", f"{constant} = {value}", code, flags=re.M)
        assert count == 1, f"recipe {name!r} sets {constant} {count} times, expected once"
    return code


def tiny_recipe(name: str, **constants: str) -> str:
    """The recipe at :data:`TINY` and its :data:`BUDGETS` entry, then ``constants``."""
    return recipe(name, **{**TINY, **BUDGETS[name], **constants})


def run_recipe(tmp_path: Path, name: str, env_kwargs: str = "", **constants: str) -> None:
    """Run the tiny recipe as a script in ``tmp_path`` (its runs/ and logs land there);
    ``env_kwargs`` (``", key=value, ..."``) is appended to the recipe's env keywords."""
    code = tiny_recipe(name, **constants)
    if env_kwargs:
        assert code.count(INFOS_KEYWORD) == 1, f"recipe {name!r} should set {INFOS_KEYWORD} once"
        code = code.replace(INFOS_KEYWORD, INFOS_KEYWORD + env_kwargs)
    script = tmp_path / f"recipe_{name}.py"
    script.write_text(code)
    python_path = os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "PYTHONPATH": python_path, "WANDB_MODE": "disabled"}
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=RECIPE_TIMEOUT_S)
    output = f"{done.stdout[-OUTPUT_TAIL:]}\n{done.stderr[-OUTPUT_TAIL:]}"
    assert done.returncode == 0, f"recipe {name!r} failed:\n{output}"


# -- the recipes --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(BUDGETS))
def test_readme_recipe_compiles_with_its_tiny_budget(name: str) -> None:
    compile(tiny_recipe(name), f"README.md recipe {name}", "exec")


@pytest.mark.slow
@pytest.mark.parametrize("centralised", ["True", "False"], ids=["mappo", "ippo"])
def test_torchrl_ppo_recipe(tmp_path: Path, centralised: str) -> None:
    # TorchRL 0.13's Collector (the marl extra); BenchMARL's environment has TorchRL 0.11.
    pytest.importorskip("torchrl", minversion=TORCHRL_RECIPE_VERSION)
    run_recipe(tmp_path, "torchrl", CENTRALISED_CRITIC=centralised)


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["MappoConfig", "IppoConfig"], ids=["mappo", "ippo"])
def test_benchmarl_recipe(tmp_path: Path, algorithm: str) -> None:
    pytest.importorskip("benchmarl")
    run_recipe(tmp_path, "benchmarl", ALGORITHM=algorithm)


@pytest.mark.slow
def test_skrl_mappo_recipe(tmp_path: Path) -> None:
    pytest.importorskip("skrl")
    run_recipe(tmp_path, "skrl")


@pytest.mark.slow
def test_agilerl_ippo_recipe(tmp_path: Path) -> None:
    pytest.importorskip("agilerl")
    run_recipe(tmp_path, "agilerl")


@pytest.mark.slow
def test_supersuit_sb3_recipe(tmp_path: Path) -> None:
    pytest.importorskip("supersuit")
    pytest.importorskip("stable_baselines3")
    run_recipe(tmp_path, "supersuit")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["skrl", "supersuit"])
def test_fixed_agent_set_recipes_run_with_masked_failures(tmp_path: Path, name: str) -> None:
    # With failed robots leaving env.agents these two fail (README "With robot failures").
    pytest.importorskip(name)
    run_recipe(tmp_path, name, env_kwargs=MASKED_FAILURES)


@pytest.mark.slow
def test_make_torchrl_env_passes_check_env_specs_with_and_without_failures() -> None:
    pytest.importorskip("torchrl")
    from torchrl.envs.utils import check_env_specs

    from training.marl import GROUP, make_torchrl_env

    env = make_torchrl_env(n_agents=4, observation="local", max_steps=20, infos="none", seed=0)
    check_env_specs(env)
    assert env.observation_spec["state"].dtype.is_floating_point
    failing = make_torchrl_env(n_agents=4, observation="local", max_steps=60, infos="none",
                               failure_rate=2.0, seed=0)
    check_env_specs(failing)
    rollout = failing.rollout(60, break_when_any_done=False)
    mask = rollout["next", GROUP, "mask"]
    assert (~mask).any(), "no robot failed at failure_rate=2.0 in 60 steps"
    masked = make_torchrl_env(n_agents=4, observation="local", max_steps=60, infos="none",
                              failure_rate=2.0, failed_agents="masked", seed=0)
    check_env_specs(masked)
    steps = masked.rollout(60, break_when_any_done=False)["next", GROUP]
    assert "mask" not in steps.keys()  # noqa: SIM118 (TensorDict refuses `in` on itself)
    failed = steps["info", "active"] == 0
    assert failed.any()
    assert (steps["observation"][failed] == 0).all()


@pytest.mark.slow
def test_wrapper_throughput_benchmark_writes_its_table(tmp_path: Path) -> None:
    pytest.importorskip("torchrl")
    script = REPO_ROOT / "benchmarks" / "marl_wrappers.py"
    subprocess.run([sys.executable, str(script), "--quick", "--out", str(tmp_path)], check=True,
                   capture_output=True, timeout=RECIPE_TIMEOUT_S)
    table = (tmp_path / "marl_wrappers.md").read_text()
    assert "load average" in table
    for infos in ("full", "team", "none"):
        assert f"| `{infos}` |" in table


# -- without the optional libraries -------------------------------------------------------------
OPTIONAL = ("torchrl", "tensordict", "benchmarl", "skrl", "agilerl", "supersuit")


def loaded_after(imports: str, watched: tuple[str, ...]) -> list[str]:
    """The ``watched`` packages in sys.modules after ``imports`` in a fresh interpreter."""
    code = f"import sys\n{imports}\nprint(' '.join(sorted({set(watched)!r} & set(sys.modules))))"
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True,
                          text=True, check=True)
    return done.stdout.split()


def test_importing_training_marl_loads_no_optional_library() -> None:
    assert loaded_after("import training.marl", ("torch", *OPTIONAL)) == []


def test_the_sb3_path_loads_no_other_marl_library() -> None:
    pytest.importorskip("stable_baselines3")
    imports = "import training.train, training.vec_env, training.evaluate, training.cli"
    assert loaded_after(imports, OPTIONAL) == []


def test_make_torchrl_env_without_torchrl_names_the_extra(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from training.marl import make_torchrl_env

    hide(monkeypatch, "torchrl")
    with pytest.raises(ImportError, match=re.escape(MARL_HINT)):
        make_torchrl_env(n_agents=4)


def test_benchmarl_task_without_benchmarl_names_its_extra(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    hide(monkeypatch, "benchmarl")
    monkeypatch.delitem(sys.modules, "training.benchmarl_task", raising=False)
    with pytest.raises(ImportError, match=re.escape(BENCHMARL_HINT)):
        import training.benchmarl_task  # noqa: F401
