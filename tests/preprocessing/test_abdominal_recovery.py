"""Recovery of known truth on the synthetic cohort: reference curves, per-direction fits, identifiability.

Tolerances: the synthetic subjects differ from the model (anthropometric scale +-5 %, individual speed and
time warps, ~3 % off-plane trunk motion, slight pelvis tilt), so even noise-free the DTW reference is
not exactly the model's trajectory (measured differences <= 0.6 mm on 4-60 mm curves).  Coefficients
whose trajectory effect is strong (axial rotation phi: 6.6 mm per scaled unit) are then recovered to a
few per cent; the lateral-bending pair (phi, theta3) is ill-conditioned (0.85 mm per unit in the weaker
combination) so 0.2 mm of reference bias moves it by ~25 %; theta2 (and with it Z) in flexion/extension
lies in a combination that LAL41 cannot see at all (a point has two planar coordinates, the chain three
planar motions).  What must hold regardless: the fitted virtual-marker trajectory matches the true one
to well below the 1 mm skin-marker noise level, and the fit reaches an objective no worse than the
true coefficients (within 5 %: the DTW objective is only piecewise smooth), so remaining coefficient
errors come from the data, not the optimiser - except in lateral bending (see that test).
"""
from __future__ import annotations

import numpy as np
import pytest

from preprocessing.mocap import ap_fit

from preprocessing.mocap import identifiability

from preprocessing.mocap import reference

from preprocessing.mocap import synthetic
from preprocessing.mocap.pattern_search import pattern_search
from preprocessing.mocap.chain import DIRECTION_COEFFICIENTS, TABLE3, APChainGeometry, marker_from_trunk_angles

G = APChainGeometry()
P_TRUE = TABLE3.as_array()


def _targets(folder, st=reference.ProcessingSettings()):
    curves, syn = reference.cohort_curves(folder, st)
    assert syn
    refs = reference.build_references(curves, st)
    ref = {(r.direction, r.coordinate): {"tau": r.tau, "alpha_ref_deg": r.alpha_ref_deg,
                                         "alpha_x_deg": r.alpha_xyz_deg[:, 0], "alpha_y_deg": r.alpha_xyz_deg[:, 1],
                                         "alpha_z_deg": r.alpha_xyz_deg[:, 2], "polynomial_mm": r.poly(r.tau)}
           for r in refs}
    return refs, ap_fit.targets_from_reference(ref)


@pytest.fixture(scope="module")
def noise_free(tmp_path_factory):
    d = tmp_path_factory.mktemp("syn0")
    synthetic.generate_cohort(d, seed=2, n_subjects=4, noise_m=0.0)
    return _targets(d)


def _fit_direction(targets, d, st=ap_fit.FitSettings()):
    names = DIRECTION_COEFFICIENTS[d]
    idx = [ap_fit.NAMES.index(n) for n in names]
    obj = ap_fit.Objective([t for t in targets if t.direction == d], G, derivative_weight=st.derivative_weight,
                           band=st.band)

    def f(x):
        p = np.zeros(10)
        p[idx] = x
        return obj(p)
    r = pattern_search(f, np.zeros(len(idx)), lb=-5 * ap_fit.COEF_SCALE[idx], ub=5 * ap_fit.COEF_SCALE[idx],
                       scale=ap_fit.COEF_SCALE[idx], options=st.options_for(len(idx)))
    p = np.zeros(10)
    p[idx] = r.x
    pt = np.zeros(10)
    pt[idx] = P_TRUE[idx]
    return p, pt, r, f(P_TRUE[idx])


def test_reference_curves_follow_the_model(noise_free):
    refs, targets = noise_free
    obj = ap_fit.Objective(targets, G, derivative_weight=0.0, band=None)
    sim = obj.simulate(P_TRUE)
    assert len(targets) == len(sim) == len(refs) == 8                  # 4 directions x 2 plane coordinates
    assert {r.direction for r in refs} == {"flexion", "extension", "lateral_bending", "axial_rotation"}
    for t, s in zip(targets, sim, strict=True):
        rng = np.ptp(s)
        assert np.max(np.abs(t.target_mm - s)) < max(0.6, 0.02 * rng), (t.direction, t.coordinate)
    # the DTW-averaged thorax angle ends at the trim ROM
    for r in refs:
        assert r.alpha_ref_deg[-1] == pytest.approx({"flexion": 30, "extension": 20, "lateral_bending": 15,
                                                     "axial_rotation": 10}[r.direction], abs=0.25)


def test_axial_rotation_recovers_phi(noise_free):
    _, targets = noise_free
    p, pt, r, j_true = _fit_direction(targets, "axial_rotation")
    assert abs(p[4] - P_TRUE[4]) / P_TRUE[4] < 0.05
    # the DTW objective is piecewise smooth (the path switches): GPS may stop in a shallow local dent
    assert r.fun <= 1.05 * j_true


