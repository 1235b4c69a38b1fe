"""Compiled (numba) rigid-tendon Millard2012 force for :func:`sim.muscles.millard.millard_force`.

The same quantities as the numpy path of :mod:`sim.muscles.millard` (to round-off), in loops over the fascicles:
the curves are evaluated per fascicle from the packed data of :attr:`sim.muscles.curves.Curve.kernel_data`
(cubic Hermite pieces, or quintic Bezier segments in monomial form with the Newton solve of B_x(u) = x).
Kernels are ``@njit(cache=True, nogil=True)`` (on-disk cache next to this file, keyed by source and argument types;
no other state). The per-point curve functions are inlined (``inline="always"``) into one loop per curve, which
lets numba drop the per-call array reference counting that otherwise costs more than the arithmetic.
"""
from __future__ import annotations

import numpy as np
from numba import njit

#: kernel_data kinds
HERMITE = 0
BEZIER = 1
_BEZIER_MAX_NEWTON = 20
_EPS = np.finfo(np.float64).eps


@njit(cache=True, nogil=True, inline="always")
def _hermite(breaks, xref, C, x):
    n = breaks.shape[0]
    j = 0
    while j < n and breaks[j] <= x:
        j += 1
    d = x - xref[j]
    y = C[j, 0] + d * (C[j, 1] + d * (C[j, 2] + d * C[j, 3]))
    dy = C[j, 1] + d * (C[j, 4] + d * C[j, 5])
    return y, dy


@njit(cache=True, nogil=True, inline="always")
def _poly(c, s, u, n):
    r = c[s, n - 1]
    for k in range(n - 2, -1, -1):
        r = c[s, k] + u * r
    return r


@njit(cache=True, nogil=True, inline="always")
def _bezier(starts, MX, MY, seed_x, seed_su, ends, x):
    xlo, xhi, y0, y1, dydx0, dydx1 = ends[0], ends[1], ends[2], ends[3], ends[4], ends[5]
    if x < xlo:
        return y0 + dydx0 * (x - xlo), dydx0
    if not (x <= xhi):
        return y1 + dydx1 * (x - xhi), dydx1
    ns = starts.shape[0]
    s = -1
    while s + 1 < ns and starts[s + 1] <= x:
        s += 1
    if s < 0:
        s = 0
    # seed: linear interpolation in the sampled table (as np.interp)
    lo, hi = 0, seed_x.shape[0] - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if seed_x[mid] <= x:
            lo = mid
        else:
            hi = mid
    dxs = seed_x[hi] - seed_x[lo]
    su = seed_su[lo] if dxs <= 0.0 else seed_su[lo] + (x - seed_x[lo]) * (seed_su[hi] - seed_su[lo]) / dxs
    u = min(max(su - s, 0.0), 1.0)
    tol = 100.0 * _EPS * max(1.0, abs(x))
    # derivative coefficients of B_x in the columns 6.. of MX, of B_y in the columns 6.. of MY
    for _ in range(_BEZIER_MAX_NEWTON):
        f = _poly(MX, s, u, 6) - x
        if abs(f) <= tol:
            break
        dxdu = 0.0
        for k in range(4, -1, -1):
            dxdu = MX[s, 6 + k] + u * dxdu
        u = min(max(u - f / dxdu, 0.0), 1.0)
    y = _poly(MY, s, u, 6)
    dxdu = 0.0
    dydu = 0.0
    for k in range(4, -1, -1):
        dxdu = MX[s, 6 + k] + u * dxdu
        dydu = MY[s, 6 + k] + u * dydu
    return y, dydu / dxdu


@njit(cache=True, nogil=True, inline="always")
def _curve(kind, breaks, xref, P, Q, seed_x, seed_su, ends, x):
    if kind == HERMITE:
        return _hermite(breaks, xref, P, x)
    return _bezier(breaks, P, Q, seed_x, seed_su, ends, x)


@njit(cache=True, nogil=True)
def curve_values(kind, breaks, xref, P, Q, seed_x, seed_su, ends, x, y, dy):
    """y[i], dy[i] = curve(x[i]) for a curve given by its kernel data."""
    for i in range(x.shape[0]):
        y[i], dy[i] = _curve(kind, breaks, xref, P, Q, seed_x, seed_su, ends, x[i])


@njit(cache=True, nogil=True)
def millard_rigid_tendon(F0, T, H2, unpennated, inv_lopt, inv_lv, beta, force_velocity, l, ldot, a,
                         k1, b1, r1, P1, Q1, sx1, ss1, e1,
                         k2, b2, r2, P2, Q2, sx2, ss2, e2,
                         k3, b3, r3, P3, Q3, sx3, ss3, e3,
                         out, clamped):
    """Rows of ``out`` (8, m): F, dF/dl, dF/dl̇, dF/da, passive, l̃, ṽ, cos α; ``clamped`` (m,) bool.
    Curves: 1 active force-length, 2 passive force-length, 3 force-velocity (each evaluated in its own loop)."""
    m = l.shape[0]
    dcos = np.empty(m)
    for i in range(m):
        lm = l[i] - T[i]
        if unpennated[i]:
            lf = lm
            cos = 1.0
            dcos[i] = 0.0
        else:
            lf = np.sqrt(H2[i] + lm * lm)
            cos = lm / lf
            dcos[i] = H2[i] / (lf * lf * lf)
        out[5, i] = lf * inv_lopt[i]
        out[6, i] = ldot[i] * cos * inv_lv[i]
        out[7, i] = cos
    fL = np.empty(m)
    dfL = np.empty(m)
    fP = np.empty(m)
    dfP = np.empty(m)
    fV = np.ones(m)
    dfV = np.zeros(m)
    curve_values(k1, b1, r1, P1, Q1, sx1, ss1, e1, out[5], fL, dfL)
    curve_values(k2, b2, r2, P2, Q2, sx2, ss2, e2, out[5], fP, dfP)
    if force_velocity:
        curve_values(k3, b3, r3, P3, Q3, sx3, ss3, e3, out[6], fV, dfV)
    for i in range(m):
        vn = out[6, i]
        cos = out[7, i]
        fv, dfv = fV[i], dfV[i]
        if force_velocity and vn < -1.0:
            fv, dfv = 0.0, 0.0
        dln = cos * inv_lopt[i]
        dvn = ldot[i] * dcos[i] * inv_lv[i]
        fLfV = fL[i] * fv
        g = a[i] * fLfV + fP[i] + beta[i] * vn
        F0cos = F0[i] * cos
        F = g * F0cos
        if F < 0.0 or cos < 0.0:
            clamped[i] = True
            for r in range(5):
                out[r, i] = 0.0
            continue
        clamped[i] = False
        out[0, i] = F
        out[1, i] = F0[i] * ((a[i] * (dfL[i] * dln * fv + fL[i] * dfv * dvn) + dfP[i] * dln + beta[i] * dvn) * cos
                             + g * dcos[i])
        out[2, i] = F0cos * cos * inv_lv[i] * (a[i] * fL[i] * dfv + beta[i])
        out[3, i] = fLfV * F0cos
        out[4, i] = (fP[i] + beta[i] * vn) * F0cos
