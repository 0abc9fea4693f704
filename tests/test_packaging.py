"""Packaging checks: pyproject metadata, the pygame-ce rule, the install path and lazy imports."""

from __future__ import annotations

import fnmatch
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 only
    tomllib = pytest.importorskip("tomli")

REPO_ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = REPO_ROOT / "pyproject.toml"
README = REPO_ROOT / "README.md"
CI_SCRIPT = REPO_ROOT / ".ci" / "run"

DIST_NAME = "swarm-env"
EXPECTED_EXTRAS = {"render", "train", "bench", "dev", "ray", "marl", "benchmarl"}
CONSOLE_SCRIPT = "swarm-env"
CONSOLE_TARGET = "swarm_env.cli:main"
# The README and .ci/run must run exactly these, so a green CI means the documented path works.
INSTALL_COMMAND = 'pip install "torch==2.13.0" -e ".[dev]"'
TEST_COMMAND = 'python -m pytest -m "not slow" -q'
PINNED_TORCH = "2.13.0"
# Heavy optional modules that `import swarm_env` must never load (docs/architecture.md).
HEAVY_MODULES = ("torch", "matplotlib")
SUBPROCESS_TIMEOUT_S = 120
OPTIONAL_ONLY = frozenset(
    {"torch", "stable-baselines3", "tensorboard", "matplotlib", "imageio", "vmas", "mpe2", "ray"}
)


@pytest.fixture(scope="module")
def pyproject() -> dict[str, Any]:
    with PYPROJECT.open("rb") as fh:
        return tomllib.load(fh)


def _all_requirements(pyproject: dict[str, Any]) -> list[tuple[str, Requirement]]:
    """Every requirement the project declares, tagged with where it is declared."""
    project = pyproject["project"]
    found = [("build-system", Requirement(r)) for r in pyproject["build-system"]["requires"]]
    found += [("dependencies", Requirement(r)) for r in project["dependencies"]]
    for extra, reqs in project["optional-dependencies"].items():
        found += [(f"extra {extra!r}", Requirement(r)) for r in reqs]
    return found


def _names(reqs: list[str]) -> set[str]:
    return {canonicalize_name(Requirement(r).name) for r in reqs}


def test_pyproject_declares_name_version_and_python(pyproject: dict[str, Any]) -> None:
    project = pyproject["project"]
    assert project["name"] == DIST_NAME
    assert project["version"] == "0.1.0"
    assert project["requires-python"] == ">=3.10"
    assert pyproject["build-system"]["build-backend"] == "setuptools.build_meta"


def test_core_dependencies_exclude_optional_stacks(pyproject: dict[str, Any]) -> None:
    core = _names(pyproject["project"]["dependencies"])
    assert {"numpy", "scipy", "gymnasium", "pettingzoo"} <= core
    # `pip install swarm-env` must stay light: learning, plotting and benchmark stacks are extras.
    assert core.isdisjoint(OPTIONAL_ONLY), core & OPTIONAL_ONLY


def test_extras_are_declared(pyproject: dict[str, Any]) -> None:
    extras = pyproject["project"]["optional-dependencies"]
    assert set(extras) == EXPECTED_EXTRAS
    assert _names(extras["render"]) == {"matplotlib", "imageio"}
    assert _names(extras["train"]) == {"stable-baselines3", "torch", "tqdm", "tensorboard"}
    assert _names(extras["bench"]) == {"vmas", "mpe2", "pygame-ce"}
    assert {"pytest", "hypothesis", "ruff"} <= _names(extras["dev"])


def test_ray_extra_pins_rllib_and_pulls_train(pyproject: dict[str, Any]) -> None:
    ray = [Requirement(r) for r in pyproject["project"]["optional-dependencies"]["ray"]]
    (rllib,) = [r for r in ray if canonicalize_name(r.name) == "ray"]
    # An exact pin: ray[rllib] pins gymnasium, and the README says which one this extra gets.
    assert rllib.extras == {"rllib"} and str(rllib.specifier) == "==2.60.0", rllib
    (self_ref,) = [r for r in ray if canonicalize_name(r.name) == DIST_NAME]
    assert "train" in self_ref.extras


