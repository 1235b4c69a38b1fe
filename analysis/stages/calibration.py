"""Stage functions of the rules ``calibrate_k`` and ``calibrate_rhythm`` (workflow/scripts/calibrate_*.py):
the two model calibrations of Remus et al. 2023 (Sect. 2.7 and 2.8) on the active model built from the
pipeline's files, run by :mod:`sim.studies.calibration` with the load cases' controller, step tolerance and
procedure settings (``load_cases:`` section; the K test replaces the time course by its own).

``calibrate_k``: per tested K and test (extension −10° / 700 N, flexion +10° / 870 N) one K test
(``k_runs.csv``: one row per run; ``k_steps.csv``: tracking error, force, moment, L4/5 IDP per step), the
abdominal excitation at the IAP maximum in upright posture per K and model variant (``k_iap.csv``), one row per K
with the selection (``calibration_k.csv``, column ``selected``), ``k_selection.json`` and the figure of Δα_y over
the force ramp.

``calibrate_rhythm``: per rhythm of ``data/rhythms.csv`` named in the configuration and per thorax tilt one rhythm
test (``rhythm_runs.csv``), one row per rhythm with the selection (``calibration_rhythm.csv``: gap rhythms with
status ``gap`` and their source), ``rhythm_selection.json`` and the figure. Its K: the configured value, or
``auto`` = the K selection.

Selection files (both): ``{"selected": value | null, "reason": text, "qualified": bool, "rule": text,
"candidates": [...], ...}``; :func:`sim.studies.calibration.calibrated_choice` resolves an ``auto`` setting from
them for the downstream runs (``rhythm_selection.json`` also holds the selected rhythm's ``percent`` by level).
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.figures.calibration import plot_k_tracking, plot_rhythm
from analysis.stages.active import inputs_from_files
from analysis.stages.load_case import controller_from_config, procedure_from_config, targets_from_config
from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path, write_json
from sim.control.rhythms import read_rhythms
from sim.control.targets import RHYTHM_LEVELS
from sim.model.active import ActiveInputs, ActiveOptions, load_active_model, options_from_config
from sim.model.spine import SpineOptions
from sim.solver.newton import SolverOptions, initial_state, new_workspace
from sim.studies.calibration import (EVALUATED_LEVELS, KTest, ThoraxForce, calibrated_choice, iap_exciters,
                                     iap_max_activation, k_candidates, k_test_procedure, rhythm_candidates,
                                     rhythm_test_procedure, run_k_test, run_rhythm_test, select_k, select_rhythm)
from sim.studies.forward import reference_state
from sim.studies.parallel import run_each

log = logging.getLogger(__name__)

#: the T7 force point of the K test: the T7 vertebral-body centroid of the substitute thorax (a choice)
T7 = "T7"


def _progress(label: str, every: int = 25):
    n = [0]
    t0 = time.perf_counter()

    def cb(t):
        n[0] += 1
        if n[0] % every == 0:
            log.info("%s: %d steps, t = %.3f s, %.0f s wall", label, n[0], t, time.perf_counter() - t0)
    return cb


@dataclass(frozen=True)
class ModelSetup:
    """Everything a worker needs to build the active model and run on it (frozen; handed to forked workers):
    the model inputs and options, the static solver options (reference state, ``passive:``), the step solver
    options and the controller settings and procedure of the load cases (``load_cases:``)."""

    inputs: ActiveInputs
    spine: SpineOptions
    options: ActiveOptions
    reference_solver: SolverOptions
    step_solver: SolverOptions
    controller_cfg: dict
    procedure_cfg: dict

    def build(self, K: float, include_ta: bool | None = None):
        opts = dataclasses.replace(self.options, specific_tension_N_per_cm2=float(K),
                                   include_ta=self.options.include_ta if include_ta is None else bool(include_ta))
        model = load_active_model(self.inputs, self.spine, opts)
        ws = new_workspace(model.spine)
        ref, _ = reference_state(model, ws, initial_state(model.spine), self.reference_solver)
        return model, ws, ref

    def controller(self, model, rhythm):
        targets = targets_from_config(self.controller_cfg, rhythm)
        return targets, controller_from_config(self.controller_cfg, targets, model)


def model_setup(record, sdf_grids, files: dict, ap_fit, active_cfg: dict, passive_cfg: dict, muscle_cfg: dict,
                lc_cfg: dict) -> ModelSetup:
    """The active model as the ``active_model`` rule builds it (passive parts and static solver from
    ``passive:``), the step tolerance, controller and procedure of the ``load_cases:`` section."""
    so = dataclasses.replace(SpineOptions.from_mapping(passive_cfg), sdf_cache_dir=str(sdf_grids), follower=False)
    options = options_from_config(active_cfg, float(muscle_cfg["specific_tension_N_per_cm2"]))
    fit = ap_fit if active_cfg["ap_coefficients"] == "fitted" else None
    ref_opts = SolverOptions.from_mapping(passive_cfg)
    step_opts = dataclasses.replace(ref_opts, tol_force_N=float(lc_cfg["step_tol_force_N"]))
    return ModelSetup(inputs_from_files(record, files, fit), so, options, ref_opts, step_opts,
                      dict(lc_cfg["controller"]), dict(lc_cfg["procedure"]))


def thorax_force(model) -> ThoraxForce:
    """The K-test force: at the T7 vertebral-body centroid, along the thorax's anterior axis at the reference."""
    return ThoraxForce(tuple(model.info["thoracic_centroids_m"][T7]), (1.0, 0.0, 0.0), "thorax")


