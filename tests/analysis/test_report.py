"""The PDF report: typesetting (wrapped tables that fit the page, numbering, number formats) and content
(stage status, one-page summary with the deviations computed from the inputs, sections by subject, the
load-case and calibration sections, the appendix of machine-readable files), written atomically."""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import RendererAgg
from matplotlib.font_manager import FontProperties
from PIL import Image
from pypdf import PdfReader

from analysis.document import (Column, Document, Paragraph, Section, Table, TextMetrics, _Text, figure,
                               format_number, header_from_key, layout, number_blocks, render_pdf, resolve_refs,
                               wrap_text)
import analysis.load_case_comparison as lcc
from analysis.figures.skeleton_views import FIGURE1_VIEWS, Surface, hex_boundary_faces, write_skeleton_views
from analysis.report import (STUDY_STAGES, active_model_tables, build_document, build_report, file_listing,
                             stage_status, unsourced_parameters)
from analysis.report_sections import (NOT_RUN, abdominal_report, active_report, calibration_report, files_by_name,
                                      k_step_marks,
                                      load_case_report, passive_report, registration_report, spinebench_report)
from preprocessing.core.errors import LSSInputError
from preprocessing.muscles.muscle_set import GROUPS, SIDES
from sim.studies.load_cases import read_load_cases

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = Path(__file__).resolve().parent / "report_fixtures"
INVIVO = ROOT / "data" / "invivo_reference.csv"
GAPS = ROOT / "data" / "invivo_gaps.csv"
LOAD_CASES = {c.name: c for c in read_load_cases(ROOT / "data" / "load_cases.csv")}
LONG_SOURCE = ("Remus et al. (2023) Front. Bioeng. Biotechnol. 11:1223007, Supplementary Material S5 (not available); "
               "value/derivation_from_the_upstream_file_vhp_lss/ArtiSynthModel/L45_AS.lig_after_conversion "
               "and Vette et al. (2011) segment tables")
assert len(LONG_SOURCE) >= 200


def _png(path: Path, size=(120, 60)) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGB", size, (90, 140, 200)).save(path)
    return path


def _pdf_text(path: Path) -> list[str]:
    return [p.extract_text() for p in PdfReader(path).pages]


def _fixture_files(tmp_path: Path) -> dict[str, list[Path]]:
    """The real-layout fixture files as stage files, with small PNG figures beside them."""
    root = tmp_path / "results"
    shutil.copytree(FIXTURES, root)
    for p in ("passive/rom_moment_rotation.png", "passive/rom_levels.png", "spinebench/spinebench.png",
              "registration/plots/L1.png", "registration/plots/L2.png", "active/forward.png",
              "abdominal/synthetic_fig5d_flexion.png"):
        _png(root / p)
    by_stage = {"passive_validation": "passive", "spinebench": "spinebench", "registration": "registration",
                "abdominal": "abdominal", "active_model": "active"}
    return {k: sorted(p for p in (root / d).rglob("*") if p.is_file() and p.suffix != ".md") for k, d in by_stage.items()}


# ----------------------------------------------------------------------------------------------------------
# typesetting
# ----------------------------------------------------------------------------------------------------------

def test_wrapped_lines_fit_their_width_and_keep_every_word():
    m = TextMetrics()
    width = 150.0
    lines = wrap_text(LONG_SOURCE, width, 7.0, m)
    assert len(lines) > 3
    assert all(m.width(ln, 7.0) <= width + 1e-6 for ln in lines)
    # nothing lost: the words (long tokens broken after / _ .) join back to the text
    assert "".join(lines).replace(" ", "") == LONG_SOURCE.replace(" ", "")


def test_number_formats_and_headers_with_units():
    assert [format_number(x) for x in (1478.06, 0.00723, 12.345, 7.5, 2.0, 0.99996, -0.0135, 0.0)] == \
        ["1478", "0.00723", "12.3", "7.5", "2", "1", "−0.0135", "0"]
    assert format_number(3.296e-5) == "3.30·10⁻⁵" and format_number(float("nan")) == "–"
    assert header_from_key("idp_L45_MPa") == ("IDP L45", "MPa")
    assert header_from_key("moment_Nm") == ("Moment", "N m")
    assert header_from_key("specific_tension_N_per_cm2") == ("Specific tension", "N/cm²")
    assert header_from_key("case") == ("Case", None)


