"""The numpy element kernels are the reference: the compiled kernels (``kernels="compiled"``) give the
same residual and tangent on random admissible states of the real model, and a static solve with the
CHOLMOD back end converges to the state of the SuperLU one within the solver tolerance.

Comparison scales. Each block's tangent entries are compared relative to the largest entry of that
block's numpy tangent part (K_ff, K_fr, K_rf, K_rr separately). Forces are compared relative to the
block's *force scale* F_s = max|K_ff| · L_e, with L_e = (mean element volume)^(1/3): the nodal force of
a strain of order one of one element. Relative to the force itself the comparison is not meaningful:
at these near-reference states an element's nodal force is a sum of stress terms of both signs that
cancel to a small remainder (the facets, a few micrometres from stress-free, have internal forces of
1e-4 of F_s), and round-off of the summands (1e-16 of F_s) is then a large part of the remainder.
Rigid rows: forces relative to F_s, moments relative to F_s · L_b (L_b the block's bounding-box
diagonal). Blocks without a solid (ligaments, follower) are compared relative to their largest force.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from _helpers import push_facets_into_contact, segment_options  # tests/sim helper module
from sim.bodies.multibody import kinematics
from sim.forces.elements import Context, StepInputs
from sim.forces.loads import LoadCase, moment_in_load_frame
from sim.model.spine import SpineOptions, build_spine_model
from sim.solver import newton as solver
from sim.solver.sparse import availability
from sim.studies.rom import RomCase, run_rom

RTOL = 1e-10


@pytest.fixture(scope="module")
def seg_numpy(data, sdf_cache):
    return build_spine_model(data, segment_options(sdf_cache, kernels="numpy"))


@pytest.fixture(scope="module")
def seg_compiled(data, sdf_cache):
    return build_spine_model(data, segment_options(sdf_cache, kernels="compiled"))


def _random_states(model, n, seed):
    """Random admissible states: random rigid increments of the dynamic bodies (≤ ~1° and 0.5 mm),
    free-node noise of 20 µm, and the facet contact nodes pushed 50 µm into their articular process."""
    rng = np.random.default_rng(seed)
    ws = solver.new_workspace(model)
    out = []
    for _ in range(n):
        st = solver.initial_state(model)
        kin = kinematics(model.mb, ws.data, st.q)
        nb = model.mb.n_bodies
        d = np.concatenate([np.r_[rng.normal(0, 2e-4, 3), rng.normal(0, 0.01, 3)] for _ in range(nb)])
        st = st.replace(q=solver.apply_increment(model.mb, kin, d),
                        u=tuple(u + rng.normal(0, 2e-5, u.shape) for u in st.u))
        out.append(push_facets_into_contact(model, st, depth=0.05e-3))
    return out


def _context(model, st, load):
    kin = kinematics(model.mb, model.mb.model.createData(), st.q)
    return Context(kin, model.mb, load, StepInputs(1.0))


def _force_scale(blk, ev) -> tuple[float, float]:
    """(F_s [N], L_b [m]) of a block, see the module docstring."""
    L_b = float(np.linalg.norm(np.ptp(ev.X, axis=0)))
    if blk.solid is not None and ev.Kff is not None and ev.Kff.nnz:
        L_e = float(np.mean(blk.solid.V0)) ** (1.0 / 3.0)
        return float(abs(ev.Kff).max()) * L_e, L_b
    return max(float(np.abs(ev.f).max()), 1e-300), L_b


def _rel(a, b, scale) -> float:
    a = a.toarray() if hasattr(a, "toarray") else np.asarray(a)
    b = b.toarray() if hasattr(b, "toarray") else np.asarray(b)
    if a.size == 0:
        return 0.0
    return float(np.abs(a - b).max() / scale)


def _compare(model_np, model_c, st, load, inputs, dyn_np=None, dyn_c=None):
    """Largest scaled differences per block and quantity between the two kernel paths."""
    ws_n, ws_c = solver.new_workspace(model_np), solver.new_workspace(model_c)
    a = solver.assemble(model_np, ws_n, st, load, inputs, dyn=dyn_np)
    b = solver.assemble(model_c, ws_c, st, load, inputs, dyn=dyn_c)
    errs = {}
    for blk, ea, eb in zip(model_np.blocks, a.blocks, b.blocks):
        F, L = _force_scale(blk, ea)
        e = {"R_f": _rel(ea.R_f, eb.R_f, F)}
        if ea.R_r.size:
            Ra, Rb = ea.R_r.reshape(-1, 6), eb.R_r.reshape(-1, 6)
            e["R_r force"] = _rel(Ra[:, :3], Rb[:, :3], F)
            e["R_r moment"] = _rel(Ra[:, 3:], Rb[:, 3:], F * L)
        e["energy"] = abs(ea.energy - eb.energy) / max(F * L, 1e-300)
        for name in ("Kff", "Kfr", "Krf", "Krr"):
            A, B = getattr(ea, name), getattr(eb, name)
            if A is not None and np.prod(A.shape):
                mx = float(abs(A).max())
                e[name] = _rel(A, B, mx) if mx > 0 else _rel(A, B, 1.0)
        errs[blk.name] = e
    Rr = np.abs(a.R_r).max()
    errs["rigid system"] = {"R_r": _rel(a.R_r, b.R_r, Rr), "K_ext": _rel(a.K_ext, b.K_ext, np.abs(a.K_ext).max())}
    return errs


def _worst(errs) -> float:
    return max(v for e in errs.values() for v in e.values())


def test_segment_compiled_model_has_plans_built_once(seg_numpy, seg_compiled):
    for blk in seg_compiled.blocks:
        if blk.solid is not None:
            assert blk.fe_plan is not None and blk.elements[0].plan is blk.fe_plan
            assert blk.fe_plan.n_elements == blk.solid.n_elements
    assert all(blk.fe_plan is None for blk in seg_numpy.blocks)


def test_segment_residual_and_tangent_agree_on_random_states(seg_numpy, seg_compiled):
    seg = seg_numpy
    load = LoadCase(moment_Nm=(0.5, 2.0, -0.3), moment_body="L4", follower_N=300.0)
    for st in _random_states(seg, 3, seed=11):
        errs = _compare(seg, seg_compiled, st, load, StepInputs(1.0))
        print({k: {q: f"{v:.1e}" for q, v in e.items()} for k, e in errs.items()})
        assert _worst(errs) < RTOL, errs
        # the comparison is not vacuous: fibres taut and slack, facets in contact, discs loaded
        asm = solver.assemble(seg_compiled, solver.new_workspace(seg_compiled), st, load, StepInputs(1.0),
                              tangent=False)
        T = asm.blocks[0].strands["CF"].tension
        # the compiled model's tangent was gathered on its fixed pattern (no sparse fallback)
        for blk in seg_compiled.blocks:
            if blk.n_free:
                ev = solver.evaluate_block(seg_compiled, _context(seg_compiled, st, load), blk,
                                           st.u[seg_compiled.blocks.index(blk)])
                assert ev.Kff.nnz == blk.tangent_pattern.parts["ff"][2].size
        assert (T > 0).any() and (T == 0).any()
        assert any(int(np.sum(ev.contact.d < 0)) > 0 for ev in asm.blocks if ev.contact is not None)


def test_segment_dynamic_residual_and_tangent_agree(seg_numpy, seg_compiled):
    """Backward-Euler terms, including the facets' stiffness damping (second solid evaluation at t_n)."""
    seg = seg_numpy
    rng = np.random.default_rng(5)
    st_n, st = _random_states(seg, 2, seed=12)
    st_n = st_n.replace(V=rng.normal(0, 1e-2, seg.n_rigid), udot=tuple(rng.normal(0, 1e-2, u.shape) for u in st_n.u))
    dyn_n = solver._dyn_context(seg, solver.new_workspace(seg), st_n, 0.01, solver.SolverOptions())
    dyn_c = solver._dyn_context(seg_compiled, solver.new_workspace(seg_compiled), st_n, 0.01, solver.SolverOptions())
    load = LoadCase(moment_Nm=(0.5, 2.0, -0.3), moment_body="L4")
    errs = _compare(seg, seg_compiled, st, load, StepInputs(1.0, h=0.01), dyn_n, dyn_c)
    assert _worst(errs) < RTOL, errs


