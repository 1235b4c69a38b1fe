"""The calibrations of Remus et al. 2023 (Sect. 2.7-2.8): the body-fixed point force (exact tangent against finite
differences), the rhythm table (sums, gaps, bad rows), the K test on a one-body plant (a force that turns with
the body, its moment, the moment held at the tracking limit), the selection rules on synthetic records (ties,
nothing qualifying), the ``auto`` resolution, and a short K test and IAP sweep on the test-built active model."""
from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from _control_helpers import Plant, rotational_plant  # tests/sim helper module
from preprocessing.core.errors import LSSInputError
from sim.bodies import multibody as mbm
from sim.control.rhythms import SUM_TOLERANCE_PCT, read_rhythms
from sim.control.targets import RHYTHM_LEVELS, LumbarTargets, SegmentalRhythm
from sim.control.tracking import TrackingController
from sim.forces.elements import Context, StepInputs
from sim.forces.loads import BodyPointLoad, LoadCase, PointForce, PointLoad, applied_load_elements
from sim.model.spine import SpineModel
from sim.solver import newton as solver
from sim.studies.calibration import (K_TESTS, KTest, KTestRecord, ThoraxForce, calibrated_choice, iap_max_activation,
                                     idp_trend_agrees, k_candidates, k_test_procedure, k_test_schedule, k_test_spec,
                                     load_moment, moment_at_limit, moment_observer, rhythm_candidates,
                                     rhythm_test_procedure, run_k_test, run_rhythm_test, select_k, select_rhythm,
                                     tracking_lost)
from sim.studies.load_cases import Procedure, run_load_case

ROOT = Path(__file__).resolve().parents[2]
RHYTHMS = ROOT / "data" / "rhythms.csv"
HEADER = "name,level,percent,status,source\n"


# ------------------------------------------------------------------------------------- body-fixed force
def _two_body_tree():
    """Dynamic A on the universe, dynamic B on A, T welded to B (like the thorax on L1)."""
    A = mbm.Body("A", "dynamic", np.array([0.0, 0.0, 0.0]), mass=1.0, inertia=np.eye(3) * 0.01)
    B = mbm.Body("B", "dynamic", np.array([0.01, 0.0, 0.1]), mass=1.0, inertia=np.eye(3) * 0.01, parent="A")
    T = mbm.Body("T", "welded", np.array([0.02, 0.01, 0.25]), mass=2.0, parent="B")
    return mbm.build_multibody([A, B, T], gravity=np.zeros(3))


def _wrench(el, mb, q, lam=0.7):
    kin = mbm.kinematics(mb, mb.model.createData(), q)
    return el.evaluate(Context(kin, mb, LoadCase(), StepInputs(load_factor=lam)), tangent=True), kin


