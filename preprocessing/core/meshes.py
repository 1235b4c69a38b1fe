"""Wavefront OBJ reader for the rigid and auxiliary triangle meshes (contract type :class:`TriMesh`).

The files of the VHP model (SpaceClaim exports) mix CRLF and LF line ends and use three face styles
(``f v//n`` with one normal per face, ``f v/t/n`` with one normal per vertex, plain ``f v``). The
reader parses them itself so that every defect is reported with file and line, keeps the stored
``vn`` normals (the extruded facets of ``LSSBase.java`` in RemusR9/artisynth_lumbosacralSpineModel
translate the facet surface along them), and uses trimesh only for the topology checks. Optionally
coincident vertices are merged: the auxiliary region meshes ``RB/auxGeometries/*.obj`` and the PD
meshes duplicate vertices along patch edges and are closed 2-manifolds only after merging
(measured on the files).

Coordinates in the files are metres already (``MyImportFunctions.java``: "Import Unit was [mm] NEU
[m]"); nothing is scaled.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from preprocessing.core.errors import MAX_COORDINATE_M, LSSInputError, SourceLine, check_coordinates, read_lines, read_text

log = logging.getLogger(__name__)

#: Keywords accepted (and, except v/vn/vt/f, ignored) in an OBJ file.
OBJ_KEYWORDS = frozenset({"v", "vn", "vt", "f", "g", "o", "s", "mtllib", "usemtl"})
#: Default tolerance for merging coincident vertices [m] (the duplicated vertices coincide exactly).
MERGE_TOL_M = 1e-9


@dataclass(frozen=True, eq=False)
class TriMesh:
    """A triangle mesh in world coordinates [m].

    ``face_normals_file`` holds the OBJ ``vn`` normal of each face where the file gives normals:
    the face's own normal for ``f v//n`` files (one ``vn`` per face), the normalised mean of the three
    corner normals for per-vertex-normal files. ``inside_out`` is True for a closed mesh whose
    winding encloses a negative volume; :meth:`to_trimesh` then returns it with the winding fixed.
    """

    name: str
    vertices: np.ndarray            # (n, 3) float64 [m]
    faces: np.ndarray               # (m, 3) int64, winding as stored in the file
    source: str                     # file path
    face_normals_file: np.ndarray | None
    watertight: bool
    inside_out: bool
    merged_vertices: bool
    n_vertices_file: int = -1       # vertex count in the file (before merging)
    n_faces_dropped: int = 0        # faces removed because merging made them degenerate
    n_polygons_triangulated: int = 0  # faces with > 3 corners fan-triangulated (only with allow_polygons)

    @property
    def signed_volume_m3(self) -> float:
        """Signed enclosed volume (divergence theorem, winding as stored); meaningful only if watertight."""
        v = self.vertices[self.faces]
        return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)

    @property
    def volume_m3(self) -> float:
        """Enclosed volume [m^3] of a closed mesh (independent of the winding); NaN if not watertight."""
        return abs(self.signed_volume_m3) if self.watertight else float("nan")

    @property
    def oriented_faces(self) -> np.ndarray:
        """Faces with outward winding (reversed if the stored mesh is inside-out)."""
        return self.faces[:, ::-1].copy() if self.inside_out else self.faces

    def to_trimesh(self):
        """A ``trimesh.Trimesh`` (process=False), winding as stored, fixed if inside-out."""
        import trimesh

        return trimesh.Trimesh(vertices=self.vertices.copy(), faces=self.oriented_faces.copy(), process=False)

    def winding_number(self, points: np.ndarray, chunk: int = 256) -> np.ndarray:
        """Generalised winding number of ``points`` (k,3) w.r.t. the outward-oriented mesh.

        ~1 inside, ~0 outside, ~0.5 on the surface (van Oosterom & Strackee solid angle). Robust for
        closed meshes; cost O(k·m), intended for the small auxiliary meshes.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        tri = self.vertices[self.oriented_faces]            # (m,3,3)
        out = np.empty(len(pts))
        for s in range(0, len(pts), chunk):
            p = pts[s:s + chunk]
            a = tri[None, :, 0, :] - p[:, None, :]
            b = tri[None, :, 1, :] - p[:, None, :]
            c = tri[None, :, 2, :] - p[:, None, :]
            la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
            det = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
            den = (la * lb * lc + np.einsum("ijk,ijk->ij", a, b) * lc
                   + np.einsum("ijk,ijk->ij", b, c) * la + np.einsum("ijk,ijk->ij", c, a) * lb)
            out[s:s + chunk] = 2.0 * np.arctan2(det, den).sum(axis=1) / (4.0 * np.pi)
        return out

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean point-in-closed-mesh test (winding number > 0.5)."""
        if not self.watertight:
            raise LSSInputError(self.source, "point containment asked for a mesh that is not closed",
                                expected="a watertight mesh (merge coincident vertices first)")
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        pad = 1e-9 * max(1.0, float(np.abs(self.vertices).max()))
        cand = np.all((pts >= lo - pad) & (pts <= hi + pad), axis=1)   # outside the bbox: outside
        out = np.zeros(len(pts), dtype=bool)
        if cand.any():
            out[cand] = self.winding_number(pts[cand]) > 0.5
        return out


def _index(tok: str, n: int, line: SourceLine, what: str) -> int:
    try:
        i = int(tok)
    except ValueError:
        raise line.error(f"non-integer {what} index {tok!r}", expected="an integer OBJ index") from None
    if i < 0:
        i = n + i + 1            # OBJ relative index
    if not 1 <= i <= n:
        raise line.error(f"{what} index {tok} out of range", expected=f"1..{n} ({what} defined so far)")
    return i - 1


def _floats(line: SourceLine, toks: list[str], lo: int, hi: int, what: str) -> list[float]:
    if not lo <= len(toks) <= hi:
        raise line.error(f"{len(toks)} values after {what!r}", expected=f"{lo}" + (f"..{hi}" if hi > lo else "")
                         + " numbers")
    try:
        return [float(t) for t in toks]
    except ValueError:
        bad = next(t for t in toks if not _isfloat(t))
        raise line.error(f"non-numeric value {bad!r}", expected=f"numbers after {what!r}") from None


def _isfloat(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def merge_coincident(vertices: np.ndarray, tol: float = MERGE_TOL_M) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tol`` (transitively). Returns (new_vertices, old→new map).

    The first occurrence of each cluster is kept (its coordinates and its order).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(vertices)
    pairs = cKDTree(vertices).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return vertices.copy(), np.arange(n)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    # order clusters by their first vertex
    first = np.full(label.max() + 1, n)
    np.minimum.at(first, label, np.arange(n))
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return vertices[first[order]].copy(), rank[label]


def read_obj(path: str | Path, name: str | None = None, merge_tol: float | None = None,
             allow_polygons: bool = False) -> TriMesh:
    """Read a triangle OBJ file into a :class:`TriMesh`.

    ``merge_tol`` [m]: if given, merge vertices closer than this (the auxiliary meshes use 1e-9 m) and drop faces
    that become degenerate. ``allow_polygons``: fan-triangulate faces with more than 3 corners
    (corner 0, i, i+1; meant for convex polygons such as the quads of the Christophy ``sacrum.obj``);
    by default they are an error (the VHP files are all triangles). Raises :class:`LSSInputError` (file + line) for unknown keywords, wrong
    value counts, non-numeric values, out-of-range indices, non-triangular faces, vertex coordinates that are
    not finite or beyond the model's size (|x| > MAX_COORDINATE_M), non-finite normals, and duplicate faces.

    A face repeating the corners of an earlier face (in either winding) is an error, not a warning: no
    file of the models has one (checked on all of them), and a doubled triangle makes a closed surface
    non-manifold and double-counts its area in contact and containment. A file that does not end with a
    newline is read, with a warning naming its last line (an OBJ cut inside its last index still parses).
    """
    path = Path(path)
    raw = _raw_lines(path)
    parsed = _parse_obj_fast(raw)
    if parsed is None or not _plausible(parsed):   # anything unusual: the validating parser (raises with file + line)
        parsed = _parse_obj_checked(path, read_lines(path), allow_polygons)
    if raw and raw[-1].strip():
        log.warning("%s, line %d: the file does not end with a newline; it may be cut inside its last record",
                    path, len(raw))
    V, F, N, NI, n_poly = parsed
    fn = None
    if NI is not None:
        fn = N[NI].sum(axis=1)
        ln = np.linalg.norm(fn, axis=1)
        if np.any(ln == 0):
            k = int(np.flatnonzero(ln == 0)[0])
            raise LSSInputError(path, f"zero-length vn normal on face {k + 1}", location=f"face {k + 1}",
                                expected="non-zero normals")
        fn = fn / ln[:, None]
    n_file = len(V)
    merged = False
    dropped = 0
    if merge_tol is not None:
        V, remap = merge_coincident(V, merge_tol)
        F = remap[F]
        merged = True
        keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
        dropped = int((~keep).sum())
        if dropped:
            F = F[keep]
            fn = None if fn is None else fn[keep]
    # zero-area faces are a data defect that breaks normals and containment
    area2 = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    if np.any(area2 == 0.0):
        k = int(np.flatnonzero(area2 == 0.0)[0])
        raise LSSInputError(path, f"degenerate (zero-area) face {k + 1}", location=f"face {k + 1}",
                            expected="triangles with three distinct corners")
    watertight = _is_closed(V, F)
    mesh = TriMesh(name=name or path.stem, vertices=V, faces=F, source=str(path), face_normals_file=fn,
                   watertight=watertight, inside_out=False, merged_vertices=merged,
                   n_vertices_file=n_file, n_faces_dropped=dropped, n_polygons_triangulated=n_poly)
    if watertight and mesh.signed_volume_m3 < 0:
        object.__setattr__(mesh, "inside_out", True)
        log.info("%s: closed mesh is inside-out (negative enclosed volume); to_trimesh() fixes the winding", path)
    if not watertight:
        log.debug("%s: mesh is not watertight%s", path, "" if merged else " as stored")
    return mesh


def _parse_obj_checked(path: Path, lines: list[SourceLine], allow_polygons: bool = False):
    """Line-by-line validating OBJ parser: (V, F, N, NI|None); every defect raises with file and line."""
    verts: list[list[float]] = []
    normals: list[list[float]] = []
    n_tex = 0
    faces: list[tuple[int, int, int]] = []
    face_line: dict[tuple[int, ...], int] = {}
    face_nidx: list[tuple[int, int, int] | None] = []
    n_poly = 0
    for line in lines:
        s = line.text.strip()
        if not s or s[0] == "#":
            continue
        toks = s.split()
        kw = toks[0]
        if kw == "v":
            # x y z [w] or x y z r g b
            vals = _floats(line, toks[1:], 3, 6, "v")
            if len(vals) == 5:
                raise line.error("5 values after 'v'", expected="x y z [w] or x y z r g b")
            check_coordinates(line, vals[:3], "vertex coordinate")
            verts.append(vals[:3])
        elif kw == "vn":
            normals.append(_floats(line, toks[1:], 3, 3, "vn"))
            for v in normals[-1]:
                line.check(v, "normal component")
        elif kw == "vt":
            _floats(line, toks[1:], 1, 3, "vt")
            n_tex += 1
        elif kw == "f":
            corners = toks[1:]
            if len(corners) < 3 or (len(corners) > 3 and not allow_polygons):
                raise line.error(f"face with {len(corners)} corners", expected="triangles (3 corners)")
            vi, ni = [], []
            for c in corners:
                parts = c.split("/")
                if len(parts) > 3 or parts[0] == "":
                    raise line.error(f"malformed face corner {c!r}", expected="v, v/t, v//n or v/t/n")
                vi.append(_index(parts[0], len(verts), line, "vertex"))
                if len(parts) >= 2 and parts[1] != "":
                    _index(parts[1], n_tex, line, "texture")
                if len(parts) == 3 and parts[2] != "":
                    ni.append(_index(parts[2], len(normals), line, "normal"))
            if ni and len(ni) != 3:
                raise line.error("normals given for only some corners", expected="a normal for every corner or none")
            n_poly += len(vi) > 3
            key = tuple(sorted(vi))
            if key in face_line:
                raise line.error(f"duplicate face: the corners of the face on line {face_line[key]}",
                                 expected="each face once (a repeated triangle makes the surface non-manifold)")
            face_line[key] = line.number
            for j in range(1, len(vi) - 1):          # fan (a single triangle for 3 corners)
                faces.append((vi[0], vi[j], vi[j + 1]))
                face_nidx.append((ni[0], ni[j], ni[j + 1]) if ni else None)
        elif kw in OBJ_KEYWORDS:
            continue
        else:
            raise line.error(f"unknown OBJ keyword {kw!r}", expected="one of " + ", ".join(sorted(OBJ_KEYWORDS)))
    if not verts or not faces:
        raise LSSInputError(path, f"{len(verts)} vertices and {len(faces)} faces",
                            expected="a triangle mesh with at least one face")
    N = np.asarray(normals, dtype=float).reshape(-1, 3)
    NI = None
    if normals and all(x is not None for x in face_nidx):
        NI = np.asarray(face_nidx, dtype=np.int64)
    return np.asarray(verts, dtype=float), np.asarray(faces, dtype=np.int64), N, NI, n_poly


def _raw_lines(path: Path) -> list[str]:
    """Lines as :func:`read_lines` splits them (LF, trailing CR removed), without SourceLine objects."""
    try:
        path.stat()
    except OSError:
        return []                       # the checked parser reports the problem
    return [t.rstrip("\r") for t in read_text(path).split("\n")]


def _plausible(parsed) -> bool:
    """Fast-parsed arrays pass the value checks of the validating parser (else it reports the line)."""
    V, F, N, NI, _ = parsed
    if not (np.all(np.isfinite(V)) and np.all(np.abs(V) <= MAX_COORDINATE_M) and np.all(np.isfinite(N))):
        return False
    return len(np.unique(np.sort(F, axis=1), axis=0)) == len(F)


def _parse_obj_fast(lines: list[str]):
    """Vectorised parser for regular files (``v x y z``, ``vn``, ``vt``, triangles of one corner style,
    positive in-range indices). Returns None for anything else, so the checked parser reports it."""
    vs, vns, vts, fs = [], [], [], []
    fv_before, fn_before, ft_before = [], [], []
    for t in lines:
        h = t[:3]
        if h[:2] in ("v ", "v\t"):
            vs.append(t[2:])
        elif h in ("vn ", "vn\t"):
            vns.append(t[3:])
        elif h in ("vt ", "vt\t"):
            vts.append(t[3:])
        elif h[:2] in ("f ", "f\t"):
            fs.append(t[2:])
            fv_before.append(len(vs))
            fn_before.append(len(vns))
            ft_before.append(len(vts))
        else:
            st = t.strip()
            if not st or st[0] == "#":
                continue
            kw = st.split(None, 1)[0]
            if kw in OBJ_KEYWORDS and kw not in ("v", "vn", "vt", "f"):
                continue
            return None
    if not vs or not fs:
        return None
    try:
        vrows = [r.split() for r in vs]
        if any(len(r) != 3 for r in vrows):
            return None
        V = np.array(vrows, dtype=float)
        nrows = [r.split() for r in vns]
        if any(len(r) != 3 for r in nrows):
            return None
        N = np.array(nrows, dtype=float).reshape(-1, 3)
        if vts:
            trows = [r.split() for r in vts]
            if any(not 1 <= len(r) <= 3 for r in trows):
                return None
            np.array(" ".join(vts).split(), dtype=float)
        frows = [r.split() for r in fs]
        if any(len(r) != 3 for r in frows):
            return None
        corners = [c for r in frows for c in r]
        c0 = corners[0]
        n_slash, dbl = c0.count("/"), "//" in c0
        if n_slash > 2 or any(c.count("/") != n_slash or ("//" in c) != dbl for c in corners):
            return None
        k = 1 + n_slash - (1 if dbl else 0)          # numbers per corner
        joined = " ".join(corners).replace("//", "/").replace("/", " ")
        idx = np.array(joined.split(), dtype=np.int64)
        if idx.size != k * len(corners):
            return None
        idx = idx.reshape(len(frows), 3, k)
    except ValueError:
        return None
    if np.any(idx < 1):
        return None
    F = idx[:, :, 0] - 1
    if np.any(F.max(axis=1) >= np.asarray(fv_before)):
        return None
    NI = None
    if n_slash == 2:                                   # v//n or v/t/n: normal is the last number
        NI = idx[:, :, -1] - 1
        if np.any(NI.max(axis=1) >= np.asarray(fn_before)):
            return None
    if n_slash >= 1 and not dbl:                       # v/t or v/t/n: texture is the second number
        if np.any(idx[:, :, 1].max(axis=1) > np.asarray(ft_before)):
            return None
    return V, F, N, NI, 0


def _is_closed(V: np.ndarray, F: np.ndarray) -> bool:
    """Watertight and consistently wound (every edge used exactly twice, once in each direction)."""
    import trimesh

    tm = trimesh.Trimesh(vertices=V, faces=F, process=False)
    return bool(tm.is_watertight and tm.is_winding_consistent)


def mass_properties(mesh, density_kg_m3: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass [m] and inertia tensor about the centre of mass [kg m²] (mesh axes) of a
    closed triangle mesh of uniform density, by the divergence theorem (``trimesh``). ``mesh``: a
    :class:`TriMesh` or a ``trimesh.Trimesh``."""
    tm = mesh.to_trimesh() if isinstance(mesh, TriMesh) else mesh.copy()
    tm.density = float(density_kg_m3)
    return float(tm.mass), np.asarray(tm.center_mass, float).copy(), np.asarray(tm.moment_inertia, float).copy()
