"""The performance report's pure helpers: its table and the text it generates from the figures
(the timings themselves are never asserted)."""

from __future__ import annotations

import pytest

from tests.imports import bench_module

report = bench_module("performance_report")


def test_markdown_table_escapes_cells() -> None:
    text = report.markdown_table(["a", "b"], [["x|y", "1\n2"]])
    assert text.splitlines() == ["| a | b |", "|---|---|", "| x\\|y | 1 2 |"]


@pytest.mark.parametrize(("op", "figure", "met", "short"), [
    (">=", 0.25, False, 2.0), (">=", 0.5, True, 1.0), ("<=", 4.0, False, 2.0),
    ("<", 1.0, True, 0.5), ("<", 2.0, False, 1.0),
])
def test_target(op: str, figure: float, met: bool, short: float) -> None:
    target = report.Target(op, 0.5 if op == ">=" else 2.0, "")
    assert target.met(figure) is met
    assert target.shortfall(figure) == pytest.approx(short)


def test_summary_counts_rows_from_their_figures() -> None:
    rows = [
        report.Row("a", "m", figure=0.1, figure_text="0.1", target=report.Target(">=", 0.5, "t")),
        report.Row("b", "m", figure=1.0, figure_text="1.0", target=report.Target("<=", 2.0, "t")),
        report.Row("c", error="boom"),
    ]
    text = "\n".join(report.summary(rows, cores=2))
    assert text.startswith("1 of 2 measured rows meet the issue's target; 1 row(s) not measured")
    assert "- a (m): 0.1 against t, 5× short" in text
    assert [r.result for r in rows] == ["miss", "pass", "not measured"]
    assert report.smaller_note("n", 3, 3) == []
