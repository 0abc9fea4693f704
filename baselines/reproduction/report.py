"""The text of ``REPRODUCTION.md``: the prose of ``report.md.in`` filled from measured values.

The template (package data beside this module, read with :mod:`importlib.resources`) holds
every sentence of the report as named blocks; this module fills each block's placeholders from
the claims' results, the extended table's rows, the measured choice of d1 and the parameters,
and joins the blocks. No number is typed into the prose: each comes from a run.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from string import Template
from typing import Any

from baselines.reproduction import d1_choice
from baselines.reproduction.d1_choice import D1Choice
from baselines.reproduction.measures import format_seeds
from baselines.reproduction.plan import Plan
from baselines.reproduction.tables import beyond_table, claims_table, extended_table, why_notes
from baselines.reproduction.tolerances import CONFIG
from baselines.reproduction.verdict import VERDICTS, ClaimResult

TEMPLATE = "report.md.in"
"""The report's prose, a package data file of :mod:`baselines.reproduction`."""
_MARKER = re.compile(r"^<!-- ([\w.:-]+) -->$", re.MULTILINE)


@functools.cache
def blocks() -> dict[str, str]:
    """The template's blocks, name -> text with each paragraph folded onto one line.

    Raises:
        FileNotFoundError: the template is missing from the installed package.
    """
    text = resources.files("baselines.reproduction").joinpath(TEMPLATE).read_text("utf-8")
    parts = _MARKER.split(text)[1:]  # the note before the first marker is not report text
    out = {}
    for name, body in zip(parts[::2], parts[1::2], strict=True):
        paragraphs = re.split(r"\n\s*\n", body.strip())
        out[name] = "\n\n".join(" ".join(p.split("\n")) for p in paragraphs)
    return out


def fill(block: str, /, **values: Any) -> str:
    """Block ``block`` with its placeholders filled (every one must be given)."""
    try:
        template = blocks()[block]
    except KeyError:
        raise KeyError(f"the report template has no block {block!r}") from None
    return Template(template).substitute({k: str(v) for k, v in values.items()}).rstrip()


def figure_captions() -> dict[str, str]:
    """Claim id -> caption of its figure (the template's ``caption:`` blocks)."""
    return {
        name.split(":", 1)[1]: text
        for name, text in blocks().items()
        if name.startswith("caption:") and name != "caption:beyond"
    }


def render_report(
    results: Sequence[ClaimResult],
    rows: Sequence[dict[str, Any]],
    *,
    plan: Plan,
    elapsed_s: float,
    params: dict[str, Any],
    d1: D1Choice,
    workers: int = 1,
    on_ray: bool = False,
    source: str | None = None,
    figure: Path | None = None,
) -> str:
    """The text of ``REPRODUCTION.md``: claims, why notes, the choice of d1, beyond table,
    figures, parameters."""
    out = _claims_section(results, plan=plan, elapsed_s=elapsed_s, workers=workers, on_ray=on_ray)
    out.append(_d1_section(d1))
    out += _extended_section(rows, plan=plan, params=params, source=source, figure=figure)
    out.append(_figures_section(results))
    out.append(_parameters_section(params))
    return "\n\n".join(out) + "\n"


def _claims_section(
    results: Sequence[ClaimResult],
    *,
    plan: Plan,
    elapsed_s: float,
    workers: int,
    on_ray: bool = False,
) -> list[str]:
    """The report's title, how it was made, the verdict counts, the claim table, the why notes."""
    counts = {v: sum(r.verdict == v for r in results) for v in VERDICTS}
    quick = plan.label == "quick"
    if on_ray:
        where = "as Ray tasks"
    else:
        where = f"with {workers} worker process{'es' if workers > 1 else ''}"
    out = [fill("title")]
    if quick:
        out.append(fill("quick", agents=", ".join(map(str, plan.ext_agents))))
    out.append(
        fill(
            "intro",
            command="swarm-env reproduce --out DIR" + (" --quick" if quick else ""),
            plan=plan.label,
            elapsed=f"{elapsed_s:.0f}",
            where=where,
            reproduced=counts["reproduced"],
            partial=counts["partial"],
            not_reproduced=counts["not reproduced"],
            claims=len(results),
            claims_table=claims_table(results),
        )
    )
    notes = why_notes(results)
    if notes:
        out.append(fill("why", notes=notes))
    return out


