"""Speed and scale of swarm_env, side by side with MPE2 and VMAS, in one run.

Usage::

    python benchmarks/run.py                 # the full run (about 20 minutes on 2 cores)
    python benchmarks/run.py --quick         # the CI smoke version (< 30 s)
    python benchmarks/run.py --out DIR       # write results.{md,json} and scaling.png to DIR

A run whose 1-minute load reaches ``report.QUIET_LOAD`` (1.0) at its start or end is marked "not
a quiet run" in its report, and is written to ``results/not_quiet/`` instead of ``results/``
(the table the README quotes) unless ``--allow-load`` is given.

Measures, each with warm-up calls and the median of timed calls (actions are generated before the
timer starts): the ParallelEnv ``step`` (full observations, rewards and per-step metrics in infos),
the batch engine's env-steps/s, one env's step time as N grows with the fitted growth exponent,
peak memory of the largest runs, the dense / k-d tree cross-over of the neighbour tables, and the
peers (MPE2 ``simple_spread_v4``, VMAS ``dispersion`` on CPU, random actions) when importable
(``pip install -e ".[bench]"``).

This script is the command line only: :mod:`measure` holds the plan and the measurements,
:mod:`report` turns their ``results.json`` into ``results.md`` and ``scaling.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from measure import RESULTS_DIR, full_plan, log, quick_plan, run
from report import QUIET_LOAD, is_quiet, markdown, plot

NOT_QUIET_DIR = RESULTS_DIR / "not_quiet"
"""Where a run above the quiet load goes instead of the published results (``RESULTS_DIR``)."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="tiny sizes and budgets: the CI smoke test (< 30 s)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR,
                        help=f"output folder (default {RESULTS_DIR})")
    parser.add_argument("--no-peers", action="store_true", help="skip MPE2 and VMAS")
    parser.add_argument("--from-json", type=Path, default=None,
                        help="re-render results.md and scaling.png from a results.json, no run")
    parser.add_argument("--allow-load", action="store_true",
                        help=f"write into {RESULTS_DIR.name}/ even when the 1-minute load reached "
                             f"{QUIET_LOAD:g} (the report still marks the run as not quiet)")
    args = parser.parse_args(argv)
    if args.from_json is not None:
        results = json.loads(args.from_json.read_text())
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "results.md").write_text(markdown(results))
        plot(results, args.out / "scaling.png")
        return 0
    plan = quick_plan() if args.quick else full_plan()
    if args.no_peers:
        plan.mpe2_ns, plan.vmas_ns = (), ()
        plan.notes.append("peers skipped (--no-peers)")
    if args.quick:
        plan.notes.append("quick run: tiny sizes and budgets, not for reporting")
    results = run(plan)
    if not is_quiet(results) and args.out.resolve() == RESULTS_DIR and not args.allow_load:
        # The published table must stay comparable: a loaded run goes beside it, marked.
        log(f"load reached {QUIET_LOAD:g}: writing to {NOT_QUIET_DIR}, not {RESULTS_DIR} "
            "(rerun on a quiet machine, or pass --allow-load)")
        args.out = NOT_QUIET_DIR
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    report = markdown(results)
    (args.out / "results.md").write_text(report)
    if not plot(results, args.out / "scaling.png"):
        log("matplotlib missing: no scaling.png")
    print()
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