def k_tests(cfg: dict) -> tuple[KTest, ...]:
    return tuple(KTest(str(t["name"]), math.radians(float(t["thorax_deg"])), float(t["force_N"])) for t in cfg["tests"])


def rhythm_entry(rhythms_csv, name: str, key: str):
    """The named rhythm of the table (a gap or an unknown name raises naming the configuration key)."""
    entries = read_rhythms(rhythms_csv)
    if name not in entries:
        raise LSSInputError("configuration", f"rhythm {name!r} not in {rhythms_csv}", location=key,
                            expected=", ".join(entries))
    return entries[name]


@dataclass(frozen=True)
class KRunner:
    """One item of the K calibration: ("test", K, test name) or ("iap", K, include_ta)."""

    setup: ModelSetup
    cfg: dict
    rhythms_csv: str

    def __call__(self, item: tuple) -> dict:
        kind, K, arg = item
        if kind == "iap":
            model, ws, ref = self.setup.build(K, arg)
            a, rows = iap_max_activation(model, ws, ref, np.linspace(0.0, 1.0, int(self.cfg["iap_levels"])))
            groups = sorted({model.exciters[k].rsplit("_", 1)[0] for k in iap_exciters(model)})
            log.info("K = %g, %s: IAP cap reached at excitation %s (IAP %.1f mmHg at full excitation)", K,
                     "w/TA" if arg else "w/oTA", "not reached" if math.isnan(a) else f"{a:.3f}", rows[-1]["iap_mmHg"])
            return {"excitation_at_max": a, "rows": rows, "groups": groups}
        test = next(t for t in k_tests(self.cfg) if t.name == arg)
        rhythm = rhythm_entry(self.rhythms_csv, str(self.cfg["rhythm"]), "calibration.k_test.rhythm").rhythm()
        model, ws, ref = self.setup.build(K)
        proc = k_test_procedure(procedure_from_config(self.setup.procedure_cfg), float(self.cfg["posture_ramp_s"]),
                                float(self.cfg["posture_hold_s"]), float(self.cfg["load_ramp_s"]),
                                float(self.cfg["max_extra_s"]))
        targets, ctl = self.setup.controller(model, rhythm)
        force = thorax_force(model)
        rec = run_k_test(model, ws, ref, K, test, force, proc, ctl, self.setup.step_solver,
                         progress=_progress(f"K = {K:g}, {test.name}"), targets=targets,
                         abort_deg=None if self.cfg.get("abort_deg") is None else float(self.cfg["abort_deg"]))
        summary = rec.summary(float(self.cfg["tracking_limit_deg"]), float(self.cfg["saturation"]))
        steps = [{"K_N_per_cm2": K, "test": test.name, "time_s": r["time_s"] - ref.time, "phase": r["phase"],
                  "load_N": r["load_N"], "moment_L5S1_Nm": r.get("moment_L5S1_Nm", 0.0),
                  "thorax_target_deg": math.degrees(r["thorax_target_rad"]),
                  "delta_alpha_deg": math.degrees(abs(r["thorax_error_rad"])),
                  "on_ramp": r["time_s"] - ref.time >= proc.load_start_s - 1e-9,
                  "excitation_max": r["excitation_max"], "idp_L45_MPa": r.get("idp_L45_MPa", math.nan),
                  "iterations": r["iterations"], "h_s": r["h_s"], "step_s": r["step_s"]}
                 for r in rec.run.rows]
        log.info("K = %g, %s: %s, delta_alpha max %.3f deg, saturated %s, moment held %.1f N m, %.0f s", K,
                 test.name, rec.run.status, summary["delta_alpha_max_deg"], summary["saturated_groups"] or "none",
                 summary["moment_held_Nm"], rec.run.wall_s)
        return {"summary": summary, "steps": steps, "message": rec.run.message,
                "force_point_m": list(force.point_ref), "force_direction": list(force.direction_ref)}


