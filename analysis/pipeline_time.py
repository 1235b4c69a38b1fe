"""Where the time of a pipeline run goes: the Snakemake benchmark files (``benchmarks/**/*.tsv``, one per job,
written by each rule's ``benchmark:`` directive) summed per rule.

    python -m analysis.pipeline_time benchmarks [--cores 2] [--csv out.csv]

Prints one row per rule (jobs, wall time summed over its jobs, CPU time, the largest resident memory of a
job, share of the total wall time) and the totals: the serial wall time (every job one after the other) and
the CPU time divided by the cores, a lower bound of the wall time on that many cores. A benchmark file that
is not a Snakemake benchmark table is an error naming the file.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path

#: columns of a Snakemake benchmark table used here (s: wall seconds, max_rss: MB, cpu_time: s)
BENCHMARK_COLUMNS = ("s", "max_rss", "cpu_time")


def rule_of(path: Path, root: Path) -> str:
    """The rule of a benchmark file: ``benchmarks/<rule>.tsv`` or ``benchmarks/<rule>/<wildcards>.tsv``."""
    rel = path.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def read_benchmark(path: Path) -> pd.DataFrame:
    """One Snakemake benchmark table (one row per repeat; columns ``s, h:m:s, max_rss, ..., cpu_time``)."""
    try:
        df = pd.read_csv(path, sep="\t", na_values=["-", "NA"])
    except (pd.errors.EmptyDataError, pd.errors.ParserError) as exc:
        raise LSSInputError(path, f"not a Snakemake benchmark table ({exc})") from None
    missing = [c for c in BENCHMARK_COLUMNS if c not in df.columns]
    if missing or df.empty:
        raise LSSInputError(path, "not a Snakemake benchmark table", location=f"columns {missing}" if missing else "rows",
                            expected="a header 's  h:m:s  max_rss ... cpu_time' and one row per repeat")
    bad = df[list(BENCHMARK_COLUMNS)].apply(pd.to_numeric, errors="coerce")
    if bad["s"].isna().any() or (bad["s"] < 0).any():
        raise LSSInputError(path, "wall time s missing, not a number or negative", location="column s", line=2)
    return bad


def time_by_rule(root: Path) -> pd.DataFrame:
    """One row per rule: ``rule, jobs, wall_s, cpu_s, max_rss_MB, wall_share`` (largest wall time first)."""
    root = Path(root)
    files = sorted(root.rglob("*.tsv"))
    if not files:
        raise LSSInputError(root, "no benchmark files (*.tsv)", expected="the benchmarks/ folder of a pipeline run")
    rows = []
    for f in files:
        b = read_benchmark(f).iloc[0]          # the first repeat (the pipeline runs each job once)
        rows.append({"rule": rule_of(f, root), "wall_s": float(b["s"]),
                     "cpu_s": float(b["cpu_time"]) if pd.notna(b["cpu_time"]) else 0.0,
                     "max_rss_MB": float(b["max_rss"]) if pd.notna(b["max_rss"]) else float("nan")})
    df = pd.DataFrame(rows)
    out = (df.groupby("rule").agg(jobs=("wall_s", "size"), wall_s=("wall_s", "sum"), cpu_s=("cpu_s", "sum"),
                                  max_rss_MB=("max_rss_MB", "max")).reset_index())
    out["wall_share"] = out["wall_s"] / out["wall_s"].sum()
    return out.sort_values(["wall_s", "rule"], ascending=[False, True]).reset_index(drop=True)


def totals(table: pd.DataFrame, cores: int) -> dict:
    """Serial wall time [s] and the CPU time per core [s] (a lower bound of the wall time on ``cores``)."""
    if cores < 1:
        raise ValueError("cores must be >= 1")
    return {"jobs": int(table["jobs"].sum()), "serial_wall_s": float(table["wall_s"].sum()),
            "cpu_s": float(table["cpu_s"].sum()), "cpu_per_core_s": float(table["cpu_s"].sum()) / cores}


def markdown(table: pd.DataFrame, tot: dict, cores: int) -> str:
    lines = ["| rule | jobs | wall [min] | CPU [min] | max RSS [MB] | share of wall |", "|---|---|---|---|---|---|"]
    for r in table.itertuples():
        lines.append(f"| {r.rule} | {r.jobs} | {r.wall_s / 60:.1f} | {r.cpu_s / 60:.1f} | {r.max_rss_MB:.0f} | "
                     f"{100 * r.wall_share:.1f} % |")
    lines.append(f"| **total** | {tot['jobs']} | {tot['serial_wall_s'] / 60:.1f} (serial) | {tot['cpu_s'] / 60:.1f} "
                 f"({tot['cpu_per_core_s'] / 60:.1f} per core on {cores}) | | |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path, help="the benchmarks/ folder of a pipeline run")
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--csv", type=Path, help="also write the per-rule table here")
    a = ap.parse_args(argv)
    try:
        table = time_by_rule(a.root)
    except LSSInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(markdown(table, totals(table, a.cores), a.cores))
    if a.csv:
        with atomic_path(a.csv) as tmp:
            table.to_csv(tmp, index=False, float_format="%.6g")
    return 0


if __name__ == "__main__":
    sys.exit(main())