@pytest.mark.skipif(availability()["cholmod"] is not None, reason="cvxopt (CHOLMOD) not installed")
def test_static_solve_with_cholmod_and_superlu_reach_the_same_state(seg_compiled):
    """2 N m flexion of L4 from the reference state: both back ends converge (|R| < tol) and the
    states agree to what the tolerance allows: |Δx| ≤ ‖K⁻¹‖ · 2 tol, bounded here by 2 tol / k_min with
    k_min = 200 N/m (smallest eigenvalue of the L4/5 K_ff measured: 220 N/m) for the free nodes."""
    opts_s = solver.SolverOptions(load_steps=2, factorisation="superlu")
    opts_c = dataclasses.replace(opts_s, factorisation="cholmod")
    load = LoadCase(moment_Nm=moment_in_load_frame(seg_compiled, 2.0, "flexion", body="L4"), moment_body="L4")
    res = {}
    for o in (opts_s, opts_c):
        ws = solver.new_workspace(seg_compiled)
        ref, _ = solver.reference_state(seg_compiled, ws, o)
        st, r = solver.solve_static(seg_compiled, ws, ref, load, o, lam_start=0.0, lam_end=1.0)
        assert r.converged
        assert solver.assemble(seg_compiled, ws, st, load).norm() < o.tol_force_N
        if o.factorisation == "cholmod":
            assert ws.backend == ("cholmod", "cholmod")
            assert len(ws.solvers) == sum(1 for b in seg_compiled.blocks if b.n_free)
            assert all(S.stats["factorisations"] >= 1 and S.backend == "cholmod" for S in ws.solvers.values())
            # fixed K_ff patterns: one symbolic analysis per block for the whole solve, no SuperLU fallback
            assert all(S.stats["reanalyses"] == 0 and S.stats["fallbacks"] == 0 for S in ws.solvers.values())
        else:
            assert ws.solvers == {}
        res[o.factorisation] = st
    a, b = res["superlu"], res["cholmod"]
    bound = 2 * opts_s.tol_force_N / 200.0
    du = max(float(np.abs(x - y).max()) for x, y in zip(a.u, b.u) if x.size)
    assert du < bound, (du, bound)
    ws = solver.new_workspace(seg_compiled)
    ka = kinematics(seg_compiled.mb, ws.data, a.q, jacobian=False)
    kb = kinematics(seg_compiled.mb, seg_compiled.mb.model.createData(), b.q, jacobian=False)
    L4 = seg_compiled.mb.body_index("L4")
    assert np.abs(ka.p_WB[L4] - kb.p_WB[L4]).max() < bound
    # rotation: the difference is far below the 2 N m response (about 1°)
    assert np.abs(ka.R_WB[L4] - kb.R_WB[L4]).max() < 1e-4


