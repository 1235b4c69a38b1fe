"""Tracking controller (sim.control): the QP against an exact bounded least-squares solution, the motion-term
scaling of ArtiSynth MotionTargetTerm, source Jacobians against finite differences, the closed loop on a
one-DoF rotational plant against its hand-computed steady state, bounds, regularisation and damping."""
from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import lsq_linear

from _control_helpers import Plant, rotational_plant  # tests/sim helper module
from sim.bodies import multibody as mbm
from sim.bodies.multibody import apply_increment, kinematics
from sim.control.targets import (AngleTrajectory, LumbarTargets, SegmentalRhythm, TargetFrame, TargetPose, rotated_pose,
                                 reference_poses, source_pose, sub_weights_for)
from sim.control.tracking import (MotionTerm, TrackingController, assemble_qp, control_step, damping_scale,
                                  motion_term, new_controller_state, pose_error, regularisation_scale, solve_qp,
                                  source_jacobian)
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase
from sim.solver import newton as solver

RNG = np.random.default_rng(7)
ROT = sub_weights_for(("wx", "wy", "wz"))


def _dummy_target():
    return TargetFrame("B", "B", np.zeros(3), 1.0, ROT)


@pytest.mark.parametrize("seed", range(6))
def test_qp_matches_exact_bounded_least_squares(seed):
    """OSQP (tight tolerances, polishing) on motion + L2 + damping with bounds [0, 1] equals the exact
    bounded least-squares solution (scipy BVLS) of the same cost written as one stacked residual."""
    rng = np.random.default_rng(seed)
    n, m = 8, 12
    ctl = TrackingController((_dummy_target(),), n, exciter_weights=tuple(rng.uniform(0.5, 2.0, n)),
                             l2_weight=0.05, damping_weight=0.02)
    Hv = rng.standard_normal((m, n))
    vbar = 2.0 * rng.standard_normal(m)
    term = MotionTerm(Hv, vbar, vbar, np.zeros(m), np.zeros((m, 6)), 1.0)
    e_prev = rng.uniform(0, 1, n)
    h = 0.01
    Q, p = assemble_qp(ctl, term, e_prev, h)
    lb, ub = ctl.bounds
    qp = solve_qp(Q, p, lb, ub, ctl, warm_x=e_prev)
    # ½‖Hv e − vbar‖² + ½ s_r Σ w e² + ½ s_d Σ w (e − e_prev)², normalised scales (ArtiSynth defaults)
    w = ctl.weights
    sr, sd = 0.05 / w.sum(), 0.02 / w.sum()
    A = np.vstack([Hv, np.diag(np.sqrt(sr * w)), np.diag(np.sqrt(sd * w))])
    b = np.r_[vbar, np.zeros(n), np.sqrt(sd * w) * e_prev]
    exact = lsq_linear(A, b, bounds=(lb, ub), method="bvls", tol=1e-15, lsmr_tol=None)
    assert qp.status == "solved"
    active = np.sum((exact.x <= 1e-12) | (exact.x >= 1 - 1e-12))
    assert 0 < active < n                                 # the bounds matter and the problem is not trivial
    assert np.abs(qp.x - exact.x).max() < 1e-6, (qp.x, exact.x)
    const = 0.5 * vbar @ vbar + 0.5 * np.sum(sd * w * e_prev ** 2)      # ½ xᵀQx + pᵀx omits the constant
    assert qp.objective == pytest.approx(0.5 * np.sum((A @ exact.x - b) ** 2) - const, abs=1e-9)


