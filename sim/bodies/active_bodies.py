"""Body table of the active model (Remus et al. 2023, Sect. 2.1, 2.2, 2.4, 2.5; Tables 1 and 3).

The active table *extends* the passive rows of :func:`sim.model.spine.vertebra_bodies` (L1–L5 dynamic,
S1 fixed; frame origins = vertebral-body COMs, world-aligned at the reference):

=================  ==========  ========  =====================================================================
body               kind        parent    mass properties / pose
=================  ==========  ========  =====================================================================
S1                 fixed       –         passive row (sacrum; bone mesh, density 1500 kg/m³)
pelvis             welded      S1        massless (pelvis and sacrum rigidly connected, Sect. 2.1)
L1 … L5            dynamic     as        Pearsall et al. 1996 trunk slice of the level: mass = % BM × body
                               passive   mass, COM = vertebral-body centroid (the passive frame origin) +
                                         the slice's anterior offset (world x), inertia of the slice about its
                                         COM (Pearsall 1996 Table 5, scaled by body mass / 70.8 kg). The paper:
                                         "The lumped segment parameters were applied to each rigid model
                                         component". Frame origin and damping: passive row.
thorax             welded      L1        COM_UB: T1–T12 slices (Pearsall 1996) + head/neck and both arms (de
                                         Leva 1996), lumped by the parallel-axis theorem ("Parameters cranial
                                         to L1 were concentrated in COM_UB and applied to the thorax").
                                         Frame origin = the L1 origin.
humerus_l/r        welded      thorax    massless: their mass is part of COM_UB (no double counting)
thoracic_wrap_l/r  welded      thorax    massless wrap surfaces, origin = Table 1 centre
abdominal_plate    prescribed  –         Eq. 2 + sacrum–UJ–HJ–CJ chain (:mod:`preprocessing.mocap.chain`)
                                         driven by the thorax orientation relative to the pelvis (S1)
AP_IAP             dynamic     universe  quasi-massless plate at the AP pose (Sect. 2.5), see below
lumbar_wrap        prescribed  –         hinge + slider driven by L1, L2, L4 (:mod:`sim.bodies.lumbar_wrap`)
=================  ==========  ========  =====================================================================

**Placement of the COM_UB parts** (the paper's Vette et al. 2011 parameters of the VHP male,
Supplementary S1, are not available):

* T1–T12 vertebral-body centroids: the reference (Christophy 2012) thoracic vertebra meshes mapped onto
  the target through the substitute-thorax transform of the registration stage; the centroid of each
  vertebral body is estimated as the mean of the mesh vertices in the anterior half of the vertebra's
  antero-posterior extent (:data:`VB_ANTERIOR_FRACTION`; on the VHP lumbar meshes, where the vertebral
  body is a separate mesh, this rule is within 3.5 mm of the body centroid). Each slice COM lies the
  Pearsall 1996 CM−VC offset anterior (world x) of its centroid; y = 0 by the model's symmetry.
* Head and neck (de Leva 1996 segment VERT–CERV): COM 49.98 % of 242.9 mm above the cervicale (the
  cervicale estimated as the posterior-most point of the T1 mesh moved up by one vertebral level,
  T1 centroid − T2 centroid), on the vertical through the T1 vertebral-body centroid (upright head; the
  VERT–CERV axis leans forwards, so its mid-point lies anterior of the cervicale; not sourced).
* Arms (upper arm, forearm, hand, de Leva 1996): hanging vertically from the shoulder joint centre
  (humeral-head sphere centre of the VHP humerus meshes, symmetrised), joint centres and COMs at the
  de Leva 1996 lengths and COM fractions of the 1.741 m reference male (the VHP stature is not sourced,
  no length scaling). The paper neglects arm dead-weight displacements (Sect. 2.9), so the arms stay
  welded to the thorax.
* Inertias: de Leva radii of gyration (sagittal → x, transverse → y, longitudinal → z), Pearsall slice
  inertias (x ↔ antero-posterior, y ↔ medio-lateral, z ↔ longitudinal), all with the parallel-axis
  theorem about COM_UB.

**Body mass.** The VHP male's mass is not sourced; the model runs with ``body_mass_kg`` of
:class:`ActiveBodyOptions`. Default ``None`` = the de Leva 1996 male reference subject (73.0 kg), a
documented *substitute*, flagged in every row's source.

**AP_IAP** is dynamic so that forces act on it (Sect. 2.5, "only dynamically active bodies calculate
forces beyond their motion"); it is quasi-massless: mass = ``ap_iap_mass_fraction`` (default 1 %) of
the lightest lumbar body of the table, inertia that of a solid ellipsoid of the AP's Table 1 semi-axes.
With the default body mass this is 17 g and I ≈ 1e-5–3e-5 kg m²: its weight (0.17 N) is 1e-3 of the
AP–AP_IAP FrameSpring force at 2 mm (90 kN/m), and m/h² = 170 N/m at h = 0.01 s is far below the
spring stiffness, so the implicit step stays spring-dominated while the mass block stays positive
definite (no singular rows of a massless free body).

**Gravity.** 9.81 m/s² (Remus et al. 2023, Sect. 2.9), vs the passive model's ArtiSynth default 9.8:
:attr:`ActiveBodyOptions.gravity_m_s2` and :func:`gravity_vector`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.core.meshes import read_obj
from preprocessing.core.tables import Column, TableSchema, read_table
from preprocessing.mocap.chain import APChainGeometry, APCoefficients, chain_poses, joint_coordinates, trunk_angles
from preprocessing.muscle_model.auxiliary_bodies import AuxiliaryBodySet
from preprocessing.muscle_model.thorax_substitute import humeral_head_centre
from preprocessing.muscles.reference_skeleton import ReferenceSkeleton, ref_to_tgt
from sim.bodies.lumbar_wrap import LumbarWrapGeometry, wrap_state
from sim.bodies.multibody import Body

LUMBAR = ("L1", "L2", "L3", "L4", "L5")
THORACIC = tuple(f"T{i}" for i in range(1, 13))
ARM_SEGMENTS = ("upper_arm", "forearm", "hand")
GRAVITY_M_S2 = 9.81                     # Remus et al. 2023, Sect. 2.9
#: fraction of a vertebra's antero-posterior extent (from the anterior end) whose vertices estimate the
#: vertebral-body centroid (checked against the VHP lumbar body meshes, tests/sim/test_active_bodies.py)
VB_ANTERIOR_FRACTION = 0.5
SUBSTITUTE_NOTE = ("substitute body mass: de Leva 1996 male reference 73.0 kg (Visible Human male mass "
                   "not sourced)")

# --------------------------------------------------------------------------------------------- data table
_UNITS = {"%": 1e-2, "cm": 1e-2, "mm": 1e-3, "m": 1.0, "kg": 1.0, "kg cm2": 1e-4, "1": 1.0}
SCHEMA = TableSchema("segment parameter table", (
    Column("segment"), Column("parameter"), Column("value", "float", required=False),
    Column("unit", choices=tuple(_UNITS)), Column("source"), Column("certainty", choices=("A", "B", "C", "gap")),
    Column("notes", required=False)), unique_together=(("segment", "parameter"),))


@dataclass(frozen=True)
class SegmentParameter:
    value: float          # SI (fractions as 0..1); NaN = not sourced
    source: str
    certainty: str


@dataclass(frozen=True, eq=False)
class SegmentParameters:
    """``data/segment_parameters.csv`` in SI units, keyed by (segment, parameter)."""

    rows: Mapping[tuple[str, str], SegmentParameter]
    path: str

    def get(self, segment: str, parameter: str) -> SegmentParameter:
        try:
            return self.rows[(segment, parameter)]
        except KeyError:
            raise LSSInputError(self.path, f"no row {segment}/{parameter}", expected="the segment parameter") from None

    def value(self, segment: str, parameter: str) -> float:
        p = self.get(segment, parameter)
        if not np.isfinite(p.value):
            raise LSSInputError(self.path, f"{segment}/{parameter} is not sourced ({p.source})",
                                expected="a value (or a documented substitute in the options)")
        return p.value

    def source(self, segment: str, parameter: str) -> str:
        return self.get(segment, parameter).source

    def not_sourced(self) -> list[dict]:
        return [{"segment": s, "parameter": p, "source": r.source} for (s, p), r in self.rows.items()
                if not np.isfinite(r.value)]


def load_segment_parameters(path: str | Path) -> SegmentParameters:
    """Read the segment parameter table; values are converted to SI by their unit."""
    path = Path(path)
    rows = {}
    for line, r in read_table(path, SCHEMA):
        v = float(r["value"]) * _UNITS[r["unit"]]
        if np.isfinite(v) != (r["certainty"] != "gap"):
            raise LSSInputError(path, f"{r['segment']}/{r['parameter']}: value and certainty {r['certainty']!r} disagree",
                                line=line, expected="an empty value exactly for certainty 'gap'")
        if r["certainty"] == "gap" and "not sourced" not in r["source"]:
            raise LSSInputError(path, "a gap row must say 'not sourced'", line=line, location="column source")
        rows[(r["segment"], r["parameter"])] = SegmentParameter(v, r["source"], r["certainty"])
    return SegmentParameters(rows, str(path))


# --------------------------------------------------------------------------------------------- options
@dataclass(frozen=True)
class ActiveBodyOptions:
    """``body_mass_kg`` None = the de Leva 1996 reference male (substitute); gravity [m/s²];
    ``ap_iap_mass_fraction`` of the lightest lumbar body for AP_IAP."""

    body_mass_kg: float | None = None
    gravity_m_s2: float = GRAVITY_M_S2
    ap_iap_mass_fraction: float = 0.01

    def __post_init__(self):
        if self.body_mass_kg is not None and not 20.0 <= self.body_mass_kg <= 300.0:
            raise ValueError(f"body_mass_kg {self.body_mass_kg} outside 20-300 kg")
        if not 0.0 < self.ap_iap_mass_fraction <= 0.1:
            raise ValueError("ap_iap_mass_fraction must be in (0, 0.1]")


def gravity_vector(options: ActiveBodyOptions = ActiveBodyOptions()) -> np.ndarray:
    return np.array([0.0, 0.0, -float(options.gravity_m_s2)])


def body_mass(params: SegmentParameters, options: ActiveBodyOptions) -> tuple[float, str]:
    """(body mass [kg], its source): the option, or the de Leva 1996 reference male as the substitute."""
    if options.body_mass_kg is not None:
        return float(options.body_mass_kg), "active_model.body_mass_kg (configured)"
    return params.value("deleva1996_male", "body_mass"), SUBSTITUTE_NOTE


# --------------------------------------------------------------------------------------------- geometry
@dataclass(frozen=True, eq=False)
class ThoraxGeometry:
    """Target-frame landmarks for placing COM_UB parts [m]: T1–T12 vertebral-body centroids (12, 3),
    the cervicale (C7 spinous process), the shoulder joint centres (left, right)."""

    vertebral_centroids: np.ndarray
    cervicale: np.ndarray
    shoulder_l: np.ndarray
    shoulder_r: np.ndarray
    source: str


def vertebral_body_centroid(vertices: np.ndarray, fraction: float = VB_ANTERIOR_FRACTION) -> np.ndarray:
    """Mean of the vertices in the anterior ``fraction`` of the antero-posterior (world x) extent."""
    V = np.asarray(vertices, float)
    lo, hi = V[:, 0].min(), V[:, 0].max()
    return V[V[:, 0] >= hi - fraction * (hi - lo)].mean(axis=0)


def _symmetric_pair(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mirror-average a left/right point pair about y = 0 (left gets +y)."""
    m = 0.5 * (np.asarray(a, float) + np.asarray(b, float))
    yl = 0.5 * (abs(a[1]) + abs(b[1]))
    return np.array([m[0], yl, m[2]]), np.array([m[0], -yl, m[2]])


