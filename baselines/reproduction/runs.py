"""The memo of rollouts the claims, the figures and the report share.

Runs are deterministic, so sharing one between the claims of a report only saves time. Each
records its link memory (``Rollout.link_phases``: the claims' swarms are small), so a claim can
say what happened to one named link.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import swarm_env
from baselines.protocol import make_controller
from baselines.rollout import Rollout, rollout


@dataclass
class Run:
    """One rollout and its env (read afterwards for static fields only: layout, relays, config)."""

    env: swarm_env.CompactFormationEnv
    result: Rollout


@dataclass
class Runs:
    """Memo of rollouts, keyed by scenario, controller, seed, budget and config overrides."""

    cache: dict[tuple[Any, ...], Run] = field(default_factory=dict)

    def get(
        self,
        scenario: str | None,
        controller: str,
        *,
        seed: int = 0,
        max_steps: int | None = None,
        **config: Any,
    ) -> Run:
        """The rollout of ``controller`` on ``scenario`` (``None``: ``positions=`` in config)."""
        key = (scenario, controller, seed, max_steps, tuple(sorted(config.items())))
        if key not in self.cache:
            kwargs = dict(config) if scenario is None else {"scenario": scenario, **config}
            if max_steps is not None:
                # The env's horizon is the budget: a longer run would be truncated at the
                # default horizon (EnvConfig.max_steps).
                kwargs.setdefault("max_steps", max_steps)
            env = swarm_env.parallel_env(**kwargs)
            result = rollout(
                env,
                make_controller(controller, env),
                seed=seed,
                max_steps=max_steps,
                record_links=True,
            )
            self.cache[key] = Run(env, result)
        return self.cache[key]


def memo(runs: Runs | None) -> Runs:
    """``runs``, or a new memo when a claim is called on its own."""
    return Runs() if runs is None else runs
