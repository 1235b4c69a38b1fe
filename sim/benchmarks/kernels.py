"""Compiled FE kernels and sparse factorisation back ends on the real L1–S1 model:
``python -m sim.benchmarks.kernels [--geometry DIR] [--sdf-cache DIR] [--out JSON]``.

Builds the passive model as ``sim.benchmarks.passive`` does, takes its reference state (gravity +
ligament pre-tension) with the 7.5 N m flexion + 500 N follower load at λ = 0.5 (the state of the
``sim.benchmarks.passive`` assembly figures) and measures in one run:

* FE residual only and residual + tangent per block and for all 15 solid blocks: numpy path
  (``sim.fe.assembly.evaluate``) vs compiled path (``sim.fe.kernels.evaluate_compiled``), wall-clock
  minimum and process CPU time;
* numba compile time (first call in a fresh process with an empty cache directory) vs a cached first
  call (second fresh process, same cache directory) vs a warm call;
* all strand sets: ``sim.forces.springs.evaluate_strands`` vs ``sim.forces.strand_kernels.evaluate_strands_compiled``;
* the whole assembly (``sim.solver.newton.assemble``, numpy FE) and the projected assembly with the
  compiled FE (assembly − Σ numpy FE + Σ compiled FE, each measured here);
* implicit backward-Euler steps (numpy path, measured) and the same step projected with the compiled
  FE/strands and CHOLMOD solves (measured step − assemblies × measured savings − solves × measured savings);
* K_ff out of each disc's FE stiffness: scipy fancy indexing vs a gather into a fixed pattern;
* per block K_ff and each factorisation back end of ``sim.solver.sparse``: symbolic analysis, numeric
  factorisation, Z = K_ff⁻¹K_fr (12 columns), one right-hand side, fill, peak RSS, RSS growth over 20
  repeated factorisations, and ‖K − Kᵀ‖/‖K‖; today's ``sim.solver.newton.factorise`` for comparison.

Figures only, no assertions. The machine's load averages are recorded with the figures.
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from preprocessing.core.fileio import write_json
from preprocessing.passive.passive_model import load_passive_spine
from sim.benchmarks.passive import status_MB
from sim.fe.assembly import evaluate
from sim.fe.kernels import compile_plan, evaluate_compiled
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, moment_in_load_frame
from sim.forces.springs import evaluate_strands
from sim.forces.strand_kernels import evaluate_strands_compiled
from sim.model.spine import SpineOptions, build_spine_model
from sim.solver import newton as solver
from sim.solver.sparse import BACKENDS, SymmetricSolver, availability

_COMPILE_PROBE = """
import time, numpy as np
t0 = time.perf_counter()
from sim.fe.kernels import compile_plan, evaluate_compiled
from sim.fe.assembly import prepare
from sim.fe.materials import AN, NP, FACET
from sim.fe.meshgen import box_hex8, hex8_to_wedge6
t1 = time.perf_counter()
X, conn = box_hex8((2, 2, 2), (1e-2, 1e-2, 1e-2))
m = prepare(X, conn, "hex8", np.arange(len(conn)) % 2, (NP, AN))
cw = hex8_to_wedge6(conn)
mw = prepare(X, cw, "wedge6", np.zeros(len(cw), np.int64), (FACET,))
t2 = time.perf_counter()
for mm in (m, mw):
    p = compile_plan(mm)
    for tan in (False, True):
        evaluate_compiled(mm, mm.X * 1.01, tan, plan=p)
