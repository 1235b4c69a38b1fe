"""SYNTHETIC motion-capture cohort (the stage's default input; the study's recordings are not public).

A kinematic trunk model writes one C3D per subject and movement:

* the thorax (CS1 triangle) rotates relative to the pelvis about the lumbar centre of rotation of the
  model's thorax target frame (x = -0.015 m, z = 0.1 m, Remus et al. 2023, §2.6), trunk-angle convention of
  :func:`preprocessing.mocap.chain.trunk_rotation`; small off-plane coupling (random, ~3 % of the primary
  angle);
* the pelvis is nearly still: it tilts with 3-8 % of the trunk angle about a point 0.1 m below the
  origin (hip level);
* LAL41-43 move with the abdominal plate of the AP chain (:mod:`preprocessing.mocap.chain`) driven by the
  true coefficient set (default Table 3), in the pelvis frame;
* SPP4 follows 35 % of the trunk rotation about the L5/S1 origin;
* per-subject anthropometric scaling s = height / cohort mean height (so the cohort mean equals the
  model; the rigid 60 mm triangles are not scaled), individual maximum ROM (beyond the trim ROM),
  movement durations, minimum-jerk speed profile with a subject-specific time warp
  g(u) = u + eps sin(pi u), |eps| <= 0.15, random heading and position in the lab (Z up);
* skin-marker noise: i.i.d. Gaussian, ``noise_m`` (default 1 mm) per coordinate and frame.

Everything is seeded (numpy PCG64 from ``seed``); the files carry LSS:SYNTHETIC = 1 and the subject ids
start with ``SYN``.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from preprocessing.mocap.chain import (DEG, TABLE3, APChainGeometry, APCoefficients, marker_from_trunk_angles,
                                 rot_z, trunk_rotation)

from preprocessing.mocap.c3d_io import Subject, write_c3d, write_sidecar
from preprocessing.mocap.markers import MARKER_NAMES, MOVEMENTS

log = logging.getLogger(__name__)

THORAX_COR = np.array([-0.015, 0.0, 0.10])
HIP_POINT = np.array([0.0, 0.0, -0.10])
#: anchor (scaled) + fixed 60 mm triangle offsets (not scaled), pelvis/model frame at upright [m]
CS1_ANCHOR = np.array([0.135, 0.0, 0.325])
CS1_OFFSETS = {"CS11": np.array([-0.005, 0.0, 0.0346]), "CS12": np.array([0.0025, 0.03, -0.0173]),
               "CS13": np.array([0.0025, -0.03, -0.0173])}
PELVIS_POINTS = {"LIC": np.array([-0.01, 0.14, 0.07]), "RIC": np.array([-0.01, -0.14, 0.07]),
                 "SACR": np.array([-0.09, 0.0, -0.03])}
SPP4_POINT = np.array([-0.085, 0.0, 0.075])


@dataclass(frozen=True)
class SyntheticSubject:
    subject: Subject
    scale: float
    heading_rad: float
    lab_offset_m: np.ndarray
    rom_deg: dict[str, float]            # flexion, extension (negative), lateral_bending, axial_rotation
    ramp_s: dict[str, float]
    warp_eps: dict[str, float]
    coupling: np.ndarray                 # (3,) off-plane coupling factors
    pelvis_ratio: float


def minimum_jerk(x):
    x = np.clip(x, 0.0, 1.0)
    return 10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5


def draw_subjects(rng: np.random.Generator, n_subjects: int) -> list[SyntheticSubject]:
    heights = rng.normal(1.80, 0.05, n_subjects)
    scales = heights / heights.mean()
    out = []
    for k in range(n_subjects):
        bmi = rng.normal(22.67, 1.62)
        subj = Subject(f"SYN{k + 1:02d}", float(rng.normal(30.75, 1.5)), float(heights[k]),
                       float(bmi * heights[k] ** 2), True)
        out.append(SyntheticSubject(
            subject=subj, scale=float(scales[k]), heading_rad=float(rng.uniform(-30, 30) * DEG),
            lab_offset_m=np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.95 * scales[k]]),
            rom_deg={"flexion": float(rng.uniform(35, 45)), "extension": float(-rng.uniform(23, 28)),
                     "lateral_bending": float(rng.uniform(18, 24)), "axial_rotation": float(rng.uniform(12, 18))},
            ramp_s={d: float(rng.uniform(2.5, 4.0)) for d in ("flexion", "extension", "lateral_bending",
                                                             "axial_rotation")},
            warp_eps={d: float(rng.uniform(-0.15, 0.15)) for d in ("flexion", "extension", "lateral_bending",
                                                                  "axial_rotation")},
            coupling=rng.normal(0.0, 0.03, 3), pelvis_ratio=float(rng.uniform(0.03, 0.08))))
    return out


def _ramp(t, t0, T, eps):
    u = np.clip((t - t0) / T, 0.0, 1.0)
    return minimum_jerk(u + eps * np.sin(np.pi * u))


def trunk_angle_profile(s: SyntheticSubject, movement: str, rate_hz: float) -> np.ndarray:
    """Thorax-vs-pelvis angles (n_frames, 3) [rad] for one movement recording."""
    stand, hold = 1.0, 0.5
    segs = {"flexion_extension": ["flexion", "extension"], "lateral_bending": ["lateral_bending"],
            "axial_rotation": ["axial_rotation"]}[movement]
    axis = {"flexion": 1, "extension": 1, "lateral_bending": 0, "axial_rotation": 2}
    total = stand + sum(2 * s.ramp_s[d] + hold + 0.8 for d in segs) + 0.5
    t = np.arange(0.0, total, 1.0 / rate_hz)
    alpha = np.zeros((t.size, 3))
    t0 = stand
    for d in segs:
        T, eps, A = s.ramp_s[d], s.warp_eps[d], s.rom_deg[d] * DEG
        up = _ramp(t, t0, T, eps)
        down = _ramp(t, t0 + T + hold, 0.9 * T, -eps)
        prim = A * (up - down)
        alpha[:, axis[d]] += prim
        for j in range(3):
            if j != axis[d]:
                alpha[:, j] += s.coupling[j] * np.abs(prim)
        t0 += T + hold + 0.9 * T + 0.8
    return alpha


def subject_markers(s: SyntheticSubject, alpha: np.ndarray, true: APCoefficients,
                    geom: APChainGeometry) -> np.ndarray:
    """Noise-free marker positions (n_frames, 10, 3) [m] in the pelvis/model frame, then in the lab."""
    n = alpha.shape[0]
    sc = s.scale
    g = geom.scaled(sc)
    R_rel = trunk_rotation(alpha)                                   # thorax relative to pelvis
    R_pel = trunk_rotation(s.pelvis_ratio * alpha)                  # absolute pelvis tilt (small)
    hip = sc * HIP_POINT
    cor = sc * THORAX_COR
    pos = {}
    for name, off in CS1_OFFSETS.items():
        p0 = sc * CS1_ANCHOR + off
        pos[name] = cor + np.einsum("nij,j->ni", R_rel, p0 - cor)
    lal = marker_from_trunk_angles(alpha, true, g, ("LAL41", "LAL42", "LAL43"))
    for k, name in enumerate(("LAL41", "LAL42", "LAL43")):
        pos[name] = lal[:, k, :]
    pos["SPP4"] = np.einsum("nij,j->ni", trunk_rotation(0.35 * alpha), sc * SPP4_POINT)
    for name, p in PELVIS_POINTS.items():
        pos[name] = np.broadcast_to(sc * p, (n, 3))
    X = np.stack([pos[m] for m in MARKER_NAMES], axis=1)           # pelvis frame
    X = hip + np.einsum("nij,nmj->nmi", R_pel, X - hip)             # pelvis tilt about the hips
    Rh = rot_z(s.heading_rad)
    return s.lab_offset_m + X @ Rh.T


def generate_cohort(out_dir: str | Path, *, seed: int = 20230712, n_subjects: int = 4, noise_m: float = 1e-3,
                    rate_hz: float = 100.0, true: APCoefficients = TABLE3,
                    geom: APChainGeometry | None = None) -> dict:
    """Write ``subjects.csv`` and 3 C3D files per subject into ``out_dir``; return the manifest dict."""
    geom = geom or APChainGeometry()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    subjects = draw_subjects(rng, n_subjects)
    files = []
    for s in subjects:
        for mv in MOVEMENTS:
            alpha = trunk_angle_profile(s, mv, rate_hz)
            X = subject_markers(s, alpha, true, geom)
            X = X + rng.normal(0.0, noise_m, X.shape)
            p = out_dir / f"{s.subject.subject}_{mv}.c3d"
            write_c3d(p, X, MARKER_NAMES, rate_hz, subject=s.subject.subject, movement=mv, synthetic=True,
                      description=f"SYNTHETIC cohort, seed {seed}, noise {noise_m * 1e3:.2f} mm")
            files.append(p.name)
            log.info("wrote synthetic %s (%d frames)", p.name, X.shape[0])
    write_sidecar(out_dir / "subjects.csv", [s.subject for s in subjects])
    return {"synthetic": True, "seed": seed, "n_subjects": n_subjects, "noise_m": noise_m, "rate_hz": rate_hz,
            "true_coefficients": true.as_dict(), "sagittal_sense": geom.sagittal_sense,
            "subjects": [{"subject": s.subject.subject, "scale": s.scale, "rom_deg": s.rom_deg,
                          "ramp_s": s.ramp_s, "warp_eps": s.warp_eps, "pelvis_ratio": s.pelvis_ratio,
                          "heading_deg": s.heading_rad / DEG} for s in subjects],
            "files": files}
