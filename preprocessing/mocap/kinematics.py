"""From a validated recording to trimmed, plane-projected LAL41 curves per movement direction.

Steps (Remus et al. 2023, §2.4; our concrete choices in brackets):

1. low-pass filter all markers [4th-order zero-phase Butterworth, ``lowpass_hz`` default 6 Hz];
2. upright reference = mean marker positions over the first ``standing_s`` seconds;
   subject frame: z = lab vertical (C3D/Vicon Z up), y = horizontal direction RIC -> LIC, x = y x z
   (anterior) [model frame convention: x anterior, y left, z cranial];
3. thorax (CS1 triangle) and pelvis (LIC, RIC, SACR) rotations relative to upright by least-squares
   rigid fits (Kabsch/SVD), thorax-vs-pelvis angles with the stage's Cardan sequence
   (:func:`preprocessing.mocap.chain.trunk_angles`);
4. LAL41 expressed in the moving pelvis frame (removes the slight pelvis tilt), as displacement from
   its position at movement onset;
5. each movement is extracted from upright standing (onset: last frame with primary angle <= 0.5 deg
   before it first exceeds 2 deg) and trimmed at the thorax ROM (flexion 30, extension -20, lateral
   bending 15, axial rotation 10 deg; crossing interpolated linearly), resampled on ``n_samples``
   points of normalised time tau in [0, 1];
6. projection onto the principal (anatomical) motion plane of the direction: sagittal x-z for
   flexion/extension, frontal y-z for lateral bending, transverse x-y for axial rotation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.mocap.chain import DEG, trunk_angles

from preprocessing.mocap.c3d_io import Recording
from preprocessing.mocap.markers import AXIS_INDEX, DIRECTIONS, FIT_MARKER, PELVIS_CLUSTER, THORAX_CLUSTER

ROM_DEG = {"flexion": 30.0, "extension": 20.0, "lateral_bending": 15.0, "axial_rotation": 10.0}


@dataclass(frozen=True)
class MovementCurve:
    """One subject's trimmed movement: tau (n,), trunk angles (n, 3) [rad], LAL41 displacement (n, 3) [m]."""

    subject: str
    direction: str
    tau: np.ndarray
    alpha: np.ndarray
    displacement: np.ndarray
    duration_s: float

    @property
    def primary_deg(self) -> np.ndarray:
        _, ax, sign, _ = DIRECTIONS[self.direction]
        return sign * self.alpha[:, ax] / DEG

    def plane(self) -> dict[str, np.ndarray]:
        _, _, _, coords = DIRECTIONS[self.direction]
        return {c: self.displacement[:, AXIS_INDEX[c]] for c in coords}


