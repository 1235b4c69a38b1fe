"""FrameSpring body element (ArtiSynth FrameSpring / RotAxisFrameMaterial; Remus et al. 2023, Sect. 2.5)
on a synthetic body table: zero force at the set-up pose, hand-computed stiffness, forces as the
energy gradient, exact tangents, symmetry, momentum balance, prescribed-body coupling, damping."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sim.bodies.multibody import Body, build_multibody, skew
from sim.forces.frame_spring import (FrameSpring, RotAxisFrameMaterial, abdominal_plate_material, frame_with_x_axis,
                                     prescribed_dependencies, prescribed_twist_jacobian)
from _iap_helpers import O_AP, O_L1, O_PELVIS, fd_gradient, fd_tangent, moved, random_delta, reference, table  # tests/sim helper module

N_IN = np.array([-1.0, 0.0, 0.2]) / np.linalg.norm([-1.0, 0.0, 0.2])   # inward plate normal (posterior, tilted)
X_SPRING = O_AP + np.array([0.01, 0.005, -0.01])                      # spring frames, off the body origins


def spring(mb, ctx, **kw):
    return FrameSpring.at_world_pose("ap_spring", mb, ctx.kin, "AP", "AP_IAP", frame_with_x_axis(N_IN), X_SPRING,
                                     abdominal_plate_material(), **kw)


def block(mb, name):
    i = mb.dof_of_body[mb.body_index(name)]
    return slice(6 * i, 6 * i + 6)


@pytest.mark.parametrize("kind", ["prescribed", "dynamic"])
@pytest.mark.parametrize("placement", ["exact", "artisynth"])
def test_zero_at_setup_pose(kind, placement):
    mb = table(kind)
    ref = reference(mb)
    r = spring(mb, ref, placement=placement).evaluate(ref)
    assert np.abs(r.W).max() < 1e-9 and abs(r.energy) < 1e-20
    assert abs(r.detail.F_AP) < 1e-9


def test_hand_computed_stiffness_and_units():
    """1.5 cm inward along F_AP -> 90 kN/m x 0.015 m = 1350 N; 1 mm in-plane -> 1 kN; 0.01 rad -> 5 N m."""
    mb = table("prescribed")
    ref = reference(mb)
    fs = spring(mb, ref)
    R_C = frame_with_x_axis(N_IN)
    sl = block(mb, "AP_IAP")
    d = np.zeros(6 * mb.n_bodies)
    d[sl.start:sl.start + 3] = 0.015 * N_IN
    r = fs.evaluate(moved(mb, ref, d))
    assert r.detail.F_AP == pytest.approx(1350.0, rel=1e-12)
    assert np.allclose(r.W[sl][:3], -1350.0 * N_IN, rtol=0, atol=1e-9)       # spring pulls AP_IAP outward
    assert r.energy == pytest.approx(0.5 * 90e3 * 0.015 ** 2, rel=1e-12)
    d[:] = 0
    d[sl.start:sl.start + 3] = 1e-3 * R_C[:, 1]
    r = fs.evaluate(moved(mb, ref, d))
    assert np.allclose(r.W[sl][:3], -1000.0 * R_C[:, 1], atol=1e-9) and abs(r.detail.F_AP) < 1e-9
    d[:] = 0
    lever = X_SPRING - O_AP                             # AP_IAP turned by 0.01 rad about C's z axis through D
    d[sl.start + 3:sl.stop] = 0.01 * R_C[:, 2]
    d[sl.start:sl.start + 3] = lever - pin.exp3(d[sl.start + 3:sl.stop]) @ lever
    r = fs.evaluate(moved(mb, ref, d))
    assert np.allclose(r.detail.m_C, [0, 0, 5.0], atol=1e-12) and np.abs(r.detail.f_C).max() < 1e-9
    assert np.allclose(r.W[sl][3:], -5.0 * R_C[:, 2], atol=1e-9) and np.abs(r.W[sl][:3]).max() < 1e-9


@pytest.mark.parametrize("kind", ["prescribed", "dynamic"])
@pytest.mark.parametrize("placement", ["exact", "artisynth"])
def test_tangent_against_finite_differences(kind, placement):
    mb = table(kind)
    ref = reference(mb)
    fs = spring(mb, ref, placement=placement)
    rng = np.random.default_rng(11)
    for _ in range(3):
        ctx = moved(mb, ref, random_delta(mb, rng))
        K = fs.evaluate(ctx).Kbb
        Kfd = fd_tangent(fs, mb, ctx)
        assert np.abs(Kfd).max() > 1e5
        assert np.abs(K - Kfd).max() <= 1e-6 * np.abs(Kfd).max()


def test_forces_are_the_energy_gradient():
    """Both plates dynamic: W = −∂E/∂δ for the exact placement; ArtiSynth's placement misses the couple."""
    mb = table("dynamic")
    ref = reference(mb)
    ctx = moved(mb, ref, random_delta(mb, np.random.default_rng(5)))
    ex, art = spring(mb, ref), spring(mb, ref, placement="artisynth")
    g = fd_gradient(lambda c: ex.evaluate(c, tangent=False).energy, mb, ctx)
    W = ex.evaluate(ctx).W
    assert np.abs(W + g).max() <= 1e-6 * np.abs(W).max()
    Wa = art.evaluate(ctx).W
    assert np.abs(Wa + g).max() > 1e-3 * np.abs(W).max()


