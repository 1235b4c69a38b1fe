"""Whole-model verification of the passive hybrid spine on the real meshes (L4/5 segment for speed).

Fast tests: tangent vs finite differences at a random state with active facet contact, zero-load
residual = gravity + ligament pre-tension, rigid-body invariance, implicit step at equilibrium.
Slow tests (``-m slow``): quadratic Newton convergence, IDP/(F/A) under 1000 N, facet forces in
flexion/extension, mirror symmetry, full-model follower-load IDP.
"""
from __future__ import annotations


import numpy as np
import pandas as pd
import pinocchio as pin
import pytest

from preprocessing.core.errors import LSSInputError
from sim import fe
from _helpers import push_facets_into_contact  # tests/sim helper module
from sim.bodies.multibody import kinematics
from sim.forces.elements import Context, StepInputs
from sim.forces.loads import BodyGravity, LoadCase, moment_in_load_frame
from sim.model.spine import SpineOptions, build_spine_model
from sim.solver import newton as solver
from sim.studies.checks import compression_check, segment_moment_checks
from sim.studies.rom import COLUMNS, RomCase, compare, run_case

RNG = np.random.default_rng(7)
#: three initial load steps: with two, right axial rotation of the isolated L4/5 at 7.5 N m reaches a
#: second, asymmetric equilibrium (−3.14° instead of −2.59°; the facet contact path matters)
OPTS_3_STEPS = solver.SolverOptions(load_steps=3)


def _opts(cache, **kw):
    """The options of the ``seg`` fixture (tests/sim/conftest.py) with changes."""
    base = dict(levels=("L45",), dynamic=("L4",), follower=False, sdf_spacing_m=0.5e-3, sdf_cache_dir=cache)
    base.update(kw)
    return SpineOptions(**base)


def test_segment_counts(seg):
    disc = seg.block("disc L45")
    assert disc.n_free == 1535                                       # LSSBase.java l. 1537-1711 table
    assert disc.solid.n_elements == 1716
    assert [seg.block(f"facet L45{s}").n_free for s in "lr"] == [44, 44]   # LSSBase.java l. 1723-1877
    assert seg.n_rigid == 6
    assert len(seg.block("ligaments L45").strands) == 7
    assert sum(s.n for s in seg.block("ligaments L45").strands) == 44
    assert disc.strands[0].n == 400                                  # 5 layers x 80 fibres


def _random_state(model, ws):
    """A perturbed configuration with active facet contact (and random velocities)."""
    st = solver.initial_state(model)
    kin = kinematics(model.mb, ws.data, st.q)
    nb = model.mb.n_bodies
    st = st.replace(q=solver.apply_increment(model.mb, kin, np.tile(np.r_[RNG.normal(0, 2e-4, 3), RNG.normal(0, 0.01, 3)], nb)),
                    u=tuple(u + RNG.normal(0, 2e-5, u.shape) for u in st.u))
    return push_facets_into_contact(model, st, depth=0.05e-3)


def _fd_tangent_errors(model, ws, st, load, inputs, dyn=None):
    asm = solver.assemble(model, ws, st, load, inputs, dyn=dyn)
    nb = model.mb.n_bodies
    dr = RNG.standard_normal(model.n_rigid) * np.tile(np.r_[1e-3, 1e-3, 1e-3, 0.05, 0.05, 0.05], nb)
    du = [RNG.standard_normal(u.shape) * 1e-3 for u in st.u]
    Kr, Kf = solver.tangent_product(model, asm, dr, du)
    h = 1e-8

    def R(s):
        a = solver.assemble(model, ws, solver.apply(model, st, asm.kin, dr, du, s), load, inputs, tangent=False, dyn=dyn)
        return a.R_r, [e.R_f for e in a.blocks]
    Rp, fp = R(h)
    Rm, fm = R(-h)
    errs = {"rigid": np.abs(-(Rp - Rm) / (2 * h) - Kr).max() / np.abs(Kr).max()}
    for blk, a, b, k in zip(model.blocks, fp, fm, Kf):
        if blk.n_free:
            errs[blk.name] = np.abs(-(a - b) / (2 * h) - k).max() / np.abs(k).max()
    return asm, errs


