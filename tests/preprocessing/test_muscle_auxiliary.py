"""Auxiliary bodies of Table 1 (data/auxiliary_bodies.csv) and the thorax-substitute fit."""
from __future__ import annotations

import numpy as np
import pytest

from preprocessing.muscle_model.auxiliary_bodies import body_fixed_rotation, load_auxiliary_bodies
from preprocessing.core.errors import LSSInputError
from preprocessing.core.geometry import fit_sphere
from preprocessing.muscle_model.thorax_substitute import ThoraxTransform, fit_thorax_transform, humeral_head_centre


@pytest.fixture(scope="module")
def aux(auxiliary_bodies):
    return auxiliary_bodies


def test_table1_values(aux):
    assert aux.names == ("abdominal_plate", "lumbar_wrap", "thoracic_wrap_l", "thoracic_wrap_r")
    lw = aux["lumbar_wrap"]
    # row 2 lost its y in text extraction: restored by symmetry
    np.testing.assert_allclose(lw.translation_m, [-0.13935, 0.0, 0.1057])
    np.testing.assert_allclose(lw.rotation_deg, [90, 0, 0])
    assert lw.geometry == "cylinder" and lw.radius_m == 0.085 and lw.length_m == 0.3
    # cylinder axis (local z) turned by Rx(90) into the lateral direction
    np.testing.assert_allclose(lw.axis_w, [0, -1, 0], atol=1e-12)
    ap = aux["abdominal_plate"]
    np.testing.assert_allclose(ap.semi_axes_m, [0.008, 0.05, 0.08])
    np.testing.assert_allclose(ap.translation_m, [0.1345, 0, 0.0488])
    for b in aux:
        assert b.source


def test_thoracic_bodies_are_mirror_images(aux):
    left, right = aux["thoracic_wrap_l"], aux["thoracic_wrap_r"]
    assert left.translation_m[1] > 0 > right.translation_m[1]      # y left
    mir = left.mirrored("m")
    np.testing.assert_allclose(mir.translation_m, right.translation_m, atol=0)
    np.testing.assert_allclose(mir.rotation, right.rotation, atol=1e-12)
    # and as rotation matrices: R_right = M R_left M for every rotation order
    M = np.diag([1.0, -1.0, 1.0])
    for order in ("XYZ", "ZXY", "ZYX"):
        Rl = body_fixed_rotation(np.deg2rad(left.rotation_deg), order)
        Rr = body_fixed_rotation(np.deg2rad(right.rotation_deg), order)
        np.testing.assert_allclose(M @ Rl @ M, Rr, atol=1e-12)


def test_pose_and_implicit_surface(aux):
    rng = np.random.default_rng(1)
    for b in aux:
        R = b.rotation
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(R), 1.0)
        P = rng.normal(size=(20, 3))
        np.testing.assert_allclose(b.to_local(b.to_world(P)), P, atol=1e-12)
        T = b.pose
        np.testing.assert_allclose(P @ T[:3, :3].T + T[:3, 3], b.to_world(P), atol=1e-12)
        assert b.contains(b.translation_m[None])[0]
        if b.geometry == "ellipsoid":
            S = b.surface_point(rng.normal(size=3))
            assert np.isclose(b.implicit(S[None])[0], 1.0)
            assert b.polyline_penetration(np.array([b.translation_m - [1, 0, 0], b.translation_m + [1, 0, 0]])) > 0
            far = b.translation_m + [0, 0, 5.0]
            assert b.polyline_penetration(np.array([far, far + [1, 0, 0]])) == 0.0


def test_bad_table_names_line(tmp_path, data_dir):
    p = tmp_path / "aux.csv"
    text = (data_dir / "auxiliary_bodies.csv").read_text()
    lines = text.splitlines()
    lines[2] = lines[2].replace("cylinder", "cone", 1)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(LSSInputError, match="line 3"):
        load_auxiliary_bodies(p)


def test_thorax_transform_recovers_truth():
    rng = np.random.default_rng(7)
    src = rng.normal(scale=0.1, size=(40, 3))
    truth = ThoraxTransform(np.deg2rad([1.0, -2.0, 1.5]), 1.14, 1.17, np.array([0.01, -0.002, 0.3]),
                            np.array([0.0, 0.0, 0.1]))
    dst = truth.apply(src)
    w = rng.uniform(0.5, 3.0, size=len(src))
    fit = fit_thorax_transform(src, dst, w)
    np.testing.assert_allclose(fit.apply(src), dst, atol=1e-10)
    assert abs(fit.s_h - 1.14) < 1e-9 and abs(fit.s_v - 1.17) < 1e-9
    np.testing.assert_allclose(fit.matrix[:3, :3], truth.matrix[:3, :3], atol=1e-9)
    # AP scale is tied to the lateral scale: an AP-only stretch cannot be fitted exactly
    bad = dst.copy()
    bad[:, 0] *= 1.4
    assert np.abs(fit_thorax_transform(src, bad).apply(src) - bad).max() > 1e-3


def test_sphere_and_humeral_head():
    rng = np.random.default_rng(3)
    c, r = np.array([0.02, -0.19, 0.46]), 0.0257
    d = rng.normal(size=(3000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    P = c + r * d
    c1, r1 = fit_sphere(P)
    np.testing.assert_allclose(c1, c, atol=1e-12)
    assert abs(r1 - r) < 1e-12
    # a humerus-like point set: head sphere on top of a shaft below it
    shaft = np.c_[rng.normal(0.02, 0.004, 2000), rng.normal(-0.19, 0.004, 2000), rng.uniform(0.25, 0.43, 2000)]
    head = P[P[:, 2] > c[2] - 0.5 * r]
    c2, r2 = humeral_head_centre(np.vstack([head, shaft]))
    assert np.linalg.norm(c2 - c) < 1e-3 and abs(r2 - r) < 1e-3


def test_thorax_from_landmark_tables_recovers_truth():
    import pandas as pd

    from preprocessing.muscle_model.thorax_substitute import RECIPE_A_CODES, fit_substitute_thorax_landmarks
    rng = np.random.default_rng(11)
    truth = ThoraxTransform(np.deg2rad([0.1, -1.9, 1.2]), 1.139, 1.166, np.array([0.1, 0.0, -1.2]),
                            np.array([-0.11, 0.0, 1.16]))
    rows_r, rows_t = [], []
    for c in RECIPE_A_CODES:
        p = np.array([-0.11, 0.0, 1.15]) + rng.normal(scale=0.02, size=3)
        rows_r.append(("L1", c, *p))
        rows_t.append(("L1", c, *truth.apply(p[None])[0]))
    for bone, y in (("humerus_r", -0.17), ("humerus_l", 0.166)):
        p = np.array([-0.08, y, 1.385])
        rows_r.append((bone, "HH", *p))
        rows_t.append((bone, "HH", *truth.apply(p[None])[0]))
    rows_r.append(("L2", "VB_c", 0.0, 0.0, 1.1))                   # other bones are ignored
    cols = ["bone", "code", "x_m", "y_m", "z_m"]
    fit = fit_substitute_thorax_landmarks(pd.DataFrame(rows_r, columns=cols), pd.DataFrame(rows_t, columns=cols))
    assert abs(fit.s_h - 1.139) < 1e-9 and abs(fit.s_v - 1.166) < 1e-9
    assert fit.rms_l1_m < 1e-9 and max(fit.residual_hh_m) < 1e-9
    with pytest.raises(ValueError, match="HH"):
        fit_substitute_thorax_landmarks(pd.DataFrame(rows_r[:13], columns=cols), pd.DataFrame(rows_t, columns=cols))