def test_cholmod_factors_are_per_workspace_and_stale_factors_are_refused(seg_compiled):
    ws1, ws2 = solver.new_workspace(seg_compiled), solver.new_workspace(seg_compiled)
    st = _random_states(seg_compiled, 1, seed=3)[0]
    asm = solver.assemble(seg_compiled, ws1, st, LoadCase())
    f1 = solver.factorise(seg_compiled, ws1, asm, "cholmod")
    f2 = solver.factorise(seg_compiled, ws2, asm, "cholmod")
    assert all(ws1.solvers[k] is not ws2.solvers[k] for k in ws1.solvers)
    R_f = [ev.R_f for ev in asm.blocks]
    d1, u1 = solver.solve_condensed(seg_compiled, ws1, f1, asm.R_r, R_f)
    d2, u2 = solver.solve_condensed(seg_compiled, ws2, f2, asm.R_r, R_f)
    np.testing.assert_array_equal(d1, d2)
    # the SuperLU reference solves the same system
    fs = solver.factorise(seg_compiled, solver.new_workspace(seg_compiled), asm, "superlu")
    ds, _ = solver.solve_condensed(seg_compiled, ws1, fs, asm.R_r, R_f)
    assert np.abs(ds - d1).max() <= 1e-8 * np.abs(ds).max()
    solver.factorise(seg_compiled, ws1, asm, "cholmod")           # refactorises ws1's solvers in place
    with pytest.raises(RuntimeError, match="replaced by a later factorisation"):
        solver.solve_condensed(seg_compiled, ws1, f1, asm.R_r, R_f)
    ws1.close()
    assert ws1.solvers == {}


