"""Millard2012 fibre curves: knots / control points of the ArtiSynth and OpenSim constructions, spot values,
continuity, derivatives against finite differences, extrapolation, and the figure.

Reference values: the knot tables that follow from the construction rules of ArtiSynth
``Millard2012AxialMuscle.create*Curve`` with the material defaults, the control points of OpenSim
``SmoothSegmentedFunctionFactory`` with its defaults (rigid-tendon mode), and spot values of both curve sets.
"""
from __future__ import annotations

import numpy as np
import pytest

from analysis.figures.muscle_curves import plot_muscle_curves
from sim.muscles.curves import (CURVE_SETS, BezierCurve, HermiteCurve, artisynth_force_velocity, millard_curves,
                                opensim_active_force_length)

AS = millard_curves("artisynth")
OS = millard_curves("opensim")


def _knots(c: HermiteCurve) -> np.ndarray:
    return np.c_[c.x, c.y, c.dy]


def test_unknown_curve_set_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown Millard curve set 'bogus'.*artisynth, opensim"):
        millard_curves("bogus")
    assert CURVE_SETS == ("artisynth", "opensim")
    assert millard_curves().name == "artisynth"


def test_artisynth_knot_tables():
    np.testing.assert_allclose(_knots(AS.afl), [[0.4441, 0, 0], [0.73, 0.767368, 0.8616], [1, 1, 0],
                                                [1.8123, 0, 0]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(_knots(AS.fv), [
        [-1, 0, 0.01], [-0.9, 0.013, 0.25], [-0.3208421053, 0.2629717727, 0.7948374269], [0, 1, 5],
        [0.1059793814, 1.206217703, 0.4019299987], [0.9, 1.392, 0.15], [1, 1.4, 0.01]], rtol=0, atol=1e-9)
    np.testing.assert_allclose(_knots(AS.pfl), [
        [1, 0, 0], [1.01815116, 0.0006684166234, 0.1053424921], [1.035, 0.0035, 0.2],
        [1.384804089, 0.2383687476, 1.569524593], [1.7, 1, 2.857142857]], rtol=0, atol=1e-8)


def test_artisynth_force_velocity_with_importer_end_slopes():
    # the OpenSim importer's FV (slopes at ±vmax 0): the anti-inflexion knots move
    fv0 = artisynth_force_velocity(concentric_slope_at_vmax=0.0, eccentric_slope_at_vmax=0.0)
    np.testing.assert_allclose(_knots(fv0), [
        [-1, 0, 0], [-0.9, 0.0125, 0.25], [-0.3210526316, 0.2624116537, 0.7949967511], [0, 1, 5],
        [0.106185567, 1.206653597, 0.4023545883], [0.9, 1.3925, 0.15], [1, 1.4, 0]], rtol=0, atol=1e-9)


def test_opensim_control_points():
    P = np.stack([OS.afl.control_x, OS.afl.control_y], axis=-1)[:, [0, 1, 3, 5]]
    np.testing.assert_allclose(P, [
        [(0.4441, 0), (0.469831, 0), (0.484126, 0.040522), (0.58705, 0.405224)],
        [(0.58705, 0.405224), (0.681707, 0.740633), (0.707002, 0.790633), (0.84, 0.905224)],
        [(0.84, 0.905224), (0.939, 0.990522), (0.955, 1.0), (1.0, 1.0)],
        [(1.0, 1.0), (1.0675, 1.0), (1.110615, 0.95), (1.43115, 0.5)],
        [(1.43115, 0.5), (1.751685, 0.05), (1.7898, 0.0), (1.8123, 0.0)]], rtol=0, atol=6e-7)
    P = np.stack([OS.fv.control_x, OS.fv.control_y], axis=-1)[:, [0, 1, 3, 5]]
    np.testing.assert_allclose(P, [
        [(-1, 0), (-0.971, 0), (-0.929, 0.00525), (-0.9, 0.0125)],
        [(-0.9, 0.0125), (-0.471105, 0.119724), (-0.093105, 0.534474), (0, 1)],
        [(0, 1), (0.043536, 1.21768), (0.205536, 1.28833), (0.9, 1.3925)],
        [(0.9, 1.3925), (0.941, 1.39865), (0.959, 1.4), (1, 1.4)]], rtol=0, atol=6e-7)
    P = np.stack([OS.pfl.control_x, OS.pfl.control_y], axis=-1)[:, [0, 1, 3, 5]]
    np.testing.assert_allclose(P, [
        [(1, 0), (1.01225, 0), (1.02275, 0.00105), (1.035, 0.0035)],
        [(1.035, 0.0035), (1.273019, 0.051104), (1.472519, 0.350054), (1.7, 1)]], rtol=0, atol=6e-7)
    # P1 = P2 and P3 = P4 (corner construction)
    for c in (OS.afl, OS.fv, OS.pfl):
        assert np.array_equal(c.control_x[:, 1], c.control_x[:, 2]) and np.array_equal(c.control_y[:, 3],
                                                                                       c.control_y[:, 4])


@pytest.mark.parametrize("curves", [AS, OS], ids=CURVE_SETS)
def test_anchor_values(curves):
    y, dy = curves.afl.evaluate(np.array([1.0]))
    assert y[0] == pytest.approx(1.0, abs=1e-13) and dy[0] == pytest.approx(0.0, abs=1e-10)   # peak at l̃ = 1
    y, dy = curves.fv.evaluate(np.array([0.0, -1.0, 1.0]))
    np.testing.assert_allclose(y, [1.0, 0.0, 1.4], atol=1e-13)        # isometric, vmax shortening, max eccentric
    assert dy[0] == pytest.approx(5.0, rel=1e-9)                       # isometric slope
    y, dy = curves.pfl.evaluate(np.array([1.0, 1.7]))                  # strain 0 → 0, strain 0.7 → 1 F_o
    np.testing.assert_allclose(y, [0.0, 1.0], atol=1e-13)
    np.testing.assert_allclose(dy, [0.0, 2.0 / 0.7], rtol=1e-9, atol=1e-12)


SPOT = {  # (x, ArtiSynth, OpenSim)
    "afl": [(0.5, 0.06896, 0.09853), (0.6, 0.40237, 0.45110), (0.8, 0.83926, 0.87068), (1.2, 0.84799, 0.82368),
            (1.4, 0.51136, 0.54373)],
    "fv": [(-0.5, 0.14765, 0.15809), (-0.2, 0.39334, 0.45190), (0.2, 1.24131, 1.26947), (0.5, 1.32348, 1.33113)],
    "pfl": [(1.1, 0.01800, 0.01704), (1.3, 0.13038, 0.12611), (1.5, 0.46567, 0.46026), (1.8, 1.28571, 1.28571)],
}


@pytest.mark.parametrize("which", sorted(SPOT))
def test_spot_values_of_both_sets(which):
    x, ya, yo = (np.array(v) for v in zip(*SPOT[which]))
    np.testing.assert_allclose(getattr(AS, which).evaluate(x)[0], ya, rtol=0, atol=6e-6)
    np.testing.assert_allclose(getattr(OS, which).evaluate(x)[0], yo, rtol=0, atol=6e-6)


@pytest.mark.parametrize("which, grid, maxdiff, where", [
    ("afl", np.linspace(0.3, 2.0, 17001), 0.094, 1.61),
    ("pfl", np.linspace(0.9, 2.0, 11001), 0.0068, 1.24),
])
def test_artisynth_vs_opensim_differences(which, grid, maxdiff, where):
    d = np.abs(getattr(OS, which).evaluate(grid)[0] - getattr(AS, which).evaluate(grid)[0])
    assert d.max() == pytest.approx(maxdiff, abs=6e-4)
    assert grid[np.argmax(d)] == pytest.approx(where, abs=0.01)


def test_force_velocity_difference_with_equal_end_slopes():
    fv0 = artisynth_force_velocity(concentric_slope_at_vmax=0.0, eccentric_slope_at_vmax=0.0)
    v = np.linspace(-1, 1, 20001)
    d = np.abs(OS.fv.evaluate(v)[0] - fv0.evaluate(v)[0])
    assert d.max() == pytest.approx(0.061, abs=6e-4)
    vmax = v[np.argmax(d)]
    assert vmax == pytest.approx(-0.23, abs=0.01)
    assert OS.fv.evaluate(np.array([vmax]))[0][0] == pytest.approx(0.416, abs=2e-3)
    assert fv0.evaluate(np.array([vmax]))[0][0] == pytest.approx(0.355, abs=2e-3)


ALL = [(n, w, getattr(c, w)) for n, c in zip(CURVE_SETS, (AS, OS)) for w in ("afl", "pfl", "fv")]


@pytest.mark.parametrize("name, which, curve", ALL, ids=[f"{n}-{w}" for n, w, _ in ALL])
def test_derivative_matches_central_differences(name, which, curve):
    lo, hi = curve.x_range
    rng = np.random.default_rng(7)
    x = rng.uniform(lo - 0.2, hi + 0.2, 400)
    bp = curve.breakpoints
    x = x[np.min(np.abs(x[:, None] - bp[None, :]), axis=1) > 1e-4]     # FD across a joint sees the one-sided slopes
    h = 1e-6
    y, dy = curve.evaluate(x)
    fd = (curve.evaluate(x + h)[0] - curve.evaluate(x - h)[0]) / (2 * h)
    np.testing.assert_allclose(dy, fd, rtol=1e-6, atol=1e-7)
    assert y.shape == dy.shape == x.shape


@pytest.mark.parametrize("name, which, curve", ALL, ids=[f"{n}-{w}" for n, w, _ in ALL])
def test_c1_continuity_at_the_joints(name, which, curve):
    bp = curve.breakpoints
    eps = 1e-10
    yl, dl = curve.evaluate(bp - eps)
    yr, dr = curve.evaluate(bp + eps)
    y0, _ = curve.evaluate(bp)
    np.testing.assert_allclose(yl, y0, atol=1e-8)
    np.testing.assert_allclose(yr, y0, atol=1e-8)
    np.testing.assert_allclose(dl, dr, atol=1e-5)


def test_extrapolation_as_the_sources():
    # ArtiSynth splines: linear with the end knot's value and slope
    for c in (AS.afl, AS.pfl, AS.fv):
        lo, hi = c.x_range
        for x0, y0, s0, x in ((lo, c.y[0], c.dy[0], lo - 0.3), (hi, c.y[-1], c.dy[-1], hi + 0.3)):
            y, dy = c.evaluate(np.array([x]))
            assert y[0] == pytest.approx(y0 + s0 * (x - x0), abs=1e-14) and dy[0] == pytest.approx(s0, abs=1e-14)
    assert AS.fv.evaluate(np.array([1.5]))[0][0] == pytest.approx(1.4 + 0.01 * 0.5)
    assert AS.fv.evaluate(np.array([-1.5]))[0][0] == pytest.approx(-0.005)    # the muscle zeroes fV below -1
    # OpenSim: flat at the minimum value (AFL), slope 0 / kIso (PFL), slopes at ±vmax (FV)
    np.testing.assert_allclose(OS.afl.evaluate(np.array([0.2, 2.5]))[0], [0.0, 0.0], atol=0)
    np.testing.assert_allclose(OS.pfl.evaluate(np.array([0.8, 2.0]))[0], [0.0, 1.0 + 2.0 / 0.7 * 0.3])
    np.testing.assert_allclose(OS.fv.evaluate(np.array([-1.2, 1.3]))[0], [0.0, 1.4])
    afl01 = opensim_active_force_length(minimum_value=0.1)
    np.testing.assert_allclose(afl01.evaluate(np.array([0.2, 0.4441, 1.8123, 3.0]))[0], 0.1, atol=1e-13)


def test_evaluate_is_vectorised_over_any_shape_and_types():
    x = np.linspace(0.5, 1.5, 12).reshape(3, 4)
    for c in (AS.afl, OS.afl):
        y, dy = c.evaluate(x)
        assert y.shape == dy.shape == (3, 4)
        np.testing.assert_array_equal(y.ravel(), c.evaluate(x.ravel())[0])
    assert isinstance(AS.afl, HermiteCurve) and isinstance(OS.afl, BezierCurve)


def test_curves_are_frozen():
    with pytest.raises(AttributeError):
        AS.afl.name = "x"   # type: ignore[misc]
    with pytest.raises(ValueError):
        AS.afl.x[0] = 0.0
    with pytest.raises(ValueError):
        OS.pfl.control_x[0, 0] = 0.0


def test_figure_is_written(tmp_path):
    out = plot_muscle_curves(tmp_path / "curves.png")
    assert out.exists() and out.stat().st_size > 10_000
