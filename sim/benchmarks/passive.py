"""Performance figures of the passive L1–S1 model: ``python -m sim.benchmarks.passive [--geometry DIR] [--out JSON]``.

Prints the number of unknowns, the time of one residual+tangent assembly, one factorisation
(per-block splu + Schur complements), one condensed solve, one Newton iteration, a complete
7.5 N m flexion + 500 N follower-load static solve from the reference state (time, iterations,
peak traced memory) and implicit backward-Euler steps (first step, and steps reusing factors).
Also per-block sizes and times, to show what dominates and how it scales with the element count.
"""
from __future__ import annotations

import argparse
import json
import logging
import resource
import time
import tracemalloc
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def _rss_MB() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _t(f, *a, repeat=1, **k):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f(*a, **k)
        best = min(best, time.perf_counter() - t0)
    return best, out


def run(geometry: str | Path, sdf_cache: str | None = None, steps: int = 5, h: float = 0.01,
        moment_Nm: float = 7.5, follower_N: float = 500.0) -> dict:
    import scipy.sparse.linalg as spla

    from preprocessing.passive.passive_model import load_passive_spine

    from sim import fe

    from sim.solver import newton as solver
    from sim.forces.loads import LoadCase, moment_in_load_frame
    from sim.model.spine import SpineOptions, build_spine_model

    out: dict = {}
    t0 = time.perf_counter()
    data = load_passive_spine(geometry)
    out["load_data_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = build_spine_model(data, SpineOptions(sdf_cache_dir=sdf_cache))
    out["build_model_s"] = time.perf_counter() - t0
    out["rigid_dofs"] = model.n_rigid
    out["free_fe_dofs"] = model.n_free_dofs
    out["total_dofs"] = model.n_rigid + model.n_free_dofs
    out["disc_elements"] = int(sum(b.solid.n_elements for b in model.blocks if b.kind == "disc"))
    out["facet_elements"] = int(sum(b.solid.n_elements for b in model.blocks if b.kind == "facet"))
    opts = solver.SolverOptions()
    t0 = time.perf_counter()
    ref, rref = solver.reference_state(model, opts)
    out["reference_solve_s"] = time.perf_counter() - t0
    out["reference_iterations"] = rref.iterations
    st = solver.clone_state(ref)
    load = LoadCase("flexion+FL", moment_Nm=moment_in_load_frame(model, moment_Nm, "flexion"), follower_N=follower_N)
    out["assembly_residual_tangent_s"], asm = _t(solver.assemble, model, st, load, 0.5, True, repeat=3)
    out["assembly_residual_only_s"], _ = _t(solver.assemble, model, st, load, 0.5, False, repeat=3)
    out["factorisation_s"], fac = _t(solver.factorise, model, asm, st, repeat=2)
    out["condensed_solve_s"], _ = _t(solver.solve_condensed, model, asm, fac, st, repeat=3)
    # per-block figures
    blocks = []
    for blk, ev in zip(model.blocks, asm.blocks):
        if blk.solid is None:
            continue
        ta, _ = _t(fe.evaluate, blk.solid, ev.X[:blk.n_fe], True, repeat=2)
        tf, lu = _t(solver.factorise_block, ev.Kff, repeat=2)
        tc, _ = _t(spla.splu, ev.Kff.tocsc(), repeat=1)
        blocks.append({"block": blk.name, "elements": blk.solid.n_elements, "free_dofs": 3 * blk.n_free,
                       "fe_evaluate_s": ta, "splu_s": tf, "splu_colamd_s": tc,
                       "lu_nnz": int(lu.L.nnz + lu.U.nnz)})
    out["blocks"] = blocks
    st1 = solver.clone_state(ref)
    o1 = solver.SolverOptions(**{**opts.__dict__, "max_iterations": 1, "tol_force_N": 0.0})
    t0 = time.perf_counter()
    solver.newton(model, st1, load, 0.25, o1)
    out["newton_iteration_s"] = time.perf_counter() - t0
    # full static solve (timed untraced: tracemalloc slows numpy-heavy code by ~40 %)
    st2 = solver.clone_state(ref)
    rss0 = _rss_MB()
    t0 = time.perf_counter()
    r = solver.solve_static(model, st2, load, opts, lam_start=0.0, lam_end=1.0)
    out["static_solve_s"] = time.perf_counter() - t0
    out["static_rss_increase_MB"] = _rss_MB() - rss0
    out["static_converged"] = r.converged
    out["static_load_steps"] = r.steps
    out["static_iterations"] = r.iterations
    out["static_iterations_per_step"] = r.iterations / max(r.steps, 1)
    out["static_residual_histories"] = [h["history"] for h in r.history]
    out["static_stats"] = dict(st2.stats)
    # implicit steps: forward-dynamic use, the load ramped over 500 steps from the reference state at rest
    st3 = solver.clone_state(ref)
    times, iters, refs = [], [], []
    for k in range(1, steps + 1):
        info = solver.implicit_step(model, st3, load, k / 500.0, h, opts)
        times.append(info.seconds)
        iters.append(info.iterations)
        refs.append(info.refactorisations)
    out["implicit_step_h_s"] = h
    out["implicit_step_load_ramp"] = "lambda = k/500 (7.5 N m flexion + 500 N FL)"
    out["implicit_step_first_s"] = times[0]
    out["implicit_step_reuse_mean_s"] = float(np.mean(times[1:])) if len(times) > 1 else float("nan")
    out["implicit_step_seconds"] = times
    out["implicit_step_iterations"] = iters
    out["implicit_step_refactorisations"] = refs
    # peak memory of the same computations, traced separately (Python/numpy allocations)
    tracemalloc.start()
    solver.solve_static(model, solver.clone_state(ref), load, opts, lam_start=0.0, lam_end=1.0)
    out["static_peak_traced_MB"] = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.reset_peak()
    st4 = solver.clone_state(ref)
    for k in range(1, 3):
        solver.implicit_step(model, st4, load, k / 500.0, h, opts)
    out["implicit_step_peak_traced_MB"] = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    out["peak_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024   # incl. SDF building if not cached
    out["targets"] = {"static_solve_s": 30.0, "implicit_step_s": 0.5}
    out["scaling"] = scaling()
    return out


def scaling(sizes=(12, 17, 24, 34), layers: int = 6) -> list[dict]:
    """How one disc block's cost grows with its element count: structured disc-like slabs
    (45 × 35 × 10 mm, ``layers`` hex8 through the height, end faces fixed, nucleus material) at a
    slightly perturbed state; residual+tangent evaluation and the symmetric-mode splu of K_ff."""
    import scipy.sparse as sp

    from sim import fe

    from sim.solver import newton as solver
    from sim.fe.meshgen import box_hex8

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
    p.add_argument("--sdf-cache", default="results/passive/sdf_cache")
    p.add_argument("--out", default=None, help="write the figures as JSON here")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    res = run(a.geometry, a.sdf_cache)
    for k, v in res.items():
        if k in ("blocks", "static_residual_histories", "scaling"):
            continue
        print(f"{k:36s} {v}")
    print("per block:")
    for b in res["blocks"]:
        print("  {block:12s} elements {elements:5d} free dofs {free_dofs:5d} fe.evaluate {fe_evaluate_s:.3f} s"
              "  splu {splu_s:.3f} s (COLAMD {splu_colamd_s:.3f} s)  nnz(LU) {lu_nnz}".format(**b))
    print("scaling of one disc-like block (structured slab, 6 layers):")
    for b in res["scaling"]:
        print("  elements {elements:6d} free dofs {free_dofs:6d} evaluate+tangent {evaluate_tangent_s:.3f} s"
              "  splu {splu_s:.3f} s  nnz(LU) {lu_nnz}".format(**b))
    if a.out:
        from preprocessing.core.fileio import write_json
        write_json(a.out, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
