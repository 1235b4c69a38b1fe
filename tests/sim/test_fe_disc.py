"""FE kernel on the real L4/5 disc (NP + AN rings R1..R4 merged by node id as in LSSBase.java l. 1537-1711;
reference volumes computed from the repository meshes).

Uses the importer's ``load_disc`` (preprocessing.passive.passive_model) for the mesh and node sets.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from preprocessing.passive.passive_model import load_disc
from preprocessing.passive.passive_model import load_legacy_facet
from sim.fe import FACET
from sim.fe import AN
from sim.fe import NP
from sim.fe import evaluate
from sim.fe import nodal_pressure
from sim.fe import prepare


@pytest.fixture(scope="module")
def disc(vhp_geometry):
    return load_disc(vhp_geometry, "L45")


@pytest.fixture(scope="module")
def model(disc):
    return prepare(disc.coords, disc.conn, "hex8", disc.region, (NP, AN), element_ids=disc.elem_ids,
                   source="L45_NP/AN_R1..R4.elem")


def test_counts_and_volumes(disc, model):
    assert model.n_nodes == 2149 and model.n_elements == 1716
    assert np.count_nonzero(disc.region == 0) == 756
    # computed from the repository meshes: NP 9783.3 mm^3; AN rings 2584.1 + 2448.4 + 2919.9 + 3317.4 mm^3
    assert model.V0[disc.region == 0].sum() * 1e9 == pytest.approx(9783.3, abs=0.06)
    assert model.V0[disc.region == 1].sum() * 1e9 == pytest.approx(2584.1 + 2448.4 + 2919.9 + 3317.4, abs=0.2)
    assert len(disc.free_nodes) == 1535
    assert model.csr_indptr[-1] == model.nnz


def _random_state(disc, seed=3, amp=0.1e-3):
    rng = np.random.default_rng(seed)
    A = np.eye(3) + rng.uniform(-0.03, 0.03, (3, 3))
    c = disc.coords.mean(axis=0)
    return c + (disc.coords - c) @ A.T + rng.normal(scale=amp, size=disc.coords.shape)


def test_whole_disc_tangent_matches_directional_finite_difference(disc, model):
    x = _random_state(disc)
    r = evaluate(model, x)
    assert r.ok and r.min_detF > 0.5
    assert (r.K - r.K.T).count_nonzero() == 0
    rng = np.random.default_rng(11)
    for _ in range(2):
        d = rng.normal(size=x.shape)
        d /= np.abs(d).max()
        h = 1e-9                                            # m, ~1e-5 of an element size
        fp = evaluate(model, x + h * d, tangent=False)
        fm = evaluate(model, x - h * d, tangent=False)
        Kd = r.K @ d.ravel()
        fd = (fp.f_int - fm.f_int) / (2 * h)
        err = np.linalg.norm(fd - Kd) / np.linalg.norm(Kd)
        assert err < 1e-6, f"whole-disc tangent vs central FD: {err:.2e}"
        dW = (fp.energy - fm.energy) / (2 * h)
        assert dW == pytest.approx(r.f_int @ d.ravel(), rel=1e-6)


def test_whole_disc_rigid_rotation(disc, model):
    R = Rotation.from_rotvec([0.3, 0.2, -0.5]).as_matrix()
    r = evaluate(model, disc.coords @ R.T + 0.01)
    assert abs(r.energy) < 1e-12
    assert np.abs(r.f_int).max() < 1e-12 * NP.K * 1e-6     # << K·(1 mm)²


def test_disc_compression_newton_and_idp(disc, model):
    """Axial compression: lower endplate nodes fixed, upper ones moved 0.1 mm down (z). Newton on
    the free nodes converges quadratically; the NP is pressurised (IDP > 0), interior NP nodes carry
    the NP element pressure."""
    top, bottom = disc.top_nodes, disc.bottom_nodes
    fixed_nodes = np.union1d(top, bottom)
    free = model.dofs(disc.free_nodes)
    # initial guess: endplate displacement interpolated through the height (distance-weighted)
    X = disc.coords
    d_top = cKDTree(X[top]).query(X)[0]
    d_bot = cKDTree(X[bottom]).query(X)[0]
    x = X.copy()
    x[:, 2] -= 0.1e-3 * d_bot / (d_top + d_bot)
    norms = []
    for _ in range(10):
        r = evaluate(model, x)
        assert r.ok
        res = r.f_int[free]
        norms.append(np.linalg.norm(res))
        if norms[-1] < 1e-9 * norms[0]:
            break
        lu = spla.splu(r.K[free][:, free].tocsc(), permc_spec="MMD_ATA")
        xf = x.ravel().copy()
        xf[free] -= lu.solve(res)
        x = xf.reshape(x.shape)
    assert norms[-1] < 1e-9 * norms[0], norms
    assert len(norms) <= 7, norms
    assert np.allclose(x[fixed_nodes[np.isin(fixed_nodes, bottom)]], disc.coords[bottom])
    idp_all = nodal_pressure(model, r, nodes=disc.np_nodes).mean()
    idp = nodal_pressure(model, r, nodes=disc.np_nodes, elements=disc.region == 0).mean()   # LSSBase.java at tag V1.1, IDP and facet-force probes
    assert idp > idp_all > 0
    p_np = -r.pressure[disc.region == 0]
    assert p_np.min() > 0
    # the force the upper endplate applies to the disc is f_int at the top nodes (f_int = f_ext):
    # compressive, i.e. pointing down; it balances the lower endplate's force
    Fz = r.f_int[3 * top + 2].sum()
    assert Fz < 0
    assert abs(Fz + r.f_int[3 * bottom + 2].sum()) < 1e-6 * abs(Fz)


@pytest.mark.parametrize("level,side", [("L12", "l"), ("L45", "r")])
def test_legacy_facet_wedge_mesh(vhp_geometry, level, side):
    """V1.x wedge6 facet cartilage (Neo-Hookean, LSSBase.java l. 1379-1447): prepares in file order, tangent matches
    a directional central difference, rigid motion is force free."""

    part, attached = load_legacy_facet(vhp_geometry, level, side)
    m = prepare(part.coords, part.conn, "wedge6", np.zeros(len(part.conn), int), (FACET,),
                element_ids=part.elem_ids, source=part.source)
    assert m.V0.min() > 0 and 0 < len(attached) < m.n_nodes
    rng = np.random.default_rng(5)
    h_el = np.cbrt(m.V0.mean())
    x = part.coords + rng.normal(scale=0.02 * h_el, size=part.coords.shape)
    r = evaluate(m, x)
    assert r.ok
    d = rng.normal(size=x.shape)
    h = 1e-6 * h_el
    fd = (evaluate(m, x + h * d, False).f_int - evaluate(m, x - h * d, False).f_int) / (2 * h)
    Kd = r.K @ d.ravel()
    assert np.linalg.norm(fd - Kd) / np.linalg.norm(Kd) < 1e-6
    R = Rotation.from_rotvec([0.1, 0.5, -0.2]).as_matrix()
    r0 = evaluate(m, part.coords @ R.T)
    assert np.abs(r0.f_int).max() < 1e-9 * FACET.mu * h_el ** 2