def test_body_fixed_point_force_turns_with_the_body_and_its_tangent_matches_finite_differences():
    mb = _two_body_tree()
    kin0 = mbm.kinematics(mb, mb.model.createData(), mb.neutral())
    rng = np.random.default_rng(3)
    q = mbm.apply_increment(mb, kin0, np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 0.3, 3),
                                                      rng.normal(0, 0.01, 3), rng.normal(0, 0.3, 3)]))
    pf = PointForce("T", (0.05, -0.02, 0.32), (120.0, -30.0, 45.0), frame="body")
    (el,) = applied_load_elements(mb, LoadCase(point_forces=(pf,)))
    assert isinstance(el, BodyPointLoad)
    res, kin = _wrench(el, mb, q)
    t, b = mb.body_index("T"), mb.body_index("B")
    R = kin.R_WB[t]
    f = 0.7 * R @ np.array(pf.force)
    x = kin.p_WB[t] + R @ (np.array(pf.point_ref) - mb.origin_ref[t])
    i = mb.dof_of_body[t]
    assert np.allclose(res.W[6 * i:6 * i + 3], f, rtol=1e-13)
    assert np.allclose(res.W[6 * i + 3:6 * i + 6], np.cross(x - kin.p_WB[b], f), rtol=1e-12)
    assert np.abs(np.delete(res.W, np.s_[6 * i:6 * i + 6])).max() == 0.0
    # the world point and force of the element agree with the wrench
    xw, fw = el.world(mb, kin, 0.7)
    assert np.allclose(xw, x) and np.allclose(fw, f)
    # exact tangent: K = −∂W/∂δ by central differences of absolute increments
    eps = 1e-6
    K_fd = np.zeros_like(res.Kbb)
    for j in range(res.W.size):
        d = np.zeros(res.W.size)
        d[j] = eps
        Wp = _wrench(el, mb, mbm.apply_increment(mb, kin, d))[0].W
        Wm = _wrench(el, mb, mbm.apply_increment(mb, kin, -d))[0].W
        K_fd[:, j] = -(Wp - Wm) / (2 * eps)
    assert np.abs(res.Kbb).max() > 10.0
    assert np.allclose(res.Kbb, K_fd, atol=1e-6 * np.abs(K_fd).max())
    # load-factor derivative
    lam_p = _wrench(el, mb, q, 0.7 + 1e-6)[0].W
    assert np.allclose(res.d_inputs["load_factor"][1][:, 0], (lam_p - res.W) / 1e-6, atol=1e-6 * np.abs(res.W).max())


def test_world_frame_point_force_is_unchanged_and_a_bad_frame_is_refused():
    mb = _two_body_tree()
    (el,) = applied_load_elements(mb, LoadCase(point_forces=(PointForce("T", (0.0, 0.0, 0.3), (0.0, 0.0, -10.0)),)))
    assert isinstance(el, PointLoad)
    with pytest.raises(ValueError, match="frame"):
        PointForce("T", (0, 0, 0), (1, 0, 0), frame="local")


def test_load_moment_about_a_point_for_both_frames():
    mb = _two_body_tree()
    kin0 = mbm.kinematics(mb, mb.model.createData(), mb.neutral())
    d = np.zeros(12)
    d[10] = math.radians(10.0)                                 # B (and T) turned 10° about +y
    kin = mbm.kinematics(mb, mb.model.createData(), mbm.apply_increment(mb, kin0, d))
    c = np.array([0.01, 0.0, 0.1])                             # B's origin: the point turns about it
    load = LoadCase(point_forces=(PointForce("T", (0.01, 0.0, 0.4), (100.0, 0.0, 0.0), frame="body"),))
    M = load_moment(mb, kin, load, 0.5, c)
    # the force stays perpendicular to the lever (both turn by 10°): M_y = 0.3 m x 50 N
    assert M[1] == pytest.approx(0.3 * 50.0, rel=1e-12) and abs(M[0]) < 1e-12 and abs(M[2]) < 1e-12
    world = LoadCase(point_forces=(PointForce("T", (0.01, 0.0, 0.4), (100.0, 0.0, 0.0)),))
    assert load_moment(mb, kin, world, 0.5, c)[1] == pytest.approx(0.3 * math.cos(math.radians(10)) * 50.0, rel=1e-12)


# ------------------------------------------------------------------------------------------ rhythm table
def test_rhythm_table_sums_to_100_percent_with_the_gaps_empty():
    rh = read_rhythms(RHYTHMS)
    assert [n for n in rh][:7] == ["R1", "R2", "R3", "R4", "R5", "R6", "R7"]
    for name, e in rh.items():
        assert e.source
        if e.available:
            assert abs(sum(e.percent) - 100.0) <= SUM_TOLERANCE_PCT, name
            assert sum(e.rhythm().shares) == pytest.approx(1.0, abs=1e-12)
            assert len(e.percent) == len(RHYTHM_LEVELS)
        else:
            assert e.percent is None
            with pytest.raises(ValueError, match="gap"):
                e.rhythm()
    assert rh["R1"].percent == (20.0,) * 5 and rh["R1"].status == "sourced"
    # R5 of Remus et al. 2023 Sect. 2.8 is the default rhythm of the targets
    assert rh["R5"].rhythm().shares == pytest.approx(SegmentalRhythm().shares, abs=1e-12)
    assert {n for n, e in rh.items() if not e.available} == {"R2", "R3", "R4", "R6", "R7"}
    # the derived Aiyangar 2015 set follows the L1/2 = 80 % of L2/3 rule
    w = rh["R7_whole_motion"]
    assert w.status == "derived" and w.percent[0] / w.percent[1] == pytest.approx(0.8, abs=2e-3)


