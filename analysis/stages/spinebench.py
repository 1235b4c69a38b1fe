"""Stage function of the SpineBench rule (``workflow/rules/spinebench.smk``): read the SpineBench tests
(farghea/SpineBench, CC BY-NC 4.0) of the configured categories, map them to simulations of the
passive model, run the simulations and write the scorecard, the summary, the simulation records,
the figure and a summary page for the report.

``passive_cfg`` is the schema-validated ``passive:`` section (model and solver options, unchanged:
nothing is tuned to the scorecard); ``cfg`` the validated ``spinebench:`` section.
"""
from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from analysis.figures.idp_diagnosis import plot_idp_diagnosis
from analysis.figures.spinebench import plot_scorecard
from analysis.idp_diagnosis import DiagnosisSettings, diagnose
from analysis.spinebench import not_applicable_reasons, scorecard, summary_by_category
from preprocessing.acquisition import reference_data
from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path, write_json, write_text
from preprocessing.passive.passive_model import load_passive_spine
from preprocessing.spinebench.reader import read_tests
from sim.model.spine import LEVELS, SpineOptions
from sim.solver.newton import SolverOptions
from sim.studies.follower_path import read_follower_shift
from sim.studies.spinebench import add_simulation, evaluate, plan, run_simulations

log = logging.getLogger(__name__)

SIMULATION_COLUMNS = ("simulation", "levels", "preload", "preload_N", "direction", "station", "level", "flexion_deg",
                      "lateral_bending_deg", "axial_rotation_deg", "idp_MPa", "idp_volume_mean_MPa", "facet_left_N", "facet_right_N",
                      "facet_sum_N", "disc_height_mm", "converged", "iterations", "seconds")
CITATION = ("SpineBench: F. Ghezelbash, github.com/farghea/SpineBench, CC BY-NC 4.0 (research and education use "
            "with attribution; no commercial use). Each test cites its original study (column source).")


def select_tests(tests, cfg: dict):
    """The tests of ``spinebench.tests`` (ids; empty: all of the categories)."""
    wanted = list(cfg["tests"])
    if not wanted:
        return tests
    known = {t.id for t in tests}
    unknown = [w for w in wanted if w not in known]
    if unknown:
        raise LSSInputError("config/config.yaml", f"key 'spinebench.tests': unknown test id(s) {unknown}",
                            expected="ids of the tests in the configured categories")
    return [t for t in tests if t.id in set(wanted)]


def simulation_table(sims, results: dict) -> pd.DataFrame:
    rows = []
    for s in sims:
        for r in results.get(s.key, []):
            for lv in list(s.levels) + ["total"]:
                rot = [math.degrees(a) for a in r["rotation_rad"][lv]]
                fl, fr = r["facet_N"].get(lv, (math.nan, math.nan))
                rows.append({"simulation": s.name, "levels": " ".join(s.levels), "preload": s.preload,
                             "preload_N": s.preload_N, "direction": s.direction or "", "station": r["station"],
                             "level": lv, "flexion_deg": rot[0], "lateral_bending_deg": rot[1],
                             "axial_rotation_deg": rot[2], "idp_MPa": r["idp_Pa"].get(lv, math.nan) / 1e6,
                             "idp_volume_mean_MPa": r.get("idp_volume_mean_Pa", {}).get(lv, math.nan) / 1e6,
                             "facet_left_N": fl, "facet_right_N": fr, "facet_sum_N": fl + fr,
                             "disc_height_mm": r["disc_height_m"].get(lv, math.nan) * 1e3,
                             "converged": r["converged"], "iterations": r["iterations"], "seconds": r["seconds"]})
    return pd.DataFrame(rows, columns=list(SIMULATION_COLUMNS))


def follower_diagnosis(sims: pd.DataFrame, forces) -> pd.DataFrame:
    """The follower load alone on L1–S1 (the model's follower path): rotation per level and L1–S1 total,
    facet force of the left and right joint and their sum, IDP and disc height, at each force."""
    d = sims[(sims["simulation"] == "L1-S1_follower_ramp") & (sims["station"].isin(list(forces)))]
    return d.drop(columns=["simulation", "levels", "preload", "preload_N", "direction"]).rename(
        columns={"station": "follower_N"}).reset_index(drop=True)


