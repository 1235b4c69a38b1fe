"""IDP diagnosis helpers: centre of a known sagittal rotation, figure from a table."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from analysis.figures.idp_diagnosis import CASES, IDP, plot_idp_diagnosis
from analysis.idp_diagnosis import COLUMNS, _sagittal_cor


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_sagittal_centre_of_rotation_is_recovered():
    """A body rotated by 5 deg about a y-axis through a known point: the finite-rotation centre is
    that point (in the x-z plane) and the angle is returned with its sign."""
    c = np.array([0.012, 0.0, 0.055])
    R1, p1 = _rot_y(0.02), np.array([0.01, 0.0, 0.06])
    Q = _rot_y(np.radians(5.0))
    R2, p2 = Q @ R1, c + Q @ (p1 - c)
    kA = SimpleNamespace(R_WB=[R1], p_WB=[p1])
    kB = SimpleNamespace(R_WB=[R2], p_WB=[p2])
    cor, ang = _sagittal_cor(kA, kB, 0, np.array([1.0, 0, 0]), np.array([0, 0, 1.0]))
    assert np.allclose(cor, [c[0], 0.0, c[2]], atol=1e-12)
    # R_y(+a) turns z towards x: positive about +y is the model's flexion sense
    assert ang == pytest.approx(5.0, rel=1e-9)
    none, small = _sagittal_cor(kA, kA, 0, np.array([1.0, 0, 0]), np.array([0, 0, 1.0]))
    assert none is None and small == pytest.approx(0.0, abs=1e-12)


def test_figure_from_a_diagnosis_table(tmp_path):
    rows = []
    for c in CASES:
        for q, _ in IDP:
            rows.append({"level": "L45", "case": c, "force_N": 1000.0, "moment_Nm": 7.5, "quantity": q, "value": 0.7,
                         "unit": "MPa", "converged": True})
        for q in ("np_pressure_anterior_half", "np_pressure_posterior_half", "axial_force_disc"):
            rows.append({"level": "L45", "case": c, "force_N": 1000.0, "moment_Nm": 7.5, "quantity": q, "value": 1.0,
                         "unit": "", "converged": True})
    out = plot_idp_diagnosis(pd.DataFrame(rows, columns=list(COLUMNS)), tmp_path / "f.png")
    assert out.stat().st_size > 10_000
