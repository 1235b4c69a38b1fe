"""Assembly of all passive-model input files into the frozen :class:`PassiveSpineData` (contract:
``docs/passive_data_contract.md``). The files and their assembly are those of the passive ArtiSynth
model of Remus et al. (2021), PLoS ONE 16:e0250456, in RemusR9/artisynth_lumbosacralSpineModel
(``hybrid_LSS_model/.../passiveComponents_PlosOne/``: ``LSSBase.java``, ``MyImportFunctions.java``).

* Discs: NP + AN_R1..R4 merged **by node id** (the files of one level share one id space: NP/AN_R1 and
  AN_Rk/AN_R(k+1) interface nodes carry the same id, measured on the files);
  shared ids must carry identical coordinates. The NP/AN tie (NPA∖(NPO∪NPU)) is realised by the
  shared ids and checked. Top/bottom attachment sets = NPO ∪ R1O..R4O / NPU ∪ R1U..R4U.
* Fibres: 5 layers per disc, node ids checked against the ring's ``.node`` file, ends on the ring's
  O/U sets, region main/dorsal/lateral by point-in-closed-mesh tests (generalised winding number) on
  the auxiliary meshes after merging coincident vertices (the rule of ``LSSBase.java``).
* MP ligaments: interior points → nearest merged-AN node within 1 mm (``MyImportFunctions.java``).
* Facets: v2.0 inferior-facet OBJ surfaces (file normals kept), PD meshes (merged, closed), and the
  V1.x wedge6 meshes with their ``_RB.txt`` attached nodes (``LSSBase.java`` at tag V1.1).

All positions are metres in the VHP world frame; all index arrays are 0-based into the owning
object's arrays. Every array of the returned objects is read-only.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from preprocessing.core.errors import LSSInputError
from preprocessing.passive.fe_io import FIBRE_LENGTH_TOL_M, FEPart, _lookup, element_volumes, read_fe_part, read_fibre_file, read_node_set
from preprocessing.passive.fibre_tables import StressStrainTable, load_fibre_tables
from preprocessing.passive.ligament_io import (LEVEL_BODIES, LEVELS, MultiPointLigament, TwoPointLigament, load_mp_geometry,
                          load_two_point_ligaments)
from preprocessing.core.meshes import MERGE_TOL_M, TriMesh, read_obj

log = logging.getLogger(__name__)

VERTEBRAE = ("L1", "L2", "L3", "L4", "L5", "S1")
FIBRE_LAYERS = ("R1I", "R1A", "R2A", "R3A", "R4A")
#: radial fractions f of the fibre layers (``LSSBase.java``, citing Schmidt et al. 2006): r_i = f_i r_ref
#: density of the rigid vertebrae and sacrum [kg/m³] (LSSBase.java l. 2105-2111 of the upstream passive model)
BONE_DENSITY_KG_M3 = 1500.0
RADIAL_FRACTIONS = {"R1I": 0.65, "R1A": 0.738, "R2A": 0.825, "R3A": 0.913, "R4A": 1.0}
FIBRE_REGIONS = ("main", "dorsal", "lateral")
SIDES = ("l", "r")
#: tolerance for "the same node" across files sharing an id [m]
SHARED_NODE_TOL_M = 1e-9
#: distinct node ids closer than this are a merge defect [m] (ArtiSynth merges within 1e-8 x model radius)
COINCIDENT_TOL_M = 1e-9
#: MP interior point → AN node search radius [m] (``MyImportFunctions.java``)
MP_NODE_TOL_M = 1e-3

FE_DIR = Path("FE") / "LSS_20200529"
FACET_DIR = Path("FE") / "LSS_Facets"
RB_DIR = Path("RB")
AUX_DIR = Path("RB") / "auxGeometries"


# ----------------------------------------------------------------------------------------------
# contract types
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FibreLayer:
    """One collagen-fibre layer of a disc: ``nf`` strands of 7 via-points (AN nodes)."""

    name: str                   # "R1I" | "R1A" | "R2A" | "R3A" | "R4A"
    node_index: np.ndarray      # (nf, 7) int64 into DiscMesh nodes; [:,0] top rim, [:,-1] bottom rim
    total_length_file_m: float  # last line of the .fiber file (used for the fibre cross-section)
    region: np.ndarray          # (nf,) str "main" | "dorsal" | "lateral"
    radial_fraction: float      # f of RADIAL_FRACTIONS
    source: str = ""

    @property
    def n_fibres(self) -> int:
        return self.node_index.shape[0]


@dataclass(frozen=True, eq=False)
class DiscMesh:
    """One intervertebral disc: NP + 4 AN rings as one conforming hex8 mesh (merged by node id)."""

    level: str
    upper: str
    lower: str
    node_ids: np.ndarray        # (N,) int64 file ids, sorted
    coords: np.ndarray          # (N, 3) [m]
    conn: np.ndarray            # (ne, 8) int64 indices into coords (file node order, right-handed)
    elem_ids: np.ndarray        # (ne,) int64 file ids
    region: np.ndarray          # (ne,) int8: 0 NP, 1 AN
    ring: np.ndarray            # (ne,) int8: 0 NP, 1..4 AN R1..R4 (R1 innermost)
    np_nodes: np.ndarray        # indices of all NP nodes
    top_nodes: np.ndarray       # attached to the upper vertebra: NPO ∪ R1O..R4O
    bottom_nodes: np.ndarray    # attached to the lower vertebra: NPU ∪ R1U..R4U
    free_nodes: np.ndarray      # the rest
    fibres: tuple[FibreLayer, ...]
    volume_np_m3: float
    volume_an_m3: float
    tie_nodes: np.ndarray       # NPA∖(NPO∪NPU): NP surface nodes shared with AN_R1 (the NP/AN tie)
    an_nodes: np.ndarray        # indices of all AN (ring) nodes (the merged AN of ``LSSBase.java``)

    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)


@dataclass(frozen=True, eq=False)
class FacetJoint:
    """One zygapophyseal joint: inferior facet of the upper vertebra vs superior process of the lower."""

    level: str
    side: str                   # "l" | "r"
    upper: str
    lower: str
    surface: TriMesh            # FE/LSS_Facets/LxxFacLk{l,r}_i.obj (file normals kept, not merged)
    articular_process: TriMesh  # RB/Lk_PD{l,r}_a.obj, vertices merged, closed
    legacy_fe: FEPart | None    # V1.x wedge6 facet
    legacy_attached: np.ndarray | None  # indices into legacy_fe nodes (the _RB.txt back layer)


@dataclass(frozen=True, eq=False)
class Vertebra:
    name: str
    whole: TriMesh              # Lk_Schrumpfverpacken.obj (closed; mass properties)
    body: TriMesh               # Lk_body.obj (closed after merging; vertebral-body COM)


@dataclass(frozen=True, eq=False)
class PassiveSpineData:
    root: Path
    vertebrae: dict[str, Vertebra]
    discs: tuple[DiscMesh, ...]
    ligaments_2p: tuple[TwoPointLigament, ...]
    ligaments_mp: tuple[MultiPointLigament, ...]
    facets: tuple[FacetJoint, ...]
    fibre_tables: dict[str, StressStrainTable]
    pelvis: TriMesh
    humeri: dict[str, TriMesh]

    def disc(self, level: str) -> DiscMesh:
        for d in self.discs:
            if d.level == level:
                return d
        raise KeyError(level)


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def _freeze(obj):
    """Make every numpy array field of a frozen dataclass read-only (recursively for nested ones)."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            v.flags.writeable = False
        elif isinstance(v, tuple):
            for x in v:
                if hasattr(x, "__dataclass_fields__"):
                    _freeze(x)
        elif hasattr(v, "__dataclass_fields__"):
            _freeze(v)
    return obj