def _rows(name, vals, status="sourced", src="src"):
    return "".join(f"{name},{lv},{'' if v is None else v},{status},{src}\n" for lv, v in zip(RHYTHM_LEVELS, vals))


@pytest.mark.parametrize("body, line, needle", [
    (_rows("A", [20, 20, 20, 20, 19]), 6, "sum to 99"),
    (_rows("A", [20, 20, None, 20, 20]), 4, "without a percentage"),
    (_rows("A", [20, 20, 20, 20, 20], "gap"), 2, "a gap with percent"),
    ("".join(_rows("A", [20, 20, 20, 20, 20]).splitlines(True)[:4]), 2, "levels"),
    ("".join(np.array(_rows("A", [20, 20, 20, 20, 20]).splitlines(True))[[0, 2, 1, 3, 4]]), 2, "levels"),
    (_rows("A", [20, 20, 20, 20, 20]).replace("L51,20,sourced", "L51,20,derived"), 6, "status"),
    (_rows("A", [20, 20, 20, 20, 20]).replace("L23,20", "L23,x"), 3, "non-numeric"),
    (_rows("A", [20, 20, 20, 20, 20]) + "A,L12,20,sourced,src\n", 7, "duplicate"),
    (_rows("A", [20, 20, 20, 20, 20]).replace("L12,20,sourced", "L12,20,pending"), 2, "status"),
])
def test_bad_rhythm_rows_name_file_and_line(tmp_path, body, line, needle):
    p = tmp_path / "rhythms.csv"
    p.write_text(HEADER + body)
    with pytest.raises(LSSInputError, match=needle) as exc:
        read_rhythms(p)
    assert exc.value.line == line and str(p) in str(exc.value)


def test_rounded_rhythm_is_renormalised(tmp_path):
    p = tmp_path / "rhythms.csv"
    p.write_text(HEADER + _rows("A", [23.4, 29.3, 25.9, 16.1, 5.4]) + _rows("G", [None] * 5, "gap", "a paper"))
    rh = read_rhythms(p)
    assert sum(rh["A"].rhythm().shares) == pytest.approx(1.0, abs=1e-15)
    assert rh["A"].rhythm().shares[0] == pytest.approx(23.4 / 100.1)
    assert not rh["G"].available and rh["G"].source == "a paper"


# ------------------------------------------------------------------------------------- K test mechanics
def test_k_test_schedule_keeps_gravity_off_and_ramps_the_force_after_the_posture():
    proc = k_test_procedure(posture_ramp_s=0.5, posture_hold_s=0.2, load_ramp_s=1.0, max_extra_s=1.0)
    s = k_test_schedule(K_TESTS[1], proc)
    assert K_TESTS[0].force_N == 700.0 and K_TESTS[0].thorax_target_deg == pytest.approx(-10.0)
    assert K_TESTS[1].force_N == 870.0 and K_TESTS[1].thorax_target_deg == pytest.approx(10.0)
    for t in (0.0, 0.25, 0.6, 1.2, 5.0):
        assert s(t)[1] == 0.0
    assert s(0.25)[0][1] == pytest.approx(math.radians(5.0)) and s(0.25)[2] == 0.0
    assert s(0.7)[2] == 0.0 and s(1.2)[2] == pytest.approx(0.5) and s(1.7)[2] == 1.0
    assert s.phase(0.25) == "posture" and s.phase(1.2) == "load" and s.phase(3.0) == "equilibrium"
    assert k_test_spec(K_TESTS[1]).load_N == 870.0


