"""Active-model body table (Remus et al. 2023, Sect. 2.1-2.5) on the real passive rows and reference meshes."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from preprocessing.core.errors import LSSInputError
from preprocessing.core.meshes import mass_properties as mesh_mass_properties
from preprocessing.core.meshes import read_obj
from preprocessing.mocap.chain import TABLE3, APChainGeometry, chain_poses, joint_coordinates, trunk_rotation
from sim.bodies import active_bodies as ab
from sim.bodies import lumbar_wrap as lw
from sim.bodies.multibody import absolute_mass_matrix, build_multibody, kinematics, mass_properties
from sim.model.spine import VERTEBRAE, vertebra_bodies

D = np.pi / 180


@pytest.fixture(scope="module")
def params(data_dir):
    return ab.load_segment_parameters(data_dir / "segment_parameters.csv")


@pytest.fixture(scope="module")
def passive_rows(data):
    props = {v: mass_properties(data.vertebrae[v].whole, data.vertebrae[v].body) for v in VERTEBRAE}
    return vertebra_bodies(props, ("L1", "L2", "L3", "L4", "L5"))


@pytest.fixture(scope="module")
def geom(christophy_geometry, vhp_geometry, reference_skeleton, tmp_path_factory):
    # an explicit substitute-thorax transform: the identity (the real one is a registration output); the
    # placement rules are what is tested here, the transform is only applied
    p = tmp_path_factory.mktemp("thorax") / "thorax_substitute.json"
    p.write_text('{"matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,-0.95],[0,0,0,1]]}')
    rb = Path(vhp_geometry) / "RB"
    return ab.thorax_geometry_from_files(christophy_geometry, reference_skeleton, p, rb / "Humerus_l.obj",
                                         rb / "Humerus_r.obj")


@pytest.fixture(scope="module")
def table(passive_rows, params, geom, auxiliary_bodies):
    return ab.build_active_table(passive_rows, params, geom, auxiliary_bodies, TABLE3)


@pytest.fixture(scope="module")
def mb(table):
    return build_multibody(table.bodies, gravity=table.gravity)


# ------------------------------------------------------------------------------------------- data table
def test_segment_table_values_and_gaps(params):
    pct = [params.value(f"T{i}", "mass_percent_bm") for i in range(1, 13)]
    lum = [params.value(v, "mass_percent_bm") for v in ab.LUMBAR]
    assert np.isclose(100 * (sum(pct) + sum(lum)), 30.9)            # Pearsall 1996: T1-L5 = 30.9 % BM
    # the Pearsall grams are % BM x the 70.8 kg mean subject to within the printed rounding (0.05 %)
    assert abs(params.value("L5", "mass_percent_bm") * 70.8 - 1.8238) < 0.0005 * 70.8
    assert params.value("head", "mass_percent_bm") == pytest.approx(0.0694)
    assert params.value("deleva1996_male", "body_mass") == 73.0
    gaps = {(g["segment"], g["parameter"]) for g in params.not_sourced()}
    assert gaps == {("visible_human_male", "body_mass"), ("visible_human_male", "stature")}
    with pytest.raises(LSSInputError, match="not sourced"):
        params.value("visible_human_male", "body_mass")


def test_segment_table_rejects_gap_without_note(tmp_path, data_dir):
    text = (data_dir / "segment_parameters.csv").read_text().replace("not sourced: no stored source gives the Visible",
                                                                      "no stored source gives the Visible")
    p = tmp_path / "s.csv"
    p.write_text(text)
    with pytest.raises(LSSInputError, match="not sourced"):
        ab.load_segment_parameters(p)


def test_vertebral_body_rule_on_vhp_lumbar(vhp_geometry):
    """The anterior-half rule reproduces the VHP vertebral-body centroids (separate body meshes) to 3.5 mm."""
    rb = Path(vhp_geometry) / "RB"
    for v in ab.LUMBAR:
        whole = np.asarray(read_obj(rb / f"{v}_Schrumpfverpacken.obj").vertices, float)
        vb = mesh_mass_properties(read_obj(rb / f"{v}_body.obj"), 1500.0)[1]
        assert np.linalg.norm(ab.vertebral_body_centroid(whole) - vb) < 3.5e-3, v


# ------------------------------------------------------------------------------------------- masses
def test_body_mass_substitute_and_option(table, passive_rows, params, geom, auxiliary_bodies):
    assert table.body_mass_kg == 73.0 and "substitute" in table.body_mass_source
    assert "substitute" in ab.body_summary(table.bodies, table.sources)[
        [b.name for b in table.bodies].index("thorax")]["source"]
    t80 = ab.build_active_table(passive_rows, params, geom, auxiliary_bodies, TABLE3, ab.ActiveBodyOptions(body_mass_kg=80.0))
    m73 = {b.name: b.mass for b in table.bodies}
    m80 = {b.name: b.mass for b in t80.bodies}
    for n in ab.LUMBAR + ("thorax",):
        assert m80[n] == pytest.approx(m73[n] * 80.0 / 73.0, rel=1e-12)


def test_lumbar_rows_extend_passive(table, passive_rows, params):
    rows = {b.name: b for b in table.bodies}
    for p in passive_rows:
        b = rows[p.name]
        assert b.kind == p.kind and b.parent == p.parent and b.damping == p.damping
        assert np.array_equal(b.origin_ref, p.origin_ref)
        if p.name in ab.LUMBAR:
            assert b.mass == pytest.approx(params.value(p.name, "mass_percent_bm") * 73.0)
            d = b.com_ref - b.origin_ref
            assert d[0] == pytest.approx(params.value(p.name, "com_anterior_of_vertebral_centroid"))
            assert np.allclose(d[1:], 0.0)
            assert b.inertia[0, 0] == pytest.approx(params.value(p.name, "inertia_ap_axis") * 73.0 / 70.8)
    assert rows["S1"] is next(p for p in passive_rows if p.name == "S1")


def test_upper_body_lumped_totals(table, params):
    parts = table.upper_body_parts
    th = next(b for b in table.bodies if b.name == "thorax")
    frac = sum(params.value(f"T{i}", "mass_percent_bm") for i in range(1, 13)) + params.value("head", "mass_percent_bm") \
        + 2 * sum(params.value(s, "mass_percent_bm") for s in ab.ARM_SEGMENTS)
    assert th.mass == pytest.approx(frac * 73.0, rel=1e-12)
    assert th.mass == pytest.approx(sum(p.mass for p in parts), rel=1e-12)
    com = sum(p.mass * p.com for p in parts) / th.mass
    assert np.allclose(th.com_ref, com, atol=1e-12)
    # inertia about COM_UB == sum of point masses' second moments + own inertias (independent formula)
    I = sum(p.inertia for p in parts)
    for p in parts:
        r = p.com - com
        I = I + p.mass * (np.eye(3) * (r @ r) - np.outer(r, r))
    assert np.allclose(th.inertia, I, rtol=1e-12, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(th.inertia) > 0)
    # no double counting: humeri, wraps, pelvis, AP massless
    for b in table.bodies:
        if b.name in ("humerus_l", "humerus_r", "thoracic_wrap_l", "thoracic_wrap_r", "pelvis", "abdominal_plate",
                      "lumbar_wrap"):
            assert b.mass == 0.0


def test_symmetry(table):
    for b in table.bodies:
        if b.com_ref is not None:
            assert abs(b.com_ref[1]) < 2e-4, b.name            # passive frame origins (VHP meshes): |y| < 0.2 mm
    I = next(b for b in table.bodies if b.name == "thorax").inertia
    assert abs(I[0, 1]) < 1e-9 and abs(I[1, 2]) < 1e-9
    rows = {b.name: b for b in table.bodies}
    assert np.allclose(rows["humerus_l"].origin_ref * [1, -1, 1], rows["humerus_r"].origin_ref)


def test_ap_iap_quasi_massless(table):
    rows = {b.name: b for b in table.bodies}
    lightest = min(rows[v].mass for v in ab.LUMBAR)
    b = rows["AP_IAP"]
    assert b.kind == "dynamic" and b.parent is None
    assert b.mass == pytest.approx(0.01 * lightest)
    assert np.array_equal(b.origin_ref, rows["abdominal_plate"].origin_ref)
    assert np.all(np.linalg.eigvalsh(b.inertia) > 0) and np.max(b.inertia) < 1e-4


# ------------------------------------------------------------------------------------------- multibody
def test_multibody_kinds(mb, table):
    assert mb.dynamic == ("L1", "L2", "L3", "L4", "L5", "AP_IAP")
    kinds = {b.name: b.kind for b in table.bodies}
    assert [n for n, k in kinds.items() if k == "prescribed"] == ["abdominal_plate", "lumbar_wrap"]
    assert {n for n, k in kinds.items() if k == "welded"} == {"pelvis", "thorax", "humerus_l", "humerus_r",
                                                              "thoracic_wrap_l", "thoracic_wrap_r"}
    c = mb.carrier
    assert c[mb.index["thorax"]] == mb.index["L1"] and c[mb.index["humerus_l"]] == mb.index["L1"]
    assert c[mb.index["pelvis"]] == -1
    assert np.allclose(mb.model.gravity.linear, [0, 0, -9.81])


def test_mass_matrix_positive_definite(mb):
    data = mb.model.createData()
    kin = kinematics(mb, data, mb.neutral())
    M = absolute_mass_matrix(mb, data, kin)
    assert np.allclose(M, M.T, atol=1e-10)
    assert np.linalg.eigvalsh(0.5 * (M + M.T)).min() > 0


def test_gravity_wrench_of_table(mb, table):
    """Pinocchio's generalised gravity, mapped to absolute coordinates and summed about the world origin,
    equals the total weight of the dynamic + welded bodies acting at their common COM."""
    data = mb.model.createData()
    q = mb.neutral()
    kin = kinematics(mb, data, q)
    g = pin.computeGeneralizedGravity(mb.model, data, q)       # = -tau of gravity
    W = -np.linalg.solve(kin.J.T, g)                            # body wrenches at the frame origins
    F, Mo = np.zeros(3), np.zeros(3)
    for i, name in enumerate(mb.dynamic):
        o = kin.p_WB[mb.index[name]]
        F += W[6 * i:6 * i + 3]
        Mo += W[6 * i + 3:6 * i + 6] + np.cross(o, W[6 * i:6 * i + 3])
    moving = [b for b in table.bodies if mb.carrier[mb.index[b.name]] >= 0]
    m = sum(b.mass for b in moving)
    c = sum(b.mass * (b.origin_ref if b.com_ref is None else b.com_ref) for b in moving) / m
    assert np.allclose(F, [0, 0, -9.81 * m], rtol=1e-12, atol=1e-9)
    assert np.allclose(Mo, np.cross(c, [0, 0, -9.81 * m]), rtol=1e-10, atol=1e-9)


def _pose_with_l1(mb, R1, dp=np.zeros(3)):
    """Configuration with L1 rotated by R1 about its origin (others at rest)."""
    q = mb.neutral().copy()
    jid = int(mb.joint_of_body[mb.index["L1"]])
    iq = mb.model.joints[jid].idx_q
    q[iq:iq + 3] = dp
    q[iq + 3:iq + 7] = pin.Quaternion(R1).coeffs()
    return q


@pytest.mark.parametrize("alpha_deg", [(0, 0, 0), (0, 20, 0), (0, -10, 0), (5, 10, -4)])
def test_abdominal_plate_follows_chain(mb, alpha_deg):
    alpha = np.array(alpha_deg, float) * D
    kin = kinematics(mb, mb.model.createData(), _pose_with_l1(mb, trunk_rotation(alpha)))
    i = mb.index["abdominal_plate"]
    assert np.allclose(kin.R_WB[mb.index["thorax"]], trunk_rotation(alpha), atol=1e-12)
    R_ap, p_ap = chain_poses(joint_coordinates(alpha, TABLE3), APChainGeometry())["ap"]
    R0 = chain_poses(np.zeros(5), APChainGeometry())["ap"][0]
    assert np.allclose(kin.p_WB[i], p_ap, atol=1e-12)
    assert np.allclose(kin.R_WB[i] @ R0, R_ap, atol=1e-12)
    if not any(alpha_deg):          # Table 1 pose of the AP at neutral: centre (0.1345, 0, 0.0488), Ry(7 deg)
        assert np.allclose(kin.p_WB[i], [0.1345, 0.0, 0.0488], atol=1e-12)
        assert np.allclose(R0, pin.exp3(np.array([0, 7 * D, 0])), atol=1e-12)
        assert np.allclose(kin.R_WB[i], np.eye(3), atol=1e-12)


def test_lumbar_wrap_follows_vertebrae(mb, table):
    rows = {b.name: b for b in table.bodies}
    o = {k: rows[k].origin_ref for k in ("S1", "L1", "L2", "L4")}

    def T(R, p):
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, p
        return M
    ref = {"S1": np.eye(4), **{k: T(np.eye(3), o[k]) for k in ("L1", "L2", "L4")}}
    geom = lw.LumbarWrapGeometry()
    for ang, dp in ((-8 * D, np.array([-0.004, 0, -0.003])), (12 * D, np.array([0.01, 0, -0.002])), (0.0, np.zeros(3))):
        R1 = pin.exp3(np.array([0, ang, 0]))
        kin = kinematics(mb, mb.model.createData(), _pose_with_l1(mb, R1, dp))
        cur = {"S1": np.eye(4), **{k: T(kin.R_WB[mb.index[k]], kin.p_WB[mb.index[k]]) for k in ("L1", "L2", "L4")}}
        s = lw.wrap_state(cur, ref, geom)
        i = mb.index["lumbar_wrap"]
        assert np.allclose(kin.p_WB[i], s.centre, atol=1e-12)
        assert np.allclose(kin.R_WB[i] @ geom.body_rotation, s.pose[:3, :3], atol=1e-12)
        assert s.case == ("extension" if ang < 0 else "flexion" if ang > 0 else "neutral")
    # L1 moved -> the children move with it in a chain; at rest the wrap is at its Table 1 pose
    kin0 = kinematics(mb, mb.model.createData(), mb.neutral())
    assert np.allclose(kin0.p_WB[mb.index["lumbar_wrap"]], [-0.13935, 0, 0.1057])


def test_body_summary(table):
    s = ab.body_summary(table.bodies, table.sources)
    assert [d["name"] for d in s] == [b.name for b in table.bodies]
    assert all(d["source"] for d in s)
    th = next(d for d in s if d["name"] == "thorax")
    assert th["kind"] == "welded" and th["parent"] == "L1" and th["mass_kg"] > 20
    assert np.asarray(th["inertia_kg_m2"]).shape == (3, 3)