def check_level(level: str) -> str:
    if level not in LEVELS:
        raise LSSInputError(None, f"unknown disc level {level!r}", expected="one of " + ", ".join(LEVELS))
    return level


def check_vertebra(name: str) -> str:
    if name not in VERTEBRAE:
        raise LSSInputError(None, f"unknown body name {name!r}", expected="one of " + ", ".join(VERTEBRAE))
    return name


def _closed_mesh(path: Path, name: str) -> TriMesh:
    m = read_obj(path, name=name, merge_tol=MERGE_TOL_M)
    if not m.watertight:
        raise LSSInputError(path, "mesh is not closed after merging coincident vertices "
                                  f"(tol {MERGE_TOL_M:g} m)", expected="a watertight, consistently wound mesh")
    return m


# ----------------------------------------------------------------------------------------------
# discs
# ----------------------------------------------------------------------------------------------
def load_disc(geometry_root: str | Path, level: str) -> DiscMesh:
    """Read and assemble one disc (NP + AN_R1..R4, node sets, fibre layers)."""
    root = Path(geometry_root)
    check_level(level)
    fe = root / FE_DIR
    upper, lower = LEVEL_BODIES[level]
    parts = [read_fe_part(fe / f"{level}_NP.node", fe / f"{level}_NP.elem", f"{level}_NP")]
    parts += [read_fe_part(fe / f"{level}_AN_R{k}.node", fe / f"{level}_AN_R{k}.elem", f"{level}_AN_R{k}")
              for k in range(1, 5)]
    for p in parts:
        if p.cell_type != "hex8":
            raise LSSInputError(p.source, f"{p.cell_type} elements in a disc file", expected="hex8 only")

    # merge by id, checking coordinates of shared ids
    all_ids = np.concatenate([p.node_ids for p in parts])
    all_xyz = np.concatenate([p.coords for p in parts])
    owner = np.concatenate([np.full(len(p.node_ids), k) for k, p in enumerate(parts)])
    ids, first, inv = np.unique(all_ids, return_index=True, return_inverse=True)
    coords = all_xyz[first].copy()
    dev = np.linalg.norm(all_xyz - coords[inv], axis=1)
    if np.any(dev > SHARED_NODE_TOL_M):
        k = int(np.flatnonzero(dev > SHARED_NODE_TOL_M)[0])
        a, b = parts[owner[first[inv[k]]]], parts[owner[k]]
        raise LSSInputError(Path(b.source).with_suffix(".node"),
                            f"node id {int(all_ids[k])} is also in {Path(a.source).with_suffix('.node').name} "
                            f"but {dev[k] * 1e3:.4g} mm away", location=f"node {int(all_ids[k])}",
                            expected=f"identical coordinates for a shared node id (tol {SHARED_NODE_TOL_M:g} m)")

    # the by-id merge must equal ArtiSynth's geometric merge (``FemFactory.addFem``): distinct ids must not
    # coincide, or the disc would have a crack where ArtiSynth has none
    from scipy.spatial import cKDTree

    pairs = cKDTree(coords).query_pairs(COINCIDENT_TOL_M, output_type="ndarray")
    if len(pairs):
        a, b = (int(ids[i]) for i in pairs[0])
        raise LSSInputError(fe, f"nodes {a} and {b} of {level} coincide (< {COINCIDENT_TOL_M:g} m) but have different "
                                f"ids ({len(pairs)} such pair(s))", location=f"node {b}",
                            expected="shared interface nodes to carry the same id in every file of a level")
    conn = np.concatenate([_lookup(ids, p.node_ids[p.conn]) for p in parts])
    elem_ids = np.concatenate([p.elem_ids for p in parts])
    u, c = np.unique(elem_ids, return_counts=True)
    if np.any(c > 1):
        dup = int(u[c > 1][0])
        srcs = [Path(p.source).name for p in parts if dup in set(p.elem_ids.tolist())]
        raise LSSInputError(fe, f"element id {dup} used in {', '.join(srcs)}", location=f"element {dup}",
                            expected="element ids unique within a disc level")
    ring = np.concatenate([np.full(len(p.elem_ids), k, dtype=np.int8) for k, p in enumerate(parts)])
    region = (ring > 0).astype(np.int8)

    # node sets (checked against the .node file they refer to)
    np_part = parts[0]
    def nset(name: str, part: FEPart) -> np.ndarray:
        return read_node_set(fe / f"{name}.txt", part)

    npo, npu, npa = (nset(f"{level}_NP{s}", np_part) for s in "OUA")
    ring_o = [nset(f"{level}_AN_R{k}O", parts[k]) for k in range(1, 5)]
    ring_u = [nset(f"{level}_AN_R{k}U", parts[k]) for k in range(1, 5)]
    top_ids = np.unique(np.concatenate([npo, *ring_o]))
    bot_ids = np.unique(np.concatenate([npu, *ring_u]))
    both = np.intersect1d(top_ids, bot_ids)
    if len(both):
        raise LSSInputError(fe, f"node {int(both[0])} is in a top (O) and a bottom (U) set of {level}",
                            location=f"node {int(both[0])}", expected="disjoint top and bottom attachment sets")
    tie_ids = np.setdiff1d(npa, np.union1d(npo, npu))
    r1_ids = parts[1].node_ids
    untied = np.setdiff1d(tie_ids, r1_ids)
    if len(untied):
        raise LSSInputError(fe / f"{level}_NPA.txt", f"NP surface node {int(untied[0])} is not shared with "
                            f"{level}_AN_R1", location=f"node {int(untied[0])}",
                            expected="NPA∖(NPO∪NPU) nodes that are also AN_R1 nodes (the NP/AN tie by shared ids)")
    top = _lookup(ids, top_ids)
    bottom = _lookup(ids, bot_ids)
    free = np.setdiff1d(np.arange(len(ids)), np.union1d(top, bottom))
    an_nodes = _lookup(ids, np.unique(np.concatenate([p.node_ids for p in parts[1:]])))

    vols = element_volumes(coords, conn, "hex8")
    post, lat = _region_meshes(root, level)
    fibres = tuple(_load_fibre_layer(root, level, name, parts, ring_o, ring_u, ids, coords, post, lat)
                   for name in FIBRE_LAYERS)
    disc = DiscMesh(level=level, upper=upper, lower=lower, node_ids=ids, coords=coords, conn=conn,
                    elem_ids=elem_ids, region=region, ring=ring, np_nodes=_lookup(ids, np_part.node_ids),
                    top_nodes=top, bottom_nodes=bottom, free_nodes=free, fibres=fibres,
                    volume_np_m3=float(vols[region == 0].sum()), volume_an_m3=float(vols[region == 1].sum()),
                    tie_nodes=_lookup(ids, tie_ids), an_nodes=an_nodes)
    return _freeze(disc)


