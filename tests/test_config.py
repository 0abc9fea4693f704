"""Tests of swarm_env.config: validation messages, make_config overrides and config_defaults()."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import swarm_env
from swarm_env import Relay
from swarm_env.config import (
    CUSTOM_SCENARIO,
    DEFAULT_SCENARIO,
    EnvConfig,
    RewardConfig,
    config_defaults,
    make_config,
    make_reward_config,
)
from swarm_env.links import CONFINED
from swarm_env.scenarios import SCENARIO_NAMES

TRIANGLE = ((0.0, 0.0), (0.8, 0.0), (0.4, 0.6))


def _raises(exc: type[Exception], *fragments: str):
    """pytest.raises whose message must contain every fragment (literally)."""
    return pytest.raises(exc, match="".join(f"(?=.*{re.escape(f)})" for f in fragments))


# -- radii and time step ----------------------------------------------------------------------
@pytest.mark.parametrize(("d1", "d2"), [(1.2, 1.1), (1.1, 1.1)])
def test_d1_not_below_d2_is_rejected(d1: float, d2: float) -> None:
    with _raises(ValueError, "d1", "d2", f"d1={d1!r}", f"d2={d2!r}", "smaller"):
        EnvConfig(d1=d1, d2=d2)


@pytest.mark.parametrize("eta", [0.1, 0.2])
def test_d1_plus_eta_not_below_d2_is_rejected(eta: float) -> None:
    # d1 + eta >= d2 leaves the confinement band outside the sensing disk (Section 3.1).
    with _raises(ValueError, "d1 + eta", f"eta={eta!r}", "d2=1.1"):
        EnvConfig(d1=1.0, d2=1.1, eta=eta)


@pytest.mark.parametrize("eta", [0.0, -0.05])
def test_non_positive_eta_is_rejected(eta: float) -> None:
    with _raises(ValueError, "eta", repr(eta), "> 0"):
        EnvConfig(eta=eta)


@pytest.mark.parametrize("dt", [0.0, -0.01])
def test_non_positive_dt_is_rejected(dt: float) -> None:
    with _raises(ValueError, "dt", repr(dt), "> 0"):
        EnvConfig(dt=dt)


def _largest_accepted_speed(**fields: float) -> float:
    """The largest max_speed (m/s) the step rule accepts, found by bisection on refusals."""
    accepted, refused = EnvConfig(**fields).max_speed, 1e3
    while refused - accepted > 1e-12:
        middle = (accepted + refused) / 2
        try:
            EnvConfig(max_speed=middle, **fields)
        except ValueError:
            refused = middle
        else:
            accepted = middle
    return accepted


@pytest.mark.parametrize("max_speed", [0.59, 0.425])
def test_the_step_rule_counts_the_diagonal_action(max_speed: float) -> None:
    """Issue 22: actions are clipped per component, so a diagonal one has norm sqrt(2) and a link
    changes by 2 sqrt(2) max_speed dt per step: 0.59 m/s (8.3 cm, accepted by a rule written
    with 2 max_speed dt) and 0.425 m/s (6.01 cm) break the 6 cm margin eta - switch_tol."""
    with _raises(ValueError, "2 * sqrt(2) * max_speed * dt", f"max_speed={max_speed!r}",
                 "eta - switch_tol", "enforce_step_rule=False"):
        EnvConfig(max_speed=max_speed)
    assert EnvConfig(max_speed=max_speed, enforce_step_rule=False).max_speed == max_speed
    c = EnvConfig()  # the default step keeps well inside it: 2.83 cm < 6 cm
    assert c.max_link_step < c.eta - c.switch_tol


@pytest.mark.parametrize("direction", [1.0, -1.0], ids=["apart", "together"])
def test_at_the_largest_accepted_speed_a_diagonal_step_keeps_a_confined_link(
    direction: float,
) -> None:
    """A link CONFINED at reset just inside switch_tol of d1, its ends driven diagonally apart
    (or together) at the largest max_speed the rule accepts: one step leaves it inside psi's
    band (d1 - eta, d1 + eta), so it is still CONFINED and not lost."""
    c = EnvConfig()
    speed = _largest_accepted_speed()
    start = c.d1 + direction * 0.99 * c.switch_tol
    corner = start / np.sqrt(2.0)
    env = swarm_env.parallel_env(positions=((0.0, 0.0), (corner, corner)), max_speed=speed)
    env.reset(seed=0)
    assert env.swarm_state.link_phase[0, 0, 0] == CONFINED
    diagonal = direction * np.ones(2, np.float32)
    _, _, _, _, infos = env.step({"robot_0": -diagonal, "robot_1": diagonal})
    q = env.swarm_state.positions[0]
    length = float(np.linalg.norm(q[1] - q[0]))
    assert abs(length - start) == pytest.approx(2 * np.sqrt(2) * speed * c.dt)
    assert c.d1 - c.eta < length < c.d1 + c.eta
    assert env.swarm_state.link_phase[0, 0, 0] == CONFINED
    assert infos["robot_0"]["metric/links_lost"] == 0


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_radius_is_rejected(value: float) -> None:
    with _raises(ValueError, "d2", "finite"):
        EnvConfig(d2=value)


def test_non_numeric_radius_is_rejected() -> None:
    with _raises(TypeError, "d1", "'1.0'", "real number"):
        EnvConfig(d1="1.0")  # type: ignore[arg-type]


# -- integers ---------------------------------------------------------------------------------
@pytest.mark.parametrize("n_agents", [0, -3])
def test_n_agents_below_one_is_rejected(n_agents: int) -> None:
    with _raises(ValueError, "n_agents", repr(n_agents), ">= 1"):
        EnvConfig(scenario="random_cluster", n_agents=n_agents)


@pytest.mark.parametrize("max_neighbors", [0, -1])
def test_max_neighbors_below_one_is_rejected(max_neighbors: int) -> None:
    with _raises(ValueError, "max_neighbors", repr(max_neighbors), ">= 1"):
        EnvConfig(max_neighbors=max_neighbors)


@pytest.mark.parametrize("value", [2.5, True])
def test_non_int_max_neighbors_is_rejected(value: object) -> None:
    with _raises(TypeError, "max_neighbors", repr(value), "int"):
        EnvConfig(max_neighbors=value)  # type: ignore[arg-type]


def test_non_bool_termination_flag_is_rejected() -> None:
    with _raises(TypeError, "terminate_on_collision", "'yes'", "bool"):
        EnvConfig(terminate_on_collision="yes")  # type: ignore[arg-type]


def test_non_bool_barrier_guard_is_rejected() -> None:
    with _raises(TypeError, "barrier_guard", "1", "bool"):
        EnvConfig(barrier_guard=1)  # type: ignore[arg-type]


# -- unknown keys -----------------------------------------------------------------------------
def test_unknown_key_is_named_with_a_suggestion() -> None:
    with _raises(TypeError, "'max_step'", "did you mean 'max_steps'", "valid keys"):
        make_config(max_step=10)


def test_every_unknown_key_is_named() -> None:
    with _raises(TypeError, "'dd2'", "'zzz_not_a_field'", "did you mean 'd2'"):
        make_config(dd2=1.2, zzz_not_a_field=1)


def test_unknown_reward_key_is_named_with_a_suggestion() -> None:
    with _raises(
        TypeError, "'reward.band_linkz'", "did you mean 'reward.band_links'", "team_ratio"
    ):
        make_config(reward={"band_linkz": 1.0})


def test_unknown_reward_key_through_envconfig_is_named() -> None:
    with _raises(TypeError, "'reward.spacng'", "did you mean 'reward.spacing'"):
        EnvConfig(reward={"spacng": 1.0})  # type: ignore[arg-type]


def test_reward_team_ratio_out_of_range_is_rejected() -> None:
    with _raises(ValueError, "team_ratio", "1.5", "[0, 1]"):
        make_reward_config(team_ratio=1.5)


def test_unknown_reward_mode_is_rejected() -> None:
    with _raises(ValueError, "reward.mode", "'potential'", "shaped", "state"):
        RewardConfig(mode="potential")


def test_unknown_observation_kind_is_rejected() -> None:
    with _raises(ValueError, "observation", "'tiny'", "two_hop", "local"):
        EnvConfig(observation="tiny")


def test_reward_weight_must_be_a_number() -> None:
    with _raises(TypeError, "reward.angle", "'big'"):
        RewardConfig(angle="big")  # type: ignore[arg-type]


def test_reward_dict_becomes_reward_config() -> None:
    config = make_config(reward={"angle": 2.0})
    assert isinstance(config.reward, RewardConfig)
    assert config.reward.angle == 2.0
    assert config.reward.spacing == RewardConfig().spacing


# -- scenarios and custom starts --------------------------------------------------------------
def test_unknown_scenario_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="'paper_case_9'") as info:
        EnvConfig(scenario="paper_case_9")
    for name in SCENARIO_NAMES:
        assert name in str(info.value)


def test_default_scenario_is_paper_case_1() -> None:
    assert EnvConfig().scenario == DEFAULT_SCENARIO == "paper_case_1"


def test_positions_make_the_scenario_custom() -> None:
    config = EnvConfig(positions=TRIANGLE)
    assert config.scenario == CUSTOM_SCENARIO
    assert config.positions == TRIANGLE


def test_coincident_positions_name_the_indices() -> None:
    positions = ((0.0, 0.0), (0.5, 0.0), (0.3, 0.3), (0.5, 0.0))
    with _raises(ValueError, "coincident", "(1, 3)"):
        EnvConfig(positions=positions)


def test_positions_with_a_scenario_name_are_rejected() -> None:
    with _raises(ValueError, "positions", "scenario='chain'", "'custom'"):
        EnvConfig(scenario="chain", positions=TRIANGLE)


def test_custom_scenario_without_positions_is_rejected() -> None:
    with _raises(ValueError, "custom", "positions"):
        EnvConfig(scenario="custom")


def test_relays_without_positions_are_rejected() -> None:
    with _raises(ValueError, "relays", "positions"):
        EnvConfig(scenario="chain", relays=(Relay("base", (0.0, 0.0), 2.0),))


def test_n_agents_disagreeing_with_positions_is_rejected() -> None:
    with _raises(ValueError, "n_agents=4", "3 positions"):
        EnvConfig(positions=TRIANGLE, n_agents=4)


# -- make_config and config_defaults ----------------------------------------------------------
def test_make_config_overrides_a_base_and_leaves_it_alone() -> None:
    base = make_config(d2=1.2, max_steps=50)
    derived = make_config(base, max_steps=7, reward={"angle": 0.0})
    assert derived.d2 == 1.2
    assert derived.max_steps == 7
    assert derived.reward.angle == 0.0
    assert base.max_steps == 50
    assert base.reward == RewardConfig()


def test_make_config_override_is_validated() -> None:
    with _raises(ValueError, "d1", "d2"):
        make_config(make_config(), d1=2.0)


def test_make_config_without_overrides_returns_the_base() -> None:
    base = make_config(max_steps=9)
    assert make_config(base) is base


def test_make_config_rejects_a_non_config_base() -> None:
    with _raises(TypeError, "config", "EnvConfig", "dict"):
        make_config({"d2": 1.2})  # type: ignore[arg-type]


def test_make_config_positions_override_a_named_scenario() -> None:
    # The base's normalised scenario ("paper_case_1") must not clash with new positions.
    derived = make_config(make_config(), positions=TRIANGLE)
    assert derived.scenario == CUSTOM_SCENARIO
    assert derived.positions == TRIANGLE


def test_make_config_scenario_override_drops_custom_positions() -> None:
    base = make_config(positions=TRIANGLE, relays=(Relay("base", (-1.0, 0.0), 2.0),))
    derived = make_config(base, scenario="chain")
    assert derived.scenario == "chain"
    assert derived.positions is None
    assert derived.relays is None


def test_config_defaults_lists_every_field() -> None:
    defaults = config_defaults()
    assert set(defaults) == {f.name for f in dataclasses.fields(EnvConfig)}
    assert defaults["reward"] == dataclasses.asdict(RewardConfig())
    assert defaults["d1"] == 1.0
    assert defaults["d2"] == 1.1
    assert defaults["eta"] == 0.08
    assert defaults["scenario"] == DEFAULT_SCENARIO
    assert defaults["terminate_on_collision"] is False
    assert defaults["terminate_on_convergence"] is False


def test_config_defaults_round_trip_through_make_config() -> None:
    assert make_config(**config_defaults()) == EnvConfig()


def test_config_is_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        EnvConfig().d2 = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"d2": 1e200}, "d2 must lie in"),
        ({"max_speed": 1e160}, "max_speed must lie in"),
        ({"max_neighbors": 10**6}, "max_neighbors must be <= 64"),
        ({"max_neighbors": 300}, "max_neighbors must be <= 64"),
        ({"reward": {"band_links": 1e308}}, "reward.band_links must lie in"),
    ],
)
def test_sizes_and_scales_that_would_overflow_are_refused(fields: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_config(**fields)


def test_infos_defaults_to_full() -> None:
    assert EnvConfig().infos == "full"
    assert config_defaults()["infos"] == "full"
    assert make_config(infos="team").infos == "team"
    assert make_config(infos="none").infos == "none"


@pytest.mark.parametrize("value", ["Team", "all", "", None, 0])
def test_unknown_infos_mode_is_named(value: object) -> None:
    with _raises(ValueError, "infos must be one of ('full', 'team', 'none')", repr(value)):
        make_config(infos=value)


def test_failed_agents_defaults_to_leave() -> None:
    assert EnvConfig().failed_agents == "leave"
    assert make_config(failed_agents="masked").failed_agents == "masked"


@pytest.mark.parametrize("value", ["mask", "stay", None])
def test_unknown_failed_agents_mode_is_named(value: object) -> None:
    with _raises(ValueError, "failed_agents must be one of ('leave', 'masked')", repr(value)):
        make_config(failed_agents=value)


# -- issue 22, item 5: coordinates and lengths stay where float64 and float32 resolve them -------
@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"d2": 3.5e38}, "d2 must be at most 1e\\+06 m"),
        ({"d1": 2e6, "d2": 3e6}, "d1 must be at most"),
        ({"positions": ((0.0, 0.0), (1e15, 0.0))}, r"robots \[1\] are at"),
    ],
)
def test_lengths_and_coordinates_are_bounded(fields: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        EnvConfig(**fields)
    with pytest.raises(ValueError, match="Relay 'base': position must lie within"):
        Relay("base", (2e6, 0.0), 1.0)
    with pytest.raises(ValueError, match="range must be a finite distance > 0 m, at most"):
        Relay("base", (0.0, 0.0), 3.5e38)


def test_the_largest_accepted_lengths_keep_the_observation_bounds_finite() -> None:
    import numpy as np

    import swarm_env

    env = swarm_env.parallel_env(d1=5e5, d2=1e6, positions=((0.0, 0.0), (4e5, 0.0)))
    space = env.observation_space(env.possible_agents[0])
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
