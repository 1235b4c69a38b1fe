"""Scoring of SpineBench rows (farghea/SpineBench, bench/SCHEMA.md pass rules) on synthetic numbers
with known outcomes, and the scorecard / summary contract."""
from __future__ import annotations

import math

import pytest

from analysis.spinebench import SCORECARD_COLUMNS, not_applicable_reasons, score, scorecard, summary_by_category
from preprocessing.spinebench.reader import (DataRow, PassRule, Protocol, Quantity, Source, SpineBenchTest,
                                             parse_pass_rule)
from sim.studies.spinebench import Measurement

DEG = math.pi / 180.0


def rule(text: str, factor: float = 1.0) -> PassRule:
    return parse_pass_rule(text, factor)


@pytest.mark.parametrize("model,stats,text,ok,nd", [
    (6.0, {"mean": 5.0, "sd": 1.0}, "|model-mean| <= 1 SD", True, 1.0),              # on the boundary
    (6.5, {"mean": 5.0, "sd": 1.0}, "|model-mean| <= 1 SD", False, 1.5),
    (3.0, {"mean": 5.0, "sd": 1.0}, "|model-mean| <= 2 SD", True, -1.0),
    (7.0, {"mean": 5.0, "sem": 0.5}, "|model-mean| <= 1 SD with SD = SEM*sqrt(16)", True, 1.0),
    (4.0, {"min": 2.0, "max": 4.0}, "|model-mean| <= 1 SD (mean+/-SD) or min <= model <= max (ranges)", True, 1.0),
    (3.0, {"min": 2.0, "max": 4.0, "median": 3.5}, "min <= model <= max", True, 0.0),
    (1.9, {"min": 2.0, "max": 4.0}, "min <= model <= max", False, -1.1),
    (5.0, {"median": 4.0, "mad": 1.0}, "|model-median| <= 1.5 MAD (~1 SD)", True, 1.0 / 1.5),
    (2.0, {"q1": 2.5, "q3": 3.5}, "q1 <= model <= q3 (PASS), inside min-max (WARN)", False, -2.0),
    (0.9, {"ci95_lo": 0.5, "ci95_hi": 1.0}, "ci95_lo <= model <= ci95_hi (PASS)", True, 0.6),
    (1.2, {"mean": 1.0}, "within factor 2 (indicative only)", True, math.log(1.2) / math.log(2.0)),
    (2.5, {"mean": 1.0}, "within factor 2 (indicative only)", False, math.log(2.5) / math.log(2.0)),
    (120.0, {"mean": 100.0}, "model facet force <= reported value + 30% at the given load", True, 120.0 / 130.0),
    (300.0, {"mean": 262.0}, "within ±25% of 262 kPa (no SD available)", True, 38.0 / 65.5),
    (0.5 * DEG, {"mean": 0.7 * DEG, "sd": 0.9 * DEG}, "optimised path: |change| <= 1 deg; ...", True, 0.5),
    (-1.5 * DEG, {"mean": 0.7 * DEG}, "optimised path: |change| <= 1 deg; ...", False, -1.5),
])
def test_rules_on_known_numbers(model, stats, text, ok, nd):
    p, z, n, problem = score(model, stats, rule(text))
    assert problem == "" and p is ok
    assert n == pytest.approx(nd)
    if "mean" in stats and "sd" in stats:
        assert z == pytest.approx((model - stats["mean"]) / stats["sd"])


def test_tolerance_rule_uses_the_larger_of_absolute_and_relative():
    r = rule("|model-median| <= max(0.03 MPa, 20%)", 1e6)
    assert score(0.20e6, {"median": 0.10e6}, r)[:1] == (False,)        # tol = 0.03 MPa (20 % = 0.02)
    assert score(0.12e6, {"median": 0.10e6}, r)[2] == pytest.approx(0.02 / 0.03)
    assert score(1.15e6, {"median": 1.0e6}, r)[2] == pytest.approx(0.15 / 0.20)   # tol = 20 % = 0.2 MPa


def test_missing_statistics_and_unknown_rules_are_not_scored():
    for stats, text in (({"median": 1.0}, "|model-mean| <= 1 SD"), ({"mean": 1.0}, "min <= model <= max"),
                        ({"mean": 1.0, "sd": 0.1}, "NRMSE <= 0.20 vs fitted mean curve")):
        ok, z, nd, problem = score(1.0, stats, rule(text))
        assert ok is None and math.isnan(nd) and problem
    assert score(math.nan, {"mean": 1.0, "sd": 1.0}, rule("|model-mean| <= 1 SD"))[0] is None


def _test(tid: str, category: str, rows, text="|model-mean| <= 1 SD") -> SpineBenchTest:
    return SpineBenchTest(f"{tid}.json", tid, "t", category, "", "lumbar", ("L4-L5",), "intact",
                          Quantity("ROM", "", "deg", "rad", DEG), Source("Author 2000", "A", 2000, "J", "", 5, ""),
                          Protocol("", ("Fix L5",), ""), tuple(DataRow(i, "flexion", "7.5 Nm", None, None, 5, None,
                                                                        tuple(st.items())) for i, st in enumerate(rows)),
                          rule(text, DEG), "", ())


def _measurement(t: SpineBenchTest, row: int, applicable=True, reason="") -> Measurement:
    return Measurement(t.id, t.category, t.source.short, row, "rotation", "L4-L5", "7.5 Nm", "deg", DEG,
                       t.data[row].stats, applicable, reason, "one-sided rotation")


def test_scorecard_and_summary_counts():
    a = _test("c1.a", "c1", [{"mean": 5 * DEG, "sd": 1 * DEG}, {"mean": 8 * DEG, "sd": 1 * DEG}])
    b = _test("c1.b", "c1", [{"mean": 5 * DEG, "sd": 1 * DEG}])
    c = _test("c2.c", "c2", [{"mean": 5 * DEG, "sd": 1 * DEG}])
    ms = [_measurement(a, 0), _measurement(a, 1), _measurement(b, 0), _measurement(c, 0, False, "neutral zone")]
    values = {("c1.a", 0): (5.5 * DEG, ""), ("c1.a", 1): (5.5 * DEG, ""), ("c1.b", 0): (math.nan, "did not converge")}
    card = scorecard(ms, [a, b, c], values)
    assert tuple(card.columns) == SCORECARD_COLUMNS
    assert card["model_value"].iloc[0] == pytest.approx(5.5) and card["reference_mean"].iloc[1] == pytest.approx(8.0)
    assert card["z_score"].iloc[0] == pytest.approx(0.5) and card["z_score"].iloc[1] == pytest.approx(-2.5)
    assert list(card["pass"]) == [True, False, False, ""]
    assert card["reason"].iloc[2] == "did not converge" and card["applicable"].iloc[2]
    s = summary_by_category(card).set_index("category")
    assert s.loc["c1", ["tests", "tests_applicable", "tests_passed", "rows", "rows_applicable", "rows_passed"]].tolist() \
        == [2, 2, 0, 3, 3, 1]
    assert s.loc["c2", "rows_applicable"] == 0 and math.isnan(s.loc["c2", "rows_pass_fraction"])
    na = not_applicable_reasons(card)
    assert na[["test_id", "reason", "rows"]].values.tolist() == [["c2.c", "neutral zone", 1]]
