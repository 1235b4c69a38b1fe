"""The modified-Newton refactorisation rule and the constant-velocity predictor of implicit steps:
the rule's decisions on known contraction histories, the predictor's exact rigid velocity, and the
same solutions (to the Newton tolerance) with and without them on the L4/5 segment model."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim.bodies.multibody import absolute_difference, kinematics
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, moment_in_load_frame
from sim.solver import newton as solver

TODAY = {"refactor_rule": "ratio", "step_predictor": False}


def test_refactor_rule_decisions():
    o = solver.SolverOptions(tol_force_N=1e-3, refactor_ratio=0.2, refactor_cost=6.0)
    r = dataclasses.replace(o, refactor_rule="ratio")
    # fast contraction: both keep the factors
    assert not solver._refactorise(o, 0.1, 0.1, 3) and not solver._refactorise(r, 0.1, 0.1, 3)
    # 0.3 from 0.02 N: log(1e-3/0.02)/log(0.3) = 2.5 iterations <= budget 3 -> projected keeps, ratio refactors
    assert not solver._refactorise(o, 0.3, 0.02, 3) and solver._refactorise(r, 0.3, 0.02, 3)
    # the same rate with a budget of 2 iterations, or from 1 N (5.7 iterations > budget 4): refactorise
    assert solver._refactorise(o, 0.3, 0.02, 2) and solver._refactorise(o, 0.3, 1.0, 4)
    # beyond the cost of a refactorisation (7.7 > 6 iterations) with a large budget: refactorise
    assert solver._refactorise(o, 0.4, 1.0, 20)
    # slow (less than halving) or growing residuals: refactorise
    assert solver._refactorise(o, 0.6, 2e-3, 20) and solver._refactorise(o, 3.0, 1.0, 20)
    # refactor_ratio = 0 is full Newton under both rules
    assert solver._refactorise(dataclasses.replace(o, refactor_ratio=0.0), 1e-3, 2e-3, 20)
    with pytest.raises(ValueError):
        solver._refactorise(dataclasses.replace(o, refactor_rule="never"), 0.3, 1.0, 3)


def _ramp(seg, ref, opts, steps, h=0.01):
    ws = solver.new_workspace(seg)
    load = LoadCase("flex", moment_Nm=moment_in_load_frame(seg, 5.0, "flexion", body="L4"), moment_body="L4")
    st, infos = ref, []
    for k in range(1, steps + 1):
        st, info = solver.implicit_step(seg, ws, st, load, StepInputs(load_factor=k / 50.0, h=h), opts)
        infos.append(info)
    return st, infos, ws


@pytest.fixture(scope="module")
def ref(seg):
    st, _ = solver.reference_state(seg, solver.new_workspace(seg))
    return st


def test_step_predictor_is_the_constant_velocity_state(seg, ref):
    st, _, ws = _ramp(seg, ref, solver.SolverOptions(), 2)
    assert np.abs(st.V).max() > 0
    h = 0.01
    dyn = solver._dyn_context(seg, ws, st, h, solver.SolverOptions())
    pred = solver._step_predictor(seg, ws, st, LoadCase(), StepInputs(load_factor=0.1, time=st.time + h, h=h), dyn)
    kin_p = kinematics(seg.mb, ws.data, pred.q, jacobian=False)
    V = absolute_difference(dyn.kin_n, kin_p, seg.mb) / h          # the velocity definition of the step
    assert np.allclose(V, st.V, rtol=0, atol=1e-9 * np.abs(st.V).max())
    assert all(np.allclose(p, u + h * v) for p, u, v in zip(pred.u, st.u, st.udot))
    assert pred.load_factor == 0.1 and pred.time == pytest.approx(st.time + h)
    # at rest there is nothing to predict
    assert solver._step_predictor(seg, ws, ref, LoadCase(), StepInputs(h=h), dyn) is None


def test_new_rule_and_predictor_reach_todays_steps(seg, ref):
    """Implicit steps on a moment ramp: the predictor + projected rule and today's path (start at x_n,
    ratio rule) converge to the same states, to the Newton tolerance (1e-3 N on stiffnesses of
    ≥ 1e4 N/m: ≤ 1e-7 m, 1e-5 rad), with no more refactorisations."""
    st_new, inf_new, _ = _ramp(seg, ref, solver.SolverOptions(), 4)
    st_old, inf_old, _ = _ramp(seg, ref, solver.SolverOptions(**TODAY), 4)
    assert all(i.converged for i in inf_new + inf_old)
    assert np.abs(st_new.q - st_old.q).max() < 1e-5
    assert max(np.abs(a - b).max() for a, b in zip(st_new.u, st_old.u) if a.size) < 1e-6
    assert sum(i.refactorisations for i in inf_new) <= sum(i.refactorisations for i in inf_old)
    # the predictor starts later steps closer to the solution
    assert inf_new[-1].history[0] < inf_old[-1].history[0]


@pytest.mark.slow
def test_projected_rule_static_solution_equals_full_newton(seg, ref):
    load = LoadCase(moment_Nm=moment_in_load_frame(seg, 5.0, "flexion", body="L4"), moment_body="L4")
    full = solver.SolverOptions(refactor_ratio=0.0, load_steps=2)
    st_f, r_f = solver.solve_static(seg, solver.new_workspace(seg), ref, load, full)
    st_p, r_p = solver.solve_static(seg, solver.new_workspace(seg), ref, load, solver.SolverOptions(load_steps=2))
    assert r_f.converged and r_p.converged
    assert np.abs(st_f.q - st_p.q).max() < 1e-5
    assert max(np.abs(a - b).max() for a, b in zip(st_f.u, st_p.u) if a.size) < 1e-6
