"""Muscle completion: mirroring, sacral points, wrap mapping, TA, counts (synthetic and real data).

The real-data tests use a stand-in for the registration stage (per-bone bounding-box affines) so
that they test the completion contracts (counts, bodies, symmetry, lengths) without depending on
the registration stage's numbers.
"""
from __future__ import annotations

import numpy as np
import pytest

from preprocessing.muscle_model import completion as mc
from preprocessing.muscle_model.groups import table2_comparison, wrapped_counts
from preprocessing.muscles.muscle_set import Fascicle, MuscleSet, PathPoint, WrapRef
from preprocessing.muscle_model.transversus import (TAOrigin, build_transversus, iliac_crest_points, plate_insertions,
                                                    transverse_process_tip)

TABLE2 = {"QL": 18, "PM": 11, "MF": 25, "IT": 8, "IL": 4, "LT": 21, "LL": 5, "RA": 1, "IO": 6, "EO": 6, "LD": 14}


def _fas(name, side, group, pts, wrap=()):
    return Fascicle(name, side, group, tuple(PathPoint(b, p, k) for b, p, k in pts), wrap=wrap, max_force_N=10.0,
                    fibre_ratio=0.5)


def _synthetic_ref():
    """Three right fascicles in reference_tgt_axes + one left (must be ignored)."""
    fs = [
        _fas("MF_m3t.1_r", "R", "MF", [("pelvis", [-0.1, -0.02, 0.95], "origin"), ("L3", [-0.11, -0.01, 1.07], "insertion")]),
        _fas("LD_R12_r", "R", "LD", [("humerus_r", [-0.08, -0.17, 1.38], "origin"), ("thorax", [-0.15, -0.08, 1.15], "insertion")]),
        _fas("IL_L2_r", "R", "IL", [("pelvis", [-0.12, -0.05, 0.98], "origin"), ("L2", [-0.12, -0.03, 1.10], "insertion")],
             wrap=(WrapRef("Cylinder", -1, -1),)),
        _fas("EO2_r", "R", "EO", [("thorax", [-0.05, -0.1, 1.2], "origin"), ("abdomen", [0.0, -0.04, 1.1], "insertion")]),
        _fas("MF_m3t.1_l", "L", "MF", [("pelvis", [-0.1, 0.02, 0.95], "origin"), ("L3", [-0.11, 0.01, 1.07], "insertion")]),
    ]
    return MuscleSet(tuple(fs), "reference_tgt_axes", "synthetic")


def _shift(t):
    M = np.eye(4)
    M[:3, 3] = t
    return M


def test_assemble_mirror_synthetic():
    ref = _synthetic_ref()
    T = {b: _shift([0.1, 0.0, -1.0]) for b in mc.REGISTERED_BODIES}
    T["sacrum"] = _shift([0.2, 0.0, -1.0])
    thorax = mc.affine(_shift([0.0, 0.0, -0.9]))
    right = mc.assemble_right_side(ref, T, thorax)
    assert right.frame == "target" and right.names == ("MF_m3t.1_r", "LD_R12_r", "IL_L2_r", "EO2_r")
    mf = right["MF_m3t.1_r"]
    assert mf.bodies == ("sacrum", "L3")                                 # labelled pelvis, lies on the sacrum (ChristophyMuscle.txt)
    np.testing.assert_allclose(mf.points[0].position_m, [0.1, -0.02, -0.05])   # sacrum transform used
    ld = right["LD_R12_r"]
    assert ld.wrap == (WrapRef("thoracic_wrap_r", -1, -1),)               # Table 2: 14 LD thoracic
    np.testing.assert_allclose(ld.points[1].position_m, [-0.15, -0.08, 0.25])  # thorax map
    assert right["IL_L2_r"].wrap[0].name == "lumbar_wrap"
    eo = right["EO2_r"]
    assert eo.bodies == ("thorax", "abdominal_plate")
    np.testing.assert_allclose(eo.points[1].position_m, [0.05, -0.04, 0.15])   # mean(pelvis, thorax)
    # registered table overrides the transform for registered bones only
    import pandas as pd
    reg = pd.DataFrame({"fascicle": ["IL_L2_r"], "point_index": [1], "body": ["L2"], "x_m": [1.0], "y_m": [2.0],
                        "z_m": [3.0]})
    r2 = mc.assemble_right_side(ref, T, thorax, reg)
    np.testing.assert_allclose(r2["IL_L2_r"].points[1].position_m, [1, 2, 3])
    full = mc.with_mirrored_left(right)
    assert full.count_by_side() == {"R": 4, "L": 4}
    assert mc.symmetry_error_m(full) <= 1e-12
    ldl = full["LD_R12_l"]
    assert ldl.bodies == ("humerus_l", "thorax") and ldl.wrap[0].name == "thoracic_wrap_l"
    with pytest.raises(ValueError):
        mc.with_mirrored_left(full)


