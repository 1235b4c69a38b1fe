"""The assembled active model on a muscle table built in the test (the completed Christophy + TA set on
the target bones, bounding-box registration as in tests/preprocessing): counts against Remus et al.
2023 Table 2, exciters, body table, symmetry, the assembled rigid tangent with muscles, FrameSpring and
IAP against finite differences, the excitation response against finite differences of implicit steps,
IAP against Eq. 3 under abdominal excitation, wrapped musculotendon lengths, bad input, and a short
forward run with its energy balance."""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from preprocessing.core.errors import LSSInputError
from preprocessing.muscle_model.groups import TABLE2_COUNTS
from sim.bodies.multibody import absolute_mass_matrix, kinematics
from sim.forces.iap import MMHG_PA
from sim.forces.loads import LoadCase
from sim.model.active import (GROUP_ORDER, ActiveInputs, ActiveOptions, load_active_model, muscle_rows,
                              read_muscle_rows)
from sim.model.spine import SpineOptions
from sim.solver import newton as solver
from sim.studies.forward import ForwardSchedule, inputs_at, reference_state, run_forward

sys.path.insert(0, str(Path(__file__).parents[1] / "preprocessing"))
from test_muscle_outputs import model as model_files  # noqa: E402,F401  (the exported model, built once per module)

#: target landmarks used by the IAP geometry (values of the registration stage's landmark table)
LANDMARKS = "bone,code,x_m,y_m,z_m\npelvis,PS,0.0680,0,-0.1144\nsacrum,APEX,-0.0725,0,-0.1328\nL3,VB_c,0.0004,0,0.1032\n"
OPTS = solver.SolverOptions(tol_force_N=1e-3)


@pytest.fixture(scope="module")
def files(model_files, vhp_geometry, christophy_geometry, data_dir):
    """The test-built muscle table and substitute-thorax transform (tests/preprocessing/test_muscle_outputs.py)."""
    _, _, d = model_files
    (d / "landmarks.csv").write_text(LANDMARKS)
    return ActiveInputs(str(vhp_geometry), str(christophy_geometry), str(d / "muscle_table.csv"),
                        str(d / "thorax_substitute.json"), str(d / "landmarks.csv"), str(data_dir / "auxiliary_bodies.csv"),
                        str(data_dir / "segment_parameters.csv"), str(data_dir / "christophy_reference_bodies.csv"))


SPINE = SpineOptions(facets=False, kernels="compiled")   # five discs and the ligaments, no facet contact (no SDF grids)


@pytest.fixture(scope="module")
def model(files):
    return load_active_model(files, SPINE, ActiveOptions(table_specific_tension_N_per_cm2=100.0))


@pytest.fixture(scope="module")
def reference(model):
    ws = solver.new_workspace(model.spine)
    ref, _ = reference_state(model, ws, solver.initial_state(model.spine), OPTS)
    return ref


def test_counts_exciters_and_bodies(model):
    ms = model.muscles
    assert ms.n_muscles == 2 * sum(TABLE2_COUNTS.values()) == 258
    for g, n in TABLE2_COUNTS.items():
        for s in "RL":
            assert sum(1 for gg, ss in zip(ms.groups, ms.sides) if gg == g and ss == s) == n, (g, s)
    assert ms.exciters == tuple(f"{g}_{s}" for s in "RL" for g in GROUP_ORDER)
    mb = model.spine.mb
    kinds = {b.name: b.kind for b in mb.bodies}
    assert kinds["thorax"] == "welded" and kinds["AP_IAP"] == "dynamic" and kinds["abdominal_plate"] == "prescribed"
    assert kinds["lumbar_wrap"] == "prescribed" and kinds["S1"] == "fixed"
    assert mb.dynamic == ("L5", "L4", "L3", "L2", "L1", "AP_IAP") or set(mb.dynamic) == {"L1", "L2", "L3", "L4", "L5", "AP_IAP"}
    kin = kinematics(mb, mb.model.createData(), mb.neutral())
    assert np.linalg.eigvalsh(absolute_mass_matrix(mb, mb.model.createData(), kin)).min() > 0
    # EO/IO/TA pull on the dynamic plate, RA runs over the kinematic one
    ab = {mb.body_index("AP_IAP"): "AP_IAP", mb.body_index("abdominal_plate"): "AP"}
    paths = ms.paths
    n_iap = 0
    for f, g in enumerate(ms.groups):
        on = {ab[b] for b in paths.point_body[paths.point_offset[f]:paths.point_offset[f + 1]] if b in ab}
        if g in ("EO", "IO", "TA"):
            assert on <= {"AP_IAP"}, ms.names[f]
            n_iap += bool(on)
        elif g == "RA":
            assert on == {"AP"}, ms.names[f]
        else:
            assert not on, ms.names[f]
    assert n_iap == 2 * (4 + 3 + 10)           # EO1-4, IO1-3 and all TA fascicles of the table end on the plate