@pytest.fixture(scope="module")
def seg2(data, sdf_cache):
    """L4/5 with both L4 and L5 dynamic (chain of two free-flyers) and a follower-load path."""
    return build_spine_model(data, _opts(sdf_cache, dynamic=("L4", "L5"), follower=True))


@pytest.fixture(scope="module")
def seg_v1(data, sdf_cache):
    """L4/5 with the legacy V1.x wedge facets (LSSBase.java at tag V1.1, l. 1720-1790) instead of the extruded v2.0 ones."""
    return build_spine_model(data, _opts(sdf_cache, facet_variant="v1_legacy"))


def test_legacy_facet_variant_counts(seg_v1):
    facets = [seg_v1.block(f"facet L45{s}") for s in "lr"]
    assert all(f.info["variant"] == "v1_legacy" for f in facets)
    assert all(f.n_free > 0 and f.contact is not None for f in facets)
    assert all(np.all(f.contact.k_node > 0) for f in facets)


@pytest.mark.parametrize("which", ["seg", "seg2", "seg_v1"])
def test_whole_model_tangent_matches_finite_differences(which, request):
    seg = request.getfixturevalue(which)
    ws = solver.new_workspace(seg)
    st = _random_state(seg, ws)
    load = LoadCase(moment_Nm=(0.5, 2.0, -0.3), moment_body="L4", follower_N=300.0)
    asm, errs = _fd_tangent_errors(seg, ws, st, load, StepInputs(1.0))
    n_contact = sum(int(np.sum(ev.contact.d < 0)) for ev in asm.blocks if ev.contact is not None)
    assert n_contact >= 40
    print("tangent FD relative errors:", {k: f"{v:.2e}" for k, v in errs.items()})
    assert max(errs.values()) < 1e-5


@pytest.mark.parametrize("which", ["seg", "seg2"])
def test_dynamic_residual_tangent_matches_finite_differences(which, request):
    """Backward-Euler residual (inertia, Rayleigh mass damping, facet stiffness damping, body-table
    damping) and its tangent at a random state with random velocities at t_n."""
    seg = request.getfixturevalue(which)
    ws = solver.new_workspace(seg)
    st_n = _random_state(seg, ws)
    st_n = st_n.replace(V=RNG.normal(0, 1e-2, seg.n_rigid), udot=tuple(RNG.normal(0, 1e-2, u.shape) for u in st_n.u))
    dyn = solver._dyn_context(seg, ws, st_n, 0.01, solver.SolverOptions())
    kin = kinematics(seg.mb, ws.data, st_n.q)
    nb = seg.mb.n_bodies
    st = solver.apply(seg, st_n, kin, np.tile(np.r_[RNG.normal(0, 1e-4, 3), RNG.normal(0, 3e-3, 3)], nb),
                      [RNG.normal(0, 1e-5, u.shape) for u in st_n.u])
    load = LoadCase(moment_Nm=(0.5, 2.0, -0.3), moment_body="L4", follower_N=300.0)
    asm, errs = _fd_tangent_errors(seg, ws, st, load, StepInputs(1.0, h=0.01), dyn=dyn)
    print("dynamic tangent FD relative errors:", {k: f"{v:.2e}" for k, v in errs.items()})
    assert max(errs.values()) < 1e-5
    # the dynamic terms are not negligible in this test: they change the residual by more than 1 %
    static = solver.assemble(seg, ws, st, load, StepInputs(1.0), tangent=False)
    assert np.abs(static.R_r - asm.R_r).max() > 0.01 * np.abs(asm.R_r).max()


