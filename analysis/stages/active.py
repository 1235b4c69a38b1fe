"""Stage function of the rule ``active_model`` (called by workflow/scripts/active_model.py).

Builds the active model (:func:`sim.model.active.load_active_model`), writes its summary (bodies with
masses, COMs, inertias and sources; fascicles, wrapped fascicles and F0 per group and side against
Remus et al. 2023 Table 2; exciters; IAP and FrameSpring parameters; every value not sourced), the
Millard curve figure, and runs the forward simulation with constant excitations (no controller).
"""
from __future__ import annotations

import dataclasses
import logging
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from analysis import opensim_check
from analysis.figures.active import plot_forward
from analysis.figures.moment_arms import moment_arm_figure
from analysis.figures.muscle_curves import plot_muscle_curves
from preprocessing.acquisition import reference_data
from preprocessing.core.fileio import atomic_path, write_json
from preprocessing.muscle_model.auxiliary_bodies import load_auxiliary_bodies
from preprocessing.muscle_model.groups import TABLE2_COUNTS, TABLE2_WRAPPED
from preprocessing.muscle_model.muscle_table import read_muscle_table
from preprocessing.muscle_model.osim_export import (body_masses_from_rows, merge_body_masses, read_body_masses,
                                                   write_osim)
from sim.bodies.active_bodies import SUBSTITUTE_NOTE, body_summary
from sim.bodies.multibody import kinematics
from sim.muscles.moment_arms import COLUMNS as MOMENT_ARM_COLUMNS, METHODS, MomentArmOptions, pose_sweep
from sim.model.active import ActiveInputs, ActiveModel, load_active_model, options_from_config
from sim.model.spine import SpineOptions
from sim.solver.newton import SolverOptions, initial_state, new_workspace
from sim.studies.forward import ForwardSchedule, reference_state, run_forward

log = logging.getLogger(__name__)

LUMBAR_OBSTACLES = ("lumbar_wrap",)
THORACIC_OBSTACLES = ("thoracic_wrap_l", "thoracic_wrap_r")


def inputs_from_files(record, files: dict, ap_fit: str | None) -> ActiveInputs:
    """The model inputs: the verified reference data of ``record`` and the stage's input files."""
    reference_data.verify_record(record)
    root = Path(record).parent
    return ActiveInputs(str(reference_data.vhp_geometry(root)), str(reference_data.christophy_geometry(root)),
                        str(files["muscle_table"]), str(files["thorax_transform"]), str(files["landmarks"]),
                        str(files["auxiliary"]), str(files["segments"]), str(files["reference_bodies"]), ap_fit)


def group_table(model: ActiveModel) -> list[dict]:
    """Per group and side: fascicles, wrapped fascicles (lumbar / thoracic obstacles), ΣF0, against Table 2."""
    ms = model.muscles
    paths = ms.paths
    obs_names = [o.name for o in paths.obstacles]
    wrapped_l = np.zeros(ms.n_muscles, bool)
    wrapped_t = np.zeros(ms.n_muscles, bool)
    for f, specs in enumerate(paths.wrap_specs):
        for o, _, _ in specs:
            wrapped_l[f] |= obs_names[o] in LUMBAR_OBSTACLES
            wrapped_t[f] |= obs_names[o] in THORACIC_OBSTACLES
    F0 = np.asarray(ms.params.max_isometric_force_N)
    rows = []
    groups, sides = np.array(ms.groups), np.array(ms.sides)
    for g in TABLE2_COUNTS:
        for s in ("R", "L"):
            sel = (groups == g) & (sides == s)
            rows.append({"group": g, "side": s, "fascicles": int(sel.sum()), "table2_fascicles": TABLE2_COUNTS[g],
                         "wrapped_lumbar": int(wrapped_l[sel].sum()), "table2_wrapped_lumbar": TABLE2_WRAPPED[g][0],
                         "wrapped_thoracic": int(wrapped_t[sel].sum()),
                         "table2_wrapped_thoracic": TABLE2_WRAPPED[g][1], "F0_sum_N": float(F0[sel].sum())})
    return rows


