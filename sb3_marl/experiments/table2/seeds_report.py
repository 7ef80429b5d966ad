"""The Markdown of ``table2_seeds.md`` (:mod:`~sb3_marl.experiments.table2.seeds` computes the spread)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from sb3_marl.experiments.core.grid import EVAL_SEED, RunSpec
from sb3_marl.experiments.table2.grid import GRID
from sb3_marl.experiments.table2.seeds import PAPER_ROW, SPREAD_METRICS, SeedSpread, collect_spreads
from sb3_marl.experiments.table2.stats import fmt

#: What a setting of the evaluation is called in the notes.
_SETTINGS = {"episodes": "episode counts", "eval_seed": "evaluation seeds", "action": "deterministic actions"}


def row_label(name: str) -> str:
    """:return: how the report names a row: its method and configuration (``MADDPG tuned``)"""
    return f"{GRID[name].label} {GRID[name].config}"


def _seeds(seeds: Sequence[int]) -> str:
    """:return: the seeds, ``a..b`` when they are consecutive (at least three)"""
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}..{seeds[-1]}"
    return ", ".join(str(seed) for seed in seeds)


def _share(share: float, n: int) -> str:
    """:return: ``k/n (p%)``, ``n/a`` without seeds or paper value"""
    if math.isnan(share):
        return "n/a"
    return f"{round(share * n)}/{n} ({100 * share:.0f}%)"


def _paper(spread: SeedSpread, metric: str) -> str:
    paper = spread.paper(metric)
    return "n/a" if paper is None else fmt(paper[0], paper[1], metric)


def _worst(spread: SeedSpread, metric: str) -> str:
    worst = spread.worst(metric)
    return "n/a" if worst is None else f"s{worst.seed}: {worst.values[metric]:.2f}%"


def _text(value: int | str | None) -> str:
    return "?" if value is None or value == "" else str(value)


def summary_line(spread: SeedSpread) -> str:
    """:return: the spread's line of the summary table"""
    n = len(spread.evaluations)
    cells = [spread.scenario, row_label(spread.name), GRID[PAPER_ROW[spread.name]].label, str(n)]
    cells += [fmt(spread.mean(m), spread.std(m), m) for m in SPREAD_METRICS]
    cells += [_worst(spread, m) for m in SPREAD_METRICS]
    cells += [_share(spread.below_paper(m), n) for m in SPREAD_METRICS]
    cells += [_share(spread.below_paper_all(), n)]
    cells += [_paper(spread, m) for m in SPREAD_METRICS]
    return "| " + " | ".join(cells) + " |"