def _text_ops_inside(page, width: float) -> list[str]:
    """Text operations that leave the text area [0, width], each string measured whole by matplotlib's Agg
    renderer (independently of the layout's word-by-word measurement)."""
    renderer = RendererAgg(16, 16, 72)
    bad = []
    for op in page.ops:
        if not isinstance(op, _Text):
            continue
        prop = FontProperties(family="DejaVu Sans", size=op.size, weight=op.weight, style=op.style)
        w = renderer.get_text_width_height_descent(op.text, prop, ismath=False)[0]
        left, right = (op.x - w, op.x) if op.ha == "right" else (op.x, op.x + w)
        if left < -0.5 or right > width + 0.5:
            bad.append(f"{op.text!r}: {left:.1f}..{right:.1f} pt")
    return bad


def test_table_with_a_200_character_source_column_fits_the_page():
    df = pd.DataFrame({"table": ["segment_parameters.csv", "body_masses.csv"], "item": ["visible_human_male", "x"],
                       "value_used": ["(none)", 1.5], "source": [LONG_SOURCE, "Smith 2001"]})
    doc = Document("t", sections=(Section("Gaps", (Table(df, "Unsourced values.", label="tab_u"),)),))
    m = TextMetrics()
    lay = layout(doc, metrics=m)
    number, size, widths, avail = lay.table_layouts[0]
    assert number == 1 and sum(widths) <= avail + 1e-6
    assert not [b for p in lay.pages for b in _text_ops_inside(p, avail)], "text outside the page's text width"
    text = " ".join(p.text() for p in lay.pages)
    for word in ("Supplementary", "Vette", "tables", "Smith"):
        assert word in text, f"source column lost {word!r}"
    assert re.search(r"Value\s+used", text), "header from the column name"


def test_long_table_continues_on_the_next_page_with_its_header():
    df = pd.DataFrame({"level": [f"L{i}" for i in range(150)], "rotation_deg": np.linspace(0, 1, 150)})
    doc = Document("t", sections=(Section("S", (Table(df, "Many rows."),)),))
    lay = layout(doc)
    pages = [p.text() for p in lay.pages]
    assert len(pages) >= 3
    for k, t in enumerate(pages):
        assert "Rotation [deg]" in t, f"header missing on page {k}"
        if k:
            assert "Table 1 (continued)." in t
    assert all(f"L{i}\n" in "\n".join(pages) + "\n" for i in (0, 75, 149))


def test_numbering_is_consecutive_and_references_resolve(tmp_path):
    png = _png(tmp_path / "a.png")
    t = pd.DataFrame({"a": [1]})
    doc = Document("t", sections=(
        Section("One", (Table(t, "first", label="t1"), figure(png, "fig", label="f1"),
                        Section("Sub", (Table(t, "second [[t1]] and [[f2]]", label="t2"),), label="s11"))),
        Section("Two", (figure([png, png], "two panels", label="f2", ncols=2), Table(t, "third"),
                        Paragraph("See [[t2]], [[s11]].")))))
    n = number_blocks(doc)
    assert sorted(n.tables.values()) == [1, 2, 3] and sorted(n.figures.values()) == [1, 2]
    assert n.labels == {"t1": "Table 1", "f1": "Figure 1", "s11": "Section 1.1", "t2": "Table 2", "f2": "Figure 2"}
    assert resolve_refs("See [[t2]], [[s11]].", n.labels) == "See Table 2, Section 1.1."
    with pytest.raises(KeyError):
        resolve_refs("[[nope]]", n.labels)
    out = tmp_path / "d.pdf"
    render_pdf(doc, out)
    text = "\n".join(_pdf_text(out))
    found = [int(x) for x in re.findall(r"Table (\d+)\.", text)]
    assert found == [1, 2, 3]
    assert "second Table 1 and Figure 2" in text and "See Table 2, Section 1.1." in text
    assert [int(x) for x in re.findall(r"Figure (\d+)\.", text)] == [1, 2]