def not_sourced(model: ActiveModel) -> list[dict]:
    """Every active-model value without a literature source (shown in the summary and the report)."""
    out = [{"item": f"segment parameter {r['segment']}.{r['parameter']}", "status": "not sourced",
            "note": str(r.get("source", ""))} for r in model.info.get("segment_gaps", [])]
    out.append({"item": "body mass", "status": "substitute" if "substitute" in model.bodies.body_mass_source else "configured",
                "note": f"{model.bodies.body_mass_kg:.1f} kg: {model.bodies.body_mass_source}"})
    cav = model.iap.cavity
    out += [{"item": "abdominal cavity diameter d_AC at the reference", "status": "not sourced",
             "note": f"{cav.d_AC_ref_m:.4f} m (active_model.cavity_diameter_m; default: AP centre to L3 body centre)"},
            {"item": "pelvic-floor point of the IAP cylinder", "status": "not sourced",
             "note": "midpoint of pubic symphysis and sacral apex (modelling choice) "
                     f"{np.round(model.info['pelvic_floor_m'], 4).tolist()} m"},
            {"item": "IAP cap blend half-width", "status": "not sourced",
             "note": f"{cav.cap_blend_Pa / 133.322:.1f} mmHg (C1 smoothing of the 200 mmHg cap)"},
            {"item": "AP_IAP mass", "status": "not sourced",
             "note": f"{model.spine.mb.body('AP_IAP').mass * 1e3:.1f} g (conditioning choice)"}]
    for b in model.bodies.bodies:
        src = model.bodies.sources.get(b.name, "")
        if "not sourced" in src.replace(SUBSTITUTE_NOTE, "") and b.name != "AP_IAP":
            out.append({"item": f"body {b.name}", "status": "not sourced", "note": src})
    if "TA" in model.muscles.groups:
        out.append({"item": "transversus abdominis PCSA and fibre ratio", "status": "not sourced",
                    "note": "data/transversus_abdominis.csv (Bayoglu et al. 2017 data not accessible)"})
    return out


def model_summary(model: ActiveModel) -> dict:
    ms = model.muscles
    ratio = np.array(list(model.info["wrapped_length_ratio"].values()))
    wrapped = ratio != 1.0
    sp = model.frame_spring
    return {
        "bodies": body_summary(model.bodies.bodies, model.bodies.sources),
        "body_mass_kg": model.bodies.body_mass_kg, "body_mass_source": model.bodies.body_mass_source,
        "gravity_m_s2": float(-model.bodies.gravity[2]),
        "fascicles": ms.n_muscles, "include_ta": model.options.include_ta,
        "specific_tension_N_per_cm2": model.options.specific_tension_N_per_cm2,
        "curves": model.options.curves, "force_velocity": model.options.force_velocity,
        "resting_activation": ms.resting_activation, "exciters": list(ms.exciters),
        "groups": group_table(model),
        "wrapping": {"wrapped_segments": int(ms.paths.n_wrapped_segments), "knots": int(ms.paths.n_knots),
                     "reference_solve_converged": int(np.sum(model.wrap0.converged)),
                     "fascicles_lengthened_by_wrapping": int(wrapped.sum()),
                     "length_ratio_wrapped_median": float(np.median(ratio[wrapped])) if wrapped.any() else 1.0,
                     "length_ratio_wrapped_max": float(ratio.max())},
        "frame_spring": {"stiffness_N_per_m": list(sp.material.stiffness), "rotary_stiffness_Nm_per_rad":
                         sp.material.rotary_stiffness, "placement": sp.placement,
                         "source": "Remus et al. 2023 Sect. 2.5 (90 kN/m along F_AP, 1 MN/m, 500 N m/rad)"},
        "iap": {**{k: (v if not isinstance(v, float) else float(v)) for k, v in dataclasses.asdict(model.iap.cavity).items()},
                "V_AC_m3": float(model.iap.V_AC_m3), "h_AC_ref_m": model.info["h_AC_ref_m"],
                "diaphragm_centre_m": model.info["diaphragm_centre_m"], "pelvic_floor_m": model.info["pelvic_floor_m"]},
        "ap_coefficients": model.info.get("ap_coefficients", ""),
        "not_sourced": not_sourced(model),
    }


