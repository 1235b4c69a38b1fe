"""Bone surfaces of both skeletons for landmarking and registration, in TGT axes (metres).

* target (Visible Human, ``vhp_lss/geometry/RB``): stored world = body-local coordinates.
  Whole vertebrae are the ``*_Schrumpfverpacken`` ("shrink-wrap") meshes, ``L?_body.obj`` hold only
  the vertebral bodies (as ``LSSBase.java`` uses them); ``Humerus_l.obj`` is inside-out (signed
  volume < 0, measured) and gets its winding flipped.
* reference (Christophy, ``christophy_lumbar/geometry``): vertices mapped to REF world by
  ``S·v + t`` (``LumbarSpineBaseDemo.java`` placements, the reference body table passed by the caller)
  and then by R into TGT axes. The two pelvis halves ``pelvis_rv``/``pelvis_lv`` are concatenated
  (the target pelvis is one body with both hip bones).

OBJ reading goes through :func:`load_oriented`: the project reader
:func:`preprocessing.core.meshes.read_obj` (vertices merged at 1e-9 m, inside-out winding fixed, polygon
faces such as the REF ``sacrum.obj`` quads fan-triangulated).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from preprocessing.core.meshes import read_obj
from preprocessing.muscles.reference_skeleton import ReferenceSkeleton, ref_to_tgt

log = logging.getLogger(__name__)

SKELETONS = ("reference", "target")
#: bones registered in this stage (thorax/abdomen: substitute built by the model completion)
REGISTERED_BONES = ("L1", "L2", "L3", "L4", "L5", "sacrum", "pelvis", "humerus_r", "humerus_l")
TARGET_FILES = {
    **{f"L{k}": (f"RB/L{k}_Schrumpfverpacken.obj",) for k in range(1, 6)},
    "sacrum": ("RB/S1_Schrumpfverpacken.obj",),
    "pelvis": ("RB/Pelvis.obj",),
    "humerus_r": ("RB/Humerus_r.obj",),
    "humerus_l": ("RB/Humerus_l.obj",),
}


def load_oriented(path: str | Path) -> tuple[trimesh.Trimesh, bool]:
    """(mesh, winding_was_flipped) via the project OBJ reader (polygons fan-triangulated)."""
    tm = read_obj(path, merge_tol=1e-9, allow_polygons=True)
    return tm.to_trimesh(), bool(tm.inside_out)


def load_obj(path: str | Path) -> trimesh.Trimesh:
    """An OBJ as ``trimesh.Trimesh`` with the winding as stored (project reader, vertices merged at
    1e-9 m, polygons fan-triangulated); raises LSSInputError naming file and line."""
    tm = read_obj(path, merge_tol=1e-9, allow_polygons=True)
    return trimesh.Trimesh(vertices=tm.vertices.copy(), faces=tm.faces.copy(), process=False)


@dataclass(frozen=True, eq=False)
class Bone:
    """One bone surface of one skeleton, TGT axes, metres."""

    skeleton: str
    name: str
    mesh: trimesh.Trimesh
    sources: tuple[str, ...]
    flipped: bool = False

    @property
    def mean_edge_m(self) -> float:
        return float(self.mesh.edges_unique_length.mean())


def _orient(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, bool]:
    if mesh.is_watertight and mesh.volume < 0:
        mesh = mesh.copy()
        mesh.invert()
        return mesh, True
    return mesh, False


def target_bone(vhp_geometry: str | Path, name: str) -> Bone:
    files = [Path(vhp_geometry) / f for f in TARGET_FILES[name]]
    mesh, flipped = load_oriented(files[0])
    return Bone("target", name, mesh, tuple(str(f) for f in files), flipped)


def reference_bone(christophy_geometry: str | Path, name: str, skeleton: ReferenceSkeleton) -> Bone:
    """One reference bone placed by the reference body table ``skeleton`` (``load_reference_bodies``)."""
    body = skeleton[name]
    parts, files = [], []
    for m in body.meshes:
        f = Path(christophy_geometry) / m
        mesh, _ = load_oriented(f)
        parts.append(trimesh.Trimesh(ref_to_tgt(body.mesh_to_world(mesh.vertices)), mesh.faces, process=False))
        files.append(str(f))
    mesh = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
    mesh, flipped = _orient(mesh)
    return Bone("reference", name, mesh, tuple(files), flipped)


def load_bones(skeleton: str, root: str | Path, reference_bodies: ReferenceSkeleton | None = None,
               names=REGISTERED_BONES) -> dict[str, Bone]:
    """All bones of one skeleton; ``root`` is the skeleton's geometry folder; ``reference_bodies`` (the
    reference body table, :func:`~preprocessing.muscles.reference_skeleton.load_reference_bodies`) places
    the reference bones and is required for ``skeleton="reference"``."""
    if skeleton == "target":
        return {n: target_bone(root, n) for n in names}
    if skeleton == "reference":
        if reference_bodies is None:
            raise ValueError("the reference bones need the reference body table (reference_bodies)")
        return {n: reference_bone(root, n, reference_bodies) for n in names}
    raise ValueError(f"skeleton must be one of {SKELETONS}")