def test_symmetry_check_detects_asymmetry():
    ref = _synthetic_ref()
    T = {b: np.eye(4) for b in mc.REGISTERED_BODIES}
    full = mc.with_mirrored_left(mc.assemble_right_side(ref, T, mc.affine(np.eye(4))))
    f = full["IL_L2_l"]
    moved = f.with_points([f.points[0].moved(f.points[0].position_m + [0, 1e-6, 0]), f.points[1]])
    broken = MuscleSet(tuple(moved if g.name == f.name else g for g in full), "target")
    assert 0.9e-6 < mc.symmetry_error_m(broken) < 1.1e-6


def test_load_transforms_layouts(tmp_path):
    import json

    from preprocessing.core.errors import LSSInputError
    M = _shift([1, 2, 3]).tolist()
    for data in ({"L1": M}, {"bones": {"L1": {"matrix": M, "rms_m": 0.1}}}, {"transforms": {"L1": M}}):
        p = tmp_path / "t.json"
        p.write_text(json.dumps(data))
        np.testing.assert_allclose(mc.load_transforms(p)["L1"], M)
    p.write_text(json.dumps({"L1": [[1, 2], [3, 4]]}))
    with pytest.raises(LSSInputError, match="no 4x4"):
        mc.load_transforms(p)


def test_transversus_synthetic_geometry(auxiliary_bodies, ta_parameters):
    aux = auxiliary_bodies
    plate = aux["abdominal_plate"]
    params = ta_parameters
    ins = plate_insertions(plate, 10, "R")
    assert np.all(ins[:, 1] < 0) and np.all(np.diff(ins[:, 2]) < 0)
    np.testing.assert_allclose(plate.to_local(ins)[:, 0], 0, atol=1e-12)   # on the plate mid-plane margin
    origins = [TAOrigin(f"TA_X{k}", "costal" if k < 4 else "iliac_crest", "thorax" if k < 4 else "pelvis",
                        np.array([0.05 - 0.02 * k, -0.12, 0.25 - 0.025 * k])) for k in range(10)]
    ta = build_transversus(origins, plate, 0.14, params)
    assert len(ta) == 10 and all(f.side == "R" and f.group == "TA" for f in ta)
    for f in ta:
        assert f.points[-1].body == "abdominal_plate"
        assert (f.n_points == 3) == (f.points[0].position_m[0] < 0)        # via only for posterior origins
        assert np.isclose(sum(f.raw["pcsa"].value for f in ta), params["pcsa_per_side_cm2"].as_float())
    # upper fascicles run about horizontally, lower ones inferomedially (insertion below origin)
    drop = [f.points[0].position_m[2] - f.points[-1].position_m[2] for f in ta]
    assert drop[-1] > 0
    with pytest.raises(ValueError, match="10 origins"):
        build_transversus(origins[:9], plate, 0.14, params)
    assert not params["pcsa_per_side_cm2"].sourced and params["fascicles_per_side"].sourced


