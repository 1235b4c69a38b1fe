"""Musculotendon parameters (Eq. 1), muscle table + schema, OpenSim export (XML structure)."""
from __future__ import annotations

import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from analysis.figures import muscles as mfig
from analysis.stages import muscle_model as stage
from preprocessing.muscle_model import completion as mc
from preprocessing.muscle_model.groups import TABLE2_COUNTS
from preprocessing.muscle_model import musculotendon as mt
from preprocessing.muscle_model import muscle_table as tb
from preprocessing.muscle_model import osim_export as ox
from preprocessing.muscles.muscle_set import Fascicle, MuscleSet, PathPoint, Quantity

sys.path.insert(0, str(Path(__file__).parent))
from test_muscle_completion import _bbox_transforms  # noqa: E402


def _line(name, side, group, a, b, **kw):
    return Fascicle(name, side, group, (PathPoint("L1", a, "origin"), PathPoint("L2", b, "insertion")), **kw)


def test_eq1_and_lengths_synthetic():
    f = _line("X_r", "R", "MF", [0, 0, 0.3], [0, 0, 0.1], max_force_N=46.0, fibre_ratio=0.5,
              pennation_rad=np.deg2rad(10.0))
    ta = _line("TA_Z_r", "R", "TA", [0, -0.1, 0.1], [0.1, -0.05, 0.05], fibre_ratio=0.6,
               raw={"pcsa": Quantity(0.5, "cm2")})
    ms = MuscleSet((f, ta), "target")
    s = mt.MusculotendonSettings(specific_tension_N_per_cm2=100.0, reference_specific_tension_N_per_cm2=46.0,
                                 optimal_sarcomere_length_um=2.8, body_mass_kg=90.0,
                                 reference_body_mass_kg={"christophy_2012": 75.0})
    p = {q.fascicle: q for q in mt.compute_parameters(ms, {"X_r": 0.25}, s, {"MF": 2.27e-6, "TA": 2.83e-6})}
    x = p["X_r"]
    assert np.isclose(x.pcsa_m2, 1e-4)                              # 46 N / 46 N/cm² = 1 cm²
    assert np.isclose(x.F0_ref_N, 100.0)
    assert np.isclose(x.max_isometric_force_N, 100.0 * 90 / 75 * 0.25 / 0.2)
    assert np.isclose(x.optimal_fibre_length_m, 0.5 * 0.2 * 2.8 / 2.27)
    assert np.isclose(x.tendon_slack_length_m, 0.2 - 0.1 * np.cos(np.deg2rad(10.0)))
    t = p["TA_Z_r"]
    assert t.length_ratio == 1.0 and t.mass_ratio == 1.0 and "not sourced" in t.notes   # no b_ref for TA
    assert np.isclose(t.max_isometric_force_N, 50.0)
    bad = MuscleSet((_line("Y_r", "R", "MF", [0, 0, 0], [0, 0, 0], max_force_N=1.0, fibre_ratio=0.5),), "target")
    with pytest.raises(ValueError, match="non-positive path length"):
        mt.compute_parameters(bad, {"Y_r": 0.1}, s, {"MF": 2.27e-6})


def test_settings_and_data_tables(data_dir):
    masses = mt.load_body_masses(data_dir / "body_masses.csv")
    assert set(masses) == {"visible_human_male", "christophy_2012", "bayoglu_2017"}
    assert all(m is None and "not sourced" in src for m, src in masses.values())
    s = mt.MusculotendonSettings.from_mapping({"specific_tension_N_per_cm2": 73, "body_mass_kg": None})
    assert s.specific_tension_N_per_cm2 == 73 and s.optimal_sarcomere_length_um == 2.8   # schema default
    s = s.with_body_masses(masses)
    assert s.mass_ratio("christophy_2012")[0] == 1.0
    # the config overrides the (empty) table
    s2 = mt.MusculotendonSettings.from_mapping({"body_mass_kg": 80.0, "reference_body_mass_kg": {
        "christophy_2012": 64.0}}).with_body_masses(masses)
    assert s2.mass_ratio("christophy_2012")[0] == 1.25 and s2.mass_ratio("bayoglu_2017")[0] == 1.0
    sarc = mt.load_sarcomere_lengths(data_dir / "muscle_sarcomere_lengths.csv")
    assert set(sarc) == set(TABLE2_COUNTS) and all(1.5e-6 < v < 3.5e-6 for v in sarc.values())


