"""Performance figures of the passive L1–S1 model: ``python -m sim.benchmarks.passive [--out JSON]`` (``make bench``).

Today's path (the behaviour before the modified-Newton rule "projected" and the implicit-step
predictor: refactorise whenever the residual falls by less than ``refactor_ratio``, implicit steps
start at x_n) and the new path (the defaults), both with the compiled kernels and CHOLMOD, are
measured in the same run, each in its own forked process (so the peak memory is per path);
``--reference`` adds the numpy-kernel / SuperLU path. Figures: one residual-only assembly, one
residual + tangent assembly, one factorisation of all blocks with the condensation (the first,
with CHOLMOD's symbolic analyses, separately), one condensed solve, a complete 7.5 N m flexion +
500 N follower-load static solve from the reference state (time, iterations, factorisations, RSS
growth, final configuration) and ``--steps`` implicit backward-Euler steps on a load ramp (first
step; mean of the later steps that kept the factors; mean of all later steps, refactorisations
amortised). "Where the time goes": the workspace's phase timers (residual, tangent, factorisation,
solve, other) per static solve and per implicit step. The targets table gives today / new / ratio /
target per figure, ``agreement`` the largest configuration difference of the new path from today's.
The machine's load average (before and after) is recorded with the figures; nothing here is a
timed assertion.
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import multiprocessing
import os
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from preprocessing.core.fileio import write_json
from preprocessing.passive.passive_model import load_passive_spine
from sim import fe
from sim.fe.meshgen import box_hex8
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, moment_in_load_frame
from sim.model.spine import SpineOptions, build_spine_model
from sim.solver import newton as solver

log = logging.getLogger(__name__)


def status_MB(field: str = "VmRSS") -> float:
    """A memory figure of this process from /proc/self/status (``VmRSS`` resident, ``VmHWM`` peak) [MB];
    NaN where the file or the field is missing (not Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def _rss_MB() -> float:
    return status_MB("VmRSS")


def _t(f, *a, repeat=1, **k):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f(*a, **k)
        best = min(best, time.perf_counter() - t0)
    return best, out


#: the paths compared in one run: name -> (element kernels, factorisation, SolverOptions overrides).
#: "today": the behaviour before the modified-Newton rule and the step predictor (refactorise whenever
#: the residual falls by less than refactor_ratio; implicit steps start at x_n); "new": the defaults;
#: "reference" (``--reference``): the numpy kernels with SciPy SuperLU and today's rule.
PATHS = {"today": ("compiled", "cholmod", {"refactor_rule": "ratio", "step_predictor": False}),
         "new": ("compiled", "cholmod", {})}
REFERENCE_PATH = ("numpy", "superlu", {"refactor_rule": "ratio", "step_predictor": False})

#: figure -> (key in the per-path results, target [s]) of the performance targets table
TARGETS = {"residual only, full L1-S1 model": ("assembly_residual_only_s", 0.010),
           "residual + tangent": ("assembly_residual_tangent_s", 0.060),
           "factorisation (5 discs + condensation)": ("factorisation_s", 0.25),
           "implicit step, reused factors (passive)": ("implicit_step_reuse_mean_s", 0.05),
           "implicit step, mean of all steps after the first": ("implicit_step_mean_s", 0.05),
           "static solve 7.5 N m + 500 N": ("static_solve_s", 8.0)}

_PHASES = ("residual_s", "tangent_s", "factorisation_s", "solve_s")


def _phases(stats: dict, stats0: dict, total: float, n: int) -> dict:
    """Seconds per unit (n units) spent in residual-only assembly, residual + tangent assembly,
    factorisation and condensed solves, the rest ("other": line search bookkeeping, kinematics,
    state updates), and the counts."""
    out = {k: (stats[k] - stats0.get(k, 0.0)) / n for k in _PHASES}
    out["other_s"] = total / n - sum(out.values())
    out["total_s"] = total / n
    for k in ("assemblies", "factorisations", "solves"):
        out[k] = (stats[k] - stats0.get(k, 0)) / n
    return out


def path_figures(geometry: str, options: SpineOptions, kernels: str, factorisation: str, steps: int, h: float,
                 moment_Nm: float, follower_N: float, overrides: dict | None = None) -> dict:
    """All figures of one path (element kernels, factorisation back end, SolverOptions overrides),
    in the calling process."""
    overrides = dict(overrides or {})
    out: dict = {"kernels": kernels, "factorisation": factorisation, "solver_overrides": overrides}
    t0 = time.perf_counter()
    data = load_passive_spine(geometry)
    out["load_data_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = build_spine_model(data, dataclasses.replace(options, kernels=kernels))
    out["build_model_s"] = time.perf_counter() - t0
    out["rigid_dofs"] = model.n_rigid
    out["free_fe_dofs"] = model.n_free_dofs
    out["disc_elements"] = int(sum(b.solid.n_elements for b in model.blocks if b.kind == "disc"))
    out["facet_elements"] = int(sum(b.solid.n_elements for b in model.blocks if b.kind == "facet"))
    # 3 load steps: 22 factorisations for 7.5 N m flexion + 500 N FL from the reference (4: 27, 2: 54 with cut-backs)
    opts = solver.SolverOptions(load_steps=3, factorisation=factorisation, **overrides)
    t0 = time.perf_counter()
    # the reference state with the defaults, so that both paths start from the same state
    ref, rref = solver.reference_state(model, solver.new_workspace(model),
                                       solver.SolverOptions(load_steps=3, factorisation=factorisation))
    out["reference_solve_s"] = time.perf_counter() - t0
    out["reference_iterations"] = rref.iterations
    ws = solver.new_workspace(model)
    load = LoadCase("flexion+FL", moment_Nm=moment_in_load_frame(model, moment_Nm, "flexion"), follower_N=follower_N)
    half = StepInputs(load_factor=0.5)
    out["assembly_residual_only_s"], _ = _t(solver.assemble, model, ws, ref, load, half, False, repeat=5)
    out["assembly_residual_tangent_s"], asm = _t(solver.assemble, model, ws, ref, load, half, True, repeat=3)
    t0 = time.perf_counter()
    solver.factorise(model, ws, asm, factorisation)
    out["factorisation_first_s"] = time.perf_counter() - t0          # incl. CHOLMOD's symbolic analyses
    out["factorisation_s"], fac = _t(solver.factorise, model, ws, asm, factorisation, repeat=3)
    out["condensed_solve_s"], _ = _t(solver.solve_condensed, model, ws, fac, asm.R_r, [e.R_f for e in asm.blocks],
                                     repeat=5)
    # full static solve
    ws2 = solver.new_workspace(model)
    rss0 = _rss_MB()
    t0 = time.perf_counter()
    st2, r = solver.solve_static(model, ws2, ref, load, opts, lam_start=0.0, lam_end=1.0)
    out["static_solve_s"] = time.perf_counter() - t0
    out["static_rss_increase_MB"] = _rss_MB() - rss0
    out["static_converged"] = r.converged
    out["static_load_steps"] = r.steps
    out["static_iterations"] = r.iterations
    out["static_residual_histories"] = [x["history"] for x in r.history]
    out["static_factorisations"] = ws2.stats["factorisations"]
    out["static_final_q"] = [float(v) for v in st2.q]         # the paths agree to the solver tolerance
    out["static_where_the_time_goes"] = _phases(ws2.stats, {}, out["static_solve_s"], 1)
    # implicit steps: forward-dynamic use, the load ramped over 500 steps from the reference state at rest
    ws3 = solver.new_workspace(model)
    st3 = ref
    times, iters, refs = [], [], []
    stats1 = None
    for k in range(1, steps + 1):
        if k == 2:
            stats1 = dict(ws3.stats)
        st3, info = solver.implicit_step(model, ws3, st3, load, StepInputs(load_factor=k / 500.0, h=h), opts)
        times.append(info.seconds)
        iters.append(info.iterations)
        refs.append(info.refactorisations)
    later = np.array(times[1:])
    reuse = later[np.array(refs[1:], int) == 0] if later.size else later
    out["implicit_step_h_s"] = h
    out["implicit_step_load_ramp"] = "lambda = k/500 (7.5 N m flexion + 500 N FL)"
    out["implicit_step_first_s"] = times[0]
    # steps 2.. that kept the factors, and all steps 2.. (the refactorisations amortised)
    out["implicit_step_reuse_mean_s"] = float(reuse.mean()) if reuse.size else float("nan")
    out["implicit_step_mean_s"] = float(later.mean()) if later.size else float("nan")
    out["implicit_step_seconds"] = times
    out["implicit_step_iterations"] = iters
    out["implicit_step_refactorisations"] = refs
    out["implicit_step_final_q"] = [float(v) for v in st3.q]
    if stats1 is not None:
        out["implicit_step_where_the_time_goes"] = _phases(ws3.stats, stats1, float(later.sum()), steps - 1)
    out["cholmod_reanalyses"] = int(sum(S.stats["reanalyses"] for w in (ws, ws2, ws3) for S in w.solvers.values()))
    out["cholmod_fallbacks"] = int(sum(S.stats["fallbacks"] for w in (ws, ws2, ws3) for S in w.solvers.values()))
    out["peak_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024   # whole process, incl. SDF grids
    return out


def run(geometry: str | Path, options: SpineOptions = SpineOptions(), steps: int = 12, h: float = 0.01,
        moment_Nm: float = 7.5, follower_N: float = 500.0, with_scaling: bool = False,
        with_reference: bool = False) -> dict:
    """Today's path and the new path measured in the same run, each in its own process so that the
    peak memory is per path; returns both, their ratios and the targets table. The processes are
    forked (not spawned: a spawned child would re-run the calling script, e.g. a Snakemake script,
    as its main module); the caller has loaded no data and the children build their own model."""
    out: dict = {"machine": {"cpus": os.cpu_count(), "load_average_1_5_15": list(os.getloadavg())}}
    ctx = multiprocessing.get_context("fork")
    paths = dict(PATHS, **({"reference": REFERENCE_PATH} if with_reference else {}))
    for name, (kernels, fac, over) in paths.items():
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as ex:
            out[name] = ex.submit(path_figures, str(geometry), options, kernels, fac, steps, h, moment_Nm,
                                  follower_N, over).result()
        log.info("%s path (%s kernels, %s): static solve %.1f s", name, kernels, fac, out[name]["static_solve_s"])
    out["machine"]["load_average_after"] = list(os.getloadavg())
    table = []
    for fig, (key, target) in TARGETS.items():
        a, b = out["today"][key], out["new"][key]
        table.append({"figure": fig, "key": key, "today_s": a, "new_s": b, "ratio_today_over_new": a / b,
                      "target_s": target, "met": bool(b <= target)})
    out["targets"] = table
    out["where_the_time_goes"] = {p: {"static_solve": out[p]["static_where_the_time_goes"],
                                      "implicit_step": out[p].get("implicit_step_where_the_time_goes")}
                                  for p in paths}
    # the new path's results against today's: max |Δq| of the static solve and of the last implicit step
    out["agreement"] = {k: float(np.abs(np.subtract(out["new"][k], out["today"][k])).max())
                        for k in ("static_final_q", "implicit_step_final_q")}
    if with_scaling:
        out["scaling"] = scaling()
    return out


def scaling(sizes=(12, 17, 24, 34), layers: int = 6) -> list[dict]:
    """How one disc block's cost grows with its element count: structured disc-like slabs
    (45 × 35 × 10 mm, ``layers`` hex8 through the height, end faces fixed, nucleus material) at a
    slightly perturbed state; residual+tangent evaluation and the symmetric-mode splu of K_ff."""
    rows = []
    for n in sizes:
        X, conn = box_hex8((n, int(round(n * 35 / 45)), layers), (0.045, 0.035, 0.010))
        solid = fe.prepare(X, conn, "hex8", np.zeros(len(conn), np.int64), (fe.NP,), source="scaling slab")
        x = X + np.random.default_rng(0).normal(scale=2e-5, size=X.shape)
        te, r = _t(fe.evaluate, solid, x, True, repeat=2)
        free = np.flatnonzero((X[:, 2] > 1e-9) & (X[:, 2] < 0.010 - 1e-9))
        fd = solver._dofs(free)
        K = sp.csr_matrix(r.K)[fd][:, fd]
        tf, lu = _t(solver.factorise_block, K, repeat=2)
        rows.append({"elements": int(len(conn)), "free_dofs": int(fd.size), "evaluate_tangent_s": te,
                     "splu_s": tf, "lu_nnz": int(lu.L.nnz + lu.U.nnz)})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--geometry", default="resources/vhp_lss/geometry")
    p.add_argument("--sdf-cache", default="results/passive/sdf_grids",
                   help="directory of the signed-distance grids (rule passive_sdf_grids; built here if missing)")
    p.add_argument("--steps", type=int, default=12, help="implicit steps timed")
    p.add_argument("--reference", action="store_true",
                   help="also measure the numpy-kernel / SuperLU reference path (slow: about 3x today's)")
    p.add_argument("--scaling", action="store_true", help="also time structured disc-like slabs of growing size")
    p.add_argument("--out", default="results/passive/benchmark.json", help="write the figures as JSON here")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    Path(a.sdf_cache).mkdir(parents=True, exist_ok=True)
    res = run(a.geometry, SpineOptions(sdf_cache_dir=a.sdf_cache), steps=a.steps, with_scaling=a.scaling,
              with_reference=a.reference)
    print(f"machine: {res['machine']}")
    print(f"{'figure':42s} {'today':>9s} {'new':>9s} {'ratio':>6s} {'target':>8s}")
    for r in res["targets"]:
        print(f"{r['figure']:42s} {r['today_s']:9.4f} {r['new_s']:9.4f} {r['ratio_today_over_new']:6.2f} "
              f"{r['target_s']:8.3f}")
    print("where the time goes (s per static solve / per implicit step with reused factors):")
    for p_, w in res["where_the_time_goes"].items():
        for unit, ph in w.items():
            if ph:
                print(f"  {p_:6s} {unit:14s} " + "  ".join(f"{k[:-2]} {ph[k]:.3f}" for k in
                                                           ("residual_s", "tangent_s", "factorisation_s",
                                                            "solve_s", "other_s", "total_s")))
    print(f"agreement new vs today (max |dq|): {res['agreement']}")
    for p_ in res["where_the_time_goes"]:
        print(f"  {p_:6s} peak RSS {res[p_]['peak_rss_MB']:.0f} MB")
    if a.out:
        write_json(a.out, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