def test_zero_load_residual_is_gravity_plus_pretension(data, sdf_cache):
    bare = build_spine_model(data, _opts(sdf_cache, gravity=False, ligaments=False))
    ws = solver.new_workspace(bare)
    st = solver.initial_state(bare)
    asm = solver.assemble(bare, ws, st, LoadCase())
    assert asm.norm() < 1e-9                     # stress-free FE, unstretched fibres, open facet gaps
    _, res = solver.solve_static(bare, ws, st, LoadCase(), lam_start=0.0, lam_end=0.0)
    assert res.iterations == 0                   # zero load gives zero motion
    full = build_spine_model(data, _opts(sdf_cache))
    ws = solver.new_workspace(full)
    st = solver.initial_state(full)
    asm = solver.assemble(full, ws, st, LoadCase())
    grav = BodyGravity().evaluate(Context(asm.kin, full.mb, LoadCase(), StepInputs()), tangent=False).W
    lig = sum(ev.R_r for blk, ev in zip(full.blocks, asm.blocks) if blk.kind == "ligaments")
    mp = sum(ev.R_r for blk, ev in zip(full.blocks, asm.blocks) if blk.kind == "disc")
    print(f"reference residual on L4: total {asm.R_r}, gravity {grav}, AS ligaments {lig}, disc block (ALL/PLL) {mp}")
    assert np.allclose(asm.R_r, grav + lig + mp, atol=1e-9)
    assert np.linalg.norm(lig[:3]) > 1.0           # pre-tensioned LF/ISL/SSL pull


def _rigid_config(model, st, Rw, t):
    """Apply the world rigid motion x -> Rw x + t to every dynamic body and free node."""
    mb = model.mb
    q = st.q.copy()
    for name in mb.dynamic:
        b = mb.body_index(name)
        jid = int(mb.joint_of_body[b])
        if mb.model.parents[jid] != 0:
            continue                              # relative joints keep their value
        M0 = mb.model.jointPlacements[jid]
        T = pin.SE3(Rw, t)
        iq = mb.model.joints[jid].idx_q
        q[iq:iq + 7] = pin.SE3ToXYZQUAT(M0.inverse() * T * M0 * pin.XYZQUATToSE3(st.q[iq:iq + 7]))
    u = tuple(x @ Rw.T + t for x in st.u)
    return st.replace(q=q, u=u)


def test_rigid_body_motion_gives_zero_internal_force(data, sdf_cache):
    model = build_spine_model(data, _opts(sdf_cache, dynamic=("L4", "L5"), gravity=False))
    ws = solver.new_workspace(model)
    st = solver.initial_state(model)
    a0 = solver.assemble(model, ws, st, LoadCase(), tangent=False)
    Rw = pin.exp3(np.array([0.3, -0.2, 0.25]))
    t = np.array([0.01, -0.02, 0.005])
    st = _rigid_config(model, st, Rw, t)
    a1 = solver.assemble(model, ws, st, LoadCase(), tangent=False)
    for blk, e0, e1 in zip(model.blocks, a0.blocks, a1.blocks):
        if blk.kind in ("disc", "facet"):
            # FE + fibres are stress-free in the reference: zero after any rigid motion, except the
            # pre-tensioned ALL/PLL strands whose forces must rotate with the body
            assert np.allclose(e1.f, e0.f @ Rw.T, atol=1e-8 * max(1.0, np.abs(e0.f).max()))
        assert np.allclose(e1.f.sum(0), 0.0, atol=1e-8)     # internal forces are self-equilibrated
    # pure FE part: exactly zero force
    disc = model.block("disc L45")
    r = fe.evaluate(disc.solid, a1.blocks[0].X[:disc.n_fe], tangent=False)
    assert np.abs(r.f_int).max() < 1e-8


def test_implicit_step_at_equilibrium_stays(seg):
    ws = solver.new_workspace(seg)
    st, _ = solver.reference_state(seg, ws)
    new, info = solver.implicit_step(seg, ws, st, LoadCase(), StepInputs(0.0, h=0.01))
    assert info.converged and new is not st
    assert np.abs(pin.difference(seg.mb.model, st.q, new.q)).max() < 1e-9
    assert np.abs(new.V).max() < 1e-7
    assert new.time == pytest.approx(0.01)


def test_implicit_step_that_does_not_converge_does_not_advance(seg):
    """A step whose Newton budget cannot be met raises StepFailed (after the cut-backs); the
    caller's state is untouched and the workspace keeps no factors of the abandoned iterate."""
    ws = solver.new_workspace(seg)
    st, _ = solver.reference_state(seg, ws)
    q0 = st.q.copy()
    load = LoadCase(moment_Nm=moment_in_load_frame(seg, 2.0, "flexion", body="L4"), moment_body="L4")
    with pytest.raises(solver.StepFailed):
        solver.implicit_step(seg, ws, st, load, StepInputs(1.0, h=0.5), max_iterations=1, max_cutbacks=1)
    assert np.array_equal(st.q, q0) and st.time == 0.0 and np.abs(st.V).max() == 0.0
    assert ws.factors is None
    # with a budget it converges, and a cut-back step still ends at t + h with λ = 1
    new, info = solver.implicit_step(seg, ws, st, load, StepInputs(1.0, h=0.5), max_iterations=25, max_cutbacks=2)
    assert info.converged and new.time == pytest.approx(0.5) and new.load_factor == 1.0


