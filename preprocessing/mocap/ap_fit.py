"""Fit of the ten Eq. 2 coefficients p_i to the LAL41 reference curves (Remus et al. 2023, §2.4, last paragraph).

Objective (paper): the unnormalised modified-DTW distances between each plane coordinate of the
polynomial reference curve and of the simulated virtual LAL41 trajectory, summed unweighted over
coordinates (and over directions in the combined fit); millimetres.

Simulated trajectory of a direction: the AP chain (:mod:`preprocessing.mocap.chain`) driven by the three
thorax-vs-pelvis angles ``alpha_ref(tau)`` averaged along the DTW alignment of that reference curve
(primary angle plus the subjects' small off-plane motion, which matters because phi is driven by
alpha_x + alpha_z), each smoothed by the same BIC polynomial fit as the marker reference curves (the
averaged angles still carry the measurement noise of the thorax triangle, which would otherwise be fed
through the chain), as displacement from the upright pose, projected onto the direction's plane.

Five optimisations (pattern search, :mod:`preprocessing.mocap.pattern_search`): flexion (4 coefficients),
extension (4), lateral bending (phi, theta3), axial rotation (phi); their results initialise (phi: mean of
the lateral-bending and axial-rotation estimates) the combined fit of all ten over all directions.
Variables are scaled so that one unit changes the controlled coordinate by 10 deg (10 mm for Z) at
the direction's ROM (p1: 10/ROM, p2: 10/ROM^2); start at p = 0 (no plate motion), bounds +-5 units.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from preprocessing.mocap.chain import (DEG, DIRECTION_COEFFICIENTS, APChainGeometry, APCoefficients,
                                 marker_from_trunk_angles)

from preprocessing.mocap.dtw import accumulated_cost, local_cost
from preprocessing.mocap.kinematics import ROM_DEG
from preprocessing.mocap.markers import AXIS_INDEX, DIRECTIONS, FIT_MARKER
from preprocessing.mocap.pattern_search import PatternSearchOptions, pattern_search
from preprocessing.mocap.polyfit import fit_polynomial

log = logging.getLogger(__name__)
NAMES = APCoefficients.names()

#: ROM that sets the scale of each coefficient (phi: the larger of its two directions)
_COEF_ROM = {"theta1_flex_p1": ("flexion", 1), "theta1_flex_p2": ("flexion", 2), "theta1_ext_p1": ("extension", 1),
             "theta1_ext_p2": ("extension", 2), "phi_p1": ("lateral_bending", 1), "theta2_flex_p1": ("flexion", 1),
             "theta2_ext_p1": ("extension", 1), "z_flex_p1": ("flexion", 1), "z_ext_p1": ("extension", 1),
             "theta3_p1": ("lateral_bending", 1)}
COEF_SCALE = np.array([10.0 / ROM_DEG[_COEF_ROM[n][0]] ** _COEF_ROM[n][1] for n in NAMES])


@dataclass(frozen=True)
class FitTarget:
    direction: str
    coordinate: str
    alpha: np.ndarray      # (n, 3) rad
    target_mm: np.ndarray  # (n,)


def targets_from_reference(ref: dict, directions=tuple(DIRECTIONS), max_degree: int = 8) -> list[FitTarget]:
    out = []
    for d in directions:
        _, ax, sign, coords = DIRECTIONS[d]
        for co in coords:
            r = ref[(d, co)]
            if all(f"alpha_{a}_deg" in r for a in "xyz"):
                alpha = np.stack([fit_polynomial(r["tau"], r[f"alpha_{a}_deg"], max_degree=max_degree)(r["tau"])
                                  for a in "xyz"], axis=1) * DEG
            else:                                   # primary angle only
                alpha = np.zeros((r["tau"].size, 3))
                alpha[:, ax] = sign * r["alpha_ref_deg"] * DEG
            out.append(FitTarget(d, co, alpha, np.asarray(r["polynomial_mm"], float)))
    return out


class Objective:
    """Summed unnormalised modified-DTW distance [mm] over a set of targets; counts evaluations."""

    def __init__(self, targets: list[FitTarget], geom: APChainGeometry, *, derivative_weight: float,
                 band: float | None):
        self.targets = targets
        self.geom = geom
        self.w = derivative_weight
        self.band = band
        self.alpha = np.stack([t.alpha for t in targets])                       # (B, n, 3)
        self.coord = np.array([AXIS_INDEX[t.coordinate] for t in targets])
        self.T = np.stack([t.target_mm for t in targets])
        self.n_eval = 0

    def simulate(self, p: np.ndarray) -> np.ndarray:
        """Simulated plane-coordinate displacement (B, n) [mm] for coefficients p (10,)."""
        m = marker_from_trunk_angles(self.alpha, p, self.geom, (FIT_MARKER,))[:, :, 0, :]   # (B, n, 3)
        m0 = marker_from_trunk_angles(np.zeros(3), p, self.geom, (FIT_MARKER,))[0]
        disp = (m - m0) * 1e3
        return disp[np.arange(len(self.targets)), :, self.coord]

    def distances(self, p: np.ndarray) -> np.ndarray:
        S = self.simulate(p)
        D = accumulated_cost(local_cost(self.T, S, self.w), self.band)
        return D[:, -1, -1]

    def __call__(self, p: np.ndarray) -> float:
        self.n_eval += 1
        return float(self.distances(p).sum())


@dataclass(frozen=True)
class FitSettings:
    derivative_weight: float = 0.05
    band: float | None = 0.15
    options: PatternSearchOptions = PatternSearchOptions()
    bound_units: float = 5.0
    max_iterations_per_variable: int = 100       # MATLAB MaxIterations = 100 * N
    max_evaluations_per_variable: int = 2000     # MATLAB MaxFunctionEvaluations = 2000 * N

    def options_for(self, n: int) -> PatternSearchOptions:
        from dataclasses import replace
        return replace(self.options, max_iterations=self.max_iterations_per_variable * n,
                       max_function_evaluations=self.max_evaluations_per_variable * n)


def run_fit(targets: list[FitTarget], geom: APChainGeometry, st: FitSettings) -> dict:
    """The five optimisations; returns a JSON-ready dict with p, histories and timings."""
    out: dict = {"optimisations": {}}
    init = np.zeros(10)
    phi_estimates = []
    for d, names in DIRECTION_COEFFICIENTS.items():
        idx = [NAMES.index(n) for n in names]
        obj = Objective([t for t in targets if t.direction == d], geom, derivative_weight=st.derivative_weight,
                        band=st.band)

        def f(x, idx=idx, obj=obj):
            p = init.copy()
            p[idx] = x
            return obj(p)
        t0 = time.perf_counter()
        res = pattern_search(f, np.zeros(len(idx)), lb=-st.bound_units * COEF_SCALE[idx],
                             ub=st.bound_units * COEF_SCALE[idx], scale=COEF_SCALE[idx],
                             options=st.options_for(len(idx)))
        dt = time.perf_counter() - t0
        log.info("direction %s: J = %.4g mm after %d evaluations (%s, %.1f s)", d, res.fun, res.n_evaluations,
                 res.exit_reason, dt)
        out["optimisations"][d] = {"coefficients": list(names), **res.as_dict(), "time_s": dt}
        for n, v in zip(names, res.x):
            if n == "phi_p1":
                phi_estimates.append(v)
            else:
                init[NAMES.index(n)] = v
    init[NAMES.index("phi_p1")] = float(np.mean(phi_estimates))
    obj = Objective(targets, geom, derivative_weight=st.derivative_weight, band=st.band)
    t0 = time.perf_counter()
    opts = st.options_for(10)
    with tqdm(total=opts.max_iterations, desc="AP fit, all directions (iterations)", mininterval=2.0,
              disable=False) as bar:
        res = pattern_search(obj, init, lb=-st.bound_units * COEF_SCALE, ub=st.bound_units * COEF_SCALE,
                             scale=COEF_SCALE, options=opts, callback=lambda e: bar.update(1))
    dt = time.perf_counter() - t0
    log.info("combined: J = %.4g mm after %d evaluations (%s, %.1f s)", res.fun, res.n_evaluations,
             res.exit_reason, dt)
    out["optimisations"]["combined"] = {"coefficients": list(NAMES), "x0": init.tolist(), **res.as_dict(),
                                        "time_s": dt}
    out["p"] = dict(zip(NAMES, map(float, res.x)))
    out["objective_mm"] = float(res.fun)
    out["distances_mm"] = {f"{t.direction}/{t.coordinate}": float(v) for t, v in zip(targets, obj.distances(res.x))}
    return out


def objective_profiles(targets: list[FitTarget], geom: APChainGeometry, p_hat: np.ndarray, st: FitSettings, *,
                       half_width_units: float = 1.0, n_points: int = 41) -> dict:
    """1-D objective profiles J(p_hat + t e_i) along each coefficient (others fixed), t in +-half_width scale_i.

    ``rise_at_0.1`` is the objective increase [mm] when the coefficient moves by 0.1 scale units (= 1 deg
    or 1 mm of its controlled coordinate at the ROM) in the worse of the two directions' minimum.
    """
    obj = Objective(targets, geom, derivative_weight=st.derivative_weight, band=st.band)
    j0 = obj(p_hat)
    out = {"objective_at_fit_mm": j0, "profiles": {}}
    for i, n in enumerate(NAMES):
        offs = np.linspace(-half_width_units, half_width_units, n_points) * COEF_SCALE[i]
        vals = []
        for o in offs:
            p = p_hat.copy()
            p[i] += o
            vals.append(obj(p))
        small = []
        for o in (-0.1, 0.1):
            p = p_hat.copy()
            p[i] += o * COEF_SCALE[i]
            small.append(obj(p) - j0)
        out["profiles"][n] = {"offset": offs.tolist(), "objective_mm": vals, "scale": float(COEF_SCALE[i]),
                              "rise_at_0.1_mm": float(min(small))}
    return out


def line_profile(targets: list[FitTarget], geom: APChainGeometry, p_hat: np.ndarray, direction: np.ndarray,
                 t: np.ndarray, st: FitSettings) -> list[float]:
    """Objective [mm] along p_hat + t * direction (direction in coefficient units, e.g. a scaled singular
    vector or p_true - p_hat)."""
    obj = Objective(targets, geom, derivative_weight=st.derivative_weight, band=st.band)
    return [obj(p_hat + float(tk) * np.asarray(direction, float)) for tk in t]


def marker_rms(p_fit: np.ndarray, p_true: np.ndarray, geom: APChainGeometry, n: int = 101) -> dict[str, float]:
    """RMS [mm] of the 3-D distance between virtual LAL41 with fitted and true p over each direction's ROM."""
    out = {}
    for d, (_, ax, sign, _) in DIRECTIONS.items():
        alpha = np.zeros((n, 3))
        alpha[:, ax] = sign * np.linspace(0.0, ROM_DEG[d], n) * DEG
        a = marker_from_trunk_angles(alpha, p_fit, geom)[:, 0]
        b = marker_from_trunk_angles(alpha, p_true, geom)[:, 0]
        out[d] = float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))) * 1e3)
    return out
