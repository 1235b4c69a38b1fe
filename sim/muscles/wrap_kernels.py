"""Compiled (numba) knot-strand iteration for :func:`sim.muscles.wrapping.solve_wrapping`.

The same iteration as the numpy reference path of :mod:`sim.muscles.wrapping` (damped Newton with the
step limit and the descent-direction fix, no line search; convergence per wrapped segment), in one loop
per wrapped segment: the segments are independent, so a converged segment costs nothing further. Per
iteration: the deepest obstacle per knot (cylinder: radial distance; ellipsoid: Eberly's nearest point,
safeguarded Newton; the candidate obstacles of the segment, the first of equal depths), the strand forces,
and the block-tridiagonal Newton system ``(2K_w + D/m²) I + K_c (n nᵀ + min(d, 0) ∂n/∂x)`` on the diagonal,
``−K_w I`` off it, solved by the block Thomas algorithm (O(m), 3 × 3 blocks) instead of the banded
Cholesky factorisation of the reference: the same solution to round-off. Kernels are
``@njit(cache=True, nogil=True)`` (on-disk cache next to this file; no other state).
"""
from __future__ import annotations

import numpy as np
from numba import njit

OUTSIDE = 1e10          # distance of points far from an obstacle [m] (sim.muscles.wrapping.OUTSIDE)


@njit(cache=True, nogil=True)
def _inv3(A, out):
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, i = A[2, 0], A[2, 1], A[2, 2]
    c0, c1, c2 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * c0 + b * c1 + c * c2
    r = 1.0 / det
    out[0, 0], out[0, 1], out[0, 2] = c0 * r, (c * h - b * i) * r, (b * f - c * e) * r
    out[1, 0], out[1, 1], out[1, 2] = c1 * r, (a * i - c * g) * r, (c * d - a * f) * r
    out[2, 0], out[2, 1], out[2, 2] = c2 * r, (b * g - a * h) * r, (a * e - b * d) * r