def _write_csv(df: pd.DataFrame, path) -> None:
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format="%.9g")


def run_calibrate_k(record, sdf_grids, files: dict, ap_fit, rhythms_csv, cfg: dict, active_cfg: dict,
                    passive_cfg: dict, muscle_cfg: dict, lc_cfg: dict, out: dict) -> dict:
    """The K calibration (module docstring). ``cfg``: the ``calibration.k_test`` section; ``lc_cfg``: the
    ``load_cases`` section (controller, step tolerance, procedure numerics)."""
    rhythm_entry(rhythms_csv, str(cfg["rhythm"]), "calibration.k_test.rhythm").rhythm()   # checked before the runs
    setup = model_setup(record, sdf_grids, files, ap_fit, active_cfg, passive_cfg, muscle_cfg, lc_cfg)
    values = [float(k) for k in cfg["values_N_per_cm2"]]
    tests = k_tests(cfg)
    items = [("test", K, t.name) for K in values for t in tests]
    items += [("iap", K, bool(v)) for K in values for v in cfg["iap_include_ta"]]
    results = dict(run_each(KRunner(setup, cfg, str(rhythms_csv)), items, int(cfg["workers"])))
    summaries = [results[i]["summary"] for i in items if i[0] == "test"]
    steps = [s for i in items if i[0] == "test" for s in results[i]["steps"]]
    iap_rows, iap_sel = [], []
    for i in items:
        if i[0] != "iap":
            continue
        r = results[i]
        for row in r["rows"]:
            iap_rows.append({"K_N_per_cm2": i[1], "include_ta": i[2], **row})
        full = max(r["rows"], key=lambda x: x["excitation"])
        iap_sel.append({"K_N_per_cm2": i[1], "include_ta": i[2], "groups": r["groups"],
                        "excitation_at_max_iap": None if math.isnan(r["excitation_at_max"]) else r["excitation_at_max"],
                        "cap_reached": not math.isnan(r["excitation_at_max"]),
                        "iap_at_full_excitation_mmHg": full["iap_mmHg"], "F_AP_at_full_excitation_N": full["F_AP_N"]})
    first = next((results[i] for i in items if i[0] == "test"), {})
    return write_k_outputs(summaries, steps, iap_rows, iap_sel, cfg, out, first)


def k_table(summaries: list, selection: dict, iap_sel: list, tests: list) -> pd.DataFrame:
    """One row per tested K: the selection's numbers, per test the tracking error, saturation and held moment,
    the IAP-maximum excitation per model variant; ``selected`` marks the selection."""
    rows = []
    for c in selection["candidates"]:
        K = c["K_N_per_cm2"]
        row = {"specific_tension_N_per_cm2": K, "selected": K == selection["selected"], "qualifies": c["qualifies"],
               "failed_tests": ";".join(c.get("failed_tests", [])),
               "flexion_idp_L45_MPa": c["flexion_idp_L45_Pa"] * 1e-6,
               "idp_difference_to_next_MPa": c["idp_difference_to_next_Pa"] * 1e-6}
        for t in tests:
            s = next((s for s in summaries if float(s["K_N_per_cm2"]) == K and s["test"] == t), {})
            for k in ("status", "delta_alpha_max_deg", "saturated", "moment_held_Nm", "moment_held_is_lower_bound"):
                row[f"{t}_{k}"] = s.get(k, math.nan)
        for v in iap_sel:
            if float(v["K_N_per_cm2"]) == K:
                row[f"iap_max_excitation_{'TA' if v['include_ta'] else 'noTA'}"] = v["excitation_at_max_iap"]
        rows.append(row)
    return pd.DataFrame(rows)