@pytest.mark.slow
def test_full_model_residual_and_tangent_agree(data, sdf_cache):
    """The full L1–S1 model (five discs, ten facets, follower path) at one random state."""
    o = SpineOptions(sdf_spacing_m=0.5e-3, sdf_cache_dir=sdf_cache, kernels="numpy")
    full_n = build_spine_model(data, o)
    full_c = build_spine_model(data, dataclasses.replace(o, kernels="compiled"))
    load = LoadCase(moment_Nm=moment_in_load_frame(full_n, 5.0, "flexion"), follower_N=500.0)
    st = _random_states(full_n, 1, seed=21)[0]
    errs = _compare(full_n, full_c, st, load, StepInputs(0.7))
    print({k: f"{_worst({k: e}):.1e}" for k, e in errs.items()})
    assert _worst(errs) < RTOL, errs


def test_cholmod_missing_falls_back_to_superlu_with_a_warning(seg_compiled, monkeypatch, caplog):
    monkeypatch.setattr(solver, "availability", lambda: {"superlu": None, "cholmod": "package cvxopt not installed"})
    ws = solver.new_workspace(seg_compiled)
    asm = solver.assemble(seg_compiled, ws, solver.initial_state(seg_compiled), LoadCase())
    with caplog.at_level("WARNING", logger="sim.solver.newton"):
        fac = solver.factorise(seg_compiled, ws, asm, "cholmod")
    assert ws.backend == ("cholmod", "superlu") and ws.solvers == {}
    assert "unavailable" in caplog.text
    dr, _ = solver.solve_condensed(seg_compiled, ws, fac, asm.R_r, [ev.R_f for ev in asm.blocks])
    assert np.all(np.isfinite(dr))
    with pytest.raises(ValueError, match="factorisation must be one of"):
        solver.factorise(seg_compiled, solver.new_workspace(seg_compiled), asm, "pardiso")


@pytest.mark.slow
def test_forked_rom_workers_give_the_serial_rows(seg_compiled):
    """CHOLMOD solvers live in per-case workspaces: two forked workers (after the parent factorised in
    its own workspace for the reference state) reproduce the serial rows exactly."""
    opts = solver.SolverOptions(factorisation="cholmod")
    ref, _ = solver.reference_state(seg_compiled, solver.new_workspace(seg_compiled), opts)
    cases = [RomCase("pure_flexion", "flexion", 2.0, 0.0), RomCase("pure_extension", "extension", 2.0, 0.0)]
    serial = run_rom(seg_compiled, ref, cases, opts, n_output=1, workers=1)
    forked = run_rom(seg_compiled, ref, cases, opts, n_output=1, workers=2)
    cols = [c for c in serial.columns if c != "seconds"]
    assert serial.converged.all()
    pd.testing.assert_frame_equal(serial[cols].sort_values(["case", "level"]).reset_index(drop=True),
                                  forked[cols].sort_values(["case", "level"]).reset_index(drop=True))
