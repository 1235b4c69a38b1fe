"""The results comparison finds a perturbation above the tolerance, ignores one below it and run times."""
import json

import pandas as pd

from analysis.compare_runs import compare_trees, main


def _tree(root, value, seconds, note="a"):
    root.mkdir()
    pd.DataFrame({"case": ["x", "y"], "flexion_deg": [1.0, value], "seconds": [seconds, 2.0],
                  "note": [note, ""]}).to_csv(root / "rom.csv", index=False)
    (root / "sub").mkdir()
    (root / "sub" / "r.json").write_text(json.dumps({"idp": [0.5, value], "seconds": seconds}))
    return root


def test_identical_within_tolerance_and_run_times_ignored(tmp_path):
    a = _tree(tmp_path / "a", 2.0, 1.0)
    b = _tree(tmp_path / "b", 2.0 * (1 + 1e-12), 99.0)
    lines, diffs = compare_trees(a, b, rtol=1e-9)
    assert diffs == [] and len(lines) == 2 and all(line.startswith("same") for line in lines)
    assert main([str(a), str(b)]) == 0


def test_difference_above_tolerance_is_reported_with_location(tmp_path):
    a = _tree(tmp_path / "a", 2.0, 1.0)
    b = _tree(tmp_path / "b", 2.0 * (1 + 1e-6), 1.0, note="b")
    _, diffs = compare_trees(a, b, rtol=1e-9)
    where = {(d.file, d.where) for d in diffs}
    assert ("rom.csv", "flexion_deg[row 3]") in where
    assert ("rom.csv", "note[row 2]") in where
    assert ("sub/r.json", "$.idp[1]") in where
    worst = max(d.rel for d in diffs if d.where == "flexion_deg[row 3]")
    assert abs(worst - 1e-6 / (1 + 1e-6)) < 1e-9
    _, numeric = compare_trees(a, b, rtol=1e-9, numbers_only=True)
    assert {d.where for d in numeric} == {"flexion_deg[row 3]", "$.idp[1]"}
    assert main([str(a), str(b)]) == 1


def test_file_in_one_tree_only(tmp_path):
    a = _tree(tmp_path / "a", 2.0, 1.0)
    b = _tree(tmp_path / "b", 2.0, 1.0)
    (b / "extra.csv").write_text("x\n1\n")
    lines, diffs = compare_trees(a, b)
    assert any(line.startswith("ONLY  extra.csv") for line in lines) and len(diffs) == 1
