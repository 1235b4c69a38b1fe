"""Normalised curves of the Millard2012 Hill-type muscle (Millard et al. 2013, J Biomech Eng 135:021005).

Three curves of the fibre enter the rigid-tendon force law (:mod:`sim.muscles.millard`), each a function of one
normalised variable with an exact first derivative:

* AFL, the active force-length multiplier fL(l̃_f), l̃_f = fibre length / optimal fibre length;
* PFL, the passive (fibre) force-length multiplier fP(l̃_f);
* FV, the force-velocity multiplier fV(ṽ_f), ṽ_f = fibre velocity / (l_opt V_max), shortening < 0.

Two curve sets, :data:`CURVE_SETS`:

``"artisynth"`` (default)
    ArtiSynth's run-time curves: cubic Hermite splines (``maspack/interpolation/CubicHermiteSpline1d.java``)
    built by ``Millard2012AxialMuscle.createActiveForceLengthCurve`` / ``createForceVelocityCurve`` /
    ``createPassiveForceLengthCurve`` with the material defaults of ``Millard2012AxialMuscle.getDefault*Curve()``
    (``artisynth/artisynth_core``, ``src/artisynth/core/materials/Millard2012AxialMuscle.java``):
    AFL (0.4441, 0.73, 1.8123, 0.8616, minimum value 0.0), FV (concentric slope at v_max 0.01, near 0.25,
    isometric 5.0, eccentric slope at v_max 0.01, near 0.15, eccentric multiplier 1.4; the curvinesses 0.6 and
    0.9 are not used by the cubic construction), PFL (strain at zero force 0, at one normalised force 0.7,
    kLow 0.2, kIso 2/0.7, curviness 0.75). The splines extrapolate linearly with the end knots' value and slope.

``"opensim"``
    OpenSim's quintic Bezier curves (``OpenSim/Common/SmoothSegmentedFunctionFactory.cpp``
    ``createFiberActiveForceLengthCurve`` / ``createFiberForceVelocityCurve`` / ``createFiberForceLengthCurve``,
    ``SegmentedQuinticBezierToolkit.cpp`` ``calcQuinticBezierCornerControlPoints``, evaluation as
    ``SmoothSegmentedFunction.cpp`` ``calcValue``/``calcDerivative``) with the property defaults of
    ``OpenSim/Actuators/ActiveForceLengthCurve.cpp``, ``ForceVelocityCurve.cpp`` and ``FiberForceLengthCurve.cpp``
    (``opensim-org/opensim-core``), and the rigid-tendon overrides of
    ``OpenSim/Actuators/Millard2012EquilibriumMuscle.cpp``: in the rigid-tendon (or damped) mode the AFL
    ``minimum_value`` is set to 0.0 and the FV slopes at ±v_max to 0. Outside the Bezier range the curves
    extrapolate linearly with the end values and slopes handed to the ``SmoothSegmentedFunction`` constructor.

The knot and control-point construction is re-implemented here from those sources; it is not copied.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.muscles.millard_kernels import BEZIER, HERMITE

#: names of the curve sets (:func:`millard_curves`)
CURVE_SETS = ("artisynth", "opensim")

#: samples per Bezier segment of the table that seeds the Newton solve of B_x(u) = x (OpenSim seeds from a cubic
#: spline through 100 samples per segment, ``SmoothSegmentedFunction.cpp`` NUM_SAMPLE_PTS)
_BEZIER_SEED_SAMPLES = 100
#: Newton iterations at most for u(x) (OpenSim MAXITER = 20)
_BEZIER_MAX_NEWTON = 20


def _as_float_array(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class Curve:
    """A normalised muscle curve y(x) with its exact derivative, vectorised over x."""

    name: str

    def evaluate(self, x) -> tuple[np.ndarray, np.ndarray]:   # pragma: no cover - interface
        """(y, dy/dx) at x (any shape; numpy arrays of the same shape)."""
        raise NotImplementedError

    @property
    def x_range(self) -> tuple[float, float]:   # pragma: no cover - interface
        """The x interval of the knots / Bezier segments; outside it the curve is linear."""
        raise NotImplementedError

    @property
    def breakpoints(self) -> np.ndarray:   # pragma: no cover - interface
        """x of the knots (Hermite) or segment ends (Bezier): the points where the pieces join."""
        raise NotImplementedError

    @property
    def kernel_data(self) -> tuple:   # pragma: no cover - interface
        """The packed arrays of :func:`sim.muscles.millard_kernels.millard_rigid_tendon` (kind, breaks, xref, P,
        Q, seed_x, seed_su, ends)."""
        raise NotImplementedError


# ----------------------------------------------------------------------------------------------------------------
# cubic Hermite splines (ArtiSynth)
# ----------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class HermiteCurve(Curve):
    """Cubic Hermite spline through knots (x_k, y_k, y'_k), as ``maspack.interpolation.CubicHermiteSpline1d``.

    On [x_k, x_{k+1}]: y = y_k + y'_k d + a2 d² + a3 d³, d = x − x_k, with a2, a3 from the end values and slopes
    (``Knot.computeCoefficients``). Below the first knot and above the last the spline is linear with the end
    knot's value and slope (``Knot.eval`` for d < 0; the last knot has a2 = a3 = 0).
    """

    name: str
    x: np.ndarray            # (n,) knot abscissae, strictly increasing
    y: np.ndarray            # (n,)
    dy: np.ndarray           # (n,)
    _xref: np.ndarray = field(init=False, repr=False)     # (n+1,) local origin of each piece
    _c: tuple = field(init=False, repr=False)             # (c0, c1, c2, c3, 2 c2, 3 c3), each (n+1,), per piece
    _kernel: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        x, y, dy = (_readonly(v) for v in (self.x, self.y, self.dy))
        if not (x.ndim == 1 and x.shape == y.shape == dy.shape and len(x) >= 2):
            raise ValueError(f"{self.name}: knots need equal-length 1-D x, y, dy with at least 2 knots")
        if not np.all(np.diff(x) > 0):
            raise ValueError(f"{self.name}: knot x must increase strictly, got {x.tolist()}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(dy))):
            raise ValueError(f"{self.name}: knots must be finite")
        h = np.diff(x)
        y0s, y1s = y[:-1] / h, y[1:] / h                    # the operation order of Knot.computeCoefficients
        a2 = (-3.0 * y0s - 2.0 * dy[:-1] + 3.0 * y1s - dy[1:]) / h
        a3 = (2.0 * y0s + dy[:-1] - 2.0 * y1s + dy[1:]) / (h * h)
        # piece j = searchsorted(x, X, "right"): 0 left extrapolation (knot 0 linear), 1..n-1 the cubic of knot
        # j-1, n the last knot's linear extrapolation
        xref = np.concatenate([[x[0]], x])
        c0 = np.concatenate([[y[0]], y])
        c1 = np.concatenate([[dy[0]], dy])
        c2 = np.concatenate([[0.0], a2, [0.0]])
        c3 = np.concatenate([[0.0], a3, [0.0]])
        coeffs = tuple(_readonly(c) for c in (c0, c1, c2, c3, 2.0 * c2, 3.0 * c3))
        for name, v in (("x", x), ("y", y), ("dy", dy), ("_xref", _readonly(xref)), ("_c", coeffs)):
            object.__setattr__(self, name, v)
        empty = _readonly(np.zeros(0))
        object.__setattr__(self, "_kernel", (HERMITE, x, self._xref, _readonly(np.stack(coeffs, axis=1)),
                                             _readonly(np.zeros((0, 11))), empty, empty, _readonly(np.zeros(6))))

    @property
    def kernel_data(self) -> tuple:
        return self._kernel

    @property
    def x_range(self) -> tuple[float, float]:
        return float(self.x[0]), float(self.x[-1])

    @property
    def breakpoints(self) -> np.ndarray:
        return self.x

    def evaluate(self, x) -> tuple[np.ndarray, np.ndarray]:
        x = _as_float_array(x)
        j = self.x.searchsorted(x, "right")
        d = x - self._xref.take(j)
        c0, c1, c2, c3, c4, c5 = (c.take(j) for c in self._c)
        y = c0 + d * (c1 + d * (c2 + d * c3))
        dy = c1 + d * (c4 + d * c5)
        return y, dy


class _SplineBuilder:
    """Mutable knot list used only while a curve is constructed (``CubicHermiteSpline1d.addKnot`` semantics:
    sorted insertion, a knot at an existing x replaces it)."""

    def __init__(self) -> None:
        self.knots: list[tuple[float, float, float]] = []

    def add(self, x: float, y: float, dy: float) -> None:
        for i, k in enumerate(self.knots):
            if k[0] == x:
                self.knots[i] = (x, y, dy)
                return
        self.knots.append((x, y, dy))
        self.knots.sort(key=lambda k: k[0])

    def curve(self, name: str) -> HermiteCurve:
        k = np.array(self.knots, dtype=float)
        return HermiteCurve(name, k[:, 0], k[:, 1], k[:, 2])


def _add_anti_inflexion_knot(spline: _SplineBuilder, i: int) -> None:
    """``Millard2012AxialMuscle.addAntiInflexionKnot``: in the interval starting at knot i, replace the linear
    curvature of the cubic by a piecewise-linear one that is zero at the far end (the end with the smaller |y'|),
    adding a knot at 2/3 of the position where a single kink with zero curvature would sit. The early return of
    the source ("no inflexion", ``chk <= 0 && chk >= h``) can never be taken and is therefore omitted; the knot
    is skipped only when the position falls outside (0, h) or the end slopes are equal."""
    (x0, y0, dy0), (x1, y1, dy1) = spline.knots[i], spline.knots[i + 1]
    h = x1 - x0
    if dy1 - dy0 == 0:
        return
    if abs(dy0) > abs(dy1):
        tau = 3.0 * (dy1 * h - (y1 - y0)) / (dy1 - dy0)
        if tau <= 0 or tau >= h:
            return
        tau = 2.0 * tau / 3.0
        M = np.array([[tau * tau / 3.0, (2.0 * tau - h) * h / 6.0], [tau / 2.0, h / 2.0]])
        b = np.array([y1 - y0 + (dy1 - dy0) * tau - h * dy1, dy1 - dy0])
        c0, ctau = np.linalg.solve(M, b)
        ytau = y0 + dy0 * tau + (c0 / 3.0 + ctau / 6.0) * tau * tau
        dytau = dy0 + (c0 + ctau) * tau / 2.0
        spline.add(x0 + tau, float(ytau), float(dytau))
    else:
        tau = 3.0 * ((y1 - y0) - dy0 * h) / (dy1 - dy0)
        if tau <= 0 or tau >= h:
            return
        tau = 2.0 * tau / 3.0
        M = np.array([[-tau * tau / 3.0, -(2.0 * tau - h) * h / 6.0], [tau / 2.0, h / 2.0]])
        b = np.array([y1 - y0 - (dy1 - dy0) * tau - h * dy0, dy1 - dy0])
        _, ctau = np.linalg.solve(M, b)
        ytau = y0 + dy0 * (h - tau) + ctau * (h - tau) ** 2 / 6.0
        dytau = dy0 + ctau * (h - tau) / 2.0
        spline.add(x0 + h - tau, float(ytau), float(dytau))


def artisynth_active_force_length(min_active_norm_fibre_length: float = 0.4441,
                                  transition_norm_fibre_length: float = 0.73,
                                  max_active_norm_fibre_length: float = 1.8123,
                                  shallow_ascending_slope: float = 0.8616,
                                  minimum_value: float = 0.0) -> HermiteCurve:
    """``Millard2012AxialMuscle.createActiveForceLengthCurve``: 4 knots (x0, ymin, 0), (xt, 1 − s(1 − xt), s),
    (1, 1, 0), (x3, ymin, 0). Defaults: ``getDefaultActiveForceLengthCurve()`` (minimum value
    ``getDefaultMinFlcValue()`` = 0.0)."""
    x0, xt, x3, s, ymin = (min_active_norm_fibre_length, transition_norm_fibre_length,
                           max_active_norm_fibre_length, shallow_ascending_slope, minimum_value)
    if not (0 < x0 < xt < 1 < x3):
        raise ValueError(f"active force-length: need 0 < min ({x0}) < transition ({xt}) < 1 < max ({x3})")
    if not (0 <= s < 1.0 / (1.0 - xt)):
        raise ValueError(f"active force-length: shallow ascending slope {s} must be in [0, 1/(1 - transition))")
    if minimum_value < 0:
        raise ValueError(f"active force-length: minimum value {ymin} must be >= 0")
    sp = _SplineBuilder()
    sp.add(x0, ymin, 0.0)
    sp.add(xt, 1.0 - s * (1.0 - xt), s)
    sp.add(1.0, 1.0, 0.0)
    sp.add(x3, ymin, 0.0)
    return sp.curve("active force-length (ArtiSynth cubic Hermite)")


def artisynth_force_velocity(concentric_slope_at_vmax: float = 0.01, concentric_slope_near_vmax: float = 0.25,
                             isometric_slope: float = 5.0, eccentric_slope_at_vmax: float = 0.01,
                             eccentric_slope_near_vmax: float = 0.15,
                             max_eccentric_velocity_force_multiplier: float = 1.4) -> HermiteCurve:
    """``Millard2012AxialMuscle.createForceVelocityCurve``: knots at ṽ = −1, −0.9, 0, 0.9, 1 with the given
    slopes, then one anti-inflexion knot in (−0.9, 0) and one in (0, 0.9). Defaults:
    ``getDefaultForceVelocityCurve()`` (end slopes 0.01, "to ensure curve is invertible"); the curviness
    arguments of the source are not used by the cubic construction and are therefore not parameters here."""
    sC, sNC, sI, sE, sNE, fE = (concentric_slope_at_vmax, concentric_slope_near_vmax, isometric_slope,
                                eccentric_slope_at_vmax, eccentric_slope_near_vmax,
                                max_eccentric_velocity_force_multiplier)
    if not (0 <= sC < 1):
        raise ValueError(f"force-velocity: concentric slope at vmax {sC} must be in [0, 1)")
    if not (sC < sNC < sI):
        raise ValueError(f"force-velocity: need slope at vmax {sC} < near vmax {sNC} < isometric {sI}")
    if not (sI > 1 and sI > fE - 1):
        raise ValueError(f"force-velocity: isometric slope {sI} must exceed 1 and fE - 1")
    if not (sE <= sNE < sI) or sE == sNE:
        raise ValueError(f"force-velocity: need eccentric slope at vmax {sE} < near vmax {sNE} < isometric {sI}")
    if not (0 <= sE < fE - 1) or fE <= 1:
        raise ValueError(f"force-velocity: need fE {fE} > 1 and 0 <= eccentric slope at vmax {sE} < fE - 1")
    sp = _SplineBuilder()
    sp.add(-1.0, 0.0, sC)
    sp.add(-0.9, 0.0 + 0.5 * sNC * 0.1 + 0.5 * sC * 0.1, sNC)
    sp.add(0.0, 1.0, sI)
    sp.add(1.0, fE, sE)
    sp.add(0.9, fE + 0.5 * sNE * (-0.1) + 0.5 * sE * (-0.1), sNE)
    _add_anti_inflexion_knot(sp, 1)      # between near-concentric and isometric
    _add_anti_inflexion_knot(sp, 3)      # between isometric and near-eccentric (index after the first insertion)
    return sp.curve("force-velocity (ArtiSynth cubic Hermite)")


def artisynth_passive_force_length(strain_at_zero_force: float = 0.0, strain_at_one_norm_force: float = 0.7,
                                   stiffness_at_low_force: float = 0.2,
                                   stiffness_at_one_norm_force: float | None = None,
                                   curviness: float = 0.75) -> HermiteCurve:
    """``Millard2012AxialMuscle.createPassiveForceLengthCurve``: knots (x_S, 0, 0), (x_L, y_L, kLow),
    (x_I, 1, kIso), then one knot in each of the two intervals at the worst of 20 samples (u = i/21) of OpenSim's
    quintic corner segment (c = 0.1 + 0.8 curviness), with the Bezier's value and slope there; the error of each
    sample is measured against the spline as it stands (including the knot already added). Defaults:
    ``getDefaultPassiveForceLengthCurve()`` (kIso = 2/(e1 − e0)).

    With the defaults the first segment's error is mirror-symmetric about its middle: samples u = 10/21 and 11/21
    differ by ~1e-18, and the source's arithmetic (:func:`_artisynth_quintic_point`, the spline's Horner form)
    picks 11/21; the floating-point operation order is therefore reproduced here."""
    e0, e1, kLow, c_in = strain_at_zero_force, strain_at_one_norm_force, stiffness_at_low_force, curviness
    kIso = 2.0 / (e1 - e0) if stiffness_at_one_norm_force is None else stiffness_at_one_norm_force
    if not e0 < e1:
        raise ValueError(f"passive force-length: strain at zero force {e0} must be < strain at one force {e1}")
    if not kIso > 1.0 / (e1 - e0):
        raise ValueError(f"passive force-length: kIso {kIso} must exceed 1/(e1 - e0)")
    if not 0 < kLow < kIso:
        raise ValueError(f"passive force-length: need 0 < kLow {kLow} < kIso {kIso}")
    if not 0 <= c_in <= 1:
        raise ValueError(f"passive force-length: curviness {c_in} must be in [0, 1]")
    xS, xI = 1.0 + e0, 1.0 + e1
    dX = min(0.1 * (1.0 / kIso), 0.1 * (xI - xS))
    xL = xS + dX
    xfoot = xS + 0.5 * (xL - xS)
    yL = kLow * (xL - xfoot)
    c = _scale_curviness(c_in)
    segs = [_corner_control_points(xS, 0.0, 0.0, xL, yL, kLow, c), _corner_control_points(xL, yL, kLow, xI, 1.0,
                                                                                           kIso, c)]
    sp = _SplineBuilder()
    sp.add(xS, 0.0, 0.0)
    sp.add(xI, 1.0, kIso)
    sp.add(xL, yL, kLow)
    for P in segs:
        best_err, best_u = -1.0, 0.0
        for i in range(1, 21):
            u = i / 21.0
            qx, qy = _artisynth_quintic_point(P, u)
            err = abs(qy - float(sp.curve("probe").evaluate(qx)[0]))
            if err > best_err:                  # first maximum wins, as in the source
                best_err, best_u = err, u
        qx, qy = _artisynth_quintic_point(P, best_u)
        sp.add(qx, qy, _artisynth_quintic_dydx(P, best_u))
    return sp.curve("passive force-length (ArtiSynth cubic Hermite)")


# ----------------------------------------------------------------------------------------------------------------
# quintic Bezier curves (OpenSim)
# ----------------------------------------------------------------------------------------------------------------

def _scale_curviness(curviness: float) -> float:
    """``SmoothSegmentedFunctionFactory::scaleCurviness``."""
    return 0.1 + 0.8 * curviness


def _corner_control_points(x0: float, y0: float, dydx0: float, x1: float, y1: float, dydx1: float,
                           c: float) -> np.ndarray:
    """``SegmentedQuinticBezierToolkit::calcQuinticBezierCornerControlPoints``: the 6 control points (6, 2) of a
    C-shaped corner from (x0, y0) with slope dydx0 to (x1, y1) with slope dydx1; P1 = P2 and P3 = P4 lie the
    fraction c of the way from the end points to the intersection of the two tangent lines."""
    if abs(dydx0 - dydx1) > math.sqrt(np.finfo(float).eps):
        xC = (y1 - y0 - x1 * dydx1 + x0 * dydx0) / (dydx0 - dydx1)
    else:
        xC = 0.5 * (x1 + x0)
    yC = (xC - x1) * dydx1 + y1
    a = (xC - x0) ** 2 + (yC - y0) ** 2
    b = (xC - x1) ** 2 + (yC - y1) ** 2
    chord = (x1 - x0) ** 2 + (y1 - y0) ** 2
    if not (chord > a and chord > b):
        raise ValueError(f"Bezier corner ({x0}, {y0}, {dydx0}) -> ({x1}, {y1}, {dydx1}): the tangent lines do not "
                         "form a C-shaped corner")
    p1 = (x0 + c * (xC - x0), y0 + c * (yC - y0))
    p3 = (x1 + c * (xC - x1), y1 + c * (yC - y1))
    return np.array([(x0, y0), p1, p1, p3, p3, (x1, y1)], dtype=float)


_BINOM5 = np.array([1.0, 5.0, 10.0, 10.0, 5.0, 1.0])


def _bernstein5(u: np.ndarray) -> np.ndarray:
    """(..., 6) quintic Bernstein basis at u."""
    u = np.asarray(u, float)[..., None]
    i = np.arange(6)
    return _BINOM5 * u ** i * (1.0 - u) ** (5 - i)


#: (6, 6) matrix W with B_i(u) = Σ_k W[i, k] u^k for the quintic Bernstein polynomials
_BERNSTEIN_TO_MONOMIAL = np.array([[math.comb(5, i) * math.comb(5 - i, k - i) * (-1.0) ** (k - i) if k >= i else 0.0
                                    for k in range(6)] for i in range(6)])


def _artisynth_quintic_point(P: np.ndarray, u: float) -> tuple[float, float]:
    """A point of a quintic Bezier segment with the monomial-expanded weights and left-to-right accumulation of
    ``Millard2012AxialMuscle.calcQuinticBezierCurveVal`` (same value as :func:`_bernstein5` up to rounding)."""
    p1 = u
    p2 = p1 * u
    p3 = p2 * u
    p4 = p3 * u
    p5 = p4 * u
    w = (((((-p5 + 5.0 * p4) - 10.0 * p3) + 10.0 * p2) - 5.0 * p1) + 1.0,
         (((5.0 * p5 - 20.0 * p4) + 30.0 * p3) - 20.0 * p2) + 5.0 * p1,
         ((-10.0 * p5 + 30.0 * p4) - 30.0 * p3) + 10.0 * p2,
         (10.0 * p5 - 20.0 * p4) + 10.0 * p3,
         -5.0 * p5 + 5.0 * p4,
         p5)
    x, y = w[0] * P[0, 0], w[0] * P[0, 1]
    for k in range(1, 6):
        x, y = x + w[k] * P[k, 0], y + w[k] * P[k, 1]
    return float(x), float(y)


def _artisynth_quintic_dydx(P: np.ndarray, u: float) -> float:
    """dy/dx of a quintic Bezier segment as ``Millard2012AxialMuscle.calcQuinticBezierCurveDydx``."""
    q2 = u * u
    q4 = q2 * q2
    q3 = q2 * u
    w = ((((-5.0 * q4 + 20.0 * q3) - 30.0 * q2) + 20.0 * u) - 5.0,
         (((25.0 * q4 - 80.0 * q3) + 90.0 * q2) - 40.0 * u) + 5.0,
         ((-50.0 * q4 + 120.0 * q3) - 90.0 * q2) + 20.0 * u,
         (50.0 * q4 - 80.0 * q3) + 30.0 * q2,
         -25.0 * q4 + 20.0 * q3,
         5.0 * q4)
    dx, dy = w[0] * P[0, 0], w[0] * P[0, 1]
    for k in range(1, 6):
        dx, dy = dx + w[k] * P[k, 0], dy + w[k] * P[k, 1]
    return float(dy / dx)


@dataclass(frozen=True, eq=False)
class BezierCurve(Curve):
    """Piecewise quintic Bezier curve, as OpenSim's ``SmoothSegmentedFunction``.

    Inside [x0, x1] the segment with P0.x <= x < P5.x is chosen, B_x(u) = x is solved for u by Newton's method
    (seeded from a table of the segment sampled at 100 values of u; u clamped to [0, 1]) and y = B_y(u),
    dy/dx = B_y'(u)/B_x'(u). Outside, y is linear with the end values and slopes (y0, dydx0) / (y1, dydx1).
    """

    name: str
    control_x: np.ndarray        # (s, 6) control-point abscissae of each segment
    control_y: np.ndarray        # (s, 6)
    y0: float
    y1: float
    dydx0: float
    dydx1: float
    _starts: np.ndarray = field(init=False, repr=False)       # (s,) P0.x of every segment
    _seed_x: np.ndarray = field(init=False, repr=False)       # sampled B_x over all segments (increasing)
    _seed_su: np.ndarray = field(init=False, repr=False)      # segment index + u at those samples
    _mx: tuple = field(init=False, repr=False)                # monomial coefficients of B_x(u), 6 × (s,)
    _my: tuple = field(init=False, repr=False)                # of B_y(u)
    _dmx: tuple = field(init=False, repr=False)               # of B_x'(u), 5 × (s,)
    _dmy: tuple = field(init=False, repr=False)
    _kernel: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        cx, cy = _readonly(self.control_x), _readonly(self.control_y)
        if not (cx.ndim == 2 and cx.shape[1] == 6 and cx.shape == cy.shape):
            raise ValueError(f"{self.name}: control points must be (s, 6) arrays")
        if not np.all(np.diff(cx, axis=1) >= 0) or not np.allclose(cx[1:, 0], cx[:-1, 5]):
            raise ValueError(f"{self.name}: segments must be contiguous with non-decreasing control abscissae")
        u = np.linspace(0.0, 1.0, _BEZIER_SEED_SAMPLES)
        xs = (_bernstein5(u) @ cx.T).T                       # (s, N)
        su = np.arange(len(cx))[:, None] + u[None, :]
        keep = np.ones_like(xs, dtype=bool)
        keep[:-1, -1] = False                                # drop the duplicate joint sample
        mx, my = cx @ _BERNSTEIN_TO_MONOMIAL, cy @ _BERNSTEIN_TO_MONOMIAL     # (s, 6): Σ_k m_k u^k
        k = np.arange(1, 6)
        dmx, dmy = mx[:, 1:] * k, my[:, 1:] * k
        object.__setattr__(self, "control_x", cx)
        object.__setattr__(self, "control_y", cy)
        object.__setattr__(self, "_starts", _readonly(cx[:, 0]))
        object.__setattr__(self, "_seed_x", _readonly(xs[keep]))
        object.__setattr__(self, "_seed_su", _readonly(su[keep]))
        for name, v in (("_mx", mx), ("_my", my), ("_dmx", dmx), ("_dmy", dmy)):
            object.__setattr__(self, name, tuple(_readonly(col) for col in v.T))
        (xlo, xhi), empty = self.x_range, _readonly(np.zeros(0))
        ends = _readonly([xlo, xhi, self.y0, self.y1, self.dydx0, self.dydx1])
        object.__setattr__(self, "_kernel", (BEZIER, self._starts, empty, _readonly(np.hstack([mx, dmx])),
                                             _readonly(np.hstack([my, dmy])), self._seed_x, self._seed_su, ends))

    @property
    def kernel_data(self) -> tuple:
        return self._kernel

    @property
    def x_range(self) -> tuple[float, float]:
        return float(self.control_x[0, 0]), float(self.control_x[-1, 5])

    @property
    def breakpoints(self) -> np.ndarray:
        return np.concatenate([self.control_x[:, 0], self.control_x[-1:, 5]])

    def evaluate(self, x) -> tuple[np.ndarray, np.ndarray]:
        x = _as_float_array(x)
        shape = x.shape
        x = x.ravel()
        xlo, xhi = self.x_range
        below = x < xlo
        y = np.where(below, self.y0 + self.dydx0 * (x - xlo), self.y1 + self.dydx1 * (x - xhi))
        dy = np.where(below, self.dydx0, self.dydx1)
        inside = ~below & (x <= xhi)
        idx = np.flatnonzero(inside)
        if idx.size:
            xi = x.take(idx)
            seg = (self._starts.searchsorted(xi, "right") - 1).clip(0, len(self._starts) - 1)
            u = (np.interp(xi, self._seed_x, self._seed_su) - seg).clip(0.0, 1.0)
            mx = [c.take(seg) for c in self._mx]
            dmx = [c.take(seg) for c in self._dmx]
            tol = 100.0 * np.finfo(float).eps * np.maximum(1.0, np.abs(xi))
            for _ in range(_BEZIER_MAX_NEWTON):
                f = _horner(mx, u) - xi
                if np.all(np.abs(f) <= tol):
                    break
                u = (u - f / _horner(dmx, u)).clip(0.0, 1.0)
            my = [c.take(seg) for c in self._my]
            dmy = [c.take(seg) for c in self._dmy]
            y[idx] = _horner(my, u)
            dy[idx] = _horner(dmy, u) / _horner(dmx, u)
        return y.reshape(shape), dy.reshape(shape)


def _horner(coeffs: list, u: np.ndarray) -> np.ndarray:
    """Σ_k coeffs[k] u^k."""
    r = coeffs[-1]
    for c in coeffs[-2::-1]:
        r = c + u * r
    return r


def _bezier_curve(name: str, corners: list[np.ndarray], y0: float, y1: float, dydx0: float,
                  dydx1: float) -> BezierCurve:
    P = np.stack(corners)                                    # (s, 6, 2)
    return BezierCurve(name, P[:, :, 0], P[:, :, 1], y0, y1, dydx0, dydx1)


def opensim_active_force_length(min_norm_active_fiber_length: float = 0.47 - 0.0259,
                                transition_norm_fiber_length: float = 0.73,
                                max_norm_active_fiber_length: float = 1.8123,
                                shallow_ascending_slope: float = 0.8616, minimum_value: float = 0.0,
                                curviness: float = 1.0) -> BezierCurve:
    """``SmoothSegmentedFunctionFactory::createFiberActiveForceLengthCurve`` (x2 = 1.0, curviness 1.0) with the
    ``ActiveForceLengthCurve.cpp`` defaults (0.47 − 0.0259, 0.73, 1.8123, 0.8616); ``minimum_value`` 0.0 as
    ``Millard2012EquilibriumMuscle.cpp`` forces it in the rigid-tendon mode (the property default is 0.1).
    Five corners: the shoulder half-width is xΔ = 0.05 x2; the curve is flat at the minimum value outside."""
    x0, x1, x2, x3 = min_norm_active_fiber_length, transition_norm_fiber_length, 1.0, max_norm_active_fiber_length
    ylow, dydx = minimum_value, shallow_ascending_slope
    if not (x0 >= 0 and x0 < x1 < x2 < x3):
        raise ValueError(f"active force-length: need 0 <= {x0} < {x1} < 1 < {x3}")
    if not (ylow >= 0 and 0 <= dydx < (1 - ylow) / (x2 - x1)):
        raise ValueError(f"active force-length: minimum value {ylow} / slope {dydx} out of range")
    c = _scale_curviness(curviness)
    x_delta = 0.05 * x2
    xs = x2 - x_delta
    y0, y1 = 0.0, 1.0 - dydx * (xs - x1)
    dydx01 = 1.25 * (y1 - y0) / (x1 - x0)
    x01, y01 = x0 + 0.5 * (x1 - x0), y0 + 0.5 * (y1 - y0)
    x1s, y1s = x1 + 0.5 * (xs - x1), y1 + 0.5 * (1.0 - y1)
    y2, y3 = 1.0, 0.0
    x23, y23 = (x2 + x_delta) + 0.5 * (x3 - (x2 + x_delta)), y2 + 0.5 * (y3 - y2)
    dydx23 = (y3 - y2) / ((x3 - x_delta) - (x2 + x_delta))
    corners = [_corner_control_points(x0, ylow, 0.0, x01, y01, dydx01, c),
               _corner_control_points(x01, y01, dydx01, x1s, y1s, dydx, c),
               _corner_control_points(x1s, y1s, dydx, x2, y2, 0.0, c),
               _corner_control_points(x2, y2, 0.0, x23, y23, dydx23, c),
               _corner_control_points(x23, y23, dydx23, x3, ylow, 0.0, c)]
    return _bezier_curve("active force-length (OpenSim quintic Bezier)", corners, ylow, ylow, 0.0, 0.0)


def opensim_force_velocity(concentric_slope_at_vmax: float = 0.0, concentric_slope_near_vmax: float = 0.25,
                           isometric_slope: float = 5.0, eccentric_slope_at_vmax: float = 0.0,
                           eccentric_slope_near_vmax: float = 0.15,
                           max_eccentric_velocity_force_multiplier: float = 1.4,
                           concentric_curviness: float = 0.6, eccentric_curviness: float = 0.9) -> BezierCurve:
    """``SmoothSegmentedFunctionFactory::createFiberForceVelocityCurve`` with the ``ForceVelocityCurve.cpp``
    defaults (slopes at ±v_max 0, as also forced by ``Millard2012EquilibriumMuscle.cpp`` in the rigid-tendon
    mode). Four corners through ṽ = −1, −0.9, 0, 0.9, 1; linear outside [−1, 1] with the slopes at ±v_max."""
    sC, sNC, sI, sE, sNE, fE = (concentric_slope_at_vmax, concentric_slope_near_vmax, isometric_slope,
                                eccentric_slope_at_vmax, eccentric_slope_near_vmax,
                                max_eccentric_velocity_force_multiplier)
    if not (fE > 1 and 0 <= sC < 1 and sC < sNC <= 1 and sI > 1 and 0 <= sE < fE - 1 and sE <= sNE < fE - 1):
        raise ValueError("force-velocity: slopes / eccentric multiplier out of the range of "
                         "createFiberForceVelocityCurve")
    cC, cE = _scale_curviness(concentric_curviness), _scale_curviness(eccentric_curviness)
    xC, yC, xNC = -1.0, 0.0, -0.9
    yNC = yC + 0.5 * sNC * (xNC - xC) + 0.5 * sC * (xNC - xC)
    xE, yE, xNE = 1.0, fE, 0.9
    yNE = yE + 0.5 * sNE * (xNE - xE) + 0.5 * sE * (xNE - xE)
    corners = [_corner_control_points(xC, yC, sC, xNC, yNC, sNC, cC),
               _corner_control_points(xNC, yNC, sNC, 0.0, 1.0, sI, cC),
               _corner_control_points(0.0, 1.0, sI, xNE, yNE, sNE, cE),
               _corner_control_points(xNE, yNE, sNE, xE, yE, sE, cE)]
    return _bezier_curve("force-velocity (OpenSim quintic Bezier)", corners, yC, yE, sC, sE)


def opensim_passive_force_length(strain_at_zero_force: float = 0.0, strain_at_one_norm_force: float = 0.7,
                                 stiffness_at_low_force: float = 0.2,
                                 stiffness_at_one_norm_force: float | None = None,
                                 curviness: float = 0.75) -> BezierCurve:
    """``SmoothSegmentedFunctionFactory::createFiberForceLengthCurve`` with the ``FiberForceLengthCurve.cpp``
    defaults (e0 = 0, e1 = 0.7; optional properties empty: kLow 0.2, kIso = 2/(e1 − e0), curviness 0.75).
    Two corners; slope 0 on the left, kIso on the right."""
    e0, e1, kLow = strain_at_zero_force, strain_at_one_norm_force, stiffness_at_low_force
    kIso = 2.0 / (e1 - e0) if stiffness_at_one_norm_force is None else stiffness_at_one_norm_force
    if not (e1 > e0 and kIso > 1.0 / (e1 - e0) and 0 < kLow < 1.0 / (e1 - e0) and 0 <= curviness <= 1):
        raise ValueError("passive force-length: parameters out of the range of createFiberForceLengthCurve")
    c = _scale_curviness(curviness)
    xZ, xI = 1.0 + e0, 1.0 + e1
    dX = min(0.1 * (1.0 / kIso), 0.1 * (xI - xZ))
    xL = xZ + dX
    xfoot = xZ + 0.5 * (xL - xZ)
    yL = kLow * (xL - xfoot)
    corners = [_corner_control_points(xZ, 0.0, 0.0, xL, yL, kLow, c),
               _corner_control_points(xL, yL, kLow, xI, 1.0, kIso, c)]
    return _bezier_curve("passive force-length (OpenSim quintic Bezier)", corners, 0.0, 1.0, 0.0, kIso)


# ----------------------------------------------------------------------------------------------------------------
# the curve sets
# ----------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class MillardCurves:
    """The three fibre curves of one Millard2012 curve set."""

    name: str           # one of CURVE_SETS
    afl: Curve          # active force-length fL(l̃_f)
    pfl: Curve          # passive force-length fP(l̃_f)
    fv: Curve           # force-velocity fV(ṽ_f)


def millard_curves(name: str = "artisynth") -> MillardCurves:
    """The default curves of a curve set (module docstring): ``"artisynth"`` or ``"opensim"``."""
    if name == "artisynth":
        return MillardCurves(name, artisynth_active_force_length(), artisynth_passive_force_length(),
                             artisynth_force_velocity())
    if name == "opensim":
        return MillardCurves(name, opensim_active_force_length(), opensim_passive_force_length(),
                             opensim_force_velocity())
    raise ValueError(f"unknown Millard curve set {name!r} (expected one of {', '.join(CURVE_SETS)})")
