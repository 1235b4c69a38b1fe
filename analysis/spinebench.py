"""SpineBench scorecard (farghea/SpineBench, CC BY-NC 4.0): every mapped measurement scored by its
test's own pass rule (``bench/SCHEMA.md``), with the z-score and the normalised difference.

* ``z_score`` = (model − mean) / SD when the row gives a mean and an SD (or an SEM with the rule's
  ``SD = SEM*sqrt(n)``); empty otherwise.
* ``normalised_difference`` = (model − centre) / allowed deviation of the rule (|·| ≤ 1 ⇔ pass for
  the symmetric rules): k·SD, k·MAD, half the range (min–max, q1–q3, CI), the tolerance
  max(absolute, relative·|centre|), log(model/centre)/log(factor) for ``within factor f``.
* A row whose statistics do not include what its rule needs, or whose rule has no recognised form,
  is reported as not applicable with that reason (nothing is scored against a guessed criterion).

Values in the scorecard are in the test's own unit (``unit``); the computations are in SI.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from preprocessing.spinebench.reader import PassRule

SCORECARD_COLUMNS = ("test_id", "category", "source", "quantity", "level", "load", "unit", "model_value",
                     "reference_mean", "reference_sd", "reference_min", "reference_max", "pass", "z_score",
                     "applicable", "reason", "normalised_difference", "reference_median", "rule", "definition", "row")
SUMMARY_COLUMNS = ("category", "tests", "tests_applicable", "tests_passed", "rows", "rows_applicable",
                   "rows_passed", "rows_pass_fraction", "median_abs_normalised_difference")


def score(model: float, stats: dict, rule: PassRule) -> tuple[bool | None, float, float, str]:
    """(pass, z-score, normalised difference, problem) of a model value against one reference row (SI)."""
    mean, sd, med = stats.get("mean"), stats.get("sd"), stats.get("median")
    if sd is None and rule.sd_from_sem and stats.get("sem") is not None:
        sd = stats["sem"] * rule.sd_from_sem
    z = (model - mean) / sd if mean is not None and sd else math.nan
    if not math.isfinite(model):
        return None, math.nan, math.nan, "no model value"

    def band(lo, hi, what):
        if lo is None or hi is None:
            return None, z, math.nan, f"pass rule needs {what}, not given in the row"
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        nd = (model - mid) / half if half > 0 else (0.0 if model == mid else math.copysign(math.inf, model - mid))
        return bool(lo <= model <= hi), z, nd, ""

    def centre(kind):
        if kind == "median":
            return med
        if kind == "mean":
            return mean
        return mean if mean is not None else med

    k = rule.kind
    if k == "sd":
        if mean is not None and sd:
            nd = (model - mean) / (rule.k * sd)
            return bool(abs(nd) <= 1.0), z, nd, ""
        if "range" in rule.centre:
            return band(stats.get("min"), stats.get("max"), "mean ± SD or min–max")
        return None, z, math.nan, "pass rule needs mean and SD, not given in the row"
    if k == "mad":
        c, mad = centre(rule.centre), stats.get("mad")
        if c is None or not mad:
            return None, z, math.nan, "pass rule needs median and MAD, not given in the row"
        nd = (model - c) / (rule.k * mad)
        return bool(abs(nd) <= 1.0), z, nd, ""
    if k == "range":
        return band(stats.get("min"), stats.get("max"), "min and max")
    if k == "iqr":
        return band(stats.get("q1"), stats.get("q3"), "q1 and q3")
    if k == "ci95":
        return band(stats.get("ci95_lo"), stats.get("ci95_hi"), "a 95 % CI")
    if k in ("tolerance", "relative", "factor", "upper"):
        c = centre(rule.centre)
        if c is None:
            return None, z, math.nan, f"pass rule needs the {rule.centre}, not given in the row"
        if k == "factor":
            if c <= 0 or model <= 0:
                return False, z, math.nan, "" if c > 0 else "within-factor rule needs a positive reference"
            nd = math.log(model / c) / math.log(rule.k)
            return bool(abs(nd) <= 1.0), z, nd, ""
        if k == "upper":
            lim = c * (1.0 + rule.k)
            return bool(model <= lim), z, model / lim if lim else math.nan, ""
        tol = max(rule.abs_tol, rule.rel_tol * abs(c)) if k == "tolerance" else rule.k * abs(c)
        if tol <= 0:
            return None, z, math.nan, "pass rule tolerance is zero for this reference"
        nd = (model - c) / tol
        return bool(abs(nd) <= 1.0), z, nd, ""
    if k == "abs_max":
        nd = model / rule.abs_tol
        return bool(abs(nd) <= 1.0), z, nd, ""
    return None, z, math.nan, f"pass rule not machine-checkable: {rule.text!r}"


def scorecard(measurements, tests, values: dict) -> pd.DataFrame:
    """One scorecard row per measurement. ``values``: (test id, row) -> (model value SI, problem)."""
    by_id = {t.id: t for t in tests}
    rows = []
    for m in measurements:
        t = by_id[m.test_id]
        row = t.data[m.row]
        f = m.factor
        st = dict(m.stats)

        def edge(v):
            return math.nan if v is None or not math.isfinite(v) else v / f
        model, problem = values.get((m.test_id, m.row), (math.nan, "")) if m.applicable else (math.nan, "")
        ok, z, nd, why = (None, math.nan, math.nan, "")
        applicable, reason = m.applicable, m.reason
        if applicable:
            if problem:
                ok, reason = False, problem                      # mapped but the simulation failed: fail
            else:
                ok, z, nd, why = score(model, st, t.pass_rule)
                if ok is None:
                    applicable, reason = False, why
        rows.append({"test_id": m.test_id, "category": m.category, "source": t.source.short,
                     "quantity": f"{t.quantity.name}: {row.x}", "level": m.level, "load": m.load, "unit": m.unit,
                     "model_value": edge(model), "reference_mean": edge(st.get("mean")),
                     "reference_sd": edge(st.get("sd")), "reference_min": edge(st.get("min")),
                     "reference_max": edge(st.get("max")),
                     "pass": "" if ok is None else bool(ok), "z_score": z, "applicable": bool(applicable),
                     "reason": reason, "normalised_difference": nd, "reference_median": edge(st.get("median")),
                     "rule": t.pass_rule.text, "definition": m.definition, "row": m.row})
    return pd.DataFrame(rows, columns=list(SCORECARD_COLUMNS))


def summary_by_category(card: pd.DataFrame, categories=None) -> pd.DataFrame:
    """Passed / applicable per category, for rows and for tests (a test passes when all its applicable rows pass)."""
    cats = list(categories) if categories is not None else sorted(card["category"].unique())
    out = []
    for c in cats:
        d = card[card["category"] == c]
        app = d[d["applicable"]]
        passed = app["pass"].astype(str) == "True"
        per_test = app.assign(ok=passed).groupby("test_id")["ok"].all()
        nd = np.abs(app["normalised_difference"].astype(float))
        nd = nd[np.isfinite(nd)]
        out.append({"category": c, "tests": int(d["test_id"].nunique()), "tests_applicable": int(len(per_test)),
                    "tests_passed": int(per_test.sum()), "rows": int(len(d)), "rows_applicable": int(len(app)),
                    "rows_passed": int(passed.sum()),
                    "rows_pass_fraction": float(passed.mean()) if len(app) else math.nan,
                    "median_abs_normalised_difference": float(np.median(nd)) if len(nd) else math.nan})
    return pd.DataFrame(out, columns=list(SUMMARY_COLUMNS))


def not_applicable_reasons(card: pd.DataFrame) -> pd.DataFrame:
    """Tests judged not applicable (no applicable row) with their reasons and row counts."""
    per = card.groupby("test_id")["applicable"].any()
    na = card[card["test_id"].isin(per[~per].index)]
    g = na.groupby(["category", "test_id", "reason"]).size().reset_index(name="rows")
    return g.sort_values(["category", "test_id"]).reset_index(drop=True)
