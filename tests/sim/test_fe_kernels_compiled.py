"""Compiled FE kernels (sim.fe.kernels) against the numpy path (sim.fe.assembly), and the sparse
factorisation back ends (sim.solver.sparse) against scipy's spsolve, on synthetic meshes and the real
L4/5 disc. Contracts: same SolidResult fields, same CSR pattern, values equal to 1e-10 relative."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from preprocessing.passive.passive_model import load_disc
from sim.fe import AN, FACET, NP, MooneyRivlin, NeoHookean, Yeoh, evaluate, prepare
from sim.fe.kernels import compile_plan, evaluate_compiled
from sim.fe.meshgen import box_hex8, hex8_to_wedge6
from sim.solver.sparse import BACKENDS, SymmetricSolver, availability

H = 0.01       # m
RTOL = 1e-10


def _synthetic(mats, cell, volumetric="mean_dilatation", shape=(3, 2, 2), seed=0):
    X, conn = box_hex8(shape, tuple(H * s for s in shape))
    if cell == "wedge6":
        conn = hex8_to_wedge6(conn)
    X = X + np.random.default_rng(seed).uniform(-0.15, 0.15, X.shape) * H
    return prepare(X, conn, cell, np.arange(len(conn)) % len(mats), mats, volumetric=volumetric)


def _state(X, seed, scale=0.08, noise=0.02 * H):
    rng = np.random.default_rng(seed)
    A = np.eye(3) + rng.uniform(-scale, scale, (3, 3))
    c = X.mean(axis=0)
    return c + (X - c) @ A.T + rng.normal(scale=noise, size=X.shape)


def _rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / max(np.abs(np.asarray(a)).max(), 1e-300))


def _assert_same(model, x, plan):
    for tangent in (False, True):
        rn = evaluate(model, x, tangent)
        rc = evaluate_compiled(model, x, tangent, plan=plan)
        assert rn.ok and rc.ok and rn.min_detF > 0
        assert rc.energy == pytest.approx(rn.energy, rel=RTOL)
        for name in ("f_int", "J_bar", "pressure", "detF", "sigma_m_gp"):
            assert getattr(rc, name).shape == getattr(rn, name).shape, name
            assert _rel(getattr(rn, name), getattr(rc, name)) < RTOL, name
        assert rc.min_detF == pytest.approx(rn.min_detF, rel=RTOL)
        assert rc.inverted.size == 0
        if tangent:
            assert np.array_equal(rc.K.indptr, rn.K.indptr) and np.array_equal(rc.K.indices, rn.K.indices)
            assert _rel(rn.K.data, rc.K.data) < RTOL
            assert (rc.K - rc.K.T).count_nonzero() == 0           # bitwise symmetric, as the numpy path
        else:
            assert rc.K is None


CASES = {
    "hex8 Yeoh mean dilatation": ((NP,), "hex8", "mean_dilatation"),
    "hex8 Mooney-Rivlin mean dilatation": ((AN,), "hex8", "mean_dilatation"),
    "hex8 NP+AN mean dilatation": ((NP, AN), "hex8", "mean_dilatation"),
    "hex8 NP+AN gauss": ((NP, AN), "hex8", "gauss"),
    "hex8 Neo-Hookean": ((FACET,), "hex8", "mean_dilatation"),
    "wedge6 Neo-Hookean": ((FACET,), "wedge6", "mean_dilatation"),
    "wedge6 Yeoh mean dilatation": ((NP,), "wedge6", "mean_dilatation"),
    "wedge6 Mooney-Rivlin gauss": ((AN,), "wedge6", "gauss"),
    "hex8 three materials": ((Yeoh(0.3e6, 0.1e6, 2e6, 5e7), MooneyRivlin(0.2e6, 0.05e6, 3e6),
                              NeoHookean(1e6, 4e6)), "hex8", "mean_dilatation"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_synthetic_mesh_matches_numpy_path(case):
    mats, cell, vol = CASES[case]
    model = _synthetic(mats, cell, vol)
    plan = compile_plan(model)
    for seed in (1, 2):
        x = _state(model.X, seed)
        _assert_same(model, x, plan)


@pytest.fixture(scope="module")
def disc(vhp_geometry):
    d = load_disc(vhp_geometry, "L45")
    return d, prepare(d.coords, d.conn, "hex8", d.region, (NP, AN), element_ids=d.elem_ids)


def test_real_disc_random_states_match_numpy_path(disc):
    d, model = disc
    plan = compile_plan(model)
    assert plan.slots.shape == (1716, 300)
    for seed in (3, 4):
        x = _state(d.coords, seed, scale=0.03, noise=0.1e-3)
        _assert_same(model, x, plan)


def test_inverted_state_reported_like_numpy_path():
    model = _synthetic((NP, AN), "hex8")
    x = model.X.copy()
    x[model.conn[4, 6]] = x[model.conn[4, 0]] - 0.2 * H          # fold element 4 through itself
    rn, rc = evaluate(model, x), evaluate_compiled(model, x)
    assert not rn.ok and not rc.ok
    assert np.array_equal(rn.inverted, rc.inverted) and 4 in rc.inverted
    assert rc.energy == np.inf and rc.K is None and np.isnan(rc.f_int).all()
    assert _rel(rn.J_bar, rc.J_bar) < RTOL and rc.min_detF == pytest.approx(rn.min_detF, rel=RTOL)
    assert np.array_equal(np.isnan(rn.pressure), np.isnan(rc.pressure))


def test_plan_of_another_model_rejected():
    a, b = _synthetic((NP,), "hex8"), _synthetic((NP,), "wedge6")
    with pytest.raises(ValueError, match="another model"):
        evaluate_compiled(a, a.X, plan=compile_plan(b))


# ---------------------------------------------------------------------------------------- back ends
@pytest.fixture(scope="module")
def disc_block(disc):
    """K_ff of the L4/5 disc (endplate nodes fixed) near the reference state (positive definite, as the
    real blocks are near equilibrium), 12 + 1 right-hand sides and their spsolve solutions."""
    d, model = disc
    x = d.coords + np.random.default_rng(5).normal(scale=1e-6, size=d.coords.shape)
    K = evaluate(model, x).K
    free = model.dofs(d.free_nodes)
    Kff = K[free][:, free].tocsr()
    rng = np.random.default_rng(0)
    B = rng.normal(size=(free.size, 13))
    return Kff, B, spla.spsolve(Kff.tocsc(), B)


@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_solves_match_spsolve(backend, disc_block):
    reason = availability()[backend]
    if reason:
        pytest.skip(reason)
    K, B, X = disc_block
    assert spla.norm(K - K.T) / spla.norm(K) < 1e-14
    with SymmetricSolver(K, backend) as S:
        for scale in (1.0, 2.5):                       # second numeric factorisation reuses the analysis
            S.factorise((K * scale).tocsr())
            assert _rel(X[:, :12] / scale, S.solve(B[:, :12])) < RTOL
            assert _rel(X[:, 12] / scale, S.solve(B[:, 12])) < RTOL
        assert S.stats == {"factorisations": 2, "reanalyses": 0, "fallbacks": 0}
        assert S.nnz_factor > K.nnz // 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_new_pattern_and_indefinite_matrix(backend):
    reason = availability()[backend]
    if reason:
        pytest.skip(reason)
    n = 60
    rng = np.random.default_rng(1)
    A = sp.random(n, n, density=0.08, random_state=2)
    A = (A + A.T + sp.eye(n) * 4.0).tocsr()
    b = rng.normal(size=n)
    with SymmetricSolver(A, backend) as S:
        S.factorise(A)
        assert _rel(spla.spsolve(A.tocsc(), b), S.solve(b)) < RTOL
        A2 = (A + 0.1 * (sp.diags(np.ones(n - 1), 1) + sp.diags(np.ones(n - 1), -1))).tocsr()   # more entries, PD
        S.factorise(A2)
        assert S.stats["reanalyses"] == (0 if A2.nnz == A.nnz else 1)
        assert _rel(spla.spsolve(A2.tocsc(), b), S.solve(b)) < RTOL
        shift = float(np.sort(np.linalg.eigvalsh(A2.toarray()))[n // 2]) + 1e-3   # symmetric indefinite
        A3 = (A2 - shift * sp.eye(n)).tocsr()
        S.factorise(A3)
        assert _rel(spla.spsolve(A3.tocsc(), b), S.solve(b)) < 1e-8
        if backend == "cholmod":
            assert S.stats["fallbacks"] == 1                 # LLᵀ refuses, SuperLU takes over