def test_cost_scales_follow_artisynth():
    """L2: s = w_r/Σw_i (normalised) or w_r; damping: w_d/Σw_i (normalised, no 1/h²) or w_d/h²."""
    ctl = TrackingController((_dummy_target(),), 4, exciter_weights=(1.0, 2.0, 1.0, 4.0), l2_weight=0.667,
                             damping_weight=0.3e-4)
    assert regularisation_scale(ctl) == pytest.approx(0.667 / 8)
    assert damping_scale(ctl, 0.01) == pytest.approx(0.3e-4 / 8)
    raw = dataclasses.replace(ctl, normalize_cost_terms=False)
    assert regularisation_scale(raw) == pytest.approx(0.667)
    assert damping_scale(raw, 0.01) == pytest.approx(0.3e-4 / 1e-4)
    assert damping_scale(dataclasses.replace(ctl, damping_h2=True), 0.01) == pytest.approx(0.3e-4 / 8 / 1e-4)


def _two_body_table():
    A = mbm.Body("A", "dynamic", np.array([0.0, 0.0, 0.05]), mass=1.0, com_ref=np.array([0.0, 0.0, 0.05]),
                 inertia=np.diag([0.01, 0.01, 0.01]))
    T = mbm.Body("T", "welded", np.array([0.02, 0.0, 0.2]), mass=3.0, com_ref=np.array([0.02, 0.0, 0.25]),
                 inertia=np.diag([0.05, 0.05, 0.03]), parent="A")
    Bd = mbm.Body("B", "dynamic", np.array([0.0, 0.0, 0.0]), mass=1.0, com_ref=np.zeros(3),
                  inertia=np.diag([0.01, 0.01, 0.01]))
    return mbm.build_multibody([A, T, Bd], gravity=np.zeros(3))


def test_source_jacobian_of_a_welded_off_origin_frame_matches_finite_differences():
    """The twist of a source frame on a welded body, off its carrier's origin, is J_k V: compared with
    finite differences of the source pose under absolute increments (ArtiSynth reduceVelocityJacobian)."""
    mb = _two_body_table()
    data = mb.model.createData()
    kin = kinematics(mb, data, mb.neutral())
    q = apply_increment(mb, kin, np.r_[1e-3, 2e-3, -1e-3, 0.1, -0.2, 0.05, 0.0, 1e-3, 0.0, 0.02, 0.0, 0.1])
    kin = kinematics(mb, data, q)
    tgt = TargetFrame("T", "T", np.array([-0.015, 0.01, 0.1]))
    J = source_jacobian(mb, kin, tgt)
    assert np.all(J[:, 6:] == 0)                     # only the carrier A moves the thorax-like body T
    V = RNG.standard_normal(12)
    eps = 1e-6
    R0, p0 = source_pose(mb, kin, tgt)

    def pose(s):
        k = kinematics(mb, data, apply_increment(mb, kin, V, s))
        return source_pose(mb, k, tgt)
    Rp, pp = pose(eps)
    Rm, pm = pose(-eps)
    fd = np.r_[(pp - pm) / (2 * eps), (pin.log3(Rp @ R0.T) - pin.log3(Rm @ R0.T)) / (2 * eps)]
    assert np.abs(fd - J @ V).max() < 1e-8 * np.abs(fd).max()