def test_prescribed_plate_forces_are_reacted():
    """AP prescribed: nothing reaches the thorax carrier L1; the AP_IAP wrench is −∂E/∂δ_AP_IAP."""
    mb = table("prescribed")
    ref = reference(mb)
    ctx = moved(mb, ref, random_delta(mb, np.random.default_rng(6)))
    fs = spring(mb, ref)
    r = fs.evaluate(ctx)
    g = fd_gradient(lambda c: fs.evaluate(c, tangent=False).energy, mb, ctx)
    sl = block(mb, "AP_IAP")
    assert np.all(r.W[block(mb, "L1")] == 0)
    assert np.abs(r.W[sl] + g[sl]).max() <= 1e-6 * np.abs(r.W).max()


def test_prescribed_coupling_in_tangent():
    """The AP_IAP force depends on the thorax pose through the AP callback: with the coupling the
    tangent matches finite differences, without it the L1 columns are missing."""
    mb = table("prescribed")
    ref = reference(mb)
    ctx = moved(mb, ref, random_delta(mb, np.random.default_rng(7)))
    on, off = spring(mb, ref), spring(mb, ref, prescribed_coupling=False)
    Kfd = fd_tangent(on, mb, ctx)
    l1, ap = block(mb, "L1"), block(mb, "AP_IAP")
    assert np.abs(Kfd[ap, l1]).max() > 1e4
    assert np.all(off.evaluate(ctx).Kbb[ap, l1] == 0)
    assert np.abs(on.evaluate(ctx).Kbb[ap, l1] - Kfd[ap, l1]).max() <= 1e-6 * np.abs(Kfd).max()
    assert np.allclose(off.evaluate(ctx).Kbb[ap, ap], on.evaluate(ctx).Kbb[ap, ap], rtol=0, atol=1e-9)


