"""Stage functions of the passive workflow rules (called by the thin workflow/scripts/passive_*.py)."""
from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from preprocessing.core.fileio import atomic_path, write_json

log = logging.getLogger(__name__)


def _geometry(record: str | Path) -> Path:
    from preprocessing.acquisition import reference_data
    return reference_data.vhp_geometry(Path(record).parent)


def options_from_config(cfg: dict):
    from sim.solver.newton import SolverOptions
    from sim.model.spine import SpineOptions

    so = SpineOptions(facet_variant=cfg.get("facet_variant", "v2_extruded"),
                      contact_stiffness_Pa_per_m=float(cfg.get("contact_stiffness_Pa_per_m", 1e11)),
                      sdf_spacing_m=float(cfg.get("sdf_spacing_m", 0.25e-3)),
                      sdf_margin_m=float(cfg.get("sdf_margin_m", 5.0e-3)),
                      sdf_cache_dir=cfg.get("sdf_cache_dir"))
    opts = SolverOptions(tol_force_N=float(cfg.get("tol_force_N", 1e-3)),
                         max_iterations=int(cfg.get("max_iterations", 25)),
                         load_steps=int(cfg.get("load_steps", 2)),
                         refactor_ratio=float(cfg.get("refactor_ratio", 0.2)),
                         min_step=float(cfg.get("min_step", 1.0 / 256)))
    return so, opts


def run_rom_stage(record, cfg: dict, out: dict, reference_table: str | Path | None = None,
                  comparison: str | Path | None = None) -> None:
    from tqdm import tqdm

    from preprocessing.passive.passive_model import load_passive_spine

    from sim.forces.loads import LoadCase, moment_in_load_frame
    from sim.model.outputs import write_vtus
    from sim.studies.rom import compare, default_cases, plot_rom, run_rom
    from sim.solver.newton import assemble, clone_state, reference_state, solve_static
    from sim.model.spine import build_spine_model

    so, opts = options_from_config(cfg)
    t0 = time.perf_counter()
    model = build_spine_model(load_passive_spine(_geometry(record)), so)
    ref, rres = reference_state(model, opts)
    log.info("reference state: %d iterations, residual history %s", rres.iterations, rres.history[-1]["history"])
    cases = default_cases(float(cfg.get("moment_Nm", 7.5)), float(cfg.get("follower_N", 500.0)),
                          bool(cfg.get("combined_modes", True)))
    bar = tqdm(total=len(cases), desc="ROM cases")
    partial = Path(out["rom"]).with_suffix(".partial.csv")      # progress file, removed when done
    rom = run_rom(model, ref, cases, opts, int(cfg.get("output_steps", 5)), progress=lambda c: bar.update(1),
                  workers=int(cfg.get("workers", 1)), partial=partial)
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
    st = clone_state(ref)
    load = LoadCase("flexion+FL", moment_Nm=moment_in_load_frame(model, float(cfg.get("moment_Nm", 7.5)), "flexion"),
                    follower_N=float(cfg.get("follower_N", 500.0)))
    solve_static(model, st, load, opts, lam_start=0.0, lam_end=1.0, raise_on_failure=False)
    Path(out["vtu"]).mkdir(parents=True, exist_ok=True)
    write_vtus(model, assemble(model, st, load, st.lam, tangent=False), out["vtu"])
    full = rom.groupby("case").tail(6)
    summary = {"cases": len(cases), "all_converged": bool(rom.converged.all()), "seconds": time.perf_counter() - t0,
               "reference_iterations": rres.iterations,
               "L1-S1_at_full_moment": {r.case: {"flexion_deg": r.flexion_deg, "lateral_bending_deg": r.lateral_bending_deg,
                                                 "axial_rotation_deg": r.axial_rotation_deg, "idp_L45_MPa": r.idp_MPa,
                                                 "facet_force_N": r.facet_force_N, "moment_Nm": r.moment_Nm}
                                        for r in full[full.level == "L1-S1"].itertuples()}}
    write_json(out["summary"], summary)


def run_checks_stage(record, cfg: dict, out_path, verification_path=None) -> None:
    from tqdm import tqdm

    from preprocessing.passive.passive_model import load_passive_spine

    from sim.studies.checks import compression_check, follower_idp, segment_moment_checks
    from sim.solver.newton import reference_state
    from sim.model.spine import build_spine_model

    so, opts = options_from_config(cfg)
    data = load_passive_spine(_geometry(record))
    res = {}
    bar = tqdm(total=3, desc="passive checks")
    res["compression_L45"] = compression_check(data, so, opts, float(cfg.get("compression_force_N", 1000.0)))
    bar.update(1)
    res["segment_L45_moments"] = segment_moment_checks(data, so, opts, float(cfg.get("moment_Nm", 7.5)))
    bar.update(1)
    model = build_spine_model(data, so)
    ref, rres = reference_state(model, opts)
    res["reference_state"] = {"iterations": rres.iterations, "history": rres.history}
    res["follower_500N"] = follower_idp(model, ref, opts, 500.0)
    bar.update(1)
    bar.close()
    write_json(out_path, res)
    if verification_path is not None:
        from sim.studies.checks import verification_table
        with atomic_path(verification_path) as tmp:
            verification_table(res).to_csv(tmp, index=False, float_format="%.4g")


def run_benchmark_stage(record, cfg: dict, out_path) -> None:
    from sim.benchmarks.passive import run

    res = run(_geometry(record), cfg.get("sdf_cache_dir"), steps=int(cfg.get("benchmark_steps", 5)))
    write_json(out_path, res)
    log.info("benchmark: %s", json.dumps({k: v for k, v in res.items() if isinstance(v, (int, float))}))