def summary_page(summary: pd.DataFrame, na_tests: pd.DataFrame, card: pd.DataFrame, record: dict,
                 diag: pd.DataFrame, idp_table: pd.DataFrame | None = None) -> str:
    lines = ["# SpineBench scorecard of the passive model", "", CITATION, "",
             f"{record['tests']} tests, {record['rows']} data rows; {record['simulations']} simulations "
             f"({record['simulation_seconds']:.0f} s, {record['workers']} workers). Model and material parameters "
             "as configured (passive section); nothing is tuned to the scorecard.", "",
             "Facet force = sum of |contact force| over the contact nodes of ONE joint (left or right, per the "
             "row's side; rows without a side: mean of the two joints = per joint; 'all facets' rows: the sum). "
             "simulations.csv and follower_diagnosis.csv give facet_left_N, facet_right_N and facet_sum_N.", "",
             f"Follower path: {record['follower_path']} (sagittal guide shifts [mm]: "
             f"{record['follower_x_shift_mm'] or 'none, LSSBase.java particles'}).", "",
             "## Passed / applicable per category", "",
             "  category                   tests pass/appl   rows pass/appl   median |norm. diff.|"]
    for r in summary.itertuples():
        lines.append(f"  {r.category:<26} {r.tests:>5} {r.tests_passed:>4}/{r.tests_applicable:<4}   "
                     f"{r.rows_passed:>5}/{r.rows_applicable:<6}  {r.median_abs_normalised_difference:>8.3g}")
    lines += ["", "## Tests judged not applicable (reason, rows)", ""]
    for t, g in na_tests.groupby("test_id", sort=True):
        lines.append(f"  {t}: " + "; ".join(f"{r.reason} ({r.rows})" for r in g.itertuples()))
    if len(diag):
        lines += ["", "## Follower load alone, L1-S1, the model's follower path (measurement, no tuning)", "",
                  "  follower_N level  flexion_deg  lat_bend_deg  axial_rot_deg  facet_L_N  facet_R_N  facet_sum_N"]
        for r in diag.itertuples():
            lines.append(f"  {r.follower_N:>9g} {r.level:<6} {r.flexion_deg:>11.3f} {r.lateral_bending_deg:>13.3f} "
                         f"{r.axial_rotation_deg:>14.3f} {r.facet_left_N:>10.1f} {r.facet_right_N:>10.1f} "
                         f"{r.facet_sum_N:>12.1f}")
    if idp_table is not None and len(idp_table):
        v = idp_table.set_index(["case", "quantity"])["value"]
        qs = ("idp_node_mean", "idp_volume_mean", "idp_central", "np_volume_change", "np_pressure_anterior_half",
              "np_pressure_posterior_half", "axial_force_disc", "axial_force_facets", "axial_force_ligaments",
              "cor_minus_np_centroid_ap_mm", "cor_minus_np_centroid_up_mm")
        cases = [c for c in dict.fromkeys(idp_table["case"]) if c != "reference"]
        lines += ["", f"## IDP diagnosis, isolated {idp_table['level'].iloc[0]} (measurement, no tuning)", "",
                  "  " + f"{'quantity':<30}" + "".join(f"{c:>24}" for c in cases)]
        for q in qs:
            lines.append("  " + f"{q:<30}" + "".join(f"{v.get((c, q), float('nan')):>24.4g}" for c in cases))
    app = card[card["applicable"]]
    failed_sims = sorted({r for r in app["reason"] if r})
    if failed_sims:
        lines += ["", "## Applicable rows without a model value", ""] + [f"  {r}" for r in failed_sims]
    return "\n".join(lines) + "\n"