def test_motion_term_rows_are_chase_velocities_scaled_by_the_frobenius_norm_and_weights():
    """ArtiSynth MotionTargetTerm: v* = v_T + e_p/T; Hv = c W J H, vbar = c W (v* − J v0 + J H e_ref),
    c = 1/‖J H‖_F; world and source-local pose errors."""
    mb = _two_body_table()
    kin = kinematics(mb, mb.model.createData(), mb.neutral())
    tA = TargetFrame("A", "A", mb.origin_ref[0], 2.0, sub_weights_for(("vx", "wx", "wy", "wz")))
    tB = TargetFrame("B", "B", mb.origin_ref[2], 0.5, ROT)
    ctl = TrackingController((tA, tB), 3, motion_weight=3.0)
    H = RNG.standard_normal((12, 3))
    v0 = RNG.standard_normal(12)
    e_ref = np.array([0.1, 0.2, 0.3])
    theta = np.array([0.0, 0.05, 0.0])
    poses = {"A": rotated_pose(np.eye(3), mb.origin_ref[0], theta, np.array([-0.015, 0.0, 0.1])),
             "B": TargetPose(pin.exp3(np.array([0.01, 0.0, 0.0])), np.zeros(3), np.r_[0, 0, 0, 0.2, 0, 0])}
    term = motion_term(ctl, mb, kin, np.zeros(12), v0, H, e_ref, poses, 0.01)
    ep_A = np.r_[poses["A"].p_WT - mb.origin_ref[0], theta]
    ep_B = np.r_[0, 0, 0, 0.01, 0, 0]
    v_star = np.r_[ep_A / 0.01, ep_B / 0.01 + np.r_[0, 0, 0, 0.2, 0, 0]]
    assert np.allclose(term.v_star, v_star, rtol=1e-12, atol=1e-12)
    c = 1.0 / np.linalg.norm(H)                       # J = I at the frame origins
    W = 3.0 * np.r_[2.0 * np.array([1, 0, 0, 1, 1, 1]), 0.5 * np.array([0, 0, 0, 1, 1, 1])]
    assert np.allclose(term.Hv, c * W[:, None] * H, rtol=1e-12, atol=1e-15)
    assert np.allclose(term.vbar, c * W * (v_star - v0 + H @ e_ref), rtol=1e-12, atol=1e-12)
    # source-local error (ArtiSynth calcPosError) against the world one for a turned source
    R_s = pin.exp3(np.array([0.0, 0.4, 0.0]))
    pose = TargetPose(pin.exp3(np.array([0.0, 0.5, 0.0])), np.array([0.01, 0.0, 0.0]))
    ew, el = pose_error(R_s, np.zeros(3), pose, "world"), pose_error(R_s, np.zeros(3), pose, "local")
    assert np.allclose(ew[3:], [0, 0.1, 0], atol=1e-12) and np.allclose(el[3:], [0, 0.1, 0], atol=1e-12)
    assert np.allclose(el[:3], R_s.T @ ew[:3], atol=1e-15)


def test_lumbar_targets_follow_the_segmental_rhythm():
    """Remus et al. 2023, Sect. 2.6/2.8: thorax frame (vx, ωx, ωy, ωz) at the centre of rotation, weight 15x the
    vertebral frames L2–L5 (rotations only); vertebra Lk turns by the rhythm shares from Lk down to L5/S1."""
    r = SegmentalRhythm()
    assert r.fraction("L5") == pytest.approx(0.054) and r.fraction("L4") == pytest.approx(0.214)
    assert r.fraction("L2") == pytest.approx(0.766) and r.fraction("L1") == pytest.approx(1.0)
    with pytest.raises(ValueError):
        SegmentalRhythm((0.2, 0.2, 0.2, 0.2, 0.1))
    bodies = [mbm.Body(n, "dynamic", np.array([0.0, 0.0, z]), mass=1.0, com_ref=np.array([0.0, 0.0, z]),
                       inertia=np.eye(3) * 1e-3) for n, z in (("L5", 0.0), ("L4", 0.03), ("L3", 0.06), ("L2", 0.09),
                                                            ("L1", 0.12))]
    bodies.append(mbm.Body("thorax", "welded", np.array([0.0, 0.0, 0.12]), mass=30.0,
                           com_ref=np.array([0.0, 0.0, 0.3]), inertia=np.eye(3), parent="L1"))
    mb = mbm.build_multibody(bodies, gravity=np.zeros(3))
    lumbar = LumbarTargets()
    frames = lumbar.frames(mb)
    assert [f.name for f in frames] == ["thorax", "L2", "L3", "L4", "L5"]
    assert frames[0].components == ("vx", "wx", "wy", "wz") and frames[1].components == ("wx", "wy", "wz")
    assert frames[0].weight == pytest.approx(15 * frames[1].weight)
    kin = kinematics(mb, mb.model.createData(), mb.neutral())
    ref = reference_poses(mb, kin, frames)
    theta = np.radians([0.0, 30.0, 0.0])
    poses = lumbar.poses(frames, ref, theta)
    assert np.allclose(poses["thorax"].p_WT, [-0.015, 0.0, 0.1])       # the origin is the centre of rotation
    assert np.allclose(pin.log3(poses["thorax"].R_WT), theta)
    assert np.allclose(pin.log3(poses["L4"].R_WT), 0.214 * theta)


