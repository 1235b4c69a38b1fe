"""Verification of the FE continuum kernel (sim.fe) on synthetic meshes.

Physics checks: patch test, analytic homogeneous stresses, tangents and forces against finite
differences, objectivity, inverted-element handling, absence of volumetric locking.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from preprocessing.core.errors import LSSInputError
from sim.fe.elements import HEX8_NODES
from sim.fe import lumped_mass
from sim.fe import (AN, FACET, HEX8, NP, WEDGE6, MooneyRivlin, NeoHookean, Yeoh, cauchy_stress, evaluate,
                    nodal_pressure, prepare, write_vtu)
from sim.fe.meshgen import box_hex8, hex8_to_wedge6

H = 0.01  # element size used for the small meshes [m]


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def _model(mats, cell="hex8", shape=(2, 1, 1), distort=0.0, seed=0, volumetric="mean_dilatation"):
    X, conn = box_hex8(shape, tuple(H * s for s in shape))
    if cell == "wedge6":
        conn = hex8_to_wedge6(conn)
    if distort:
        X = X + np.random.default_rng(seed).uniform(-distort, distort, X.shape) * H
    mi = np.arange(len(conn)) % len(mats)
    return prepare(X, conn, cell, mi, mats, volumetric=volumetric)


def _random_state(model, scale=0.08, seed=1):
    """Moderately large random deformation: affine stretch/shear plus nodal noise."""
    rng = np.random.default_rng(seed)
    A = np.eye(3) + rng.uniform(-scale, scale, (3, 3))
    return model.X @ A.T + rng.normal(scale=0.3 * scale * H, size=model.X.shape)


def _fd_jacobian(model, x, h):
    n = x.size
    Kfd = np.empty((n, n))
    for j in range(n):
        dx = np.zeros(n)
        dx[j] = h
        fp = evaluate(model, x + dx.reshape(x.shape), tangent=False).f_int
        fm = evaluate(model, x - dx.reshape(x.shape), tangent=False).f_int
        Kfd[:, j] = (fp - fm) / (2 * h)
    return Kfd


def _fd_force(model, x, h):
    g = np.empty(x.size)
    for j in range(x.size):
        dx = np.zeros(x.size)
        dx[j] = h
        g[j] = (evaluate(model, x + dx.reshape(x.shape), False).energy
                - evaluate(model, x - dx.reshape(x.shape), False).energy) / (2 * h)
    return g


def _sigma_analytic(mat, F):
    """Cauchy stress of a homogeneous deformation F, written out from the energy (not from sim.fe).

    Isochoric split (Yeoh, MR): σ = (2/J) dev[(ψ1 + Ī1 ψ2) b̄ - ψ2 b̄²] + K(J-1) I.
    Neo-Hookean: σ = (μ/J)(b - I) + (λ ln J / J) I.
    """
    J = np.linalg.det(F)
    b = F @ F.T
    I = np.eye(3)
    if isinstance(mat, NeoHookean):
        return mat.mu / J * (b - I) + mat.lam * np.log(J) / J * I
    bb = J ** (-2 / 3) * b
    I1b = np.trace(bb)
    if isinstance(mat, Yeoh):
        t = I1b - 3
        p1, p2 = mat.C1 + 2 * mat.C2 * t + 3 * mat.C3 * t ** 2, 0.0
    else:
        p1, p2 = mat.C10, mat.C01
    tau = (p1 + I1b * p2) * bb - p2 * bb @ bb
    dev = tau - np.trace(tau) / 3 * I
    return 2 / J * dev + mat.K * (J - 1) * I


def _sigma_complex_step(mat, stretches):
    """Principal Cauchy stresses σ_i = λ_i/J ∂W/∂λ_i by complex-step differentiation of W(λ1, λ2, λ3)."""
    def W(l):
        J = l[0] * l[1] * l[2]
        if isinstance(mat, NeoHookean):
            I1 = (l ** 2).sum()
            return mat.mu / 2 * (I1 - 3) - mat.mu * np.log(J) + mat.lam / 2 * np.log(J) ** 2
        I1b = J ** (-2 / 3) * (l ** 2).sum()
        I2b = J ** (-4 / 3) * (l[0] ** 2 * l[1] ** 2 + l[1] ** 2 * l[2] ** 2 + l[0] ** 2 * l[2] ** 2)
        if isinstance(mat, Yeoh):
            t = I1b - 3
            w = mat.C1 * t + mat.C2 * t ** 2 + mat.C3 * t ** 3
        else:
            w = mat.C10 * (I1b - 3) + mat.C01 * (I2b - 3)
        return w + mat.K / 2 * (J - 1) ** 2

    lam = np.asarray(stretches, dtype=complex)
    J = np.prod(stretches)
    out = []
    for i in range(3):
        d = lam.copy()
        d[i] += 1e-30j
        out.append(stretches[i] / J * W(d).imag / 1e-30)
    return np.array(out)


# ------------------------------------------------------------------------------------------------
# materials and reference elements
# ------------------------------------------------------------------------------------------------
def test_spec_material_values():
    assert (NP.C1, NP.C2, NP.C3, NP.K) == (0.2e6, 0.2e6, 6.0e6, 1.8e8)
    assert NP.bulk_modulus / NP.shear_modulus == pytest.approx(450.0)
    assert (AN.C10, AN.C01) == (0.18e6, 0.045e6)
    assert AN.K == pytest.approx(2.25e6, rel=1e-12)
    assert FACET.mu == pytest.approx(1.25e6) and FACET.lam == pytest.approx(5.0e6)
    assert FACET.bulk_modulus == 0.0


@pytest.mark.parametrize("ref", [HEX8, WEDGE6], ids=["hex8", "wedge6"])
def test_reference_element(ref):
    assert ref.N.sum(axis=1) == pytest.approx(np.ones(ref.n_gauss))
    assert np.abs(ref.dN.sum(axis=1)).max() < 1e-14
    assert ref.extrapolation.sum(axis=1) == pytest.approx(np.ones(ref.n_nodes))
    # extrapolation reproduces a linear field exactly at the nodes
    f_gp = ref.gauss_points @ np.array([0.3, -1.2, 0.7]) + 2.0
    xi_nodes = HEX8_NODES if ref.name == "hex8" else np.array(
        [[0, 0, -1], [1, 0, -1], [0, 1, -1], [0, 0, 1], [1, 0, 1], [0, 1, 1]], dtype=float)
    assert ref.extrapolation @ f_gp == pytest.approx(xi_nodes @ np.array([0.3, -1.2, 0.7]) + 2.0)
    assert ref.gauss_weights.sum() == pytest.approx({"hex8": 8.0, "wedge6": 1.0}[ref.name])


def test_volumes_and_dof_layout():
    m = _model((NP,), shape=(2, 1, 1))
    assert m.V0 == pytest.approx(np.full(2, H ** 3))
    assert m.n_dofs == 36
    x = _random_state(m)
    r = evaluate(m, x)
    assert r.f_int.shape == (36,) and r.K.shape == (36, 36)
    # dof numbering 3*node + component: f_int[3a+c] = dW/dx[a,c]
    h = 1e-9
    a, c = 5, 2
    xp, xm = x.copy(), x.copy()
    xp[a, c] += h
    xm[a, c] -= h
    dW = (evaluate(m, xp, False).energy - evaluate(m, xm, False).energy) / (2 * h)
    assert r.f_int[3 * a + c] == pytest.approx(dW, rel=1e-6)
    assert np.array_equal(m.dofs([a]), [3 * a, 3 * a + 1, 3 * a + 2])


# ------------------------------------------------------------------------------------------------
# consistency: f = dW/dx, K = df/dx, symmetry
# ------------------------------------------------------------------------------------------------
CASES = [
    ("hex8-yeoh", (NP,), "hex8", "mean_dilatation"),
    ("hex8-mooney-rivlin", (AN,), "hex8", "mean_dilatation"),
    ("wedge6-neohookean", (FACET,), "wedge6", "mean_dilatation"),
    ("hex8-np+an", (NP, AN), "hex8", "mean_dilatation"),
    ("wedge6-yeoh", (NP,), "wedge6", "mean_dilatation"),
    ("hex8-np+an-gauss", (NP, AN), "hex8", "gauss"),
    ("hex8-yeoh-mr-neohookean", (NP, AN, FACET), "hex8", "mean_dilatation"),
    ("wedge6-mooney-rivlin+neohookean", (AN, FACET), "wedge6", "mean_dilatation"),
]


@pytest.mark.parametrize("name,mats,cell,vol", CASES, ids=[c[0] for c in CASES])
def test_tangent_and_force_match_finite_differences(name, mats, cell, vol):
    m = _model(mats, cell, shape=(2, 1, 1), distort=0.15, volumetric=vol)
    x = _random_state(m)
    r = evaluate(m, x)
    assert r.ok and np.isfinite(r.energy)
    K = r.K.toarray()
    assert np.array_equal(K, K.T), "assembled tangent must be exactly symmetric"
    Kfd = _fd_jacobian(m, x, h=1e-7 * H)
    err_K = np.abs(K - Kfd).max() / np.abs(K).max()
    assert err_K < 1e-6, f"{name}: tangent vs FD rel. error {err_K:.2e}"
    g = _fd_force(m, x, h=1e-7 * H)
    err_f = np.abs(r.f_int - g).max() / np.abs(r.f_int).max()
    assert err_f < 1e-6, f"{name}: force vs FD energy rel. error {err_f:.2e}"


def test_no_tangent_path_matches():
    m = _model((NP, AN), shape=(2, 2, 1), distort=0.1)
    x = _random_state(m)
    a, b = evaluate(m, x, True), evaluate(m, x, False)
    assert b.K is None
    assert a.energy == pytest.approx(b.energy, rel=1e-13)
    assert np.abs(a.f_int - b.f_int).max() <= 1e-10 * np.abs(a.f_int).max()


# ------------------------------------------------------------------------------------------------
# homogeneous deformations against analytic stresses
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mat", [NP, AN, FACET], ids=["yeoh", "mooney-rivlin", "neohookean"])
@pytest.mark.parametrize("kind", ["uniaxial", "hydrostatic", "triaxial"])
def test_single_hex_homogeneous_stress(mat, kind):
    X, conn = box_hex8((1, 1, 1), (H, H, H))
    m = prepare(X, conn, "hex8", [0], (mat,))
    lam = {"uniaxial": (1.15, 1.0, 1.0), "hydrostatic": (0.97, 0.97, 0.97), "triaxial": (1.1, 0.95, 0.98)}[kind]
    F = np.diag(lam)
    x = X @ F.T
    sig = cauchy_stress(m, x)
    expected = _sigma_analytic(mat, F)
    cs = np.diag(_sigma_complex_step(mat, np.array(lam)))
    scale = np.abs(expected).max()
    assert np.abs(expected - cs).max() <= 1e-9 * scale      # the two analytic forms agree
    assert np.abs(sig - expected).max() <= 1e-9 * scale     # every Gauss point
    r = evaluate(m, x)
    # one element: mean dilatation equals the local J
    assert r.J_bar[0] == pytest.approx(np.prod(lam), rel=1e-13)
    if mat.bulk_modulus > 0:
        assert r.pressure[0] == pytest.approx(mat.K * (np.prod(lam) - 1), rel=1e-10)
    assert r.pressure[0] == pytest.approx(np.trace(expected) / 3, rel=1e-9, abs=1e-9 * scale)
    # nodal forces on the x = H face carry σ_xx times the current face area
    face = np.flatnonzero(np.isclose(X[:, 0], H))
    Fx = r.f_int[3 * face].sum()
    assert Fx == pytest.approx(expected[0, 0] * lam[1] * lam[2] * H * H, rel=1e-9, abs=1e-9 * scale * H * H)


def test_uniaxial_stress_newton_solve():
    """One Yeoh hex stretched 20 % along x with free lateral faces (symmetry BCs): σ_yy = σ_zz = 0,
    σ_xx equals the analytic value for the lateral stretch solving σ_yy(λ, λ_t) = 0; Newton converges
    quadratically with the analytic tangent."""
    mat = NP
    X, conn = box_hex8((1, 1, 1), (H, H, H))
    m = prepare(X, conn, "hex8", [0], (mat,))
    lam = 1.2
    fixed = []
    for c in range(3):
        fixed += list(3 * np.flatnonzero(np.isclose(X[:, c], 0.0)) + c)
    xface = np.flatnonzero(np.isclose(X[:, 0], H))
    fixed += list(3 * xface)
    fixed = np.unique(fixed)
    free = np.setdiff1d(np.arange(m.n_dofs), fixed)
    x = X.copy()
    x[:, 0] *= lam
    norms = []
    for _ in range(12):
        r = evaluate(m, x)
        res = r.f_int[free]
        norms.append(np.linalg.norm(res))
        if norms[-1] < 1e-12 * mat.K * H * H:
            break
        K = r.K[free][:, free]
        dx = spla.spsolve(K.tocsc(), -res)
        xf = x.ravel().copy()
        xf[free] += dx
        x = xf.reshape(x.shape)
    assert norms[-1] < 1e-6 * norms[0]
    sig = cauchy_stress(m, x)[0, 0]

    def lateral(lt):
        return _sigma_analytic(mat, np.diag([lam, lt, lt]))[1, 1]

    lt = brentq(lateral, 0.5, 1.0)
    ref = _sigma_analytic(mat, np.diag([lam, lt, lt]))
    assert np.abs(sig[1, 1]) < 1e-8 * abs(ref[0, 0]) and np.abs(sig[2, 2]) < 1e-8 * abs(ref[0, 0])
    assert sig[0, 0] == pytest.approx(ref[0, 0], rel=1e-8)
    assert x[:, 1].max() == pytest.approx(lt * H, rel=1e-10)
    # quadratic convergence: once in the asymptotic range the residual is squared each step
    tail = [n / norms[0] for n in norms]
    assert len(norms) <= 9, f"Newton needed {len(norms)} iterations: {tail}"
    k = next(i for i, t in enumerate(tail) if t < 1e-3)
    if k + 1 < len(tail) and tail[k + 1] > 1e-13:
        assert tail[k + 1] <= 10 * tail[k] ** 2, tail


# ------------------------------------------------------------------------------------------------
# patch test
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mats,cell", [((NP,), "hex8"), ((AN,), "hex8"), ((FACET,), "hex8"),
                                       ((FACET,), "wedge6"), ((NP,), "wedge6")],
                         ids=["yeoh", "mooney-rivlin", "neohookean", "wedge-neohookean", "wedge-yeoh"])
def test_patch_affine_field(mats, cell):
    """2×2×2 patch with a distorted interior node: an affine map gives uniform stress and zero
    residual at the interior node (and J̄ = det A in every element)."""
    X, conn = box_hex8((2, 2, 2), (2 * H, 2 * H, 2 * H))
    centre = np.flatnonzero(np.all(np.isclose(X, H), axis=1))
    assert centre.size == 1
    X = X.copy()
    X[centre] += np.array([0.23, -0.17, 0.31]) * H
    if cell == "wedge6":
        conn = hex8_to_wedge6(conn)
    mi = np.arange(len(conn)) % len(mats)
    m = prepare(X, conn, cell, mi, mats)
    A = np.array([[1.08, 0.05, -0.03], [0.02, 0.95, 0.04], [-0.06, 0.01, 1.03]])
    x = X @ A.T + np.array([0.001, -0.002, 0.003])
    r = evaluate(m, x)
    assert r.J_bar == pytest.approx(np.full(m.n_elements, np.linalg.det(A)), rel=1e-12)
    sig = cauchy_stress(m, x)
    for k in range(len(mats)):
        s = sig[mi == k].reshape(-1, 3, 3)
        ref = _sigma_analytic(mats[k], A)
        assert np.abs(s - ref).max() <= 1e-9 * np.abs(ref).max()
    scale = np.abs(r.f_int).max()
    res_centre = np.abs(r.f_int[m.dofs(centre)]).max()
    assert res_centre <= 1e-10 * scale, f"interior residual {res_centre / scale:.2e} of max nodal force"


# ------------------------------------------------------------------------------------------------
# objectivity
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mats,cell", [((NP, AN), "hex8"), ((FACET,), "wedge6")], ids=["np+an", "facet"])
def test_rigid_motion(mats, cell):
    m = _model(mats, cell, shape=(2, 2, 1), distort=0.1)
    R = Rotation.from_rotvec([0.4, -1.1, 0.7]).as_matrix()
    t = np.array([0.02, -0.01, 0.05])
    r0 = evaluate(m, m.X @ R.T + t)
    mu = max(mm.shear_modulus for mm in mats)
    assert abs(r0.energy) <= 1e-12 * mu * m.V0.sum()
    assert np.abs(r0.f_int).max() <= 1e-10 * mu * H * H
    assert r0.J_bar == pytest.approx(np.ones(m.n_elements), rel=1e-12)
    # a deformed state and its rotated copy: same energy, rotated forces and tangent
    x = _random_state(m)
    a = evaluate(m, x)
    b = evaluate(m, x @ R.T + t)
    assert b.energy == pytest.approx(a.energy, rel=1e-11)
    fa = a.f_int.reshape(-1, 3) @ R.T
    assert np.abs(b.f_int.reshape(-1, 3) - fa).max() <= 1e-10 * np.abs(fa).max()
    Rb = np.kron(np.eye(m.n_nodes), R)
    Kr = Rb @ a.K.toarray() @ Rb.T
    assert np.abs(b.K.toarray() - Kr).max() <= 1e-9 * np.abs(Kr).max()


# ------------------------------------------------------------------------------------------------
# bad input and inverted states
# ------------------------------------------------------------------------------------------------
def test_prepare_rejects_inverted_element_naming_it():
    X, conn = box_hex8((3, 1, 1), (3 * H, H, H))
    conn = conn.copy()
    conn[1] = conn[1][[4, 5, 6, 7, 0, 1, 2, 3]]           # top/bottom swapped -> det J0 < 0
    with pytest.raises(LSSInputError, match=r"element 1002") as exc:
        prepare(X, conn, "hex8", [0, 0, 0], (NP,), element_ids=[1001, 1002, 1003], source="L45_NP.elem")
    assert "L45_NP.elem" in str(exc.value)


def test_prepare_rejects_degenerate_elements():
    X, conn = box_hex8((2, 1, 1), (2 * H, H, H))
    flat = X.copy()
    top = np.flatnonzero(np.isclose(X[:, 2], H) & (X[:, 0] > 0.5 * H))
    flat[top, 2] = 0.0                                       # element 1 squashed to zero height
    with pytest.raises(LSSInputError, match=r"element 8"):
        prepare(flat, conn, "hex8", [0, 0], (NP,), element_ids=[7, 8])
    rep = conn.copy()
    rep[0, 3] = rep[0, 2]                                    # repeated node
    with pytest.raises(LSSInputError, match=r"repeated node.*element 7|element 7.*repeated"):
        prepare(X, rep, "hex8", [0, 0], (NP,), element_ids=[7, 8])
    with pytest.raises(LSSInputError, match="out of range"):
        prepare(X, conn + 100, "hex8", [0, 0], (NP,))
    with pytest.raises(LSSInputError, match="material index"):
        prepare(X, conn, "hex8", [0, 1], (NP,))


def test_evaluate_reports_inverted_elements():
    m = _model((NP,), shape=(3, 1, 1))
    x = m.X.copy()
    # push the top face of element 2 (x in [2H, 3H]) through its bottom face
    sel = (m.X[:, 0] > 2.5 * H) & np.isclose(m.X[:, 2], H)
    x[sel, 2] = -0.5 * H
    r = evaluate(m, x)
    assert list(r.inverted) == [2]
    assert r.energy == np.inf and r.K is None and np.all(np.isnan(r.f_int))
    assert r.min_detF < 0
    assert not r.ok
    with pytest.raises(ValueError, match="inverted"):
        cauchy_stress(m, x)


# ------------------------------------------------------------------------------------------------
# volumetric locking
# ------------------------------------------------------------------------------------------------
def _cantilever_tip(mat, volumetric, load=1e-3):
    """Block 10×1×1 (units of b = 4 mm), 10×2×2 hex8, clamped at x = 0, shear load on the tip
    face (total ``load`` N in -z, small -> linear regime). Returns the mean tip deflection [m]."""
    b = 0.004
    X, conn = box_hex8((10, 2, 2), (10 * b, b, b))
    m = prepare(X, conn, "hex8", np.zeros(len(conn), int), (mat,), volumetric=volumetric)
    clamp = np.flatnonzero(np.isclose(X[:, 0], 0.0))
    tip = np.flatnonzero(np.isclose(X[:, 0], 10 * b))
    fixed = m.dofs(clamp)
    free = np.setdiff1d(np.arange(m.n_dofs), fixed)
    # consistent nodal loads of a uniform traction on a 2×2 bilinear face grid: weights 1,2,1 x 1,2,1
    wy = np.where(np.isclose(X[tip, 1], 0) | np.isclose(X[tip, 1], b), 1.0, 2.0)
    wz = np.where(np.isclose(X[tip, 2], 0) | np.isclose(X[tip, 2], b), 1.0, 2.0)
    w = wy * wz / (wy * wz).sum()
    fext = np.zeros(m.n_dofs)
    fext[3 * tip + 2] = -load * w
    x = X.copy()
    for _ in range(6):
        r = evaluate(m, x)
        res = (r.f_int - fext)[free]
        if np.linalg.norm(res) < 1e-10 * load:
            break
        dx = spla.spsolve(r.K[free][:, free].tocsc(), -res)
        xf = x.ravel().copy()
        xf[free] += dx
        x = xf.reshape(x.shape)
    return -(x[tip, 2] - X[tip, 2]).mean(), b


def test_no_volumetric_locking_in_bending():
    mu = NP.shear_modulus                                    # K/μ = 450 (the NP values)
    near_incomp = MooneyRivlin(C10=mu / 2, C01=0.0, K=450 * mu)
    nu_c = 0.3
    compressible = MooneyRivlin(C10=mu / 2, C01=0.0, K=2 * mu * (1 + nu_c) / (3 * (1 - 2 * nu_c)))

    def beam(nu, b, load=1e-3):                              # Timoshenko tip deflection
        E = 2 * mu * (1 + nu)
        L, I, A = 10 * b, b ** 4 / 12, b * b
        return load * L ** 3 / (3 * E * I) + load * L / (5 / 6 * mu * A)

    nu_i = (3 * 450 - 2) / (2 * (3 * 450 + 1))
    d_md, b = _cantilever_tip(near_incomp, "mean_dilatation")
    d_full, _ = _cantilever_tip(near_incomp, "gauss")
    d_comp, _ = _cantilever_tip(compressible, "mean_dilatation")
    r_md, r_full, r_comp = d_md / beam(nu_i, b), d_full / beam(nu_i, b), d_comp / beam(nu_c, b)
    # mean dilatation keeps the near-incompressible block as flexible (relative to beam theory) as
    # the compressible one; full integration of the bulk term locks
    assert r_md > 0.9 * r_comp, (r_md, r_comp)
    assert r_full < 0.5 * r_md, (r_full, r_md)


# ------------------------------------------------------------------------------------------------
# pressure post-processing and export
# ------------------------------------------------------------------------------------------------
def test_nodal_pressure_uniform_compression():
    m = _model((NP, AN), shape=(2, 2, 2), distort=0.1)
    s = 0.98
    r = evaluate(m, m.X * s)
    p_np = -NP.K * (s ** 3 - 1)
    p_an = -AN.K * (s ** 3 - 1)
    assert r.pressure[m.material_index == 0] == pytest.approx(-p_np, rel=1e-10)
    pn = nodal_pressure(m, r)
    only_np = np.setdiff1d(np.unique(m.conn[m.material_index == 0]), np.unique(m.conn[m.material_index == 1]))
    only_an = np.setdiff1d(np.unique(m.conn[m.material_index == 1]), np.unique(m.conn[m.material_index == 0]))
    assert pn[only_np] == pytest.approx(p_np, rel=1e-9)
    assert pn.min() >= p_an * (1 - 1e-9) and pn.max() <= p_np * (1 + 1e-9)
    # restricted to the NP elements (ArtiSynth: the NP is its own FEM model) every NP node carries p_np
    np_nodes = np.unique(m.conn[m.material_index == 0])
    pn_np = nodal_pressure(m, r, nodes=np_nodes, elements=m.material_index == 0)
    assert pn_np == pytest.approx(np.full(np_nodes.size, p_np), rel=1e-9)
    assert np.array_equal(pn_np, nodal_pressure(m, r, elements=np.flatnonzero(m.material_index == 0))[np_nodes])
    assert np.isnan(nodal_pressure(m, r, elements=m.material_index == 0)[only_an]).all()
    # facet (Neo-Hookean) elements: -σ_m of the analytic stress
    mf = _model((FACET,), "wedge6", shape=(2, 1, 1))
    rf = evaluate(mf, mf.X * s)
    expected = -np.trace(_sigma_analytic(FACET, s * np.eye(3))) / 3
    assert nodal_pressure(mf, rf) == pytest.approx(np.full(mf.n_nodes, expected), rel=1e-10)


@pytest.mark.parametrize("cell", ["hex8", "wedge6"])
def test_write_vtu_roundtrip(tmp_path, cell):
    import meshio

    m = _model((NP,), cell, shape=(2, 1, 1))
    x = _random_state(m)
    r = evaluate(m, x, tangent=False)
    path = write_vtu(tmp_path / "out" / "disc.vtu", m, x, point_data={"p": nodal_pressure(m, r)},
                     cell_data={"J_bar": r.J_bar})
    mesh = meshio.read(path)
    assert mesh.points == pytest.approx(x)
    block = mesh.cells[0]
    assert block.type == {"hex8": "hexahedron", "wedge6": "wedge"}[cell]
    assert block.data.shape == m.conn.shape
    assert set(mesh.point_data) >= {"p", "displacement"}
    assert mesh.cell_data["J_bar"][0] == pytest.approx(r.J_bar)
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")], "temporary file left behind"


@pytest.mark.parametrize("threads,block", [(1, 1), (1, 5), (2, 3), (2, 1000)])
def test_blocking_and_threads_do_not_change_results(threads, block):
    m = _model((NP, AN, FACET), shape=(3, 2, 2), distort=0.1)
    x = _random_state(m)
    ref = evaluate(m, x, block=10_000)
    with ThreadPoolExecutor(max_workers=threads) as ex:
        executor = ex if threads > 1 else None
        r = evaluate(m, x, executor=executor, block=block)
        rf = evaluate(m, x, tangent=False, executor=executor, block=block)
    assert r.energy == pytest.approx(ref.energy, rel=1e-13)
    assert np.abs(r.f_int - ref.f_int).max() <= 1e-12 * np.abs(ref.f_int).max()
    assert abs(r.K - ref.K).max() <= 1e-12 * abs(ref.K).max()
    assert np.array_equal(r.J_bar, ref.J_bar) and np.array_equal(r.pressure, ref.pressure)
    assert np.array_equal(r.sigma_m_gp, ref.sigma_m_gp)
    assert np.abs(rf.f_int - ref.f_int).max() <= 1e-12 * np.abs(ref.f_int).max()


def test_lumped_mass():

    m = _model((NP, AN), shape=(2, 2, 1), distort=0.1)
    for scheme in ("rowsum", "equal"):
        mass = lumped_mass(m, [1000.0, 1200.0], scheme)
        total = np.sum(np.where(m.material_index == 0, 1000.0, 1200.0) * m.V0)
        assert mass.sum() == pytest.approx(total, rel=1e-13) and mass.min() > 0
    reg = _model((NP,), shape=(2, 1, 1))
    corner_mass = lumped_mass(reg, [1000.0])
    assert corner_mass.max() == pytest.approx(2 * corner_mass.min())   # shared face nodes carry two eighths
