"""Auxiliary rigid bodies of Remus et al. (2023) Table 1, in the target (Visible Human) frame.

Four bodies: the abdominal plate (ellipsoid, attachment of the abdominal muscles), the lumbar
wrapping cylinder and the left/right thoracic wrapping ellipsoids. Facts live in
``data/auxiliary_bodies.csv`` (one row per body, each with a ``source``). Conventions:

* target axes: x anterior, y left, z superior (m);
* ellipsoid ``semi_axes_m`` along the body's local x, y, z;
* cylinder axis = local z (OpenSim ``WrapCylinder`` / ArtiSynth ``RigidCylinder`` convention), with
  ``radius_m`` and ``length_m``; for wrapping the cylinder is infinite (ArtiSynth ``RigidCylinder``);
* rotation: body-fixed (intrinsic) Euler angles in ``rotation_order`` (default ``XYZ``, i.e.
  R = Rx(a)·Ry(b)·Rz(c)), the convention of an OpenSim ``orientation`` property. The paper states
  only "NMSBuilder convention"; rows 1 and 2 have a single non-zero angle, so only rows 3–4 depend
  on this choice. Mirroring about y = 0 maps (a, b, c) to (−a, b, −c) for any order, which is what
  Table 1 rows 3–4 show.

A body's pose ``T`` maps local coordinates to target world: ``x_w = R x_l + t``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.core.geometry import elementary_rotation, read_only
from preprocessing.core.tables import Column, TableSchema, read_table

MIRROR_Y = np.diag([1.0, -1.0, 1.0])

GEOMETRIES = ("ellipsoid", "cylinder")


def body_fixed_rotation(angles_rad, order: str = "XYZ") -> np.ndarray:
    """Intrinsic rotation: R = R_order[0](a0) · R_order[1](a1) · R_order[2](a2).

    ``angles_rad`` are given in x, y, z order whatever ``order`` is (as in Table 1)."""
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"rotation order must be a permutation of XYZ, got {order!r}")
    by_axis = dict(zip("XYZ", np.asarray(angles_rad, float)))
    R = np.eye(3)
    for ax in order:
        R = R @ elementary_rotation(ax, by_axis[ax])
    return R


@dataclass(frozen=True, eq=False)
class AuxiliaryBody:
    """One auxiliary body of Table 1 (SI units, target frame)."""

    name: str
    table1_row: int
    geometry: str                 # "ellipsoid" | "cylinder"
    semi_axes_m: np.ndarray       # (3,) ellipsoid semi-axes (nan for a cylinder)
    radius_m: float               # cylinder radius (nan for an ellipsoid)
    length_m: float               # cylinder length (nan for an ellipsoid)
    translation_m: np.ndarray     # (3,)
    rotation_deg: np.ndarray      # (3,) about x, y, z
    rotation_order: str
    parent_body: str
    role: str
    source: str

    def __post_init__(self) -> None:
        if self.geometry not in GEOMETRIES:
            raise ValueError(f"{self.name}: geometry {self.geometry!r} not in {GEOMETRIES}")
        for k in ("semi_axes_m", "translation_m", "rotation_deg"):
            object.__setattr__(self, k, read_only(getattr(self, k)))
        if self.geometry == "ellipsoid" and not (np.all(np.isfinite(self.semi_axes_m)) and np.all(self.semi_axes_m > 0)):
            raise ValueError(f"{self.name}: ellipsoid needs 3 positive semi-axes")
        if self.geometry == "cylinder" and not (self.radius_m > 0 and self.length_m > 0):
            raise ValueError(f"{self.name}: cylinder needs positive radius and length")

    # --- pose --------------------------------------------------------------------------------
    @property
    def rotation(self) -> np.ndarray:
        return body_fixed_rotation(np.deg2rad(self.rotation_deg), self.rotation_order)

    @property
    def pose(self) -> np.ndarray:
        """4×4 homogeneous local → world transform."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation_m
        return T

    def to_local(self, points_w: np.ndarray) -> np.ndarray:
        return (np.asarray(points_w, float) - self.translation_m) @ self.rotation

    def to_world(self, points_l: np.ndarray) -> np.ndarray:
        return np.asarray(points_l, float) @ self.rotation.T + self.translation_m

    @property
    def axis_w(self) -> np.ndarray:
        """Cylinder axis (local z) in world axes."""
        return self.rotation[:, 2].copy()

    # --- geometry queries --------------------------------------------------------------------
    def implicit(self, points_w: np.ndarray) -> np.ndarray:
        """< 1 inside, = 1 on, > 1 outside: x²/a²+y²/b²+z²/c² (ellipsoid) or ρ²/r² (infinite cylinder)."""
        p = self.to_local(np.atleast_2d(points_w))
        if self.geometry == "ellipsoid":
            return np.sum((p / self.semi_axes_m) ** 2, axis=1)
        return (p[:, 0] ** 2 + p[:, 1] ** 2) / self.radius_m ** 2

    def contains(self, points_w: np.ndarray) -> np.ndarray:
        return self.implicit(points_w) < 1.0

    def polyline_penetration(self, points_w: np.ndarray, samples_per_segment: int = 200) -> float:
        """Fraction of a polyline's length that lies inside the surface (sampled; 0 = no contact)."""
        P = np.asarray(points_w, float)
        t = (np.arange(samples_per_segment) + 0.5) / samples_per_segment
        seg = P[1:] - P[:-1]
        lengths = np.linalg.norm(seg, axis=1)
        if lengths.sum() <= 0:
            return 0.0
        pts = (P[:-1, None, :] + t[None, :, None] * seg[:, None, :]).reshape(-1, 3)
        inside = self.contains(pts).reshape(len(seg), samples_per_segment)
        return float((inside.mean(axis=1) * lengths).sum() / lengths.sum())

    def surface_point(self, local_direction) -> np.ndarray:
        """World point on an ellipsoid surface along a local direction from the centre."""
        if self.geometry != "ellipsoid":
            raise ValueError("surface_point is defined for ellipsoids only")
        d = np.asarray(local_direction, float)
        s = 1.0 / np.sqrt(np.sum((d / self.semi_axes_m) ** 2))
        return self.to_world(d * s)

    def mirrored(self, name: str) -> "AuxiliaryBody":
        """Mirror image about the sagittal plane y = 0."""
        t = self.translation_m * np.array([1.0, -1.0, 1.0])
        r = self.rotation_deg * np.array([-1.0, 1.0, -1.0])
        return AuxiliaryBody(name, self.table1_row, self.geometry, self.semi_axes_m, self.radius_m, self.length_m,
                             t, r, self.rotation_order, self.parent_body, self.role, f"mirror of {self.name}")