# ----------------------------------------------------------------------------------------------------------
# stage status and the whole report
# ----------------------------------------------------------------------------------------------------------

def test_stage_status_names_missing_synthetic_and_not_run_stages(tmp_path):
    f = tmp_path / "x.csv"
    f.write_text("a\n1\n")
    st = stage_status({"abdominal": [f], "passive_validation": [f, tmp_path / "missing.csv"]})
    row = st.set_index("rule")["status"]
    assert row["abdominal"] == "done - SYNTHETIC input"
    assert row["passive_validation"] == "incomplete (1 of 2 outputs missing)"
    assert (st["status"] == NOT_RUN).sum() == len(STUDY_STAGES) - 2
    # the tracking controller runs inside the load cases
    st = stage_status({"load_cases": [f]}).set_index("rule")["status"]
    assert st["load_cases"] == "done" and st["controller"] == "done (in the load cases)"


def test_report_of_the_fixture_outputs(tmp_path):
    """The whole report from real-layout stage outputs: every stage status and section title in the text,
    a one-page summary with the deviations the inputs imply, numbered tables and figures, the files in the
    appendix (not printed)."""
    stage_files = _fixture_files(tmp_path)
    stage_files["inventory"] = []
    out = tmp_path / "r" / "report.pdf"
    build_report(out, stage_files, INVIVO, title="fixture report", config={"probe": {"key": 7}}, root=tmp_path,
                 gaps_csv=GAPS)
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")], "no temporary file left behind"
    pages = _pdf_text(out)
    text = "\n".join(pages)
    st = stage_status(stage_files)
    for _, r in st.iterrows():
        row = [ln for ln in text.splitlines() if r["stage"][:30] in ln]
        assert row, f"stage {r['stage']!r} missing"
    for status in set(st["status"]):
        assert status.split(" - ")[0] in text
    doc = build_document(stage_files, INVIVO, "fixture report", config={"probe": {"key": 7}}, root=tmp_path,
                         gaps_csv=GAPS)
    lay = layout(doc)
    width = lay.table_layouts[0][3]
    outside = [b for p in lay.pages for b in _text_ops_inside(p, width)]
    assert not outside, f"text outside the text width: {outside[:5]}"
    assert all(sum(w) <= avail + 1e-6 for _, _, w, avail in lay.table_layouts)
    titles = [s.title for s in doc.sections]
    assert titles[0] == "Summary" and titles[-1].startswith("Appendix")
    for t in ("Input data and model inventory", "Passive model and its validation", "Muscle registration and muscle model",
              "Abdominal kinematics", "Active model", "Load cases", "Calibrations",
              "Deviations, unsourced parameters and gaps"):
        assert t in titles and t in text
    assert titles.index("Calibrations") == titles.index("Load cases") - 1     # the paper's order (2.7-2.8, 2.9)
    # summary: page 2 only, with the failing verification check and the SpineBench counts of the files
    assert "Summary" in pages[1] and "What deviates" in pages[1] and "Gaps" in pages[1]
    assert "Summary" not in pages[2].split("\n")[0]
    ver = pd.read_csv(FIXTURES / "passive" / "verification.csv")
    for r in ver[ver["status"] == "FAIL"].itertuples():
        assert r.check in pages[1].replace("\n", " ")
    cat = pd.read_csv(FIXTURES / "spinebench" / "summary_by_category.csv")
    assert f"{cat['tests_passed'].sum()} of {cat['tests_applicable'].sum()} applicable tests pass" in pages[1].replace("\n", " ")
    low = cat[cat["tests_passed"] < 0.5 * cat["tests_applicable"]]
    for r in low.itertuples():
        assert f"{r.category} {r.tests_passed}/{r.tests_applicable} tests pass" in pages[1].replace("\n", " ")
    # numbering
    nums = [int(x) for x in re.findall(r"^Table (\d+)\. ", text, re.M)]
    assert nums == list(range(1, len(nums) + 1)) and len(nums) > 15
    fig = [int(x) for x in re.findall(r"^Figure (\d+)\. ", text, re.M)]
    assert fig == list(range(1, len(fig) + 1)) and len(fig) >= 5
    # machine-readable files listed, not printed; no raw JSON
    assert "results/spinebench/scorecard.csv" in text and "results/active/model_summary.json" in text
    assert '"by_category"' not in text and "{" not in text.split("Appendix")[0]
    assert "probe.key" in text, "configuration appendix"
    # load cases and calibrations not run
    assert text.count(f"Status: {NOT_RUN}") >= 3