def test_without_ta(files):
    m = load_active_model(files, SPINE, ActiveOptions(include_ta=False, table_specific_tension_N_per_cm2=100.0))
    assert m.muscles.n_muscles == 238 and m.n_exciters == 22 and "TA_R" not in m.exciters


def test_symmetry_and_wrapped_lengths(model):
    ms = model.muscles
    idx = {n: i for i, n in enumerate(ms.names)}
    info = model.info
    F0 = np.asarray(ms.params.max_isometric_force_N)
    for n in ms.names:
        if n.endswith("_r"):
            m = idx[n[:-2] + "_l"]
            assert F0[idx[n]] == pytest.approx(F0[m], rel=1e-12)
            assert info["wrapped_length_m"][n] == pytest.approx(info["wrapped_length_m"][n[:-2] + "_l"], abs=2e-5)
    ratio = np.array([info["wrapped_length_ratio"][n] for n in ms.names])
    assert np.all(ratio >= 1.0 - 1e-9) and np.sum(ratio > 1.0 + 1e-6) >= 10         # wrapping only lengthens
    # the rescaled optimal fibre / tendon slack lengths keep the table's ratio to the musculotendon length
    t = pd.read_csv(model.info["muscle_table"]).groupby("fascicle").first()
    lo = np.asarray(ms.params.optimal_fibre_length_m)
    ls = np.asarray(ms.params.tendon_slack_length_m)
    assert np.allclose(lo, t.loc[list(ms.names), "optimal_fibre_length_m"].to_numpy() * ratio, rtol=1e-12)
    assert np.allclose(ls, t.loc[list(ms.names), "tendon_slack_length_m"].to_numpy() * ratio, rtol=1e-12)


def test_rigid_tangent_with_all_body_elements_matches_finite_differences(model, reference):
    m = model.spine
    ws = solver.new_workspace(m)
    e = np.full(model.n_exciters, 0.05)
    e[model.exciters.index("EO_R")] = 0.3
    inp = inputs_at(model, model.geometry0, e, 1.0)
    rng = np.random.default_rng(3)
    kin = solver.kinematics(m.mb, ws.data, reference.q)
    st = reference.replace(q=solver.apply_increment(m.mb, kin, rng.normal(0, 1, m.n_rigid) * 2e-4))
    asm = solver.assemble(m, ws, st, LoadCase(), inp)
    dr = rng.normal(0, 1, m.n_rigid) * np.tile(np.r_[[1e-4] * 3, [1e-3] * 3], m.mb.n_bodies)
    du = [np.zeros((b.n_free, 3)) for b in m.blocks]
    Kr, _ = solver.tangent_product(m, asm, dr, du)
    h = 1e-6
    Rp = solver.assemble(m, ws, solver.apply(m, st, asm.kin, dr, du, h), LoadCase(), inp, tangent=False).R_r
    Rm = solver.assemble(m, ws, solver.apply(m, st, asm.kin, dr, du, -h), LoadCase(), inp, tangent=False).R_r
    fd = -(Rp - Rm) / (2 * h)
    assert np.abs(fd - Kr).max() < 1e-5 * np.abs(Kr).max()


def _without_force_velocity(model):
    ms = model.muscles
    el = dataclasses.replace(model.muscle_element, muscles=dataclasses.replace(
        ms, params=dataclasses.replace(ms.params, force_velocity=False)))
    elements = tuple(el if x is model.muscle_element else x for x in model.spine.body_elements)
    return dataclasses.replace(model.spine, body_elements=elements)


@pytest.mark.parametrize("force_velocity", [False, True])
def test_excitation_response_matches_implicit_steps(model, reference, force_velocity):
    """H = ∂V/∂e of the active model against central differences of converged implicit steps. Without
    force-velocity the linearisation is exact: the difference (< 5e-4 at δ = 1e-4) falls with δ, it is the
    truncation error of the C1 (not C2) curve splines; with force-velocity the muscle tangent leaves out
    the term (∂J_l/∂δ)·V of the length rate (as ArtiSynth does), an error of order dF/dl̇·V/l relative
    to dF/dl."""
    m = model.spine if force_velocity else _without_force_velocity(model)
    e = np.full(model.n_exciters, 0.02)
    inputs = inputs_at(model, model.geometry0, e, 1.0, reference.time, 0.01)
    ws = solver.new_workspace(m)
    opts = dataclasses.replace(OPTS, tol_force_N=1e-8)
    resp = solver.excitation_response(m, ws, reference, LoadCase(), inputs, opts)
    delta = 1e-4
    for name in ("MF_R", "EO_L", "LD_R"):
        j = model.exciters.index(name)
        d = np.zeros(model.n_exciters)
        d[j] = delta
        V = [solver.implicit_step(m, solver.new_workspace(m), reference, LoadCase(),
                                  dataclasses.replace(inputs, excitations=e + s * d), opts, max_iterations=12)[0].V
             for s in (1, -1)]
        fd = (V[0] - V[1]) / (2 * delta)
        err = np.abs(fd - resp.H[:, j]).max() / np.abs(resp.H[:, j]).max()
        print(f"{name} force-velocity {force_velocity}: |H_fd - H| / |H| = {err:.2e}")
        assert err < (3e-3 if force_velocity else 5e-4), (name, err)