@pytest.fixture(scope="module")
def model(christophy_geometry, vhp_geometry, tmp_path_factory, data_dir, reference_skeleton, auxiliary_bodies,
          ta_parameters):
    T = _bbox_transforms(christophy_geometry, vhp_geometry, reference_skeleton)
    full, thorax, lref, extras = mc.build_completed_model(christophy_geometry, vhp_geometry, T, reference_skeleton,
                                                          auxiliary_bodies, ta_parameters)
    params = mt.compute_parameters(full, lref, mt.MusculotendonSettings.from_mapping({}),
                                   mt.load_sarcomere_lengths(data_dir / "muscle_sarcomere_lengths.csv"))
    d = tmp_path_factory.mktemp("mm")
    tb.write_muscle_table(full, params, d / "muscle_table.csv", d / "muscle_table.schema.json")
    (d / "thorax_substitute.json").write_text(json.dumps({"matrix": thorax.matrix.tolist()}))
    masses = ox.body_masses_for_export({n: b.mesh for n, b in extras["target_bones"].items()},
                                       reference_skeleton, extras["com_by_body"]["thorax"])
    ox.write_osim(d / "lss_muscles.osim", full, params, auxiliary_bodies, masses)
    return full, params, d


def test_real_parameters_positive(model):
    full, params, _ = model
    assert len(params) == 258
    for p in params:
        assert p.max_isometric_force_N > 0 and p.optimal_fibre_length_m > 0 and p.tendon_slack_length_m > 0, p
        assert p.musculotendon_length_m > 0
        assert np.isclose(p.musculotendon_length_m - p.tendon_slack_length_m,
                          p.fibre_ratio * p.musculotendon_length_m * np.cos(p.pennation_rad))
    by = {p.fascicle: p for p in params}
    for f in full.select(side="R"):                               # left parameters = right parameters
        a, b = by[f.name], by[mc.mirror_name(f.name)]
        assert np.isclose(a.max_isometric_force_N, b.max_isometric_force_N, rtol=1e-12)
        assert np.isclose(a.tendon_slack_length_m, b.tendon_slack_length_m, rtol=1e-12)


