"""The PDF report: built from stage outputs, states missing stages, written atomically."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pypdf import PdfReader

from analysis.report import active_model_tables, build_report, stage_status
from analysis.figures.skeleton_views import FIGURE1_VIEWS, Surface, hex_boundary_faces, write_skeleton_views

ROOT = Path(__file__).resolve().parents[2]


def _pdf_pages(path: Path) -> int:
    return path.read_bytes().count(b"/Type /Page") - path.read_bytes().count(b"/Type /Pages")


def test_report_from_stage_outputs(tmp_path):
    csv = tmp_path / "rom.csv"
    pd.DataFrame({"case": ["flexion"], "flexion_deg": [3.2]}).to_csv(csv, index=False)
    js = tmp_path / "bench.json"
    js.write_text(json.dumps({"static_solve_s": 1.5}))
    missing = tmp_path / "not_there.csv"
    out = tmp_path / "r" / "report.pdf"
    build_report(out, {"passive_validation": [csv, js], "abdominal": [missing]}, ROOT / "data" / "invivo_reference.csv",
                 title="test report", config={"a": 1}, root=ROOT)
    assert out.read_bytes().startswith(b"%PDF")
    assert _pdf_pages(out) >= 5
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")], "no temporary file left behind"


def test_pdf_text_states_every_stage_and_its_status(tmp_path):
    """The title page of the PDF itself (its extracted text) carries the stage-status table."""
    csv = tmp_path / "rom.csv"
    pd.DataFrame({"case": ["flexion"], "flexion_deg": [3.2]}).to_csv(csv, index=False)
    out = tmp_path / "report.pdf"
    build_report(out, {"passive_validation": [csv], "abdominal": [tmp_path / "missing.csv"]},
                 ROOT / "data" / "invivo_reference.csv", title="status test", config={"probe_key": 7}, root=ROOT)
    reader = PdfReader(out)
    title = reader.pages[0].extract_text()
    assert "status test" in title and "Stage status" in title
    lines = [ln for ln in title.splitlines() if ln.strip()]
    # one row per stage of the study, in pipeline order, with the status the files imply
    expected = [("Passive hybrid FE-MB spine", "passive_validation done"),
                ("Muscle registration, TA, auxiliary bodies", "stage not available in this workflow"),
                ("Abdominal kinematics from motion capture", "incomplete (1 outputs missing) - SYNTHETIC input"),
                ("Active model: thorax, auxiliary bodies, muscles, wrapping, IAP", "stage not available in this workflow"),
                ("Tracking controller (data tracking)", "not built yet"),
                ("13 sagittal load cases with/without TA vs in vivo data", "not built yet")]
    for stage, status in expected:
        row = [ln for ln in lines if stage in ln]
        assert len(row) == 1, f"stage {stage!r} not one row of the status table: {row}"
        assert status in row[0]
    assert sum(" - not built yet" in ln for ln in lines) == 4  # rule "-", status: the four unbuilt stages
    text = "\n".join(p.extract_text() for p in reader.pages)
    assert "probe_key" in text, "the configuration appendix is in the PDF"
    assert "flexion_deg" in text, "the stage's table is in the PDF"


def test_stage_status_names_unbuilt_and_synthetic_stages(tmp_path):
    f = tmp_path / "x.csv"
    f.write_text("a\n1\n")
    st = stage_status({"abdominal": [f], "passive_validation": [tmp_path / "missing.csv"]})
    row = st.set_index("rule")
    assert row.loc["abdominal", "status"] == "done - SYNTHETIC input"
    assert row.loc["passive_validation", "status"].startswith("incomplete")
    assert (st["status"] == "not built yet").sum() == 4  # controller, two calibrations, load cases


def test_report_failure_keeps_previous_pdf(tmp_path):
    out = tmp_path / "report.pdf"
    out.write_bytes(b"%PDF previous")
    with pytest.raises(FileNotFoundError):
        build_report(out, {}, tmp_path / "no_invivo.csv", title="t", root=ROOT)
    assert out.read_bytes() == b"%PDF previous"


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


def test_unsourced_parameters_are_listed(tmp_path):
    from analysis.report import unsourced_parameters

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
