"""Validation load cases of the active model under the tracking controller (Remus et al. 2023, Sect. 2.9, Table 4).

**Load cases** (:class:`LoadCaseSpec`, ``data/load_cases.csv``): a sagittal thorax target rotation α_y*
(−10° … +30°, + = flexion) and optionally a vertical external load F_Load whose horizontal distance from the
origin in the posture's static state is l_Load (Table 4: "l_Load is specified for the given posture in the
respective static state"). The load moves with the shoulders (Sect. 2.9); dead-weight displacements of the
arms are neglected. Each case is run with and without the transversus abdominis; that variant is a property
of the model, not of the case.

**Procedure** (:class:`Procedure`, Sect. 2.9): start from the neutral reference state (no gravity, no external
load, resting muscle tone); ramp gravity 0 → 9.81 m/s²; settle by a thorax target rotation of +2° and back;
move the target frames steadily to α_y*; optionally ramp F_Load by a smoothstep; continue until the whole
model is static (:class:`EquilibriumDetector`). Backward Euler with h ≤ 0.01 s; per step the tracking
controller (:mod:`sim.control.tracking`) chooses the excitations, the model is advanced with them held
constant, and the wrap paths are re-solved (ArtiSynth MultiPointSpring.postadvance).

**The load** is a world-fixed vertical force −F_Load e_z at a point fixed on the thorax
(:class:`sim.forces.loads.PointLoad` through ``LoadCase(point_forces=...)``: its point is body-fixed, so it
rides with the thorax, and its force is world-fixed, so it stays vertical). The point is placed when the load
ramp starts, from the thorax pose reached then: at the height and lateral position of the shoulder point
(mid-point of the humeral heads, the origins of the humerus bodies, which are welded to the thorax), moved
horizontally (world x) so that its distance from the origin is l_Load. This is a choice: the paper gives
l_Load for the static posture, not the attachment.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.core.tables import Column, TableSchema, read_table
from sim.bodies.multibody import kinematics
from sim.control.targets import AngleTrajectory, LumbarTargets, reference_poses
from sim.control.tracking import (ControllerState, TrackingController, control_step, new_controller_state,
                                  tracking_errors)
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, PointForce
from sim.model.active import update_wrapping
from sim.solver.newton import SolverOptions, State, StepFailed, Workspace, implicit_step, response_start

log = logging.getLogger(__name__)

#: ``data/load_cases.csv`` (Remus et al. 2023, Table 4); lever_arm_m empty for a case without load
LOAD_CASE_SCHEMA = TableSchema("load case table", (
    Column("name", unique=True),
    Column("thorax_flexion_deg", "float", min=-90.0, max=90.0, unit="deg"),
    Column("load_N", "float", min=0.0, unit="N"),
    Column("lever_arm_m", "float", min=0.0, max=2.0, required=False, unit="m"),
    Column("source"),
))


# ------------------------------------------------------------------------------------------------ cases
@dataclass(frozen=True)
class LoadCaseSpec:
    """One load case (SI): thorax target rotation α_y* [rad] (+ flexion), vertical load F_Load [N] and its
    horizontal distance from the origin in the static posture l_Load [m] (NaN without a load)."""

    name: str
    thorax_target_rad: float
    load_N: float = 0.0
    lever_arm_m: float = float("nan")
    source: str = ""

    def __post_init__(self):
        if not math.isfinite(self.thorax_target_rad):
            raise ValueError(f"load case {self.name}: thorax target must be finite")
        if not (self.load_N >= 0 and math.isfinite(self.load_N)):
            raise ValueError(f"load case {self.name}: load_N = {self.load_N}, expected a finite value >= 0")
        if self.load_N > 0 and not (self.lever_arm_m >= 0 and math.isfinite(self.lever_arm_m)):
            raise ValueError(f"load case {self.name}: a load needs a lever arm >= 0, got {self.lever_arm_m}")

    @property
    def loaded(self) -> bool:
        return self.load_N > 0

    @property
    def thorax_target_deg(self) -> float:
        return math.degrees(self.thorax_target_rad)


def read_load_cases(path: str | Path) -> tuple[LoadCaseSpec, ...]:
    """The load cases of ``data/load_cases.csv`` (columns name, thorax_flexion_deg, load_N, lever_arm_m,
    source); a load > 0 needs a lever arm, a case without load must leave the lever arm empty."""
    table = read_table(path, LOAD_CASE_SCHEMA)
    out = []
    for line, r in table:
        F, l = float(r["load_N"]), float(r["lever_arm_m"])
        if F > 0 and math.isnan(l):
            raise LSSInputError(path, f"load case {r['name']}: load {F} N without a lever arm", line=line,
                                location="column lever_arm_m", expected="the lever arm in m for a load > 0")
        if F == 0 and not math.isnan(l):
            raise LSSInputError(path, f"load case {r['name']}: lever arm {l} m without a load", line=line,
                                location="column lever_arm_m", expected="an empty cell when load_N is 0")
        out.append(LoadCaseSpec(str(r["name"]), math.radians(float(r["thorax_flexion_deg"])), F, l, str(r["source"])))
    return tuple(out)


# ------------------------------------------------------------------------------------------- procedure
@dataclass(frozen=True)
class Procedure:
    """Time course and stopping rule of a load-case run (SI). From the paper (Remus et al. 2023, Sect. 2.9):
    h = 0.01 s (maximum step), the +2° settling rotation, a steady posture ramp, a smoothstep load ramp and
    the end at a static state. Choices (the paper gives no values): all durations, the tolerances of the
    equilibrium test, the maximum time and the minimum retry step."""

    h: float = 0.01                    # step [s] (paper: maximum step 0.01 s)
    h_min: float = 0.01 / 16           # smallest retry step [s] (choice: four halvings)
    max_iterations: int = 8            # Newton iterations of one step (choice)
    gravity_ramp_s: float = 0.1        # linear gravity ramp 0 -> 1 (choice)
    settle_deg: float = 2.0            # settling target rotation (paper: 2°); an edge value in degrees
    settle_up_s: float = 0.5           # target 0 -> +2° (choice)
    settle_down_s: float = 0.5         # +2° -> 0 (choice)
    settle_hold_s: float = 0.5         # hold upright after settling (choice)
    posture_ramp_s: float = 1.0        # steady (linear) target motion 0 -> α_y* (choice)
    posture_hold_s: float = 0.5        # hold α_y* before the load ramp (choice)
    load_ramp_s: float = 1.0           # smoothstep 0 -> F_Load (choice)
    v_tol_m_s: float = 1.0e-3          # equilibrium: max body-origin speed below this (choice)
    error_tol_rad: float = math.radians(0.01)   # equilibrium: thorax error change over the window (choice)
    window_s: float = 0.2              # equilibrium window (choice)
    max_extra_s: float = 10.0          # stop as failed if not static this long after the schedule ends (choice)

    def __post_init__(self):
        if not 0 < self.h <= 0.01:
            raise ValueError(f"procedure: h = {self.h} s, expected 0 < h <= 0.01 s")
        if not 0 < self.h_min <= self.h:
            raise ValueError(f"procedure: h_min = {self.h_min} s, expected 0 < h_min <= h")
        durations = (self.gravity_ramp_s, self.settle_up_s, self.settle_down_s, self.settle_hold_s,
                     self.posture_ramp_s, self.posture_hold_s, self.load_ramp_s)
        if min(durations) < 0 or self.max_extra_s <= 0 or self.window_s <= 0:
            raise ValueError("procedure: durations >= 0, window and maximum extra time > 0 expected")
        if self.v_tol_m_s <= 0 or self.error_tol_rad <= 0 or self.max_iterations < 1:
            raise ValueError("procedure: tolerances > 0 and max_iterations >= 1 expected")

    @property
    def phases(self) -> tuple[tuple[str, float, float], ...]:
        """(name, start, end) [s] relative to the start of the run."""
        names = ("gravity", "settle_up", "settle_down", "settle_hold", "posture", "posture_hold", "load")
        d = (self.gravity_ramp_s, self.settle_up_s, self.settle_down_s, self.settle_hold_s,
             self.posture_ramp_s, self.posture_hold_s, self.load_ramp_s)
        t = np.concatenate([[0.0], np.cumsum(d)])
        return tuple((n, float(a), float(b)) for n, a, b in zip(names, t[:-1], t[1:]))

    @property
    def schedule_end_s(self) -> float:
        return self.phases[-1][2]

    @property
    def load_start_s(self) -> float:
        return self.phases[-1][1]

    @property
    def max_time_s(self) -> float:
        return self.schedule_end_s + self.max_extra_s


def smoothstep(x: float) -> float:
    """3x² − 2x³ on [0, 1], 0 below and 1 above (zero slope at both ends)."""
    s = min(1.0, max(0.0, float(x)))
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True, eq=False)
class TargetSchedule:
    """Inputs of a load-case run as functions of the time since the start of the run t [s]: the thorax target
    rotation vector θ(t) [rad], the gravity scale and the load factor λ(t) (F = λ F_Load)."""

    spec: LoadCaseSpec
    procedure: Procedure
    theta: AngleTrajectory

    def gravity_scale(self, t: float) -> float:
        T = self.procedure.gravity_ramp_s
        return 1.0 if T == 0 else float(min(1.0, max(0.0, t / T)))

    def load_factor(self, t: float) -> float:
        if not self.spec.loaded:
            return 0.0
        p = self.procedure
        if p.load_ramp_s == 0:
            return 1.0 if t >= p.load_start_s else 0.0
        return smoothstep((t - p.load_start_s) / p.load_ramp_s)

    def phase(self, t: float) -> str:
        for name, a, b in self.procedure.phases:
            if t <= b and b > a:
                return name
        return "equilibrium"

    def __call__(self, t: float) -> tuple[np.ndarray, float, float]:
        """(θ (3,) [rad], gravity scale, load factor) at t."""
        return self.theta(t), self.gravity_scale(t), self.load_factor(t)


def target_schedule(spec: LoadCaseSpec, procedure: Procedure) -> TargetSchedule:
    """Piecewise schedule (module docstring): target 0 during the gravity ramp, +2° and back (linear), hold,
    linear ramp to α_y*, hold; the load factor 0 until the load ramp, then a smoothstep to 1."""
    ph = {n: (a, b) for n, a, b in procedure.phases}
    a2 = math.radians(procedure.settle_deg)
    knots = [(0.0, 0.0), (ph["gravity"][1], 0.0), (ph["settle_up"][1], a2), (ph["settle_down"][1], 0.0),
             (ph["settle_hold"][1], 0.0), (ph["posture"][1], spec.thorax_target_rad),
             (ph["load"][1], spec.thorax_target_rad)]
    t, a = [], []
    for tk, ak in knots:              # zero-length phases collapse onto one knot (the later value wins)
        if t and tk <= t[-1]:
            a[-1] = ak
            continue
        t.append(tk)
        a.append(ak)
    if len(t) == 1:
        t.append(t[0] + 1.0)
        a.append(a[0])
    th = np.zeros((len(t), 3))
    th[:, 1] = a
    return TargetSchedule(spec, procedure, AngleTrajectory(np.asarray(t), th))


#: phases before the posture change: their last state is the upright reference α_y = 0 (Sect. 2.9)
UPRIGHT_PHASES = ("gravity", "settle_up", "settle_down", "settle_hold")


# ----------------------------------------------------------------------------------------- equilibrium
@dataclass(frozen=True)
class EquilibriumDetector:
    """Static state: over the trailing window (all of it after ``t_from``) the maximum body-origin speed stays
    below ``v_tol_m_s`` and the thorax tracking error changes by less than ``error_tol_rad`` (max − min)."""

    v_tol_m_s: float
    error_tol_rad: float
    window_s: float

    @classmethod
    def from_procedure(cls, p: Procedure) -> "EquilibriumDetector":
        return cls(p.v_tol_m_s, p.error_tol_rad, p.window_s)

    def settled(self, rows: Sequence[dict], t_from: float = 0.0) -> bool:
        """``rows``: per-step records with ``time_s``, ``max_speed_m_s`` and ``thorax_error_rad``."""
        if not rows:
            return False
        t_end = float(rows[-1]["time_s"])
        t0 = t_end - self.window_s
        if t0 < t_from - 1e-12:
            return False
        win = [r for r in rows if float(r["time_s"]) >= t0 - 1e-12]
        # the window must be covered: a step ending at or before t0 must exist (or the window starts at t_from)
        if len(win) < 2 or (len(win) == len(rows) and float(rows[0]["time_s"]) > t0 + 1e-12):
            return False
        v = np.array([float(r["max_speed_m_s"]) for r in win])
        e = np.array([float(r["thorax_error_rad"]) for r in win])
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(e))):
            return False
        return bool(v.max() < self.v_tol_m_s and (e.max() - e.min()) < self.error_tol_rad)


# ------------------------------------------------------------------------------------------------- run
@dataclass
class LoadCaseRecord:
    """Result of one load-case run: status "completed" (static state reached), "failed" with ``reason``
    (``step_failed``: a step did not converge down to h_min; ``not_static``: no static state before the
    maximum time) or "stopped" (the caller's ``stop`` rule ended it; ``reason`` is the rule's); the per-step rows
    and excitations, the last converged state and wrap state."""

    spec: LoadCaseSpec
    procedure: Procedure
    rows: list = field(default_factory=list)
    excitations: list = field(default_factory=list)
    state: State | None = None
    wrap: object = None
    status: str = "running"
    reason: str = ""
    message: str = ""
    load_point_W: np.ndarray | None = None      # world point of the load at the start of the load ramp [m]
    load_point_ref: np.ndarray | None = None    # its reference-configuration point on the thorax [m]
    upright: State | None = None                # the upright reference: the last state before the posture phase
    load_case: LoadCase = field(default_factory=LoadCase)   # the external load in effect at the last state
    geometry: object = None                     # the wrap-path geometry of the last state (None: the model's reference)
    wall_s: float = 0.0


def shoulder_point_ref(mb, bodies: tuple = ("humerus_l", "humerus_r")) -> np.ndarray:
    """Mid-point of the humeral heads (origins of the humerus bodies) at the reference [m]."""
    return np.mean([mb.origin_ref[mb.body_index(b)] for b in bodies], axis=0)


def load_point(mb, kin, body: str, shoulder_ref: np.ndarray, lever_arm_m: float,
               origin_x_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """World point at the current pose ``kin`` and its reference point on ``body``: the shoulder point moved along
    world x so that its horizontal distance (x) from the origin (world x = ``origin_x_m``) is ``lever_arm_m``
    (anterior)."""
    b = mb.body_index(body)
    R, p, o = kin.R_WB[b], kin.p_WB[b], mb.origin_ref[b]
    s_W = R @ (np.asarray(shoulder_ref, float) - o) + p
    P = s_W.copy()
    P[0] = float(origin_x_m) + lever_arm_m
    return P, o + R.T @ (P - p)


def thorax_error_rad(errors: dict, name: str) -> float:
    """Signed sagittal (y) tracking error α_y* − α_y of the thorax target [rad] (Remus et al. 2023, Eq. 4 unsigned)."""
    return float(errors[name]["rotation_rad"][1])


def _restore(cs: ControllerState, saved: tuple) -> None:
    cs.previous, cs.warm_x, cs.warm_y, n = saved
    del cs.records[n:]


def run_load_case(model, ws: Workspace, reference: State, spec: LoadCaseSpec, procedure: Procedure,
                  controller: TrackingController, opts: SolverOptions = SolverOptions(), progress=None, *,
                  targets: LumbarTargets = LumbarTargets(), shoulder_ref: np.ndarray | None = None,
                  wrapping: Callable = update_wrapping, observe: Callable | None = None,
                  schedule: TargetSchedule | None = None, load_builder: Callable | None = None,
                  stop: Callable | None = None) -> LoadCaseRecord:
    """One load case from the reference state (module docstring). ``model``: an
    :class:`sim.model.active.ActiveModel` (or any object with ``spine``, ``wrap0``, ``geometry0``, ``n_exciters``
    and a matching ``wrapping(model, kin, wrap) -> (wrap, geometry)``). ``controller.targets`` must be
    ``targets.frames(mb)`` (names used for the poses). A failed step (:class:`StepFailed` in the controller's
    response or in the step) is retried with h/2 down to ``procedure.h_min`` (the controller state restored
    before each retry); then the run stops with status "failed", keeping the rows and the last converged state.
    ``observe(model, ws, state, load, inputs, kin, assembly) -> dict``: extra per-step outputs (e.g. IDPs, IAP,
    muscle forces) merged into each row, evaluated at the converged end-of-step state with that step's inputs;
    ``assembly`` is the step's own assembly of that state (with its velocities), or None.
    ``schedule``: the inputs over time (default :func:`target_schedule` of ``spec`` and ``procedure``; any object
    with the :class:`TargetSchedule` methods ``__call__`` and ``phase``, its times those of ``procedure``).
    ``load_builder(mb, kin) -> (LoadCase, world point, reference point)``: the external load placed when the load
    ramp starts (default: the vertical load of ``spec`` at the shoulder height, :func:`load_point`).
    ``stop(rows) -> (reason, message) | None``: asked after every step (rows observed); a reason ends the run with
    status "stopped" (e.g. a calibration test that has already failed its criterion). Never raises on a failed
    step (an inverted element in the controller's response or the step is a failed step)."""
    t_wall = time.perf_counter()
    m = model.spine
    mb = m.mb
    if controller.n_exciters != model.n_exciters:
        raise ValueError(f"load case {spec.name}: controller has {controller.n_exciters} exciters, the model "
                         f"{model.n_exciters}")
    if spec.loaded and shoulder_ref is None and load_builder is None:
        shoulder_ref = shoulder_point_ref(mb)
    sched = target_schedule(spec, procedure) if schedule is None else schedule
    det = EquilibriumDetector.from_procedure(procedure)
    kin0 = kinematics(mb, ws.data, reference.q)
    refp = reference_poses(mb, kin0, controller.targets)
    th_name = targets.thorax_body
    if th_name not in [t.name for t in controller.targets]:
        raise ValueError(f"load case {spec.name}: the controller has no target {th_name!r} "
                         f"(targets {[t.name for t in controller.targets]})")
    cs = new_controller_state(controller)
    rec = LoadCaseRecord(spec, procedure, state=reference, wrap=model.wrap0, upright=reference)
    st, wrap, geom = reference, model.wrap0, model.geometry0
    t_start = reference.time
    load = LoadCase(name=spec.name)
    while True:
        t_rel = st.time - t_start
        if spec.loaded and rec.load_point_W is None and t_rel >= procedure.load_start_s - 1e-12:
            kin = kinematics(mb, ws.data, st.q)
            if load_builder is not None:
                load, rec.load_point_W, rec.load_point_ref = load_builder(mb, kin)
            else:
                rec.load_point_W, rec.load_point_ref = load_point(mb, kin, th_name, shoulder_ref, spec.lever_arm_m)
                load = LoadCase(name=spec.name, point_forces=(PointForce(th_name, tuple(rec.load_point_ref),
                                                                         (0.0, 0.0, -spec.load_N)),))
        if t_rel >= procedure.max_time_s - 1e-9:
            rec.status, rec.reason = "failed", "not_static"
            rec.message = f"no static state within {procedure.max_time_s:g} s"
            break
        h = procedure.h
        done = None
        while done is None:
            t1 = st.time + h
            theta, g, lam = sched(t1 - t_start)
            poses = targets.poses(controller.targets, refp, theta)
            inputs = StepInputs(load_factor=lam, time=st.time, h=h, excitations=np.asarray(cs.previous, float),
                                gravity_scale=g, paths=geom)
            saved = (cs.previous.copy(), None if cs.warm_x is None else cs.warm_x.copy(),
                     None if cs.warm_y is None else np.array(cs.warm_y), len(cs.records))
            ts = time.perf_counter()
            try:
                e, crec = control_step(controller, m, ws, st, load, inputs, poses, cs, opts, procedure.max_iterations)
                new, info = implicit_step(m, ws, st, load, dataclasses.replace(inputs, excitations=e), opts,
                                          max_iterations=procedure.max_iterations, max_cutbacks=0,
                                          start=response_start(m, ws, crec["response"], e))
                done = (new, info, e, crec, theta, g, lam, poses, time.perf_counter() - ts)
            except StepFailed as exc:
                _restore(cs, saved)
                if h / 2 < procedure.h_min * (1 - 1e-12):
                    rec.status, rec.reason = "failed", "step_failed"
                    rec.message = f"step at t = {st.time:.6g} s failed down to h = {h:g} s: {exc}"
                    log.error("load case %s stopped: %s", spec.name, rec.message)
                    break
                h = h / 2
        if done is None:
            break
        new, info, e, crec, theta, g, lam, poses, step_s = done
        kin = kinematics(mb, ws.data, new.q)
        err = tracking_errors(controller, mb, kin, poses)
        wrap, geom = wrapping(model, kin, wrap)
        V = new.V.reshape(-1, 6)
        rec.rows.append({"time_s": new.time, "h_s": h, "phase": sched.phase(new.time - t_start),
                         "gravity_scale": g, "load_factor": lam, "load_N": lam * spec.load_N,
                         "thorax_target_rad": float(theta[1]), "thorax_error_rad": thorax_error_rad(err, th_name),
                         "thorax_error_angle_rad": float(err[th_name]["angle_rad"]),
                         "max_speed_m_s": float(np.linalg.norm(V[:, :3], axis=1).max()) if V.size else 0.0,
                         "fastest_body": mb.dynamic[int(np.argmax(np.linalg.norm(V[:, :3], axis=1)))] if V.size else "",
                         "max_angular_speed_rad_s": float(np.linalg.norm(V[:, 3:], axis=1).max()) if V.size else 0.0,
                         "iterations": info.iterations, "response_iterations": crec["response_iterations"],
                         "qp_status": crec["qp_status"], "qp_s": crec["qp_s"],
                         "excitation_max": float(np.max(e)), "step_s": step_s})
        if observe is not None:
            rec.rows[-1].update(observe(model, ws, new, load, dataclasses.replace(inputs, time=new.time,
                                                                                excitations=e), kin, info.assembly))
        rec.excitations.append(np.asarray(e, float).copy())
        if rec.rows[-1]["phase"] in UPRIGHT_PHASES:
            rec.upright = new
        st = new
        rec.state, rec.wrap, rec.geometry, rec.load_case = st, wrap, geom, load
        if progress is not None:
            progress(st.time)
        halt = stop(rec.rows) if stop is not None else None
        if halt:
            rec.status, (rec.reason, rec.message) = "stopped", halt
            log.info("load case %s stopped at t = %.4g s: %s", spec.name, st.time, rec.message)
            break
        if st.time - t_start >= procedure.schedule_end_s - 1e-9 and det.settled(rec.rows, t_start + procedure.schedule_end_s):
            rec.status = "completed"
            break
    rec.wall_s = time.perf_counter() - t_wall
    return rec
