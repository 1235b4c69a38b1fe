"""Stage functions of the passive workflow rules (called by the thin workflow/scripts/passive_*.py).

``cfg`` is the schema-validated ``passive:`` section (workflow/schemas/passive.schema.yaml, defaults
filled in): every key is present, no fallbacks here.
"""
from __future__ import annotations

import dataclasses
import json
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
from sim.studies.rom import compare, default_cases, run_rom

log = logging.getLogger(__name__)


def _geometry(record: str | Path) -> Path:
    return reference_data.vhp_geometry(Path(record).parent)


def options_from_config(cfg: dict, sdf_grids: str | Path | None = None) -> tuple[SpineOptions, SolverOptions]:
    """Model and solver options from the validated section; ``sdf_grids``: the directory of the
    signed-distance grids (output of rule passive_sdf_grids)."""
    so = dataclasses.replace(SpineOptions.from_mapping(cfg), sdf_cache_dir=None if sdf_grids is None else str(sdf_grids))
    return so, SolverOptions.from_mapping(cfg)


def run_sdf_stage(record, cfg: dict, out_dir) -> None:
    """Build the full model once with the configured facet variant and SDF grid: every grid the
    passive rules need is written to ``out_dir`` (deterministic: same meshes, same values)."""
    so, _ = options_from_config(cfg, out_dir)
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


def run_rom_stage(record, sdf_grids, cfg: dict, out: dict, reference_table: str | Path | None = None,
                  comparison: str | Path | None = None) -> None:
    so, opts = options_from_config(cfg, sdf_grids)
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
    full = rom.groupby("case").tail(6)
    summary = {"cases": len(cases), "all_converged": bool(rom.converged.all()), "seconds": time.perf_counter() - t0,
               "reference_iterations": rres.iterations,
               "L1-S1_at_full_moment": {r.case: {"flexion_deg": r.flexion_deg, "lateral_bending_deg": r.lateral_bending_deg,
                                                 "axial_rotation_deg": r.axial_rotation_deg, "idp_L45_MPa": r.idp_MPa,
                                                 "facet_force_N": r.facet_force_N, "moment_Nm": r.moment_Nm}
                                        for r in full[full.level == "L1-S1"].itertuples()}}
    write_json(out["summary"], summary)


def run_checks_stage(record, sdf_grids, cfg: dict, out_path, verification_path=None) -> None:
    so, opts = options_from_config(cfg, sdf_grids)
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


def run_benchmark_stage(record, sdf_grids, cfg: dict, out_path) -> None:
    so, _ = options_from_config(cfg, sdf_grids)
    res = run_benchmark(_geometry(record), so, steps=int(cfg["benchmark_steps"]))
    write_json(out_path, res)
    log.info("benchmark: %s", json.dumps({k: v for k, v in res.items() if isinstance(v, (int, float))}))
