"""Marker processing: thorax-vs-pelvis angles, LAL41 in the pelvis frame, extraction and trimming."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from preprocessing.core.errors import LSSInputError
from preprocessing.mocap import c3d_io
from preprocessing.mocap import kinematics
from preprocessing.mocap import synthetic
from preprocessing.mocap.markers import MARKER_NAMES
from preprocessing.mocap.chain import DEG, TABLE3, APChainGeometry, marker_from_trunk_angles


def _recording(tmp_path, movement="flexion_extension", **changes):
    s = synthetic.draw_subjects(np.random.default_rng(4), 1)[0]
    s = dataclasses.replace(s, **changes)
    alpha = synthetic.trunk_angle_profile(s, movement, 100.0)
    X = synthetic.subject_markers(s, alpha, TABLE3, APChainGeometry())
    p = c3d_io.write_c3d(tmp_path / f"{movement}.c3d", X, MARKER_NAMES, 100.0, subject="SYN01", movement=movement,
                         synthetic=True)
    return s, alpha, c3d_io.read_c3d(p)


def test_angles_and_marker_exact_without_noise(tmp_path):
    """Pelvis tilt (5 %), heading and lab offset are removed exactly (float32 C3D storage only)."""
    s, alpha, rec = _recording(tmp_path, pelvis_ratio=0.05, heading_rad=0.4)
    pr = kinematics.process_recording(rec, lowpass_hz=0.0)
    assert np.max(np.abs(pr.alpha - alpha)) / DEG < 1e-3
    for d in ("flexion", "extension"):
        mc = kinematics.extract_movement(pr, d)
        truth = marker_from_trunk_angles(mc.alpha, TABLE3, APChainGeometry().scaled(s.scale))[:, 0]
        assert np.max(np.abs(mc.displacement - (truth - truth[0]))) < 1e-6      # < 1 micrometre
        assert mc.primary_deg[-1] == pytest.approx(kinematics.ROM_DEG[d], abs=1e-3)
        assert mc.primary_deg[0] <= 0.5
        assert set(mc.plane()) == {"x", "z"}


def test_rom_not_reached(tmp_path):
    rom = dict(synthetic.draw_subjects(np.random.default_rng(4), 1)[0].rom_deg, lateral_bending=12.0)
    _, _, rec = _recording(tmp_path, "lateral_bending", rom_deg=rom)
    pr = kinematics.process_recording(rec)
    with pytest.raises(LSSInputError, match="ROM not reached"):
        kinematics.extract_movement(pr, "lateral_bending", file=rec.path)


def test_no_movement(tmp_path):
    _, _, rec = _recording(tmp_path, "axial_rotation")
    pr = kinematics.process_recording(rec)
    with pytest.raises(LSSInputError, match="onset"):
        kinematics.extract_movement(pr, "flexion", file=rec.path)


def test_kabsch_recovers_rotation():
    from preprocessing.mocap.chain import trunk_rotation
    rng = np.random.default_rng(0)
    Y = rng.normal(size=(4, 3))
    R = trunk_rotation(rng.uniform(-1, 1, size=(10, 3)))
    X = np.einsum("nij,kj->nki", R, Y) + rng.normal(size=(10, 1, 3))
    assert np.allclose(kinematics.kabsch(X, Y), R, atol=1e-12)