def test_deviations_are_computed_from_the_inputs(tmp_path):
    files = files_by_name(p for v in _fixture_files(tmp_path).values() for p in v)
    grp = pd.read_csv(FIXTURES / "registration" / "muscle_group_summary.csv")
    right = grp[grp["side"] == "R"]
    mism = right[right["wrapped_lumbar"] != right["table2_wrapped_lumbar"]]
    reg = registration_report(files)
    items = {d.item: d for d in reg.deviations}
    assert "lumbar-wrapped fascicles per group" in items
    assert all(f"{g} " in items["lumbar-wrapped fascicles per group"].found for g in mism["group"])
    # a changed input changes the deviations: all counts equal to Table 2 -> no group deviation
    fixed = right.assign(wrapped_lumbar=right["table2_wrapped_lumbar"], wrapped_thoracic=right["table2_wrapped_thoracic"])
    fixed.to_csv(files["muscle_group_summary.csv"], index=False)
    assert "lumbar-wrapped fascicles per group" not in {d.item for d in registration_report(files).deviations}
    # verification: every FAIL row and nothing else
    ver = pd.read_csv(files["verification.csv"])
    devs = passive_report(files).deviations
    assert sorted(d.item for d in devs if d.ref == "tab_verification") == sorted(ver.loc[ver["status"] == "FAIL", "check"])
    ver.loc[:, "status"] = ver["status"].replace("FAIL", "pass")
    ver.to_csv(files["verification.csv"], index=False)
    assert not [d for d in passive_report(files).deviations if d.ref == "tab_verification"]
    # abdominal: the coefficients the recovery table marks not identifiable
    rc = pd.read_csv(files["synthetic_parameter_recovery.csv"])
    ab = abdominal_report(files)
    d = [x for x in ab.deviations if "identifiable" in x.item]
    assert d and set(d[0].found.split(", ")) == set(rc.loc[~rc["identifiable"], "coefficient"])
    # SpineBench: a deviation per category where fewer than half of the applicable tests pass
    cat = pd.read_csv(files["summary_by_category.csv"])
    sb = spinebench_report(files)
    assert sorted(x.item for x in sb.deviations) == sorted(cat.loc[cat["tests_passed"] < 0.5 * cat["tests_applicable"],
                                                                   "category"])


def test_section_captions_are_written_from_the_values(tmp_path):
    files = files_by_name(p for v in _fixture_files(tmp_path).values() for p in v)
    rep = registration_report(files)
    res = pd.read_csv(files["registration_residuals.csv"])
    tables = [b for s in rep.section.blocks if isinstance(s, Section) for b in s.blocks if isinstance(b, Table)]
    cap = next(t.caption for t in tables if "Landmark residuals" in t.caption)
    lo, hi = res.loc[res["rms_m"].idxmin()], res.loc[res["rms_m"].idxmax()]
    assert f"{format_number(1e3 * lo['rms_m'])} mm ({lo['bone']})" in cap
    assert f"{format_number(1e3 * hi['rms_m'])} mm ({hi['bone']})" in cap
    act = active_report(files)
    fw = json.loads(files["forward_summary.json"].read_text())
    fcap = next(b.caption for b in act.section.blocks if isinstance(b, Table) and b.label == "tab_forward")
    assert f"{format_number(fw['final']['thorax_flexion_deg'])}°" in fcap and fw["status"] in fcap