def _plant_run(ctl, model, theta_y, n_steps, h=0.01):
    ws = solver.new_workspace(model)
    st = solver.initial_state(model)
    cs = new_controller_state(ctl)
    opts = solver.SolverOptions(tol_force_N=1e-10)
    pose = {"B": rotated_pose(np.eye(3), np.zeros(3), np.array([0.0, theta_y, 0.0]))}
    hist = []
    for _ in range(n_steps):
        e, rec = control_step(ctl, model, ws, st, LoadCase(), StepInputs(h=h, time=st.time), pose, cs, opts)
        st, info = solver.implicit_step(model, ws, st, LoadCase(), StepInputs(h=h, time=st.time, excitations=e),
                                        opts)
        assert info.converged and rec["qp_status"] == "solved"
        # the plant is linear in e: the controller's prediction is the step's velocity
        assert np.abs(rec["v_pred"] - st.V).max() < 1e-9
        R = kinematics(model.mb, ws.data, st.q).R_WB[0]
        hist.append((e.copy(), pin.log3(R), rec))
    return hist


def _steady_excitation(p: Plant, theta, l2_weight, h=0.01, T=0.01):
    """Hand-computed steady state of the closed loop with the rotational plant (target weight 1).
    Backward Euler on I ω̇ = −k θ + M0 e0 − M1 e1 − c ω gives ∂ω₁/∂e0 = h0 = M0/(I/h + k h + c), ∂ω₁/∂e1 =
    −ρ h0, ρ = M1/M0; normalisation c_n² = 1/(h0²(1 + ρ²)). At rest in balance (k θ_s = M0 e_s) linearised at
    e_s, the QP gradient in e0 is −c_n² h0 v* + s_r e0 = 0 with v* = (θ* − θ_s)/T, s_r = w_r/2, and the
    antagonist sits on its bound e1 = 0. So e_s = A (θ* − M0 e_s/k), A = 1/(s_r h0 (1 + ρ²) T)."""
    h0 = p.M0 / (p.inertia_y / h + p.k_rot * h + p.damping_rot)
    rho = p.M1 / p.M0
    A = 1.0 / (0.5 * l2_weight * h0 * (1 + rho ** 2) * T)
    e_s = A * theta / (1 + A * p.M0 / p.k_rot)
    return e_s, p.M0 * e_s / p.k_rot


@pytest.mark.parametrize("l2_weight", [0.667, 1e-3])
def test_closed_loop_reaches_the_hand_computed_steady_state(l2_weight):
    """The controller drives a one-DoF rotational plant (agonist +M0 e0, antagonist −M1 e1, rotational
    spring k) toward a 0.1 rad target; the steady excitation and rotation equal the hand-computed balance
    of tracking and regularisation (_steady_excitation), the antagonist stays silent, and the static moment
    balance k θ = M0 e0 − M1 e1 holds. With a small L2 weight the target is reached: e0 → k θ*/M0."""
    p = Plant()
    model = rotational_plant(p)
    ctl = TrackingController((TargetFrame("B", "B", np.zeros(3), 1.0, ROT),), 2, l2_weight=l2_weight)
    hist = _plant_run(ctl, model, 0.1, 80)
    e, th, rec = hist[-1]
    e_s, th_s = _steady_excitation(p, 0.1, l2_weight)
    assert e[0] == pytest.approx(e_s, rel=1e-7) and abs(e[1]) < 1e-9
    assert th[1] == pytest.approx(th_s, rel=1e-7) and np.abs(th[[0, 2]]).max() < 1e-12
    assert p.k_rot * th[1] == pytest.approx(p.M0 * e[0] - p.M1 * e[1], rel=1e-7)
    if l2_weight < 0.01:
        assert e[0] == pytest.approx(p.k_rot * 0.1 / p.M0, rel=2e-3)
        assert abs(th[1] - 0.1) < 2e-4
    # negative target: the antagonist takes over
    e_neg = _plant_run(ctl, model, -0.1, 80)[-1][0]
    assert abs(e_neg[0]) < 1e-9 and e_neg[1] > 0.1


