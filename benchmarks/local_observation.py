"""The batch engine with the compact ``local`` observation (96 floats) vs VMAS, in one run.

Supplements ``benchmarks/run.py`` (which times the default ``two_hop`` observation, 1144 floats):
at B = 8192 the two-hop step is bound by writing its observation, so this measures what the
compact observation gives against the same peer, in the same process. Usage::

    python benchmarks/local_observation.py [--out benchmarks/results/local_observation.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import measure as bench  # noqa: E402

from swarm_env.vector import BatchEnv  # noqa: E402

BATCH = 8192
NS = (4, 20)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path,
                        default=bench.RESULTS_DIR / "local_observation.json")
    args = parser.parse_args(argv)
    budget = bench.FULL
    rows = []
    for n in NS:
        steps = bench.calls_needed(budget)
        engine = BatchEnv(BATCH, scenario=bench.SCENARIO, n_agents=n, max_steps=steps + 1,
                          observation="local")
        engine.reset(seed=bench.SEED)
        action = np.random.default_rng(bench.SEED).uniform(-1.0, 1.0, (2, BATCH, n, 2))
        out = np.empty((BATCH, n, engine.layout.size), np.float32)
        fresh, _ = bench.median_seconds(lambda t, e=engine, a=action: e.step(a[t % 2]), budget)
        into, _ = bench.median_seconds(
            lambda t, e=engine, a=action, o=out: e.step(a[t % 2], out=o), budget
        )
        vmas = bench.bench_vmas(n, BATCH, budget)
        rows.append({"n": n, "batch": BATCH, "local_seconds": fresh,
                     "local_buffer_seconds": into, "vmas_seconds": vmas["seconds"],
                     "ratio": vmas["seconds"] / fresh})
        print(rows[-1], flush=True)
    args.out.write_text(json.dumps({"machine": bench.machine(), "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