def thorax_geometry(thoracic_vertices: Sequence[np.ndarray], humerus_l: np.ndarray, humerus_r: np.ndarray,
                    source: str = "") -> ThoraxGeometry:
    """Landmarks from target-frame vertices of T1…T12 (in order) and of the two humeri. Symmetrised
    (the model is symmetric about the mid-sagittal plane, Sect. 2.1): centroids at y = 0."""
    if len(thoracic_vertices) != 12:
        raise ValueError("need the vertices of T1..T12")
    vc = np.array([vertebral_body_centroid(v) for v in thoracic_vertices])
    vc[:, 1] = 0.0
    t1 = np.asarray(thoracic_vertices[0], float)
    cerv = t1[np.argmin(t1[:, 0])] + (vc[0] - vc[1])
    cerv[1] = 0.0
    sl, sr = _symmetric_pair(humeral_head_centre(humerus_l)[0], humeral_head_centre(humerus_r)[0])
    return ThoraxGeometry(vc, cerv, sl, sr, source)


def thorax_geometry_from_files(christophy_geometry: str | Path, skeleton: ReferenceSkeleton,
                               thorax_transform_json: str | Path, humerus_l_obj: str | Path,
                               humerus_r_obj: str | Path) -> ThoraxGeometry:
    """T1–T12 = REF ``thoracicN_s.obj`` (Christophy 2012, amir-abdi/artisynth-rl) → REF world → target
    axes → the substitute-thorax transform (registration output ``thorax_substitute.json``, key
    ``matrix``); humeri = the VHP ``Humerus_l/r.obj`` (RemusR9/artisynth_lumbosacralSpineModel)."""
    path = Path(thorax_transform_json)
    try:
        M = np.asarray(json.loads(path.read_text())["matrix"], float)
    except (KeyError, ValueError) as e:
        raise LSSInputError(path, f"cannot read the thorax transform ({e})", location="key matrix",
                            expected="a 4x4 matrix") from None
    if M.shape != (4, 4):
        raise LSSInputError(path, f"matrix of shape {M.shape}", location="key matrix", expected="4x4")
    th = skeleton["thorax"]
    verts = []
    for i in range(1, 13):
        m = read_obj(Path(christophy_geometry) / f"thoracic{i}_s.obj", allow_polygons=True)
        v = ref_to_tgt(th.mesh_to_world(np.asarray(m.vertices)))
        verts.append(v @ M[:3, :3].T + M[:3, 3])
    hl = np.asarray(read_obj(humerus_l_obj).vertices, float)
    hr = np.asarray(read_obj(humerus_r_obj).vertices, float)
    return thorax_geometry(verts, hl, hr, source=f"Christophy 2012 thoracic meshes through {path.name}; "
                                                 f"VHP humeri {Path(humerus_l_obj).name}, {Path(humerus_r_obj).name}")


