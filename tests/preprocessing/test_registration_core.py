"""Registration (Remus et al. 2023, §2.2: landmarks, repeatability, per-bone affine, surface projection):
transform recovery, pose equivariance, repeatability determinism,
user overrides, config schema, and the end-to-end outputs on the real data (fast settings)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import trimesh

from preprocessing.registration import landmarks as lmk
from preprocessing.registration import affine as rg
from analysis.stages import registration as st
from preprocessing.core.errors import LSSInputError
from preprocessing.registration.bones import REGISTERED_BONES, load_bones

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def target_bones(vhp_geometry):
    return load_bones("target", vhp_geometry)


@pytest.fixture(scope="module")
def reference_bones(christophy_geometry, reference_skeleton):
    return load_bones("reference", christophy_geometry, reference_skeleton)


def _affine(rng):
    A = np.eye(4)
    A[:3, :3] = np.diag([1.35, 1.28, 1.31]) + 0.05 * rng.normal(size=(3, 3))
    A[:3, 3] = [0.10, -0.02, -1.0]
    return A


def test_affine_of_mesh_and_landmarks_recovered_exactly(reference_bones):
    """Landmarks of a REF bone and the same landmarks after a known affine give back that affine."""
    rng = np.random.default_rng(7)
    A = _affine(rng)
    mesh = reference_bones["L3"].mesh
    X = np.array(list(lmk.detect(mesh, "L3").values()))
    moved = trimesh.Trimesh(rg.apply_transform(A, mesh.vertices), mesh.faces, process=False)
    # the moved mesh's vertices are the affine image of the original vertices
    assert np.allclose(moved.vertices, mesh.vertices @ A[:3, :3].T + A[:3, 3])
    T = rg.fit_affine(X, rg.apply_transform(A, X))
    assert np.allclose(T, A, atol=1e-10)
    # a similarity is recovered exactly by the similarity fit
    Rm = rg.random_rotation(rng, 0.4)
    S = rg.rigid(1.24 * Rm, np.array([0.01, 0.0, -1.2]))
    assert np.allclose(rg.fit_similarity(X, rg.apply_transform(S, X)), S, atol=1e-10)
    # BoneFit residuals vanish and LOO errors vanish for exact data
    names = [f"L3_{k}" for k in range(len(X))]
    ref = {n: lmk.Landmark(n, "x", "L3", x, "t") for n, x in zip(names, X)}
    tgt = {n: lmk.Landmark(n, "x", "L3", y, "t") for n, y in zip(names, rg.apply_transform(A, X))}
    f = rg.fit_bone("L3", ref, tgt, names, "affine")
    assert f.rms_m < 1e-12 and f.loo_max_m < 1e-10
    with pytest.raises(ValueError, match="coplanar"):
        rg.fit_affine(X * [1, 0, 1], X)


def test_register_bone_pair_recovers_scaling(reference_bones):
    """Any bone pair: landmark both meshes with one recipe and fit. A REF L2 scaled by 1.3 (the REF→TGT
    lumbar size ratio: TGT vertebrae are 1.28–1.42x the scaled REF ones) and shifted in the sagittal plane is recovered to 2 %; the recipes'
    absolute constants (2 mm bands, 4–35 mm articular window) are not scale invariant, hence not exact."""
    mesh = reference_bones["L2"].mesh
    c = mesh.vertices.mean(axis=0)
    S = rg.rigid(1.3 * np.eye(3), np.array([0.1, 0.0, -1.0]) + c - 1.3 * c)
    moved = trimesh.Trimesh(rg.apply_transform(S, mesh.vertices), mesh.faces, process=False)
    f = rg.register_bone_pair(mesh, moved, "L2", model="similarity")
    assert f.n_landmarks == 13 and f.rms_m < 5e-3
    assert f.singular_values[0] == pytest.approx(1.3, rel=0.02)
    assert np.allclose(rg.apply_transform(f.matrix, c[None])[0], rg.apply_transform(S, c[None])[0], atol=2e-3)
    g = rg.register_bone_pair(mesh, moved, "L2", model="affine", names=["VB_c", "VB_sup", "VB_inf", "VB_ant",
                                                                         "VB_post", "SP_tip", "TP_L", "TP_R"])
    assert g.n_landmarks == 8 and g.rms_m < 2e-3


def test_fit_residual_matches_noise():
    rng = np.random.default_rng(3)
    X = rng.uniform(-0.05, 0.05, size=(40, 3))
    A = _affine(rng)
    noise = 1e-3
    Y = rg.apply_transform(A, X) + rng.normal(scale=noise, size=X.shape)
    T = rg.fit_affine(X, Y)
    rms = np.sqrt(np.mean(np.sum((rg.apply_transform(T, X) - Y) ** 2, axis=1)))
    expected = noise * np.sqrt(3 * (40 - 4) / 40)   # 12 parameters absorb part of the noise
    assert rms == pytest.approx(expected, rel=0.25)


@pytest.mark.parametrize("bone", ["L3", "pelvis", "humerus_r"])
def test_detection_moves_with_rigidly_moved_mesh(target_bones, bone):
    """Announced rigid motion: landmarks move exactly with the mesh; a small unannounced re-pose
    moves the robust landmarks by no more than a few millimetres."""
    rng = np.random.default_rng(11)
    mesh = target_bones[bone].mesh
    base = lmk.detect(mesh, bone)
    assert len(base) == {"L3": 13, "pelvis": 11, "humerus_r": 5}[bone]
    T = rg.rigid(rg.random_rotation(rng, np.radians(40)), np.array([0.3, -0.2, 0.5]))
    moved = trimesh.Trimesh(rg.apply_transform(T, mesh.vertices), mesh.faces, process=False)
    got = lmk.detect(moved, bone, pose=T)
    for k, p in base.items():
        assert np.allclose(got[k], rg.apply_transform(T, p[None])[0], atol=1e-9), k
    # unannounced 2 degree re-pose about the centroid
    c = mesh.vertices.mean(axis=0)
    Rm = rg.random_rotation(rng, np.radians(2.0))
    T2 = rg.rigid(Rm, c - Rm @ c)
    got2 = lmk.detect(trimesh.Trimesh(rg.apply_transform(T2, mesh.vertices), mesh.faces, process=False), bone)
    robust = {"L3": ["VB_c", "VB_sup", "VB_inf", "TP_L", "TP_R"], "pelvis": ["PS", "PSIS_L", "PSIS_R"],
              "humerus_r": ["HH", "SH100"]}[bone]
    Ti = np.linalg.inv(T2)
    for k in robust:
        assert np.linalg.norm(rg.apply_transform(Ti, got2[k][None])[0] - base[k]) < 4e-3, k


def test_target_landmarks_match_reference_values_and_lssbase(target_bones):
    """TGT L3 SP_tip/TP_L within 0.6 mm of reference values computed independently with the same recipe
    on ``L3_Schrumpfverpacken.obj``; automatic VB_ant within 1.5 mm of the hand-picked ``L?_antC``
    markers of ``LSSBase.java`` (RemusR9/artisynth_lumbosacralSpineModel)."""
    L = {b: lmk.detect(target_bones[b].mesh, b) for b in ("L1", "L3", "L5")}
    antC = {"L1": (0.01533, 0, 0.18954), "L3": (0.03362, 0, 0.10722), "L5": (0.02749, 0, 0.01780)}
    for b, p in antC.items():
        assert np.linalg.norm(L[b]["VB_ant"] - p) < 1.5e-3
    assert np.allclose(L["L3"]["SP_tip"], [-0.0561, 0, 0.0806], atol=6e-4)
    assert np.allclose(L["L3"]["TP_L"], [-0.0168, 0.0466, 0.1069], atol=6e-4)
    s = lmk.detect(target_bones["sacrum"].mesh, "sacrum", context={"L5_VB_inf": L["L5"]["VB_inf"]})
    # S1 endplate centre vs mid-point of the LSSBase.java markers FM_S1_supAnte/FM_S1_supPost (-0.7, 0, 0.5) mm
    assert np.linalg.norm(s["S1_sup"] - [-0.0007, 0, 0.0005]) < 3e-3
    with pytest.raises(lmk.LandmarkError, match="L5 inferior endplate"):
        lmk.detect(target_bones["sacrum"].mesh, "sacrum")


def test_vertebra_recipe_applies_to_thoracic(christophy_geometry, reference_skeleton):
    """The recipe machinery works on any vertebra, e.g. REF T12: VB_c within 1 mm of a reference value
    computed independently with the same recipe on ``thoracic12_s.obj`` (x0.87, LumbarSpineBaseDemo.java)."""
    from preprocessing.muscles.reference_skeleton import ref_to_tgt
    from preprocessing.registration.bones import load_obj

    sk = reference_skeleton
    m = load_obj(christophy_geometry / "thoracic12_s.obj")
    mesh = trimesh.Trimesh(ref_to_tgt(sk["thorax"].mesh_to_world(m.vertices)), m.faces, process=False)
    got = lmk.detect(mesh, "T12")
    assert np.allclose(got["VB_c"] * 1e3, [-122.1, 0, 1174.9], atol=1.0)
    assert lmk.landmark_name("T12", "SP_tip") == "T12_spinous_process_tip"


def test_user_landmark_override(tmp_path, target_bones):
    p = tmp_path / "target_L3.csv"
    p.write_text("name,x_m,y_m,z_m\nL3_spinous_process_tip,-0.05,0,0.08\nVB_c,0.014,0,0.106\n")
    lms = rg.detect_skeleton({"L3": target_bones["L3"]}, "target", tmp_path)
    assert np.allclose(lms["L3"]["L3_spinous_process_tip"].position_m, [-0.05, 0, 0.08])
    assert lms["L3"]["L3_vertebral_body_centre"].source == f"user:{p}"
    assert lms["L3"]["L3_laminar_junction"].source == "auto:vertebra"
    p.write_text("name,x_m,y_m,z_m\nL3_nose_tip,0,0,0\n")
    with pytest.raises(LSSInputError, match="unknown landmark") as ei:
        rg.detect_skeleton({"L3": target_bones["L3"]}, "target", tmp_path)
    assert ei.value.line == 2
    p.write_text("name,x,y,z\n")
    with pytest.raises(LSSInputError, match="header"):
        rg.detect_skeleton({"L3": target_bones["L3"]}, "target", tmp_path)


def test_repeatability_seeded_and_pairs(target_bones):
    cfg = rg.RegistrationConfig(n_perturbations=1)
    bones = {"L4": target_bones["L4"]}
    base = rg.detect_skeleton(bones, "target")
    a = rg.repeatability(bones, "target", base, cfg)
    b = rg.repeatability(bones, "target", base, cfg)
    pd.testing.assert_frame_equal(a, b)
    assert (a["n_runs"] == 4).all() and (a["rms_from_mean_m"] >= 0).all()
    # flagging one side of a pair excludes both sides, on both skeletons' names
    rep = pd.concat([a.assign(skeleton="target"), a.assign(skeleton="reference")])
    rep.loc[rep["name"] == "L4_transverse_process_tip_L", "rms_from_mean_m"] = 1.0
    sets = rg.registration_sets(rep, 0.004, rg.DEFAULT_MODELS)
    assert "L4_transverse_process_tip_L" not in sets["L4"] and "L4_transverse_process_tip_R" not in sets["L4"]
    assert "L4_vertebral_body_centre" in sets["L4"]


def test_registration_sets_stay_well_posed():
    """If only midline (coplanar) landmarks pass, flagged lateral pairs are added back for an affine."""
    names = ["B_vertebral_body_centre", "B_superior_endplate_centre", "B_inferior_endplate_centre",
             "B_spinous_process_tip", "B_laminar_junction", "B_vertebral_body_anterior_wall_midpoint",
             "B_transverse_process_tip_L", "B_transverse_process_tip_R"]
    pos = {n: np.array([x, 0.0, z]) for n, (x, z) in zip(names[:6], [(0, 0), (0, .01), (0, -.01), (-.05, -.01),
                                                                       (-.02, 0), (.02, 0)])}
    pos["B_transverse_process_tip_L"] = np.array([-.02, .03, 0])
    pos["B_transverse_process_tip_R"] = np.array([-.02, -.03, 0])
    rms = [0.001] * 6 + [0.009, 0.008]
    rep = pd.DataFrame({"bone": "B", "name": names, "rms_from_mean_m": rms})
    loose = rg.registration_sets(rep, 0.004, {"B": "affine"})
    assert loose["B"] == names[:6]                       # count alone is satisfied
    safe = rg.registration_sets(rep, 0.004, {"B": "affine"}, {"B": pos})
    assert set(safe["B"]) == set(names)                  # the TP pair is added back as a pair
    T = rg.fit_affine(np.array([pos[n] for n in safe["B"]]), np.array([pos[n] for n in safe["B"]]))
    assert np.allclose(T, np.eye(4))


def test_registration_schema():
    import yaml

    from preprocessing.core.configuration import load_schema, validate_section

    schema = load_schema(ROOT / "workflow" / "schemas" / "registration.schema.yaml")
    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())["registration"]
    validate_section(cfg, schema, "registration")
    rc = rg.RegistrationConfig.from_mapping(cfg)
    assert rc.models["sacrum"] == "similarity"
    filled = validate_section({}, schema, "registration")
    assert rg.RegistrationConfig.from_mapping(filled) == rg.RegistrationConfig()
    with pytest.raises(LSSInputError, match="registration.jitter"):
        validate_section({"jitter": 1}, schema, "registration")
    with pytest.raises(LSSInputError, match="repeatability_threshold_m"):
        validate_section({"repeatability_threshold_m": -1}, schema, "registration")


# --- end to end on the real data ------------------------------------------------------------------

@pytest.fixture(scope="module")
def stages(tmp_path_factory, resources):
    out = tmp_path_factory.mktemp("registration")
    cfg = rg.RegistrationConfig(n_perturbations=1)
    record = resources / "reference_data.json"
    lm = {"reference": out / "landmarks_reference.csv", "target": out / "landmarks_target.csv"}
    bodies = ROOT / "data" / "christophy_reference_bodies.csv"
    st.run_landmarks(record, bodies, lm, cfg)
    st.run_landmark_repeatability(record, bodies, lm, out / "rep.csv", cfg, progress=False)
    files = {"transforms": out / "transforms.json", "residuals": out / "res.csv",
             "landmark_residuals": out / "lres.csv", "affine_points": out / "aff.csv", "plots": out / "plots"}
    st.run_affine_registration(record, lm, out / "rep.csv", ROOT / "data" / "christophy_reference_bodies.csv", files, cfg)
    st.run_surface_projection(record, files["affine_points"], {"registered_points": out / "registered_points.csv",
                                                      "projection_distances": out / "proj.csv"}, cfg)
    return out, cfg


def test_outputs_and_residuals(stages):
    out, _ = stages
    res = pd.read_csv(out / "res.csv").set_index("bone")
    assert list(res.index) == list(REGISTERED_BONES)
    assert set(res["model"]) == {"affine", "similarity"} and res.loc["sacrum", "model"] == "similarity"
    # lumbar affine residuals at the REF resolution limit (about half the 7.9 mm mean REF edge length)
    assert (res.loc[["L1", "L2", "L3", "L4", "L5"], "rms_m"] < 5e-3).all()
    assert (res["loo_rms_m"] >= res["rms_m"]).all()
    tr = json.loads((out / "transforms.json").read_text())
    for b in REGISTERED_BONES:
        M = np.array(tr["bones"][b]["matrix"])
        assert M.shape == (4, 4) and np.allclose(M[3], [0, 0, 0, 1])
        assert np.linalg.det(M[:3, :3]) > 0   # no reflection
    # lumbar scale 1.1-1.5 (TGT vertebrae are about 1.3-1.4x the scaled REF ones)
    for b in ("L1", "L2", "L3", "L4", "L5"):
        sv = np.array(tr["bones"][b]["singular_values"])
        assert (sv > 1.0).all() and (sv < 1.6).all()
    for b in REGISTERED_BONES:
        assert (out / "plots" / f"{b}.png").stat().st_size > 10_000


def test_segment_to_target_matches_points(stages, resources, reference_skeleton):
    out, _ = stages
    from preprocessing.muscles.christophy import read_christophy_muscles
    from preprocessing.acquisition.reference_data import christophy_geometry

    tr = json.loads((out / "transforms.json").read_text())["bones"]
    pts = pd.read_csv(out / "registered_points.csv")
    ms = read_christophy_muscles(christophy_geometry(resources) / "ChristophyMuscle.txt", reference_skeleton)
    f = ms["Ps_L3_TP_r"]
    row = pts[(pts["fascicle"] == "Ps_L3_TP_r") & (pts["point_index"] == 0)].iloc[0]
    M = np.array(tr["L3"]["segment_to_target"])
    p = M[:3, :3] @ f.points[0].position_m + M[:3, 3]
    assert np.allclose(p, row[["x_affine_m", "y_affine_m", "z_affine_m"]].to_numpy(float), atol=1e-12)


def test_projection_onto_bones(stages, target_bones):
    out, cfg = stages
    pts = pd.read_csv(out / "registered_points.csv", keep_default_na=True)
    assert len(pts) == 644
    reg = pts[pts["status"] == "registered"]
    assert set(pts.loc[pts["status"] != "registered", "body"]) == {"thorax", "abdomen"}
    proj = reg[reg["kind"] != "via"]
    assert proj["projected"].all() and not reg.loc[reg["kind"] == "via", "projected"].any()
    # every projected attachment lies on its target bone surface (within 1 µm)
    assert set(proj["mapping_bone"]) == set(REGISTERED_BONES)
    for b, g in proj.groupby("mapping_bone"):
        xyz = g[["x_m", "y_m", "z_m"]].to_numpy(float)
        _, d, _ = trimesh.proximity.closest_point(target_bones[b].mesh, xyz)
        assert d.max() < 1e-6, b
        before = g[["x_affine_m", "y_affine_m", "z_affine_m"]].to_numpy(float)
        assert np.allclose(np.linalg.norm(xyz - before, axis=1), g["moved_m"], atol=1e-9)
    # via points stay where the transform put them
    via = reg[reg["kind"] == "via"]
    assert np.allclose(via[["x_m", "y_m", "z_m"]].to_numpy(float),
                       via[["x_affine_m", "y_affine_m", "z_affine_m"]].to_numpy(float))
    # flagged = moved beyond the threshold; the psoas' simplified pelvic insertion (one point shared by
    # all 11 PM fascicles of a side, 22 mm off the REF bone) is among them, on-bone attachments mostly are not
    assert (proj["flagged"] == (proj["moved_m"] > cfg.projection_flag_threshold_m)).all()
    ps = proj[(proj["group"] == "PM") & (proj["body"] == "pelvis")]
    assert len(ps) == 22 and ps["flagged"].all()
    on_bone = proj[(proj["ref_bone_distance_m"] < 3e-3) & (proj["group"] != "PM")]
    assert np.median(on_bone["moved_m"]) < 5e-3
    # MF 'pelvis' points lying on the sacrum (MF_m3t.*, MF_m4t.2/.3, MF_m5.laminar) use the sacrum transform
    mf = pts[pts["fascicle"].isin(["MF_m3t.1_r", "MF_m5.laminar_r"]) & (pts["body"] == "pelvis")]
    assert len(mf) == 2 and (mf["mapping_bone"] == "sacrum").all()
    assert ((pts["body"] == "pelvis") & (pts["mapping_bone"] == "sacrum")).sum() == 12
    d = pd.read_csv(out / "proj.csv")
    assert set(d["group"]) >= {"PM", "MF", "QL", "LD", "LL"}


def test_erector_spinae_extend_about_L45(stages):
    """Back extensors crossing L4/L5 produce extension (−y moment, TGT axes) about the L4/5 centre."""
    out, _ = stages
    lm = pd.read_csv(out / "landmarks_target.csv").set_index("name")
    c = 0.5 * (lm.loc["L4_inferior_endplate_centre", ["x_m", "y_m", "z_m"]].to_numpy(float)
               + lm.loc["L5_superior_endplate_centre", ["x_m", "y_m", "z_m"]].to_numpy(float))
    pts = pd.read_csv(out / "registered_points.csv")
    below, above = {"L5", "sacrum", "pelvis"}, {"L1", "L2", "L3", "L4", "thorax"}
    n = 0
    for name, g in pts[pts["group"].isin(["IL", "IT", "LT", "LL", "MF"])].groupby("fascicle"):
        g = g.sort_values("point_index")
        bodies = list(g["body"])
        xyz = g[["x_m", "y_m", "z_m"]].to_numpy(float)
        for i in range(len(g) - 1):
            lo, hi = (i, i + 1) if bodies[i] in below and bodies[i + 1] in above else \
                     (i + 1, i) if bodies[i + 1] in below and bodies[i] in above else (None, None)
            if lo is None or not np.isfinite(xyz[[lo, hi]]).all():
                continue
            m = rg.sagittal_moment_about(xyz, c, hi, lo)
            assert m < 0, f"{name}: moment {m:+.4f} N·m per N is not extension"
            assert xyz[hi, 0] < c[0], f"{name}: upper attachment not posterior of the joint"
            n += 1
    assert n >= 40