def lowpass(x: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    from scipy.signal import butter, filtfilt

    if cutoff_hz <= 0 or cutoff_hz >= rate_hz / 2:
        return x
    b, a = butter(4, cutoff_hz / (rate_hz / 2))
    return filtfilt(b, a, x, axis=0, padtype="even")


def kabsch(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Rotations R (n, 3, 3) with X[t] - mean ~ R[t] (Y - mean); X (n, k, 3), Y (k, 3)."""
    Xc = X - X.mean(axis=1, keepdims=True)
    Yc = Y - Y.mean(axis=0)
    H = np.einsum("kj,nki->nij", Yc, Xc)           # sum_k x_k y_k^T
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.zeros_like(H)
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    return U @ D @ Vt


def subject_frame(pos_upright: dict[str, np.ndarray], file: str) -> np.ndarray:
    """Columns = subject x (anterior), y (left), z (up) in lab coordinates."""
    y = pos_upright["LIC"] - pos_upright["RIC"]
    y[2] = 0.0
    ny = np.linalg.norm(y)
    if ny < 0.05:
        raise LSSInputError(file, f"iliac-crest markers only {ny:.3f} m apart horizontally",
                            location="LIC/RIC", expected="> 0.05 m (pelvis width)")
    y /= ny
    z = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1)


@dataclass(frozen=True)
class ProcessedRecording:
    subject: str
    movement: str
    time_s: np.ndarray
    alpha: np.ndarray          # (n, 3) rad, thorax vs pelvis
    lal41: np.ndarray          # (n, 3) m, in the subject/pelvis frame (absolute, upright origin = mid iliac crests)
    n_standing: int            # frames of the initial upright period (no onset is searched there)


def process_recording(rec: Recording, *, lowpass_hz: float = 6.0, standing_s: float = 0.5) -> ProcessedRecording:
    X = lowpass(rec.positions, rec.rate_hz, lowpass_hz)
    n_stand = int(round(standing_s * rec.rate_hz))
    if n_stand < 2 or n_stand >= X.shape[0]:
        raise LSSInputError(rec.path, f"recording of {X.shape[0]} frames too short for {standing_s} s standing",
                            expected="upright standing at the start")
    up = X[:n_stand].mean(axis=0)
    upd = {m: up[rec.labels.index(m)] for m in rec.labels}
    F = subject_frame(upd, rec.path)
    th = [rec.labels.index(m) for m in THORAX_CLUSTER]
    pe = [rec.labels.index(m) for m in PELVIS_CLUSTER]
    R_T = kabsch(X[:, th], up[th])
    R_P = kabsch(X[:, pe], up[pe])
    R_rel = np.einsum("ij,njk->nik", F.T,  # F^T R_P^T R_T F
                      np.einsum("nji,njk->nik", R_P, np.einsum("nij,jk->nik", R_T, F)))
    alpha = trunk_angles(R_rel)
    m = X[:, rec.labels.index(FIT_MARKER)]
    c_P = X[:, pe].mean(axis=1)
    in_pelvis = np.einsum("nji,nj->ni", R_P, m - c_P) + up[pe].mean(axis=0)
    origin = 0.5 * (upd["LIC"] + upd["RIC"])
    lal = (in_pelvis - origin) @ F
    return ProcessedRecording(rec.subject, rec.movement, np.arange(X.shape[0]) / rec.rate_hz, alpha, lal, n_stand)


def extract_movement(pr: ProcessedRecording, direction: str, *, n_samples: int = 101, rom_deg: float | None = None,
                     onset_deg: float = 2.0, rest_deg: float = 0.5, file: str = "") -> MovementCurve:
    """Extract one direction from upright standing, trim at its ROM, resample on tau in [0, 1]."""
    _, ax, sign, _ = DIRECTIONS[direction]
    rom = ROM_DEG[direction] if rom_deg is None else rom_deg
    a = sign * pr.alpha[:, ax] / DEG
    where = f"subject {pr.subject}, {direction}"
    over = np.flatnonzero(a > onset_deg)
    over = over[over >= pr.n_standing]
    if over.size == 0:
        raise LSSInputError(file, f"movement never exceeds the onset threshold of {onset_deg} deg", location=where,
                            expected=f"a {direction} movement")
    ic = over[0]
    rest = np.flatnonzero(a[:ic] <= rest_deg)
    rest = rest[rest >= pr.n_standing // 2]
    if rest.size == 0:
        raise LSSInputError(file, "no upright standing before the movement", location=where,
                            expected=f"primary angle <= {rest_deg} deg before onset")
    i0 = rest[-1]
    reach = np.flatnonzero(a[ic:] >= rom)
    if reach.size == 0:
        raise LSSInputError(file, f"thorax ROM not reached (max {a[ic:].max():.1f} deg)", location=where,
                            expected=f">= {rom} deg")
    ie = ic + reach[0]
    t = pr.time_s
    te = t[ie - 1] + (rom - a[ie - 1]) / (a[ie] - a[ie - 1]) * (t[ie] - t[ie - 1])
    tt = np.linspace(t[i0], te, n_samples)
    alpha = np.stack([np.interp(tt, t, pr.alpha[:, j]) for j in range(3)], axis=1)
    disp = np.stack([np.interp(tt, t, pr.lal41[:, j]) for j in range(3)], axis=1)
    disp = disp - disp[0]
    return MovementCurve(pr.subject, direction, np.linspace(0, 1, n_samples), alpha, disp, float(te - t[i0]))