# --------------------------------------------------------------------------------------------- lumping
@dataclass(frozen=True, eq=False)
class MassPart:
    """One lumped part: mass [kg], COM [m, world], inertia about its own COM [kg m², world axes]."""

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    source: str


def lump(parts: Sequence[MassPart]) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass, COM and inertia about that COM (parallel-axis theorem)."""
    m = float(sum(p.mass for p in parts))
    c = sum(p.mass * np.asarray(p.com, float) for p in parts) / m
    I = np.zeros((3, 3))
    for p in parts:
        d = np.asarray(p.com, float) - c
        I += np.asarray(p.inertia, float) + p.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, I


def _slice_inertia(params: SegmentParameters, level: str, scale: float) -> np.ndarray:
    """Pearsall 1996 slice inertia in model axes (x = AP, y = ML, z = longitudinal), × mass scale."""
    return scale * np.diag([params.value(level, "inertia_ap_axis"), params.value(level, "inertia_ml_axis"),
                            params.value(level, "inertia_long_axis")])


def trunk_slice(params: SegmentParameters, level: str, centroid: np.ndarray, bm: float, bm_note: str) -> MassPart:
    m = params.value(level, "mass_percent_bm") * bm
    com = np.asarray(centroid, float) + np.array([params.value(level, "com_anterior_of_vertebral_centroid"), 0, 0])
    scale = bm / params.value("pearsall1996_subject", "body_mass")
    return MassPart(level, m, com, _slice_inertia(params, level, scale),
                    f"Pearsall et al. 1996 slice {level} (mass % BM, CM-VC offset, inertia x BM/70.8 kg); {bm_note}")


def _segment_inertia(params: SegmentParameters, seg: str, m: float) -> np.ndarray:
    L = params.value(seg, "length")
    r = [params.value(seg, f"radius_gyration_{a}") for a in ("sagittal", "transverse", "longitudinal")]
    return m * np.diag([(ri * L) ** 2 for ri in r])


def upper_body_parts(params: SegmentParameters, geom: ThoraxGeometry, bm: float, bm_note: str) -> list[MassPart]:
    """The parts of COM_UB: T1–T12 slices, head + neck, left and right upper arm, forearm, hand."""
    parts = [trunk_slice(params, lv, geom.vertebral_centroids[i], bm, bm_note) for i, lv in enumerate(THORACIC)]
    ez = np.array([0.0, 0.0, 1.0])
    Lh, fh = params.value("head", "length"), params.value("head", "com_percent_from_origin")
    mh = params.value("head", "mass_percent_bm") * bm
    c_head = np.array([geom.vertebral_centroids[0][0], 0.0, geom.cervicale[2] + (1.0 - fh) * Lh])
    parts.append(MassPart("head", mh, c_head, _segment_inertia(params, "head", mh),
                          "de Leva 1996 head VERT-CERV (mass % BM, CM, radii); COM at the de Leva CM height above "
                          "the estimated cervicale, on the vertical through the T1 vertebral-body centroid "
                          f"(placement not sourced); {bm_note}"))
    for side, sjc in (("l", geom.shoulder_l), ("r", geom.shoulder_r)):
        top = np.asarray(sjc, float)
        for seg in ARM_SEGMENTS:
            L, f = params.value(seg, "length"), params.value(seg, "com_percent_from_origin")
            m = params.value(seg, "mass_percent_bm") * bm
            parts.append(MassPart(f"{seg}_{side}", m, top - f * L * ez, _segment_inertia(params, seg, m),
                                  f"de Leva 1996 {seg} (mass % BM, CM, radii, reference-male length); arm hanging "
                                  f"vertically from the humeral-head centre (placement not sourced); {bm_note}"))
            top = top - L * ez
    return parts


# --------------------------------------------------------------------------------------------- poses
def _rel_pose(R_ref: np.ndarray):
    """Body rotation relative to its reference orientation (table frames are world-aligned at the reference)."""
    return lambda R: R @ R_ref.T


def ap_pose_function(i_pelvis: int, i_thorax: int, origin_pelvis: np.ndarray, coefficients: APCoefficients,
                     chain: APChainGeometry):
    """(R_WB, p_WB) -> AP body pose: thorax-vs-pelvis angles (:func:`trunk_angles`) -> Eq. 2 ->
    the chain's AP pose (global at the reference), carried with the pelvis (S1) frame."""
    R_ap0, p_ap0 = chain_poses(np.zeros(5), chain)["ap"]
    R_ap0 = np.asarray(R_ap0)
    o_p = np.asarray(origin_pelvis, float)

    def pose(R_WB, p_WB):
        Rp, pp = R_WB[i_pelvis], p_WB[i_pelvis]
        alpha = trunk_angles(Rp.T @ R_WB[i_thorax])
        R_ap, p_ap = chain_poses(joint_coordinates(alpha, coefficients), chain)["ap"]
        return Rp @ np.asarray(R_ap) @ R_ap0.T, pp + Rp @ (np.asarray(p_ap) - o_p)
    return pose, np.asarray(p_ap0, float)


