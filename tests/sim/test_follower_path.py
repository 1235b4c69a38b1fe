"""Optimised follower path: guide shifts, model surgery, exact sensitivities, optimisation, table I/O."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _helpers import segment_options  # tests/sim helper module
from preprocessing.core.errors import LSSInputError
from sim.bodies.multibody import kinematics
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase
from sim.model.outputs import relative_rotations
from sim.model.spine import FOLLOWER_POINTS_MM, build_spine_model, follower_points_mm, with_follower_shift
from sim.solver import newton as solver
from sim.studies.follower_path import (PathOptimisation, optimise_follower_path, path_table, read_follower_shift,
                                       rotation_jacobian)


@pytest.fixture(scope="module")
def seg_fl(data, sdf_cache):
    return build_spine_model(data, segment_options(sdf_cache, follower=True))


def test_follower_points_shift_only_x():
    p = follower_points_mm((("L4", 2.5), ("S1", -1.0)))
    for v, (x, y, z) in FOLLOWER_POINTS_MM.items():
        dx = {"L4": 2.5, "S1": -1.0}.get(v, 0.0)
        assert p[v] == (x + dx, y, z)
    assert follower_points_mm() == FOLLOWER_POINTS_MM
    with pytest.raises(ValueError, match="T12"):
        follower_points_mm((("T12", 1.0),))


def test_shifted_model_equals_a_model_built_with_the_option(data, sdf_cache, seg_fl):
    """with_follower_shift (the optimiser's model surgery) gives the follower block and residual of a
    model built with SpineOptions.follower_x_shift_mm."""
    shift = (("L4", 3.0), ("L5", -2.0))
    a = with_follower_shift(seg_fl, shift)
    b = build_spine_model(data, dataclasses.replace(seg_fl.options, follower_x_shift_mm=shift))
    fa, fb = a.block("follower"), b.block("follower")
    assert np.array_equal(fa.X0, fb.X0) and np.array_equal(fa.local, fb.local)
    assert np.allclose(fa.X0[:, 0] - seg_fl.block("follower").X0[:, 0], [3e-3, -2e-3, 3e-3, -2e-3])
    ws = solver.new_workspace(a)
    st = solver.initial_state(a)
    load = LoadCase("FL", follower_N=400.0)
    ra = solver.assemble(a, ws, st, load, StepInputs(1.0), tangent=False).R_r
    rb = solver.assemble(b, solver.new_workspace(b), st, load, StepInputs(1.0), tangent=False).R_r
    r0 = solver.assemble(seg_fl, ws, st, load, StepInputs(1.0), tangent=False).R_r
    assert np.allclose(ra, rb, rtol=1e-12, atol=1e-9) and not np.allclose(ra, r0)


@pytest.mark.slow
def test_rotation_jacobian_matches_the_change_of_the_nonlinear_solution(seg_fl):
    """dθ/dΔx from the implicit function theorem vs two converged solves 0.5 mm apart (L4 guide)."""
    opts = solver.SolverOptions()
    ws = solver.new_workspace(seg_fl)
    ref, _ = solver.reference_state(seg_fl, ws, opts)
    kin_ref = kinematics(seg_fl.mb, ws.data, ref.q, jacobian=False)
    load = LoadCase("FL", follower_N=500.0)
    st, r = solver.solve_static(seg_fl, ws, ref, load, opts, lam_start=0.0, lam_end=1.0)
    J = rotation_jacobian(seg_fl, ws, st, 500.0, {"L4": 0.0, "L5": 0.0}, ("L4", "L5"), ("L45",), 0.25, "cholmod")

    def theta(h):
        m = with_follower_shift(seg_fl, (("L4", h),))
        w = solver.new_workspace(m)
        s, rr = solver.solve_static(m, w, st.replace(load_factor=1.0), load, opts, lam_start=1.0, lam_end=1.0)
        return relative_rotations(m, kinematics(m.mb, w.data, s.q, jacobian=False), kin_ref)["L45"][0]
    fd = (theta(0.5) - theta(-0.5)) / 1.0
    assert abs(J[0, 0]) > 1e-3
    assert J[0, 0] == pytest.approx(fd, rel=0.05)


@pytest.mark.slow
def test_optimisation_reduces_the_rotation_under_the_follower_load(data, sdf_cache):
    """On the L4/5 segment the optimised guides reduce the squared rotation under 500 N alone, within
    the bounds, and deterministically."""
    settings = PathOptimisation(forces_N=(500.0,), levels=("L45",), bound_mm=5.0, max_iterations=3)
    res = optimise_follower_path(data, segment_options(sdf_cache), solver.SolverOptions(), settings)
    assert all(res.converged.values())
    assert res.objective_after < 0.25 * res.objective_before
    assert all(abs(s) <= 5.0 + 1e-12 for _, s in res.shift_mm)
    after = res.rotations[("optimised", 500.0)]["L45"][0]
    before = res.rotations[("lssbase", 500.0)]["L45"][0]
    assert abs(after) < 0.5 * abs(before)


def test_path_table_round_trip_and_bad_tables(tmp_path):
    shift = (("L1", -0.25), ("L2", 1.5), ("L3", 0.0), ("L4", 0.75), ("L5", 0.5), ("S1", 1.0))
    t = path_table(shift)
    assert np.allclose(t.x_optimised_mm - t.x_lssbase_mm, t.shift_mm)
    p = tmp_path / "path.csv"
    t.to_csv(p, index=False)
    assert read_follower_shift(p) == shift
    t.loc[2, "vertebra"] = "T12"
    t.to_csv(p, index=False)
    with pytest.raises(LSSInputError, match="line 4"):
        read_follower_shift(p)
    t.drop(columns="shift_mm").to_csv(p, index=False)
    with pytest.raises(LSSInputError, match="shift_mm"):
        read_follower_shift(p)
