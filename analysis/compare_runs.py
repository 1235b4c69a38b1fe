"""Compare the numeric outputs of two results trees (regression check between two runs or code versions).

Every CSV and JSON file present in both trees is compared: numeric columns / values to a relative tolerance
(``|a - b| <= rtol * max(|a|, |b|) + atol``), everything else exactly. Run-time bookkeeping that legitimately
differs between runs (wall times, iteration timings, host facts) is skipped by name.

    python -m analysis.compare_runs results_before results_after --rtol 1e-9

Prints one line per file (``same`` / ``DIFF`` with the worst relative deviation and where it is) and exits
non-zero when a file differs or exists in one tree only. ``--numbers-only`` ignores text (e.g. provenance
notes that were reworded).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

# Keys/columns that record run time or the machine, not results.
VOLATILE_PARTS = ("seconds", "elapsed", "timestamp", "wall", "rss", "memory", "hostname")
VOLATILE_NAMES = {"time", "time_s", "date", "host", "cpu_time", "python", "version", "source",
                  "qp_s", "qp_s_total", "step_s", "step_s_mean"}      # the load cases' per-step timings


def _volatile(name: str) -> bool:
    low = name.lower()
    return low in VOLATILE_NAMES or any(v in low for v in VOLATILE_PARTS)


@dataclass(frozen=True)
class Difference:
    file: str
    where: str
    a: object
    b: object
    rel: float


def _rel(a: float, b: float) -> float:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 else abs(a - b)


def _compare_json(a, b, where: str, rtol: float, atol: float, out: list, file: str,
                  numbers_only: bool = False) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if _volatile(str(k)):
                continue
            if k not in a or k not in b:
                out.append(Difference(file, f"{where}.{k}", a.get(k, "<missing>"), b.get(k, "<missing>"), math.inf))
                continue
            _compare_json(a[k], b[k], f"{where}.{k}", rtol, atol, out, file, numbers_only)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(Difference(file, f"{where}[len]", len(a), len(b), math.inf))
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _compare_json(x, y, f"{where}[{i}]", rtol, atol, out, file, numbers_only)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        r = _rel(float(a), float(b))
        if abs(float(a) - float(b)) > rtol * max(abs(float(a)), abs(float(b))) + atol:
            out.append(Difference(file, where, a, b, r))
    elif a != b and not numbers_only:
        out.append(Difference(file, where, a, b, math.inf))


def _compare_csv(pa: Path, pb: Path, rtol: float, atol: float, file: str, numbers_only: bool = False
                 ) -> list[Difference]:
    da, db = pd.read_csv(pa, keep_default_na=False, na_values=[""]), pd.read_csv(pb, keep_default_na=False, na_values=[""])
    out: list[Difference] = []
    if list(da.columns) != list(db.columns):
        return [Difference(file, "columns", list(da.columns), list(db.columns), math.inf)]
    if len(da) != len(db):
        return [Difference(file, "rows", len(da), len(db), math.inf)]
    for col in da.columns:
        if _volatile(col):
            continue
        x, y = da[col], db[col]
        if pd.api.types.is_numeric_dtype(x) and pd.api.types.is_numeric_dtype(y):
            xa, ya = x.to_numpy(float), y.to_numpy(float)
            both_nan = np.isnan(xa) & np.isnan(ya)
            bad = ~both_nan & ~(np.abs(xa - ya) <= rtol * np.maximum(np.abs(xa), np.abs(ya)) + atol)
            if bad.any():
                scale = np.maximum(np.abs(xa), np.abs(ya))
                rel = np.where(scale > 0, np.abs(xa - ya) / np.where(scale > 0, scale, 1.0), np.abs(xa - ya))
                rel = np.where(bad, np.nan_to_num(rel, nan=np.inf), 0.0)
                i = int(np.argmax(rel))
                out.append(Difference(file, f"{col}[row {i + 2}]", xa[i], ya[i], float(rel[i])))
        elif not numbers_only:
            neq = (x.fillna("").astype(str) != y.fillna("").astype(str)).to_numpy()
            if neq.any():
                i = int(np.argmax(neq))
                out.append(Difference(file, f"{col}[row {i + 2}]", x.iloc[i], y.iloc[i], math.inf))
    return out


def compare_trees(a: Path, b: Path, rtol: float = 1e-9, atol: float = 0.0, numbers_only: bool = False
                  ) -> tuple[list[str], list[Difference]]:
    """Return (report lines, differences) for every CSV/JSON file under ``a`` and ``b``."""
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.suffix in (".csv", ".json") and p.is_file()}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.suffix in (".csv", ".json") and p.is_file()}
    lines: list[str] = []
    diffs: list[Difference] = []
    for rel in sorted(files_a | files_b):
        name = str(rel)
        if rel not in files_a or rel not in files_b:
            lines.append(f"ONLY  {name} (in {'first' if rel in files_a else 'second'} tree only)")
            diffs.append(Difference(name, "file", rel in files_a, rel in files_b, math.inf))
            continue
        if rel.suffix == ".csv":
            d = _compare_csv(a / rel, b / rel, rtol, atol, name, numbers_only)
        else:
            d = []
            _compare_json(json.loads((a / rel).read_text()), json.loads((b / rel).read_text()), "$", rtol, atol,
                          d, name, numbers_only)
        if d:
            worst = max(d, key=lambda x: x.rel)
            lines.append(f"DIFF  {name}: {len(d)} difference(s); worst {worst.where}: {worst.a!r} vs {worst.b!r} "
                         f"(rel {worst.rel:.3g})")
        else:
            lines.append(f"same  {name}")
        diffs.extend(d)
    return lines, diffs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first", type=Path)
    ap.add_argument("second", type=Path)
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--atol", type=float, default=0.0)
    ap.add_argument("--numbers-only", action="store_true",
                    help="compare numbers only (text such as provenance notes may differ)")
    args = ap.parse_args(argv)
    for p in (args.first, args.second):
        if not p.is_dir():
            ap.error(f"{p}: not a folder")
    lines, diffs = compare_trees(args.first, args.second, args.rtol, args.atol, args.numbers_only)
    print("\n".join(lines))
    n_files = len(lines)
    n_bad = sum(1 for line in lines if not line.startswith("same"))
    print(f"{n_files - n_bad} of {n_files} files identical to rtol {args.rtol:g}, atol {args.atol:g}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