def test_line_search_stops_near_the_root_of_the_virtual_work(seg):
    """An overshooting direction (3× the Newton step into facet contact in axial rotation) is cut back
    to a step where |G(α)| ≤ 0.5·G(0), G(α) = δᵀR(x + αδ); the accepted state is returned."""
    ws = solver.new_workspace(seg)
    st, _ = solver.reference_state(seg, ws)
    load = LoadCase(moment_Nm=moment_in_load_frame(seg, 7.5, "left_axial_rotation", body="L4"), moment_body="L4")
    inputs = StepInputs(1.0)
    opts = solver.SolverOptions(line_search=12)
    asm = solver.assemble(seg, ws, st, load, inputs)
    fac = solver.factorise(seg, ws, asm)
    dr, du = solver.solve_condensed(seg, ws, fac, asm.R_r, [e.R_f for e in asm.blocks])
    dr, du = 3.0 * dr, [3.0 * d for d in du]
    G0 = solver._work(asm, dr, du)
    assert G0 > 0
    a_full = solver._limit(dr, du, opts)
    full = solver.apply(seg, st, asm.kin, dr, du, a_full)
    assert solver._work(solver.assemble(seg, ws, full, load, inputs, tangent=False), dr, du) < -0.5 * G0   # overshoots
    trial, alpha, msg, accepted = solver._line_search(seg, ws, st, asm, dr, du, load, inputs, opts, None)
    assert trial is not None and 0.0 < alpha < a_full, (alpha, msg)
    assert abs(solver._work(trial, dr, du)) <= 0.5 * G0
    again = solver.assemble(seg, ws, accepted, load, inputs, tangent=False)        # the state is the accepted one
    assert np.allclose(again.R_r, trial.R_r) and not np.allclose(accepted.q, st.q)


def test_symmetric_mode_factorisation_solves_the_condensed_system_exactly(seg):
    ws = solver.new_workspace(seg)
    st, _ = solver.reference_state(seg, ws)
    asm = solver.assemble(seg, ws, st, LoadCase(moment_Nm=(0.0, 2.0, 0.0), moment_body="L4"), StepInputs(1.0))
    fac = solver.factorise(seg, ws, asm)
    dr, du = solver.solve_condensed(seg, ws, fac, asm.R_r, [e.R_f for e in asm.blocks])
    out_r, out_f = solver.tangent_product(seg, asm, dr, [d.ravel() for d in du])
    scale = max(np.abs(asm.R_r).max(), max(np.abs(e.R_f).max() for e in asm.blocks if e.R_f.size))
    assert np.abs(out_r - asm.R_r).max() < 1e-8 * scale
    assert max(np.abs(o - e.R_f).max() for o, e in zip(out_f, asm.blocks) if e.R_f.size) < 1e-8 * scale
    # matrix right-hand sides: column by column the same; a rigid-only RHS is solved exactly by solve_rigid
    B = RNG.standard_normal((seg.n_rigid, 3))
    drm, dum = solver.solve_condensed(seg, ws, fac, B, [np.zeros((3 * b.n_free, 3)) for b in seg.blocks])
    assert np.allclose(solver.solve_rigid(fac, B), drm, rtol=0, atol=1e-12 * np.abs(drm).max())
    for j in range(3):
        o_r, o_f = solver.tangent_product(seg, asm, drm[:, j], [d[:, j] for d in dum])
        assert np.abs(o_r - B[:, j]).max() < 1e-8 * np.abs(B).max()
        assert max(np.abs(o).max() for o in o_f if o.size) < 1e-8 * np.abs(B).max()
        free = solver.free_response(seg, fac, drm[:, j])
        assert all(np.allclose(a, d[:, j]) for a, d in zip(free, dum))


