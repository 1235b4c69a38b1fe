"""Stage functions of the passive workflow rules (called by the thin workflow/scripts/passive_*.py).

``cfg`` is the schema-validated ``passive:`` section (workflow/schemas/passive.schema.yaml, defaults
filled in): every key is present, no fallbacks here.
"""
from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

from tqdm import tqdm

from analysis.figures.passive import plot_rom
from preprocessing.acquisition import reference_data
from preprocessing.core.errors import LSSInputError
from preprocessing.core.fileio import atomic_path, write_json
from preprocessing.passive.passive_model import load_passive_spine
from sim.benchmarks.passive import run as run_benchmark
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, moment_in_load_frame
from sim.model.outputs import write_vtus
from sim.model.spine import SpineOptions, build_spine_model
from sim.solver.newton import SolverOptions, assemble, new_workspace, reference_state, solve_static
from sim.studies.checks import compression_check, follower_idp, segment_moment_checks, verification_table
from sim.studies.follower_path import (PathOptimisation, optimise_follower_path, path_table, read_follower_shift,
                                       rotation_table)
from sim.studies.rom import compare, default_cases, run_rom

log = logging.getLogger(__name__)


def _geometry(record: str | Path) -> Path:
    """The verified passive-model geometry: every file of the record is checked against its hash first."""
    reference_data.verify_record(record)
    return reference_data.vhp_geometry(Path(record).parent)


def options_from_config(cfg: dict, sdf_grids: str | Path | None = None,
                        follower_path: str | Path | None = None) -> tuple[SpineOptions, SolverOptions]:
    """Model and solver options from the validated section; ``sdf_grids``: the directory of the
    signed-distance grids (output of rule passive_sdf_grids); ``follower_path``: the guide table of
    rule passive_follower_path, required when ``passive.follower_path`` is "optimised" (ignored for
    "lssbase": the LSSBase.java particles)."""
    so = dataclasses.replace(SpineOptions.from_mapping(cfg), sdf_cache_dir=None if sdf_grids is None else str(sdf_grids))
    if cfg["follower_path"] == "optimised":
        if follower_path is None:
            raise LSSInputError("config/config.yaml", "key 'passive.follower_path' is 'optimised' but no guide table "
                                "of rule passive_follower_path was given", expected="results/passive/follower_path.csv")
        so = dataclasses.replace(so, follower_x_shift_mm=read_follower_shift(follower_path))
    return so, SolverOptions.from_mapping(cfg)


def path_settings(cfg: dict) -> PathOptimisation:
    return PathOptimisation(forces_N=tuple(float(f) for f in cfg["follower_path_forces_N"]),
                            bound_mm=float(cfg["follower_path_bound_mm"]),
                            regularisation_deg2_per_mm2=float(cfg["follower_path_regularisation_deg2_per_mm2"]))


def run_passive_follower_path(record, sdf_grids, cfg: dict, out: dict) -> dict:
    """Optimise the follower guide particles (sim.studies.follower_path); ``out``: path (guide table),
    rotations (per level and L1-S1, both paths, each force), record (JSON: objective, history)."""
    so = dataclasses.replace(SpineOptions.from_mapping(cfg), sdf_cache_dir=str(sdf_grids))
    opts = SolverOptions.from_mapping(cfg)
    settings = path_settings(cfg)
    res = optimise_follower_path(load_passive_spine(_geometry(record)), so, opts, settings)
    with atomic_path(out["path"]) as tmp:
        path_table(res.shift_mm).to_csv(tmp, index=False, float_format="%.6g")
    rot = rotation_table(res)
    with atomic_path(out["rotations"]) as tmp:
        rot.to_csv(tmp, index=False, float_format="%.6g")
    tot = rot[rot.level == "L1-S1"]
    rec = {"method": "sagittal guide shifts minimising the squared intersegmental rotations under the "
                     "follower load alone (Patwardhan et al. 1999, Spine 24:1003)",
           "settings": dataclasses.asdict(settings), "shift_mm": dict(res.shift_mm),
           "objective_before_deg2": res.objective_before, "objective_after_deg2": res.objective_after,
           "L1-S1_flexion_deg": {f"{r.path}@{r.follower_N:g}N": r.flexion_deg for r in tot.itertuples()},
           "all_converged": bool(all(res.converged.values())), "history": list(res.history),
           "seconds": round(res.seconds, 1)}
    write_json(out["record"], rec)
    log.info("follower path: shifts %s mm; L1-S1 %s", rec["shift_mm"], rec["L1-S1_flexion_deg"])
    return rec


def run_passive_sdf_grids(record, cfg: dict, out_dir) -> None:
    """Build the full model once with the configured facet variant and SDF grid: every grid the
    passive rules need is written to ``out_dir`` (deterministic: same meshes, same values)."""
    so = dataclasses.replace(SpineOptions.from_mapping(cfg), sdf_cache_dir=str(out_dir))
    t0 = time.perf_counter()
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    build_spine_model(load_passive_spine(_geometry(record)), so)
    log.info("SDF grids in %s: %d files, %.1f s", out_dir, len(list(Path(out_dir).glob("*.npz"))),
             time.perf_counter() - t0)


def select_cases(cfg: dict) -> list:
    """The ROM cases of ``passive.cases`` (names), in the order of :func:`sim.studies.rom.default_cases`."""
    cases = default_cases(float(cfg["moment_Nm"]), float(cfg["follower_N"]), bool(cfg["combined_modes"]))
    known = {c.name for c in cases}
    unknown = [n for n in cfg["cases"] if n not in known]
    if unknown:
        raise LSSInputError("config/config.yaml", f"key 'passive.cases': unknown or disabled case(s) {unknown}",
                            expected=", ".join(sorted(known)))
    return [c for c in cases if c.name in set(cfg["cases"])]