@njit(cache=True, nogil=True)
def _surface(kind, ax, y, margin, nl, dnl, tmp):
    """Signed distance of the local point y to obstacle (kind, semi-axes ax), or OUTSIDE beyond the
    margin; fills the local normal nl and ∂n/∂x dnl."""
    if kind == 0:
        r = ax[0]
        rho = np.hypot(y[0], y[1])
        if not rho < r + margin:
            return OUTSIDE
        nl[:] = 0.0
        dnl[:, :] = 0.0
        if rho > 0:
            nl[0], nl[1] = y[0] / rho, y[1] / rho
            for i in range(2):
                for j in range(2):
                    dnl[i, j] = ((1.0 if i == j else 0.0) - nl[i] * nl[j]) / rho
        else:
            nl[0] = 1.0
        return rho - r
    phi = (y[0] / ax[0]) ** 2 + (y[1] / ax[1]) ** 2 + (y[2] / ax[2]) ** 2
    emin = min(ax[0], min(ax[1], ax[2]))
    if not phi < (1.0 + margin / emin) ** 2:
        return OUTSIDE
    # Eberly: root of F(t) = Σ (e_i z_i / (t + e_i²))² − 1 on [lo, hi]
    k = 0
    for i in range(1, 3):
        if ax[i] < ax[k]:
            k = i
    z0, z1, z2 = max(abs(y[0]), 1e-15), max(abs(y[1]), 1e-15), max(abs(y[2]), 1e-15)
    ez0, ez1, ez2 = ax[0] * z0, ax[1] * z1, ax[2] * z2
    e20, e21, e22 = ax[0] ** 2, ax[1] ** 2, ax[2] ** 2
    zk = z0 if k == 0 else (z1 if k == 1 else z2)
    lo = -ax[k] ** 2 + ax[k] * zk
    hi = -ax[k] ** 2 + np.sqrt(ez0 * ez0 + ez1 * ez1 + ez2 * ez2)
    t = lo
    for _ in range(60):
        q0, q1, q2 = ez0 / (t + e20), ez1 / (t + e21), ez2 / (t + e22)
        F = q0 * q0 + q1 * q1 + q2 * q2 - 1.0
        dF = -2.0 * (q0 * q0 / (t + e20) + q1 * q1 / (t + e21) + q2 * q2 / (t + e22))
        if F > 0:
            lo = t
        else:
            hi = t
        tn = t - F / (dF if dF < 0 else -1.0)
        if not (tn > lo and tn < hi):
            tn = 0.5 * (lo + hi)
        done = abs(tn - t) <= 1e-15 * max(1.0, abs(t)) + 1e-18
        t = tn
        if done:
            break
    xs0, xs1, xs2 = e20 * y[0] / (t + e20), e21 * y[1] / (t + e21), e22 * y[2] / (t + e22)
    g0, g1, g2 = xs0 / e20, xs1 / e21, xs2 / e22
    gn = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    nl[0], nl[1], nl[2] = g0 / gn, g1 / gn, g2 / gn
    dist = np.sqrt((y[0] - xs0) ** 2 + (y[1] - xs1) ** 2 + (y[2] - xs2) ** 2)
    dd = -dist if phi < 1.0 else dist
    # ∂n/∂x = W (I + d W)⁻¹, W = P diag(1/e²) P / |g|, P = I − n nᵀ
    P = tmp[0]
    Wm = tmp[1]
    M = tmp[2]
    Mi = tmp[3]
    for i in range(3):
        for j in range(3):
            P[i, j] = (1.0 if i == j else 0.0) - nl[i] * nl[j]
    for i in range(3):
        for j in range(3):
            s = 0.0
            for l in range(3):
                s += P[i, l] * P[l, j] / ax[l] ** 2
            Wm[i, j] = s / gn
    for i in range(3):
        for j in range(3):
            M[i, j] = (1.0 if i == j else 0.0) + dd * Wm[i, j]
    _inv3(M, Mi)
    for i in range(3):
        for j in range(3):
            s = 0.0
            for l in range(3):
                s += Wm[i, l] * Mi[l, j]
            dnl[i, j] = s
    return dd


@njit(cache=True, nogil=True)
def _contacts(x, a, b, obs, R_WO, p_WO, kind, axes, margin, c, d, n, dn, tmp):
    """Deepest candidate obstacle within the margin per knot a..b-1 (world normal and ∂n/∂x)."""
    y = np.empty(3)
    nl = np.empty(3)
    dnl = np.empty((3, 3))
    for k in range(a, b):
        c[k] = -1
        d[k] = 0.0
        n[k, :] = 0.0
        dn[k, :, :] = 0.0
        best = OUTSIDE
        for o in obs:
            R = R_WO[o]
            for i in range(3):
                y[i] = R[0, i] * (x[k, 0] - p_WO[o, 0]) + R[1, i] * (x[k, 1] - p_WO[o, 1]) + R[2, i] * (x[k, 2] - p_WO[o, 2])
            dq = _surface(kind[o], axes[o], y, margin, nl, dnl, tmp)
            if dq < margin and (c[k] < 0 or dq < best):
                best = dq
                c[k] = o
                d[k] = dq
                for i in range(3):
                    n[k, i] = R[i, 0] * nl[0] + R[i, 1] * nl[1] + R[i, 2] * nl[2]
                for i in range(3):
                    for j in range(3):
                        s = 0.0
                        for p in range(3):
                            for q in range(3):
                                s += R[i, p] * dnl[p, q] * R[j, q]
                        dn[k, i, j] = s


@njit(cache=True, nogil=True)
def _forces(x, a, b, xs, xe, Kw, Kc, c, d, n, f):
    for k in range(a, b):
        for i in range(3):
            xp = xs[i] if k == a else x[k - 1, i]
            xn = xe[i] if k == b - 1 else x[k + 1, i]
            f[k, i] = Kw * (xn - 2.0 * x[k, i] + xp)
            if c[k] >= 0 and d[k] < 0:
                f[k, i] -= Kc * d[k] * n[k, i]


