"""Figure-1-style views of what was imported: the target (Visible Human) skeleton with its FE discs
and the reference (Christophy 2012) skeleton placed in its world frame and turned into target axes.

Views as in Remus et al. (2023) Figure 1: (A) right lateral, (B) right front, (C) left rear. Rendering is
a plain painter's-algorithm projection with Lambert shading (matplotlib only), so it runs headless.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

from preprocessing.core.fileio import save_figure  # noqa: E402
from preprocessing.muscles.reference_skeleton import ReferenceSkeleton, ref_to_tgt  # noqa: E402
from preprocessing.registration.bones import load_oriented  # noqa: E402


@dataclass(frozen=True)
class View:
    name: str
    azimuth_deg: float   # camera direction in the x-y plane, 0 = from anterior (+x), 90 = from the left (+y)
    elevation_deg: float = 0.0


# Target axes: x anterior, y left, z up. Camera *position* directions.
FIGURE1_VIEWS = (View("A right lateral", -90.0), View("B right front", -45.0, 10.0), View("C left rear", 135.0, 10.0))


@dataclass(frozen=True)
class Surface:
    vertices: np.ndarray  # (n,3) m
    faces: np.ndarray     # (m,3)
    color: tuple[float, float, float]
    label: str


def hex_boundary_faces(conn: np.ndarray) -> np.ndarray:
    """Boundary quads of a hex8 mesh (faces used by exactly one element), split into triangles."""
    local = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    quads = conn[:, local].reshape(-1, 4)
    key = np.sort(quads, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    outer = quads[counts[inv.ravel()] == 1]
    return np.concatenate([outer[:, [0, 1, 2]], outer[:, [0, 2, 3]]])


def _camera(view: View) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    az, el = np.radians(view.azimuth_deg), np.radians(view.elevation_deg)
    d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])  # towards the camera
    up0 = np.array([0.0, 0.0, 1.0])
    right = np.cross(up0, d)
    right /= np.linalg.norm(right)
    up = np.cross(d, right)
    return d, right, up


def render(ax, surfaces: Sequence[Surface], view: View, max_faces: int = 400000) -> None:
    d, right, up = _camera(view)
    polys, colors, depth = [], [], []
    light = d + 0.5 * up
    light /= np.linalg.norm(light)
    for s in surfaces:
        tri = s.vertices[s.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nn = np.linalg.norm(n, axis=1, keepdims=True)
        n = n / np.where(nn > 0, nn, 1.0)
        shade = 0.25 + 0.75 * np.abs(n @ light)  # two-sided: inside-out meshes render too
        polys.append(np.stack([tri @ right, tri @ up], axis=-1))
        colors.append(np.clip(np.asarray(s.color)[None, :] * shade[:, None], 0, 1))
        depth.append(tri.mean(axis=1) @ d)
    if not polys:
        return
    P, C, D = np.concatenate(polys), np.concatenate(colors), np.concatenate(depth)
    if len(P) > max_faces:  # keep the figure light: deterministic subsample of faces
        keep = np.linspace(0, len(P) - 1, max_faces).astype(int)
        P, C, D = P[keep], C[keep], D[keep]
    order = np.argsort(D)  # far to near
    ax.add_collection(PolyCollection(P[order] * 1000.0, facecolors=C[order], edgecolors="none"))
    lo, hi = P.reshape(-1, 2).min(0) * 1000.0, P.reshape(-1, 2).max(0) * 1000.0
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(view.name, fontsize=9)


def target_surfaces(passive) -> list[Surface]:
    """Surfaces of the imported passive model (``preprocessing.passive.passive_model.PassiveSpineData``)."""
    bone = (0.89, 0.85, 0.74)
    out = [Surface(v.whole.vertices, v.whole.faces, bone, f"{name} vertebra") for name, v in passive.vertebrae.items()]
    out.append(Surface(passive.pelvis.vertices, passive.pelvis.faces, (0.80, 0.78, 0.70), "pelvis"))
    for side, h in passive.humeri.items():
        out.append(Surface(h.vertices, h.faces, (0.80, 0.78, 0.70), f"humerus {side}"))
    for disc in passive.discs:
        out.append(Surface(disc.coords, hex_boundary_faces(disc.conn), (0.35, 0.55, 0.85), f"disc {disc.level}"))
    return out


def reference_surfaces(christophy_geometry: Path, skeleton: ReferenceSkeleton) -> list[Surface]:
    """Christophy skeleton meshes placed in the REF world (segment translation of the ArtiSynth
    ``LumbarSpine`` model, ``data/christophy_reference_bodies.csv``) and expressed in target axes."""
    out = []
    for b in skeleton.bodies:
        for mesh_name in b.meshes:
            path = Path(christophy_geometry) / mesh_name
            if not path.is_file():
                continue
            m, _ = load_oriented(path)
            color = (0.72, 0.80, 0.68) if b.body != "abdomen" else (0.85, 0.7, 0.7)
            if b.body == "abdomen":
                continue  # the reference abdomen is a kinematic helper body, not bone
            out.append(Surface(ref_to_tgt(b.mesh_to_world(np.asarray(m.vertices))), np.asarray(m.faces), color,
                               f"REF {b.body}"))
    return out


def write_skeleton_views(output: str | Path, target: Sequence[Surface], reference: Sequence[Surface],
                         dpi: int = 150) -> Path:
    fig, axes = plt.subplots(2, 3, figsize=(11, 9))
    for j, view in enumerate(FIGURE1_VIEWS):
        render(axes[0, j], target, view)
        render(axes[1, j], reference, view)
    axes[0, 0].set_ylabel("target: Visible Human LSS + FE discs [mm]", fontsize=8)
    axes[1, 0].set_ylabel("reference: Christophy 2012 (target axes) [mm]", fontsize=8)
    fig.suptitle("Imported skeletons (views of Remus et al. 2023, Fig. 1)", fontsize=11)
    fig.tight_layout()
    save_figure(fig, output, dpi=dpi)
    return Path(output)