def _region_meshes(root: Path, level: str) -> tuple[TriMesh, TriMesh]:
    post = _closed_mesh(root / AUX_DIR / f"{level}_postTriangle_100deg.obj", f"{level}_postTriangle_100deg")
    lat = _closed_mesh(root / AUX_DIR / f"{level}_latTriangle_30deg.obj", f"{level}_latTriangle_30deg")
    return post, lat


def classify_fibres(points: np.ndarray, post: TriMesh, lat: TriMesh) -> np.ndarray:
    """Region of each fibre from its via-points (nf, p, 3) (the rule of ``LSSBase.java``).

    dorsal if the first or last point is inside ``post``; else lateral if the first, middle or last is
    inside ``lat``; else main.
    """
    p = np.asarray(points)
    mid = (p.shape[1] - 1) // 2
    ends = np.concatenate([p[:, 0], p[:, -1]])
    in_post = post.contains(ends).reshape(2, -1).any(axis=0)
    three = np.concatenate([p[:, 0], p[:, mid], p[:, -1]])
    in_lat = lat.contains(three).reshape(3, -1).any(axis=0)
    return np.where(in_post, "dorsal", np.where(in_lat, "lateral", "main"))


def _load_fibre_layer(root: Path, level: str, name: str, parts: list[FEPart], ring_o, ring_u,
                      ids: np.ndarray, coords: np.ndarray, post: TriMesh, lat: TriMesh) -> FibreLayer:
    k = int(name[1])
    path = root / FE_DIR / f"{level}_AN_{name}.fiber"
    ff = read_fibre_file(path, parts[k], check_length=False)    # the length is checked below, after the rims
    s = ff.strand_ids
    bad_top = ~np.isin(s[:, 0], ring_o[k - 1])
    bad_bot = ~np.isin(s[:, -1], ring_u[k - 1])
    if bad_top.any() or bad_bot.any():
        j = int(np.flatnonzero(bad_top | bad_bot)[0])
        which = "first" if bad_top[j] else "last"
        setname = f"{level}_AN_R{k}{'O' if bad_top[j] else 'U'}.txt"
        raise LSSInputError(path, f"the {which} node of fibre {j + 1} is not in {setname}", line=j + 2,
                            expected="fibres that start on the top rim and end on the bottom rim of their ring")
    idx = _lookup(ids, s)
    pts = coords[idx]
    total = float(np.linalg.norm(np.diff(pts, axis=1), axis=2).sum())
    if abs(total - ff.total_length_m) > FIBRE_LENGTH_TOL_M:
        raise LSSInputError(path, f"stored summed length {ff.total_length_m} m but the fibres sum to {total:.6f} m",
                            line=len(s) + 3, expected=f"agreement within {FIBRE_LENGTH_TOL_M:g} m")
    region = classify_fibres(pts, post, lat)
    return FibreLayer(name=name, node_index=idx, total_length_file_m=ff.total_length_m, region=region,
                      radial_fraction=RADIAL_FRACTIONS[name], source=str(path))