def test_bounds_regularisation_and_damping():
    """A target beyond reach saturates the agonist at its upper bound and never leaves [0, 1]; a larger L2
    weight gives smaller excitations; a damping term limits the change of the excitations per step."""
    p = Plant()
    model = rotational_plant(p)
    base = TrackingController((TargetFrame("B", "B", np.zeros(3), 1.0, ROT),), 2, l2_weight=1e-3)
    far = _plant_run(base, model, 1.0, 80)                    # needs e0 = 2.5 > 1
    E = np.array([x[0] for x in far])
    assert E.min() >= 0.0 and E.max() <= 1.0
    assert E[-1, 0] == pytest.approx(1.0, abs=1e-9)
    assert far[-1][1][1] == pytest.approx(p.M0 / p.k_rot, rel=1e-3)   # parked at the moment of full excitation
    # regularisation: first-step excitations shrink monotonically with the L2 weight
    first = [np.linalg.norm(_plant_run(dataclasses.replace(base, l2_weight=w), model, 0.1, 1)[0][0])
             for w in (1e-3, 0.667, 6.67)]
    assert first[0] > first[1] > first[2] > 0
    # damping: with the 1/h² factor kept, the change per step is smaller than without the term
    ctl0 = dataclasses.replace(base, l2_weight=0.667, damping_weight=0.0)
    ctld = dataclasses.replace(ctl0, damping_weight=0.3e-4, damping_h2=True)
    d0 = np.diff(np.array([x[0] for x in _plant_run(ctl0, model, 0.1, 10)]), axis=0, prepend=0)
    dd = np.diff(np.array([x[0] for x in _plant_run(ctld, model, 0.1, 10)]), axis=0, prepend=0)
    # first step from rest (e_prev = 0, antagonist on its bound): e0 = g/(a + s_r) without and g/(a + s_r + s_d)
    # with damping, a = c_n² h0² = 1/(1 + ρ²) the normalised motion curvature, s_r = w_r/2, s_d = w_d/(2h²)
    a = 1.0 / (1.0 + (p.M1 / p.M0) ** 2)
    sr, sd = 0.667 / 2, 0.3e-4 / 2 / 0.01 ** 2
    assert dd[0, 0] / d0[0, 0] == pytest.approx((a + sr) / (a + sr + sd), rel=1e-9)
    assert np.abs(dd).max() < np.abs(d0).max()


def test_angle_trajectory_and_input_checks():
    """θ(t) is piecewise linear and constant beyond its ends; a target on a fixed body, wrong bound sizes and
    unknown options are refused."""
    traj = AngleTrajectory(np.array([0.0, 1.0]), np.radians([[0.0, 0.0, 0.0], [0.0, 30.0, 0.0]]))
    assert np.allclose(traj(0.25), np.radians([0.0, 7.5, 0.0])) and np.allclose(traj(2.0), np.radians([0, 30, 0]))
    model = rotational_plant()
    kin = kinematics(model.mb, model.mb.model.createData(), model.mb.neutral())
    with pytest.raises(ValueError, match="fixed"):
        source_jacobian(model.mb, kin, TargetFrame("G", "G", np.zeros(3)))
    with pytest.raises(ValueError):
        TrackingController((_dummy_target(),), 2, lower=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        TrackingController((_dummy_target(),), 2, frame_error="body")