def _run_record(case: str, variant: str, status: str, idp_L45: float) -> dict:
    """An equilibrium.json of the load-case contract (docs/load_cases.md) with fixed synthetic values."""
    spec = LOAD_CASES[case]
    ta = variant == "TA"
    exc = [f"{g}_{s}" for g in GROUPS if ta or g != "TA" for s in SIDES]
    forces = {e: 10.0 + i for i, e in enumerate(exc)}
    rot = {"L12": 2.0, "L23": 3.0, "L34": 2.5, "L45": 1.5, "L51": 1.0}
    rot["L1-S1"] = sum(rot.values())
    return {"case": case, "variant": variant, "include_ta": ta, "status": status,
            "reason": "" if status == "completed" else "step_failed", "message": "",
            "thorax_target_deg": spec.thorax_target_deg, "load_N": spec.load_N,
            "lever_arm_m": spec.lever_arm_m if spec.loaded else None,
            "idp_MPa": {"L12": 0.3, "L23": 0.35, "L34": 0.4, "L45": idp_L45, "L51": 0.45}, "iap_mmHg": 4.0,
            "muscle_force_N": forces,
            "muscle_force_group_N": {g: forces[f"{g}_R"] + forces[f"{g}_L"] for g in GROUPS if ta or g != "TA"},
            "muscle_force_sum_N": sum(forces.values()), "activation": {e: 0.02 for e in exc}, "rotation_deg": rot,
            "lordosis_deg": 40.0, "lordosis_upright_deg": 42.0, "thorax_flexion_deg": spec.thorax_target_deg - 0.2,
            "thorax_error_deg": 0.2, "facet_force_N": {"L12l": 1.0}, "facet_force_level_N": {k: 1.0 for k in lcc.LEVELS},
            "rhythm": {"name": "R5", "percent": {"L12": 23.4, "L23": 29.3, "L34": 25.9, "L45": 16.0, "L51": 5.4}},
            "specific_tension_N_per_cm2": 100.0, "simulated_s": 6.0, "wall_s": 100.0, "steps": 600,
            "newton_iterations_mean": 3.5, "qp_s_total": 4.0, "retries": 0}


def _load_case_outputs(folder: Path) -> dict[str, Path]:
    """The tables and figures of analysis.load_case_comparison for three cases (one run failed)."""
    paths = []
    for case, variant, status, idp in (("N0_1", "TA", "completed", 0.5), ("N0_1", "noTA", "completed", 0.5),
                                       ("F10_1", "TA", "completed", 0.8), ("F10_1", "noTA", "failed", 0.7)):
        p = folder / f"{case}_{variant}" / "equilibrium.json"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(_run_record(case, variant, status, idp)), encoding="utf-8")
        paths.append(p)
    names = {"summary": "summary.csv", "comparison": "comparison.csv", "emg_trends": "emg_trends.csv",
             "rhythm": "rhythm.csv"}
    out = {k: folder / names.get(k, f"{k}.png") for k in lcc.OUTPUT_KEYS}
    lcc.run_comparison(paths, INVIVO, ROOT / "data" / "load_cases.csv", out,
                       emg_trends_csv=ROOT / "data" / "invivo_emg_trends.csv")
    return files_by_name(paths + list(out.values()))


