"""Component checks of the passive spine on synthetic data: spring laws, strands, contact, multibody."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sim.bodies import multibody as mbm
from sim.forces.contact import SDFGrid, evaluate_contact
from sim.forces.elements import Context, StepInputs
from sim.forces.loads import BodyGravity, LoadCase
from sim.forces.springs import ConstantTension, StrandSet, TableLaw, UWLaw, evaluate_strands, fibre_areas
from sim.model.outputs import cardan_yxz
from sim.model.spine import VERTEBRAE, vertebra_bodies

RNG = np.random.default_rng(20261213)


def _fd_check_strands(s, X, scale=1.0, h=1e-7):
    r = evaluate_strands(s, X, tangent=True, scale=scale)
    # force = -dE/dX
    g = np.zeros_like(X)
    for i in range(X.shape[0]):
        for a in range(3):
            Xp, Xm = X.copy(), X.copy()
            Xp[i, a] += h
            Xm[i, a] -= h
            g[i, a] = (evaluate_strands(s, Xp, False, scale).energy - evaluate_strands(s, Xm, False, scale).energy) / (2 * h)
    err_f = np.abs(r.f + g).max() / max(np.abs(r.f).max(), 1e-12)
    d = RNG.standard_normal(X.shape)
    fp = evaluate_strands(s, X + h * d, False, scale).f
    fm = evaluate_strands(s, X - h * d, False, scale).f
    Kd_fd = -(fp - fm).ravel() / (2 * h)
    Kd = r.K @ d.ravel()
    err_k = np.abs(Kd - Kd_fd).max() / max(np.abs(Kd).max(), 1e-12)
    return err_f, err_k, r


def test_uw_law_regimes_and_continuity():
    law = UWLaw.from_geometry(np.array([1.0, 1.0, 1.0, 1.0]), -0.03, 0.09, 30.0)
    l0 = law.l0[0]
    eps = np.array([-0.01, 0.05, 0.09, 0.2])
    W, T, dT = law.evaluate(l0 * (1 + eps))
    assert T[0] == 0 and dT[0] == 0
    assert np.isclose(T[1], 30 * 0.05 ** 2 / (2 * 0.09))
    assert np.isclose(T[3], 30 * (0.2 - 0.045))
    # C1 continuity at eps_t
    e = 0.09 + np.array([-1e-9, 1e-9, -1e-9, 1e-9])
    _, Tc, dTc = law.evaluate(l0 * (1 + e))
    assert abs(Tc[1] - Tc[0]) < 1e-6 and abs(dTc[1] - dTc[0]) * l0 < 1e-5
    # pre-tension: l0 = L_geo (1 + eps_r) < L_geo -> initial strain +0.031 (MyUWLigamentMaterial.java l. 69-110)
    assert np.isclose(law.strain(np.array([1.0]))[0], 0.03 / 0.97)


@pytest.mark.parametrize("regime", ["toe", "linear"])
def test_multipoint_uw_strands_fd(regime):
    X = np.array([[0, 0, 0], [0.001, 0.0002, 0.003], [0.0015, -0.0003, 0.006], [0.001, 0.0, 0.01]], float)
    L = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    eps_r = -0.02 if regime == "toe" else -0.2
    s = StrandSet("lig", np.array([[0, 1, 2, 3]]), UWLaw.from_geometry(np.array([L]), eps_r, 0.05, 100.0))
    Xs = X + 1e-4 * RNG.standard_normal(X.shape)
    err_f, err_k, r = _fd_check_strands(s, Xs)
    assert r.tension[0] > 0
    assert err_f < 1e-6 and err_k < 1e-5


def test_table_law_fibres_fd_and_tension_only():
    xs = np.array([-10, 0, 0.004, 0.008, 0.013, 0.017, 10.0])
    ys = np.array([0, 0, 0, 0.5e6, 2.25e6, 4.5e6, 60e6])
    X = np.array([[0, 0, 0], [0.002, 0.001, 0.003], [0.004, 0.0, 0.006], [0.006, 0.001, 0.009]], float)
    idx = np.array([[0, 1, 2, 3]])
    l0 = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    law = TableLaw(np.array([l0]), np.array([0.2e-6]), np.array([0]), ((xs, ys),))
    s = StrandSet("CF", idx, law)
    stretched = X * 1.011
    err_f, err_k, r = _fd_check_strands(s, stretched + 1e-5 * RNG.standard_normal(X.shape))
    assert r.tension[0] > 0 and err_f < 1e-6 and err_k < 1e-5
    assert evaluate_strands(s, X * 0.99, False).tension[0] == 0.0          # compression: slack


def test_follower_path_force_fd():
    X = np.array([[0, 0.02, 0.18], [0.007, 0.024, 0.146], [0.011, 0.024, 0.105]], float)
    s = StrandSet("FL", np.array([[0, 1, 2]]), ConstantTension(np.array([0.5])))
    err_f, err_k, r = _fd_check_strands(s, X, scale=500.0)
    assert np.isclose(r.tension[0], 250.0)
    assert np.allclose(r.f.sum(0), 0.0, atol=1e-9)          # internal path force: no net force
    assert err_f < 1e-6 and err_k < 1e-5


def test_fibre_area_recipe():
    f = np.array([0.65, 0.738, 0.825, 0.913, 1.0])
    L = np.array([1.57880, 1.69483, 1.79724, 1.91180, 2.03552])        # L4/5, computed from the repository fibre files
    r_ref, A = fibre_areas(11269.8e-9, f, L)
    assert np.isclose(r_ref * 1e6, 298.48, atol=0.05)                    # LSSBase.java l. 509-807, 2537-2656 table
    assert np.allclose(A * 1e6, [0.11825, 0.15244, 0.19050, 0.23330, 0.27989], atol=2e-5)
    assert np.isclose(np.sum(A * L), 0.16 * 11269.8e-9)


def _sphere_sdf(radius=0.01, h=0.25e-3):
    ax = np.arange(-0.015, 0.015 + h / 2, h)
    P = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1)
    return SDFGrid(np.array([ax[0]] * 3), h, np.linalg.norm(P, axis=-1) - radius)


def test_sdf_spline_gradient_and_hessian():
    g = _sphere_sdf()
    y = RNG.uniform(-0.008, 0.008, (20, 3))
    d, grad, H = g.evaluate(y)
    h = 1e-8
    for a in range(3):
        e = np.zeros(3); e[a] = h
        dp, gp, _ = g.evaluate(y + e)
        dm, gm, _ = g.evaluate(y - e)
        assert np.allclose((dp - dm) / (2 * h), grad[:, a], atol=1e-5)
        assert np.allclose((gp - gm) / (2 * h), H[:, :, a], rtol=1e-3, atol=1e-1)
    assert np.allclose(d, np.linalg.norm(y, axis=1) - 0.01, atol=1e-5)
    # gradient continuous across a grid-cell boundary (no jump of the contact normal)
    x0 = g.origin[0] + g.spacing * 40.5
    pts = np.array([[x0 - 1e-9, 0.003, 0.004], [x0 + 1e-9, 0.003, 0.004]])
    _, gg, _ = g.evaluate(pts)
    assert np.abs(gg[0] - gg[1]).max() < 1e-5


def test_sdf_linear_continuation_outside_the_box_is_c1_and_consistent():
    """A contact node that slides out of the grid box keeps d and ∇d continuous (no force jump, which
    stalled Newton in extension before); outside, ∇d and ∇²d are the derivatives of d."""
    g = _sphere_sdf(radius=0.013)
    top = g.origin + g.spacing * (np.array(g.values.shape) - 2.0)       # upper corner of the box
    # crossing the +x face and the +x/+y edge
    for base in (np.array([top[0], 0.004, -0.003]), np.array([top[0], top[1], 0.002])):
        d, gr, _ = g.evaluate(np.vstack([base - 1e-9, base + 1e-9]))
        assert abs(d[0] - d[1]) < 1e-8 and np.abs(gr[0] - gr[1]).max() < 1e-5
    y = top + RNG.uniform(0.0005, 0.003, (10, 3)) * np.array([1.0, 0.0, 0.0]) + \
        np.c_[np.zeros(10), RNG.uniform(-0.01, 0.005, (10, 2))]
    d, grad, H = g.evaluate(y)
    assert np.all(np.isfinite(d))
    h = 1e-7
    for a in range(3):
        e = np.zeros(3); e[a] = h
        dp = g.evaluate(y + e)[0]
        dm = g.evaluate(y - e)[0]
        assert np.allclose((dp - dm) / (2 * h), grad[:, a], atol=1e-6)
    # the Hessian omits third derivatives of the spline: exact for a quadratic field
    ax = np.arange(-0.015, 0.015 + 0.25e-3 / 2, 0.25e-3)
    P = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1)
    q = SDFGrid(np.array([ax[0]] * 3), 0.25e-3, 20.0 * (P[..., 0] ** 2 + 2 * P[..., 1] * P[..., 2]) + P[..., 2])
    _, _, Hq = q.evaluate(y)
    for a in range(3):
        e = np.zeros(3); e[a] = h
        gp, gm = q.evaluate(y + e)[1], q.evaluate(y - e)[1]
        assert np.allclose((gp - gm) / (2 * h), Hq[:, :, a], rtol=1e-4, atol=1e-3)
    # without continuation (grid construction) points outside are +inf
    assert np.all(np.isinf(g.evaluate(y, extrapolate=False)[0]))


def test_contact_tangent_fd_with_body_motion():
    g = _sphere_sdf()
    R = pin.exp3(np.array([0.1, -0.2, 0.3]))
    o = np.array([0.001, -0.002, 0.003])
    dirs = RNG.standard_normal((8, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    X = o + (dirs * 0.0098) @ R.T                  # 0.2 mm penetration
    k = np.full(8, 1e5)
    ce = evaluate_contact(g, k, X, R, o)
    assert np.all(ce.d < 0) and np.all(np.einsum("ij,ij->i", ce.f, X - o) > 0)   # pushes out
    h = 1e-9
    dx = RNG.standard_normal(X.shape) * 1e-3
    db = RNG.standard_normal(6) * np.r_[1e-3, 1e-3, 1e-3, 0.1, 0.1, 0.1]

    def ev(s):
        Rs = pin.exp3(s * db[3:]) @ R
        os_ = o + s * db[:3]
        c = evaluate_contact(g, k, X + s * dx, Rs, os_)
        return c.f, c.W
    fp, Wp = ev(h)
    fm, Wm = ev(-h)
    Kf = -(fp - fm) / (2 * h)
    KW = -(Wp - Wm) / (2 * h)
    Kf_an = np.einsum("nij,nj->ni", ce.Kxx, dx) + np.einsum("nij,j->ni", ce.Kxb, db)
    KW_an = np.einsum("nij,nj->i", ce.Kbx, dx) + ce.Kbb @ db
    assert np.abs(Kf - Kf_an).max() < 1e-4 * np.abs(Kf_an).max()
    assert np.abs(KW - KW_an).max() < 1e-4 * np.abs(KW_an).max()
    # action = reaction: the body wrench balances the node forces about the body origin
    assert np.allclose(ce.W[:3], -ce.f.sum(0))


def _toy_props():
    props = {}
    for i, v in enumerate(VERTEBRAE):
        z = 0.18 - 0.038 * i
        props[v] = mbm.MassProperties(0.1 + 0.01 * i, np.array([-0.01, 0.0, z]),
                                      np.diag([3e-5, 4.5e-5, 5e-5]) + 1e-6 * i, np.array([0.005, 0.0, z + 0.003]))
    return props


def _toy_table(extra=()):
    return vertebra_bodies(_toy_props(), ("L1", "L2", "L3", "L4", "L5")) + tuple(extra)


def _gravity(mb, kin, tangent=False):
    return BodyGravity().evaluate(Context(kin, mb, LoadCase(), StepInputs()), tangent=tangent)


def test_jacobian_mapped_forces_equal_potential_gradient():
    """τ = Jᵀ W from Pinocchio LWA Jacobians equals −∂E/∂v of a potential of body-fixed points."""
    props = _toy_props()
    probe = props["L3"].body_com + np.array([0.004, -0.003, 0.006])
    mb = mbm.build_multibody(_toy_table(), frames=[mbm.PointFrame("probe", "L3", tuple(probe))])
    data = mb.model.createData()
    q = pin.integrate(mb.model, mb.neutral(), 0.05 * RNG.standard_normal(mb.nv))
    body = np.array([0, 1, 2, 3, 4, 0, 2])
    p_ref = mb.origin_ref[body] + 0.01 * RNG.standard_normal((7, 3))
    p_ref[6] = probe
    local = mb.local(body, p_ref)
    c = RNG.standard_normal((7, 3))

    def energy(qq):
        kin = mbm.kinematics(mb, data, qq, jacobian=False)
        P = mbm.points_world(kin, body, local)
        return float(np.sum(c * P) + 50.0 * np.sum(P ** 2)) + _gravity(mb, kin).energy

    kin = mbm.kinematics(mb, data, q)
    P = mbm.points_world(kin, body, local)
    f = -(c + 100.0 * P)
    W = _gravity(mb, kin).W
    for i, b in enumerate(body):
        s = mb.dof_of_body[b]
        W[6 * s:6 * s + 3] += f[i]
        W[6 * s + 3:6 * s + 6] += np.cross(P[i] - kin.p_WB[b], f[i])
    tau = kin.J.T @ W
    h = 1e-7
    tau_fd = np.array([-(energy(pin.integrate(mb.model, q, h * e)) - energy(pin.integrate(mb.model, q, -h * e))) / (2 * h)
                       for e in np.eye(mb.nv)])
    assert np.abs(tau - tau_fd).max() < 1e-6 * np.abs(tau).max()
    # point Jacobian by rigid shift equals Pinocchio's frame Jacobian of the OP_FRAME declared at the point
    fid = mb.frame_ids["probe"]
    data2 = mb.model.createData()
    pin.computeJointJacobians(mb.model, data2, q)
    pin.updateFramePlacements(mb.model, data2)
    Jf = pin.getFrameJacobian(mb.model, data2, fid, pin.LOCAL_WORLD_ALIGNED)
    s = mb.dof_of_body[2]
    Jb = kin.J[6 * s:6 * s + 6]
    r = P[6] - kin.p_WB[2]
    Jp = Jb[:3] - mbm.skew(r) @ Jb[3:]
    assert np.allclose(Jf[:3], Jp, atol=1e-12)
    assert np.allclose(data2.oMf[fid].translation, P[6], atol=1e-12)


def test_gravity_of_self_carried_bodies_is_the_closed_form_bitwise():
    """For a body that is its own carrier the gravity lever arm is R_WB (c − o_ref) exactly (the
    carrier offset p_WB[b] − p_WB[c] is exactly zero; (R r + p) − p would round): wrench and tangent
    equal f = m g, r × f and −[f]×[r]× bit for bit, at several poses (Newton paths depend on it)."""
    mb = mbm.build_multibody(_toy_table())
    data = mb.model.createData()
    g = np.asarray(mb.model.gravity.linear, float)
    for _ in range(5):
        q = pin.integrate(mb.model, mb.neutral(), 0.3 * RNG.standard_normal(mb.nv))
        kin = mbm.kinematics(mb, data, q)
        res = _gravity(mb, kin, tangent=True)
        for b, body in enumerate(mb.bodies):
            i = mb.dof_of_body[b]
            if i < 0 or body.mass <= 0:
                continue
            assert mb.carrier[b] == b
            r = kin.R_WB[b] @ (np.asarray(body.com_ref, float) - mb.origin_ref[b])
            f = body.mass * g
            assert np.array_equal(res.W[6 * i:6 * i + 3], f)
            assert np.array_equal(res.W[6 * i + 3:6 * i + 6], np.cross(r, f))
            assert np.array_equal(res.Kbb[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6], -(mbm.skew(f) @ mbm.skew(r)))


def test_absolute_increment_moves_bodies_by_delta_and_mass_matrix_block_diagonal():
    mb = mbm.build_multibody(_toy_table())
    data = mb.model.createData()
    q = pin.integrate(mb.model, mb.neutral(), 0.05 * RNG.standard_normal(mb.nv))
    kin = mbm.kinematics(mb, data, q)
    delta = RNG.standard_normal(mb.nv) * 1e-6
    q1 = mbm.apply_increment(mb, kin, delta)
    d = mbm.absolute_difference(kin, mbm.kinematics(mb, data, q1), mb)
    assert np.abs(d - delta).max() < 1e-10
    # the SE(3) difference Jacobian: exact derivative of absolute_difference w.r.t. a further increment
    kin1 = mbm.kinematics(mb, data, mbm.apply_increment(mb, kin, RNG.standard_normal(mb.nv) * 0.05))
    D = mbm.difference_jacobian(kin, kin1, mb)
    e = RNG.standard_normal(mb.nv)
    hh = 1e-6
    dp = mbm.absolute_difference(kin, mbm.kinematics(mb, data, mbm.apply_increment(mb, kin1, e, hh)), mb)
    dm = mbm.absolute_difference(kin, mbm.kinematics(mb, data, mbm.apply_increment(mb, kin1, e, -hh)), mb)
    assert np.abs((dp - dm) / (2 * hh) - D @ e).max() < 1e-8 * np.abs(D @ e).max()
    M = mbm.absolute_mass_matrix(mb, data, kin)
    for i in range(5):
        for j in range(5):
            if i != j:
                assert np.abs(M[6 * i:6 * i + 6, 6 * j:6 * j + 6]).max() < 1e-12
    s = mb.dof_of_body[mb.body_index("L1")]
    assert np.isclose(M[6 * s, 6 * s], mb.body("L1").mass)


def _spatial_inertia(mass, com, inertia, origin):
    """6×6 inertia [[m I, −m[c]×], [m[c]×, I_c − m[c]×[c]×]] about ``origin`` (world axes), c = com − origin."""
    c = np.asarray(com) - np.asarray(origin)
    S = mbm.skew(c)
    return np.block([[mass * np.eye(3), -mass * S], [mass * S, inertia - mass * S @ S]])


def test_welded_body_lumps_mass_gravity_and_damping_on_its_carrier():
    """A 5 kg body welded to L1 (e.g. the thorax): no unknowns of its own, its pose follows L1, the
    L1 block of the absolute mass matrix is the sum of both spatial inertias about L1's origin,
    gravity acts at its COM on L1's unknowns (consistent with its energy), damping is lumped."""
    props = _toy_props()
    o1 = props["L1"].body_com
    thorax = mbm.Body("thorax", "welded", o1 + np.array([0.0, 0.0, 0.12]), mass=5.0,
                      com_ref=o1 + np.array([-0.02, 0.0, 0.15]), inertia=np.diag([0.08, 0.07, 0.03]),
                      damping=(1.0, 0.5), parent="L1")
    mb = mbm.build_multibody(_toy_table([thorax]))
    plain = mbm.build_multibody(_toy_table())
    assert mb.n_bodies == plain.n_bodies == 5 and mb.nv == plain.nv
    it, i1 = mb.body_index("thorax"), mb.body_index("L1")
    assert mb.carrier[it] == i1 and mb.dof_of_body[it] == mb.dof_of_body[i1]
    data = mb.model.createData()
    q = pin.integrate(mb.model, mb.neutral(), 0.05 * RNG.standard_normal(mb.nv))
    kin = mbm.kinematics(mb, data, q)
    assert np.allclose(kin.R_WB[it], kin.R_WB[i1], atol=1e-14)
    assert np.allclose(kin.p_WB[it], kin.p_WB[i1] + kin.R_WB[i1] @ (thorax.origin_ref - o1), atol=1e-14)
    # mass matrix at the reference pose: L1 block = L1 + thorax spatial inertias about L1's origin
    kin0 = mbm.kinematics(mb, data, mb.neutral())
    M = mbm.absolute_mass_matrix(mb, data, kin0)
    s = 6 * mb.dof_of_body[i1]
    mp = props["L1"]
    expected = _spatial_inertia(mp.mass, mp.com, mp.inertia, o1) + _spatial_inertia(5.0, thorax.com_ref,
                                                                                    thorax.inertia, o1)
    assert np.allclose(M[s:s + 6, s:s + 6], expected, atol=1e-12)
    # gravity: total force (m_L1 + m_thorax) g on L1; W = −∂E/∂δ and K = −∂W/∂δ by finite differences
    g = _gravity(mb, kin, tangent=True)
    assert np.allclose(g.W[s:s + 3], (mp.mass + 5.0) * mbm.GRAVITY)
    h = 1e-7
    for k in range(6 * mb.n_bodies):
        e = np.zeros(6 * mb.n_bodies)
        e[k] = 1.0
        kp = mbm.kinematics(mb, data, mbm.apply_increment(mb, kin, e, h))
        km = mbm.kinematics(mb, data, mbm.apply_increment(mb, kin, e, -h))
        assert -(_gravity(mb, kp).energy - _gravity(mb, km).energy) / (2 * h) == pytest.approx(g.W[k], abs=1e-7)
        assert np.allclose(-(_gravity(mb, kp).W - _gravity(mb, km).W) / (2 * h), g.Kbb[:, k], atol=1e-6)
    # damping: the power of the lumped damping equals the thorax's own at its origin
    C = mbm.rigid_damping(mb)
    V = RNG.standard_normal(6 * mb.n_bodies)
    v, w = V[s:s + 3], V[s + 3:s + 6]
    vt = v + np.cross(w, thorax.origin_ref - o1)
    P_L1 = 0.4 * v @ v + 0.2 * w @ w
    assert V @ C @ V - (V @ mbm.rigid_damping(plain) @ V - P_L1) == pytest.approx(P_L1 + 1.0 * vt @ vt + 0.5 * w @ w)