def _plant_k_test(force_N: float, stop=None):
    """A K test on the one-body plant (no gravity): target 0 -> 10°, then a force along the body's x axis at 0.3 m
    above its origin ramped to ``force_N``; returns (plant, spine, workspace, reference, test, procedure, run)."""
    p = Plant()
    spine = rotational_plant(p)
    spine = SpineModel(spine.mb, (), spine.body_elements, spine.options, {}, {}, {}, {"L51": np.zeros(3)})
    targets = LumbarTargets(thorax_body="B", centre=(0.0, 0.0, 0.0), vertebrae=())
    ctl = TrackingController(targets.frames(spine.mb), 2, l2_weight=1e-3)
    model = SimpleNamespace(spine=spine, wrap0=None, geometry0=None, n_exciters=2, exciters=("agonist", "antagonist"))
    ws = solver.new_workspace(spine)
    ref = solver.initial_state(spine)
    test = KTest("flexion", math.radians(10.0), force_N)
    proc = k_test_procedure(Procedure(v_tol_m_s=1e-4, window_s=0.1, error_tol_rad=1e-5), posture_ramp_s=0.2,
                            posture_hold_s=0.1, load_ramp_s=0.3, max_extra_s=2.0)
    force = ThoraxForce((0.0, 0.0, 0.3), (1.0, 0.0, 0.0), "B")
    run = run_load_case(model, ws, ref, k_test_spec(test), proc, ctl, solver.SolverOptions(tol_force_N=1e-10),
                        targets=targets, wrapping=lambda m, kin, w: (None, None),
                        observe=moment_observer(np.zeros(3)), schedule=k_test_schedule(test, proc),
                        load_builder=force.builder("K_flexion", test.force_N),
                        stop=None if stop is None else stop(proc, ref))
    return p, spine, ws, ref, test, proc, model, run


def test_plant_holds_a_force_that_turns_with_it_and_the_record_reports_it():
    """K test on the one-body plant (no gravity): the target goes to 10°, a force of 15 N along the body's x axis
    at 0.3 m above its origin is ramped up; the static end balances k θ = M0 e0 − M1 e1 + 0.3 m x 15 N (the force
    stays perpendicular to the lever), and the record's moment and tracking numbers agree with the rows."""
    p, spine, ws, ref, test, proc, model, run = _plant_k_test(15.0)
    assert run.status == "completed", run.message
    assert all(r["gravity_scale"] == 0.0 for r in run.rows)
    kin = mbm.kinematics(spine.mb, ws.data, run.state.q)
    theta = pin.log3(kin.R_WB[0])
    e = run.excitations[-1]
    assert run.rows[-1]["moment_L5S1_Nm"] == pytest.approx(0.3 * 15.0, rel=1e-9)
    assert p.k_rot * theta[1] == pytest.approx(p.M0 * e[0] - p.M1 * e[1] + 0.3 * 15.0, rel=1e-5)
    rec = KTestRecord(100.0, test, run, model.exciters, ref.time)
    s = rec.summary(limit_deg=1.0)
    assert s["status"] == "completed" and s["load_final_N"] == 15.0 and s["moment_final_Nm"] == pytest.approx(4.5)
    assert s["delta_alpha_final_deg"] == pytest.approx(math.degrees(abs(run.rows[-1]["thorax_error_rad"])))
    assert s["delta_alpha_max_deg"] >= s["delta_alpha_final_deg"]
    assert s["passes"] == (s["delta_alpha_max_deg"] <= 1.0 and not s["saturated"])
    assert s["excitation_max"] == pytest.approx(max(float(np.max(x)) for x in run.excitations))
    # a limit below every error on the ramp: the model holds (about) nothing at that limit; a limit above: a bound
    tight = rec.summary(limit_deg=1e-9)
    assert tight["moment_held_Nm"] <= 4.5 * 0.2 and not tight["moment_held_is_lower_bound"]
    loose = rec.summary(limit_deg=45.0)
    assert loose["moment_held_Nm"] == pytest.approx(4.5) and loose["moment_held_is_lower_bound"]
    sat = rec.summary(limit_deg=45.0, saturation=1e-6)
    assert sat["saturated"] and not sat["passes"] and "agonist" in sat["saturated_groups"]


