"""The two model calibrations of Remus et al. 2023: the maximum specific muscle tension K (Sect. 2.7) and the
segmental rotation contributions of the vertebral target frames, the "rhythm" (Sect. 2.8). Both are run as
load cases of :mod:`sim.studies.load_cases` (tracking controller, step retries, equilibrium test) with their
own schedule and load; the records and the selection rules are plain data and pure functions.

**K test** (Sect. 2.7). Gravity is off throughout ("to mimic the upper body lying on its side"); the thorax
target moves steadily from upright to α_y* (−10° extension, +10° flexion), is held, then a force at T7 is ramped
up (smoothstep, as the load-case load) to 700 N (extension test) or 870 N (flexion test), "equivalent" to the
maximum isometric back-extension torques of Daggfeldt and Thorstensson (2003) about L5/S1. The force rotates with
the thorax and always acts perpendicularly on it (:class:`ThoraxForce`: a body-fixed direction, the thorax's
anterior axis at the upright reference, :class:`sim.forces.loads.BodyPointLoad`), so it loads the trunk into
flexion and the back extensors hold it. Its point (a choice; the paper says "at T7"): the T7 vertebral-body
centroid of the substitute thorax (the ``thoracic7`` mesh of Christophy et al. 2012 through the registration's
substitute-thorax transform, as the COM_UB trunk slices). Recorded per step: the tracking error
Δα_y = |α_y* − α_y| (Eq. 4), the force and its moment about the L5/S1 disc centre (+ flexion); per run: the
largest Δα_y from the start of the load ramp to the end, whether an activation group saturated (excitation at
its upper bound, :data:`SATURATION` by default), the moment the model holds at Δα_y = 1.0° (the moment where
Δα_y first exceeds the limit on the ramp, interpolated between the steps; if it never does, the final moment,
flagged as a lower bound), and the outputs of the final state (:mod:`sim.studies.run_outputs`: IDPs, IAP,
muscle forces).

**K selection** (:func:`select_k`): a K qualifies if both tests completed (static end), with Δα_y ≤ 1.0°
throughout the load ramp and hold, and no activation group fully activated. One qualifying value is selected;
of several, the one whose L4/5 IDP in the flexion test differs least from that of the next larger qualifying
value (the largest qualifying value has no next one and is chosen only if it qualifies alone); a tie within
``tie_tolerance_Pa`` goes to the smaller K. If no value qualifies: the largest tested K, flagged
``qualified = False`` (it has the most muscle reserve; the outcome is reported, not hidden).

**IAP activation** (Sect. 2.7, last paragraph): the excitation of the abdominal groups on AP_IAP (EO, IO and TA
if present, both sides) at which the IAP reaches its maximum (the 200 mmHg cap) in upright posture
(:func:`iap_max_activation`): the posture held at the model's upright reference state (all bodies but the
quasi-massless AP_IAP fixed there, a choice), AP_IAP in static equilibrium between the muscles and the
FrameSpring, the uncapped pressure s(a) = p_0 + F_AP / (c_w π d_AC h_AC) swept over the excitation a and the
crossing s(a*) = p_max bisected.

**Rhythm test** (Sect. 2.8). A load case without load at the thorax tilt α_y* (−10°, +15°, +30°) with the
rhythm's vertebral targets; the upright posture is the run's last state before the posture change
(``LoadCaseRecord.upright``; Sect. 2.9: the settled upright posture defines α_y = 0). Recorded: the intervertebral flexion rotations (IVRs) of L2/3 … L5/S1
from the upright to the final static state against the target-frame rotations share_k · α_y*, their deviation in
percent of |α_y*| (percentage points of the segmental contribution), its RMS over the four levels; the L4/5 IDP
change from upright.

**Rhythm selection** (:func:`select_rhythm`): among the rhythms whose runs all completed and whose L4/5 IDP
changes agree with Wilke et al. (2001) (:func:`idp_trend_agrees`: the L4/5 IDP rises with flexion, about
linearly: 0.50 MPa standing, 1.08 MPa at 36° flexion; and extension raises it less than flexion: at most
0.60 MPa at 20° extension), the one with the smallest RMS deviation over all tilts and levels; a tie within
``tie_tolerance_pct`` goes to the rhythm listed first. If none agrees: the smallest RMS among the completed
rhythms, flagged ``qualified = False``; if no rhythm completed: no selection (``selected`` None).
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from preprocessing.core.errors import LSSInputError, read_text
from sim.bodies.multibody import apply_increment, kinematics
from sim.control.targets import RHYTHM_LEVELS, LumbarTargets, SegmentalRhythm
from sim.control.tracking import TrackingController
from sim.forces.elements import Context, StepInputs
from sim.forces.iap import MMHG_PA
from sim.forces.loads import LoadCase, PointForce, point_force_element
from sim.model.active import IAP_GROUPS
from sim.solver.newton import L_REF, SolverOptions, State, Workspace
from sim.studies.load_cases import (UPRIGHT_PHASES, LoadCaseRecord, LoadCaseSpec, Procedure, TargetSchedule,
                                    run_load_case, target_schedule)
from sim.studies.run_outputs import RunProbe

#: excitation at or above which an activation group counts as fully activated (upper bound 1, a tolerance for
#: the QP solution; a choice)
SATURATION = 0.999
#: Δα_y limit of the K calibration (Remus et al. 2023 Sect. 2.7) [deg]; an edge value in degrees
TRACKING_LIMIT_DEG = 1.0
#: the levels whose IVRs the rhythm calibration evaluates (Remus et al. 2023 Sect. 2.8: L2-S1)
EVALUATED_LEVELS = ("L23", "L34", "L45", "L51")
#: the L5/S1 level (moments of the K test about its disc centre)
L5S1 = "L51"


# ================================================================================================ K test
@dataclass(frozen=True)
class KTest:
    """One K test (SI): thorax target α_y* [rad] (+ flexion) and the force at T7 at the end of its ramp [N]."""

    name: str
    thorax_target_rad: float
    force_N: float

    def __post_init__(self):
        if not (math.isfinite(self.thorax_target_rad) and self.force_N > 0 and math.isfinite(self.force_N)):
            raise ValueError(f"K test {self.name}: finite target and a force > 0 expected")

    @property
    def thorax_target_deg(self) -> float:
        return math.degrees(self.thorax_target_rad)


#: Remus et al. 2023 Sect. 2.7: 700 N at −10° (extension), 870 N at +10° (flexion)
K_TESTS = (KTest("extension", math.radians(-10.0), 700.0), KTest("flexion", math.radians(10.0), 870.0))


@dataclass(frozen=True)
class ThoraxForce:
    """A force of fixed magnitude at a thorax point whose direction is fixed in the thorax frame (world direction
    ``direction_ref`` at the reference, where body frames are world-aligned)."""

    point_ref: tuple                 # world point at the reference [m]
    direction_ref: tuple = (1.0, 0.0, 0.0)   # unit; default the thorax's anterior axis at the upright reference
    body: str = "thorax"

    def __post_init__(self):
        d = np.asarray(self.direction_ref, float)
        if d.shape != (3,) or abs(np.linalg.norm(d) - 1.0) > 1e-9:
            raise ValueError(f"thorax force: unit direction expected, got {self.direction_ref}")
        if np.asarray(self.point_ref, float).shape != (3,):
            raise ValueError("thorax force: a 3-vector point expected")

    def load_case(self, name: str, force_N: float) -> LoadCase:
        return LoadCase(name=name, point_forces=(PointForce(self.body, tuple(float(x) for x in self.point_ref),
                                                            tuple(force_N * np.asarray(self.direction_ref, float)),
                                                            frame="body"),))

    def builder(self, name: str, force_N: float) -> Callable:
        """``load_builder`` of :func:`run_load_case`: the load case and the force point (world, reference)."""
        def build(mb, kin):
            b = mb.body_index(self.body)
            p = np.asarray(self.point_ref, float)
            x = kin.p_WB[b] + kin.R_WB[b] @ (p - mb.origin_ref[b])
            return self.load_case(name, force_N), x, p.copy()
        return build


def load_moment(mb, kin, load: LoadCase, load_factor: float, centre) -> np.ndarray:
    """Moment [N m] of the point forces of ``load`` (at λ) about the world point ``centre`` (+y = flexion)."""
    M = np.zeros(3)
    for pf in load.point_forces:
        el = point_force_element(mb, pf)
        b = el.body
        x = kin.p_WB[b] + kin.R_WB[b] @ (np.asarray(pf.point_ref, float) - mb.origin_ref[b])
        f = load_factor * (kin.R_WB[b] @ np.asarray(pf.force, float) if pf.frame == "body" else np.asarray(pf.force, float))
        M += np.cross(x - np.asarray(centre, float), f)
    return M


@dataclass(frozen=True, eq=False)
class GravityOffSchedule:
    """A load-case schedule with the gravity scale 0 throughout (same targets, load factor and phases)."""

    base: TargetSchedule

    def __call__(self, t: float) -> tuple[np.ndarray, float, float]:
        theta, _, lam = self.base(t)
        return theta, 0.0, lam

    def phase(self, t: float) -> str:
        return self.base.phase(t)


def k_test_spec(test: KTest) -> LoadCaseSpec:
    """The test as a load case (the lever arm is unused: the load builder places the force)."""
    return LoadCaseSpec(f"K_{test.name}", test.thorax_target_rad, test.force_N, 0.0, "Remus et al. 2023 Sect. 2.7")


def k_test_procedure(base: Procedure = Procedure(), posture_ramp_s: float = 1.0, posture_hold_s: float = 0.5,
                     load_ramp_s: float = 2.0, max_extra_s: float = 3.0) -> Procedure:
    """The K-test time course: ``base`` (step, retries, equilibrium test) without gravity ramp and settling (gravity
    is off), with the target ramp, hold, force ramp and the time allowed to become static (durations: choices)."""
    return dataclasses.replace(base, gravity_ramp_s=0.0, settle_up_s=0.0, settle_down_s=0.0, settle_hold_s=0.0,
                               posture_ramp_s=posture_ramp_s, posture_hold_s=posture_hold_s, load_ramp_s=load_ramp_s,
                               max_extra_s=max_extra_s)


def k_test_schedule(test: KTest, procedure: Procedure) -> GravityOffSchedule:
    return GravityOffSchedule(target_schedule(k_test_spec(test), procedure))


@dataclass
class KTestRecord:
    """A K test: the load-case record and the per-run results (SI; angles in rad)."""

    K_N_per_cm2: float
    test: KTest
    run: LoadCaseRecord
    exciters: tuple
    t0: float = 0.0                                  # start time of the run (the reference state) [s]
    final: dict = field(default_factory=dict)       # outputs of the final state (final_outputs)

    def summary(self, limit_deg: float = TRACKING_LIMIT_DEG, saturation: float = SATURATION) -> dict:
        """One row: status, Δα_y at the load start, at the end and its maximum over the load ramp and hold [deg],
        saturation, final force and moment, the moment held at Δα_y = ``limit_deg``, L4/5 IDP, IAP."""
        rows = self.run.rows
        p = self.run.procedure
        t0 = self.t0
        ramp = [r for r in rows if r["time_s"] - t0 >= p.load_start_s - 1e-9]
        e = np.array(self.run.excitations) if self.run.excitations else np.zeros((0, len(self.exciters)))
        emax = e.max(axis=0) if len(e) else np.zeros(len(self.exciters))
        sat = [n for n, v in zip(self.exciters, emax) if v >= saturation]
        held, reached = moment_at_limit(rows, p.load_start_s, t0, math.radians(limit_deg))
        da = [abs(r["thorax_error_rad"]) for r in ramp]
        out = {"K_N_per_cm2": self.K_N_per_cm2, "test": self.test.name, "thorax_target_deg": self.test.thorax_target_deg,
               "force_N": self.test.force_N, "status": self.run.status, "reason": self.run.reason,
               "steps": len(rows), "simulated_s": (rows[-1]["time_s"] - t0) if rows else 0.0,
               "wall_s": self.run.wall_s,
               "delta_alpha_load_start_deg": math.degrees(da[0]) if da else math.nan,
               "delta_alpha_final_deg": math.degrees(abs(rows[-1]["thorax_error_rad"])) if rows else math.nan,
               "delta_alpha_max_deg": math.degrees(max(da)) if da else math.nan,
               "load_final_N": rows[-1]["load_N"] if rows else 0.0,
               "moment_final_Nm": rows[-1].get("moment_L5S1_Nm", math.nan) if rows else math.nan,
               "moment_held_Nm": held, "moment_held_is_lower_bound": not reached,
               "saturated": bool(sat), "saturated_groups": ";".join(sat),
               "excitation_max": float(emax.max()) if emax.size else 0.0,
               "excitation_max_group": self.exciters[int(np.argmax(emax))] if emax.size else ""}
        out["passes"] = bool(self.run.status == "completed" and da and max(da) <= math.radians(limit_deg) and not sat)
        for lv, v in self.final.get("idp_MPa", {}).items():
            out[f"idp_{lv}_MPa"] = v
        out["iap_mmHg"] = self.final.get("iap_mmHg", math.nan)
        out["muscle_force_sum_N"] = self.final.get("muscle_force_sum_N", math.nan)
        return out


def moment_at_limit(rows: Sequence[dict], load_start_s: float, t0: float, limit_rad: float) -> tuple[float, bool]:
    """The moment (``moment_L5S1_Nm``, absolute value) at which |thorax error| first exceeds ``limit_rad`` on or
    after the load start, interpolated linearly between the two steps around the crossing, and True; if it never
    does, the last moment and False (the model holds at least that)."""
    k0 = next((k for k, r in enumerate(rows) if r["time_s"] - t0 >= load_start_s - 1e-9), None)
    if k0 is None:
        return math.nan, False
    for k in range(k0, len(rows)):
        e1 = abs(rows[k]["thorax_error_rad"])
        if e1 > limit_rad:
            m1 = abs(rows[k].get("moment_L5S1_Nm", 0.0))
            if k == 0:
                return m1, True
            e0, m0 = abs(rows[k - 1]["thorax_error_rad"]), abs(rows[k - 1].get("moment_L5S1_Nm", 0.0))
            if e0 >= limit_rad or e1 == e0:
                return m0, True
            return float(m0 + (m1 - m0) * (limit_rad - e0) / (e1 - e0)), True
    return abs(float(rows[-1].get("moment_L5S1_Nm", math.nan))), False


def moment_observer(centre) -> Callable:
    """``observe`` of :func:`run_load_case`: the moment of the applied load about ``centre`` (y, + flexion) [N m]."""
    c = np.asarray(centre, float)

    def observe(model, ws, state, load, inputs, kin, assembly=None):
        return {"moment_L5S1_Nm": float(load_moment(model.spine.mb, kin, load, inputs.load_factor, c)[1])}
    return observe


def tracking_lost(load_start_s: float, t0: float, abort_rad: float) -> Callable:
    """``stop`` of :func:`run_load_case` for a K test: once the load ramp has started (time from ``t0`` at or after
    ``load_start_s``), a tracking error |α_y* − α_y| above ``abort_rad`` ends the run. The test has then failed
    its criterion (limit < ``abort_rad``) and its held moment is known; the rest of the ramp adds nothing but
    minutes of a collapsing posture."""
    def stop(rows):
        r = rows[-1]
        if r["time_s"] - t0 >= load_start_s - 1e-9 and abs(r["thorax_error_rad"]) > abort_rad:
            return ("tracking_lost", f"tracking error {math.degrees(abs(r['thorax_error_rad'])):.2f} deg > "
                                     f"{math.degrees(abort_rad):g} deg at {r['load_N']:.0f} N")
        return None
    return stop


def probe_observer(probe: RunProbe, *more: Callable) -> Callable:
    """``observe`` of :func:`run_load_case`: the per-step outputs of ``probe`` (IDPs at L3/4-L5/S1, IAP, muscle
    force sum; :meth:`RunProbe.step` on the step's own assembly) and those of further observers."""
    def observe(model, ws, state, load, inputs, kin, assembly=None):
        out = probe.step(ws, state, load, inputs, assembly)
        for o in more:
            out.update(o(model, ws, state, load, inputs, kin, assembly))
        return out
    return observe


def final_outputs(model, ws: Workspace, run: LoadCaseRecord) -> dict:
    """The outputs of the last state of ``run`` (:meth:`RunProbe.final`: IDPs [MPa], IAP [mmHg], muscle forces,
    activations, rotations [deg] relative to the run's upright state, ...) with the last step's excitations,
    load factor, gravity scale, wrap geometry and load."""
    if run.state is None or not run.rows:
        return {}
    last = run.rows[-1]
    e = run.excitations[-1] if run.excitations else np.zeros(model.n_exciters)
    inputs = StepInputs(load_factor=float(last["load_factor"]), time=run.state.time, h=run.procedure.h,
                        excitations=np.asarray(e, float), gravity_scale=float(last["gravity_scale"]),
                        paths=run.geometry if run.geometry is not None else model.geometry0)
    upright = run.upright if run.upright is not None else run.state
    return RunProbe.at(model, ws, upright).final(ws, run.state, run.load_case, inputs)


def run_k_test(model, ws: Workspace, reference: State, K_N_per_cm2: float, test: KTest, force: ThoraxForce,
               procedure: Procedure, controller: TrackingController, opts: SolverOptions = SolverOptions(),
               progress=None, targets: LumbarTargets = LumbarTargets(), abort_deg: float | None = None
               ) -> KTestRecord:
    """One K test on a model built with the specific tension K (module docstring); ``abort_deg``: stop the run
    once the tracking error exceeds it on the ramp (:func:`tracking_lost`; None: run to the end)."""
    spec = k_test_spec(test)
    centre = model.spine.disc_centre[L5S1]
    observe = probe_observer(RunProbe.at(model, ws, reference), moment_observer(centre))
    run = run_load_case(model, ws, reference, spec, procedure, controller, opts, progress, targets=targets,
                        observe=observe, schedule=k_test_schedule(test, procedure),
                        load_builder=force.builder(spec.name, test.force_N),
                        stop=None if abort_deg is None else tracking_lost(procedure.load_start_s, float(reference.time),
                                                                          math.radians(abort_deg)))
    rec = KTestRecord(float(K_N_per_cm2), test, run, tuple(model.exciters), float(reference.time))
    rec.final = final_outputs(model, ws, run)
    return rec


# ---------------------------------------------------------------------------------------- K selection
@dataclass(frozen=True)
class Selection:
    """Outcome of a selection rule: the selected value (None: nothing to select), why, whether it satisfied the
    criterion, and every candidate with the numbers the rule used."""

    selected: object
    reason: str
    qualified: bool
    candidates: tuple
    rule: str = ""

    def to_json(self) -> dict:
        return {"selected": self.selected, "reason": self.reason, "qualified": self.qualified, "rule": self.rule,
                "candidates": [dict(c) for c in self.candidates]}


K_RULE = ("qualifies: both tests completed, delta_alpha_y <= limit over the load ramp and hold, no activation "
          "group fully activated; one qualifying value: selected; several: the one whose L4/5 flexion IDP differs "
          "least from that of the next larger qualifying value (tie: the smaller K); none: the largest tested K, "
          "qualified = false")


def k_candidates(summaries: Sequence[dict], tests: Sequence[str] = tuple(t.name for t in K_TESTS)) -> list[dict]:
    """Per K (ascending): qualifies (every test in ``tests`` present and passing) and the L4/5 IDP of the flexion
    test [Pa] (NaN if missing), from :meth:`KTestRecord.summary` rows."""
    by: dict[float, dict] = {}
    for s in summaries:
        by.setdefault(float(s["K_N_per_cm2"]), {})[s["test"]] = s
    out = []
    for K in sorted(by):
        runs = by[K]
        ok = all(t in runs and bool(runs[t]["passes"]) for t in tests)
        fl = runs.get("flexion", {})
        idp = fl.get("idp_L45_MPa", math.nan)
        out.append({"K_N_per_cm2": K, "qualifies": ok,
                    "flexion_idp_L45_Pa": float(idp) * 1e6 if idp is not None and not math.isnan(float(idp)) else math.nan,
                    "failed_tests": [t for t in tests if not (t in runs and bool(runs[t]["passes"]))]})
    return out


def select_k(candidates: Sequence[dict], tie_tolerance_Pa: float = 0.0) -> Selection:
    """The K selection rule (module docstring) on candidates ``{"K_N_per_cm2", "qualifies", "flexion_idp_L45_Pa"}``
    (any order)."""
    cands = sorted((dict(c) for c in candidates), key=lambda c: float(c["K_N_per_cm2"]))
    if not cands:
        return Selection(None, "no K tested", False, (), K_RULE)
    q = [c for c in cands if c["qualifies"]]
    for c in cands:
        c["idp_difference_to_next_Pa"] = math.nan
    for a, b in zip(q, q[1:]):
        a["idp_difference_to_next_Pa"] = abs(float(a["flexion_idp_L45_Pa"]) - float(b["flexion_idp_L45_Pa"]))
    if not q:
        K = cands[-1]["K_N_per_cm2"]
        return Selection(K, f"no tested value qualifies: the largest tested K = {K:g} N/cm2 (flagged)", False,
                         tuple(cands), K_RULE)
    if len(q) == 1:
        return Selection(q[0]["K_N_per_cm2"], f"the only qualifying value K = {q[0]['K_N_per_cm2']:g} N/cm2", True,
                         tuple(cands), K_RULE)
    scored = [c for c in q[:-1] if math.isfinite(c["idp_difference_to_next_Pa"])]
    if not scored:
        K = q[0]["K_N_per_cm2"]
        return Selection(K, f"several values qualify but no L4/5 flexion IDP difference could be formed: the "
                            f"smallest qualifying K = {K:g} N/cm2", True, tuple(cands), K_RULE)
    best = min(c["idp_difference_to_next_Pa"] for c in scored)
    win = next(c for c in scored if c["idp_difference_to_next_Pa"] <= best + tie_tolerance_Pa)   # ascending K
    ties = [c["K_N_per_cm2"] for c in scored if c["idp_difference_to_next_Pa"] <= best + tie_tolerance_Pa]
    reason = (f"{len(q)} values qualify; K = {win['K_N_per_cm2']:g} N/cm2 has the smallest L4/5 flexion IDP "
              f"difference to the next qualifying value ({win['idp_difference_to_next_Pa'] * 1e-6:.4f} MPa)")
    if len(ties) > 1:
        reason += f"; tie between {', '.join(f'{k:g}' for k in ties)} N/cm2: the smaller K"
    return Selection(win["K_N_per_cm2"], reason, True, tuple(cands), K_RULE)


# ------------------------------------------------------------------------------------- IAP activation
def iap_exciters(model, groups: Sequence[str] = IAP_GROUPS) -> list[int]:
    """Exciter indices of the abdominal groups on AP_IAP present in the model (both sides)."""
    return [k for k, n in enumerate(model.exciters) if n.rsplit("_", 1)[0] in groups]


def plate_equilibrium(model, ws: Workspace, state: State, excitations: np.ndarray, geometry=None,
                      tol_N: float = 1e-6, max_iterations: int = 30) -> tuple[np.ndarray, object]:
    """Static equilibrium of AP_IAP alone (every other body held at ``state``) under the body elements (muscles
    with ``excitations``, FrameSpring, gravity off): Newton on its 6 absolute increments with the elements'
    tangent. Returns (configuration q, IAP state at it). Raises RuntimeError if not converged."""
    m = model.spine
    mb = m.mb
    b = mb.body_index("AP_IAP")
    if any(b in blk.bodies for blk in m.blocks):
        raise ValueError("AP_IAP is attached to a block: the plate equilibrium needs it free of the blocks")
    i = mb.dof_of_body[b]
    rows = slice(6 * i, 6 * i + 6)
    inputs = StepInputs(excitations=np.asarray(excitations, float), gravity_scale=0.0,
                        paths=model.geometry0 if geometry is None else geometry)
    q = np.array(state.q, float)
    load = LoadCase()
    for _ in range(max_iterations + 1):
        kin = kinematics(mb, ws.data, q)
        ctx = Context(kin, mb, load, inputs)
        W = np.zeros(6)
        K = np.zeros((6, 6))
        for el in m.body_elements:
            r = el.evaluate(ctx, True)
            W += r.W[rows]
            if r.Kbb is not None:
                K += r.Kbb[rows, rows]
        if max(np.abs(W[:3]).max(), np.abs(W[3:]).max() / L_REF) < tol_N:
            return q, model.iap.evaluate(ctx, tangent=False).detail
        d = np.zeros(6 * mb.n_bodies)
        d[rows] = np.linalg.solve(K, W)
        q = apply_increment(mb, kin, d)
    raise RuntimeError(f"AP_IAP equilibrium not converged in {max_iterations} iterations (residual {np.abs(W).max():.3g})")


def uncapped_pressure_Pa(cavity, iap_state) -> float:
    """s = p_0 + max(F_AP, 0) / (c_w π d_AC h_AC): the IAP before the cap (sim.forces.iap)."""
    return float(cavity.p_offset_Pa + max(iap_state.F_AP_N, 0.0)
                 / (cavity.c_w * np.pi * iap_state.d_AC_m * iap_state.h_AC_m))


def iap_max_activation(model, ws: Workspace, state: State, levels: Sequence[float] = tuple(np.linspace(0, 1, 11)),
                       bisections: int = 12, groups: Sequence[str] = IAP_GROUPS) -> tuple[float, list[dict]]:
    """(a*, sweep rows): the excitation a of the abdominal groups on AP_IAP (others 0, resting tone on all) at
    which the uncapped IAP reaches the cap p_max, bisected ``bisections`` times in the bracketing sweep interval;
    NaN if the cap is not reached at a = max(levels). Rows: excitation, IAP [mmHg], uncapped IAP [mmHg], F_AP [N]."""
    idx = iap_exciters(model, groups)
    if not idx:
        raise ValueError(f"the model has no exciter of the groups {tuple(groups)}")
    cav = model.iap.cavity
    rows = []
    q = state.q

    def at(a, q0):
        e = np.zeros(model.n_exciters)
        e[idx] = a
        qa, st = plate_equilibrium(model, ws, state.replace(q=q0), e)
        return qa, st, uncapped_pressure_Pa(cav, st)

    prev = None
    a_star = math.nan
    for a in sorted(float(x) for x in levels):
        q, st, s = at(a, q)
        rows.append({"excitation": a, "iap_mmHg": st.iap_mmHg, "uncapped_iap_mmHg": s / MMHG_PA,
                     "F_AP_N": st.F_AP_N, "capped": bool(st.capped)})
        if s >= cav.p_max_Pa and math.isnan(a_star):
            if prev is None:
                a_star = a
            else:
                lo, hi, qlo = prev[0], a, prev[1]
                for _ in range(bisections):
                    mid = 0.5 * (lo + hi)
                    qm, _, sm = at(mid, qlo)
                    if sm >= cav.p_max_Pa:
                        hi = mid
                    else:
                        lo, qlo = mid, qm
                a_star = 0.5 * (lo + hi)
        prev = (a, q)
    return a_star, rows


# ============================================================================================ rhythm test
def rhythm_test_procedure(procedure: Procedure) -> Procedure:
    """The load-case procedure (gravity ramp, settling, steady target motion, hold) without a load ramp."""
    return dataclasses.replace(procedure, load_ramp_s=0.0)


@dataclass
class RhythmTestRecord:
    """One rhythm test: the rhythm, the tilt, the load-case record, the upright L4/5 IDP and the final outputs."""

    rhythm: SegmentalRhythm
    tilt_rad: float
    run: LoadCaseRecord
    idp_L45_upright_MPa: float = math.nan
    final: dict = field(default_factory=dict)           # final_outputs (rotations relative to the upright state)

    def summary(self) -> dict:
        """One row: status, tracking error, per level the target-frame rotation, the intervertebral rotation and
        the deviation, their RMS and the L4/5 IDP change. A run that did not complete is evaluated at its last
        converged state (``evaluated_at`` = "last state"), so its numbers show how far it got; the selection
        (:func:`rhythm_candidates`) uses completed runs only."""
        a = math.degrees(self.tilt_rad)
        rows = self.run.rows
        has = bool(self.final)
        out = {"rhythm": self.rhythm.name, "tilt_deg": a, "status": self.run.status, "reason": self.run.reason,
               "evaluated_at": ("static state" if self.run.status == "completed" else "last state") if has else "",
               "steps": len(rows), "wall_s": self.run.wall_s,
               "delta_alpha_final_deg": math.degrees(abs(rows[-1]["thorax_error_rad"])) if rows else math.nan,
               "thorax_flexion_deg": self.final.get("thorax_rotation_deg", [math.nan] * 3)[1] if has else math.nan}
        rot = self.final.get("rotation_deg", {})
        dev = []
        for lv in EVALUATED_LEVELS:
            k = RHYTHM_LEVELS.index(lv)
            tgt = self.rhythm.shares[k] * a
            act = float(rot.get(lv, math.nan))
            d = (act - tgt) / abs(a) * 100.0 if a != 0 else math.nan
            out[f"target_{lv}_deg"], out[f"ivr_{lv}_deg"], out[f"deviation_{lv}_pct"] = tgt, act, d
            dev.append(d)
        out["rms_deviation_pct"] = float(np.sqrt(np.mean(np.square(dev)))) if all(np.isfinite(dev)) else math.nan
        fin = float(self.final.get("idp_MPa", {}).get("L45", math.nan))
        out["idp_L45_upright_MPa"], out["idp_L45_final_MPa"] = self.idp_L45_upright_MPa, fin
        out["idp_L45_change_MPa"] = fin - self.idp_L45_upright_MPa
        return out


def upright_value(run: LoadCaseRecord, key: str) -> float:
    """``key`` of the last row in the upright phases (the settled upright state, :data:`UPRIGHT_PHASES`)."""
    rows = [r for r in run.rows if r["phase"] in UPRIGHT_PHASES]
    return float(rows[-1].get(key, math.nan)) if rows else math.nan


def run_rhythm_test(model, ws: Workspace, reference: State, rhythm: SegmentalRhythm, tilt_rad: float,
                    procedure: Procedure, controller: TrackingController, opts: SolverOptions = SolverOptions(),
                    progress=None, targets: LumbarTargets = LumbarTargets()) -> RhythmTestRecord:
    """One rhythm test (module docstring): the load case without load at ``tilt_rad`` with ``rhythm``'s targets."""
    tg = dataclasses.replace(targets, rhythm=rhythm)
    spec = LoadCaseSpec(f"{rhythm.name}_{math.degrees(tilt_rad):+g}", tilt_rad, 0.0, source="Remus et al. 2023 Sect. 2.8")
    run = run_load_case(model, ws, reference, spec, procedure, controller, opts, progress, targets=tg,
                        observe=probe_observer(RunProbe.at(model, ws, reference)))
    rec = RhythmTestRecord(rhythm, float(tilt_rad), run, upright_value(run, "idp_L45_MPa"))
    if run.rows:
        rec.final = final_outputs(model, ws, run)
    return rec


# ------------------------------------------------------------------------------------ rhythm selection
def idp_trend_agrees(change_MPa: dict) -> tuple[bool, str]:
    """Whether L4/5 IDP changes from upright (tilt [deg] -> ΔIDP [MPa]) agree with Wilke et al. (2001): every
    flexion tilt raises the IDP, more at a larger tilt (the IDP rises about linearly with flexion), and every
    extension tilt raises it less than the smallest flexion tilt does. Returns (agrees, the failed condition or
    "")."""
    vals = {float(a): float(v) for a, v in change_MPa.items()}
    if any(not math.isfinite(v) for v in vals.values()):
        return False, "an IDP change is missing"
    flex = sorted(a for a in vals if a > 0)
    ext = sorted(a for a in vals if a < 0)
    for a in flex:
        if not vals[a] > 0:
            return False, f"IDP does not rise at +{a:g} deg flexion ({vals[a]:+.3f} MPa)"
    for a, b in zip(flex, flex[1:]):
        if not vals[b] > vals[a]:
            return False, f"IDP change at +{b:g} deg ({vals[b]:+.3f} MPa) not above that at +{a:g} deg ({vals[a]:+.3f} MPa)"
    if flex:
        for a in ext:
            if not vals[a] < vals[flex[0]]:
                return False, (f"IDP change at {a:g} deg extension ({vals[a]:+.3f} MPa) not below that at "
                               f"+{flex[0]:g} deg flexion ({vals[flex[0]]:+.3f} MPa)")
    return True, ""


RHYTHM_RULE = ("agrees: every flexion tilt raises the L4/5 IDP, more at the larger tilt, and extension raises it less "
               "than the smallest flexion tilt (Wilke et al. 2001); selected: the smallest RMS deviation of the L2-S1 "
               "IVRs from the target-frame rotations (percent of the tilt) among the rhythms whose tilts all completed "
               "and agree (tie: the rhythm listed first); none agrees: the smallest RMS among the completed rhythms, "
               "qualified = false; gaps are listed and skipped")


def rhythm_candidates(summaries: Sequence[dict], order: Sequence[str], gaps: dict | None = None,
                      tilts_deg: Sequence[float] | None = None) -> list[dict]:
    """Per rhythm in ``order``: status (gap / completed / incomplete), RMS over every tilt and level [%], the L4/5
    IDP changes by tilt, agrees (with the failed condition). ``summaries``: :meth:`RhythmTestRecord.summary` rows;
    ``gaps``: rhythm -> source text of the rhythms without sourced values."""
    gaps = gaps or {}
    out = []
    for name in order:
        if name in gaps:
            out.append({"rhythm": name, "status": "gap", "source": gaps[name], "rms_deviation_pct": math.nan,
                        "agrees": False, "note": "no sourced values: not run"})
            continue
        rows = [s for s in summaries if s["rhythm"] == name]
        # tilts matched to 1e-6 deg: a run's tilt is degrees(radians(configured tilt)), 14.999999999999998 for 15
        want = sorted(round(float(a), 6) for a in (tilts_deg if tilts_deg is not None else [s["tilt_deg"] for s in rows]))
        done = {round(float(s["tilt_deg"]), 6): s for s in rows if s["status"] == "completed"}
        complete = bool(want) and all(a in done for a in want)
        dev = [done[a][f"deviation_{lv}_pct"] for a in want if a in done for lv in EVALUATED_LEVELS]
        rms = float(np.sqrt(np.mean(np.square(dev)))) if complete and dev and np.all(np.isfinite(dev)) else math.nan
        change = {a: done[a]["idp_L45_change_MPa"] for a in want if a in done}
        agrees, why = idp_trend_agrees(change) if complete else (False, "not every tilt completed")
        out.append({"rhythm": name, "status": "completed" if complete else "incomplete", "rms_deviation_pct": rms,
                    "idp_L45_change_MPa": {f"{a:+g}": v for a, v in change.items()}, "agrees": agrees,
                    "note": why})
    return out


def select_rhythm(candidates: Sequence[dict], tie_tolerance_pct: float = 0.0) -> Selection:
    """The rhythm selection rule (module docstring) on :func:`rhythm_candidates` rows (in listing order)."""
    cands = tuple(dict(c) for c in candidates)
    done = [c for c in cands if c["status"] == "completed" and math.isfinite(c["rms_deviation_pct"])]
    if not done:
        return Selection(None, "no rhythm has completed runs at every tilt", False, cands, RHYTHM_RULE)
    ok = [c for c in done if c["agrees"]]
    pool, qualified = (ok, True) if ok else (done, False)
    best = min(c["rms_deviation_pct"] for c in pool)
    ties = [c for c in pool if c["rms_deviation_pct"] <= best + tie_tolerance_pct]
    win = ties[0]
    if qualified:
        reason = f"smallest RMS deviation ({win['rms_deviation_pct']:.2f} %) among the rhythms agreeing with Wilke et al. 2001"
    else:
        reason = (f"no rhythm agrees with the Wilke et al. 2001 IDP changes: the smallest RMS deviation "
                  f"({win['rms_deviation_pct']:.2f} %) among the completed rhythms (flagged)")
    if len(ties) > 1:
        reason += f"; tie between {', '.join(c['rhythm'] for c in ties)}: the one listed first"
    return Selection(win["rhythm"], reason, qualified, cands, RHYTHM_RULE)


# ------------------------------------------------------------------------------------------------ wiring
AUTO = "auto"


def calibrated_choice(setting, selection_path=None, key: str = "setting"):
    """The value a downstream run uses: ``setting`` itself (a number or a rhythm name), or for ``"auto"`` the
    ``selected`` value of the selection file ``selection_path`` (``k_selection.json`` / ``rhythm_selection.json``).
    ``key`` names the configuration key in errors. A missing file, a bad JSON or a null selection raises
    :class:`LSSInputError`."""
    if not (isinstance(setting, str) and setting == AUTO):
        return setting
    if selection_path is None:
        raise LSSInputError("configuration", f"{key} = auto but no selection file given", location=key,
                            expected="the calibration stage's selection JSON as an input")
    try:
        doc = json.loads(read_text(selection_path))
    except ValueError as exc:
        raise LSSInputError(selection_path, f"not a JSON selection file ({exc})", expected='{"selected": ...}') from None
    if not isinstance(doc, dict) or "selected" not in doc:
        raise LSSInputError(selection_path, "no selection", location="key selected", expected='{"selected": ...}')
    if doc["selected"] is None:
        raise LSSInputError(selection_path, f"the calibration selected nothing ({doc.get('reason', '')})",
                            location="key selected", expected=f"a selected value, or set {key} explicitly")
    return doc["selected"]
