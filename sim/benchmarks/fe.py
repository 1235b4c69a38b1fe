"""Benchmark of the FE kernel on the real disc meshes: ``python -m sim.benchmarks.fe [--geometry DIR]``.

Prints, per disc and for all five discs in one model (8460 hex8, 10 619 nodes): prepare time, one
``evaluate`` with and without tangent (min and median of ``--repeat`` runs), model memory and the peak
memory of one tangent evaluation, and the scipy ``splu`` factorisation time of one disc's free-node
stiffness (top and bottom endplate nodes fixed: NPO/NPU and R*O/R*U). Figures only, no assertions.
"""
from __future__ import annotations

import argparse
import os
import resource
import time
import tracemalloc
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from preprocessing.passive.passive_model import load_disc

from sim.fe.assembly import SolidModel, evaluate, prepare
from sim.fe.materials import AN, NP

LEVELS = ("L12", "L23", "L34", "L45", "L51")


def _times(fn, repeat):
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), float(np.median(ts))


def model_nbytes(model: SolidModel) -> int:
    """Bytes held by the model's arrays (incl. the sparse assembly operator)."""
    n = 0
    for v in vars(model).values():
        if isinstance(v, np.ndarray):
            n += v.nbytes
        elif sp.issparse(v):
            n += v.data.nbytes + v.indices.nbytes + v.indptr.nbytes
    return n


def _state(X, seed=0):
    rng = np.random.default_rng(seed)
    return X + rng.normal(scale=0.05e-3, size=X.shape)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--geometry", type=Path, default=Path("resources/vhp_lss/geometry"),
                    help="VHP geometry folder (…/vhp_lss/geometry)")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--splu-level", default="L45")
    a = ap.parse_args(argv)
    print(f"sim.fe benchmark  (numpy {np.__version__}, {os.cpu_count()} CPUs, load avg "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())})")
    discs = [load_disc(a.geometry, lv) for lv in LEVELS]
    print(f"{'model':8s} {'nodes':>6s} {'hex8':>5s} {'nnz(K)':>9s} {'prepare':>9s} "
          f"{'eval+K min/med [ms]':>20s} {'eval f min/med [ms]':>20s} {'model MB':>9s}")

    def row(name, X, conn, region):
        t0 = time.perf_counter()
        m = prepare(X, conn, "hex8", region, (NP, AN))
        tp = time.perf_counter() - t0
        x = _state(X)
        tk = _times(lambda: evaluate(m, x, True), a.repeat)
        tf = _times(lambda: evaluate(m, x, False), a.repeat)
        print(f"{name:8s} {m.n_nodes:6d} {m.n_elements:5d} {m.nnz:9d} {tp * 1e3:7.0f}ms "
              f"{tk[0] * 1e3:9.1f} /{tk[1] * 1e3:7.1f}  {tf[0] * 1e3:9.1f} /{tf[1] * 1e3:7.1f}  "
              f"{model_nbytes(m) / 2**20:8.1f}")
        return m, x

    for d in discs:
        row(d.level, d.coords, d.conn, d.region)
    offs = np.cumsum([0] + [d.n_nodes for d in discs])
    X = np.vstack([d.coords for d in discs])
    conn = np.vstack([d.conn + o for d, o in zip(discs, offs)])
    region = np.concatenate([d.region for d in discs])
    m, x = row("all 5", X, conn, region)

    tracemalloc.start()
    evaluate(m, x, True)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"peak memory allocated during one all-disc evaluate with tangent: {peak / 2**20:.0f} MB; "
          f"process max RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")

    d = next(dd for dd in discs if dd.level == a.splu_level)
    md = prepare(d.coords, d.conn, "hex8", d.region, (NP, AN))
    r = evaluate(md, _state(d.coords), True)
    free = md.dofs(d.free_nodes)
    Kff = r.K[free][:, free].tocsc()
    print(f"splu of the {d.level} free-node stiffness ({free.size} dofs, nnz {Kff.nnz}, "
          f"{len(d.top_nodes)}+{len(d.bottom_nodes)} endplate nodes fixed):")
    rhs = np.ones(free.size)
    for perm in ("COLAMD", "MMD_ATA", "MMD_AT_PLUS_A"):
        tf = _times(lambda: spla.splu(Kff, permc_spec=perm), 2)[0]
        lu = spla.splu(Kff, permc_spec=perm)
        ts = _times(lambda: lu.solve(rhs), 3)[0]
        print(f"  permc_spec={perm:14s} factorise {tf * 1e3:6.0f} ms, solve {ts * 1e3:5.1f} ms, "
              f"nnz(L+U) = {lu.L.nnz + lu.U.nnz}")


if __name__ == "__main__":
    main()