def test_lateral_bending_trajectory_and_conditioning(noise_free):
    _, targets = noise_free
    p, pt, r, j_true = _fit_direction(targets, "lateral_bending")
    # no J <= J_true check here: with the MATLAB-default budget (100 N iterations) the GPS crawls along the
    # ill-conditioned diagonal (phi, theta3) valley of the non-smooth DTW objective and stops short of it
    # (docs/abdominal.md); the trajectory is nevertheless matched well below the noise level
    assert ap_fit.marker_rms(p, pt, G)["lateral_bending"] < 1.0
    for i in (4, 9):
        assert abs(p[i] - P_TRUE[i]) / P_TRUE[i] < 0.35
    sens = identifiability.sensitivity(targets, G, P_TRUE)["lateral_bending"]
    assert sens["singular_values_rms_mm_per_unit"][-1] < 1.0 < sens["singular_values_rms_mm_per_unit"][0]


def test_flexion_trajectory_recovered_theta2_not_identifiable(noise_free):
    _, targets = noise_free
    p, pt, r, j_true = _fit_direction(targets, "flexion")
    assert r.fun <= 1.05 * j_true
    assert ap_fit.marker_rms(p, pt, G)["flexion"] < 1.5
    sens = identifiability.sensitivity(targets, G, P_TRUE)
    assert sens["flexion"]["singular_values_rms_mm_per_unit"][-1] < 0.01      # exactly flat to first order
    assert "theta2_flex_p1" in identifiability.unidentifiable_set(sens)
    assert "theta2_ext_p1" in identifiability.unidentifiable_set(sens)
    assert "phi_p1" not in identifiability.unidentifiable_set(sens)
    # moving along the flat combination leaves the marker path (pointwise, no DTW) practically unchanged
    v = np.zeros(10)
    combination = sens["flexion"]["unidentifiable_combinations"][0]
    assert abs(combination["theta2_flex_p1"]) > 0.1                       # the flat direction moves theta2
    for n, c in combination.items():
        v[ap_fit.NAMES.index(n)] = c * ap_fit.COEF_SCALE[ap_fit.NAMES.index(n)]
    a = np.zeros((31, 3))
    a[:, 1] = np.linspace(0, 30, 31) * np.pi / 180
    m0 = marker_from_trunk_angles(a, P_TRUE, G)
    m1 = marker_from_trunk_angles(a, P_TRUE + 0.5 * v, G)                 # theta2 changes by ~5 deg at 30 deg
    assert np.max(np.linalg.norm(m1 - m0, axis=-1)) < 2e-4


@pytest.mark.slow
def test_full_stage_recovery_with_noise(tmp_path):
    """The whole stage (five optimisations) on the default 1 mm noise cohort."""
    from analysis.stages.abdominal import StageConfig, run_abdominal_fit, run_abdominal_reference_curves, run_synthetic_mocap

    cfg = StageConfig.from_mapping({})
    run_synthetic_mocap(tmp_path / "c3d", tmp_path / "manifest.json", cfg)
    run_abdominal_reference_curves(tmp_path / "c3d", tmp_path / "s.csv", tmp_path / "r.csv", tmp_path / "p.json", cfg)
    outs = {"coefficients": tmp_path / "fit.json", "recovery": tmp_path / "rec.csv", "profiles_png": tmp_path / "pr.png",
            "figures": {d: tmp_path / f"{d}.png" for d in ("flexion", "extension", "lateral_bending", "axial_rotation")}}
    res = run_abdominal_fit(tmp_path / "r.csv", tmp_path / "s.csv", tmp_path / "p.json", tmp_path / "manifest.json", outs, cfg)
    assert res["objective_mm"] <= res["objective_at_true_mm"]
    assert max(res["marker_rms_fit_vs_true_mm"].values()) < 1.5
    assert {"theta2_flex_p1", "theta2_ext_p1"} <= set(res["not_identifiable"])
    for n in ("theta1_flex_p1", "theta1_flex_p2", "phi_p1", "theta3_p1"):
        assert abs(res["p"][n] - res["true_p"][n]) / abs(res["true_p"][n]) < 0.35, n


def test_second_plate_marker_removes_the_flat_combination():
    """Data-free: with LAL41 alone the flexion/extension sensitivity has a (near) zero singular value; a second
    marker of the plate triangle (LAL42, 60 mm away) lifts it above 1 mm per scaled unit."""
    one = identifiability.model_sensitivity(G, P_TRUE, ("LAL41",))
    two = identifiability.model_sensitivity(G, P_TRUE, ("LAL41", "LAL42"))
    for d in ("flexion", "extension"):
        assert one[d]["singular_values_rms_mm_per_unit"][-1] < 0.05
        assert two[d]["singular_values_rms_mm_per_unit"][-1] > 1.0