@dataclass(frozen=True, eq=False)
class AuxiliaryBodySet:
    bodies: tuple[AuxiliaryBody, ...]
    source: str

    def __getitem__(self, name: str) -> AuxiliaryBody:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)

    def __iter__(self):
        return iter(self.bodies)

    def __len__(self) -> int:
        return len(self.bodies)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bodies)


#: Bound on a dimension or translation of an auxiliary body [m] (the model's size: the bodies of Table 1
#: measure at most 0.3 m and lie within 0.3 m of the world origin).
MAX_SIZE_M = 2.0

#: ``data/auxiliary_bodies.csv`` (Remus et al. 2023 Table 1 bodies). Dimensions are optional per geometry
#: (semi-axes for ellipsoids, radius and length for cylinders; checked by :class:`AuxiliaryBody`), > 0 and
#: <= 2 m; translations within +-2 m; angles within +-360 deg.
SCHEMA = TableSchema("auxiliary body table", (
    Column("name", unique=True),
    Column("table1_row", "int", min=1, unique=True),
    Column("geometry", choices=GEOMETRIES),
    *(Column(c, "float", min=0.0, min_open=True, max=MAX_SIZE_M, required=False, unit="m")
      for c in ("dim_x_m", "dim_y_m", "dim_z_m", "radius_m", "length_m")),
    *(Column(f"t{a}_m", "float", min=-MAX_SIZE_M, max=MAX_SIZE_M, unit="m") for a in "xyz"),
    *(Column(f"r{a}_deg", "float", min=-360.0, max=360.0, unit="deg") for a in "xyz"),
    Column("rotation_order", required=False), Column("parent_body"), Column("role", required=False),
    Column("source")))


def load_auxiliary_bodies(path: str | Path) -> AuxiliaryBodySet:
    """Read ``data/auxiliary_bodies.csv`` (:data:`SCHEMA`); every row must cite a source."""
    path = Path(path)
    out = []
    for i, row in read_table(path, SCHEMA):
        geom = row["geometry"]
        order = row["rotation_order"] or "XYZ"
        if sorted(order) != ["X", "Y", "Z"]:
            raise LSSInputError(path, f"rotation order {order!r}", line=i, location="column rotation_order",
                                expected="a permutation of XYZ (body-fixed axis order), or empty for XYZ")
        try:
            out.append(AuxiliaryBody(
                name=row["name"], table1_row=row["table1_row"], geometry=geom,
                semi_axes_m=[row["dim_x_m"], row["dim_y_m"], row["dim_z_m"]], radius_m=row["radius_m"],
                length_m=row["length_m"], translation_m=[row[f"t{a}_m"] for a in "xyz"],
                rotation_deg=[row[f"r{a}_deg"] for a in "xyz"],
                rotation_order=order, parent_body=row["parent_body"],
                role=row["role"], source=row["source"]))
        except ValueError as exc:
            raise LSSInputError(path, str(exc), line=i,
                                expected="three semi-axes for an ellipsoid, radius and length for a cylinder") from None
    return AuxiliaryBodySet(tuple(out), str(path))
