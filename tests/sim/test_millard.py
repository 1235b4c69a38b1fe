"""Rigid-tendon Millard2012 force law: derivatives against finite differences, linearity in activation,
tension-only clamp, fixed-width pennation, passive-only at a = 0, compiled vs numpy path, input validation, and
the activation helpers."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from preprocessing.core.errors import LSSInputError
from sim.muscles.curves import CURVE_SETS, millard_curves
from sim.muscles.millard import (KERNELS, MillardParameters, activation_step, clamp_activation, millard_force)

M = 60
FIELDS = ("F", "dF_dl", "dF_dldot", "dF_da", "passive")


def _params(curves="artisynth", damping=0.0, force_velocity=True, seed=0, m=M):
    rng = np.random.default_rng(seed)
    pen = np.where(np.arange(m) % 2 == 0, 0.0, rng.uniform(0.05, 0.5, m))       # half unpennated
    return MillardParameters.create([f"fascicle_{i}" for i in range(m)], rng.uniform(20, 800, m),
                                    rng.uniform(0.03, 0.2, m), rng.uniform(0.0, 0.15, m), pen,
                                    max_contraction_velocity=rng.uniform(5, 15, m), fibre_damping=damping,
                                    force_velocity=force_velocity, curves=curves)


def _state(p: MillardParameters, seed=1):
    """Random states: fibre lengths 0.5-1.75 l_opt, lengthening and shortening up to |ṽ| ≈ 1.2."""
    rng = np.random.default_rng(seed)
    lf = p.optimal_fibre_length_m * rng.uniform(0.5, 1.75, p.m)
    lm = np.sqrt(np.maximum(lf ** 2 - p.height_m ** 2, 1e-6))
    l = p.tendon_slack_length_m + lm
    vn = rng.uniform(-1.2, 1.2, p.m)
    ldot = vn * p.optimal_fibre_length_m * p.max_contraction_velocity / (lm / lf)
    a = rng.uniform(0.0, 1.0, p.m)
    return l, ldot, a


CASES = [(cs, beta, fv) for cs in CURVE_SETS for beta in (0.0, 0.1) for fv in (True, False)]


@pytest.mark.parametrize("curves, damping, force_velocity", CASES)
@pytest.mark.parametrize("kernels", KERNELS)
def test_derivatives_match_central_differences(curves, damping, force_velocity, kernels):
    p = _params(curves, damping, force_velocity)
    l, ldot, a = _state(p)
    r = millard_force(p, l, ldot, a, kernels=kernels)
    ok = ~r.clamped
    # stay away from curve joints and the ṽ = -1 cut, where a central difference straddles two pieces
    c = p.curves
    far = np.ones(p.m, bool)
    for x, curve in ((r.fibre_length_norm, c.afl), (r.fibre_length_norm, c.pfl), (r.fibre_velocity_norm, c.fv)):
        far &= np.min(np.abs(x[:, None] - np.r_[curve.breakpoints, -1.0][None, :]), axis=1) > 1e-3
    sel = ok & far
    assert sel.sum() > 30
    hl = 1e-7
    dl = (millard_force(p, l + hl, ldot, a, kernels).F - millard_force(p, l - hl, ldot, a, kernels).F) / (2 * hl)
    hv = 1e-6
    dv = (millard_force(p, l, ldot + hv, a, kernels).F - millard_force(p, l, ldot - hv, a, kernels).F) / (2 * hv)
    ha = 1e-6
    da = (millard_force(p, l, ldot, a + ha, kernels).F - millard_force(p, l, ldot, a - ha, kernels).F) / (2 * ha)
    scale = p.max_isometric_force_N[sel]
    np.testing.assert_allclose(r.dF_dl[sel], dl[sel], rtol=1e-5, atol=1e-6 * scale.max() / 0.01)
    np.testing.assert_allclose(r.dF_dldot[sel], dv[sel], rtol=1e-5, atol=1e-7 * scale.max())
    np.testing.assert_allclose(r.dF_da[sel], da[sel], rtol=1e-6, atol=1e-8 * scale.max())
    if not force_velocity and damping == 0.0:
        assert np.all(r.dF_dldot == 0.0)


@pytest.mark.parametrize("curves", CURVE_SETS)
def test_linear_in_activation_and_passive_only_at_zero(curves):
    p = _params(curves)
    l, ldot, _ = _state(p)
    r0 = millard_force(p, l, ldot, np.zeros(p.m))
    r1 = millard_force(p, l, ldot, np.ones(p.m))
    a = np.random.default_rng(3).uniform(0, 1, p.m)
    ra = millard_force(p, l, ldot, a)
    assert not ra.clamped.any()                                   # β = 0: never clamped for cos α >= 0
    np.testing.assert_allclose(ra.F, a * ra.dF_da + ra.passive, rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(ra.F, r0.F + a * (r1.F - r0.F), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(ra.dF_da, r1.F - r0.F, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(r0.F, r0.passive, rtol=0, atol=0)  # a = 0: passive force only
    np.testing.assert_array_equal(ra.passive, r0.passive)
    # passive force is the PFL curve alone (β = 0): zero below the strain at zero force
    fP, _ = p.curves.pfl.evaluate(r0.fibre_length_norm)
    np.testing.assert_allclose(r0.F, p.max_isometric_force_N * fP * r0.cos_pennation, rtol=1e-13, atol=1e-12)
    assert np.all(r0.F[r0.fibre_length_norm < 1.0] == 0.0) and np.all(ra.F >= 0.0)


def test_isometric_optimal_length_gives_max_isometric_force_along_the_tendon():
    p = _params()
    l = p.tendon_slack_length_m + p.optimal_fibre_length_m * np.cos(p.pennation_rad)
    r = millard_force(p, l, np.zeros(p.m), np.ones(p.m))
    np.testing.assert_allclose(r.fibre_length_norm, 1.0, rtol=1e-13)
    np.testing.assert_allclose(r.F, p.max_isometric_force_N * np.cos(p.pennation_rad), rtol=1e-12)


def test_fixed_width_pennation_identities():
    p = _params()
    l, ldot, a = _state(p)
    r = millard_force(p, l, ldot, a)
    lf = r.fibre_length_norm * p.optimal_fibre_length_m
    sin = np.sqrt(1.0 - r.cos_pennation ** 2)
    np.testing.assert_allclose(lf * sin, p.height_m, rtol=1e-9, atol=1e-14)            # l_f sin α = H
    np.testing.assert_allclose(lf * r.cos_pennation, l - p.tendon_slack_length_m, rtol=1e-12)   # l_f cos α = l_m
    np.testing.assert_allclose(p.height_m, p.optimal_fibre_length_m * np.sin(p.pennation_rad), rtol=1e-15)
    unp = p.pennation_rad == 0
    assert np.all(r.cos_pennation[unp] == 1.0) and np.all(p.height_m[unp] == 0.0)
    # rigid tendon: fibre velocity = cos α · l̇
    np.testing.assert_allclose(r.fibre_velocity_norm * p.optimal_fibre_length_m * p.max_contraction_velocity,
                               ldot * r.cos_pennation, rtol=1e-12)


def test_tension_only_clamp():
    # strong damping and fast shortening: F_o (a fL fV + fP + β ṽ) cos α < 0 → clamped to 0, zero derivatives
    p = _params(damping=0.5)
    l = p.tendon_slack_length_m + p.optimal_fibre_length_m * np.cos(p.pennation_rad)
    ldot = -0.2 * p.optimal_fibre_length_m * p.max_contraction_velocity / np.cos(p.pennation_rad)   # ṽ = -0.2
    a = np.linspace(0.0, 1.0, p.m)
    raw = a * 1.0 * p.curves.fv.evaluate(np.full(p.m, -0.2))[0] + 0.5 * -0.2        # fL(1) = 1, fP(1) = 0
    for kernels in KERNELS:
        r = millard_force(p, l, ldot, a, kernels)
        np.testing.assert_array_equal(r.clamped, raw < 0)
        assert r.clamped.any() and (~r.clamped).any()
        for f in FIELDS:
            assert np.all(getattr(r, f)[r.clamped] == 0.0), f
        assert np.all(r.F >= 0.0)
        np.testing.assert_allclose(r.F, a * r.dF_da + r.passive, rtol=1e-13, atol=1e-10)
        np.testing.assert_allclose(r.F[~r.clamped], (raw * p.max_isometric_force_N * np.cos(p.pennation_rad))[
            ~r.clamped], rtol=1e-10)
    # a muscle shorter than its tendon with pennation: cos α < 0 → no force (ArtiSynth computeF)
    q = MillardParameters.create(["pennated"], [100.0], [0.1], [0.2], [0.3])
    r = millard_force(q, np.array([0.15]), np.array([0.0]), np.array([1.0]))
    assert r.clamped[0] and r.F[0] == 0.0 and r.cos_pennation[0] < 0


def test_force_velocity_cut_below_minus_vmax():
    p = MillardParameters.create(["a"], [100.0], [0.1], [0.05])
    l = np.array([0.15])
    r = millard_force(p, l, np.array([-1.5 * 0.1 * 10.0]), np.array([1.0]))
    assert r.fibre_velocity_norm[0] == pytest.approx(-1.5)
    assert r.F[0] == 0.0 and r.dF_dldot[0] == 0.0 and r.dF_da[0] == 0.0
    r = millard_force(p, l, np.array([0.0]), np.array([1.0]))
    assert r.F[0] == pytest.approx(100.0)


@pytest.mark.parametrize("curves", CURVE_SETS)
@pytest.mark.parametrize("damping", (0.0, 0.2))
def test_compiled_and_numpy_paths_agree(curves, damping):
    p = _params(curves, damping, m=258, seed=5)
    l, ldot, a = _state(p, seed=6)
    rc = millard_force(p, l, ldot, a, "compiled")
    rn = millard_force(p, l, ldot, a, "numpy")
    for f in FIELDS + ("fibre_length_norm", "fibre_velocity_norm", "cos_pennation"):
        np.testing.assert_allclose(getattr(rc, f), getattr(rn, f), rtol=1e-11, atol=1e-9, err_msg=f)
    np.testing.assert_array_equal(rc.clamped, rn.clamped)
    with pytest.raises(ValueError, match="kernels"):
        millard_force(p, l, ldot, a, "fortran")


def test_shape_mismatch_of_the_state_is_an_error():
    p = _params(m=3)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        millard_force(p, np.ones(3), np.zeros(2), np.zeros(3))


def _create(**over):
    kw = dict(names=["MF_L1_a", "MF_L2_b", "IL_c"], max_isometric_force_N=[100.0, 200.0, 300.0],
              optimal_fibre_length_m=[0.05, 0.06, 0.07], tendon_slack_length_m=[0.01, 0.02, 0.0],
              pennation_rad=[0.0, 0.1, 0.2])
    kw.update(over)
    return MillardParameters.create(**kw, source="muscle_table.csv")


@pytest.mark.parametrize("field, values, fascicle", [
    ("max_isometric_force_N", [100.0, np.nan, 300.0], "MF_L2_b"),
    ("optimal_fibre_length_m", [0.05, 0.06, -0.07], "IL_c"),
    ("optimal_fibre_length_m", [0.0, 0.06, 0.07], "MF_L1_a"),
    ("tendon_slack_length_m", [0.01, -0.02, 0.0], "MF_L2_b"),
    ("pennation_rad", [0.0, np.pi / 2, 0.2], "MF_L2_b"),
    ("max_isometric_force_N", [100.0, 200.0, np.inf], "IL_c"),
])
def test_validation_names_fascicle_and_field(field, values, fascicle):
    with pytest.raises(LSSInputError) as ei:
        _create(**{field: values})
    msg = str(ei.value)
    assert f"fascicle '{fascicle}'" in msg and f"field {field}" in msg and "muscle_table.csv" in msg
    assert "expected a finite number" in msg


def test_validation_of_lengths_scalars_and_options():
    with pytest.raises(LSSInputError, match=r"field tendon_slack_length_m has shape \(2,\).*\(3,\)"):
        _create(tendon_slack_length_m=[0.01, 0.02])
    with pytest.raises(LSSInputError, match="fascicle 'IL_c', field fibre_damping"):
        _create(fibre_damping=[0.0, 0.1, -0.1])
    with pytest.raises(LSSInputError, match="fascicle 'MF_L1_a', field max_contraction_velocity"):
        _create(max_contraction_velocity=0.0)
    with pytest.raises(ValueError, match="unknown Millard curve set"):
        _create(curves="hill")
    p = _create(max_contraction_velocity=12.0)
    np.testing.assert_array_equal(p.max_contraction_velocity, [12.0, 12.0, 12.0])
    np.testing.assert_array_equal(p.fibre_damping, [0.0, 0.0, 0.0])
    assert p.curves.name == "artisynth" and p.force_velocity is True
    with pytest.raises(ValueError):
        p.max_isometric_force_N[0] = 1.0                  # frozen arrays
    with pytest.raises(AttributeError):
        p.force_velocity = False                          # type: ignore[misc]
    q = _create(curves=millard_curves("opensim"), force_velocity=False)
    assert q.curves.name == "opensim"


def test_clamp_activation():
    np.testing.assert_array_equal(clamp_activation([-0.5, 0.0, 0.3, 1.0, 1.7]), [0.0, 0.0, 0.3, 1.0, 1.0])


def test_activation_step_solves_the_backward_euler_equation():
    rng = np.random.default_rng(11)
    ap = rng.uniform(0, 1, 200)
    e = rng.uniform(-0.2, 1.2, 200)
    h = 0.005
    a, da_de = activation_step(ap, e, h)
    ec = np.clip(e, 0, 1)
    tau = np.where(ec > ap, 0.010, 0.040) * (0.5 + 1.5 * a)
    np.testing.assert_allclose((a - ap) * tau, h * (ec - a), atol=1e-14)          # the implicit step
    assert np.all((a - ap) * (ec - a) >= -1e-15)                                 # a between a_prev and e
    eps = 1e-7
    inside = (e > eps) & (e < 1 - eps) & (np.abs(e - ap) > eps)
    fd = (activation_step(ap, e + eps, h)[0] - activation_step(ap, e - eps, h)[0]) / (2 * eps)
    np.testing.assert_allclose(da_de[inside], fd[inside], rtol=1e-6)
    assert np.all(da_de[(e <= 0) | (e >= 1)] == 0.0)


def test_activation_step_time_constants():
    # first-order convergence to the ODE ȧ = (e − a)/(τ (0.5 + 1.5 a)) over 20 ms, up and down
    def ode(tau, e):
        return lambda t, a: (e - a) / (tau * (0.5 + 1.5 * a))

    ref_up = solve_ivp(ode(0.010, 1.0), (0, 0.02), [0.0], rtol=1e-12, atol=1e-14).y[0, -1]
    ref_down = solve_ivp(ode(0.040, 0.0), (0, 0.02), [1.0], rtol=1e-12, atol=1e-14).y[0, -1]
    errors = []
    for n in (200, 400):
        a_up, a_down = np.array([0.0]), np.array([1.0])
        for _ in range(n):
            a_up, _ = activation_step(a_up, np.array([1.0]), 0.02 / n)
            a_down, _ = activation_step(a_down, np.array([0.0]), 0.02 / n)
        errors.append((abs(a_up[0] - ref_up), abs(a_down[0] - ref_down)))
    assert max(errors[1]) < 2e-3
    assert errors[0][0] / errors[1][0] == pytest.approx(2.0, rel=0.1)     # backward Euler: first order
    assert errors[0][1] / errors[1][1] == pytest.approx(2.0, rel=0.1)
    assert 1.0 - ref_up < ref_down                                          # activation faster than deactivation
    # constant excitation is a fixed point, and the step converges to it
    a, _ = activation_step(np.array([0.3]), np.array([0.3]), 0.01)
    assert a[0] == pytest.approx(0.3, abs=1e-15)
    with pytest.raises(ValueError):
        activation_step(np.array([0.3]), np.array([0.3]), 0.0)
