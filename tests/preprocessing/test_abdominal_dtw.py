"""Modified DTW against a plain (double-loop) DTW, known warps, and the DTW reference curve."""
from __future__ import annotations

import numpy as np
import pytest

from preprocessing.mocap import dtw


def plain_dtw(a, b):
    """Textbook DTW (symmetric steps, |a_i - b_j| local cost, unnormalised), double loop."""
    n, m = len(a), len(b)
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            D[i, j] = abs(a[i - 1] - b[j - 1]) + min(D[i - 1, j - 1], D[i - 1, j], D[i, j - 1])
    return D[n, m]


def test_matches_plain_dtw_random():
    rng = np.random.default_rng(3)
    for n, m in [(17, 17), (37, 23), (5, 40)]:
        a, b = rng.normal(size=n), rng.normal(size=m)
        assert dtw.dtw_distance(a, b) == pytest.approx(plain_dtw(a, b), rel=1e-12)


def test_batched_equals_single():
    rng = np.random.default_rng(4)
    A, B = rng.normal(size=(6, 30)), rng.normal(size=(6, 30))
    d = dtw.dtw_distance(A, B, derivative_weight=0.1, band=0.2)
    for k in range(6):
        assert d[k] == pytest.approx(float(dtw.dtw_distance(A[k], B[k], derivative_weight=0.1, band=0.2)))


def _inverse_warp_from_path(path, tau):
    cnt = np.bincount(path[:, 0])
    return np.bincount(path[:, 0], weights=tau[path[:, 1]]) / cnt


@pytest.mark.parametrize("w, tol", [(0.0, 0.006), (0.05, 0.015)])
def test_known_warp_recovered(w, tol):
    tau = np.linspace(0, 1, 201)
    f = lambda t: np.sin(2 * np.pi * t) + 0.5 * t            # noqa: E731
    g = tau + 0.15 * np.sin(np.pi * tau)                      # true warp, monotone
    a, b = f(g), f(tau)                                       # a_i = b(g(tau_i))
    d, path = dtw.dtw_align(a, b, derivative_weight=w)
    est = _inverse_warp_from_path(path, tau)
    # plain DTW: within about one grid step (1/200); the derivative term compares a'(tau) = f'(g) g'
    # with b' = f', so where g' != 1 it pulls the path slightly off the true warp (about 3 steps at w = 0.05)
    assert np.max(np.abs(est - g)) < tol


def test_plain_dtw_distance_of_warped_copies_is_discretisation_error():
    tau = np.linspace(0, 1, 201)
    f = lambda t: np.sin(2 * np.pi * t) + 0.5 * t            # noqa: E731
    a, b = f(tau + 0.15 * np.sin(np.pi * tau)), f(tau)
    d, _ = dtw.dtw_align(a, b, derivative_weight=0.0)
    assert d < 0.05 * np.sum(np.abs(a - b))


def test_derivative_term_reduces_singularities():
    """Wang & Gasser: level + derivative cost avoids the many-to-one 'singularities' of plain DTW on noisy,
    amplitude-shifted curves; the path of the modified DTW follows the true (identity) warp more closely."""
    rng = np.random.default_rng(0)
    tau = np.linspace(0, 1, 151)
    a = np.sin(np.pi * tau) ** 2
    b = 1.1 * a + 0.02 * rng.normal(size=tau.size)
    err = {}
    for w in (0.0, 0.05):
        _, p = dtw.dtw_align(a, b, derivative_weight=w)
        err[w] = np.mean(np.abs(_inverse_warp_from_path(p, tau) - tau))
    assert err[0.05] < err[0.0]


def test_band_limits_the_warp():
    tau = np.linspace(0, 1, 101)
    a, b = np.sin(2 * np.pi * tau), np.sin(2 * np.pi * np.clip(tau - 0.3, 0, 1))
    d_free = dtw.dtw_distance(a, b)
    d_band = dtw.dtw_distance(a, b, band=0.1)
    assert d_band > d_free


def test_reference_of_warped_copies_is_the_mean_shape():
    """Curves x_k = f(g_k(tau)) that are exact time warps of one template f: the structural average is f placed
    on the average time scale, i.e. f(s) at time h(s) = mean_k g_k^-1(s) (Wang & Gasser)."""
    tau = np.linspace(0, 1, 101)
    f = lambda t: 40 * (3 * t ** 2 - 2 * t ** 3) + 5 * np.sin(np.pi * t)   # noqa: E731
    eps = [-0.12, -0.04, 0.04, 0.12]
    X = np.stack([f(tau + e * np.sin(np.pi * tau)) for e in eps])
    ang = np.stack([30 * (tau + e * np.sin(np.pi * tau)) for e in eps])
    fine = np.linspace(0, 1, 20001)
    h = np.mean([np.interp(tau, fine + e * np.sin(np.pi * fine), fine) for e in eps], axis=0)
    expected = np.interp(tau, h, f(tau))
    ref = dtw.dtw_reference(X, extras={"alpha": ang}, derivative_weight=0.05, band=0.2)
    assert ref.converged
    assert np.max(np.abs(ref.value - expected)) < 0.1              # mm on a 45 mm range
    assert np.max(np.abs(ref.extras["alpha"] - np.interp(tau, h, 30 * tau))) < 0.1   # degrees