def moment_arms(model: ActiveModel, poses_deg, osim: str | None, workdir: Path) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """Model moment arms about the L4/5 and L5/S1 disc centres (:mod:`sim.muscles.moment_arms`; every axis and
    pose, every method) and, if OpenSim is importable and ``osim`` given, the comparison with OpenSim on
    the posable variant of the exported model (:mod:`analysis.opensim_check`)."""
    m = model.spine
    mb = m.mb
    paths = model.muscles.paths
    kin0 = kinematics(mb, mb.model.createData(), mb.neutral())
    opts = MomentArmOptions(poses_deg=tuple(float(p) for p in poses_deg))
    wrapped = np.zeros(paths.n_muscles, bool)
    wrapped[paths.seg_muscle[paths.wseg_segment]] = True
    rows, comp = [], []
    check = osim is not None and opensim_check.available()
    bar = tqdm(total=len(opts.levels) * len(opts.axes), desc="moment arms (level x axis)")
    for level in opts.levels:
        centre = m.disc_centre[level]
        variant = workdir / f"posable_{level}.osim"
        if check:
            opensim_check.posable_variant(osim, variant, level, centre, paths, mb)
        for ax in opts.axes:
            samples = pose_sweep(paths, mb, kin0, model.wrap0, centre, level, ax, opts)
            for smp in samples:
                for meth in METHODS:
                    rows.append(pd.DataFrame({
                        "fascicle": list(paths.names), "group": list(model.muscles.groups),
                        "side": list(model.muscles.sides), "level": level, "axis": ax, "pose_deg": smp.pose_deg,
                        "length_m": smp.lengths, "moment_arm_m": smp.arms[meth], "method": meth, "wrapped": wrapped,
                        "converged": smp.converged, "point_inside": smp.point_inside}))
            if check:
                comp.append(opensim_check.compare_level(variant, paths, mb, level, centre, samples, opts.step_deg,
                                                        model.muscles.groups))
            bar.update(1)
    bar.close()
    table = pd.concat(rows, ignore_index=True)[list(MOMENT_ARM_COLUMNS)]
    return table, (pd.concat(comp, ignore_index=True) if comp else None)


def write_active_osim(model: ActiveModel, files: dict, path) -> None:
    """The exported OpenSim model of the active model: its segment parameters (thorax with COM_UB, lumbar
    trunk slices) in place of the registration stage's mesh-based masses, and its musculotendon parameters
    (F0 at the run's K; optimal fibre and tendon slack lengths of wrapped fascicles from the wrapped paths);
    fascicles not in the model (TA of a w/oTA run) are left out."""
    muscles, params = read_muscle_table(files["muscle_table"])
    mp = model.muscles.params
    index = {n: i for i, n in enumerate(mp.names)}
    keep = [k for k, p in enumerate(params) if p.fascicle in index]
    muscles = dataclasses.replace(muscles, fascicles=tuple(muscles.fascicles[k] for k in keep))
    params = [dataclasses.replace(params[k], max_isometric_force_N=float(mp.max_isometric_force_N[index[params[k].fascicle]]),
                                  optimal_fibre_length_m=float(mp.optimal_fibre_length_m[index[params[k].fascicle]]),
                                  tendon_slack_length_m=float(mp.tendon_slack_length_m[index[params[k].fascicle]]))
              for k in keep]
    base = read_body_masses(files["body_masses"])
    masses = merge_body_masses(base, body_masses_from_rows(body_summary(model.bodies.bodies, model.bodies.sources)))
    write_osim(path, muscles, params, load_auxiliary_bodies(files["auxiliary"]), masses)


