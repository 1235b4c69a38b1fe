"""Physical verification runs of the passive model (written to results/passive/idp_checks.json).

* ``compression_check`` — isolated L4/5 segment (L5 fixed, L4 free), 1000 N compression along the
  disc mid-plane normal through the disc centre (a world-fixed force at an L4-fixed point). Reports
  IDP / (F/A), A = mean of the bonded top and bottom disc face areas projected on the mid-plane. In
  vitro ≈ 1.5 (Nachemson 1960; Brinckmann & Grootenboer 1991); acceptance band 1.2–1.8. Not tuned.
* ``segment_moment_checks`` — L4/5 segment under ±M flexion/extension (facet force zero in flexion,
  positive in extension) and left/right lateral bending and axial rotation (mirror-y symmetry).
* ``follower_idp`` — IDP per disc of the full model under a follower load.
* ``verification_table`` — the acceptance criteria of the passive model as a table (check, value, unit,
  criterion, status: pass / FAIL / reported), written to results/passive/verification.csv.
"""
from __future__ import annotations

import logging
import time

import dataclasses

import numpy as np
import pandas as pd

from sim.bodies.multibody import kinematics
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, PointForce, moment_in_load_frame
from sim.model.outputs import disc_height, summarise
from sim.model.spine import SpineOptions, build_spine_model
from sim.solver.newton import SolverOptions, assemble, new_workspace, reference_state, solve_static

log = logging.getLogger(__name__)
#: source of the checks that follow from the model's mechanics (no literature value)
VERIFY = "this model's verification"
#: the geometry of the model is symmetrised about y = 0 (README of the Remus et al. 2021 model repository)
SYMMETRY = "this model's verification (geometry symmetrised about y = 0, Remus et al. 2021 model README)"


def segment_model(data, options: SpineOptions, level: str = "L45", free: tuple = ("L4",)):
    o = dataclasses.replace(options, levels=(level,), dynamic=free, follower=False)
    return build_spine_model(data, o)


def _reference(model, opts):
    ws = new_workspace(model)
    ref, r = reference_state(model, ws, opts)
    return ws, ref, r


def _solve(model, ref, load, opts):
    ws = new_workspace(model)
    t0 = time.perf_counter()
    st, r = solve_static(model, ws, ref, load, opts, lam_start=0.0, lam_end=1.0, raise_on_failure=False)
    asm = assemble(model, ws, st, load, StepInputs(st.load_factor))
    return st, r, asm, time.perf_counter() - t0


def compression_check(data, options: SpineOptions, opts: SolverOptions, force_N: float = 1000.0) -> dict:
    model = segment_model(data, options)
    ws, ref, rref = _reference(model, opts)
    kin_ref = kinematics(model.mb, ws.data, ref.q, jacobian=False)
    asm0 = assemble(model, ws, ref, LoadCase(), StepInputs(0.0))
    idp0 = summarise(model, asm0, kin_ref)["idp_Pa"]["L45"]
    n, c, A = model.disc_normal["L45"], model.disc_centre["L45"], model.disc_area["L45"]
    load = LoadCase("compression", point_forces=(PointForce("L4", tuple(c), tuple(-force_N * n)),))
    st, r, asm, sec = _solve(model, ref, load, opts)
    s = summarise(model, asm, kin_ref)
    idp = s["idp_Pa"]["L45"]
    kin = asm.kin
    i4 = model.mb.body_index("L4")
    disp = kin.p_WB[i4] - kin_ref.p_WB[i4]
    # a second, volume-based area for comparison only (the check uses the end-plate area A):
    # disc volume / disc height = the mean transverse section (the disc bulges beyond its end plates)
    blk = model.block("disc L45")
    h0 = disc_height(blk, np.asarray(blk.X0))
    A_mean = float(np.sum(blk.solid.V0)) / h0
    return {"level": "L45", "force_N": force_N, "area_mm2": A * 1e6, "idp_MPa": idp / 1e6,
            "idp_reference_MPa": idp0 / 1e6, "idp_all_elements_MPa": s["idp_all_elements_Pa"]["L45"] / 1e6,
            "nominal_stress_MPa": force_N / A / 1e6, "ratio_idp_over_F_per_A": idp * A / force_N,
            "ratio_increment": (idp - idp0) * A / force_N, "in_vitro_ratio": 1.5, "acceptance": [1.2, 1.8],
            "within_acceptance": bool(1.2 <= idp * A / force_N <= 1.8),
            "disc_height_reference_mm": h0 * 1e3, "area_mean_section_mm2": A_mean * 1e6,
            "ratio_with_mean_section_area": idp * A_mean / force_N,
            "axial_displacement_mm": float(-disp @ n * 1e3), "rotation_deg": s["rotation_deg"]["L45"],
            "facet_force_N": s["facet_force_N"], "converged": r.converged, "iterations": r.iterations,
            "seconds": sec, "reference_history": rref.history, "history": r.history}