def test_marl_extras_pin_versions_that_install_together(pyproject: dict[str, Any]) -> None:
    # Read from the wheels' metadata (pyproject.toml's comments): agilerl 2.58 pins
    # tensordict==0.13.0, which torchrl 0.13.x accepts; benchmarl 1.5.2 needs torchrl<0.12.
    extras = pyproject["project"]["optional-dependencies"]

    def by_name(extra: str) -> dict[str, Requirement]:
        return {canonicalize_name(Requirement(r).name): Requirement(r) for r in extras[extra]}

    marl = by_name("marl")
    assert str(marl["torchrl"].specifier) == "==0.13.3"
    assert str(marl["tensordict"].specifier) == "==0.13.0"
    assert {"skrl", "agilerl", "peft", "supersuit"} <= set(marl)
    benchmarl = by_name("benchmarl")
    assert str(benchmarl["benchmarl"].specifier) == "==1.5.2"
    assert benchmarl["torchrl"].specifier.contains("0.11.1")
    assert not benchmarl["torchrl"].specifier.contains("0.12.0")


def test_dev_extra_pulls_render_and_train(pyproject: dict[str, Any]) -> None:
    dev = [Requirement(r) for r in pyproject["project"]["optional-dependencies"]["dev"]]
    self_refs = [r for r in dev if canonicalize_name(r.name) == DIST_NAME]
    assert len(self_refs) == 1, f"dev should reference {DIST_NAME}[...] once, got {self_refs}"
    assert {"render", "train"} <= self_refs[0].extras


def test_torch_range_admits_the_pinned_install(pyproject: dict[str, Any]) -> None:
    train = [Requirement(r) for r in pyproject["project"]["optional-dependencies"]["train"]]
    (torch_req,) = [r for r in train if r.name == "torch"]
    assert torch_req.specifier.contains(PINNED_TORCH), torch_req


def test_console_script(pyproject: dict[str, Any]) -> None:
    assert pyproject["project"]["scripts"] == {CONSOLE_SCRIPT: CONSOLE_TARGET}


def test_pygame_is_never_a_dependency(pyproject: dict[str, Any]) -> None:
    # pygame and pygame-ce both install the `pygame` module and overwrite each other.
    offenders = [
        (where, str(req))
        for where, req in _all_requirements(pyproject)
        if canonicalize_name(req.name) == "pygame"
    ]
    assert offenders == []
    assert any(
        canonicalize_name(req.name) == "pygame-ce" for _, req in _all_requirements(pyproject)
    )


@pytest.mark.parametrize(
    ("package", "included"),
    [
        ("swarm_env", True),
        ("swarm_env.sub", True),
        ("baselines", True),
        ("training.sb3", True),
        ("tests", False),
        ("benchmarks", False),
        ("docs", False),
        ("swarm_env_extra", False),
    ],
)
def test_package_discovery_patterns(
    pyproject: dict[str, Any], package: str, included: bool
) -> None:
    patterns = pyproject["tool"]["setuptools"]["packages"]["find"]["include"]
    assert any(fnmatch.fnmatchcase(package, p) for p in patterns) is included


def test_pytest_markers_declared(pyproject: dict[str, Any]) -> None:
    markers = pyproject["tool"]["pytest"]["ini_options"]["markers"]
    assert {m.split(":", 1)[0].strip() for m in markers} >= {"slow", "paper", "smoke"}


@pytest.mark.parametrize("path", [README, CI_SCRIPT], ids=lambda p: p.name)
def test_documented_commands_match_ci(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    assert INSTALL_COMMAND in text, f"{path.name} lacks the install command {INSTALL_COMMAND!r}"
    assert TEST_COMMAND in text, f"{path.name} lacks the test command {TEST_COMMAND!r}"


def test_ci_tests_the_ray_extra_on_its_own_gymnasium() -> None:
    # The main pass runs on the newest gymnasium; the ray extra pins gymnasium 1.2.2, so CI adds
    # it afterwards and runs the Ray tests (and the gymnasium-facing ones) there too.
    text = CI_SCRIPT.read_text(encoding="utf-8")
    main_pass = text.index(INSTALL_COMMAND)
    ray_pass = text.index('-e ".[dev,ray]"')
    assert main_pass < ray_pass
    assert "tests/test_ray.py" in text[ray_pass:]


def _run_python(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT_S,
        check=False,
    )


def test_import_does_not_load_heavy_modules() -> None:
    result = _run_python(
        "import sys, swarm_env\n"
        f"loaded = [m for m in {HEAVY_MODULES!r} if m in sys.modules]\n"
        "assert not loaded, f'import swarm_env loaded {loaded}'\n"
    )
    assert result.returncode == 0, result.stderr


def test_console_script_target_is_callable() -> None:
    module, func = CONSOLE_TARGET.split(":")
    result = _run_python(f"import {module}\nassert callable({module}.{func})\n")
    assert result.returncode == 0, result.stderr
