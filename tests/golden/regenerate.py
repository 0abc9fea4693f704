"""Regenerate tests/golden/regression.json: ``python tests/golden/regenerate.py``.

Run it only when a behaviour change is intended, and say so in the commit message.
"""

import json

import numpy as np

import swarm_env
from baselines import make_controller, rollout

out = {}
env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
env.reset(seed=3)
out["random_cluster_7_seed_3_start"] = env.swarm_state.positions[0].tolist()

env = swarm_env.parallel_env(scenario="paper_case_2")
obs, _ = env.reset(seed=0)
rng = np.random.default_rng(0)
total = np.zeros(env.n_agents)
for _ in range(50):
    actions = {a: rng.uniform(-1, 1, 2) for a in env.agents}
    obs, rew, term, trunc, infos = env.step(actions)
    total += [rew[a] for a in env.possible_agents]
out["case_2_random_actions"] = {
    "return": total.tolist(),
    "positions": env.swarm_state.positions[0].tolist(),
    "obs_robot_0_sum": float(np.sum(obs["robot_0"], dtype=np.float64)),
    "metrics": {k: v for k, v in env.metrics().items()},
}

env = swarm_env.parallel_env(scenario="paper_case_3")
r = rollout(
    env, make_controller("sequential", env), seed=0, max_steps=300, stop_when_converged=False
)
out["case_3_sequential_300"] = {
    "positions": r.final_positions.tolist(),
    "dispersion_step": r.dispersion_step,
}
with open("tests/golden/regression.json", "w") as f:
    json.dump(out, f, indent=1)