def segment_moment_checks(data, options: SpineOptions, opts: SolverOptions, moment_Nm: float = 7.5) -> dict:
    model = segment_model(data, options)
    ws, ref, _ = _reference(model, opts)
    kin_ref = kinematics(model.mb, ws.data, ref.q, jacobian=False)
    out = {}
    for d in ("flexion", "extension", "left_lateral_bending", "right_lateral_bending", "left_axial_rotation",
              "right_axial_rotation"):
        load = LoadCase(d, moment_Nm=moment_in_load_frame(model, moment_Nm, d, body="L4"), moment_body="L4")
        st, r, asm, sec = _solve(model, ref, load, opts)
        s = summarise(model, asm, kin_ref)
        out[d] = {"rotation_deg": s["rotation_deg"]["L45"], "facet_force_N": s["facet_force_N"],
                  "facet_resultant_N": s["facet_resultant_N"], "penetration_max_mm":
                  {k: v * 1e3 for k, v in s["penetration_max_m"].items()}, "idp_MPa": s["idp_Pa"]["L45"] / 1e6,
                  "converged": r.converged, "iterations": r.iterations, "seconds": sec}
    sym = {}
    for a, b in (("left_lateral_bending", "right_lateral_bending"), ("left_axial_rotation", "right_axial_rotation")):
        ra, rb = np.array(out[a]["rotation_deg"]), np.array(out[b]["rotation_deg"])
        mirrored = rb * np.array([1.0, -1.0, -1.0])          # mirror y: flexion kept, LB and AR change sign
        main = 1 if "lateral" in a else 2
        fa, fb = out[a]["facet_force_N"], out[b]["facet_force_N"]
        sym[a.split("_", 1)[1]] = {
            "rotation_error_deg": (ra - mirrored).tolist(),
            "relative_error_main_axis": float(abs(ra[main] - mirrored[main]) / max(abs(ra[main]), 1e-12)),
            "facet_force_left_vs_mirrored_right_N": [fa.get("L45l", 0.0), fb.get("L45r", 0.0)],
            "facet_force_right_vs_mirrored_left_N": [fa.get("L45r", 0.0), fb.get("L45l", 0.0)],
            "idp_MPa": [out[a]["idp_MPa"], out[b]["idp_MPa"]]}
    return {"moment_Nm": moment_Nm, "cases": out, "symmetry": sym}


def follower_idp(model, ref_state, opts: SolverOptions, follower_N: float = 500.0) -> dict:
    kin_ref = kinematics(model.mb, new_workspace(model).data, ref_state.q, jacobian=False)
    load = LoadCase("FL", follower_N=follower_N)
    st, r, asm, sec = _solve(model, ref_state, load, opts)
    s = summarise(model, asm, kin_ref)
    return {"follower_N": follower_N, "idp_MPa": {k: v / 1e6 for k, v in s["idp_Pa"].items()},
            "idp_all_elements_MPa": {k: v / 1e6 for k, v in s["idp_all_elements_Pa"].items()},
            "rotation_deg": s["rotation_deg"], "facet_force_N": s["facet_force_N"],
            "converged": r.converged, "iterations": r.iterations, "seconds": sec}


def verification_table(res: dict):
    """One row per physics check of the passive model, with its criterion and status (no tuning:
    a failing check is reported as FAIL, see docs/passive.md)."""
    rows = []

    def add(check, value, unit, criterion, ok, source):
        status = "reported" if ok is None else ("pass" if ok else "FAIL")
        rows.append({"check": check, "value": value, "unit": unit, "criterion": criterion, "status": status,
                     "source": source})

    c = res.get("compression_L45")
    if c:
        r = c["ratio_idp_over_F_per_A"]
        add("IDP/(F/A), isolated L4/5, 1000 N axial", r, "-", "1.2-1.8 (in vitro ~1.5)",
            c["converged"] and 1.2 <= r <= 1.8, "Nachemson 1960; Brinckmann & Grootenboer 1991")
        if "ratio_with_mean_section_area" in c:
            add("IDP/(F/A), A = disc volume / height (not the criterion's A)",
                c["ratio_with_mean_section_area"], "-", "", None, "this model")
        add("IDP, isolated L4/5, 1000 N axial", c["idp_MPa"], "MPa", "", None, "this model")
        add("axial displacement, isolated L4/5, 1000 N", c["axial_displacement_mm"], "mm", "", None, "this model")
    s = res.get("segment_L45_moments")
    if s:
        cases = s["cases"]
        fl = sum(cases["flexion"]["facet_force_N"].values())
        ex = sum(cases["extension"]["facet_force_N"].values())
        m = s["moment_Nm"]
        add(f"facet force, L4/5 flexion {m:g} N m", fl, "N", "= 0", cases["flexion"]["converged"] and fl == 0.0,
            VERIFY)
        add(f"facet force, L4/5 extension {m:g} N m", ex, "N", "> 0", cases["extension"]["converged"] and ex > 0.0,
            VERIFY)
        for k, v in s["symmetry"].items():
            e = v["relative_error_main_axis"]
            add(f"mirror symmetry, L4/5 {k.replace('_', ' ')} (relative error, main axis)", e, "-", "< 0.01",
                e < 0.01, SYMMETRY)
        for d, v in cases.items():
            if not v["converged"]:
                add(f"L4/5 {d.replace('_', ' ')} {m:g} N m converged", 0, "-", "converged", False, VERIFY)
    f = res.get("follower_500N")
    if f:
        add(f"IDP L4/5, full model, {f['follower_N']:g} N follower load", f["idp_MPa"].get("L45", float("nan")),
            "MPa", "", None if f["converged"] else False, "this model")
    return pd.DataFrame(rows, columns=["check", "value", "unit", "criterion", "status", "source"])
