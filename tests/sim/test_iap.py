"""Intra-abdominal pressure element (Remus et al. 2023, Sect. 2.5, Eq. 3) on a synthetic body table:
offset and cap, Eq. 3 by hand, sign of the compression, direction fixed in the thorax, exact tangent,
units."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sim.forces.frame_spring import FrameSpring, abdominal_plate_material, frame_with_x_axis
from sim.forces.iap import MMHG_PA, AbdominalCavity, IntraAbdominalPressure, diaphragm_centre
from _iap_helpers import O_AP, O_L1, fd_tangent, moved, random_delta, reference, table  # tests/sim helper module

N_IN = np.array([-1.0, 0.0, 0.0])                       # inward (posterior) plate normal
T12 = np.array([-0.01, 0.0, 0.30])
X_PF = np.array([0.03, 0.0, 0.02])                      # pelvic-floor point (synthetic)


#: cavity diameter of the synthetic test cavity [m] (a test value)
D_AC = 0.20


def build(kind="prescribed", cavity=AbdominalCavity(D_AC), **kw):
    mb = table(kind)
    ref = reference(mb)
    fs = FrameSpring.at_world_pose("ap_spring", mb, ref.kin, "AP", "AP_IAP", frame_with_x_axis(N_IN), O_AP,
                                   abdominal_plate_material(), **kw)
    iap = IntraAbdominalPressure.from_reference("iap", fs, mb, ref.kin, "thorax",
                                                diaphragm_centre(T12, (1.0, 0.0, 0.0), cavity),
                                                "pelvis", X_PF, cavity)
    return mb, ref, iap


def block(mb, name):
    i = mb.dof_of_body[mb.body_index(name)]
    return slice(6 * i, 6 * i + 6)


def push(mb, ref, depth):
    """AP_IAP moved ``depth`` [m] inward along the plate normal (compression for depth > 0)."""
    d = np.zeros(6 * mb.n_bodies)
    sl = block(mb, "AP_IAP")
    d[sl.start:sl.start + 3] = depth * N_IN
    return moved(mb, ref, d)


def test_reference_offset_and_geometry():
    mb, ref, iap = build()
    r = iap.evaluate(ref)
    st = r.detail
    xD = T12 + [0.051, 0, 0]
    h = np.linalg.norm(xD - X_PF)
    assert st.p_IAP_Pa == pytest.approx(4 * 133.322368, rel=1e-6) and st.iap_mmHg == pytest.approx(4.0, rel=1e-14)
    assert st.F_AP_N == 0 and st.h_AC_m == pytest.approx(h) and st.d_AC_m == pytest.approx(0.20, rel=1e-14)
    assert st.F_IAP_N == pytest.approx(np.pi * 0.2 ** 2 / 4 * 4 * MMHG_PA, rel=1e-12)
    u = (xD - X_PF) / h
    l1 = block(mb, "L1")
    assert np.allclose(r.W[l1][:3], st.F_IAP_N * u, rtol=1e-12)
    assert np.allclose(r.W[l1][3:], np.cross(xD - O_L1, st.F_IAP_N * u), rtol=1e-12)
    assert np.all(r.W[block(mb, "AP_IAP")] == 0)                  # reaction at the fixed pelvis: dropped


@pytest.mark.parametrize("depth", [0.002, 0.006, 0.011])
def test_eq3_by_hand(depth):
    """p = 4 mmHg + F_AP/(c_w π d h); without the offset F_IAP = (1/c_w)·d/(4h)·F_AP (Eq. 3)."""
    mb, ref, iap = build()
    st = iap.evaluate(push(mb, ref, depth)).detail
    F_AP = 90e3 * depth
    assert st.F_AP_N == pytest.approx(F_AP, rel=1e-9)
    d, h = st.d_AC_m, st.h_AC_m
    assert st.p_IAP_Pa == pytest.approx(4 * MMHG_PA + F_AP / (0.6 * np.pi * d * h), rel=1e-12)
    assert st.F_IAP_N == pytest.approx(np.pi * d ** 2 / 4 * st.p_IAP_Pa, rel=1e-12)
    mb0, ref0, iap0 = build(cavity=AbdominalCavity(D_AC, p_offset_Pa=0.0))
    st0 = iap0.evaluate(push(mb0, ref0, depth)).detail
    assert st0.F_IAP_N == pytest.approx(1 / 0.6 * st0.d_AC_m / (4 * st0.h_AC_m) * F_AP, rel=1e-12)


def test_only_compression_raises_the_pressure():
    mb, ref, iap = build()
    st = iap.evaluate(push(mb, ref, -0.005)).detail
    assert st.F_AP_N == pytest.approx(-450.0) and st.p_IAP_Pa == pytest.approx(4 * MMHG_PA, rel=1e-14)


def test_cap_200_mmHg():
    mb, ref, iap = build()
    st = iap.evaluate(push(mb, ref, 0.05)).detail
    assert st.capped and st.p_IAP_Pa == 200 * MMHG_PA and st.iap_mmHg == pytest.approx(200.0, rel=1e-14)
    cav = AbdominalCavity(D_AC)
    pm, w = cav.p_max_Pa, cav.cap_blend_Pa
    for s in (pm - w, pm + w):                                    # C1 at both ends of the blend
        (a, da), (b, db) = cav.pressure(s - 1e-7), cav.pressure(s + 1e-7)
        assert abs(a - b) < 1e-6 and abs(da - db) < 1e-6
    assert cav.pressure(pm - w) == (pm - w, 1.0) and cav.pressure(pm + w) == (pm, 0.0)
    ss = np.linspace(pm - 2 * w, pm + 2 * w, 41)
    ps = np.array([cav.pressure(s)[0] for s in ss])
    assert np.all(ps <= ss + 1e-9) and np.all(ps <= pm) and np.all(np.diff(ps) >= 0)


def test_direction_rotates_with_the_thorax():
    """Turning the thorax carrier L1 by θ turns the force direction by exp(θ) (fixed in the thorax frame)."""
    mb, ref, iap = build()
    u0 = iap.evaluate(ref).W[block(mb, "L1")][:3]
    u0 /= np.linalg.norm(u0)
    th = np.array([0.0, 0.25, 0.0])
    d = np.zeros(6 * mb.n_bodies)
    d[block(mb, "L1")] = np.concatenate([np.zeros(3), th])
    r = iap.evaluate(moved(mb, ref, d))
    f = r.W[block(mb, "L1")][:3]
    assert np.linalg.norm(f) == pytest.approx(r.detail.F_IAP_N, rel=1e-12)
    assert np.allclose(f / np.linalg.norm(f), pin.exp3(th) @ u0, atol=1e-12)
    assert not np.allclose(pin.exp3(th) @ u0, u0, atol=1e-2)


@pytest.mark.parametrize("kind", ["prescribed", "dynamic"])
@pytest.mark.parametrize("depth", [-0.004, 0.004, 0.012, "blend"])
def test_tangent_against_finite_differences(kind, depth):
    """Incl. the dependence through F_AP (both plates; AP through its pose callback), h_AC and the
    rotating direction; "blend": the compression that puts s at 200 mmHg, inside the C1 cap blend."""
    mb, ref, iap = build(kind)
    rng = np.random.default_rng(21)
    d = random_delta(mb, rng, trans=0.003, rot=0.03)
    sl = block(mb, "AP_IAP")
    d[sl] = 0
    if kind == "dynamic":
        d[block(mb, "AP")] = 0
    d[sl.start:sl.start + 3] = (0.02 if depth == "blend" else depth) * N_IN
    if depth == "blend":                     # F_AP is linear in the AP_IAP displacement along the normal
        st = iap.evaluate(moved(mb, ref, d), tangent=False).detail
        F_star = (200 * MMHG_PA - 4 * MMHG_PA) * 0.6 * np.pi * st.d_AC_m * st.h_AC_m
        d[sl.start:sl.start + 3] += (F_star - st.F_AP_N) / 90e3 * N_IN
    ctx = moved(mb, ref, d)
    r = iap.evaluate(ctx)
    if depth == "blend":
        assert r.detail.capped and 198 * MMHG_PA < r.detail.p_IAP_Pa < 200 * MMHG_PA
    Kfd = fd_tangent(iap, mb, ctx)
    assert np.abs(Kfd).max() > 1.0
    assert np.abs(r.Kbb - Kfd).max() <= 1e-6 * np.abs(Kfd).max()


def test_units():
    assert 760 * MMHG_PA == pytest.approx(101325.0, rel=1e-15)
    cav = AbdominalCavity(D_AC)
    assert cav.p_offset_Pa == pytest.approx(533.29, abs=0.01) and cav.p_max_Pa == pytest.approx(26664.5, abs=0.1)
    mb, ref, iap = build()
    assert iap.V_AC_m3 == pytest.approx(np.pi * 0.2 ** 2 / 4 * iap.evaluate(ref).detail.h_AC_m, rel=1e-14)


def test_bad_parameters():
    with pytest.raises(ValueError):
        AbdominalCavity(D_AC, c_w=1.5)
    with pytest.raises(ValueError):
        AbdominalCavity(D_AC, p_offset_Pa=300 * MMHG_PA)
    with pytest.raises(ValueError):
        AbdominalCavity(d_AC_ref_m=0.0)


def test_dependent_coupling_columns_equal_all_columns():
    """The IAP tangent with the plate's coupling Jacobian differenced only in the dependent dof blocks
    is bitwise the reference (all columns) one."""
    mb, ref, iap = build()
    _, _, iap_all = build(coupling_columns="all")
    d = random_delta(mb, np.random.default_rng(8), trans=0.003, rot=0.03)
    d[block(mb, "AP_IAP")] = 0
    d[block(mb, "AP_IAP").start:block(mb, "AP_IAP").start + 3] = 0.01 * N_IN
    ctx = moved(mb, ref, d)
    r, r0 = iap.evaluate(ctx), iap_all.evaluate(ctx)
    assert r.detail.F_AP_N > 0 and np.abs(r.Kbb[:, block(mb, "L1")]).max() > 0
    assert np.array_equal(r.W, r0.W) and np.array_equal(r.Kbb, r0.Kbb)