def test_a_k_test_beyond_the_exciters_strength_stops_once_tracking_is_lost():
    """200 N at 0.3 m (60 N m, flexing) against an antagonist of 10 N m: it saturates, the posture gives way and the
    run stops at the first step on the ramp whose error exceeds the abort angle, with that step's error above it,
    every earlier step below, and a held moment (at the 1° crossing) above the antagonist's strength (the spring helps) and below the full load."""
    abort = math.radians(5.0)
    p, spine, ws, ref, test, proc, model, run = _plant_k_test(
        200.0, stop=lambda proc, ref: tracking_lost(proc.load_start_s, ref.time, abort))
    assert run.status == "stopped" and run.reason == "tracking_lost" and "deg >" in run.message
    errors = [abs(r["thorax_error_rad"]) for r in run.rows]
    assert errors[-1] > abort and max(errors[:-1]) <= abort
    assert run.rows[-1]["load_N"] < test.force_N and run.rows[-1]["phase"] == "load"
    s = KTestRecord(100.0, test, run, model.exciters, ref.time).summary(limit_deg=1.0)
    assert s["status"] == "stopped" and not s["passes"] and s["saturated"] and s["saturated_groups"] == "antagonist"
    assert not s["moment_held_is_lower_bound"] and p.M1 < s["moment_held_Nm"] < 0.3 * test.force_N


def test_moment_at_limit_interpolates_the_first_crossing_after_the_load_start():
    rows = [{"time_s": t, "thorax_error_rad": math.radians(e), "moment_L5S1_Nm": m}
            for t, e, m in [(0.1, 3.0, 0.0), (0.2, 0.2, 0.0), (0.3, 0.6, 100.0), (0.4, 1.4, 200.0), (0.5, 0.5, 250.0)]]
    m, reached = moment_at_limit(rows, 0.15, 0.0, math.radians(1.0))    # the 3° before the load start is ignored
    assert reached and m == pytest.approx(150.0)
    m, reached = moment_at_limit(rows, 0.15, 0.0, math.radians(2.0))
    assert not reached and m == 250.0


# ------------------------------------------------------------------------------------- selection rules
def _k(K, ok, idp):
    return {"K_N_per_cm2": K, "qualifies": ok, "flexion_idp_L45_Pa": idp}


def test_k_selection_single_several_ties_and_none():
    one = select_k([_k(46, False, 1.0e6), _k(73, True, 0.9e6), _k(100, False, 0.8e6)])
    assert one.selected == 73 and one.qualified and "only" in one.reason
    # several: the difference to the next larger qualifying value decides (46: 0.2 MPa, 73: 0.05 MPa)
    sev = select_k([_k(100, True, 0.75e6), _k(46, True, 1.0e6), _k(73, True, 0.8e6)])
    assert sev.selected == 73 and sev.qualified
    assert [c["K_N_per_cm2"] for c in sev.candidates] == [46, 73, 100]
    assert sev.candidates[0]["idp_difference_to_next_Pa"] == pytest.approx(0.2e6)
    assert math.isnan(sev.candidates[2]["idp_difference_to_next_Pa"])
    # the largest qualifying value has no next one: with 73 and 100 qualifying, 73
    assert select_k([_k(46, False, 1e6), _k(73, True, 0.9e6), _k(100, True, 0.5e6)]).selected == 73
    # a tie goes to the smaller K (also within a tolerance)
    tie = select_k([_k(46, True, 1.0e6), _k(73, True, 0.9e6), _k(100, True, 0.8e6)])
    assert tie.selected == 46 and "tie" in tie.reason
    near = select_k([_k(46, True, 1.0e6), _k(73, True, 0.9e6 - 10.0), _k(100, True, 0.8e6)], tie_tolerance_Pa=50.0)
    assert near.selected == 46
    assert select_k([_k(46, True, 1.0e6), _k(73, True, 0.9e6 - 10.0), _k(100, True, 0.8e6)]).selected == 73
    # nothing qualifies: the largest tested K, flagged
    none = select_k([_k(46, False, 1e6), _k(100, False, 1e6), _k(73, False, 1e6)])
    assert none.selected == 100 and not none.qualified and "no tested value" in none.reason
    assert select_k([]).selected is None
    doc = json.loads(json.dumps(sev.to_json(), allow_nan=True))
    assert set(doc) >= {"selected", "reason", "candidates", "qualified", "rule"}