def test_load_case_section_not_run_then_from_the_comparison_tables(tmp_path):
    invivo = pd.read_csv(INVIVO)
    empty = load_case_report({}, invivo=invivo)
    assert empty.section.status == NOT_RUN and not empty.deviations and not empty.headlines
    inv = next(b for b in empty.section.blocks if isinstance(b, Table) and b.label == "tab_invivo")
    assert inv.data["values"].sum() == len(invivo)
    files = _load_case_outputs(tmp_path / "load_cases")
    assert files["summary.csv"] == tmp_path / "load_cases" / "summary.csv"
    rep = load_case_report(files, invivo=invivo)
    assert rep.section.status is None
    summ = pd.read_csv(files["summary.csv"])
    n_done = int((summ["status"] == "completed").sum())
    assert f"{n_done} of {len(summ)} runs completed (TA: 2 of 2, noTA: 1 of 2)" in " ".join(rep.headlines)
    assert "run F10_1 noTA" in {d.item for d in rep.deviations}
    comp = pd.read_csv(files["comparison.csv"])
    judged = comp[(comp["gap"] != True) & comp["model_value"].notna()]  # noqa: E712
    k = int((judged[["within_1sd", "within_range"]] == True).sum().sum())  # noqa: E712
    n = int(judged[["within_1sd", "within_range"]].notna().sum().sum())
    assert f"{k} of {n} judgements agree" in " ".join(rep.headlines)
    figs = [b for b in rep.section.blocks if not isinstance(b, (Table, Paragraph, Section))]
    assert [f.paths[0].name for f in figs][:2] == ["fig_idp_L45.png", "fig_idp_L34.png"]
    assert len(figs) == sum(1 for key in lcc.OUTPUT_KEYS if key.startswith("fig_"))
    out = tmp_path / "lc.pdf"
    render_pdf(Document("t", sections=(rep.section,)), out)
    text = "\n".join(_pdf_text(out)).replace("\n", " ")
    assert f"{n_done} of {len(summ)} completed" in text and "Intradiscal pressure at L4/5 per load case" in text


def test_calibration_section_shows_each_calibration_or_not_run(tmp_path):
    rep = calibration_report({})
    assert rep.section.status == NOT_RUN
    assert [s.status for s in rep.section.blocks if isinstance(s, Section)] == [NOT_RUN, NOT_RUN]
    k = tmp_path / "calibration_k.csv"
    pd.DataFrame({"specific_tension_N_per_cm2": [46, 73, 100], "objective": [3.0, 1.2, 2.0],
                  "selected": [False, True, False]}).to_csv(k, index=False)
    rep = calibration_report({"calibration_k.csv": k})
    assert rep.section.status is None
    subs = [s for s in rep.section.blocks if isinstance(s, Section)]
    assert subs[0].status is None and subs[1].status == NOT_RUN
    assert "K = 73 N/cm² selected" in subs[0].blocks[0].caption


def test_file_listing_describes_files_and_groups_recordings(tmp_path):
    d = tmp_path / "results" / "abdominal" / "synthetic_mocap"
    d.mkdir(parents=True)
    for s in ("SYN01", "SYN02"):
        (d / f"{s}_flexion_extension.c3d").write_bytes(b"\0" * 10)
    rom = tmp_path / "results" / "passive" / "rom.csv"
    rom.parent.mkdir(parents=True)
    rom.write_text("case,level\nx,L12\ny,L23\n")
    fig = _png(tmp_path / "results" / "passive" / "rom_levels.png")
    lst = file_listing({"abdominal": sorted(d.glob("*.c3d")), "passive_validation": [rom, fig]}, root=tmp_path)
    assert list(lst["file"]) == ["results/abdominal/synthetic_mocap/*.c3d", "results/passive/rom.csv"]
    assert "2 files" in lst["content"].iloc[0]
    assert "2 rows × 2 columns" in lst["content"].iloc[1] and "ROM per load case" in lst["content"].iloc[1]


def test_bad_stage_table_names_the_file(tmp_path):
    p = tmp_path / "verification.csv"
    p.write_text("check,value\n1,2\n")
    with pytest.raises(LSSInputError, match="verification.csv"):
        passive_report({"verification.csv": p})


def test_report_failure_keeps_previous_pdf(tmp_path):
    out = tmp_path / "report.pdf"
    out.write_bytes(b"%PDF previous")
    with pytest.raises(FileNotFoundError):
        build_report(out, {}, tmp_path / "no_invivo.csv", title="t", root=ROOT)
    assert out.read_bytes() == b"%PDF previous"


def test_unsourced_parameters_are_listed(tmp_path):
    (tmp_path / "a.csv").write_text("parameter,value,source\npcsa,5,not sourced: placeholder\nk,1,Smith 2001\n")
    (tmp_path / "b.csv").write_text("x,y\n1,2\n")
    df = unsourced_parameters(tmp_path)
    assert df.to_dict("records") == [{"table": "a.csv", "item": "pcsa", "value used": "5",
                                      "source": "not sourced: placeholder"}]
    assert len(unsourced_parameters(ROOT / "data")) > 0  # the project's real gaps are shown