@njit(cache=True, nogil=True)
def _length(x, a, b, xs, xe):
    L = np.sqrt((x[a, 0] - xs[0]) ** 2 + (x[a, 1] - xs[1]) ** 2 + (x[a, 2] - xs[2]) ** 2)
    for k in range(a, b):
        if k == b - 1:
            L += np.sqrt((xe[0] - x[k, 0]) ** 2 + (xe[1] - x[k, 1]) ** 2 + (xe[2] - x[k, 2]) ** 2)
        else:
            L += np.sqrt((x[k + 1, 0] - x[k, 0]) ** 2 + (x[k + 1, 1] - x[k, 1]) ** 2 + (x[k + 1, 2] - x[k, 2]) ** 2)
    return L


@njit(cache=True, nogil=True)
def _newton_step(a, b, Kw, Kc, damp, c, d, n, dn, f, dx, Dinv, y):
    """Block Thomas solve of the segment's Newton system for dx (knots a..b-1)."""
    B = np.empty((3, 3))
    for k in range(a, b):
        for i in range(3):
            for j in range(3):
                B[i, j] = (2.0 * Kw + damp) if i == j else 0.0
        if c[k] >= 0:
            dm = min(d[k], 0.0)
            for i in range(3):
                for j in range(3):
                    B[i, j] += Kc * (n[k, i] * n[k, j] + dm * dn[k, i, j])
        for i in range(3):
            y[k, i] = f[k, i]
        if k > a:                                  # D_k = B_k − K_w² D_{k−1}⁻¹, y_k = f_k + K_w D_{k−1}⁻¹ y_{k−1}
            for i in range(3):
                s = 0.0
                for j in range(3):
                    B[i, j] -= Kw * Kw * Dinv[k - 1, i, j]
                    s += Dinv[k - 1, i, j] * y[k - 1, j]
                y[k, i] += Kw * s
        _inv3(B, Dinv[k])
    for k in range(b - 1, a - 1, -1):              # dx_k = D_k⁻¹ (y_k + K_w dx_{k+1})
        for i in range(3):
            s = 0.0
            for j in range(3):
                r = y[k, j] + (Kw * dx[k + 1, j] if k < b - 1 else 0.0)
                s += Dinv[k, i, j] * r
            dx[k, i] = s


