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

import dataclasses

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from preprocessing.core.fileio import write_json
from preprocessing.passive.passive_model import load_passive_spine
from sim import fe
from sim.fe.meshgen import box_hex8
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, moment_in_load_frame
from sim.model.spine import SpineOptions, build_spine_model
from sim.solver import newton as solver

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


def run(geometry: str | Path, options: SpineOptions = SpineOptions(), steps: int = 5, h: float = 0.01,
        moment_Nm: float = 7.5, follower_N: float = 500.0) -> dict:
    out: dict = {}
    t0 = time.perf_counter()
    data = load_passive_spine(geometry)
    out["load_data_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = build_spine_model(data, options)
    out["build_model_s"] = time.perf_counter() - t0
    out["rigid_dofs"] = model.n_rigid
    out["free_fe_dofs"] = model.n_free_dofs
    out["total_dofs"] = model.n_rigid + model.n_free_dofs
    out["disc_elements"] = int(sum(b.solid.n_elements for b in model.blocks if b.kind == "disc"))
    out["facet_elements"] = int(sum(b.solid.n_elements for b in model.blocks if b.kind == "facet"))
    # 3 load steps: 22 factorisations for 7.5 N m flexion + 500 N FL from the reference (4: 27, 2: 54 with cut-backs)
    opts = solver.SolverOptions(load_steps=3)
    t0 = time.perf_counter()
    ref, rref = solver.reference_state(model, solver.new_workspace(model), opts)
    out["reference_solve_s"] = time.perf_counter() - t0
    out["reference_iterations"] = rref.iterations
    ws = solver.new_workspace(model)
    load = LoadCase("flexion+FL", moment_Nm=moment_in_load_frame(model, moment_Nm, "flexion"), follower_N=follower_N)
    half = StepInputs(load_factor=0.5)
    out["assembly_residual_tangent_s"], asm = _t(solver.assemble, model, ws, ref, load, half, True, repeat=3)
    out["assembly_residual_only_s"], _ = _t(solver.assemble, model, ws, ref, load, half, False, repeat=3)
    out["factorisation_s"], fac = _t(solver.factorise, model, ws, asm, repeat=2)
    out["condensed_solve_s"], _ = _t(solver.solve_condensed, model, ws, fac, asm.R_r, [e.R_f for e in asm.blocks],
                                     repeat=3)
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
    o1 = dataclasses.replace(opts, max_iterations=1, tol_force_N=0.0)
    t0 = time.perf_counter()
    solver.newton(model, solver.new_workspace(model), ref, load, StepInputs(load_factor=0.25), o1)
    out["newton_iteration_s"] = time.perf_counter() - t0
    # full static solve (timed untraced: tracemalloc slows numpy-heavy code by ~40 %)
    ws2 = solver.new_workspace(model)
    rss0 = _rss_MB()
    t0 = time.perf_counter()
    _, r = solver.solve_static(model, ws2, ref, load, opts, lam_start=0.0, lam_end=1.0)
    out["static_solve_s"] = time.perf_counter() - t0
    out["static_rss_increase_MB"] = _rss_MB() - rss0
    out["static_converged"] = r.converged
    out["static_load_steps"] = r.steps
    out["static_iterations"] = r.iterations
    out["static_iterations_per_step"] = r.iterations / max(r.steps, 1)
    out["static_residual_histories"] = [h["history"] for h in r.history]
    out["static_stats"] = dict(ws2.stats)
    # implicit steps: forward-dynamic use, the load ramped over 500 steps from the reference state at rest
    ws3 = solver.new_workspace(model)
    st3 = ref
    times, iters, refs = [], [], []
    for k in range(1, steps + 1):
        st3, info = solver.implicit_step(model, ws3, st3, load, StepInputs(load_factor=k / 500.0, h=h), opts)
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
    solver.solve_static(model, solver.new_workspace(model), ref, load, opts, lam_start=0.0, lam_end=1.0)
    out["static_peak_traced_MB"] = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.reset_peak()
    ws4, st4 = solver.new_workspace(model), ref
    for k in range(1, 3):
        st4, _ = solver.implicit_step(model, ws4, st4, load, StepInputs(load_factor=k / 500.0, h=h), opts)
    out["implicit_step_peak_traced_MB"] = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    out["peak_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024   # incl. SDF building
    out["targets"] = {"static_solve_s": 30.0, "implicit_step_s": 0.5}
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
    p.add_argument("--out", default=None, help="write the figures as JSON here")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    res = run(a.geometry)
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
        write_json(a.out, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
