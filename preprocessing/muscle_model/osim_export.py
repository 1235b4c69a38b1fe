"""OpenSim 4 model file (``.osim``) of the completed muscle model at the neutral pose.

Content:

* bodies with mass properties (:func:`body_masses_for_export`; all body frames coincide with the target world frame, as in the
  target model where body-local = world). The mass properties are *data* passed to :func:`build_osim_tree`:
  the active model's values (lumped thorax COM_UB, trunk-slice lumbar bodies) enter as rows of its body
  summary through :func:`body_masses_from_rows` (written by the active-model stage; this layer never imports
  the simulation code); the passive spine joints are exported as ``WeldJoint``s
  at the neutral pose (ground–sacrum, sacrum–pelvis, sacrum–L5–…–L1–thorax, thorax–humeri), and the
  auxiliary bodies (abdominal plate, lumbar wrapping body) are welded to the sacrum;
* wrap surfaces as ``WrapEllipsoid`` / ``WrapCylinder`` on their bodies (Table 1 pose; the rotation
  is written as OpenSim's body-fixed x-y-z angles);
* every fascicle as a ``Millard2012EquilibriumMuscle`` (rigid tendon, as the paper's
  Millard2012AxialMuscle) with its path points and ``PathWrap``s.

The file is written with :mod:`xml.etree.ElementTree` (no OpenSim needed); the optional test
``tests/test_muscle_opensim.py`` loads it with the OpenSim Python package.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from preprocessing.core.meshes import mass_properties as mesh_mass_properties
from preprocessing.passive.passive_model import BONE_DENSITY_KG_M3
from preprocessing.muscle_model.auxiliary_bodies import AuxiliaryBodySet
from preprocessing.core.fileio import atomic_path
from preprocessing.muscles.muscle_set import MuscleSet
from preprocessing.muscle_model.musculotendon import MusculotendonParameters

OSIM_VERSION = "40000"
#: parent of each exported body (WeldJoint), in build order
DEFAULT_TREE: tuple[tuple[str, str], ...] = (
    ("sacrum", "ground"), ("pelvis", "sacrum"), ("L5", "sacrum"), ("L4", "L5"), ("L3", "L4"), ("L2", "L3"),
    ("L1", "L2"), ("thorax", "L1"), ("humerus_r", "thorax"), ("humerus_l", "thorax"),
    ("abdominal_plate", "sacrum"), ("lumbar_wrapping_body", "sacrum"))
#: auxiliary body (data/auxiliary_bodies.csv name) → exported body carrying its wrap object
WRAP_HOST = {"thoracic_wrap_r": "thorax", "thoracic_wrap_l": "thorax", "lumbar_wrap": "lumbar_wrapping_body"}


@dataclass(frozen=True)
class BodyMass:
    """Mass properties of one body (target axes): mass kg, COM m, principal inertia about the COM kg·m²."""

    name: str
    mass_kg: float
    com_m: tuple[float, float, float]
    inertia_kg_m2: tuple[float, float, float, float, float, float]  # Ixx Iyy Izz Ixy Ixz Iyz
    source: str


def _v(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib) -> ET.Element:
    e = ET.SubElement(parent, tag, attrib)
    if text is not None:
        e.text = text
    return e


def _weld(parent_set: ET.Element, child: str, parent: str) -> None:
    j = _sub(parent_set, "WeldJoint", name=f"{child}_to_{parent}")
    _sub(j, "socket_parent_frame", f"{parent}_offset")
    _sub(j, "socket_child_frame", f"{child}_offset")
    frames = _sub(j, "frames")
    for frame, path in ((f"{parent}_offset", "/ground" if parent == "ground" else f"/bodyset/{parent}"),
                        (f"{child}_offset", f"/bodyset/{child}")):
        f = _sub(frames, "PhysicalOffsetFrame", name=frame)
        _sub(f, "socket_parent", path)
        _sub(f, "translation", "0 0 0")
        _sub(f, "orientation", "0 0 0")


def build_osim_tree(muscles: MuscleSet, params: Sequence[MusculotendonParameters], aux: AuxiliaryBodySet,
                    masses: Mapping[str, BodyMass], model_name: str = "lss_muscles",
                    tree: Sequence[tuple[str, str]] = DEFAULT_TREE) -> ET.ElementTree:
    by = {p.fascicle: p for p in params}
    used = {p.body for f in muscles for p in f.points}
    bodies = [c for c, _ in tree]
    unknown = sorted(used - set(bodies))
    if unknown:
        raise ValueError(f"path points on bodies without a joint in the export tree: {unknown}")
    root = ET.Element("OpenSimDocument", Version=OSIM_VERSION)
    model = _sub(root, "Model", name=model_name)
    _sub(model, "credits", "lss-hybrid (rebuild of Remus et al. 2023); generated file")
    _sub(model, "length_units", "meters")
    _sub(model, "force_units", "N")
    _sub(model, "gravity", "0 0 -9.8066500000000008")
    _sub(model, "Ground", name="ground")
    bodyset = _sub(_sub(model, "BodySet", name="bodyset"), "objects")
    wraps_by_host: dict[str, list] = {}
    for a in aux:
        host = WRAP_HOST.get(a.name)
        if host is not None:
            wraps_by_host.setdefault(host, []).append(a)
    for name in bodies:
        b = _sub(bodyset, "Body", name=name)
        if name in wraps_by_host:
            objs = _sub(_sub(b, "WrapObjectSet", name="wrapobjectset"), "objects")
            for a in wraps_by_host[name]:
                xyz = Rotation.from_matrix(a.rotation).as_euler("XYZ")
                tag = "WrapEllipsoid" if a.geometry == "ellipsoid" else "WrapCylinder"
                w = _sub(objs, tag, name=a.name)
                _sub(w, "xyz_body_rotation", _v(xyz))
                _sub(w, "translation", _v(a.translation_m))
                _sub(w, "quadrant", "all")
                if a.geometry == "ellipsoid":
                    _sub(w, "dimensions", _v(a.semi_axes_m))
                else:
                    _sub(w, "radius", repr(float(a.radius_m)))
                    _sub(w, "length", repr(float(a.length_m)))
        m = masses.get(name)
        if m is None:
            mass, com, inertia = 0.0, (0.0, 0.0, 0.0), (0.0,) * 6
        else:
            mass, com, inertia = m.mass_kg, m.com_m, m.inertia_kg_m2
        _sub(b, "mass", repr(float(mass)))
        _sub(b, "mass_center", _v(com))
        _sub(b, "inertia", _v(inertia))
    joints = _sub(_sub(model, "JointSet", name="jointset"), "objects")
    for child, parent in tree:
        _weld(joints, child, parent)
    forces = _sub(_sub(model, "ForceSet", name="forceset"), "objects")
    for f in muscles:
        p = by[f.name]
        mus = _sub(forces, "Millard2012EquilibriumMuscle", name=f.name)
        gp = _sub(mus, "GeometryPath", name="path")
        pts = _sub(_sub(gp, "PathPointSet"), "objects")
        for i, pt in enumerate(f.points):
            e = _sub(pts, "PathPoint", name=f"{f.name}-P{i + 1}")
            _sub(e, "socket_parent_frame", f"/bodyset/{pt.body}")
            _sub(e, "location", _v(pt.position_m))
        if f.wrap:
            wset = _sub(_sub(gp, "PathWrapSet"), "objects")
            for k, w in enumerate(f.wrap):
                e = _sub(wset, "PathWrap", name=f"{f.name}-wrap{k + 1}")
                _sub(e, "wrap_object", w.name)
                _sub(e, "method", "hybrid")
                _sub(e, "range", f"{w.range_i} {w.range_j}")
        _sub(mus, "max_isometric_force", repr(float(p.max_isometric_force_N)))
        _sub(mus, "optimal_fiber_length", repr(float(p.optimal_fibre_length_m)))
        _sub(mus, "tendon_slack_length", repr(float(p.tendon_slack_length_m)))
        _sub(mus, "pennation_angle_at_optimal", repr(float(p.pennation_rad)))
        _sub(mus, "ignore_tendon_compliance", "true")
    ET.indent(root, space="\t")
    return ET.ElementTree(root)


def write_osim(path: str | Path, *args, **kwargs) -> None:
    tree = build_osim_tree(*args, **kwargs)
    with atomic_path(path) as tmp:
        tree.write(tmp, encoding="UTF-8", xml_declaration=True)


MESH_MASS_BODIES = ("L1", "L2", "L3", "L4", "L5", "sacrum")


def body_masses_for_export(target_meshes: Mapping, skeleton, thorax_com_m: np.ndarray) -> dict[str, BodyMass]:
    """Mass properties for the export (target axes, about the COM).

    * L1–L5, sacrum: closed target meshes with bone density 1500 kg/m³, as the passive model
      (``LSSBase.java``); full inertia tensor from the mesh (``trimesh``).
    * thorax: **placeholder** — mass and principal inertia of the REF torso (reference subject,
      axes converted), COM = REF torso COM through the substitute-thorax transform, set to y = 0
      (the 8-DOF fit has a 1.2° axial rotation from the asymmetric REF humeral heads); the paper's
      upper-body parameters (Vette et al. 2011, Supplementary S1) are not available.
    * pelvis, humeri, auxiliary bodies: massless (welded; the pelvis is fixed in the paper and the
      humeri belong to the lumped thorax).
    """
    out = {}
    for name in MESH_MASS_BODIES:
        if not target_meshes[name].is_watertight:
            raise ValueError(f"{name}: target mesh not closed, no mass properties")
        mass, com_m, I = mesh_mass_properties(target_meshes[name], BONE_DENSITY_KG_M3)
        out[name] = BodyMass(name, mass, tuple(map(float, com_m)),
                             (float(I[0, 0]), float(I[1, 1]), float(I[2, 2]), float(I[0, 1]), float(I[0, 2]),
                              float(I[1, 2])),
                             "target mesh, density 1500 kg/m3 (LSSBase.java, as the passive model)")
    th = skeleton["thorax"]
    J = th.inertia_diag_tgt()
    com = np.asarray(thorax_com_m, float) * [1.0, 0.0, 1.0]   # the model is symmetric (Remus et al. 2023, §2.1): y = 0
    out["thorax"] = BodyMass("thorax", float(th.mass_kg), tuple(map(float, com)),
                             (*map(float, J), 0.0, 0.0, 0.0),
                             "placeholder: REF torso mass/inertia (reference subject, ArtiSynth LumbarSpineBaseDemo.makeThorax); "
                             "COM through the substitute-thorax transform, projected on y = 0")
    return out


#: body-table names of the active model -> exported body names
ACTIVE_BODY_NAMES = {"S1": "sacrum", "lumbar_wrap": "lumbar_wrapping_body"}


def body_masses_from_rows(rows, names: Mapping[str, str] = ACTIVE_BODY_NAMES,
                          only: Sequence[str] | None = None) -> dict[str, BodyMass]:
    """Mass properties given as data (no import of the simulation layer): one mapping per body with
    ``name, mass_kg, com_m (3,), inertia_kg_m2 (3x3 about the COM, world axes), source`` - the row format of
    the active model's body summary (written by the active-model stage). Body names are mapped to the
    exported names (``names``); ``only``: keep these exported bodies (default all that the export knows)."""
    known = {c for c, _ in DEFAULT_TREE}
    keep = set(known if only is None else only)
    out = {}
    for r in rows:
        name = names.get(str(r["name"]), str(r["name"]))
        if name not in keep:
            continue
        I = np.asarray(r["inertia_kg_m2"], float).reshape(3, 3)
        if not np.allclose(I, I.T, atol=1e-12):
            raise ValueError(f"body {name}: inertia tensor not symmetric")
        out[name] = BodyMass(name, float(r["mass_kg"]), tuple(map(float, r["com_m"])),
                             (float(I[0, 0]), float(I[1, 1]), float(I[2, 2]), float(I[0, 1]), float(I[0, 2]),
                              float(I[1, 2])), str(r.get("source", "active model body table")))
    return out


def merge_body_masses(base: Mapping[str, BodyMass], override: Mapping[str, BodyMass]) -> dict[str, BodyMass]:
    """``base`` with the bodies of ``override`` replaced (e.g. the thorax of the active model)."""
    return {**dict(base), **dict(override)}


def body_mass_frame(masses: Mapping[str, BodyMass]) -> pd.DataFrame:
    """The body mass table (``body_mass_properties.csv``): one row per body, SI units."""
    rows = [{"body": m.name, "mass_kg": m.mass_kg, "com_x_m": m.com_m[0], "com_y_m": m.com_m[1], "com_z_m": m.com_m[2],
             **{f"i{k}_kg_m2": v for k, v in zip(("xx", "yy", "zz", "xy", "xz", "yz"), m.inertia_kg_m2)},
             "source": m.source} for m in masses.values()]
    return pd.DataFrame(rows)


def read_body_masses(path: str | Path) -> dict[str, BodyMass]:
    """Inverse of :func:`body_mass_frame` (read from the CSV)."""
    bm = pd.read_csv(path)
    return {str(r.body): BodyMass(str(r.body), float(r.mass_kg), (r.com_x_m, r.com_y_m, r.com_z_m),
                                  (r.ixx_kg_m2, r.iyy_kg_m2, r.izz_kg_m2, r.ixy_kg_m2, r.ixz_kg_m2, r.iyz_kg_m2),
                                  str(r.source))
            for r in bm.itertuples()}