def run_spinebench(record: str | Path, sdf_grids: str | Path, passive_cfg: dict, cfg: dict, out: dict,
                   follower_path: str | Path | None = None) -> dict:
    """Read, map, simulate, score; ``out``: scorecard, summary, simulations, not_applicable,
    follower_diagnosis, idp_diagnosis (+ idp_diagnosis_figure), figure, page (markdown), record (JSON)
    paths; ``follower_path``: the guide table of rule passive_follower_path (required when
    ``passive.follower_path`` is "optimised")."""
    t0 = time.perf_counter()
    root = Path(record).parent / "spinebench"
    tests = select_tests(read_tests(root, tuple(cfg["categories"])), cfg)
    p = plan(tests, int(cfg["max_range_levels"]), float(cfg["max_increment_Nm"]), float(cfg["max_increment_N"]))
    log.info("%d tests, %d rows, %d mapped, %d simulations", len(tests), len(p.measurements),
             sum(m.applicable for m in p.measurements), len(p.simulations))
    diag_N = [float(f) for f in cfg["diagnosis_follower_N"]]
    if diag_N:                       # the follower load alone on L1-S1 (posture, facet force per joint)
        p = dataclasses.replace(p, simulations=add_simulation(p.simulations, LEVELS, "follower", diag_N,
                                                              float(cfg["max_increment_N"])))
    options = dataclasses.replace(SpineOptions.from_mapping(passive_cfg), sdf_cache_dir=str(sdf_grids))
    if passive_cfg["follower_path"] == "optimised":
        if follower_path is None:
            raise LSSInputError("config/config.yaml", "key 'passive.follower_path' is 'optimised' but no guide table "
                                "of rule passive_follower_path was given", expected="results/passive/follower_path.csv")
        options = dataclasses.replace(options, follower_x_shift_mm=read_follower_shift(follower_path))
    opts = SolverOptions.from_mapping(passive_cfg)
    data = load_passive_spine(reference_data.vhp_geometry(Path(record).parent))
    bar = tqdm(total=len(p.simulations), desc="SpineBench simulations")
    partial = Path(out["simulations"]).with_suffix(".partial.jsonl")    # progress file, removed when done
    partial.parent.mkdir(parents=True, exist_ok=True)
    partial.write_text("")

    def done(sim, rows):
        bar.update(1)
        with partial.open("a") as fh:
            fh.write(json.dumps({"simulation": dataclasses.asdict(sim), "records": rows}) + "\n")
    t1 = time.perf_counter()
    results = run_simulations(data, options, opts, p.simulations, workers=int(cfg["workers"]), progress=done)
    bar.close()
    sim_seconds = time.perf_counter() - t1
    values = {(m.test_id, m.row): evaluate(m, results) for m in p.measurements if m.applicable}
    card = scorecard(p.measurements, tests, values)
    summary = summary_by_category(card, cfg["categories"])
    na_tests = not_applicable_reasons(card)
    sims = simulation_table(p.simulations, results)
    diag = follower_diagnosis(sims, diag_N)
    for key, df in (("scorecard", card), ("summary", summary), ("simulations", sims), ("not_applicable", na_tests),
                    ("follower_diagnosis", diag)):
        with atomic_path(out[key]) as tmp:
            df.to_csv(tmp, index=False, float_format="%.6g")
    plot_scorecard(card, out["figure"])
    # IDP diagnosis of the isolated L4/5 segment (compression alone, + flexion, + extension; no tuning)
    idp_table, _ = diagnose(data, options, opts, DiagnosisSettings(force_N=float(passive_cfg["compression_force_N"]),
                                                                 moment_Nm=float(passive_cfg["moment_Nm"])))
    with atomic_path(out["idp_diagnosis"]) as tmp:
        idp_table.to_csv(tmp, index=False, float_format="%.6g")
    plot_idp_diagnosis(idp_table, out["idp_diagnosis_figure"])
    rec = {"tests": len(tests), "rows": len(card), "rows_applicable": int(card["applicable"].sum()),
           "simulations": len(p.simulations), "simulation_seconds": round(sim_seconds, 1),
           "seconds": round(time.perf_counter() - t0, 1), "workers": int(cfg["workers"]),
           "stations": int(sum(len(s.stations) for s in p.simulations)),
           "not_converged_simulations": sorted(s.name for s in p.simulations
                                               if not all(r["converged"] for r in results.get(s.key, [])) or
                                               len(results.get(s.key, [])) < len(s.stations)),
           "by_category": summary.to_dict(orient="records"), "citation": CITATION,
           "follower_path": passive_cfg["follower_path"], "follower_x_shift_mm": dict(options.follower_x_shift_mm)}
    write_text(out["page"], summary_page(summary, na_tests, card, rec, diag, idp_table))
    partial.unlink(missing_ok=True)
    write_json(out["record"], rec)
    log.info("scorecard: %s", "; ".join(f"{r.category} {r.rows_passed}/{r.rows_applicable} rows, "
                                       f"{r.tests_passed}/{r.tests_applicable} tests" for r in summary.itertuples()))
    return rec
