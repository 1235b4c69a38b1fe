"""SpineBench test-file reader (farghea/SpineBench, CC BY-NC 4.0): real files, SI conversion, pass
rules, and broken files that must name the file and the JSON path of the bad field."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from preprocessing.core.errors import LSSInputError
from preprocessing.spinebench.reader import CATEGORIES, parse_pass_rule, read_test, read_tests

#: files per category in the pinned subset (data/reference_manifest.csv)
COUNTS = {"fe_rom_lumbar_fsu": 36, "fe_rom_lumbar_multi": 27, "fe_idp_invitro": 32, "fe_facet": 35,
          "fe_compression_stiffness": 11}


def _good() -> dict:
    return {"id": "fe_idp_invitro.test2000.L4L5_intact", "title": "t", "layer": "outcome",
            "category": "fe_idp_invitro", "subcategory": "intact", "region": "lumbar", "levels": ["L4-L5"],
            "condition": "intact", "quantity": {"name": "IDP", "definition": "d", "unit": "kPa"},
            "source": {"short": "Test 2000", "authors": "A B", "year": 2000, "journal": "J", "doi": "", "n": 5,
                       "sample": "s", "age": "", "sex": "", "height_cm": None, "weight_kg": None},
            "protocol": {"summary": "s", "how_to_simulate": ["Fix L5", "Apply 500 N"], "subject_model": None,
                         "notes": ""},
            "data": [{"x": "compression", "load": "500 N axial", "mean": 400, "sd": 50.5, "min": None,
                      "max": None, "median": None, "n": 5},
                     {"x": "compression", "load": "1000 N axial", "mean": 800.0, "sd": 90.0, "min": None,
                      "max": None, "median": None, "n": 5, "ci95_low": 700.0, "ci95_high": 900}],
            "extraction": {}, "pass_rule": {"template": True, "rule": "|model-mean| <= 1 SD"},
            "combine_group": "g", "tags": ["lumbar"]}


def _write(tmp_path: Path, obj, name="t.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(obj) if not isinstance(obj, str) else obj)
    return p


@pytest.fixture(scope="module")
def spinebench_root(resources) -> Path:
    return resources / "spinebench"


def test_every_test_of_the_five_categories_is_read(spinebench_root):
    tests = read_tests(spinebench_root, CATEGORIES)
    assert len(tests) == sum(COUNTS.values()) == 141
    for c, n in COUNTS.items():
        assert sum(t.category == c for t in tests) == n
    assert len({t.id for t in tests}) == len(tests)
    for t in tests:
        assert t.data and t.source.year > 1900 and t.protocol.how_to_simulate
        for r in t.data:
            assert all(math.isfinite(v) for _, v in r.stats)


def test_real_file_values_are_converted_to_si(spinebench_root):
    path = spinebench_root / "bench/tests/fe_rom_lumbar_fsu/fe_rom_lumbar_fsu.heuer2007a.L4L5_intact.json"
    raw = json.loads(path.read_text())
    t = read_test(path)
    assert t.quantity.unit == "deg" and t.quantity.unit_si == "rad"
    assert t.source.short == "Heuer 2007a" and t.levels == ("L4-L5",) and t.condition == "intact"
    assert len(t.data) == len(raw["data"]) == 20
    for row, r in zip(t.data, raw["data"]):
        assert row.x == r["x"] and row.moment_Nm == r["moment_Nm"]
        assert row.stat("median") == pytest.approx(math.radians(r["median"]), rel=1e-12)
        assert row.stat("mean") is None               # null in the file
    assert t.pass_rule.kind == "range"
    idp = read_test(spinebench_root / "bench/tests/fe_idp_invitro/fe_idp_invitro.heuer2007b.L4L5_intact.json")
    raw = json.loads(Path(idp.path).read_text())
    assert idp.quantity.unit_si == "Pa"
    assert idp.data[0].stat("mean") == pytest.approx(raw["data"][0]["mean"] * 1e6)


def test_good_synthetic_file(tmp_path):
    t = read_test(_write(tmp_path, _good()))
    assert t.id == "fe_idp_invitro.test2000.L4L5_intact" and t.protocol.how_to_simulate == ("Fix L5", "Apply 500 N")
    assert t.data[0].stat("mean") == 400e3 and t.data[0].stat("sd") == pytest.approx(50.5e3)
    assert t.data[1].stat("ci95_lo") == 700e3 and t.data[1].stat("ci95_hi") == 900e3     # aliases
    assert t.pass_rule.kind == "sd" and t.pass_rule.k == 1.0


@pytest.mark.parametrize("edit,location,expected", [
    (lambda o: o["data"][1].pop("mean"), "data[1].mean", "a number or null"),
    (lambda o: o.pop("quantity"), "quantity", "field 'quantity'"),
    (lambda o: o["source"].pop("year"), "source.year", "field 'year'"),
    (lambda o: o.__setitem__("levels", "L4-L5"), "levels", "list"),
    (lambda o: o["data"][0].__setitem__("sd", "1.2"), "data[0].sd", "integer or number"),
    (lambda o: o["protocol"]["how_to_simulate"].__setitem__(1, 3), "protocol.how_to_simulate[1]", "string"),
    (lambda o: o["data"][1].__setitem__("sd", float("nan")), "data[1].sd", "a finite number"),
    (lambda o: o["data"][0].__setitem__("max", float("inf")), "data[0].max", "a finite number"),
    (lambda o: o.__setitem__("data", []), "data", "at least one row"),
])
def test_broken_file_names_file_and_field(tmp_path, edit, location, expected):
    obj = _good()
    edit(obj)
    p = _write(tmp_path, json.dumps(obj))            # json.dumps writes NaN / Infinity literals
    with pytest.raises(LSSInputError) as exc:
        read_test(p)
    msg = str(exc.value)
    assert str(p) in msg and location in msg and expected in msg


def test_invalid_json_names_the_line(tmp_path):
    p = _write(tmp_path, '{"id": "x",\n "levels": [,]}')
    with pytest.raises(LSSInputError, match=r"t\.json, line 2: invalid JSON"):
        read_test(p)


def test_category_must_match_its_folder(tmp_path):
    folder = tmp_path / "bench" / "tests" / "fe_facet"
    folder.mkdir(parents=True)
    _write(folder, _good(), "x.json")                 # category fe_idp_invitro in the fe_facet folder
    with pytest.raises(LSSInputError, match="category 'fe_idp_invitro' in folder 'fe_facet'"):
        read_tests(tmp_path, ("fe_facet",))


@pytest.mark.parametrize("text,kind,attrs", [
    ("|model-mean| <= 1 SD", "sd", {"k": 1.0}),
    ("|model-mean| <= 1 SD with SD = SEM*sqrt(16) (derived)", "sd", {"sd_from_sem": 4.0}),
    ("|model-median| <= 1.5 MAD (~1 SD)", "mad", {"k": 1.5, "centre": "median"}),
    ("min <= model <= max", "range", {}),
    ("q1 <= model <= q3 (PASS), inside min-max (WARN)", "iqr", {}),
    ("ci95_low <= model <= ci95_high", "ci95", {}),
    ("|model-median| <= max(0.03 MPa, 20%); sign of change", "tolerance",
     {"abs_tol": 0.03e6, "rel_tol": 0.2, "centre": "median"}),
    ("|model-median| <= max(0.3 deg, 50% of median)", "tolerance", {"abs_tol": math.radians(0.3), "rel_tol": 0.5}),
    ("|model-value| <= 20% (approximate text values)", "relative", {"k": 0.2, "centre": "value"}),
    ("within factor 2 (indicative only)", "factor", {"k": 2.0}),
    ("model facet force <= reported value + 30% at the given load", "upper", {"k": 0.3}),
    ("optimised path: |change| <= 1 deg; mismatched path: ...", "abs_max", {"abs_tol": math.radians(1.0)}),
    ("NRMSE <= 0.20 vs fitted mean curve", "unparsed", {}),
])
def test_pass_rule_forms(text, kind, attrs):
    r = parse_pass_rule(text, 1.0)
    assert r.kind == kind and r.text == text
    for k, v in attrs.items():
        assert getattr(r, k) == pytest.approx(v) if isinstance(v, float) else getattr(r, k) == v