def test_tangent_symmetry():
    """Exact placement, both dynamic: K − Kᵀ = blockdiag([W_m]×) (non-commuting rotation updates),
    so K is symmetric at zero displacement."""
    mb = table("dynamic")
    ref = reference(mb)
    fs = spring(mb, ref)
    K0 = fs.evaluate(ref).Kbb
    assert np.abs(K0).max() > 1e5 and np.abs(K0 - K0.T).max() <= 1e-10 * np.abs(K0).max()
    ctx = moved(mb, ref, random_delta(mb, np.random.default_rng(8)))
    r = fs.evaluate(ctx)
    S = np.zeros_like(r.Kbb)
    for i in range(mb.n_bodies):
        S[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = skew(r.W[6 * i + 3:6 * i + 6])
    assert np.abs(r.Kbb - r.Kbb.T).max() > 1.0
    assert np.abs(r.Kbb - r.Kbb.T - S).max() <= 1e-9 * np.abs(r.Kbb).max()


def _total(mb, ctx, W):
    f = np.zeros(3)
    m = np.zeros(3)
    for i, name in enumerate(mb.dynamic):
        p = ctx.kin.p_WB[mb.body_index(name)]
        f += W[6 * i:6 * i + 3]
        m += W[6 * i + 3:6 * i + 6] + np.cross(p, W[6 * i:6 * i + 3])
    return f, m


def test_momentum_balance():
    """AP dynamic (nothing reacted): the exact pair has zero net force and moment; ArtiSynth's misses
    exactly −(p_D − p_C) × f."""
    mb = table("dynamic")
    ref = reference(mb)
    ctx = moved(mb, ref, random_delta(mb, np.random.default_rng(9)))
    ex, art = spring(mb, ref), spring(mb, ref, placement="artisynth")
    W = ex.evaluate(ctx).W
    scale = np.abs(W).max()
    f, m = _total(mb, ctx, W)
    assert np.abs(f).max() <= 1e-10 * scale and np.abs(m).max() <= 1e-10 * scale
    R_C, p_C, R_D, p_D = art.frames(ctx.kin, mb)
    st = art.state(ctx)
    fa, ma = _total(mb, ctx, art.evaluate(ctx).W)
    couple = np.cross(p_D - p_C, R_C @ st.f_C)
    assert np.linalg.norm(couple) > 1.0
    assert np.abs(fa).max() <= 1e-10 * scale and np.allclose(ma, -couple, rtol=1e-9, atol=1e-9 * scale)


def test_axial_force_gradient():
    mb = table("prescribed")
    ref = reference(mb)
    fs = spring(mb, ref)
    ctx = moved(mb, ref, random_delta(mb, np.random.default_rng(10)))
    F, dF = fs.axial_force(ctx)
    g = fd_gradient(lambda c: fs.axial_force(c, gradient=False)[0], mb, ctx)
    assert F == pytest.approx(fs.state(ctx).f_C @ fs.normal_C)
    assert np.abs(dF - g).max() <= 1e-6 * np.abs(g).max()


def test_damping():
    """ArtiSynth default damping 0; with damping: relative velocity along the normal gives D_t v, a
    common rigid velocity of two coincident frames gives no force, C is symmetric PSD there."""
    mb = table("dynamic")
    ref = reference(mb)
    assert np.all(spring(mb, ref).damping_matrix(ref) == 0)
    mat = RotAxisFrameMaterial((90e3, 1e6, 1e6), 500.0, (200.0, 50.0, 50.0), 3.0)
    fs = FrameSpring.at_world_pose("d", mb, ref.kin, "AP", "AP_IAP", frame_with_x_axis(N_IN), X_SPRING, mat)
    C = fs.damping_matrix(ref)
    assert np.abs(C - C.T).max() <= 1e-12 * np.abs(C).max() and np.linalg.eigvalsh(C).min() > -1e-9
    V = np.zeros(6 * mb.n_bodies)
    ap, api = block(mb, "AP"), block(mb, "AP_IAP")
    V[api.start:api.start + 3] = 0.1 * N_IN
    Wd = -C @ V
    assert np.allclose(Wd[api][:3], -200.0 * 0.1 * N_IN, atol=1e-12)
    V[:] = 0
    tw = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])       # common rigid twist about the AP origin
    V[ap] = tw
    V[api] = tw                                            # AP_IAP has the same origin
    assert np.abs(C @ V).max() <= 1e-12 * np.abs(C).max()


def test_bad_inputs():
    mb = table("prescribed")
    ref = reference(mb)
    with pytest.raises(ValueError):
        spring(mb, ref, placement="pinocchio")
    with pytest.raises(ValueError):
        spring(mb, ref, normal_C=np.array([1.0, 1.0, 0.0]))
    with pytest.raises(ValueError):
        RotAxisFrameMaterial((-1.0, 0.0, 0.0))
    R = pin.exp3(np.array([0.0, 0.3, 0.0]))
    fs = FrameSpring.at_world_pose("r", mb, ref.kin, "AP", "AP_IAP", R, X_SPRING, abdominal_plate_material())
    assert np.allclose(fs.R_CA, R) and np.allclose(fs.p_CA, X_SPRING - O_AP)


