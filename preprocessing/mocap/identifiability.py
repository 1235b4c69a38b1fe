"""Local identifiability of the Eq. 2 coefficients from the LAL41 plane trajectories.

For each direction, the sensitivity matrix S (samples x coefficients) of the simulated plane-coordinate
trajectories [mm] to the *scaled* coefficients (one unit = 10 deg / 10 mm of the controlled coordinate at
the ROM) is computed by central differences at a given p.  Its singular values (as RMS over the samples,
mm per unit) tell how strongly each combination of coefficients shows in the trajectory; the right
singular vector of the smallest one is the least identifiable combination.

Expected structural result: in flexion and in extension theta1, theta2 and Z move the plate in the
sagittal plane (three planar motions) but LAL41 is one point with two planar coordinates, so one linear
combination of (theta1_p1, theta2_p1, Z_p1) leaves the marker path unchanged to first order: that
combination is not identifiable from LAL41 alone, whatever the noise.
"""
from __future__ import annotations

import numpy as np

from preprocessing.mocap.chain import DIRECTION_COEFFICIENTS, APChainGeometry, marker_from_trunk_angles
from preprocessing.mocap.kinematics import ROM_DEG
from preprocessing.mocap.ap_fit import COEF_SCALE, NAMES, FitTarget, Objective
from preprocessing.mocap.markers import AXIS_INDEX, DIRECTIONS

#: a combination whose RMS trajectory effect is below this [mm per scaled unit] counts as not identifiable
#: (one scaled unit = 10 deg / 10 mm at the ROM; 0.1 mm/unit means a 10 deg change of the coordinate
#: moves the marker by less than a tenth of the 1 mm skin-marker noise)
SV_THRESHOLD_MM = 0.1
#: a coefficient belongs to a flat combination if its weight in that (unit) singular vector exceeds this
INVOLVED_COMPONENT = 0.2


def sensitivity(targets: list[FitTarget], geom: APChainGeometry, p: np.ndarray, *, h: float = 1e-3) -> dict:
    out = {}
    for d, names in DIRECTION_COEFFICIENTS.items():
        tg = [t for t in targets if t.direction == d]
        if not tg:
            continue
        obj = Objective(tg, geom, derivative_weight=0.0, band=None)
        idx = [NAMES.index(n) for n in names]
        cols = []
        for i in idx:
            pp, pm = p.copy(), p.copy()
            pp[i] += h * COEF_SCALE[i]
            pm[i] -= h * COEF_SCALE[i]
            cols.append(((obj.simulate(pp) - obj.simulate(pm)) / (2 * h)).ravel())
        S = np.array(cols).T
        _, s, Vt = np.linalg.svd(S, full_matrices=False)
        rms = s / np.sqrt(S.shape[0])
        weak = [dict(zip(names, map(float, Vt[k]))) for k in range(len(names)) if rms[k] < SV_THRESHOLD_MM]
        involved = sorted({n for w in weak for n, v in w.items() if abs(v) > INVOLVED_COMPONENT})
        out[d] = {"coefficients": list(names), "singular_values_rms_mm_per_unit": rms.tolist(),
                  "right_singular_vectors": Vt.tolist(), "threshold_mm_per_unit": SV_THRESHOLD_MM,
                  "unidentifiable_combinations": weak, "coefficients_in_unidentifiable_combinations": involved,
                  "per_coefficient_rms_mm_per_unit": dict(zip(names, map(float, np.sqrt((S ** 2).mean(0)))))}
    return out


def unidentifiable_set(sens: dict) -> set[str]:
    return {n for v in sens.values() for n in v["coefficients_in_unidentifiable_combinations"]}


def model_sensitivity(geom: APChainGeometry, p: np.ndarray, markers=("LAL41",), *, n: int = 51,
                      h: float = 1e-3) -> dict:
    """Data-free check: singular values [mm RMS per scaled unit] of the plane trajectories of ``markers``
    over a linear ramp 0..ROM of each direction (other angles zero).  Shows which flat combinations a
    second marker on the plate would remove."""
    out = {}
    for d, names in DIRECTION_COEFFICIENTS.items():
        _, ax, sign, coords = DIRECTIONS[d]
        alpha = np.zeros((n, 3))
        alpha[:, ax] = sign * np.linspace(0.0, ROM_DEG[d], n) * np.pi / 180
        ci = [AXIS_INDEX[c] for c in coords]
        cols = []
        for nm in names:
            i = NAMES.index(nm)
            pp, pm = p.copy(), p.copy()
            pp[i] += h * COEF_SCALE[i]
            pm[i] -= h * COEF_SCALE[i]
            dm = (marker_from_trunk_angles(alpha, pp, geom, markers) - marker_from_trunk_angles(alpha, pm, geom, markers))
            cols.append((dm[..., ci] * 1e3 / (2 * h)).ravel())
        S = np.array(cols).T
        s = np.linalg.svd(S, compute_uv=False) / np.sqrt(S.shape[0] / len(markers))
        out[d] = {"markers": list(markers), "singular_values_rms_mm_per_unit": s.tolist()}
    return out