def test_table_roundtrip_and_schema(model):
    full, params, d = model
    import pandas as pd
    df = pd.read_csv(d / "muscle_table.csv", keep_default_na=False, na_values=[""])
    assert len(df) == full.n_points()
    assert df.groupby("side")["activation_group"].nunique().to_dict() == {"L": 12, "R": 12}
    schema = json.loads((d / "muscle_table.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    v = jsonschema.Draft202012Validator(schema)
    for rec in df.sample(40, random_state=0).to_dict("records"):
        rec = {k: (bool(x) if schema["properties"][k]["type"] == "boolean" else x) for k, x in rec.items()}
        rec["wrap_surfaces"] = rec["wrap_surfaces"] if isinstance(rec["wrap_surfaces"], str) else ""
        rec["corrections"] = rec["corrections"] if isinstance(rec["corrections"], str) else ""
        v.validate(rec)
    back, p2 = tb.read_muscle_table(d / "muscle_table.csv")
    assert back.names == full.names
    for f in full:
        g = back[f.name]
        assert g.bodies == f.bodies and g.wrap == f.wrap
        np.testing.assert_allclose(g.positions_m, f.positions_m, atol=1e-9)
    assert mc.symmetry_error_m(back) <= 1e-9


def test_osim_structure(model, auxiliary_bodies):
    full, params, d = model
    root = ET.parse(d / "lss_muscles.osim").getroot()
    assert root.tag == "OpenSimDocument"
    bodies = root.findall("./Model/BodySet/objects/Body")
    names = {b.get("name") for b in bodies}
    assert names == {"sacrum", "pelvis", "L1", "L2", "L3", "L4", "L5", "thorax", "humerus_r", "humerus_l",
                     "abdominal_plate", "lumbar_wrapping_body"}
    assert len(root.findall("./Model/JointSet/objects/WeldJoint")) == len(bodies)
    muscles = root.findall("./Model/ForceSet/objects/Millard2012EquilibriumMuscle")
    assert len(muscles) == 258
    assert sum(len(m.findall("./GeometryPath/PathPointSet/objects/PathPoint")) for m in muscles) == full.n_points()
    wraps = {w.get("name"): w.tag for w in root.iter() if w.tag in ("WrapEllipsoid", "WrapCylinder")}
    assert wraps == {"thoracic_wrap_r": "WrapEllipsoid", "thoracic_wrap_l": "WrapEllipsoid",
                     "lumbar_wrap": "WrapCylinder"}
    n_pathwraps = sum(len(m.findall("./GeometryPath/PathWrapSet/objects/PathWrap")) for m in muscles)
    assert n_pathwraps == sum(len(f.wrap) for f in full)
    m0 = {m.get("name"): m for m in muscles}["LD_T12_r"]
    assert m0.find("./GeometryPath/PathWrapSet/objects/PathWrap/range").text == "1 2"
    for m in muscles:
        for tag in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length"):
            assert float(m.find(tag).text) > 0
        for pp in m.findall("./GeometryPath/PathPointSet/objects/PathPoint"):
            assert pp.find("socket_parent_frame").text.removeprefix("/bodyset/") in names
    # the left thoracic ellipsoid is exported with Table 1's pose
    aux = auxiliary_bodies
    we = next(w for w in root.iter("WrapEllipsoid") if w.get("name") == "thoracic_wrap_l")
    from scipy.spatial.transform import Rotation
    R = Rotation.from_euler("XYZ", [float(x) for x in we.find("xyz_body_rotation").text.split()]).as_matrix()
    np.testing.assert_allclose(R, aux["thoracic_wrap_l"].rotation, atol=1e-12)


def test_qa_frames(model, tmp_path, auxiliary_bodies):
    full, params, d = model
    aux = auxiliary_bodies
    summ = tb.group_summary_frame(full, params)
    assert len(summ) == 24 and (summ["fascicles"] == summ["table2_fascicles"]).all()
    wc = tb.wrap_contact_frame(full, aux)
    assert len(wc) == sum(len(f.wrap) for f in full) and wc["inside_fraction"].between(0, 1).all()
    mfig.plot_figure1(full.select(side="R"), aux, tmp_path / "fig.png")
    mfig.plot_group_summary(summ, tmp_path / "sum.png")
    assert (tmp_path / "fig.png").stat().st_size > 10000 and (tmp_path / "sum.png").stat().st_size > 5000


def test_stage_functions_end_to_end(resources, christophy_geometry, vhp_geometry, tmp_path, data_dir, reference_skeleton):
    """The four stage entry points chained on files, as the Snakemake rules call them."""
    import pandas as pd

    from preprocessing.core.errors import LSSInputError
    T = _bbox_transforms(christophy_geometry, vhp_geometry, reference_skeleton)
    (tmp_path / "transforms.json").write_text(json.dumps({"bones": {b: {"matrix": M.tolist()} for b, M in T.items()}}))
    reg = pd.DataFrame({"fascicle": ["Ps_L1_VB_r"], "point_index": [0], "body": ["L1"], "mapping_bone": ["L1"],
                        "x_m": [0.01], "y_m": [-0.02], "z_m": [0.19]})
    reg.to_csv(tmp_path / "registered_points.csv", index=False)
    out = {k: tmp_path / v for k, v in {"muscles": "completed.csv", "reference_lengths": "lref.csv",
                                        "thorax_mesh": "thorax.obj", "thorax_transform": "thorax.json",
                                        "body_masses": "masses.csv", "report": "report.json"}.items()}
    record = resources / "reference_data.json"
    data = {"reference_bodies": data_dir / "christophy_reference_bodies.csv",
            "auxiliary": data_dir / "auxiliary_bodies.csv", "transversus": data_dir / "transversus_abdominis.csv"}
    no_ta = mc.CompletionOptions.from_mapping({"include_ta": False})
    full = stage.run_muscle_completion(record, tmp_path / "registered_points.csv", tmp_path / "transforms.json", None,
                                       data, out, no_ta)
    np.testing.assert_allclose(full["Ps_L1_VB_r"].points[0].position_m, [0.01, -0.02, 0.19])
    rep = json.loads(out["report"].read_text())
    assert rep["fascicles"] == {"R": 119, "L": 119} and rep["symmetry_error_m"] <= 1e-9
    tab = {k: tmp_path / v for k, v in {"table": "t.csv", "schema": "t.json", "summary": "s.csv"}.items()}
    params = stage.run_musculotendon_parameters(
        out["muscles"], out["reference_lengths"],
        {"sarcomere": data_dir / "muscle_sarcomere_lengths.csv", "body_masses": data_dir / "body_masses.csv"}, tab,
        mt.MusculotendonSettings.from_mapping({"specific_tension_N_per_cm2": 46}))
    assert len(params) == 238
    s = pd.read_csv(tab["summary"])
    assert len(s) == 22 and (s["fascicles"] == s["table2_fascicles"]).all()
    stage.run_osim_export(tab["table"], out["body_masses"], data["auxiliary"], tmp_path / "m.osim")
    root = ET.parse(tmp_path / "m.osim").getroot()
    assert len(root.findall("./Model/ForceSet/objects/Millard2012EquilibriumMuscle")) == 238
    figs = {"figure1": tmp_path / "f1.png", "summary_plot": tmp_path / "f2.png", "wrap_contact": tmp_path / "w.csv"}
    stage.run_muscle_figures(tab["table"], record, out["thorax_mesh"], data["auxiliary"], figs,
                             stage.FigureOptions.from_mapping({}))
    assert all(p.stat().st_size > 0 for p in figs.values())
    bad = tmp_path / "bad.csv"
    reg.drop(columns=["x_m"]).to_csv(bad, index=False)
    with pytest.raises(LSSInputError, match="bad.csv"):
        stage.run_muscle_completion(record, bad, tmp_path / "transforms.json", None, data, out, no_ta)


def test_export_masses_match_passive_model(christophy_geometry, vhp_geometry, reference_skeleton):
    """L1 and S1 mass properties as the passive model (LSSBase.java: density 1500 kg/m³; divergence theorem)."""
    from preprocessing.registration.bones import target_bone
    meshes = {n: target_bone(vhp_geometry, n).mesh for n in ox.MESH_MASS_BODIES}
    m = ox.body_masses_for_export(meshes, reference_skeleton, np.zeros(3))
    assert abs(m["L1"].mass_kg - 0.10316) < 2e-5 and abs(m["sacrum"].mass_kg - 0.36692) < 2e-5
    np.testing.assert_allclose(m["L1"].com_m, [-0.01549, -0.00001, 0.17981], atol=2e-5)
    np.testing.assert_allclose(np.array(m["L1"].inertia_kg_m2)[[0, 1, 2, 4]] * 1e6, [30.61, 46.16, 47.23, -9.50],
                               atol=0.02)
    assert m["thorax"].mass_kg == pytest.approx(18.619) and "placeholder" in m["thorax"].source