def _T(R, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def lumbar_wrap_pose_function(idx: Mapping[str, int], origins: Mapping[str, np.ndarray], geom: LumbarWrapGeometry):
    """(R_WB, p_WB) -> lumbar wrapping body pose via :func:`sim.bodies.lumbar_wrap.wrap_state`. The chain's
    geometry is global at the reference, so the "S1 frame" passed is the world frame carried by S1."""
    o_s1 = np.asarray(origins["S1"], float)
    reference = {"S1": np.eye(4), **{k: _T(np.eye(3), origins[k]) for k in ("L1", "L2", "L4")}}

    def pose(R_WB, p_WB):
        Rs = R_WB[idx["S1"]]
        T_s1 = _T(Rs, p_WB[idx["S1"]] - Rs @ o_s1)
        cur = {"S1": T_s1, **{k: _T(R_WB[idx[k]], p_WB[idx[k]]) for k in ("L1", "L2", "L4")}}
        T = T_s1 @ wrap_state(cur, reference, geom).pose
        return T[:3, :3] @ geom.body_rotation.T, T[:3, 3]
    return pose


def _ellipsoid_inertia(m: float, semi_axes) -> np.ndarray:
    a, b, c = semi_axes
    return m / 5.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


# --------------------------------------------------------------------------------------------- table
@dataclass(frozen=True, eq=False)
class ActiveBodyTable:
    """The body rows, the row sources (name -> text), the COM_UB parts and the body mass used."""

    bodies: tuple[Body, ...]
    sources: Mapping[str, str]
    upper_body_parts: tuple[MassPart, ...]
    body_mass_kg: float
    body_mass_source: str
    gravity: np.ndarray


def active_body_table(passive_rows: Sequence[Body], params: SegmentParameters, geom: ThoraxGeometry,
                      auxiliary: AuxiliaryBodySet, coefficients: APCoefficients,
                      options: ActiveBodyOptions = ActiveBodyOptions(),
                      chain: APChainGeometry = APChainGeometry(),
                      wrap: LumbarWrapGeometry = LumbarWrapGeometry()) -> tuple[Body, ...]:
    """The body rows of the active model (see the module docstring); :func:`build_active_table` also
    returns the sources and the COM_UB parts."""
    return build_active_table(passive_rows, params, geom, auxiliary, coefficients, options, chain, wrap).bodies


def build_active_table(passive_rows: Sequence[Body], params: SegmentParameters, geom: ThoraxGeometry,
                       auxiliary: AuxiliaryBodySet, coefficients: APCoefficients,
                       options: ActiveBodyOptions = ActiveBodyOptions(),
                       chain: APChainGeometry = APChainGeometry(),
                       wrap: LumbarWrapGeometry = LumbarWrapGeometry()) -> ActiveBodyTable:
    passive = {b.name: b for b in passive_rows}
    for v in LUMBAR + ("S1",):
        if v not in passive:
            raise ValueError(f"passive body table lacks {v}")
    if passive["S1"].kind != "fixed":
        raise ValueError("S1 must be fixed")
    bm, bm_note = body_mass(params, options)
    rows, src = [], {}

    def add(b: Body, s: str):
        rows.append(b)
        src[b.name] = s

    # passive rows, lumbar mass properties replaced by the Pearsall slices (origins, kinds, damping kept)
    for b in passive_rows:
        if b.name in LUMBAR:
            part = trunk_slice(params, b.name, b.origin_ref, bm, bm_note)
            add(Body(b.name, b.kind, b.origin_ref, mass=part.mass, com_ref=part.com, inertia=part.inertia,
                     damping=b.damping, parent=b.parent), part.source + "; frame origin: passive model (vertebral-body COM)")
        elif b.name == "S1":
            add(b, "passive model S1 row (sacrum, bone mesh, density 1500 kg/m3); fixed")
        else:
            add(b, "passive model row")
    origin = {b.name: np.asarray(b.origin_ref, float) for b in rows}
    add(Body("pelvis", "welded", origin["S1"], parent="S1"),
        "pelvis rigidly connected to the sacrum (Remus et al. 2023, Sect. 2.1); fixed with S1, massless row")
    parts = upper_body_parts(params, geom, bm, bm_note)
    m_ub, c_ub, I_ub = lump(parts)
    c_ub[1] = 0.0 if abs(c_ub[1]) < 1e-12 else c_ub[1]
    add(Body("thorax", "welded", origin["L1"], mass=m_ub, com_ref=c_ub, inertia=I_ub, parent="L1"),
        "COM_UB (Remus et al. 2023, Sect. 2.1): Pearsall et al. 1996 T1-T12 slices + de Leva 1996 head/neck, "
        f"upper arms, forearms, hands lumped (parallel axis); {bm_note}; welded to L1")
    for side, sjc in (("l", geom.shoulder_l), ("r", geom.shoulder_r)):
        add(Body(f"humerus_{side}", "welded", np.asarray(sjc, float), parent="thorax"),
            "welded to the thorax; massless row: the arm's mass is part of COM_UB (thorax row)")
    for name in ("thoracic_wrap_l", "thoracic_wrap_r"):
        add(Body(name, "welded", np.asarray(auxiliary[name].translation_m, float), parent="thorax"),
            f"Remus et al. 2023 Table 1 ({auxiliary[name].source}); massless wrap surface welded to the thorax")
    idx = {b.name: i for i, b in enumerate(rows)}
    ap_pose, ap_origin = ap_pose_function(idx["pelvis"], idx["thorax"], origin["S1"], coefficients, chain)
    add(Body("abdominal_plate", "prescribed", ap_origin, pose=ap_pose),
        "Remus et al. 2023 Sect. 2.4, Table 3, Eq. 2: sacrum-UJ-HJ-CJ chain driven by the thorax angles "
        "relative to the pelvis; massless (kinematic)")
    m_min = min(r.mass for r in rows if r.name in LUMBAR)
    m_iap = options.ap_iap_mass_fraction * m_min
    add(Body("AP_IAP", "dynamic", ap_origin, mass=m_iap, com_ref=ap_origin,
             inertia=_ellipsoid_inertia(m_iap, chain.ap_semi_axes), parent=None),
        f"Remus et al. 2023 Sect. 2.5: dynamic quasi-massless plate at the AP pose; mass = "
        f"{options.ap_iap_mass_fraction:g} x the lightest lumbar body, solid-ellipsoid inertia of the Table 1 "
        "semi-axes (conditioning choice, not sourced)")
    lw_idx = {k: idx[k] for k in ("S1", "L1", "L2", "L4")}
    add(Body("lumbar_wrap", "prescribed", np.asarray(wrap.body_centre, float),
             pose=lumbar_wrap_pose_function(lw_idx, origin, wrap)),
        "Remus et al. 2023 Sect. 2.2, Table 1 row 2: hinge + slider from the sacrum driven by L1, L2, L4 "
        "(sim.bodies.lumbar_wrap); massless (kinematic)")
    return ActiveBodyTable(tuple(rows), src, tuple(parts), bm, bm_note, gravity_vector(options))


# --------------------------------------------------------------------------------------------- summary
def body_summary(bodies: Sequence[Body], sources: Mapping[str, str] | None = None) -> list[dict]:
    """One JSON-ready dict per body: name, kind, parent, mass_kg, com_m, inertia (kg m², about the COM,
    world axes at the reference), source."""
    out = []
    for b in bodies:
        com = np.asarray(b.origin_ref if b.com_ref is None else b.com_ref, float)
        I = np.zeros((3, 3)) if b.inertia is None else np.asarray(b.inertia, float)
        out.append({"name": b.name, "kind": b.kind, "parent": b.parent, "mass_kg": float(b.mass),
                    "com_m": [float(x) for x in com], "origin_m": [float(x) for x in np.asarray(b.origin_ref, float)],
                    "inertia_kg_m2": [[float(x) for x in row] for row in I],
                    "source": (sources or {}).get(b.name, "")})
    return out