def test_active_model_section_tables():
    """The active-model section's tables from the stage records: bodies with COM in mm, one row per group
    (right side), the OpenSim differences in mm without the rows whose path points lie inside an obstacle."""
    summary = {"bodies": [{"name": "thorax", "kind": "welded", "parent": "L1", "mass_kg": 25.9,
                           "com_m": [-0.0085, 0.0, 0.3496], "source": "COM_UB"}],
               "groups": [{"group": "QL", "side": s, "fascicles": 18, "table2_fascicles": 18, "wrapped_lumbar": 0,
                           "table2_wrapped_lumbar": 0, "wrapped_thoracic": 0, "table2_wrapped_thoracic": 0,
                           "F0_sum_N": 346.1} for s in "RL"],
               "not_sourced": [{"item": "body mass", "status": "substitute", "note": "73 kg"}]}
    osim = pd.DataFrame({"quantity": ["length"] * 3, "wrapped": [False, True, True], "group": ["QL", "LD", "LD"],
                         "diff": [1e-7, 2e-4, 0.05], "point_inside": [False, False, True]})
    t = active_model_tables(summary, {"status": "completed", "steps": 3, "h_s": 0.01, "final": {}}, osim)
    assert t["bodies"].loc[0, "COM x, y, z [mm]"] == "-8.5, 0.0, 349.6"
    assert list(t["groups"]["group"]) == ["QL"] and t["groups"].loc[0, "sum F0 per side [N]"] == 346.1
    ld = t["opensim"][t["opensim"]["group"] == "LD"]
    assert len(ld) == 1 and ld["max_mm"].iloc[0] == pytest.approx(0.2)       # the inside-point row is excluded
    assert t["forward"].loc[0, "value"] == "completed" and len(t["gaps"]) == 1


def test_hex_boundary_faces_of_a_two_element_block():
    # two unit hexes sharing one face: 10 boundary quads -> 20 triangles, none on the shared face
    X = np.array([[i, j, k] for k in (0, 1) for j in (0, 1) for i in (0, 1, 2)], float)
    idx = {tuple(p): n for n, p in enumerate(X.astype(int))}

    def hexa(i0):
        b = [idx[(i0, 0, 0)], idx[(i0 + 1, 0, 0)], idx[(i0 + 1, 1, 0)], idx[(i0, 1, 0)]]
        t = [idx[(i0, 0, 1)], idx[(i0 + 1, 0, 1)], idx[(i0 + 1, 1, 1)], idx[(i0, 1, 1)]]
        return b + t

    tris = hex_boundary_faces(np.array([hexa(0), hexa(1)]))
    assert tris.shape == (20, 3)
    shared = {idx[(1, 0, 0)], idx[(1, 1, 0)], idx[(1, 0, 1)], idx[(1, 1, 1)]}
    assert not any(set(t) <= shared for t in tris.tolist())
    # outward normals: signed volume of the closed boundary equals the block volume (2)
    v = X[tris]
    vol = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0
    assert vol == pytest.approx(2.0)


def test_skeleton_views_png(tmp_path):
    V = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    s = [Surface(V, F, (0.8, 0.8, 0.7), "tet")]
    out = write_skeleton_views(tmp_path / "v.png", s, s, dpi=40)
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert len(FIGURE1_VIEWS) == 3


def test_columns_of_a_table_must_exist():
    with pytest.raises(KeyError, match="no column"):
        layout(Document("t", sections=(Section("S", (Table(pd.DataFrame({"a": [1]}), "c", columns=(Column("b"),)),)),)))


def test_k_calibration_headline_says_when_no_value_qualifies(tmp_path):
    """The selected K is named as calibrated only when it qualifies; the flagged fallback says so."""
    p = tmp_path / "calibration_k.csv"
    p.write_text("specific_tension_N_per_cm2,selected,qualifies\n46,False,False\n100,True,False\n")
    assert calibration_report({"calibration_k.csv": p}).headlines == (
        "K calibration: no tested K qualifies (K = 100 N/cm² used, flagged).",)
    p.write_text("specific_tension_N_per_cm2,selected,qualifies\n46,False,False\n73,True,True\n")
    assert calibration_report({"calibration_k.csv": p}).headlines == ("Calibrated K = 73 N/cm².",)