def _d1_section(choice: D1Choice) -> str:
    """Case 2's d1: the measured choice between the default d1 and one that keeps A2-A3 in I(d1)."""
    (d1, _), (alt_d1, alt_eta) = d1_choice.CHOICES
    case, controller = d1_choice.WATCHED_CASE, d1_choice.CASE_CONTROLLER[d1_choice.WATCHED_CASE]
    outside = sorted({r["case"] for r in choice.rows if r["d1"] == alt_d1 and not r["start_in_I"]})
    if outside:
        alt_starts = fill("phrase:some-start-outside-I", cases=", ".join(map(str, outside)))
    else:
        alt_starts = fill("phrase:all-start-in-I")
    alt, default = choice.find(alt_d1, case, controller), choice.find(d1, case, controller)
    link = choice.watched
    if link["fate"] == "confined":
        fate = fill(
            "phrase:fate-confined",
            step=link["confined_step"],
            length=f"{link['confined_length']:.3f}",
        )
    elif link["fate"] == "kept":
        fate = fill("phrase:fate-kept", phase=link["final_phase"])
    else:
        fate = fill("phrase:fate-dropped", steps=", ".join(map(str, link["dropped_steps"])))
    i, j = link["pair"]
    return fill(
        "d1",
        pair=f"A{i + 1}-A{j + 1}",
        start_length=f"{link['start_length']:.3f}",
        d1=d1,
        d2=CONFIG.d2,
        eta_bound=f"{CONFIG.d2 - alt_d1:g}",
        alt_d1=alt_d1,
        alt_eta=alt_eta,
        alt_starts=alt_starts,
        alt_barrier=_barrier_phrase("alt", alt, case),
        default_barrier=_barrier_phrase("default", default, case),
        fate=fate,
        table=d1_choice.table(choice),
    )


def _barrier_phrase(which: str, row: dict[str, Any], case: int) -> str:
    """How a d1-choice run's CONFINED links met psi's barriers, in the template's words."""
    inner = row["inner_margin_mm"] <= row["outer_margin_mm"]
    if row["margin_mm"] < 0:
        return fill(
            f"phrase:{which}-crossed",
            side="inner" if inner else "outer",
            case=case,
            mm=f"{-row['margin_mm']:.1f}",
        )
    return fill(f"phrase:{which}-held", case=case, mm=f"{row['margin_mm']:.1f}")


def _extended_section(
    rows: Sequence[dict[str, Any]],
    *,
    plan: Plan,
    params: dict[str, Any],
    source: str | None = None,
    figure: Path | None = None,
) -> list[str]:
    """The "beyond the paper" section: what the tables measure, the tables, the figure."""
    budget = params["env"]["max_steps"] if plan.ext_max_steps is None else plan.ext_max_steps
    used = sorted({s for r in rows if not r.get("start_filter") for s in r.get("seed_list", ())})
    seeds = format_seeds(used) if used else "no seeds"
    filtered = sorted({s for r in rows if r.get("start_filter") for s in r.get("seed_list", ())})
    if filtered:
        seeds += fill(
            "phrase:filtered-seeds", first=filtered[0], count=len(filtered), last=filtered[-1]
        )
    if source:
        origin = fill("phrase:origin-recorded", source=source)
    else:
        origin = fill("phrase:origin-run")
    out = [
        fill(
            "beyond",
            seeds=seeds,
            budget=budget,
            seconds=f"{budget * params['env']['dt']:g}",
            origin=origin,
            convergence_speed=f"{params['env']['convergence_speed']:g}",
            extended_table=extended_table(rows),
            beyond_table=beyond_table(rows),
        )
    ]
    if figure is not None:
        out.append(fill("figure", caption=fill("caption:beyond"), name=figure.name))
    return out


def _figures_section(results: Sequence[ClaimResult]) -> str:
    """Every drawn figure with its caption, in file-name order."""
    captions = figure_captions()
    drawn = sorted((r.figure.name, r.claim_id, r.claim) for r in results if r.figure is not None)
    figures = [
        fill("figure", caption=captions.get(claim_id, claim), name=name)
        for name, claim_id, claim in drawn
    ]
    return fill("figures", figures="\n\n".join(figures))


def _parameters_section(params: dict[str, Any]) -> str:
    """The env defaults and every reported controller's parameters."""
    env = ", ".join(f"`{k} = {v!r}`" for k, v in params["env"].items())
    controllers = [
        f"* `{name}`: " + (", ".join(f"`{k} = {v}`" for k, v in p.items()) or "none")
        for name, p in params["controllers"].items()
    ]
    return fill("parameters", env=env, controllers="\n".join(controllers))
