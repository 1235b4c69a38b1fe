"""Reference (Christophy 2012 / ArtiSynth port) body placements and the REF → TGT axis change.

Facts come from the reference body table ``christophy_reference_bodies.csv`` of the project data (its
path is always passed by the caller; one row per muscle-file segment, each
with a ``source`` naming the Java file of the ArtiSynth port amir-abdi/artisynth-rl). Rules
(``LumbarSpineBaseDemo.java``: meshes are scaled in body coordinates, then translated; checked by
the median distance of the muscle points to their own segment's mesh, 0.3–1.0 mm for the lumbar,
torso, pelvis and right-humerus points; the L4 points are tested):

* mesh vertex in REF world: ``w = S_body · v + t_body`` (S = per-axis mesh scale),
* muscle point in REF world: ``w = p + t_segment`` (no scale: the muscle data is already in the
  scaled space).

Axis change: REF axes (OpenSim: x anterior, y superior, z right) → TGT axes (x anterior,
y left, z superior) by the proper rotation ``R = [[1,0,0],[0,0,-1],[0,1,0]]``:
``(x, y, z)_tgt = (x, -z, y)_ref``. Diagonal inertias permute as ``(Jxx, Jzz, Jyy)``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.core.tables import Column, TableSchema, read_table
from preprocessing.muscles.muscle_set import REFERENCE_TO_PROJECT_BODY, MuscleSet

R_REF_TO_TGT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
R_REF_TO_TGT.setflags(write=False)

_COLUMNS = ("segment", "body", "artisynth_body", "meshes", "mesh_scale_x", "mesh_scale_y", "mesh_scale_z",
            "tx_m", "ty_m", "tz_m", "mass_kg", "density_kg_m3", "com_x_m", "com_y_m", "com_z_m",
            "jxx_kg_m2", "jyy_kg_m2", "jzz_kg_m2", "dynamics", "notes", "source")


def _float(name: str, lo: float, hi: float, unit: str, required: bool = False, lo_open: bool = False) -> Column:
    return Column(name, "float", min=lo, max=hi, min_open=lo_open, required=required, unit=unit)


#: The table's schema. Ranges: mesh scales 0 < s <= 10 (the port scales by 0.87 and 1.0); translations,
#: COMs within the model's size (|x| <= 2 m); masses 0 < m <= 200 kg (torso 18.6 kg); densities 0 < rho
#: <= 1e5 kg/m^3 (the table holds up to 33686 kg/m^3, set by the port to give its masses on thin meshes);
#: principal inertias 0 <= J <= 100 kg m^2. Empty mass/COM/inertia/density cells mean
#: "derived by ArtiSynth from the mesh" (read as NaN); a written nan/inf is an error.
SCHEMA = TableSchema("reference body table", (
    Column("segment", unique=True), Column("body", unique=True), Column("artisynth_body"),
    Column("meshes", required=False),
    *(_float(f"mesh_scale_{a}", 0.0, 10.0, "", required=True, lo_open=True) for a in "xyz"),
    *(_float(f"t{a}_m", -2.0, 2.0, "m", required=True) for a in "xyz"),
    _float("mass_kg", 0.0, 200.0, "kg", lo_open=True), _float("density_kg_m3", 0.0, 1e5, "kg/m^3", lo_open=True),
    *(_float(f"com_{a}_m", -2.0, 2.0, "m") for a in "xyz"),
    *(_float(f"j{a}{a}_kg_m2", 0.0, 100.0, "kg m^2") for a in "xyz"),
    Column("dynamics", required=False), Column("notes", required=False), Column("source")))


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ReferenceBody:
    """One REF segment: placement (translation only, no rotation), mesh scale, mass data (REF axes)."""

    segment: str              # name in ChristophyMuscle.txt
    body: str                 # project body name
    artisynth_body: str
    meshes: tuple[str, ...]   # OBJ file names under christophy_lumbar/geometry
    mesh_scale: np.ndarray    # (3,) per-axis scale applied to mesh vertices in body coordinates
    translation_m: np.ndarray  # (3,) world translation, REF axes
    mass_kg: float            # nan where ArtiSynth derives it from the mesh and a density
    density_kg_m3: float      # nan where a mass is given or the default density applies
    com_m: np.ndarray         # (3,) body frame, nan if from mesh
    inertia_diag_kg_m2: np.ndarray  # (3,) Jxx, Jyy, Jzz (REF axes), nan if from mesh
    dynamics: str
    notes: str
    source: str

    def mesh_to_world(self, vertices: np.ndarray) -> np.ndarray:
        """REF mesh vertices (body coordinates) → REF world: ``S · v + t``."""
        return np.asarray(vertices, float) * self.mesh_scale + self.translation_m

    def point_to_world(self, points: np.ndarray) -> np.ndarray:
        """Muscle points (segment frame) → REF world: translation only (the points are already scaled)."""
        return np.asarray(points, float) + self.translation_m

    def inertia_diag_tgt(self) -> np.ndarray:
        return inertia_ref_to_tgt(self.inertia_diag_kg_m2)

    def com_tgt(self) -> np.ndarray:
        return ref_to_tgt(self.com_m)


@dataclass(frozen=True, eq=False)
class ReferenceSkeleton:
    bodies: tuple[ReferenceBody, ...]
    source: str

    def by_segment(self, segment: str) -> ReferenceBody:
        for b in self.bodies:
            if b.segment == segment:
                return b
        raise KeyError(segment)

    def __getitem__(self, body: str) -> ReferenceBody:
        """Look up by project body name (``L1``, ``thorax``, ...) or by REF segment name."""
        for b in self.bodies:
            if b.body == body or b.segment == body:
                return b
        raise KeyError(body)

    @property
    def translations(self) -> Mapping[str, np.ndarray]:
        return {b.body: b.translation_m for b in self.bodies}

    def mesh_paths(self, body: str, geometry_root: str | Path) -> tuple[Path, ...]:
        return tuple(Path(geometry_root) / m for m in self[body].meshes)


def load_reference_bodies(path: str | Path) -> ReferenceSkeleton:
    """Read the REF body table (the project's ``christophy_reference_bodies.csv``, path given by the caller);
    every row must name a known segment and cite a source."""
    path = Path(path)
    bodies = []
    for i, row in read_table(path, SCHEMA):
        seg = row["segment"]
        if REFERENCE_TO_PROJECT_BODY.get(seg) != row["body"]:
            raise LSSInputError(path, f"segment {seg!r} / body {row['body']!r}", line=i, location="column body",
                                expected=f"a pair of {dict(REFERENCE_TO_PROJECT_BODY)}")
        bodies.append(ReferenceBody(
            segment=seg, body=row["body"], artisynth_body=row["artisynth_body"],
            meshes=tuple(m.strip() for m in row["meshes"].split(";") if m.strip()),
            mesh_scale=_ro([row[f"mesh_scale_{a}"] for a in "xyz"]), translation_m=_ro([row[f"t{a}_m"] for a in "xyz"]),
            mass_kg=row["mass_kg"], density_kg_m3=row["density_kg_m3"],
            com_m=_ro([row[f"com_{a}_m"] for a in "xyz"]),
            inertia_diag_kg_m2=_ro([row[f"j{a}{a}_kg_m2"] for a in "xyz"]),
            dynamics=row["dynamics"], notes=row["notes"], source=row["source"]))
    missing = set(REFERENCE_TO_PROJECT_BODY) - {b.segment for b in bodies}
    if missing:
        raise LSSInputError(path, f"segments missing: {sorted(missing)}", expected="one row per segment")
    return ReferenceSkeleton(tuple(bodies), str(path))


# --- axis change -------------------------------------------------------------------------------

def ref_to_tgt(points: np.ndarray) -> np.ndarray:
    """REF axes → TGT axes, vectorised over (..., 3): (x, y, z) → (x, -z, y)."""
    return np.asarray(points, float) @ R_REF_TO_TGT.T


def tgt_to_ref(points: np.ndarray) -> np.ndarray:
    """Inverse of :func:`ref_to_tgt`."""
    return np.asarray(points, float) @ R_REF_TO_TGT


def inertia_ref_to_tgt(diag: np.ndarray) -> np.ndarray:
    """Diagonal inertia (Jxx, Jyy, Jzz)_ref → (Jxx, Jzz, Jyy) in TGT axes."""
    d = np.asarray(diag, float)
    return _ro(np.abs(np.diag(R_REF_TO_TGT @ np.diag(d) @ R_REF_TO_TGT.T)))


def muscles_to_reference_world(muscles: MuscleSet, skeleton: ReferenceSkeleton) -> MuscleSet:
    """Segment-frame points → REF world (translation per segment of ``skeleton``)."""
    if muscles.frame != "reference_segment":
        raise ValueError(f"expected frame reference_segment, got {muscles.frame}")
    return muscles.transformed(lambda body, xyz: skeleton[body].point_to_world(xyz), "reference_world",
                               note="segment -> reference world: p + t_segment (LumbarSpineBaseDemo.java placements)")


def muscles_to_tgt_axes(muscles: MuscleSet) -> MuscleSet:
    """REF world → REF world expressed in TGT axes (``R_REF_TO_TGT``; no registration)."""
    if muscles.frame != "reference_world":
        raise ValueError(f"expected frame reference_world, got {muscles.frame}")
    return muscles.transformed(lambda body, xyz: ref_to_tgt(xyz), "reference_tgt_axes",
                               note="reference world -> TGT axes: x_tgt = R x_ref, R=[[1,0,0],[0,0,-1],[0,1,0]]")


def reference_mesh_world_tgt(skeleton: ReferenceSkeleton, body: str, vertices_by_mesh: Mapping[str, np.ndarray]
                             ) -> dict[str, np.ndarray]:
    """Map each mesh of a REF body from body coordinates to REF world and then TGT axes."""
    b = skeleton[body]
    return {m: ref_to_tgt(b.mesh_to_world(v)) for m, v in vertices_by_mesh.items()}


def with_translation(body: ReferenceBody, translation_m) -> ReferenceBody:
    """A new body with a different translation (for sensitivity studies)."""
    return replace(body, translation_m=_ro(translation_m))
