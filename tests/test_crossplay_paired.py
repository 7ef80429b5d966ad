"""``crossplay.md``'s paired comparison of learned against rule attackers facing the same final defenders."""

from __future__ import annotations

import pytest
from scipy import stats

from sb3_marl.experiments.table3.crossplay import own_minus_rule, render_markdown


def seed_row(own: float, rule: float) -> dict[str, dict[str, float]]:
    return {"def_vs_own": {"MHR": own, "MSR": 0.5, "MAR": 1.0}, "def_vs_rule": {"MHR": rule, "MSR": 0.5, "MAR": 1.0}}


def test_own_minus_rule_is_the_paired_difference_with_its_t_test() -> None:
    """Per-seed differences in percentage points, their mean ± std, and scipy's paired p over the seeds."""
    own, rule = [0.053, 0.061, 0.049], [0.040, 0.045, 0.041]
    cell, p = own_minus_rule([seed_row(o, r) for o, r in zip(own, rule, strict=True)])
    assert cell.startswith("+1.23 ± ") and cell.endswith(" pp")
    assert float(p) == pytest.approx(stats.ttest_rel(own, rule).pvalue, rel=1e-2)
    one_cell, one_p = own_minus_rule([seed_row(0.02, 0.05)])
    assert one_cell == "-3.00 pp" and one_p == "n/a"  # one seed: no test
    assert own_minus_rule([{"def_vs_rule": {"MHR": 0.1}}]) == ("n/a", "n/a")  # no own pairing


def test_crossplay_table_has_the_paired_columns() -> None:
    table = {("maddpg_tuned", "5v3", s): seed_row(0.1 + 0.01 * s, 0.05) for s in range(3)}
    text = render_markdown(table, episodes=10)
    assert "| paper MSR | MHR own - rule | p (paired) |" in text
    row = next(line for line in text.splitlines() if line.startswith("| 5v3 |"))
    assert "+6.00 ± 1.00 pp" in row and row.count("|") == text.splitlines()[6].count("|")