def write_k_outputs(summaries: list, steps: list, iap_rows: list, iap_sel: list, cfg: dict, out: dict,
                    first: dict | None = None) -> dict:
    """Write calibration_k.csv, k_runs.csv, k_steps.csv, k_iap.csv, k_selection.json and the figure; returns the
    selection JSON."""
    limit = float(cfg["tracking_limit_deg"])
    tests = [t["name"] for t in cfg["tests"]]
    _write_csv(pd.DataFrame(summaries), out["runs"])
    st = pd.DataFrame(steps, columns=["K_N_per_cm2", "test", "time_s", "phase", "load_N", "moment_L5S1_Nm",
                                      "thorax_target_deg", "delta_alpha_deg", "on_ramp", "excitation_max",
                                      "idp_L45_MPa", "iterations", "h_s", "step_s"])
    _write_csv(st, out["steps"])
    _write_csv(pd.DataFrame(iap_rows, columns=["K_N_per_cm2", "include_ta", "excitation", "iap_mmHg",
                                               "uncapped_iap_mmHg", "F_AP_N", "capped"]), out["iap"])
    sel = select_k(k_candidates(summaries, tests), float(cfg["idp_tie_tolerance_MPa"]) * 1e6)
    doc = sel.to_json()
    first = first or {}
    doc.update({"unit": "N/cm2", "tracking_limit_deg": limit, "saturation_excitation": float(cfg["saturation"]),
                "tests": [dict(t) for t in cfg["tests"]], "rhythm": str(cfg["rhythm"]),
                "force": {"point": "T7 vertebral-body centroid of the substitute thorax (a choice)",
                          "point_m": first.get("force_point_m"), "direction_ref": first.get("force_direction"),
                          "direction": "the thorax's anterior axis at the upright reference, turning with the thorax"},
                "runs": summaries, "iap_max_activation": iap_sel,
                "source": "Remus et al. 2023 Sect. 2.7 (tests, criterion, selection rule)"})
    _write_csv(k_table(summaries, doc, iap_sel, tests), out["table"])
    write_json(out["selection"], doc)
    plot_k_tracking(st, limit, out["figure"])
    log.info("K selection: %s (%s)", doc["selected"], doc["reason"])
    return doc


# ================================================================================================ rhythm
@dataclass(frozen=True)
class RhythmRunner:
    """One item of the rhythm calibration: (rhythm name, tilt [deg])."""

    setup: ModelSetup
    K: float
    rhythms_csv: str

    def __call__(self, item: tuple) -> dict:
        name, tilt_deg = item
        rhythm = read_rhythms(self.rhythms_csv)[name].rhythm()
        model, ws, ref = self.setup.build(self.K)
        proc = rhythm_test_procedure(procedure_from_config(self.setup.procedure_cfg))
        targets, ctl = self.setup.controller(model, rhythm)
        rec = run_rhythm_test(model, ws, ref, rhythm, math.radians(float(tilt_deg)), proc, ctl, self.setup.step_solver,
                              progress=_progress(f"{name} {tilt_deg:+g} deg"), targets=targets)
        s = rec.summary()
        log.info("%s %+g deg: %s, RMS deviation %.2f %%, L4/5 IDP change %.3f MPa, %.0f s", name, tilt_deg,
                 rec.run.status, s["rms_deviation_pct"], s["idp_L45_change_MPa"], rec.run.wall_s)
        return {"summary": s, "message": rec.run.message}


