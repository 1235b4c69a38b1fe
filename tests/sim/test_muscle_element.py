"""The muscle body element on a small multibody: generalised forces against the path-length
derivative, the tangent, the velocity term and the excitation derivative against finite differences,
linearity in the excitations, exciter saturation and the resting tone."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from _paths_helpers import rows  # tests/sim helper module
from sim.bodies.multibody import Body, apply_increment, build_multibody, kinematics
from sim.forces.elements import Context, StepInputs
from sim.forces.loads import LoadCase
from sim.muscles.element import MuscleElement, MuscleSet
from sim.muscles.millard import MillardParameters
from sim.muscles.paths import build_path_set, evaluate_paths, straight_geometry

RNG = np.random.default_rng(5)


@pytest.fixture(scope="module")
def setup():
    I = np.diag([0.01, 0.02, 0.015])
    bodies = [Body("A", "dynamic", np.array([0.0, 0.0, 0.1]), mass=1.0, com_ref=np.array([0.0, 0.0, 0.1]), inertia=I),
              Body("B", "dynamic", np.array([0.0, 0.0, 0.2]), mass=1.0, com_ref=np.array([0.0, 0.0, 0.2]), inertia=I,
                   parent="A"),
              Body("T", "welded", np.array([0.02, 0.0, 0.3]), parent="B"),
              Body("G", "fixed", np.zeros(3))]
    mb = build_multibody(bodies, gravity=np.zeros(3))
    table = pd.DataFrame(
        rows("m1", [("G", (0.05, 0.03, 0.0), False), ("A", (0.04, 0.03, 0.12), True), ("T", (0.03, 0.02, 0.31), False)])
        + rows("m2", [("G", (-0.05, -0.03, 0.0), False), ("B", (-0.03, -0.02, 0.21), False)])
        + rows("m3", [("A", (0.02, -0.04, 0.1), False), ("T", (0.025, -0.03, 0.3), False)]))
    paths = build_path_set(table, mb)
    geom = straight_geometry(paths)
    kin0 = kinematics(mb, mb.model.createData(), mb.neutral())
    return mb, paths, geom, kin0


def _element(paths, geom, mb, kin0, damping=0.1):
    L0 = evaluate_paths(geom, mb, kin0).lengths
    # optimal fibre lengths around the current lengths: active and passive force, both pennated and not
    params = MillardParameters.create(paths.names, [300.0, 500.0, 200.0], 0.6 * L0, 0.25 * L0, [0.0, 0.2, 0.1],
                                      fibre_damping=damping, curves="artisynth")
    ms = MuscleSet(paths, params, ("E0", "E1"), np.array([0, 1, 0]), ("G1", "G2", "G1"), ("R", "R", "R"))
    return MuscleElement(ms, kernels="numpy")


def _ctx(mb, q, e, geom, V):
    kin = kinematics(mb, mb.model.createData(), q)
    return Context(kin, mb, LoadCase(), StepInputs(excitations=np.asarray(e, float), paths=geom), None, V), kin


def test_forces_tangent_velocity_and_excitation_derivatives(setup):
    mb, paths, geom, kin0 = setup
    el = _element(paths, geom, mb, kin0)
    q = apply_increment(mb, kin0, RNG.normal(0, 1, 12) * np.r_[[1e-3] * 3, [0.03] * 3, [1e-3] * 3, [0.03] * 3])
    V = RNG.normal(0, 0.05, 12)
    e = np.array([0.3, 0.6])
    ctx, kin = _ctx(mb, q, e, geom, V)
    r = el.evaluate(ctx, tangent=True)
    st = r.detail
    assert np.all(st.forces.F > 0) and np.any(st.forces.fibre_length_norm > 1.1)   # passive force engaged
    # W = −J_lᵀ F (virtual work of the tensions)
    J = evaluate_paths(geom, mb, kin).J_l
    assert np.allclose(r.W, -J.T @ st.forces.F, rtol=1e-12, atol=1e-12)
    # K = −∂W/∂δ (at rest: the element leaves out the term (∂J_l/∂δ) V of the rate, as ArtiSynth's
    # MultiPointSpring Jacobian does), Cbb = −∂W/∂V, ∂W/∂e: central differences
    h = 1e-6
    r0 = el.evaluate(_ctx(mb, q, e, geom, None)[0], tangent=True)
    for j in range(12):
        d = np.zeros(12)
        d[j] = h
        Wp = el.evaluate(_ctx(mb, apply_increment(mb, kin, d), e, geom, None)[0], False).W
        Wm = el.evaluate(_ctx(mb, apply_increment(mb, kin, -d), e, geom, None)[0], False).W
        fd = -(Wp - Wm) / (2 * h)
        assert np.abs(fd - r0.Kbb[:, j]).max() < 1e-6 * np.abs(r0.Kbb).max(), j
        Wp = el.evaluate(_ctx(mb, q, e, geom, V + d)[0], False).W
        Wm = el.evaluate(_ctx(mb, q, e, geom, V - d)[0], False).W
        assert np.abs(-(Wp - Wm) / (2 * h) - r.Cbb[:, j]).max() < 1e-6 * np.abs(r.Cbb).max(), j
    dW = r.d_inputs["excitations"][1]
    for k in range(2):
        d = np.zeros(2)
        d[k] = 1e-4
        fd = (el.evaluate(_ctx(mb, q, e + d, geom, V)[0], False).W
              - el.evaluate(_ctx(mb, q, e - d, geom, V)[0], False).W) / 2e-4
        assert np.allclose(fd, dW[:, k], rtol=1e-7, atol=1e-9 * np.abs(dW).max())
    assert np.abs(r.Cbb).max() > 0 and np.abs(dW).max() > 0


def test_force_is_affine_in_the_excitations_and_saturates(setup):
    mb, paths, geom, kin0 = setup
    el = _element(paths, geom, mb, kin0, damping=0.0)
    q = mb.neutral()
    W = [el.evaluate(_ctx(mb, q, [x, 0.2], geom, None)[0], False).W for x in (0.1, 0.4, 0.7)]
    assert np.allclose(W[2] - W[1], W[1] - W[0], rtol=1e-12, atol=1e-12)
    # resting tone: e = 0 still activates every fascicle by 0.1 %; saturation at 1 − tone
    st = el.evaluate(_ctx(mb, q, [0.0, 0.0], geom, None)[0], False).detail
    assert np.allclose(st.activations, 0.001)
    r = el.evaluate(_ctx(mb, q, [1.0, 0.5], geom, None)[0], False)
    assert np.allclose(r.detail.activations, [1.0, 0.501, 1.0])
    assert np.all(r.d_inputs["excitations"][1][:, 0] == 0)             # exciter 0 saturated: no derivative
    with pytest.raises(ValueError, match="excitations"):
        el.evaluate(_ctx(mb, q, [0.1, 0.2, 0.3], geom, None)[0], False)


def test_missing_path_geometry_is_a_clear_error(setup):
    mb, paths, geom, kin0 = setup
    el = _element(paths, geom, mb, kin0)
    kin = kinematics(mb, mb.model.createData(), mb.neutral())
    with pytest.raises(ValueError, match="PathGeometry"):
        el.evaluate(Context(kin, mb, LoadCase(), StepInputs(excitations=np.zeros(2))), False)