def _ks(K, test, passes, idp=None):
    return {"K_N_per_cm2": K, "test": test, "passes": passes, "idp_L45_MPa": idp}


def test_k_candidates_need_both_tests():
    c = k_candidates([_ks(46, "extension", True), _ks(46, "flexion", True, 0.9), _ks(73, "flexion", True, 0.8),
                      _ks(100, "extension", True), _ks(100, "flexion", False, 0.7)])
    assert [(x["K_N_per_cm2"], x["qualifies"]) for x in c] == [(46, True), (73, False), (100, False)]
    assert c[0]["flexion_idp_L45_Pa"] == pytest.approx(0.9e6) and c[1]["failed_tests"] == ["extension"]


def test_idp_trend_agreement_with_wilke_2001():
    assert idp_trend_agrees({-10: 0.02, 15: 0.2, 30: 0.45}) == (True, "")
    assert idp_trend_agrees({-10: -0.05, 15: 0.2, 30: 0.45})[0]          # extension may lower it
    assert not idp_trend_agrees({-10: 0.02, 15: -0.01, 30: 0.45})[0]     # flexion must raise it
    assert not idp_trend_agrees({-10: 0.02, 15: 0.3, 30: 0.25})[0]       # more at the larger tilt
    assert not idp_trend_agrees({-10: 0.25, 15: 0.2, 30: 0.45})[0]       # extension less than flexion
    assert not idp_trend_agrees({-10: 0.02, 15: float("nan"), 30: 0.45})[0]


def _rs(name, tilt, rms_level, change, status="completed"):
    s = {"rhythm": name, "tilt_deg": tilt, "status": status, "idp_L45_change_MPa": change}
    s.update({f"deviation_{lv}_pct": rms_level for lv in ("L23", "L34", "L45", "L51")})
    return s


def _rhythm_runs(name, rms, changes=(0.02, 0.2, 0.4), status=("completed",) * 3):
    return [_rs(name, a, rms, c, st) for a, c, st in zip((-10.0, 15.0, 30.0), changes, status)]