def run_calibrate_rhythm(record, sdf_grids, files: dict, ap_fit, rhythms_csv, k_selection, cfg: dict,
                         active_cfg: dict, passive_cfg: dict, muscle_cfg: dict, lc_cfg: dict, out: dict) -> dict:
    """The rhythm calibration (module docstring). ``cfg``: the ``calibration.rhythm_test`` section;
    ``k_selection``: the K selection file (read when ``cfg["specific_tension_N_per_cm2"]`` is ``auto``);
    ``lc_cfg``: the ``load_cases`` section (controller, step tolerance, procedure)."""
    entries = read_rhythms(rhythms_csv)
    names = [str(n) for n in cfg["rhythms"]]
    for n in names:
        rhythm_entry(rhythms_csv, n, "calibration.rhythm_test.rhythms")
    K = float(calibrated_choice(cfg["specific_tension_N_per_cm2"], k_selection,
                                "calibration.rhythm_test.specific_tension_N_per_cm2"))
    setup = model_setup(record, sdf_grids, files, ap_fit, active_cfg, passive_cfg, muscle_cfg, lc_cfg)
    tilts = [float(a) for a in cfg["tilts_deg"]]
    gaps = {n: entries[n].source for n in names if not entries[n].available}
    for n, src in gaps.items():
        log.warning("rhythm %s skipped: a gap (%s)", n, src)
    items = [(n, a) for n in names if n not in gaps for a in tilts]
    results = dict(run_each(RhythmRunner(setup, K, str(rhythms_csv)), items, int(cfg["workers"])))
    return write_rhythm_outputs([results[i]["summary"] for i in items], names, gaps, entries, tilts, K, cfg, out)


def rhythm_table(selection: dict, entries: dict) -> pd.DataFrame:
    """One row per rhythm: status, percentages, RMS deviation, IDP changes, agreement, ``selected``, source."""
    rows = []
    for c in selection["candidates"]:
        e = entries[c["rhythm"]]
        row = {"rhythm": c["rhythm"], "selected": c["rhythm"] == selection["selected"], "status": c["status"],
               "rhythm_status": e.status}
        row.update({f"share_{lv}_pct": (p if e.percent else math.nan)
                    for lv, p in zip(RHYTHM_LEVELS, e.percent or (math.nan,) * len(RHYTHM_LEVELS))})
        row.update({"rms_deviation_pct": c["rms_deviation_pct"], "agrees_wilke_2001": c["agrees"]})
        for tilt, v in (c.get("idp_L45_change_MPa") or {}).items():
            row[f"idp_L45_change_{tilt}deg_MPa"] = v
        row.update({"note": c.get("note", ""), "source": e.source})
        rows.append(row)
    df = pd.DataFrame(rows)
    change = sorted((c for c in df.columns if c.startswith("idp_L45_change_")),
                    key=lambda c: float(c[len("idp_L45_change_"):-len("deg_MPa")]))
    rest = [c for c in df.columns if c not in change and c not in ("note", "source")]
    return df[rest + change + [c for c in ("note", "source") if c in df.columns]]


def write_rhythm_outputs(summaries: list, names: list, gaps: dict, entries: dict, tilts: list, K: float, cfg: dict,
                         out: dict) -> dict:
    """Write calibration_rhythm.csv, rhythm_runs.csv, rhythm_selection.json and the figure; returns the selection
    JSON."""
    runs = pd.DataFrame([{**s, "rhythm_status": entries[s["rhythm"]].status} for s in summaries])
    _write_csv(runs, out["runs"])
    sel = select_rhythm(rhythm_candidates(summaries, names, gaps, tilts), float(cfg["rms_tie_tolerance_pct"]))
    doc = sel.to_json()
    chosen = entries.get(doc["selected"]) if doc["selected"] is not None else None
    doc.update({"percent": dict(zip(RHYTHM_LEVELS, chosen.percent)) if chosen is not None else None,
                "specific_tension_N_per_cm2": K, "tilts_deg": tilts, "levels": list(EVALUATED_LEVELS),
                "deviation_definition": "(IVR - share x tilt) / |tilt| x 100, IVR = flexion rotation of the level from "
                                        "the settled upright posture to the static state at the tilt",
                "gaps": [{"rhythm": n, "source": s} for n, s in gaps.items()],
                "shares_pct": {n: list(entries[n].percent) for n in names if entries[n].available},
                "source": "Remus et al. 2023 Sect. 2.8 (tests and selection); Wilke et al. 2001 (IDP trend)"})
    _write_csv(rhythm_table(doc, entries), out["table"])
    write_json(out["selection"], doc)
    plot_rhythm(runs, EVALUATED_LEVELS, out["figure"])
    log.info("rhythm selection: %s (%s)", doc["selected"], doc["reason"])
    return doc
