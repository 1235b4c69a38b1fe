"""Load cases of Remus et al. 2023 (Sect. 2.9, Table 4): the case table, the schedule, the equilibrium test and a
load-case run with the tracking controller on a one-body rotational plant (success and failure path)."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from _control_helpers import Plant, rotational_plant  # tests/sim helper module
from preprocessing.core.errors import LSSInputError
from sim.bodies.multibody import kinematics
from sim.control.targets import LumbarTargets
from sim.control.tracking import TrackingController
from sim.forces.elements import InvertedElementError, Context, ElementResult
from sim.model.spine import SpineModel
from sim.solver import newton as solver
from sim.studies.load_cases import (EquilibriumDetector, LoadCaseSpec, Procedure, read_load_cases, run_load_case,
                                    smoothstep, target_schedule)

TABLE = Path(__file__).resolve().parents[2] / "data" / "load_cases.csv"
HEADER = "name,thorax_flexion_deg,load_N,lever_arm_m,source\n"


# ---------------------------------------------------------------------------------------------- table
def test_table_holds_the_13_cases_of_table_4():
    cases = read_load_cases(TABLE)
    assert [c.name for c in cases] == ["N0_1", "N0_2", "N0_3", "N0_4", "N0_5", "F10_1", "F10_2", "F20_1", "F20_2",
                                       "F30_1", "F30_2", "F30_3", "E10_1"]
    by = {c.name: c for c in cases}
    expect = {"N0_2": (0, 80, 0.62), "N0_3": (0, 100, 0.04), "N0_4": (0, 200, 0.19), "N0_5": (0, 200, 0.44),
              "F10_2": (10, 100, 0.105), "F20_2": (20, 100, 0.166), "F30_2": (30, 80, 0.70),
              "F30_3": (30, 100, 0.228)}
    for name, (a, F, l) in expect.items():
        c = by[name]
        assert c.thorax_target_rad == pytest.approx(math.radians(a)) and c.load_N == F and c.lever_arm_m == l
    for name, a in {"N0_1": 0, "F10_1": 10, "F20_1": 20, "F30_1": 30, "E10_1": -10}.items():
        assert not by[name].loaded and math.isnan(by[name].lever_arm_m)
        assert by[name].thorax_target_deg == pytest.approx(a)
    assert {c.source for c in cases} == {"Remus et al. 2023 Table 4"}


@pytest.mark.parametrize("row, needle", [
    ("X,10,100,,src\n", "without a lever arm"),
    ("X,10,0,0.2,src\n", "without a load"),
    ("X,ten,0,,src\n", "non-numeric"),
    ("X,10,-5,,src\n", "load_N"),
    ("N0_1,0,0,,src\n", "duplicate"),
    ("X,10,0,src\n", "fields"),
])
def test_bad_rows_are_refused_with_file_and_line(tmp_path, row, needle):
    p = tmp_path / "cases.csv"
    p.write_text(HEADER + "N0_1,0,0,,src\n" + row)
    with pytest.raises(LSSInputError, match=needle) as exc:
        read_load_cases(p)
    assert exc.value.line == 3 and str(p) in str(exc.value)


# ------------------------------------------------------------------------------------------- schedule
def test_smoothstep_endpoints_and_slope():
    assert smoothstep(-1) == 0 and smoothstep(0) == 0 and smoothstep(0.5) == 0.5 and smoothstep(1) == 1
    assert smoothstep(2) == 1
    d = 1e-6
    assert (smoothstep(d) - smoothstep(0)) / d == pytest.approx(0, abs=1e-5)
    assert (smoothstep(1) - smoothstep(1 - d)) / d == pytest.approx(0, abs=1e-5)
    assert (smoothstep(0.5 + d) - smoothstep(0.5 - d)) / (2 * d) == pytest.approx(1.5, rel=1e-6)


def test_schedule_values_at_the_phase_boundaries():
    p = Procedure()
    spec = LoadCaseSpec("F30_3", math.radians(30), 100.0, 0.228)
    s = target_schedule(spec, p)
    ph = {n: (a, b) for n, a, b in p.phases}
    assert ph["gravity"] == (0.0, 0.1) and p.schedule_end_s == pytest.approx(4.1)
    ay = lambda t: s(t)[0][1]
    # gravity ramp: linear, target 0, no load
    assert s(0.05)[1] == pytest.approx(0.5) and ay(0.05) == 0 and s(0.05)[2] == 0
    assert s(0.2)[1] == 1.0
    # settling: +2° at the end of the up phase, back to 0, hold
    assert ay(ph["settle_up"][1]) == pytest.approx(math.radians(2))
    assert ay(0.5 * sum(ph["settle_up"])) == pytest.approx(math.radians(1))
    assert ay(ph["settle_down"][1]) == pytest.approx(0, abs=1e-15) and ay(ph["settle_hold"][1] - 1e-9) == pytest.approx(0, abs=1e-9)
    # posture: steady (linear) to 30°, then held; no load before the load ramp
    a, b = ph["posture"]
    assert ay(0.5 * (a + b)) == pytest.approx(math.radians(15))
    assert (ay(a + 0.3) - ay(a + 0.2)) / 0.1 == pytest.approx(math.radians(30) / p.posture_ramp_s)
    assert ay(b) == pytest.approx(math.radians(30)) and ay(100.0) == pytest.approx(math.radians(30))
    assert s(p.load_start_s)[2] == 0 and s(p.load_start_s - 0.3)[2] == 0
    # load ramp: smoothstep, flat at both ends
    L0, L1 = ph["load"]
    assert s(0.5 * (L0 + L1))[2] == pytest.approx(0.5) and s(L1)[2] == 1.0 and s(L1 + 5)[2] == 1.0
    d = 1e-6
    assert (s(L0 + d)[2] - s(L0)[2]) / d < 1e-4 and (s(L1)[2] - s(L1 - d)[2]) / d < 1e-4
    assert s(0.5 * (L0 + L1))[0][[0, 2]].tolist() == [0.0, 0.0]
    assert s.phase(0.05) == "gravity" and s.phase(0.5 * (a + b)) == "posture" and s.phase(L1 + 1) == "equilibrium"
    # unloaded and extension cases
    s0 = target_schedule(LoadCaseSpec("E10_1", math.radians(-10)), p)
    assert s0(L1)[2] == 0.0 and s0(L1)[0][1] == pytest.approx(math.radians(-10))


def test_procedure_refuses_bad_values():
    with pytest.raises(ValueError):
        Procedure(h=0.02)
    with pytest.raises(ValueError):
        Procedure(h_min=0.02)
    with pytest.raises(ValueError):
        Procedure(posture_ramp_s=-1)


# ---------------------------------------------------------------------------------------- equilibrium
def _rows(t, v, e):
    return [{"time_s": float(a), "max_speed_m_s": float(b), "thorax_error_rad": float(c)} for a, b, c in zip(t, v, e)]


def test_detector_accepts_a_settled_signal_and_rejects_ramps_and_oscillations():
    det = EquilibriumDetector(v_tol_m_s=1e-3, error_tol_rad=1e-4, window_s=0.2)
    t = np.arange(1, 101) * 0.01
    settled = _rows(t, 1e-3 * np.exp(-t / 0.05), 0.01 + 1e-3 * np.exp(-t / 0.05))
    assert det.settled(settled, t_from=0.0)
    assert not det.settled(settled, t_from=0.9)                 # window reaches before t_from
    assert not det.settled(settled[:10], t_from=0.0)            # too short to cover the window
    ramp = _rows(t, np.full_like(t, 1e-4), 0.01 + 1e-3 * t)     # error drifts by 2e-4 over the window
    assert not det.settled(ramp)
    osc_v = _rows(t, 2e-3 * np.abs(np.sin(2 * np.pi * 5 * t)), np.full_like(t, 0.01))
    assert not det.settled(osc_v)
    osc_e = _rows(t, np.full_like(t, 1e-4), 0.01 + 1e-4 * np.sin(2 * np.pi * 5 * t))
    assert not det.settled(osc_e)
    nan = _rows(t, np.where(t > 0.95, np.nan, 1e-5), np.full_like(t, 0.01))
    assert not det.settled(nan)
    assert not det.settled([])


# ------------------------------------------------------------------------------------------------ runs
@dataclass(frozen=True, eq=False)
class BreaksAt:
    """For steps ending at or after ``t_break`` [s], a moment −M sign(θ_y) about y without a tangent:
    the step residual jumps by 2M across θ_y = 0, so with M large no step can balance it (Newton cannot
    converge)."""

    body: int
    t_break: float
    M: float = 1.0e5
    name: str = "breaks"

    def evaluate(self, ctx: Context, tangent: bool = True) -> ElementResult:
        n = ctx.mb.n_bodies
        W = np.zeros(6 * n)
        if ctx.inputs.time >= self.t_break - 1e-12:
            W[6 * self.body + 4] = -self.M * np.sign(pin.log3(ctx.kin.R_WB[self.body])[1])
        return ElementResult(W=W, Kbb=np.zeros((6 * n, 6 * n)) if tangent else None)


def _plant_case(spine):
    targets = LumbarTargets(thorax_body="B", centre=(0.0, 0.0, 0.0), vertebrae=())
    ctl = TrackingController(targets.frames(spine.mb), 2, l2_weight=1e-3)
    model = SimpleNamespace(spine=spine, wrap0=None, geometry0=None, n_exciters=2)
    return model, targets, ctl


_FAST = Procedure(gravity_ramp_s=0.02, settle_up_s=0.1, settle_down_s=0.1, settle_hold_s=0.1, posture_ramp_s=0.2,
                  posture_hold_s=0.2, load_ramp_s=0.2, max_extra_s=2.0, v_tol_m_s=1e-4, window_s=0.1,
                  error_tol_rad=1e-5)


def test_plant_load_case_reaches_the_static_balance_with_the_load_on_a_body_fixed_point():
    """The controller drives the plant to 10° and holds it under a vertical load at a lever arm of 0.2 m; the run
    ends static and the final state satisfies the moment balance k θ = M0 e0 − M1 e1 + (r × F)_y with the load
    point riding on the body."""
    p = Plant()
    spine = rotational_plant(p)
    model, targets, ctl = _plant_case(spine)
    ws = solver.new_workspace(spine)
    ref = solver.initial_state(spine)
    spec = LoadCaseSpec("P10", math.radians(10), 10.0, 0.2)
    opts = solver.SolverOptions(tol_force_N=1e-10)
    rec = run_load_case(model, ws, ref, spec, _FAST, ctl, opts, targets=targets, shoulder_ref=np.array([0.0, 0.0, 0.3]),
                        wrapping=lambda m, kin, w: (None, None),
                        observe=lambda m, w, st, load, inp, kin, asm: {"theta_y_rad": float(pin.log3(kin.R_WB[0])[1]),
                                                                  "observed_load_factor": inp.load_factor})
    assert rec.status == "completed", rec.message
    assert all(r["observed_load_factor"] == r["load_factor"] for r in rec.rows)
    assert rec.rows[-1]["time_s"] >= _FAST.schedule_end_s and rec.rows[-1]["load_factor"] == 1.0
    # the load point is placed at the horizontal distance 0.2 m at the start of the load ramp
    assert rec.load_point_W[0] == pytest.approx(0.2) and rec.load_point_W[2] == pytest.approx(0.3, abs=0.1)
    kin = kinematics(spine.mb, ws.data, rec.state.q)
    R = kin.R_WB[0]
    theta = pin.log3(R)
    assert rec.rows[-1]["theta_y_rad"] == theta[1]
    e = rec.excitations[-1]
    r = R @ rec.load_point_ref + kin.p_WB[0] - kin.p_WB[0]
    M_load = np.cross(r, [0.0, 0.0, -10.0])[1]
    assert M_load > 1.5                                        # a flexing load (about 2 N m)
    assert p.k_rot * theta[1] == pytest.approx(p.M0 * e[0] - p.M1 * e[1] + M_load, rel=1e-5)
    # tracked close to the target (small L2 weight)
    assert abs(rec.rows[-1]["thorax_error_rad"]) < math.radians(0.5)
    assert [r["phase"] for r in rec.rows][0] == "gravity"


def test_a_failing_step_is_retried_down_to_h_min_then_the_run_fails_with_the_last_converged_state():
    p = Plant()
    base = rotational_plant(p)
    spine = SpineModel(base.mb, (), base.body_elements + (BreaksAt(0, 0.155),), base.options, {}, {}, {}, {})
    model, targets, ctl = _plant_case(spine)
    ws = solver.new_workspace(spine)
    ref = solver.initial_state(spine)
    calls = []
    rec = run_load_case(model, ws, ref, LoadCaseSpec("P0", 0.0), _FAST, ctl, solver.SolverOptions(tol_force_N=1e-10),
                        progress=calls.append, targets=targets, shoulder_ref=np.zeros(3),
                        wrapping=lambda m, kin, w: (None, None))
    assert rec.status == "failed" and rec.reason == "step_failed" and "failed down to h" in rec.message
    # the element acts on steps ending at or after 0.155 s: the step from 0.15 s is halved to 2.5 ms, the next
    # ones to 1.25 ms and 0.625 ms (each step first tries the full h); below h_min = 0.625 ms the run stops
    assert [r["h_s"] for r in rec.rows[-4:]] == pytest.approx([0.01, 0.0025, 0.00125, 0.000625])
    assert rec.state.time == pytest.approx(0.154375) and rec.rows[-1]["time_s"] == pytest.approx(0.154375)
    assert "h = 0.000625 s" in rec.message
    assert len(rec.rows) == len(rec.excitations) == len(calls) == 18
    assert np.all(np.isfinite(rec.state.q)) and np.all(np.isfinite(rec.state.V))


@dataclass(frozen=True, eq=False)
class InvertsAt:
    """Raises InvertedElementError for every assembly at or after ``t_break`` (as a disc or facet element that
    turns inside out at the controller's predictor would)."""

    t_break: float
    name: str = "inverts"

    def evaluate(self, ctx: Context, tangent: bool = True) -> ElementResult:
        if ctx.inputs.time >= self.t_break - 1e-12:
            raise InvertedElementError("inverts", [0])
        n = ctx.mb.n_bodies
        return ElementResult(W=np.zeros(6 * n), Kbb=np.zeros((6 * n, 6 * n)) if tangent else None)


def test_an_inverted_element_fails_the_step_like_a_failed_newton_solve():
    """An inverted element met by the controller's response is a failed step (retried down to h_min, then the
    run stops with its last converged state), not an exception that ends the stage."""
    base = rotational_plant(Plant())
    spine = SpineModel(base.mb, (), base.body_elements + (InvertsAt(0.155),), base.options, {}, {}, {}, {})
    model, targets, ctl = _plant_case(spine)
    rec = run_load_case(model, solver.new_workspace(spine), solver.initial_state(spine), LoadCaseSpec("P0", 0.0),
                        _FAST, ctl, solver.SolverOptions(tol_force_N=1e-10), targets=targets,
                        shoulder_ref=np.zeros(3), wrapping=lambda m, kin, w: (None, None))
    assert rec.status == "failed" and rec.reason == "step_failed" and "inverts" in rec.message
    assert rec.state.time < 0.155 and np.all(np.isfinite(rec.state.q))


def test_a_run_that_never_settles_stops_as_not_static():
    spine = rotational_plant(Plant())
    model, targets, ctl = _plant_case(spine)
    ws = solver.new_workspace(spine)
    proc = dataclasses.replace(_FAST, v_tol_m_s=1e-30, max_extra_s=0.05)
    rec = run_load_case(model, ws, solver.initial_state(spine), LoadCaseSpec("P0", 0.0), proc, ctl,
                        solver.SolverOptions(tol_force_N=1e-10), targets=targets, wrapping=lambda m, kin, w: (None, None))
    assert rec.status == "failed" and rec.reason == "not_static"
    assert rec.state.time == pytest.approx(proc.max_time_s)


# ------------------------------------------------------------------------------------ real-model smoke run
from test_active_model import OPTS, files, model, model_files, reference  # noqa: E402,F401  (fixtures: test-built active model)


@pytest.mark.slow
def test_real_model_short_loaded_run(model, reference):
    """A few controlled steps of the active model through all phases of a shortened procedure with the N0_2 load
    (80 N at 0.62 m): every step converges, the load point sits at the lever arm when the ramp starts, on the
    shoulder height, and the run ends as not static (far too short), never with a silent partial record."""
    mb = model.spine.mb
    ws = solver.new_workspace(model.spine)
    ctl = TrackingController(LumbarTargets().frames(mb), model.n_exciters)
    proc = Procedure(gravity_ramp_s=0.02, settle_up_s=0.01, settle_down_s=0.01, settle_hold_s=0.0,
                     posture_ramp_s=0.01, posture_hold_s=0.0, load_ramp_s=0.02, max_extra_s=0.01)
    spec = LoadCaseSpec("N0_2", 0.0, 80.0, 0.62)
    rec = run_load_case(model, ws, reference, spec, proc, ctl, OPTS)
    assert rec.status == "failed" and rec.reason == "not_static", rec.message
    assert len(rec.rows) == 8 and all(r["h_s"] == 0.01 and r["qp_status"] == "solved" for r in rec.rows)
    assert rec.rows[-1]["load_N"] == 80.0
    assert rec.load_point_W[0] == pytest.approx(0.62)
    hum = np.mean([mb.origin_ref[mb.body_index(b)] for b in ("humerus_l", "humerus_r")], axis=0)
    assert rec.load_point_W[2] == pytest.approx(hum[2], abs=0.01)
    for r in rec.rows:
        assert all(np.isfinite(v) for v in r.values() if isinstance(v, float))
        assert abs(r["thorax_error_rad"]) < math.radians(5)
    assert np.all(np.isfinite(rec.state.q)) and max(np.max(e) for e in rec.excitations) <= 1.0