def test_origin_recipes_synthetic():
    rng = np.random.default_rng(0)
    V = rng.uniform(-0.03, 0.03, size=(5000, 3))
    V[:10] = [0.0, -0.05, 0.0]
    np.testing.assert_allclose(transverse_process_tip(V, "R"), [0, -0.05, 0], atol=1e-12)
    # a semicircular "crest": z = 0.05 + 0.02 cos, over x, at y = -0.12
    t = np.linspace(0, np.pi, 400)
    crest = np.c_[0.06 * np.cos(t), np.full_like(t, -0.12), 0.05 + 0.02 * np.sin(t)]
    body = np.c_[rng.uniform(-0.06, 0.06, 3000), rng.uniform(-0.13, -0.05, 3000), rng.uniform(-0.1, 0.04, 3000)]
    P = np.vstack([crest, body, body * [1, -1, 1]])
    pts = iliac_crest_points(P, [0.0, 1.0], "R", bin_m=0.002)
    assert pts[0][0] > 0.05 and pts[1][0] < -0.05 and np.all(pts[:, 1] < 0)


# --- real data ---------------------------------------------------------------------------------

def _bbox_transforms(cg, vg, sk):
    from preprocessing.registration.bones import REGISTERED_BONES, reference_bone, target_bone
    out = {}
    for n in REGISTERED_BONES:
        r, t = reference_bone(cg, n, sk).mesh.vertices, target_bone(vg, n).mesh.vertices
        s = (t.max(0) - t.min(0)) / (r.max(0) - r.min(0))
        M = np.eye(4)
        M[:3, :3] = np.diag(s)
        M[:3, 3] = (t.max(0) + t.min(0)) / 2 - s * (r.max(0) + r.min(0)) / 2
        out[n] = M
    return out


@pytest.fixture(scope="module")
def built(christophy_geometry, vhp_geometry, reference_skeleton, auxiliary_bodies, ta_parameters):
    T = _bbox_transforms(christophy_geometry, vhp_geometry, reference_skeleton)
    return mc.build_completed_model(christophy_geometry, vhp_geometry, T, reference_skeleton, auxiliary_bodies,
                                    ta_parameters, include_ta=True), T


def test_real_counts_symmetry_lengths(built):
    (full, thorax, lref, extras), _ = built
    assert full.count_by_side() == {"R": 129, "L": 129}
    for side in ("R", "L"):
        assert full.count_by_group(side) == {**TABLE2, "TA": 10}
    assert mc.symmetry_error_m(full) <= 1e-9
    lengths = np.array([f.path_length_m() for f in full])
    assert np.all(lengths > 0.005)
    seg = np.concatenate([np.linalg.norm(np.diff(f.positions_m, axis=0), axis=1) for f in full])
    assert seg.min() > 0
    for f in full.select(side="R"):
        if f.group != "RA":
            assert f.positions_m[:, 1].mean() < 0, f.name          # right = y < 0 in the target frame
        assert set(f.bodies) <= {"L1", "L2", "L3", "L4", "L5", "sacrum", "pelvis", "thorax", "humerus_r",
                                 "abdominal_plate"}, f.name
    for name in ("MF_m3t.1_r", "MF_m4t.3_r", "MF_m5.laminar_r"):
        assert "pelvis" not in full[name].bodies and "sacrum" in full[name].bodies
    assert all(lref[f.name] > 0 for f in full if f.group != "TA")


def test_real_thorax_substitute_matches_an_independent_fit(built):
    (_, thorax, _, extras), _ = built
    # values from an independent fit with the same recipe-A landmarks: s_h 1.139, s_v 1.166, rotation ≈ (0.1, -1.9, 1.2) deg, HH ≈ 2 mm
    assert abs(thorax.s_h - 1.139) < 0.02 and abs(thorax.s_v - 1.166) < 0.02
    assert np.all(np.abs(thorax.rotation_deg - [0.1, -1.9, 1.2]) < 1.0)
    assert max(thorax.residual_hh_m) < 0.005
    z = extras["thorax_mesh"].vertices[:, 2]
    assert 0.12 < z.min() < 0.2 and 0.45 < z.max() < 0.6