def run_passive_rom(record, sdf_grids, cfg: dict, out: dict, reference_table: str | Path | None = None,
                  comparison: str | Path | None = None, follower_path: str | Path | None = None) -> None:
    so, opts = options_from_config(cfg, sdf_grids, follower_path)
    t0 = time.perf_counter()
    model = build_spine_model(load_passive_spine(_geometry(record)), so)
    ref, rres = reference_state(model, new_workspace(model), opts)
    log.info("reference state: %d iterations, residual history %s", rres.iterations, rres.history[-1]["history"])
    cases = select_cases(cfg)
    bar = tqdm(total=len(cases), desc="ROM cases")
    partial = Path(out["rom"]).with_suffix(".partial.csv")      # progress file, removed when done
    rom = run_rom(model, ref, cases, opts, int(cfg["output_steps"]), progress=lambda c: bar.update(1),
                  workers=int(cfg["workers"]), partial=partial)
    bar.close()
    with atomic_path(out["rom"]) as tmp:
        rom.to_csv(tmp, index=False, float_format="%.6g")
    partial.unlink(missing_ok=True)
    plot_rom(rom, out["curves"], out["levels"])
    if reference_table is not None and Path(reference_table).exists():
        cmp = compare(rom, reference_table)
        with atomic_path(comparison) as tmp:
            cmp.to_csv(tmp, index=False, float_format="%.6g")
        log.info("compared with %s: %d matching rows", reference_table, len(cmp))
    # VTU fields of the flexion + FL state
    ws = new_workspace(model)
    load = LoadCase("flexion+FL", moment_Nm=moment_in_load_frame(model, float(cfg["moment_Nm"]), "flexion"),
                    follower_N=float(cfg["follower_N"]))
    st, _ = solve_static(model, ws, ref, load, opts, lam_start=0.0, lam_end=1.0, raise_on_failure=False)
    Path(out["vtu"]).mkdir(parents=True, exist_ok=True)
    write_vtus(model, assemble(model, ws, st, load, StepInputs(st.load_factor), tangent=False), out["vtu"])
    full = rom[rom.moment_Nm == rom.groupby("case").moment_Nm.transform("last")]     # last recorded increment
    combined = full[full.case.str.startswith("combined_")]
    summary = {"cases": len(cases), "all_converged": bool(rom.converged.all()), "seconds": time.perf_counter() - t0,
               "reference_iterations": rres.iterations,
               "L1-S1_at_full_moment": {r.case: {"flexion_deg": r.flexion_deg, "lateral_bending_deg": r.lateral_bending_deg,
                                                 "axial_rotation_deg": r.axial_rotation_deg, "idp_L45_MPa": r.idp_MPa,
                                                 "facet_force_N": r.facet_force_N, "moment_Nm": r.moment_Nm}
                                        for r in full[full.level == "L1-S1"].itertuples()},
               # combined modes (Dreischarf et al. 2014 compare L1-L5 rotations and the L4/5 IDP): rotation per
               # level, L1-L5 and L1-S1 beside the IDP of that level's disc (ranges: L4/5)
               "combined_cases": {c: {"moment_Nm": float(g.moment_Nm.iloc[0]), "follower_N": float(g.follower_N.iloc[0]),
                                      "levels": {r.level: {"flexion_deg": r.flexion_deg,
                                                           "lateral_bending_deg": r.lateral_bending_deg,
                                                           "axial_rotation_deg": r.axial_rotation_deg,
                                                           "idp_MPa": r.idp_MPa, "facet_left_N": r.facet_left_N,
                                                           "facet_right_N": r.facet_right_N}
                                                 for r in g.itertuples()}}
                                  for c, g in combined.groupby("case", sort=False)},
               "follower_path": cfg["follower_path"], "follower_x_shift_mm": dict(so.follower_x_shift_mm)}
    write_json(out["summary"], summary)


def run_passive_idp_checks(record, sdf_grids, cfg: dict, out_path, verification_path=None,
                           follower_path: str | Path | None = None) -> None:
    so, opts = options_from_config(cfg, sdf_grids, follower_path)
    data = load_passive_spine(_geometry(record))
    res = {}
    bar = tqdm(total=3, desc="passive checks")
    res["compression_L45"] = compression_check(data, so, opts, float(cfg["compression_force_N"]))
    bar.update(1)
    res["segment_L45_moments"] = segment_moment_checks(data, so, opts, float(cfg["moment_Nm"]))
    bar.update(1)
    model = build_spine_model(data, so)
    ref, rres = reference_state(model, new_workspace(model), opts)
    res["reference_state"] = {"iterations": rres.iterations, "history": rres.history}
    res["follower_500N"] = follower_idp(model, ref, opts, 500.0)
    bar.update(1)
    bar.close()
    write_json(out_path, res)
    if verification_path is not None:
        with atomic_path(verification_path) as tmp:
            verification_table(res).to_csv(tmp, index=False, float_format="%.4g")


def run_passive_benchmark(record, sdf_grids, cfg: dict, out_path) -> None:
    # the benchmark times the model of LSSBase.java (its follower particles), whatever the configured path
    so = dataclasses.replace(SpineOptions.from_mapping(cfg), sdf_cache_dir=str(sdf_grids))
    res = run_benchmark(_geometry(record), so, steps=int(cfg["benchmark_steps"]))
    write_json(out_path, res)
    for t in res.get("targets", []):
        log.info("benchmark %-45s today %9.4f s  new %9.4f s  ratio %5.2f  target %g s", t["figure"],
                 t["today_s"], t["new_s"], t["ratio_today_over_new"], t["target_s"])