print(t1 - t0, time.perf_counter() - t2)
"""


def _rss_MB() -> float:
    return status_MB("VmRSS")


def _hwm_MB() -> float:
    return status_MB("VmHWM")


def _reset_hwm() -> bool:
    """Reset the process's peak RSS (Linux ``clear_refs`` 5); False where not permitted."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _time(fn, repeat: int) -> dict:
    """Minimum and median wall time and minimum process CPU time of ``repeat`` calls [s]."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"min_s": float(min(wall)), "median_s": float(np.median(wall)), "cpu_min_s": float(min(cpu))}


def compile_times(root: Path) -> dict:
    """First call with an empty numba cache, first call with a filled cache (fresh processes), seconds."""
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with tempfile.TemporaryDirectory() as cache:
        env["NUMBA_CACHE_DIR"] = cache
        out = {}
        for label in ("empty_cache", "filled_cache"):
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, cwd=root, capture_output=True,
                               text=True)
            if r.returncode:
                raise RuntimeError(f"numba compile probe failed:\n{r.stderr}")
            imp, first = (float(v) for v in r.stdout.split())
            out[label] = {"import_s": imp, "first_calls_s": first, "process_s": time.perf_counter() - t0}
    return out


def fe_figures(model, asm, repeat: int) -> dict:
    rows = []
    for blk, ev in zip(model.blocks, asm.blocks):
        if blk.solid is None:
            continue
        solid = blk.solid
        x = np.ascontiguousarray(ev.X[:blk.n_fe])
        plan = compile_plan(solid)
        evaluate_compiled(solid, x, True, plan=plan)
        rn, rc = evaluate(solid, x, True), evaluate_compiled(solid, x, True, plan=plan)
        row = {"block": blk.name, "cell_type": solid.cell_type, "elements": solid.n_elements,
               "K_rel_diff": float(abs(rn.K - rc.K).max() / abs(rn.K).max()),
               "f_rel_diff": float(np.abs(rn.f_int - rc.f_int).max() / np.abs(rn.f_int).max()),
               # the same difference relative to the force scale of 100 % strain (max|K| × mean element
               # size): near-stress-free blocks (facets at the reference state) have tiny f_int made of
               # cancelling O(μ h²) terms, so the first figure measures their conditioning, not the kernel
               "f_diff_rel_unit_strain_force": float(np.abs(rn.f_int - rc.f_int).max() / (
                   abs(rn.K).max() * np.ptp(solid.X[solid.conn], axis=1).max(axis=1).mean()))}
        for tan, key in ((False, "residual"), (True, "tangent")):
            row[f"numpy_{key}"] = _time(lambda: evaluate(solid, x, tan), repeat)
            row[f"compiled_{key}"] = _time(lambda: evaluate_compiled(solid, x, tan, plan=plan), repeat)
        rows.append(row)
    return {"blocks": rows}


def _sum(rows, key, field="min_s"):
    return float(sum(r[key][field] for r in rows))


def strand_figures(model, asm, load, lam, repeat: int) -> dict:
    sets = [(s, ev.X) for blk, ev in zip(model.blocks, asm.blocks) for s in blk.strands]
    scales = {"FL": (lam if load.follower_ramped else 1.0) * float(load.follower_N)}   # FollowerPath's gain

    def run(fn, tan):
        for s, X in sets:
            fn(s, X, tangent=tan, scale=scales.get(s.name, 1.0))
    run(evaluate_strands_compiled, True)
    out = {"strand_sets": len(sets), "strands": int(sum(s.n for s, _ in sets))}
    for tan, key in ((False, "residual"), (True, "tangent")):
        out[f"numpy_{key}"] = _time(lambda: run(evaluate_strands, tan), repeat)
        out[f"compiled_{key}"] = _time(lambda: run(evaluate_strands_compiled, tan), repeat)
    return out


def extraction_figures(model, asm, repeat: int) -> dict:
    """K_ff out of a disc's FE stiffness: scipy fancy indexing ``K[fd][:, fd]`` (as the block assembly
    does today) vs one ``take`` through a gather map into a fixed CSR structure (computed once here)."""
    rows = []
    for blk, ev in zip(model.blocks, asm.blocks):
        if blk.solid is None or blk.solid.cell_type != "hex8":
            continue
        K = ev.solid.K
        free = blk.free[blk.free < blk.n_fe]
        fd = (3 * free[:, None] + np.arange(3)).ravel()
        coded = sp.csr_matrix((np.arange(1, K.nnz + 1, dtype=float), K.indices, K.indptr), shape=K.shape)
        sub = coded[fd][:, fd].tocsr()
        gather = sub.data.astype(np.int64) - 1
        ref = K[fd][:, fd].tocsr()
        fixed = sp.csr_matrix((K.data[gather], sub.indices, sub.indptr), shape=sub.shape)
        assert abs(fixed - ref).max() == 0.0
        rows.append({"block": blk.name, "n_free_dofs": int(fd.size), "nnz": int(sub.nnz),
                     "fancy_index": _time(lambda: K[fd][:, fd].tocsr(), repeat),
                     "gather": _time(lambda: sp.csr_matrix((K.data[gather], sub.indices, sub.indptr),
                                                           shape=sub.shape), repeat)})
    return {"blocks": rows}


def factorisation_figures(model, asm, repeat: int, leak_repeats: int) -> dict:
    avail = availability()
    blocks = [(blk, ev) for blk, ev in zip(model.blocks, asm.blocks) if blk.n_free]
    out = {"availability": avail, "blocks": []}
    for blk, ev in blocks:
        K = ev.Kff.tocsr()
        row = {"block": blk.name, "n": int(K.shape[0]), "nnz": int(K.nnz),
               "asymmetry": float(spla.norm(K - K.T) / spla.norm(K))}
        Zref = spla.spsolve(K.tocsc(), ev.Kfr)
        for be in BACKENDS:
            if avail[be]:
                continue
            for threads in ((1, 2) if be == "pardiso" else (1,)):
                key = be if threads == 1 else f"{be}_{threads}threads"
                _reset_hwm()
                h0, r0 = _hwm_MB(), _rss_MB()
                t0 = time.perf_counter()
                S = SymmetricSolver(K, be, threads=threads)
                t_an = time.perf_counter() - t0
                tf = _time(lambda: S.factorise(K), repeat)
                tz = _time(lambda: S.solve(ev.Kfr), repeat)
                t1 = _time(lambda: S.solve(ev.R_f), repeat)
                Z = S.solve(ev.Kfr)
                rss_a = _rss_MB()
                for _ in range(leak_repeats):
                    S.factorise(K)
                    S.solve(ev.Kfr)
                rss_b = _rss_MB()
                row[key] = {"analyse_s": t_an, "factorise": tf, "solve_Z12": tz, "solve_1": t1,
                            "nnz_factor": S.nnz_factor, "Z_rel_err_vs_spsolve":
                                float(np.abs(Z - Zref).max() / max(np.abs(Zref).max(), 1e-300)),
                            "peak_rss_increase_MB": _hwm_MB() - max(h0, r0) if h0 == h0 else float("nan"),
                            f"rss_growth_{leak_repeats}_factorisations_MB": rss_b - rss_a, "stats": dict(S.stats)}
                S.close()
        out["blocks"].append(row)
    return out


def implicit_figures(model, ref, load, steps: int = 5, h: float = 0.01) -> dict:
    """Backward-Euler steps along the λ = k/500 ramp from the reference state (numpy FE, SuperLU), with
    the assemblies / factorisations / condensed solves each step made (``state.stats`` differences)."""
    ws, st = solver.new_workspace(model), ref
    opts = solver.SolverOptions(factorisation="superlu")
    rows = []
    for k in range(1, steps + 1):
        before = dict(ws.stats)
        st, info = solver.implicit_step(model, ws, st, load, StepInputs(load_factor=k / 500.0, h=h), opts)
        rows.append({"seconds": info.seconds, "iterations": info.iterations,
                     **{key: ws.stats[key] - before.get(key, 0) for key in ("assemblies", "factorisations", "solves")}})
    return {"h_s": h, "steps": rows}


def run(geometry: str | Path, sdf_cache: str | None, repeat: int = 5, leak_repeats: int = 20,
        compile_probe: bool = True) -> dict:
    out: dict = {"load_average_start": list(os.getloadavg()), "cpus": os.cpu_count()}
    root = Path(__file__).resolve().parents[2]
    if compile_probe:
        out["numba_compile"] = compile_times(root)
    data = load_passive_spine(geometry)
    model = build_spine_model(data, SpineOptions(sdf_cache_dir=sdf_cache, kernels="numpy"))
    opts = solver.SolverOptions(factorisation="superlu")
    ref, _ = solver.reference_state(model, solver.new_workspace(model), opts)
    ws, st = solver.new_workspace(model), ref
    lam = 0.5
    inp = StepInputs(load_factor=lam)
    load = LoadCase("flexion+FL", moment_Nm=moment_in_load_frame(model, 7.5, "flexion"), follower_N=500.0)
    out["state"] = "reference state, 7.5 N m flexion + 500 N follower load at lambda = 0.5"
    out["total_dofs"] = model.n_rigid + model.n_free_dofs
    asm = solver.assemble(model, ws, st, load, inp, True)
    out["load_average_fe"] = list(os.getloadavg())
    fe = fe_figures(model, asm, repeat)
    out["fe"] = fe
    rows = fe["blocks"]
    out["strands"] = strand_figures(model, asm, load, lam, repeat)
    out["assemble_numpy"] = {"residual": _time(lambda: solver.assemble(model, ws, st, load, inp, False), repeat),
                             "tangent": _time(lambda: solver.assemble(model, ws, st, load, inp, True), repeat)}
    proj = {}
    for key in ("residual", "tangent"):
        rest = out["assemble_numpy"][key]["min_s"] - _sum(rows, f"numpy_{key}")
        proj[key] = {"non_fe_part_s": rest, "compiled_s": rest + _sum(rows, f"compiled_{key}")}
    out["assemble_projected_compiled"] = proj
    out["kff_extraction"] = extraction_figures(model, asm, repeat)
    out["load_average_factorisation"] = list(os.getloadavg())
    out["factorise_newton"] = _time(lambda: solver.factorise(model, ws, asm, "superlu"), 2)
    fac = solver.factorise(model, ws, asm, "superlu")
    R_f = [e.R_f for e in asm.blocks]
    out["solve_condensed_newton"] = _time(lambda: solver.solve_condensed(model, ws, fac, asm.R_r, R_f), repeat)
    out["factorisation"] = factorisation_figures(model, asm, repeat, leak_repeats)
    out["implicit_steps"] = implicit_figures(model, ref, load)
    out["load_average_end"] = list(os.getloadavg())
    out["peak_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["summary"] = summary(out)
    return out


def summary(out: dict) -> dict:
    rows = out["fe"]["blocks"]
    discs = [r for r in rows if r["cell_type"] == "hex8"]
    s = {}
    for key in ("residual", "tangent"):
        n, c = _sum(rows, f"numpy_{key}"), _sum(rows, f"compiled_{key}")
        s[f"fe_all_{key}_s"] = {"numpy": n, "compiled": c, "ratio": n / c,
                                "numpy_cpu": _sum(rows, f"numpy_{key}", "cpu_min_s"),
                                "compiled_cpu": _sum(rows, f"compiled_{key}", "cpu_min_s")}
        s[f"fe_per_disc_{key}_s"] = {"numpy": _sum(discs, f"numpy_{key}") / len(discs),
                                     "compiled": _sum(discs, f"compiled_{key}") / len(discs)}
        a = out["assemble_numpy"][key]["min_s"]
        s[f"assemble_{key}_s"] = {"numpy": a, "compiled_projected": out["assemble_projected_compiled"][key]["compiled_s"],
                                  "non_fe_part": out["assemble_projected_compiled"][key]["non_fe_part_s"]}
    fb = out["factorisation"]["blocks"]
    fact = {}
    for be in [b for b in BACKENDS if not out["factorisation"]["availability"][b]] + ["pardiso_2threads"]:
        if be not in fb[0]:
            continue
        fact[be] = {"factorise_plus_Z_s": float(sum(r[be]["factorise"]["min_s"] + r[be]["solve_Z12"]["min_s"] for r in fb)),
                    "analyse_s": float(sum(r[be]["analyse_s"] for r in fb)),
                    "solve_1_all_blocks_s": float(sum(r[be]["solve_1"]["min_s"] for r in fb)),
                    "nnz_factor_discs": int(sum(r[be]["nnz_factor"] for r in fb if r["n"] > 1000)),
                    "max_rss_growth_MB": float(max(r[be][k] for r in fb for k in r[be] if k.startswith("rss_growth")))}
    s["factorisation"] = fact
    s["factorise_newton_s"] = out["factorise_newton"]["min_s"]
    reuse = [r for r in out["implicit_steps"]["steps"][1:] if r["factorisations"] == 0]
    if reuse and "cholmod" in fact:
        t = float(np.mean([r["seconds"] for r in reuse]))
        n_asm = float(np.mean([r["assemblies"] for r in reuse]))
        n_sol = float(np.mean([r["solves"] for r in reuse]))
        d_fe = s["fe_all_residual_s"]["numpy"] - s["fe_all_residual_s"]["compiled"]
        d_st = out["strands"]["numpy_residual"]["min_s"] - out["strands"]["compiled_residual"]["min_s"]
        d_so = fact["superlu"]["solve_1_all_blocks_s"] - fact["cholmod"]["solve_1_all_blocks_s"]
        s["implicit_step_reuse_s"] = {"numpy_measured": t, "assemblies_per_step": n_asm, "solves_per_step": n_sol,
                                      "compiled_cholmod_projected": t - n_asm * (d_fe + d_st) - n_sol * d_so}
    s["solve_condensed_newton_s"] = out["solve_condensed_newton"]["min_s"]
    return s


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--geometry", default="resources/vhp_lss/geometry")
    p.add_argument("--sdf-cache", default="results/passive/sdf_cache")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--no-compile-probe", action="store_true", help="skip the fresh-process numba compile timing")
    p.add_argument("--out", default=None, help="write the figures as JSON here")
    a = p.parse_args(argv)
    res = run(a.geometry, a.sdf_cache, a.repeat, compile_probe=not a.no_compile_probe)
    s = res["summary"]
    print(f"load averages: start {res['load_average_start']}, FE {res['load_average_fe']}, "
          f"factorisation {res['load_average_factorisation']}, end {res['load_average_end']} ({res['cpus']} CPUs)")
    if "numba_compile" in res:
        nc = res["numba_compile"]
        print(f"numba first calls: empty cache {nc['empty_cache']['first_calls_s']:.2f} s, "
              f"filled cache {nc['filled_cache']['first_calls_s']:.2f} s")
    print(f"{'figure':44s} {'numpy':>10s} {'compiled':>10s} {'ratio':>7s}")
    for key in ("residual", "tangent"):
        f = s[f"fe_all_{key}_s"]
        print(f"{'FE all 15 blocks, ' + key + ' (wall min)':44s} {f['numpy'] * 1e3:8.1f}ms {f['compiled'] * 1e3:8.1f}ms "
              f"{f['ratio']:7.2f}")
        print(f"{'   same, CPU time':44s} {f['numpy_cpu'] * 1e3:8.1f}ms {f['compiled_cpu'] * 1e3:8.1f}ms "
              f"{f['numpy_cpu'] / f['compiled_cpu']:7.2f}")
        d = s[f"fe_per_disc_{key}_s"]
        print(f"{'FE per disc (mean), ' + key:44s} {d['numpy'] * 1e3:8.1f}ms {d['compiled'] * 1e3:8.1f}ms "
              f"{d['numpy'] / d['compiled']:7.2f}")
        asm = s[f"assemble_{key}_s"]
        print(f"{'assemble ' + key + ' (compiled: projected)':44s} {asm['numpy'] * 1e3:8.1f}ms "
              f"{asm['compiled_projected'] * 1e3:8.1f}ms {asm['numpy'] / asm['compiled_projected']:7.2f}"
              f"   (non-FE part {asm['non_fe_part'] * 1e3:.1f} ms)")
    st = res["strands"]
    for key in ("residual", "tangent"):
        n, c = st[f"numpy_{key}"]["min_s"], st[f"compiled_{key}"]["min_s"]
        print(f"{'strands (' + str(st['strands']) + ' in ' + str(st['strand_sets']) + ' sets), ' + key:44s} "
              f"{n * 1e3:8.1f}ms {c * 1e3:8.1f}ms {n / c:7.2f}")
    print(f"factorise (newton, SuperLU + Schur) {s['factorise_newton_s']:.3f} s; condensed solve "
          f"{s['solve_condensed_newton_s'] * 1e3:.1f} ms")
    for be, f in s["factorisation"].items():
        print(f"  {be:18s} factorise + Z, all blocks {f['factorise_plus_Z_s']:.3f} s (analysis once {f['analyse_s']:.2f} s), "
              f"1 rhs all blocks {f['solve_1_all_blocks_s'] * 1e3:.1f} ms, nnz(factor) discs {f['nnz_factor_discs']}, "
              f"RSS growth over 20 factorisations <= {f['max_rss_growth_MB']:.1f} MB")
    ex = res["kff_extraction"]["blocks"]
    fi, ga = sum(r["fancy_index"]["min_s"] for r in ex), sum(r["gather"]["min_s"] for r in ex)
    print(f"{'K_ff from the disc K (5 discs): fancy index / gather':44s} {fi * 1e3:8.1f}ms {ga * 1e3:8.1f}ms {fi / ga:7.2f}")
    if "implicit_step_reuse_s" in s:
        im = s["implicit_step_reuse_s"]
        print(f"{'implicit step, reused factors (new: projected)':44s} {im['numpy_measured'] * 1e3:8.1f}ms "
              f"{im['compiled_cholmod_projected'] * 1e3:8.1f}ms {im['numpy_measured'] / im['compiled_cholmod_projected']:7.2f}"
              f"   ({im['assemblies_per_step']:.1f} residual assemblies, {im['solves_per_step']:.1f} solves per step)")
    if a.out:
        write_json(a.out, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