def run_active_model(record, sdf_grids, files: dict, ap_fit, cfg: dict, passive_cfg: dict, muscle_cfg: dict,
                     out: dict) -> None:
    t0 = time.perf_counter()
    # the passive parts and the solver as configured in `passive:` (the active model has no follower load)
    so = dataclasses.replace(SpineOptions.from_mapping(passive_cfg), sdf_cache_dir=str(sdf_grids), follower=False)
    opts = SolverOptions.from_mapping(passive_cfg)
    options = options_from_config(cfg, float(muscle_cfg["specific_tension_N_per_cm2"]))
    model = load_active_model(inputs_from_files(record, files, ap_fit if cfg["ap_coefficients"] == "fitted" else None),
                              so, options)
    build_s = time.perf_counter() - t0
    log.info("active model: %d fascicles, %d exciters, %d dynamic bodies, built in %.1f s", model.muscles.n_muscles,
             model.n_exciters, model.spine.mb.n_bodies, build_s)
    summary = model_summary(model)
    summary["build_s"] = build_s
    plot_muscle_curves(out["curves"])
    write_active_osim(model, files, out["osim"])
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="lss-osim-") as work:        # posable OpenSim variants
        table, comp = moment_arms(model, cfg["moment_arm_poses_deg"], out["osim"], Path(work))
    with atomic_path(out["moment_arms"]) as tmp:
        table.to_csv(tmp, index=False, float_format="%.9g")
    summary["moment_arms_s"] = time.perf_counter() - t1
    if comp is not None:
        with atomic_path(out["opensim"]) as tmp:
            comp.to_csv(tmp, index=False, float_format="%.9g")
        osum = opensim_check.summary(comp)
        summary["opensim_check"] = {"status": "compared", "rows": int(len(comp)),
                                    "summary": osum.to_dict(orient="records")}
        for level, key in (("L45", "moment_arms_L45"), ("L51", "moment_arms_L51")):
            moment_arm_figure(comp, level, out[key])
    else:
        note = "OpenSim Python package not installed: model moment arms only"
        summary["opensim_check"] = {"status": "not run", "note": note}
        with atomic_path(out["opensim"]) as tmp:
            pd.DataFrame(columns=["fascicle", "group", "wrapped", "level", "axis", "pose_deg", "quantity", "model",
                                  "opensim", "diff", "point_inside"]).to_csv(tmp, index=False)
        for key in ("moment_arms_L45", "moment_arms_L51"):
            moment_arm_figure(table.assign(quantity="moment_arm_total", model=table["moment_arm_m"],
                                           opensim=np.nan)[table["method"] == "central"],
                              key[-3:], out[key])
    write_json(out["summary"], summary)
    # forward run with constant excitations
    fw = cfg["forward"]
    sched = ForwardSchedule(h=float(fw["h_s"]), duration_s=float(fw["duration_s"]),
                            gravity_ramp_s=float(fw["gravity_ramp_s"]),
                            excitations=tuple([float(fw["excitation"])] * model.n_exciters))
    ws = new_workspace(model.spine)
    ref, rres = reference_state(model, ws, initial_state(model.spine), opts)
    log.info("reference state: %d iterations", rres.iterations)
    bar = tqdm(total=sched.n_steps, desc="forward run (steps)")
    rec = run_forward(model, ws, ref, sched, opts, progress=lambda t: bar.update(1))
    bar.close()
    df = pd.DataFrame(rec.rows)
    with atomic_path(out["forward"]) as tmp:
        df.to_csv(tmp, index=False, float_format="%.9g")
    plot_forward(df, out["forward_figure"], f"Forward run, constant excitation {fw['excitation']:g} "
                                            f"(+ resting tone), gravity ramp {fw['gravity_ramp_s']:g} s")
    post = df[np.isfinite(df["dissipated_J"])] if len(df) else df
    write_json(out["forward_summary"], {
        "status": rec.status, "message": rec.message, "steps": int(len(df)),
        "simulated_s": float(df["time_s"].iloc[-1] - ref.time) if len(df) else 0.0, "wall_s": rec.wall_s,
        "h_s": sched.h, "excitation": float(fw["excitation"]), "reference_iterations": int(rres.iterations),
        "step_s_mean": float(df["step_s"].mean()) if len(df) else None,
        "wrap_s_mean": float(df["wrap_s"].mean()) if len(df) else None,
        "iterations_mean": float(df["iterations"].mean()) if len(df) else None,
        "substeps_max": int(df["substeps"].max()) if len(df) else None,
        "final": df.iloc[-1].to_dict() if len(df) else {},
        "dissipated_min_J": float(post["dissipated_J"].min()) if len(post) else None,
        "energy_balance_note": "dissipated_J = (E_kin + E_pot)(ramp end) - (E_kin + E_pot)(t) + W_nc(ramp end -> t); "
                               "backward Euler and the model's damping dissipate, so it is >= 0 up to round-off",
    })
    log.info("forward run %s: %d steps in %.1f s", rec.status, len(df), rec.wall_s)