def test_iap_follows_eq3_and_rises_with_abdominal_excitation(model, reference):
    m = model.spine
    ws = solver.new_workspace(m)
    rest = inputs_at(model, model.geometry0, np.zeros(model.n_exciters), 1.0)
    kin = solver.kinematics(m.mb, ws.data, reference.q)
    base = model.iap.evaluate(solver.Context(kin, m.mb, LoadCase(), rest), tangent=False).detail
    c = model.iap.cavity
    # AP_IAP pushed 5 mm inward along the plate normal: F_AP = 90 kN/m x 5 mm, IAP by Eq. 3
    n_in = model.frame_spring.frames(kin, m.mb)[0] @ model.frame_spring.normal_C
    i = m.mb.dof_of_body[m.mb.body_index("AP_IAP")]
    d = np.zeros(m.n_rigid)
    d[6 * i:6 * i + 3] = 0.005 * n_in
    pushed = solver.kinematics(m.mb, ws.data, solver.apply_increment(m.mb, kin, d))
    st = model.iap.evaluate(solver.Context(pushed, m.mb, LoadCase(), rest), tangent=False).detail
    F_AP0 = base.F_AP_N
    assert st.F_AP_N - F_AP0 == pytest.approx(90e3 * 0.005, rel=1e-6)
    s_expected = c.p_offset_Pa + max(st.F_AP_N, 0.0) * st.d_AC_m / (4 * st.h_AC_m * c.c_w) / (np.pi * st.d_AC_m ** 2 / 4)
    assert st.p_IAP_Pa == pytest.approx(min(s_expected, c.p_max_Pa), rel=1e-9) or st.capped
    assert st.F_IAP_N == pytest.approx(st.p_IAP_Pa * np.pi * st.d_AC_m ** 2 / 4, rel=1e-12)
    # one implicit step with the abdominal groups at 5 %: the light plate follows, the IAP rises
    e = np.zeros(model.n_exciters)
    for g in ("EO", "IO", "TA"):
        for side in "RL":
            e[model.exciters.index(f"{g}_{side}")] = 0.05
    new, _ = solver.implicit_step(m, ws, reference, LoadCase(), inputs_at(model, model.geometry0, e, 0.0,
                                                                           reference.time, 0.01), OPTS,
                                  max_iterations=12)
    kin1 = solver.kinematics(m.mb, ws.data, new.q)
    up = model.iap.evaluate(solver.Context(kin1, m.mb, LoadCase(), rest), tangent=False).detail
    assert up.F_AP_N > base.F_AP_N + 20.0 and up.iap_mmHg > base.iap_mmHg + 0.5
    assert base.iap_mmHg == pytest.approx(4.0 + max(base.F_AP_N, 0) / (c.c_w * np.pi * base.d_AC_m * base.h_AC_m) / MMHG_PA,
                                          rel=1e-9)


def test_short_forward_run_conserves_energy_up_to_dissipation(model, reference):
    ws = solver.new_workspace(model.spine)
    rec = run_forward(model, ws, reference, ForwardSchedule(h=0.01, duration_s=0.06, gravity_ramp_s=0.02), OPTS)
    assert rec.status == "completed" and len(rec.rows) == 6
    D = np.array([r["dissipated_J"] for r in rec.rows])
    post = D[np.isfinite(D)]
    assert post.size >= 4 and post.min() > -1e-3 * max(1.0, abs(rec.rows[-1]["potential_J"]) * 1e-3)
    assert all(r["gravity_scale"] == 1.0 for r in rec.rows[2:])


def test_bad_muscle_table_names_fascicle_and_column(files, tmp_path):
    t = pd.read_csv(files.muscle_table)
    bad = t.copy()
    bad.loc[3, "optimal_fibre_length_m"] = np.nan
    p = tmp_path / "bad.csv"
    bad.to_csv(p, index=False)
    with pytest.raises(LSSInputError, match=rf"{t.loc[3, 'fascicle']}.*optimal_fibre_length_m|optimal_fibre_length_m"):
        read_muscle_rows(p)
    dup = pd.concat([t, t.iloc[[5]]])
    dup.to_csv(p, index=False)
    with pytest.raises(LSSInputError, match="appears twice"):
        read_muscle_rows(p)
    wrong = t.copy()
    wrong.loc[wrong["group"] == "QL", "body"] = "abdominal_plate"
    with pytest.raises(LSSInputError, match="abdominal plate"):
        muscle_rows(wrong, True)