def test_prescribed_body_follows_its_pose_function_without_unknowns():
    """A prescribed body (e.g. the lumbar wrapping body): pose = function of other bodies' poses."""
    props = _toy_props()
    i1, i3 = VERTEBRAE.index("L1"), VERTEBRAE.index("L3")

    def between_L1_L3(R, p):
        return R[i1], 0.5 * (p[i1] + p[i3])
    wrap = mbm.Body("wrap", "prescribed", 0.5 * (props["L1"].body_com + props["L3"].body_com), pose=between_L1_L3)
    mb = mbm.build_multibody(_toy_table([wrap]))
    assert mb.n_bodies == 5 and mb.carrier[mb.body_index("wrap")] == -1 and mb.dof_of_body[mb.body_index("wrap")] == -1
    data = mb.model.createData()
    q = pin.integrate(mb.model, mb.neutral(), 0.1 * RNG.standard_normal(mb.nv))
    kin = mbm.kinematics(mb, data, q)
    iw = mb.body_index("wrap")
    assert np.allclose(kin.R_WB[iw], kin.R_WB[i1]) and np.allclose(kin.p_WB[iw], 0.5 * (kin.p_WB[i1] + kin.p_WB[i3]))
    # at the reference the pose function reproduces the table's reference origin
    kin0 = mbm.kinematics(mb, data, mb.neutral())
    assert np.allclose(kin0.p_WB[iw], wrap.origin_ref)
    with pytest.raises(ValueError, match="pose function"):
        mbm.Body("bad", "prescribed", np.zeros(3))
    with pytest.raises(ValueError, match="no unknowns"):
        mbm.build_multibody(_toy_table([wrap]), frames=[mbm.PointFrame("p", "wrap", (0.0, 0.0, 0.0))])


def test_cardan_yxz_recovers_angles_and_sign_convention():
    a, b, c = 0.3, -0.2, 0.15
    Ry = pin.exp3(np.array([0, a, 0]))
    Rx = pin.exp3(np.array([b, 0, 0]))
    Rz = pin.exp3(np.array([0, 0, c]))
    assert np.allclose(cardan_yxz(Ry @ Rx @ Rz), (a, b, c))
    # +y rotation (flexion moment +M_y) moves the anterior (+x) point down: positive flexion angle
    R = pin.exp3(np.array([0, 0.1, 0]))
    assert (R @ np.array([1.0, 0, 0]))[2] < 0 and cardan_yxz(R)[0] > 0
