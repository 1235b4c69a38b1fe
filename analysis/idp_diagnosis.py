"""Diagnosis of the intradiscal pressure (IDP) of the passive model in flexion (a measurement, no tuning).

In vitro, flexion raises the IDP of a preloaded segment more than extension does (e.g. Wilke et
al. 2001; Heuer et al. 2007); the model's IDP rises less in flexion than in extension, and under
the combined flexion mode of the full model (1175 N follower + 7.5 N m) the L4/5 IDP is below the
IDP of the follower load alone. This module measures what the IDP of the model is made of, on the
isolated segment (lowest vertebra fixed, upper free; axial compression = world-fixed force at the
disc centre along the mid-plane normal, as sim.studies.checks.compression_check) under
compression alone, compression + flexion and compression + extension (loads ramped together,
the model is conservative: frictionless penalty contact, hyperelastic solids):

* IDP by four definitions (sim.model.outputs.idp_variants: NP-node mean = the model's IDP,
  all-element nodal mean, volume-weighted NP-element mean, central NP element), absolute and
  relative to the reference (settled, pre-tensioned) state, and the NP volume change. With the
  mean-dilatation NP the element pressure is p_e = K (J̄_e − 1): the IDP is the NP volume loss times
  K = 180 MPa;
* the pressure field: mean pressure of the NP elements anterior / posterior of the NP centroid;
* the centre of rotation of the moment (finite sagittal rotation of the upper vertebra from the
  compressed state to the state with the moment) relative to the NP centroid, along the
  anterior-posterior axis of the level frame (+ anterior) and the disc normal (+ up) [mm];
* load sharing: force along the disc normal [N] (compression +) and sagittal moment about the
  disc centre [N m] that the disc block (solids, annulus fibres, ALL, PLL), the facet joints and
  the two-point ligaments exert on the upper vertebra.

The table has one row per (case, quantity); ``diagnose`` returns it with the raw records.
"""
from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np
import pandas as pd

from sim.bodies.multibody import kinematics
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, PointForce, moment_in_load_frame
from sim.model.outputs import idp_variants, relative_rotations
from sim.model.spine import LEVEL_BODIES, SpineOptions, build_spine_model
from sim.solver.newton import SolverOptions, assemble, new_workspace, reference_state, solve_static

log = logging.getLogger(__name__)

COLUMNS = ("level", "case", "force_N", "moment_Nm", "quantity", "value", "unit", "converged")
#: (case, direction of the moment or None)
CASES = (("compression", None), ("compression+flexion", "flexion"), ("compression+extension", "extension"))
IDP_KEYS = ("node_mean", "all_elements", "volume_mean", "central")


@dataclasses.dataclass(frozen=True)
class DiagnosisSettings:
    level: str = "L45"
    force_N: float = 1000.0
    moment_Nm: float = 7.5


def _np_geometry(blk, X):
    """(NP element centroids (ne_np,3), their indices, volume-weighted NP centroid) at positions X."""
    solid = blk.solid
    npe = np.flatnonzero(np.asarray(solid.material_index) == 0)
    cen = X[np.asarray(solid.conn)[npe]].mean(axis=1)
    V0 = np.asarray(solid.V0)[npe]
    return cen, npe, (cen * V0[:, None]).sum(0) / V0.sum()


def load_sharing(model, asm, level: str, upper: str, centre: np.ndarray, normal: np.ndarray,
                 axis_y: np.ndarray) -> dict:
    """Force along ``normal`` (compression +, i.e. pushing the upper vertebra up) and moment about
    ``axis_y`` at ``centre`` that each structure group exerts on ``upper`` [N, N m]."""
    b_up = model.mb.body_index(upper)
    o = asm.kin.p_WB[b_up]
    out = {}
    for blk, ev in zip(model.blocks, asm.blocks):
        if blk.level != level or b_up not in blk.bodies:
            continue
        k = blk.bodies.index(b_up)
        F, Mo = ev.R_r[6 * k:6 * k + 3], ev.R_r[6 * k + 3:6 * k + 6]
        Mc = Mo + np.cross(o - centre, F)
        group = {"disc": "disc", "facet": "facets", "ligaments": "ligaments"}[blk.kind]
        f0, m0 = out.get(group, (0.0, 0.0))
        out[group] = (f0 + float(F @ normal), m0 + float(Mc @ axis_y))
    return out


def _sagittal_cor(kinA, kinB, b: int, ap: np.ndarray, up: np.ndarray):
    """Centre of the finite rotation of body b from A to B in the plane (ap, up), or None if the
    rotation is below 0.05 deg; returns (point (3,), angle [deg])."""
    R = kinB.R_WB[b] @ kinA.R_WB[b].T
    t = kinB.p_WB[b] - R @ kinA.p_WB[b]
    E = np.column_stack([ap, up])                      # world = E @ (s_ap, s_up) in the plane
    R2 = E.T @ R @ E
    ang = math.degrees(math.atan2(R2[0, 1] - R2[1, 0], R2[0, 0] + R2[1, 1]))
    if abs(ang) < 0.05:
        return None, ang
    c2 = np.linalg.solve(np.eye(2) - R2, E.T @ t)
    return E @ c2, ang