def _chain_table():
    """Fixed pelvis, dynamic L1 and L2 (L2 carries a welded body W), P1 prescribed from W, P2 prescribed
    from P1 (a prescribed body read by a later one), P3 reading L1 only through a comparison."""
    def p1(R, p):
        return pin.exp3(0.3 * pin.log3(R[3])), p[3] + np.array([0.1, 0.0, 0.0])

    def p2(R, p):
        return R[4] @ pin.exp3(np.array([0.0, 0.1, 0.0])), 2.0 * p[4]

    def p3(R, p):                                      # as the lumbar-wrap branch switch on L1's rotation
        return (np.eye(3), np.zeros(3)) if pin.log3(R[1])[1] > 0 else (np.eye(3), np.ones(3))
    I = np.diag([0.1, 0.12, 0.05])
    bodies = [Body("pelvis", "fixed", O_PELVIS),
              Body("L1", "dynamic", O_L1, mass=2.0, inertia=0.01 * I),
              Body("L2", "dynamic", O_L1 - 0.04, mass=2.0, inertia=0.01 * I),
              Body("W", "welded", O_L1 + 0.05, parent="L2"),
              Body("P1", "prescribed", O_AP, pose=p1),
              Body("P2", "prescribed", O_AP, pose=p2),
              Body("P3", "prescribed", O_AP, pose=p3)]
    return build_multibody(bodies)


def test_prescribed_dependencies():
    """The dof blocks the callbacks read: the thorax's carrier L1 for the plate; through a welded body and
    a prescribed body read by a later one; a read used only in a comparison still counts; a callback that
    uses the whole pose array depends on every block."""
    mb = table("prescribed")
    ctx = moved(mb, reference(mb), random_delta(mb, np.random.default_rng(3)))
    assert prescribed_dependencies(mb, ctx.kin, mb.body_index("AP")).tolist() == [mb.dof_of_body[mb.body_index("L1")]]
    mb2 = _chain_table()
    kin2 = moved(mb2, reference(mb2), random_delta(mb2, np.random.default_rng(4))).kin
    l1, l2 = (int(mb2.dof_of_body[mb2.body_index(n)]) for n in ("L1", "L2"))
    assert prescribed_dependencies(mb2, kin2, mb2.body_index("P1")).tolist() == [l2]
    assert prescribed_dependencies(mb2, kin2, mb2.body_index("P2")).tolist() == [l2]
    assert prescribed_dependencies(mb2, kin2, mb2.body_index("P3")).tolist() == [l1]
    for b in ("P1", "P2"):
        J = prescribed_twist_jacobian(mb2, kin2, mb2.body_index(b), 1e-6, all_columns=True)
        assert np.abs(J[:, 6 * l2:6 * l2 + 6]).max() > 0.1 and np.all(J[:, 6 * l1:6 * l1 + 6] == 0)
    whole = Body("X", "prescribed", O_AP, pose=lambda R, p: (np.eye(3), np.asarray(p).mean(axis=0)))
    mb3 = build_multibody(list(mb2.bodies[:4]) + [whole])
    kin3 = reference(mb3).kin
    assert prescribed_dependencies(mb3, kin3, mb3.body_index("X")).tolist() == list(range(mb3.n_bodies))


@pytest.mark.parametrize("placement", ["exact", "artisynth"])
def test_dependent_columns_equal_all_columns(placement):
    """The prescribed-coupling Jacobian differenced only in the dependent dof blocks is bitwise the
    reference one (every column, all prescribed bodies re-evaluated), and so are W and Kbb."""
    mb = table("prescribed")
    ref = reference(mb)
    ctx = moved(mb, ref, random_delta(mb, np.random.default_rng(11)))
    ap = mb.body_index("AP")
    assert np.array_equal(prescribed_twist_jacobian(mb, ctx.kin, ap, 1e-6),
                          prescribed_twist_jacobian(mb, ctx.kin, ap, 1e-6, all_columns=True))
    mb2 = _chain_table()
    kin2 = moved(mb2, reference(mb2), random_delta(mb2, np.random.default_rng(5))).kin
    for b in ("P1", "P2"):
        i = mb2.body_index(b)
        assert np.array_equal(prescribed_twist_jacobian(mb2, kin2, i, 1e-6),
                              prescribed_twist_jacobian(mb2, kin2, i, 1e-6, all_columns=True))
    fast, full = spring(mb, ref, placement=placement), spring(mb, ref, placement=placement, coupling_columns="all")
    r, r0 = fast.evaluate(ctx), full.evaluate(ctx)
    assert np.array_equal(r.W, r0.W) and np.array_equal(r.Kbb, r0.Kbb)
    assert np.array_equal(fast.axial_force(ctx)[1], full.axial_force(ctx)[1])
    with pytest.raises(ValueError, match="coupling_columns"):
        spring(mb, ref, coupling_columns="some")