# ----------------------------------------------------------------------------------------------
# ligaments
# ----------------------------------------------------------------------------------------------
def load_mp_ligaments(geometry_root: str | Path, disc: DiscMesh) -> tuple[MultiPointLigament, ...]:
    """ALL and PLL of one level with their interior points mapped to the nearest AN node (< 1 mm)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(disc.coords[disc.an_nodes])
    out = []
    for g, m in load_mp_geometry(geometry_root, disc.level):
        inner = g.points[:, 1:-1, :]
        d, j = tree.query(inner.reshape(-1, 3))
        if np.any(d > MP_NODE_TOL_M):
            k = int(np.flatnonzero(d > MP_NODE_TOL_M)[0])
            strand, point = divmod(k, inner.shape[1])
            raise LSSInputError(g.source, f"{g.level}_{g.name} strand {strand + 1} point {point + 2} is "
                                          f"{d[k] * 1e3:.3f} mm from the nearest {disc.level} AN node",
                                line=g.line + 1 + strand,
                                expected=f"interior points within {MP_NODE_TOL_M * 1e3:g} mm of an AN node")
        node_index = disc.an_nodes[j].reshape(inner.shape[:2]).astype(np.int64)
        out.append(_freeze(MultiPointLigament(g.level, g.name, disc.upper, disc.lower, g.points, node_index,
                                              m.eps_r, m.eps_t, m.k_N, m.area_m2, g.source)))
    return tuple(out)


# ----------------------------------------------------------------------------------------------
# facets, vertebrae, other meshes
# ----------------------------------------------------------------------------------------------
def load_legacy_facet(geometry_root: str | Path, level: str, side: str, variant: str = "") -> tuple[FEPart, np.ndarray]:
    """V1.x wedge6 facet ``Lxx_FAC{L,R}_Lk{variant}`` and the indices of its ``_RB{variant}.txt`` nodes.

    ``variant=""`` is the default mesh, ``"_WED"`` the alternative L4/5 meshes (``L45_FAC{L,R}_L4_WED.*``).
    """
    check_level(level)
    if side not in SIDES:
        raise LSSInputError(None, f"unknown facet side {side!r}", expected="'l' or 'r'")
    upper = LEVEL_BODIES[level][0]
    fe = Path(geometry_root) / FE_DIR
    stem = f"{level}_FAC{side.upper()}_{upper}"
    part = read_fe_part(fe / f"{stem}{variant}.node", fe / f"{stem}{variant}.elem", f"{stem}{variant}")
    if part.cell_type != "wedge6":
        raise LSSInputError(part.source, f"{part.cell_type} elements in a facet file", expected="wedge6")
    rb = read_node_set(fe / f"{stem}_RB{variant}.txt", part)
    return _freeze(part), part.index_of(rb)


def load_facet(geometry_root: str | Path, level: str, side: str) -> FacetJoint:
    root = Path(geometry_root)
    check_level(level)
    if side not in SIDES:
        raise LSSInputError(None, f"unknown facet side {side!r}", expected="'l' or 'r'")
    upper, lower = LEVEL_BODIES[level]
    surface = read_obj(root / FACET_DIR / f"{level}Fac{upper}{side}_i.obj", name=f"{level}Fac{upper}{side}_i")
    if surface.face_normals_file is None:
        raise LSSInputError(surface.source, "faces without vn normals",
                            expected="one vn normal per face (needed for the facet extrusion of LSSBase.java)")
    pd = _closed_mesh(root / RB_DIR / f"{lower}_PD{side}_a.obj", f"{lower}_PD{side}_a")
    legacy, attached = load_legacy_facet(root, level, side)
    return _freeze(FacetJoint(level, side, upper, lower, _freeze(surface), _freeze(pd), legacy, attached))


def load_vertebra(geometry_root: str | Path, name: str) -> Vertebra:
    root = Path(geometry_root)
    check_vertebra(name)
    whole = _closed_mesh(root / RB_DIR / f"{name}_Schrumpfverpacken.obj", f"{name}_Schrumpfverpacken")
    body = _closed_mesh(root / RB_DIR / f"{name}_body.obj", f"{name}_body")
    for m in (whole, body):
        if m.inside_out:
            log.warning("%s is inside-out; use TriMesh.oriented_faces / to_trimesh()", m.source)
    return _freeze(Vertebra(name, _freeze(whole), _freeze(body)))


def load_passive_spine(geometry_root: str | Path) -> PassiveSpineData:
    """Read every passive-model input file under ``geometry_root`` (= resources/vhp_lss/geometry)."""
    root = Path(geometry_root)
    if not root.is_dir():
        raise LSSInputError(root, "geometry folder not found", expected="resources/vhp_lss/geometry from the "
                            "reference_data rule")
    t0 = time.perf_counter()
    vertebrae = {v: load_vertebra(root, v) for v in VERTEBRAE}
    discs = tuple(load_disc(root, lv) for lv in LEVELS)
    ligs_2p = tuple(_freeze(l) for lv in LEVELS for l in load_two_point_ligaments(root, lv))
    ligs_mp = tuple(l for d in discs for l in load_mp_ligaments(root, d))
    facets = tuple(load_facet(root, lv, s) for lv in LEVELS for s in SIDES)
    tables = {k: _freeze(v) for k, v in load_fibre_tables(root).items()}
    pelvis = _freeze(read_obj(root / RB_DIR / "Pelvis.obj", "Pelvis", merge_tol=MERGE_TOL_M))
    humeri = {s: _freeze(read_obj(root / RB_DIR / f"Humerus_{s}.obj", f"Humerus_{s}", merge_tol=MERGE_TOL_M))
              for s in SIDES}
    data = PassiveSpineData(root=root, vertebrae=vertebrae, discs=discs, ligaments_2p=ligs_2p, ligaments_mp=ligs_mp,
                            facets=facets, fibre_tables=tables, pelvis=pelvis, humeri=humeri)
    log.info("passive spine loaded from %s in %.2f s: %d discs, %d nodes, %d hex8, %d fibres, %d+%d ligament "
             "springs/strands", root, time.perf_counter() - t0, len(discs), sum(d.n_nodes for d in discs),
             sum(len(d.conn) for d in discs), sum(f.n_fibres for d in discs for f in d.fibres),
             sum(l.n_springs for l in ligs_2p), sum(l.n_strands for l in ligs_mp))
    return data


__all__ = ["TriMesh", "FEPart", "TwoPointLigament", "MultiPointLigament", "StressStrainTable", "FibreLayer",
           "DiscMesh", "FacetJoint", "Vertebra", "PassiveSpineData", "load_passive_spine", "load_disc",
           "load_facet", "load_legacy_facet", "load_vertebra", "load_mp_ligaments", "classify_fibres",
           "VERTEBRAE", "LEVELS", "FIBRE_LAYERS", "RADIAL_FRACTIONS", "BONE_DENSITY_KG_M3"]