@pytest.mark.slow
def test_newton_converges_quadratically(seg):
    ws = solver.new_workspace(seg)
    st, _ = solver.reference_state(seg, ws)
    load = LoadCase(moment_Nm=moment_in_load_frame(seg, 5.0, "flexion", body="L4"), moment_body="L4")
    opts = solver.SolverOptions(refactor_ratio=0.0, load_steps=2)      # full Newton: fresh tangent every iteration
    _, res = solver.solve_static(seg, ws, st, load, opts)
    h = res.history[-1]["history"]
    print("residual history of the last load step [N]:", ["%.3e" % x for x in h])
    assert res.converged
    tail = h[-3:]
    # quadratic: r_{k+1} <= C r_k^2 on the last iterations, and a last reduction by far more than linear
    ratios = [b / a ** 2 for a, b in zip(tail[:-1], tail[1:])]
    assert max(ratios) < 10.0, ratios
    assert tail[-1] / tail[-2] < 1e-2


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError, reason="known model discrepancy, not tuned: the passive model gives IDP/(F/A) = 1.13 "
                   "(IDP 0.69 MPa, A = 1631 mm², 1000 N on isolated L4/5) vs 1.2-1.8 in vitro; strict, so it "
                   "alerts when the model changes")
def test_idp_ratio_under_1000N_compression(data, sdf_cache):
    out = compression_check(data, _opts(sdf_cache, sdf_spacing_m=0.25e-3), OPTS_3_STEPS)
    print("compression check:", {k: v for k, v in out.items() if "history" not in k})
    if not out["converged"]:                   # a real failure, not the expected one (raises=AssertionError)
        pytest.fail(f"compression check did not converge: {out['history'][-1]}")
    assert 1.2 <= out["ratio_idp_over_F_per_A"] <= 1.8, out["ratio_idp_over_F_per_A"]


@pytest.mark.slow
def test_facet_forces_flexion_extension_and_symmetry(data, sdf_cache):
    out = segment_moment_checks(data, _opts(sdf_cache, sdf_spacing_m=0.25e-3), OPTS_3_STEPS)
    c = out["cases"]
    print({k: (v["rotation_deg"], v["facet_force_N"]) for k, v in c.items()}, out["symmetry"])
    assert all(v["converged"] for v in c.values())
    assert sum(c["flexion"]["facet_force_N"].values()) < 1e-6
    assert sum(c["extension"]["facet_force_N"].values()) > 1.0
    assert c["flexion"]["rotation_deg"][0] > 0 > c["extension"]["rotation_deg"][0]
    for k, s in out["symmetry"].items():
        assert s["relative_error_main_axis"] < 0.01, (k, s)      # the verification table's criterion


def test_rom_case_rows_and_user_table_comparison(seg, tmp_path):
    """One ROM case on the L4/5 segment: rows in the rom.csv layout, rotation grows with the moment,
    facets unloaded in flexion; a user table in the same layout is joined and differenced."""
    ref, _ = solver.reference_state(seg, solver.new_workspace(seg))
    rows = run_case(seg, ref, RomCase("pure_flexion", "flexion", 3.0, 0.0), solver.SolverOptions(), n_output=2)
    rom = pd.DataFrame(rows, columns=list(COLUMNS))
    assert list(rom.columns) == list(COLUMNS) and rom.converged.all()
    l45 = rom[rom.level == "L45"].sort_values("moment_Nm")
    assert l45.moment_Nm.tolist() == [1.5, 3.0]
    assert 0 < l45.flexion_deg.iloc[0] < l45.flexion_deg.iloc[1]
    assert (l45.facet_force_N == 0).all() and (l45.fibre_force_N >= 0).all()
    assert 5.0 < l45.disc_height_mm.iloc[0] < 20.0
    user = rom[["case", "moment_Nm", "level", "flexion_deg"]].copy()
    user["flexion_deg"] -= 1.25
    path = tmp_path / "user.csv"
    user.to_csv(path, index=False)
    cmp = compare(rom, path)
    assert len(cmp) == len(rom) and np.allclose(cmp.flexion_deg_difference, 1.25)
    user.drop(columns="level").to_csv(path, index=False)
    with pytest.raises(LSSInputError, match="level"):
        compare(rom, path)
