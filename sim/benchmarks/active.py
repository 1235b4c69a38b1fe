"""Cost of the active-model terms per implicit step: ``python -m sim.benchmarks.active --results R --resources S``.

The reference paths (before) and the fast paths (after) are measured in the same run on the same model:

* wrap update (:func:`sim.muscles.wrapping.solve_wrapping` + the frozen geometry) warm-started from the
  reference wrap state, at the reference pose and after a 1° motion of the lumbar spine (L1..L5 flexed by
  0.2..1°): ``kernels="numpy"`` vs ``"compiled"`` (with the skip of unmoved segments);
* body-element tangents: FrameSpring and IAP with ``coupling_columns="all"`` vs ``"dependent"``; the
  muscle element with a second full path evaluation for the second derivative (before) vs
  :func:`sim.muscles.paths.path_hessian` on the existing evaluation (after).

Best of ``--repeat`` runs each; the machine's load average is printed with the figures. Nothing here is a
timed assertion. Inputs: the registration outputs and passive SDF grids under ``--results`` and the
reference files under ``--resources`` (the paths the pipeline writes).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np
import yaml

from preprocessing.acquisition import reference_data as rd
from sim.bodies.multibody import apply_increment, kinematics
from sim.forces.elements import Context, ElementResult, StepInputs
from sim.forces.loads import BodyGravity, LoadCase
from sim.model.active import ActiveInputs, ActiveModel, ActiveOptions, load_active_model, update_wrapping
from sim.model.spine import SpineOptions
from sim.muscles.element import MuscleElement, add_rotation_update_term
from sim.muscles.paths import evaluate_paths
from sim.muscles.wrapping import path_geometry, solve_wrapping
from sim.solver.newton import (SolverOptions, assemble, excitation_response, implicit_step, initial_state,
                               new_workspace, solve_condensed, solve_rigid)
from sim.studies.forward import ForwardSchedule, run_forward
from sim.studies.forward import reference_state as forward_reference


def build(results: str, resources: str, config: str = "config/config.yaml") -> ActiveModel:
    """The active model from the pipeline outputs (registration, passive SDF grids) and reference files."""
    with open(config) as fh:
        cfg = yaml.safe_load(fh)["passive"]
    so = dataclasses.replace(SpineOptions.from_mapping(cfg), sdf_cache_dir=f"{results}/passive/sdf_grids")
    reg = f"{results}/registration"
    inputs = ActiveInputs(str(rd.vhp_geometry(resources)), str(rd.christophy_geometry(resources)),
                          f"{reg}/muscle_table.csv", f"{reg}/thorax_substitute.json", f"{reg}/landmarks_target.csv",
                          "data/auxiliary_bodies.csv", "data/segment_parameters.csv",
                          "data/christophy_reference_bodies.csv")
    return load_active_model(inputs, so, ActiveOptions())


def _best(f, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def _muscles_two_evaluations(el: MuscleElement, ctx: Context) -> ElementResult:
    """The muscle tangent as computed before: a second full path evaluation for the second derivative."""
    st, pe = el.state(ctx)
    J, mf = pe.J_l, st.forces
    H = evaluate_paths(ctx.inputs.paths, ctx.mb, ctx.kin, tangent=True, weights=mf.F).H
    W = -J.T @ mf.F
    K = add_rotation_update_term((J.T * mf.dF_dl) @ J + H, W)
    return ElementResult(W=W, Kbb=K, Cbb=(J.T * mf.dF_dldot) @ J)


def flexed_kinematics(model: ActiveModel, degrees: float = 1.0):
    """Reference kinematics and the lumbar bodies flexed by degrees·(k+1)/5 (L1 the most)."""
    mb = model.spine.mb
    data = mb.model.createData()
    kin0 = kinematics(mb, data, mb.neutral())
    d = np.zeros(6 * mb.n_bodies)
    lumbar = [n for n in mb.dynamic if n.startswith("L")]
    for k, name in enumerate(reversed(lumbar)):
        d[6 * mb.dof_of_body[mb.index[name]] + 4] = np.deg2rad(degrees) * (k + 1) / len(lumbar)
    return kin0, kinematics(mb, data, apply_increment(mb, kin0, d))


def run(model: ActiveModel, repeat: int = 5) -> dict:
    mb = model.spine.mb
    paths = model.muscles.paths
    kin0, kin1 = flexed_kinematics(model)
    solve_wrapping(paths, kin1, model.wrap0)                  # compile (numba cache) before timing
    out = {}
    for label, kin in (("rest", kin0), ("1deg", kin1)):
        for name, kw in (("before", dict(kernels="numpy")), ("after", dict(kernels="compiled"))):
            out[f"wrap_update_{label}_{name}_s"] = _best(
                lambda: path_geometry(paths, solve_wrapping(paths, kin, model.wrap0, model.options.wrap_iterations, **kw)),
                repeat)
        ref = solve_wrapping(paths, kin, model.wrap0, model.options.wrap_iterations, kernels="numpy")
        new = solve_wrapping(paths, kin, model.wrap0, model.options.wrap_iterations, skip_unmoved=False)
        out[f"wrap_{label}_max_knot_difference_m"] = float(np.abs(ref.knots_W - new.knots_W).max())
        out[f"wrap_{label}_iterations_max"] = int(ref.iterations.max())
    geom = path_geometry(paths, solve_wrapping(paths, kin1, model.wrap0))
    ctx = Context(kin1, mb, LoadCase(), StepInputs(excitations=np.full(model.n_exciters, 0.05), paths=geom),
                  None, np.zeros(6 * mb.n_bodies))
    spring_all = dataclasses.replace(model.frame_spring, coupling_columns="all")
    iap_all = dataclasses.replace(model.iap, spring=spring_all)
    el = model.muscle_element
    pairs = {"muscles": (lambda: _muscles_two_evaluations(el, ctx), lambda: el.evaluate(ctx, True)),
             "frame_spring": (lambda: spring_all.evaluate(ctx, True), lambda: model.frame_spring.evaluate(ctx, True)),
             "iap": (lambda: iap_all.evaluate(ctx, True), lambda: model.iap.evaluate(ctx, True))}
    for name, (before, after) in pairs.items():
        b, a = before(), after()
        out[f"{name}_tangent_before_s"] = _best(before, repeat)
        out[f"{name}_tangent_after_s"] = _best(after, repeat)
        out[f"{name}_max_tangent_difference"] = float(np.abs(a.Kbb - b.Kbb).max() / max(np.abs(b.Kbb).max(), 1e-300))
    return out


def step_costs(model: ActiveModel, steps: int = 6, h: float = 0.01) -> dict:
    """Implicit-step cost of the same spine with gravity only (passive) and with every active body element
    (muscles on frozen wrapped paths, FrameSpring, IAP) plus the wrap update after each step, from the
    same state after a 0.1 s gravity ramp; and one excitation-response solve (step, tangent, factorisation
    and the condensed solve of the 24 excitation columns, the last timed alone)."""
    opts = SolverOptions()
    passive = dataclasses.replace(model.spine, body_elements=tuple(
        e for e in model.spine.body_elements if isinstance(e, BodyGravity)))
    ws = new_workspace(model.spine)
    ref0, _ = forward_reference(model, ws, initial_state(model.spine), opts)
    # start after the gravity ramp (0.1 s) of a forward run with the resting tone
    rec = run_forward(model, ws, ref0, ForwardSchedule(h=h, duration_s=0.12, gravity_ramp_s=0.1), opts)
    ref, wrap_ref = rec.state, rec.wrap
    geom_ref = path_geometry(model.muscles.paths, wrap_ref)
    e = np.full(model.n_exciters, 0.02)
    out = {"start_time_s": float(ref.time)}
    for name, spine in (("passive", passive), ("active", model.spine)):
        ws = new_workspace(spine)
        st, wrap, geom = ref, wrap_ref, geom_ref
        t_step = t_wrap = 0.0
        its = 0
        for _ in range(steps):
            inputs = StepInputs(time=st.time, h=h, excitations=e, gravity_scale=1.0, paths=geom)
            t0 = time.perf_counter()
            st, info = implicit_step(spine, ws, st, LoadCase(), inputs, opts, max_iterations=8)
            t_step += time.perf_counter() - t0
            its += info.iterations
            if name == "active":
                t0 = time.perf_counter()
                wrap, geom = update_wrapping(model, kinematics(spine.mb, ws.data, st.q), wrap)
                t_wrap += time.perf_counter() - t0
        out[f"{name}_step_s"] = t_step / steps
        out[f"{name}_wrap_s"] = t_wrap / steps
        out[f"{name}_iterations"] = its / steps
    ws = new_workspace(model.spine)
    inputs = StepInputs(time=ref.time, h=h, excitations=e, gravity_scale=1.0, paths=geom_ref)
    t0 = time.perf_counter()
    excitation_response(model.spine, ws, ref, LoadCase(), inputs, opts)
    out["excitation_response_s"] = time.perf_counter() - t0
    asm = assemble(model.spine, ws, ref, LoadCase(), inputs, derivatives=("excitations",))
    dRr, dRf = asm.dR["excitations"]
    out["excitation_columns_solve_s"] = _best(lambda: solve_condensed(model.spine, ws, ws.factors, dRr, dRf), 5)
    out["excitation_columns_rigid_solve_s"] = _best(lambda: solve_rigid(ws.factors, dRr), 5)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="results", help="pipeline results directory (registration, passive)")
    ap.add_argument("--resources", default="resources", help="reference inputs directory")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    model = build(a.results, a.resources)
    t_build = time.perf_counter() - t0
    r = run(model, a.repeat)
    print(f"active model built in {t_build:.1f} s; load average {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    print(f"{'figure':38s} {'before [ms]':>12s} {'after [ms]':>11s} {'ratio':>7s}")
    rows = [("wrap update, at rest", "wrap_update_rest"), ("wrap update, after 1 deg", "wrap_update_1deg"),
            ("muscle tangent", "muscles_tangent"), ("FrameSpring tangent", "frame_spring_tangent"),
            ("IAP tangent", "iap_tangent")]
    for label, key in rows:
        b, f = r[f"{key}_before_s"], r[f"{key}_after_s"]
        print(f"{label:38s} {1e3 * b:12.2f} {1e3 * f:11.2f} {b / f:7.1f}")
    before = sum(r[f"{k}_before_s"] for k in ("wrap_update_1deg", "muscles_tangent", "frame_spring_tangent", "iap_tangent"))
    after = sum(r[f"{k}_after_s"] for k in ("wrap_update_1deg", "muscles_tangent", "frame_spring_tangent", "iap_tangent"))
    print(f"{'one wrap update + one tangent of each':38s} {1e3 * before:12.2f} {1e3 * after:11.2f} {before / after:7.1f}")
    for k in ("wrap_rest_max_knot_difference_m", "wrap_1deg_max_knot_difference_m", "muscles_max_tangent_difference",
              "frame_spring_max_tangent_difference", "iap_max_tangent_difference"):
        print(f"{k}: {r[k]:.3g}")
    print(f"wrap iterations (max per segment): rest {r['wrap_rest_iterations_max']}, 1 deg {r['wrap_1deg_iterations_max']}")
    c = step_costs(model)
    print(f"implicit step (mean of 6 from the reference, gravity on, excitation 0.02): passive {1e3 * c['passive_step_s']:.0f} ms "
          f"({c['passive_iterations']:.1f} iterations), active {1e3 * c['active_step_s']:.0f} ms "
          f"({c['active_iterations']:.1f} iterations) + wrap update {1e3 * c['active_wrap_s']:.1f} ms: "
          f"+{100 * ((c['active_step_s'] + c['active_wrap_s']) / c['passive_step_s'] - 1):.0f} % "
          f"(load average {os.getloadavg()[0]:.2f})")
    print(f"excitation response (step + tangent + factorisation + 24 columns): {1e3 * c['excitation_response_s']:.0f} ms; "
          f"the solve of the 24 columns alone: through all blocks {1e3 * c['excitation_columns_solve_s']:.1f} ms, "
          f"rigid system only (used: the muscles load no FE node) {1e3 * c['excitation_columns_rigid_solve_s']:.3f} ms")


if __name__ == "__main__":
    main()