def test_real_wraps_and_table2(built):
    (full, *_), _ = built
    w = wrapped_counts(full, "R")
    assert w["LD"][1] == 14 and w["LT"][1] == 5                     # thoracic counts = Table 2
    assert w["IL"][0] == 4 and w["LL"][0] == 1                      # lumbar counts that match Table 2
    assert w["IT"][0] == 2 and w["LT"][0] == 1                      # reference data (Table 2: 7, 2) – documented
    assert w["TA"] == (0, 0)
    assert wrapped_counts(full, "L") == w
    rows = {r["group"]: r for r in table2_comparison(full)}
    assert all(r["fascicles"] == r["table2_fascicles"] for r in rows.values())


def test_real_ta_geometry(built, auxiliary_bodies):
    (full, _, _, extras), _ = built
    ta = full.select(group="TA", side="R")
    assert len(ta) == 10
    regions = [o.region for o in extras["ta_origins"]]
    assert regions.count("costal") == 4 and regions.count("thoracolumbar_fascia") == 3
    for f in ta:
        P = f.positions_m
        assert np.all(P[:, 1] < 0), f.name
        assert f.points[-1].body == "abdominal_plate"
    aux = auxiliary_bodies
    for f in ta:                                                   # insertion on the plate margin
        loc = aux["abdominal_plate"].to_local(f.positions_m[-1:])[0]
        assert abs(loc[0]) < 1e-12


def test_real_without_ta(christophy_geometry, vhp_geometry, built, reference_skeleton, auxiliary_bodies):
    _, T = built
    full, *_ = mc.build_completed_model(christophy_geometry, vhp_geometry, T, reference_skeleton, auxiliary_bodies,
                                        None, include_ta=False)
    assert full.count_by_side() == {"R": 119, "L": 119}
    assert full.count_by_group("R") == TABLE2
    assert mc.symmetry_error_m(full) <= 1e-9


def test_plate_correspondence(auxiliary_bodies):
    plate = auxiliary_bodies["abdominal_plate"]
    c, a = np.array([-0.008, 0.0, 1.091]), np.array([0.01, 0.05, 0.08])
    f = mc.plate_correspondence(c, a, plate)
    np.testing.assert_allclose(f(c[None])[0], plate.translation_m, atol=1e-12)
    # a point on the REF plate surface lands on the target plate surface
    d = np.array([0.3, -0.5, 0.6])
    d /= np.linalg.norm(d)
    p = c + d * a
    assert np.isclose(plate.implicit(f(p[None]))[0], 1.0)


def test_real_abdomen_points_on_plate(built, auxiliary_bodies):
    (full, *_), _ = built
    plate = auxiliary_bodies["abdominal_plate"]
    pts = np.array([p.position_m for f in full.select(side="R") if f.group in ("EO", "IO")
                    for p in f.points if p.body == "abdominal_plate"])
    assert len(pts) == 7                                            # EO1-EO4, IO1-IO3 (REF Abdomen points)
    # REF points lie within a few mm of the 10 mm thin REF plate (normalised radius 0.95-1.43, front half);
    # the correspondence keeps the normalised coordinates
    assert np.all(plate.implicit(pts) < 1.5) and np.all(plate.to_local(pts)[:, 0] > 0)
    assert np.all(np.abs(plate.to_local(pts)[:, 1:]) < 1.1 * plate.semi_axes_m[1:])


def test_rectus_redirected_over_plate(built, auxiliary_bodies):
    (full, *_), _ = built
    plate = auxiliary_bodies["abdominal_plate"]
    for name in ("rect_abd_r", "rect_abd_l"):
        ra = full[name]
        assert ra.n_points == 3 and ra.points[1].body == "abdominal_plate" and ra.points[1].kind == "via"
        assert np.isclose(plate.implicit(ra.positions_m[1:2])[0], 1.0)           # on the plate surface
        assert plate.to_local(ra.positions_m[1:2])[0, 0] > 0                     # anterior side
    assert wrapped_counts(full)["RA"] == (0, 0)
