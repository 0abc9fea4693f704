"""The paper's reproduction: its claims measured and judged, drawn, and written up as a report.

Modules, lowest first (each imports only those below it; a checked contract in
``pyproject.toml``):

* :mod:`~baselines.reproduction.tolerances`: the env defaults, tolerances, seeds and budgets;
* :mod:`~baselines.reproduction.runs`: the memo of rollouts shared by one report;
  :mod:`~baselines.reproduction.measures`: what a claim reads off a run or a formation;
  :mod:`~baselines.reproduction.verdict`: :class:`ClaimResult` and the verdict rule;
* the claims, one module per section of the paper: :mod:`~baselines.reproduction.section_3`
  (Theorem 3.2), :mod:`~baselines.reproduction.section_4` (Theorems 4.1-4.4, Cases 3 and 4),
  :mod:`~baselines.reproduction.section_6` (Table 1, Case 5) and
  :mod:`~baselines.reproduction.beyond` (robustness and the any-N table, beyond the paper);
* :mod:`~baselines.reproduction.plan` (what a report runs), :mod:`~baselines.reproduction.tables`,
  :mod:`~baselines.reproduction.d1_choice` (Case 2's d1, measured) and
  :mod:`~baselines.reproduction.figures` (Figs. 9-12);
* :mod:`~baselines.reproduction.report`: the prose of ``report.md.in`` filled from the results;
* :mod:`~baselines.reproduction.reproduce`: runs it all and writes the report;
  :mod:`~baselines.reproduction.cli`: ``swarm-env reproduce``.

Importing a claim module loads neither the figures, the report nor matplotlib.
"""