def test_calibration_section_tabulates_the_runs_the_selection_and_the_gaps(tmp_path):
    """Per-run K table (outcome with reason, held moment marked as a bound when the limit was never exceeded),
    the selection sentence from k_selection.json, the rhythm runs and every gap rhythm with its source."""
    k = tmp_path / "calibration_k.csv"
    k.write_text("specific_tension_N_per_cm2,selected,qualifies\n46,False,False\n100,True,True\n")
    runs = tmp_path / "k_runs.csv"
    pd.DataFrame({"K_N_per_cm2": [46, 100], "test": ["flexion", "flexion"], "status": ["stopped", "completed"],
                  "reason": ["tracking_lost", ""], "load_final_N": [370.0, 870.0], "delta_alpha_max_deg": [5.4, 0.8],
                  "moment_held_Nm": [38.3, 250.0], "moment_held_is_lower_bound": [False, True],
                  "saturated_groups": ["IT_R", ""]}).to_csv(runs, index=False)
    sel = tmp_path / "k_selection.json"
    sel.write_text(json.dumps({"selected": 100.0, "reason": "the only qualifying value", "rule": "R",
                               "tracking_limit_deg": 1.0, "saturation_excitation": 0.999}))
    rh = tmp_path / "calibration_rhythm.csv"
    rh.write_text("rhythm,selected,status,rms_deviation_pct\nR2,False,gap,\nR5,True,completed,12.5\n")
    rsel = tmp_path / "rhythm_selection.json"
    rsel.write_text(json.dumps({"selected": "R5", "reason": "smallest", "rule": "S", "deviation_definition": "D",
                                "gaps": [{"rhythm": "R2", "source": "Wong et al. 2006"}]}))
    rep = calibration_report(files_by_name([k, runs, sel, rh, rsel]))
    kb, rb = [s.blocks for s in rep.section.blocks if isinstance(s, Section)]
    tab = next(b for b in kb if isinstance(b, Table) and b.label == "tab_k_runs").data
    assert list(tab["outcome"]) == ["stopped (tracking_lost)", "completed"]
    assert list(tab["held"]) == ["38.3", "≥ 250.0"] and list(tab["saturated_groups"]) == ["IT_R", "none"]
    assert any(isinstance(b, Paragraph) and "K = 100 N/cm² — the only qualifying value" in b.text for b in kb)
    assert any(isinstance(b, Paragraph) and "R2: not run" in b.text and "Wong et al. 2006" in b.text for b in rb)
    assert rep.headlines == ("Calibrated K = 100 N/cm².", "Calibrated rhythm: R5.")


def test_k_step_marks_find_the_limit_crossing_and_the_first_saturation():
    steps = pd.DataFrame({"K_N_per_cm2": [46] * 5 + [100] * 3, "test": ["flexion"] * 8,
                          "on_ramp": [False, True, True, True, True, True, True, True],
                          "delta_alpha_deg": [3.0, 0.5, 1.2, 2.0, 6.0, 0.2, 0.4, 0.6],
                          "excitation_max": [0.1, 0.2, 0.3, 1.0, 1.0, 0.1, 0.2, 0.3],
                          "moment_L5S1_Nm": [0.0, 10.0, 20.0, -30.0, 40.0, 5.0, 10.0, 15.0]})
    m = k_step_marks(steps, 1.0, 0.999).set_index("K_N_per_cm2")
    assert m.loc[46, "excitation_at_limit"] == 0.3 and m.loc[46, "moment_at_saturation_Nm"] == 30.0
    assert np.isnan(m.loc[100, "excitation_at_limit"]) and np.isnan(m.loc[100, "moment_at_saturation_Nm"])
    with pytest.raises(LSSInputError, match="missing column"):
        k_step_marks(steps.drop(columns="on_ramp"), 1.0, 0.999, Path("k_steps.csv"))