@njit(cache=True, nogil=True)
def solve_segments(x, xs, xe, knot_offset, pair_offset, pair_obs, R_WO, p_WO, kind, axes, Kw, Kc, damp, maxd,
                   margin, tol_fac, iters):
    """At most ``iters[w]`` knot-strand iterations of every wrapped segment w; ``x`` (K,3) is updated in
    place. Returns per knot (obstacle or −1 within the margin, distance, world normal) and per segment
    (iterations, converged, |f|, polyline length) at the final knots."""
    K = x.shape[0]
    W = xs.shape[0]
    c = -np.ones(K, np.int64)
    d = np.zeros(K)
    n = np.zeros((K, 3))
    dn = np.zeros((K, 3, 3))
    f = np.zeros((K, 3))
    ct = -np.ones(K, np.int64)
    dt = np.zeros(K)
    nt = np.zeros((K, 3))
    dnt = np.zeros((K, 3, 3))
    ft = np.zeros((K, 3))
    dx = np.zeros((K, 3))
    Dinv = np.zeros((K, 3, 3))
    yb = np.zeros((K, 3))
    xt = np.zeros((K, 3))
    tmp = np.zeros((4, 3, 3))
    iterations = np.zeros(W, np.int64)
    converged = np.zeros(W, np.bool_)
    fnorm = np.zeros(W)
    L = np.zeros(W)
    for w in range(W):
        a, b = knot_offset[w], knot_offset[w + 1]
        obs = pair_obs[pair_offset[w]:pair_offset[w + 1]]
        _contacts(x, a, b, obs, R_WO, p_WO, kind, axes, margin, c, d, n, dn, tmp)
        _forces(x, a, b, xs[w], xe[w], Kw, Kc, c, d, n, f)
        for _ in range(iters[w]):
            if converged[w]:
                break
            iterations[w] += 1
            _newton_step(a, b, Kw, Kc, damp[w], c, d, n, dn, f, dx, Dinv, yb)
            mx = 0.0
            for k in range(a, b):
                for i in range(3):
                    mx = max(mx, abs(dx[k, i]))
            if mx > maxd:
                sc = maxd / mx
                for k in range(a, b):
                    for i in range(3):
                        dx[k, i] *= sc
            fd = 0.0
            fn2 = 0.0
            dn2 = 0.0
            for k in range(a, b):
                for i in range(3):
                    fd += f[k, i] * dx[k, i]
                    fn2 += f[k, i] * f[k, i]
                    dn2 += dx[k, i] * dx[k, i]
            denom = np.sqrt(fn2 * dn2)
            cos = fd / denom if denom > 0 else 1.0
            lam = denom * (0.01 - cos) / fn2 if (cos < 0.01 and fn2 > 0) else 0.0
            for k in range(a, b):
                for i in range(3):
                    xt[k, i] = x[k, i] + (dx[k, i] + lam * f[k, i])
            _contacts(xt, a, b, obs, R_WO, p_WO, kind, axes, margin, ct, dt, nt, dnt, tmp)
            _forces(xt, a, b, xs[w], xe[w], Kw, Kc, ct, dt, nt, ft)
            changed = False
            fn = 0.0
            for k in range(a, b):
                c1 = ct[k] if dt[k] < 0 else -1
                c0 = c[k] if d[k] < 0 else -1
                if c1 != c0:
                    changed = True
                for i in range(3):
                    fn += ft[k, i] * ft[k, i]
            Lseg = _length(xt, a, b, xs[w], xe[w])
            for k in range(a, b):
                c[k], d[k] = ct[k], dt[k]
                for i in range(3):
                    x[k, i], n[k, i], f[k, i] = xt[k, i], nt[k, i], ft[k, i]
                    for j in range(3):
                        dn[k, i, j] = dnt[k, i, j]
            if not changed and np.sqrt(fn) < tol_fac[w] * Lseg:
                converged[w] = True
        s = 0.0
        for k in range(a, b):
            for i in range(3):
                s += f[k, i] * f[k, i]
        fnorm[w] = np.sqrt(s)
        L[w] = _length(x, a, b, xs[w], xe[w])
    return c, d, n, iterations, converged, fnorm, L


@njit(cache=True, nogil=True)
def warm_start(x, contact, disp, xs, xe, seg_start, seg_end, knot_offset, do):
    """Warm-start knots of the segments with ``do[w]`` (in place): ``disp`` holds the rigid displacements
    of the contacting knots (``contact`` >= 0); free knots get displacements interpolated linearly in the
    knot index between their anchored neighbours (contacting knots, and the segment end points'
    displacements at −1 and m)."""
    W = xs.shape[0]
    for w in range(W):
        if not do[w]:
            continue
        a, b = knot_offset[w], knot_offset[w + 1]
        m = b - a
        left = -1                                  # local index of the last anchor
        k = 0
        while k < m:
            if contact[a + k] >= 0:
                left = k
                k += 1
                continue
            right = k + 1                          # next anchor (m: the segment end)
            while right < m and contact[a + right] < 0:
                right += 1
            for j in range(k, right):
                t = (j - left) / (right - left)
                for i in range(3):
                    dl = (xs[w, i] - seg_start[w, i]) if left < 0 else disp[a + left, i]
                    dr = (xe[w, i] - seg_end[w, i]) if right >= m else disp[a + right, i]
                    disp[a + j, i] = dl + t * (dr - dl)
            k = right
        for k in range(a, b):
            for i in range(3):
                x[k, i] += disp[k, i]
