"""Where the time goes: per-rule sums of Snakemake benchmark tables, and refusal of a file that is not one."""
from __future__ import annotations

import pytest

from analysis.pipeline_time import main, time_by_rule, totals
from preprocessing.core.errors import LSSInputError

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def _bench(path, s, rss, cpu):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(HEADER + f"{s}\t0:00:00\t{rss}\t1\t1\t1\t0\t0\t50\t{cpu}\n")


def test_jobs_of_a_wildcard_rule_are_summed_and_the_totals_follow(tmp_path):
    _bench(tmp_path / "load_case" / "N0_1_TA.tsv", 100.0, 900.0, 80.0)
    _bench(tmp_path / "load_case" / "N0_1_noTA.tsv", 50.0, 950.0, 45.0)
    _bench(tmp_path / "report.tsv", 10.0, 300.0, 9.0)
    t = time_by_rule(tmp_path)
    assert list(t["rule"]) == ["load_case", "report"]
    lc = t.iloc[0]
    assert lc["jobs"] == 2 and lc["wall_s"] == 150.0 and lc["cpu_s"] == 125.0 and lc["max_rss_MB"] == 950.0
    assert t["wall_share"].sum() == pytest.approx(1.0) and lc["wall_share"] == pytest.approx(150 / 160)
    tot = totals(t, 2)
    assert tot == {"jobs": 3, "serial_wall_s": 160.0, "cpu_s": 134.0, "cpu_per_core_s": 67.0}
    out = tmp_path / "time.csv"
    assert main([str(tmp_path), "--csv", str(out)]) == 0 and out.read_text().startswith("rule,jobs,wall_s")


@pytest.mark.parametrize("text, needle", [("", "not a Snakemake benchmark"),
                                          ("a\tb\n1\t2\n", "columns"),
                                          (HEADER + "nan\t0\t1\t1\t1\t1\t0\t0\t50\t1\n", "wall time"),
                                          (HEADER, "rows")])
def test_a_file_that_is_not_a_benchmark_table_is_named(tmp_path, text, needle):
    bad = tmp_path / "calibrate_k.tsv"
    bad.write_text(text)
    with pytest.raises(LSSInputError, match=needle) as exc:
        time_by_rule(tmp_path)
    assert str(bad) in str(exc.value)
    assert main([str(tmp_path)]) == 2


def test_an_empty_folder_is_an_error(tmp_path):
    with pytest.raises(LSSInputError, match="no benchmark files"):
        time_by_rule(tmp_path)