def test_rhythm_selection_smallest_agreeing_rms_ties_gaps_and_none():
    runs = _rhythm_runs("R1", 6.0) + _rhythm_runs("R5", 3.0, (0.02, -0.1, 0.4)) + _rhythm_runs("R7w", 4.0)
    c = rhythm_candidates(runs, ["R1", "R2", "R5", "R7w"], {"R2": "Wong et al. 2006"}, [-10, 15, 30])
    assert [x["status"] for x in c] == ["completed", "gap", "completed", "completed"]
    assert c[0]["rms_deviation_pct"] == pytest.approx(6.0) and not c[2]["agrees"]
    sel = select_rhythm(c)
    assert sel.selected == "R7w" and sel.qualified           # R5 has the smaller RMS but disagrees with Wilke
    # a tie goes to the rhythm listed first
    tie = select_rhythm(rhythm_candidates(_rhythm_runs("R1", 4.0) + _rhythm_runs("R7w", 4.0), ["R7w", "R1"]))
    assert tie.selected == "R7w" and "tie" in tie.reason
    # none agrees: the smallest RMS, flagged
    bad = _rhythm_runs("R1", 6.0, (0.5, 0.2, 0.1)) + _rhythm_runs("R5", 3.0, (0.5, 0.2, 0.1))
    none = select_rhythm(rhythm_candidates(bad, ["R1", "R5"]))
    assert none.selected == "R5" and not none.qualified
    # an incomplete rhythm is not a candidate; nothing completed: no selection
    part = _rhythm_runs("R5", 1.0, status=("completed", "failed", "completed")) + _rhythm_runs("R1", 6.0)
    assert select_rhythm(rhythm_candidates(part, ["R5", "R1"], tilts_deg=[-10, 15, 30])).selected == "R1"
    empty = select_rhythm(rhythm_candidates(_rhythm_runs("R5", 1.0, status=("failed",) * 3), ["R5"]))
    assert empty.selected is None and not empty.qualified
    # the runs' tilts come back through radians (14.999999999999998 for 15): still the configured tilts
    rt = [dict(r, tilt_deg=math.degrees(math.radians(r["tilt_deg"]))) for r in _rhythm_runs("R5", 2.0)]
    assert rt[1]["tilt_deg"] != 15.0
    c = rhythm_candidates(rt, ["R5"], tilts_deg=[-10.0, 15.0, 30.0])[0]
    assert c["status"] == "completed" and c["rms_deviation_pct"] == pytest.approx(2.0)


def test_auto_reads_the_selection_and_an_explicit_value_overrides(tmp_path):
    p = tmp_path / "k_selection.json"
    p.write_text(json.dumps({"selected": 73.0, "reason": "r", "candidates": []}))
    assert calibrated_choice("auto", p) == 73.0
    assert calibrated_choice(46, p) == 46 and calibrated_choice("R1", None) == "R1"
    p.write_text(json.dumps({"selected": None, "reason": "nothing", "candidates": []}))
    with pytest.raises(LSSInputError, match="selected nothing") as exc:
        calibrated_choice("auto", p, "calibration.specific_tension_N_per_cm2")
    assert exc.value.location == "key selected"
    p.write_text("{not json")
    with pytest.raises(LSSInputError, match="JSON"):
        calibrated_choice("auto", p)
    with pytest.raises(LSSInputError, match="file not found"):
        calibrated_choice("auto", tmp_path / "missing.json")


# ---------------------------------------------------------------------------------- real-model smoke run
from test_active_model import OPTS, files, model, model_files, reference  # noqa: E402,F401  (fixtures: test-built active model)


@pytest.mark.slow
def test_real_model_short_k_test_and_iap_sweep(model, reference):
    """A few controlled steps of the flexion K test on the test-built active model (gravity off, a shortened time
    course): every step converges, the force is placed at the T7 centroid when its ramp starts, perpendicular to
    the thorax, and flexes (positive moment about L5/S1); the IAP of the upright AP_IAP equilibrium rises with the
    abdominal excitation."""
    mb = model.spine.mb
    ws = solver.new_workspace(model.spine)
    ctl = TrackingController(LumbarTargets().frames(mb), model.n_exciters)
    proc = k_test_procedure(posture_ramp_s=0.02, posture_hold_s=0.01, load_ramp_s=0.03, max_extra_s=0.01)
    t7 = model.info["thoracic_centroids_m"]["T7"]
    force = ThoraxForce(tuple(t7))
    rec = run_k_test(model, ws, reference, 100.0, K_TESTS[1], force, proc, ctl, OPTS)
    run = rec.run
    assert run.status == "failed" and run.reason == "not_static", run.message        # far too short to settle
    assert all(r["gravity_scale"] == 0.0 and r["qp_status"] == "solved" for r in run.rows)
    assert run.load_point_ref.tolist() == pytest.approx(list(t7))
    # the force flexes the trunk from its placement on (a step that starts before the ramp start carries no load
    # yet, whatever its end-of-step load factor: run_load_case places the load at a step start)
    placed = [r for r in run.rows if r["moment_L5S1_Nm"] != 0.0]
    assert placed and all(r["moment_L5S1_Nm"] > 0 and r["load_N"] > 0 for r in placed)
    assert run.rows[-1]["load_N"] == 870.0 and run.rows[-1] in placed
    # lever of the force about L5/S1: T7 above the L5/S1 disc centre (0.2-0.45 m), force about perpendicular to it
    lever = placed[-1]["moment_L5S1_Nm"] / placed[-1]["load_N"]
    assert 0.2 < lever < 0.45
    s = rec.summary()
    assert s["steps"] == len(run.rows) and math.isfinite(s["delta_alpha_max_deg"]) and "idp_L45_MPa" in s
    assert rec.final["idp_MPa"]["L45"] > 0 and all(math.isfinite(r["idp_L45_MPa"]) for r in run.rows)
    a, rows = iap_max_activation(model, ws, reference, levels=(0.0, 0.5, 1.0), bisections=4)
    iap = [r["iap_mmHg"] for r in rows]
    assert iap[0] == pytest.approx(4.0, abs=1.0) and iap[1] > iap[0] and iap[2] >= iap[1]
    assert math.isnan(a) or 0.0 < a <= 1.0