def spread_section(spread: SeedSpread) -> list[str]:
    """:return: the lines of one (row, scenario): a line per seed, the spread and the paper's row, and the notes"""
    n = len(spread.evaluations)
    lines = [
        "",
        f"## {spread.scenario}: {row_label(spread.name)} (`{spread.name}`)",
        "",
        "| seed | MHR | MSR | eval episodes | eval seed | action | agent-steps |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in spread.evaluations:
        values = " | ".join(f"{e.values[m]:.2f}%" for m in SPREAD_METRICS)
        settings = " | ".join(_text(value) for value in (e.episodes, e.eval_seed, e.action, e.timesteps))
        lines.append(f"| {e.seed} | {values} | {settings} |")
    summaries = [
        ("mean ± std", [fmt(spread.mean(m), spread.std(m), m) for m in SPREAD_METRICS]),
        ("worst seed", [_worst(spread, m) for m in SPREAD_METRICS]),
        ("below the paper", [_share(spread.below_paper(m), n) for m in SPREAD_METRICS]),
        (f"paper's {GRID[PAPER_ROW[spread.name]].label}", [_paper(spread, m) for m in SPREAD_METRICS]),
    ]
    for title, cells in summaries:
        lines.append("| " + " | ".join([f"**{title}**", *cells, "", "", "", ""]) + " |")
    notes = [f"Seeds that beat the paper's row (MHR and MSR below its means): {_share(spread.below_paper_all(), n)}."]
    for key, words in _SETTINGS.items():
        counts = spread.counts(key)
        if len(counts) > 1:
            parts = ", ".join(f"{value} (seed{'s' * (len(seeds) > 1)} {_seeds(seeds)})" for value, seeds in counts.items())
            notes.append(f"Evaluated with different {words}: {parts}; the seeds are not on the same episodes.")
    if spread.unevaluated:
        notes.append(f"Seeds whose `result.json` has no final evaluation (left out): {_seeds(spread.unevaluated)}.")
    if spread.without_result:
        notes.append(f"Seeds of the grid without a `result.json` yet: {_seeds(spread.without_result)}.")
    return [*lines, "", *notes]


def render_markdown(
    specs: Sequence[RunSpec],
    finished: Iterable[tuple[RunSpec, Mapping[str, Any]]],
    missing: Sequence[str] = (),
) -> str:
    """
    :param specs: the grid's runs (which seeds were asked for, the table order)
    :param finished: the finished runs and their ``result.json``
    :param missing: rows not run (their ``--algo`` is not registered)
    :return: the ``table2_seeds.md`` text
    """
    spreads = collect_spreads(specs, finished)
    order = {(scenario, name): i for i, (scenario, name) in enumerate((s, n) for s in _scenarios(specs) for n in GRID)}
    keys = sorted(spreads, key=lambda key: order.get(key, len(order)))
    shown = [spreads[key] for key in keys if spreads[key].evaluations or spreads[key].unevaluated]
    evaluated = [e for spread in shown for e in spread.evaluations]
    asked = sorted({spec.seed for spec in specs})
    steps = sorted(e.timesteps for e in evaluated if e.timesteps is not None)
    lines = [
        "# Table 2 over training seeds: the spread of the final evaluation",
        "",
        f"{len(evaluated)} evaluated runs; seeds asked: {_seeds(asked) or 'none'}"
        + (f"; agent-steps per run: {steps[0]}..{steps[-1]}." if steps else "."),
        "Per training seed, the final model's deterministic evaluation on fixed episodes (`final_eval` of the run's "
        f"`result.json`; env copy k seeded *eval seed* + k, {EVAL_SEED} by default), MHR and MSR in %, lower is better. "
        "Under each table: the mean and the sample std over seeds (ddof = 1; none with one seed), the worst seed (the "
        "highest MHR and the highest MSR; ties: the lowest seed) and the share of seeds strictly below the paper's mean, "
        "beside the paper's mean ± std (SPEC 3.1, Table 2). A seed beats the paper's row when its MHR and its MSR are "
        "both below the paper's means. `?`: the result does not record it.",
        "",
        "The paper row of a row (`PAPER_ROW`): the paper's row of the same method (MADDPG tuned against the paper's "
        "MADDPG, DDPG tuned against the paper's DDPG, ...); a method the paper does not have against the paper's MADDPG.",
        "",
        "## Summary",
        "",
        "| At v Df | row | paper row | seeds | MHR | MSR | worst MHR | worst MSR | below paper MHR | below paper MSR "
        "| beat the paper's row | paper MHR | paper MSR |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [summary_line(spread) for spread in shown]
    for spread in shown:
        lines += spread_section(spread)
    notes = ["", "## Notes", ""]
    empty = [spreads[key] for key in keys if not (spreads[key].evaluations or spreads[key].unevaluated)]
    by_row: dict[str, list[str]] = {}
    for spread in empty:
        by_row.setdefault(spread.name, []).append(spread.scenario)
    for name, scenarios in by_row.items():
        notes.append(f"- No result for {row_label(name)} (`{name}`) in {', '.join(scenarios)}.")
    if missing:
        notes.append(f"- Not run (algorithm not registered): {', '.join(row_label(name) for name in missing)}.")
    for name in dict.fromkeys(spread.name for spread in shown):
        notes.append(f"- {row_label(name)} = `--algo {GRID[name].algo}`: {GRID[name].note}.")
    return "\n".join(lines + notes) + "\n"


def _scenarios(specs: Sequence[RunSpec]) -> list[str]:
    """:return: the grid's scenarios in their order of appearance"""
    return list(dict.fromkeys(spec.scenario for spec in specs))