def diagnose(data, options: SpineOptions, opts: SolverOptions, settings: DiagnosisSettings = DiagnosisSettings()):
    """Run the cases on the isolated segment; returns (table, records)."""
    lv = settings.level
    upper, lower = LEVEL_BODIES[lv]
    o = dataclasses.replace(options, levels=(lv,), dynamic=(upper,), follower=False)
    model = build_spine_model(data, o)
    ws = new_workspace(model)
    ref, rr = reference_state(model, ws, opts)
    kin_ref = kinematics(model.mb, ws.data, ref.q, jacobian=False)
    blk_i = next(i for i, b in enumerate(model.blocks) if b.kind == "disc")
    blk = model.blocks[blk_i]
    n, c = model.disc_normal[lv], model.disc_centre[lv]
    R0 = model.frames[upper][1]
    ap = R0[:, 0] - (R0[:, 0] @ n) * n
    ap /= np.linalg.norm(ap)
    ay = np.cross(n, ap)                               # left (+y): flexion + about it
    b_up = model.mb.body_index(upper)
    asm_ref = assemble(model, ws, ref, LoadCase(), StepInputs(0.0), tangent=False)
    v_ref = idp_variants(model, blk, asm_ref.blocks[blk_i])
    rows, records = [], {}

    def add(case, F, M, q, v, unit, conv):
        rows.append({"level": lv, "case": case, "force_N": F, "moment_Nm": M, "quantity": q, "value": v,
                     "unit": unit, "converged": conv})

    for k, val in v_ref.items():
        add("reference", 0.0, 0.0, f"idp_{k}" if k in IDP_KEYS else k, val / 1e6 if k in IDP_KEYS else val,
            "MPa" if k in IDP_KEYS else "-", rr.converged)
    kin_comp, states = None, {}
    for case, direction in CASES:
        forces = (PointForce(upper, tuple(c), tuple(-settings.force_N * n)),)
        M = moment_in_load_frame(model, settings.moment_Nm, direction, body=upper) if direction else (0.0, 0.0, 0.0)
        load = LoadCase(case, moment_Nm=M, moment_body=upper, point_forces=forces)
        wsc = new_workspace(model)
        st, r = solve_static(model, wsc, ref, load, opts, lam_start=0.0, lam_end=1.0, raise_on_failure=False)
        asm = assemble(model, wsc, st, load, StepInputs(st.load_factor), tangent=False)
        ev = asm.blocks[blk_i]
        var = idp_variants(model, blk, ev)
        Mv = settings.moment_Nm if direction else 0.0
        for k in IDP_KEYS:
            add(case, settings.force_N, Mv, f"idp_{k}", var[k] / 1e6, "MPa", r.converged)
            add(case, settings.force_N, Mv, f"idp_{k}_minus_reference", (var[k] - v_ref[k]) / 1e6, "MPa",
                r.converged)
        add(case, settings.force_N, Mv, "np_volume_change", var["np_volume_change"], "-", r.converged)
        X = ev.X
        cen, npe, cnp = _np_geometry(blk, X)
        p = -np.asarray(ev.solid.pressure)[npe]
        s_ap = (cen - cnp) @ ap
        add(case, settings.force_N, Mv, "np_pressure_anterior_half", float(p[s_ap > 0].mean()) / 1e6, "MPa",
            r.converged)
        add(case, settings.force_N, Mv, "np_pressure_posterior_half", float(p[s_ap <= 0].mean()) / 1e6, "MPa",
            r.converged)
        nodes = np.asarray(blk.info["np_nodes"])
        vol = np.asarray(blk.solid.V0)[npe]
        add(case, settings.force_N, Mv, "np_node_fraction_anterior", float(np.mean((X[nodes] - cnp) @ ap > 0)), "-",
            r.converged)
        add(case, settings.force_N, Mv, "np_volume_fraction_anterior", float(vol[s_ap > 0].sum() / vol.sum()), "-",
            r.converged)
        add(case, settings.force_N, Mv, "np_pressure_min", float(p.min()) / 1e6, "MPa", r.converged)
        add(case, settings.force_N, Mv, "np_pressure_max", float(p.max()) / 1e6, "MPa", r.converged)
        rot = relative_rotations(model, asm.kin, kin_ref)[lv]
        add(case, settings.force_N, Mv, "flexion_deg", rot[0], "deg", r.converged)
        share = load_sharing(model, asm, lv, upper, c, n, ay)
        for g in ("disc", "facets", "ligaments"):
            f, m = share.get(g, (0.0, 0.0))
            add(case, settings.force_N, Mv, f"axial_force_{g}", f, "N", r.converged)
            add(case, settings.force_N, Mv, f"sagittal_moment_{g}", m, "N m", r.converged)
        if direction is None:
            kin_comp = asm.kin
            cnp_comp = cnp
        elif kin_comp is not None:
            cor, ang = _sagittal_cor(kin_comp, asm.kin, b_up, ap, n)
            if cor is not None:
                d = cor - cnp_comp
                add(case, settings.force_N, Mv, "cor_minus_np_centroid_ap_mm", float(d @ ap) * 1e3, "mm", r.converged)
                add(case, settings.force_N, Mv, "cor_minus_np_centroid_up_mm", float(d @ n) * 1e3, "mm", r.converged)
                add(case, settings.force_N, Mv, "cor_rotation_deg", ang, "deg", r.converged)
        records[case] = {"converged": r.converged, "iterations": r.iterations, "idp": var, "share": share}
        log.info("IDP diagnosis %s %s: IDP %.3f MPa (volume mean %.3f, central %.3f), dV/V %.2e", lv, case,
                 var["node_mean"] / 1e6, var["volume_mean"] / 1e6, var["central"] / 1e6, var["np_volume_change"])
    return pd.DataFrame(rows, columns=list(COLUMNS)), records