@pytest.mark.slow
def test_real_model_short_rhythm_test(model, reference):
    """A few controlled steps of a rhythm test (R1, +15°) through every phase of a shortened procedure: the upright
    state is the last one before the posture phase, its L4/5 IDP is recorded, the final outputs hold the
    intervertebral rotations relative to it; the run is far too short to be static: it is evaluated at its last
    state (deviations and RMS from the final rotations, marked so) and the selection does not take it."""
    ws = solver.new_workspace(model.spine)
    ctl = TrackingController(LumbarTargets().frames(model.spine.mb), model.n_exciters)
    base = Procedure(gravity_ramp_s=0.02, settle_up_s=0.01, settle_down_s=0.01, settle_hold_s=0.01, posture_ramp_s=0.02,
                     posture_hold_s=0.0, max_extra_s=0.01)
    proc = rhythm_test_procedure(base)
    assert proc.load_ramp_s == 0.0 and proc.settle_hold_s == 0.01
    rhythm = read_rhythms(RHYTHMS)["R1"].rhythm()
    rec = run_rhythm_test(model, ws, reference, rhythm, math.radians(15.0), proc, ctl, OPTS)
    run = rec.run
    assert run.status == "failed" and run.reason == "not_static", run.message
    upright_rows = [r for r in run.rows if r["phase"] in ("gravity", "settle_up", "settle_down", "settle_hold")]
    assert upright_rows and run.upright.time == pytest.approx(upright_rows[-1]["time_s"])
    assert rec.idp_L45_upright_MPa == upright_rows[-1]["idp_L45_MPa"] > 0
    assert set(rec.final["rotation_deg"]) >= {"L23", "L34", "L45", "L51"} and rec.final["idp_MPa"]["L45"] > 0
    s = rec.summary()
    assert s["rhythm"] == "R1" and s["tilt_deg"] == pytest.approx(15.0) and s["evaluated_at"] == "last state"
    assert s["target_L45_deg"] == pytest.approx(3.0)
    dev = [(rec.final["rotation_deg"][lv] - 3.0) / 15.0 * 100.0 for lv in ("L23", "L34", "L45", "L51")]
    assert s["deviation_L45_pct"] == pytest.approx(dev[2]) and s["rms_deviation_pct"] == pytest.approx(
        math.sqrt(sum(d * d for d in dev) / 4))
    assert s["idp_L45_change_MPa"] == pytest.approx(rec.final["idp_MPa"]["L45"] - rec.idp_L45_upright_MPa)
    c = rhythm_candidates([s], ["R1"], tilts_deg=[15.0])[0]
    assert c["status"] == "incomplete" and math.isnan(c["rms_deviation_pct"])
