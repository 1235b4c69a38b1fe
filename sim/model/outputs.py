"""Measured quantities of a solved spine state (LSSBase.java l. 1300-1372; IDP and facet force as in
LSSBase.java at tag V1.1) and VTU export.

* **Intervertebral rotation** of segment Lk/L(k+1): the Lk load frame (origin at the Lk
  vertebral-body COM, axes of LSSBase.java l. 1000-1068, 1285-1373) is attached to both Lk and L(k+1) with the same initial pose.
  R_rel = (R_lower R0)ᵀ (R_upper R0); the rotation *from the reference state* is
  Δ = R_rel,refᵀ R_rel, decomposed as **Cardan y–x′–z″**: Δ = R_y(flexion) R_x(lateral bending)
  R_z(axial rotation). Signs follow the moment axes of LSSBase.java l. 1000-1068, 1285-1373: flexion +, extension −;
  right lateral bending +, left −; left axial rotation +, right −. ``L1-S1`` (total) uses the L1
  frame on L1 and on S1, ``L1-L5`` the L1 frame on L1 and on L5.
* **IDP** = mean over all NP nodes of the nodal pressure −σ_m (LSSBase.java at tag V1.1, IDP and facet-force probes). As in ArtiSynth, where
  the NP is its own FEM, each NP node averages −p_e over its adjacent **NP elements only** (with mean
  dilatation σ_m = p_e is constant per element). ``sim.fe.nodal_pressure`` averages over all disc
  elements (NP and AN) and gives a lower value at the NP/AN interface; both are reported.
  :func:`idp_variants` adds, for the diagnosis of the IDP (analysis.idp_diagnosis), the
  volume-weighted mean over the NP elements, the pressure of the central NP element and the NP
  volume change; on a uniform pressure field all definitions agree.
* **Facet force** = Σ |f_contact| over the contact nodes of ONE joint (LSSBase.java at tag V1.1, IDP and facet-force
  probes: sum of magnitudes), plus the magnitude of the resultant; ``facet_force_N`` holds one value per
  joint (``L45l``, ``L45r``), ``facet_force_level_N`` the sum of the two joints of a level
  (:func:`facet_force_sum`).
* **Ligament forces**: sum of the spring/strand tensions per ligament [N].
* **Disc height**: distance between the centroids of the bonded top and bottom node sets [m].
* **Vertebra origins**: world positions of the dynamic vertebrae's body origins [m].
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from sim import fe
from sim.model.spine import LEVEL_BODIES, SpineModel


def cardan_yxz(R: np.ndarray) -> tuple[float, float, float]:
    """(a, b, c) [rad] with R = R_y(a) R_x(b) R_z(c)."""
    b = np.arcsin(np.clip(-R[1, 2], -1.0, 1.0))
    a = np.arctan2(R[0, 2], R[2, 2])
    c = np.arctan2(R[1, 0], R[1, 1])
    return float(a), float(b), float(c)


def segment_frames(model: SpineModel) -> dict:
    """Level -> (upper vertebra, lower vertebra, frame R0); plus 'L1-S1' and 'L1-L5' (the range of the
    combined loading modes of Dreischarf et al. 2014) when the model has those levels (L1 load frame)."""
    out = {}
    for lv in model.options.levels:
        up, lo = LEVEL_BODIES[lv]
        out[lv] = (up, lo, model.frames[up][1])
    tops = [LEVEL_BODIES[lv][0] for lv in model.options.levels]
    if "L1" in tops and "L51" in model.options.levels:
        out["L1-S1"] = ("L1", "S1", model.frames["L1"][1])
    if "L1" in tops and "L45" in model.options.levels:
        out["L1-L5"] = ("L1", "L5", model.frames["L1"][1])
    return out


def relative_rotations(model: SpineModel, kin, kin_ref) -> dict:
    """Level -> (flexion, lateral_bending, axial_rotation) [deg] relative to the reference state."""
    out = {}
    for lv, (up, lo, R0) in segment_frames(model).items():
        iu, il = model.mb.body_index(up), model.mb.body_index(lo)
        Rrel = (kin.R_WB[il] @ R0).T @ (kin.R_WB[iu] @ R0)
        Rref = (kin_ref.R_WB[il] @ R0).T @ (kin_ref.R_WB[iu] @ R0)
        out[lv] = tuple(np.degrees(cardan_yxz(Rref.T @ Rrel)))
    return out


def idp(model: SpineModel, blk, ev) -> tuple[float, float]:
    """(IDP NP-elements-only, IDP with sim.fe.nodal_pressure over all disc elements) [Pa]."""
    solid = blk.solid
    p = np.asarray(ev.solid.pressure)
    npe = np.asarray(solid.material_index) == 0
    conn = np.asarray(solid.conn)
    n = solid.n_nodes
    s = np.bincount(conn[npe].ravel(), weights=np.repeat(-p[npe], conn.shape[1]), minlength=n)
    c = np.bincount(conn[npe].ravel(), minlength=n)
    nodes = blk.info["np_nodes"]
    own = float(np.mean(s[nodes] / np.maximum(c[nodes], 1)))
    allel = float(np.mean(fe.nodal_pressure(solid, ev.solid, nodes=nodes)))
    return own, allel


def central_np_element(solid) -> int:
    """Index of the NP element whose reference centroid is nearest the volume-weighted NP centroid."""
    npe = np.flatnonzero(np.asarray(solid.material_index) == 0)
    cen = np.asarray(solid.X)[np.asarray(solid.conn)[npe]].mean(axis=1)
    V0 = np.asarray(solid.V0)[npe]
    c = (cen * V0[:, None]).sum(0) / V0.sum()
    return int(npe[np.argmin(np.linalg.norm(cen - c, axis=1))])


def idp_variants(model: SpineModel, blk, ev) -> dict:
    """IDP definitions of one disc [Pa, compression +] and the NP volume change [-]:

    * ``node_mean`` — the IDP of :func:`idp` (NP-node mean of the adjacent NP-element pressures);
    * ``all_elements`` — NP-node mean of ``sim.fe.nodal_pressure`` over all disc elements;
    * ``volume_mean`` — Σ_e (−p_e) V_e / Σ_e V_e over the NP elements (current volumes V_e = J̄_e V0_e);
      with the mean-dilatation NP (−p_e = K (1 − J̄_e)) it follows the NP volume loss;
    * ``central`` — −p_e of the central NP element (:func:`central_np_element`);
    * ``np_volume_change`` — Σ V_e / Σ V0_e − 1 over the NP elements (negative: compressed)."""
    solid = blk.solid
    p = np.asarray(ev.solid.pressure)
    npe = np.asarray(solid.material_index) == 0
    V = np.asarray(ev.solid.J_bar)[npe] * np.asarray(solid.V0)[npe]
    own, allel = idp(model, blk, ev)
    return {"node_mean": own, "all_elements": allel, "volume_mean": float(np.sum(-p[npe] * V) / np.sum(V)),
            "central": float(-p[central_np_element(solid)]),
            "np_volume_change": float(np.sum(V) / np.sum(np.asarray(solid.V0)[npe]) - 1.0)}


def facet_force_sum(facet_force_N: dict) -> dict:
    """Level -> sum of the left and right joint forces of ``facet_force_N`` (keys ``L45l``, ``L45r``)."""
    out = {}
    for key, v in facet_force_N.items():
        out[key[:-1]] = out.get(key[:-1], 0.0) + v
    return out


def facet_forces(blk, ev) -> tuple[float, float]:
    """(Σ|f| over contact nodes, |Σ f|) [N]."""
    if ev.contact is None:
        return 0.0, 0.0
    f = ev.contact.f
    return float(np.linalg.norm(f, axis=1).sum()), float(np.linalg.norm(f.sum(0)))


def ligament_forces(blk, ev) -> dict:
    return {name: float(np.sum(r.tension)) for name, r in ev.strands.items()}


def disc_height(blk, X: np.ndarray) -> float:
    """Distance between the centroids of the bonded top and bottom node sets of a disc block at
    positions X [m] (at the file geometry it is the mean disc height; in bending, the height at the
    centre)."""
    top, bot = blk.info["top_nodes"], blk.info["bottom_nodes"]
    return float(np.linalg.norm(X[top].mean(0) - X[bot].mean(0)))


def summarise(model: SpineModel, asm, kin_ref) -> dict:
    """All scalar outputs of one assembled state (SI units, rotations in degrees)."""
    rot = relative_rotations(model, asm.kin, kin_ref)
    res = {"rotation_deg": rot, "idp_Pa": {}, "idp_all_elements_Pa": {}, "facet_force_N": {},
           "facet_resultant_N": {}, "ligament_force_N": {}, "penetration_max_m": {}, "disc_height_m": {},
           "vertebra_origin_m": {name: asm.kin.p_WB[model.mb.body_index(name)].tolist() for name in model.mb.dynamic}}
    for blk, ev in zip(model.blocks, asm.blocks):
        if blk.kind == "disc":
            res["disc_height_m"][blk.level] = disc_height(blk, ev.X)
            iv = idp_variants(model, blk, ev)
            res["idp_Pa"][blk.level] = iv["node_mean"]
            res["idp_all_elements_Pa"][blk.level] = iv["all_elements"]
            res.setdefault("idp_volume_mean_Pa", {})[blk.level] = iv["volume_mean"]
            res.setdefault("idp_central_Pa", {})[blk.level] = iv["central"]
            res.setdefault("np_volume_change", {})[blk.level] = iv["np_volume_change"]
            res["ligament_force_N"].update({f"{blk.level}_{k}": v for k, v in ligament_forces(blk, ev).items()
                                            if k != "CF"})
            res.setdefault("fibre_force_N", {})[blk.level] = ligament_forces(blk, ev).get("CF", 0.0)
        elif blk.kind == "facet":
            s, r = facet_forces(blk, ev)
            key = f"{blk.level}{blk.info['side']}"
            res["facet_force_N"][key] = s
            res["facet_resultant_N"][key] = r
            d = ev.contact.d
            res["penetration_max_m"][key] = float(max(0.0, -np.min(d[np.isfinite(d)]))) if np.any(np.isfinite(d)) else 0.0
        elif blk.kind == "ligaments":
            res["ligament_force_N"].update({f"{blk.level}_{k}": v for k, v in ligament_forces(blk, ev).items()})
    res["facet_force_level_N"] = facet_force_sum(res["facet_force_N"])
    return res


def write_vtus(model: SpineModel, asm, folder: str | Path) -> list[Path]:
    """One VTU per disc and facet (current coordinates, displacement, nodal pressure) for ParaView."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for blk, ev in zip(model.blocks, asm.blocks):
        if blk.solid is None:
            continue
        x = ev.X[:blk.n_fe]
        pdata = {"pressure_Pa": fe.nodal_pressure(blk.solid, ev.solid)}
        if ev.contact is not None:
            cf = np.zeros((blk.n_fe, 3))
            cf[blk.contact.nodes] = ev.contact.f
            pdata["contact_force_N"] = cf
        name = blk.name.replace(" ", "_")
        paths.append(fe.write_vtu(folder / f"{name}.vtu", blk.solid, x, point_data=pdata,
                                  cell_data={"pressure_Pa": np.asarray(ev.solid.pressure)}))
    return paths
