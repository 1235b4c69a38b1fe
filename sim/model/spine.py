"""Frozen assembled passive spine model (LSSBase.java): vertebrae, discs, facets, ligaments, follower load.

The model is a set of **blocks**. A block owns an array of points; each point is either *free*
(an FE node with its own 3 unknowns) or *attached* to a vertebra (body index + body-frame
coordinates; fixed vertebrae S1, and L5 if not dynamic, are attached too but carry no unknowns).
Each block couples its free points to the few vertebrae it touches, which is what the solver's
static condensation exploits:

* ``disc Lxy``   — hex8 disc (NP Yeoh + AN Mooney–Rivlin, sim.fe), 2040/5 collagen-fibre strands
  (LUT law), ALL/PLL multi-point strands (UW law; end markers on the vertebrae, 5 interior AN nodes).
  Top face nodes → upper vertebra, bottom face nodes → lower vertebra (LSSBase.java l. 1537-1711).
* ``facet Lxy s`` — wedge6 Neo-Hookean cartilage layer, back layer attached to the upper vertebra,
  free front layer in penalty contact with the articular-process SDF of the lower vertebra (LSSBase.java l. 1723-1877).
* ``ligaments Lxy`` — the 44 two-point UW springs of one level (no free points).
* ``follower`` — the two follower-load paths through 6 body-fixed particles each (LSSBase.java l. 1000-1068, 1285-1373);
  ``SpineOptions.follower_x_shift_mm`` moves the guide particles sagittally (the optimised path of
  sim.studies.follower_path, Patwardhan et al. 1999), empty = the LSSBase.java particles.
"""
from __future__ import annotations

import logging
import dataclasses
from dataclasses import dataclass, field

import numpy as np

from sim import fe
from sim.bodies.multibody import Body, Multibody, PointFrame, build_multibody, mass_properties
from sim.forces.contact import ContactElement, SDFGrid, build_sdf, extruded_facet, legacy_facet
from sim.fe.kernels import compile_plan
from sim.forces.elements import KERNELS, SolidElement, TangentPattern
from sim.forces.loads import BodyGravity, NodalGravity
from sim.forces.strand_kernels import evaluate_strands_compiled
from sim.forces.springs import (ConstantTension, FollowerPath, StrandElement, StrandSet, TableLaw,
                                UWLaw, evaluate_strands, fibre_areas, lengths)

log = logging.getLogger(__name__)

VERTEBRAE = ("L1", "L2", "L3", "L4", "L5", "S1")       # body table order of the spine (index 0..5)
LEVELS = ("L12", "L23", "L34", "L45", "L51")
LEVEL_BODIES = {"L12": ("L1", "L2"), "L23": ("L2", "L3"), "L34": ("L3", "L4"), "L45": ("L4", "L5"),
                "L51": ("L5", "S1")}
REGIONS = ("main", "dorsal", "lateral")

#: Follower-load particles (x, ±y, z) [mm], LSSBase.java l. 1016-1027
FOLLOWER_POINTS_MM = {"L1": (-7.00, 23.80, 183.70), "L2": (6.70, 23.70, 146.30), "L3": (11.40, 24.20, 105.20),
                      "L4": (15.00, 25.20, 64.10), "L5": (10.80, 26.60, 23.60), "S1": (-6.70, 27.90, -4.00)}

#: Load / segment frame axes X and Z per vertebra [computed from LSSBase.java l. 1315-1324]
FRAME_AXES = {"L1": ((0.963, 0.005, 0.269), (-0.269, -0.002, 0.963)),
              "L2": ((0.984, 0.001, 0.181), (-0.181, 0.000, 0.984)),
              "L3": ((0.997, 0.0, 0.079), (-0.079, 0.0, 0.997)),
              "L4": ((0.998, 0.0, -0.068), (0.068, 0.0, 0.998)),
              "L5": ((0.936, 0.0, -0.353), (0.353, 0.0, 0.936))}

NP_DENSITY, AN_DENSITY, FACET_DENSITY = 1000.0, 1200.0, 1e-8      # kg/m³ LSSBase.java l. 2105-2111
FIBRE_NODE_DAMPING = 10.0                                        # N s/m LSSBase.java l. 509-807, 2537-2656
#: rigid-body damping (translational N s/m, rotational N m s/rad) of the vertebrae, LSSBase.java l. 1884-1900
VERTEBRA_DAMPING = {"L1": (0.4, 0.2), "L2": (0.2, 0.1), "L3": (0.2, 0.1), "L4": (0.2, 0.1), "L5": (0.2, 0.1)}


@dataclass(frozen=True)
class SpineOptions:
    levels: tuple[str, ...] = LEVELS
    dynamic: tuple[str, ...] = ("L1", "L2", "L3", "L4", "L5")
    facet_variant: str = "v2_extruded"            # or "v1_legacy"
    contact_stiffness_Pa_per_m: float = 1.0e11    # penalty per contact area [N/m³]
    sdf_spacing_m: float = 0.25e-3
    sdf_margin_m: float = 5.0e-3
    sdf_cache_dir: str | None = None              # directory of precomputed SDF grids (rule passive_sdf_grids)
    fibres: bool = True
    ligaments: bool = True
    facets: bool = True
    follower: bool = True
    gravity: bool = True
    volumetric: str = "mean_dilatation"
    kernels: str = "compiled"                     # element kernels: "compiled" (numba) | "numpy" (reference)
    #: sagittal (world x) shift [mm] of the follower guide particles per vertebra, both sides alike,
    #: ((vertebra, shift), ...); empty: the LSSBase.java particles (FOLLOWER_POINTS_MM)
    follower_x_shift_mm: tuple = ()

    @classmethod
    def from_mapping(cls, cfg) -> "SpineOptions":
        """From a schema-validated ``passive:`` section (every key of :data:`SPINE_CONFIG_KEYS` present)."""
        conv = {"facet_variant": str, "contact_stiffness_Pa_per_m": float, "sdf_spacing_m": float,
                "sdf_margin_m": float, "kernels": str}
        return cls(**{k: conv[k](cfg[k]) for k in SPINE_CONFIG_KEYS})


#: options of SpineOptions that are keys of the ``passive:`` config section (schema defaults)
SPINE_CONFIG_KEYS = ("facet_variant", "contact_stiffness_Pa_per_m", "sdf_spacing_m", "sdf_margin_m", "kernels")


@dataclass(frozen=True)
class ContactSpec:
    nodes: np.ndarray       # point indices of the contact nodes in the block
    body: int               # body index of the PD (lower) vertebra
    grid: SDFGrid
    k_node: np.ndarray      # (n,) penalty [N/m]


@dataclass(frozen=True, eq=False)
class Block:
    name: str
    kind: str                        # disc | facet | ligaments | follower
    level: str | None
    X0: np.ndarray                   # (np,3) reference world coordinates
    body: np.ndarray                 # (np,) -1 free, else body-table index
    local: np.ndarray                # (np,3) body-frame coordinates of attached points
    free: np.ndarray                 # (nf,) free point indices
    n_fe: int                        # points [0, n_fe) are the solid's nodes
    solid: object | None             # sim.fe.SolidModel
    strands: tuple                   # StrandSet (law, index into points)
    contact: ContactSpec | None
    mass: np.ndarray                 # (np,) lumped nodal mass [kg]
    point_damping: np.ndarray        # (np,) extra point damping [N s/m]
    stiffness_damping: float         # Rayleigh β [s]
    bodies: tuple[int, ...]          # carrier bodies touched (table indices, with unknowns), block rigid order
    att_dyn: np.ndarray              # attached point indices on bodies with unknowns (own or carrier's)
    att_slot: np.ndarray             # their block rigid slot (index into bodies)
    elements: tuple = ()             # point force elements (sim.forces.elements) summed on the points
    info: dict = field(default_factory=dict)
    fe_plan: object | None = None    # sim.fe.kernels.CompiledPlan of the solid (kernels="compiled"), else None
    tangent_pattern: TangentPattern | None = None   # fixed-pattern assembly maps (kernels="compiled"), else None

    @property
    def n_free(self) -> int:
        return int(self.free.size)

    @property
    def n_rigid(self) -> int:
        return 6 * len(self.bodies)


@dataclass(frozen=True, eq=False)
class SpineModel:
    mb: Multibody
    blocks: tuple[Block, ...]
    body_elements: tuple             # body force elements (gravity, ...) summed on the rigid unknowns
    options: SpineOptions
    frames: dict                     # vertebra -> (origin (3,), R0 (3,3)) load/segment frame at reference
    disc_area: dict                  # level -> disc mid-plane cross-section area [m²]
    disc_normal: dict                # level -> unit mid-plane normal (pointing up)
    disc_centre: dict                # level -> mid-plane centre [m]

    @property
    def n_rigid(self) -> int:
        return 6 * self.mb.n_bodies

    @property
    def n_free_dofs(self) -> int:
        return int(sum(3 * b.n_free for b in self.blocks))

    def block(self, name: str) -> Block:
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(name)

    def body_slot(self, name: str) -> int:
        return int(self.mb.dof_of_body[self.mb.body_index(name)])


# ------------------------------------------------------------------------------- helpers
def make_block(mb: Multibody, name, kind, level, X0, body, free, n_fe, solid, strands, contact, mass,
                  damping, beta, info, gravity: bool = True, strand_element=StrandElement, kernels: str = "numpy"):
    """A frozen block of points: free points (FE nodes, unknowns) and points attached to table bodies
    (body-frame coordinates from the reference positions), with its point force elements (solid,
    strands as ``strand_element``, nodal gravity, contact). ``bodies``: the carriers with unknowns
    the block touches (its rigid slots). ``kernels``: "compiled" builds the solid's compiled-kernel
    plan and the fixed-pattern assembly maps (:class:`~sim.forces.elements.TangentPattern`) once
    here (block fields, shared read-only by every evaluation) and gives the strands the compiled
    evaluator; "numpy" keeps the reference path (sparse sums and fancy indexing in the solver)."""
    if kernels not in KERNELS:
        raise ValueError(f"{name}: kernels must be one of {KERNELS}, got {kernels!r}")
    body = np.asarray(body, np.int64)
    local = np.zeros_like(X0)
    att = np.flatnonzero(body >= 0)
    local[att] = mb.local(body[att], X0[att])
    carriers = set(int(c) for c in mb.carrier[body[att]] if c >= 0)
    if contact is not None and mb.carrier[contact.body] == contact.body:
        carriers.add(int(contact.body))
    dyn = sorted(carriers)
    att_dyn = att[mb.carrier[body[att]] >= 0]
    slot = np.array([dyn.index(int(mb.carrier[b])) for b in body[att_dyn]], np.int64)
    compiled = kernels == "compiled"
    plan = compile_plan(solid) if (compiled and solid is not None) else None
    elements = []
    if solid is not None:
        elements.append(SolidElement("solid", solid, name, plan))
    for st in strands:
        elements.append(strand_element(st, evaluate_strands_compiled if compiled else evaluate_strands))
    if gravity and np.any(mass > 0):
        elements.append(NodalGravity(mass))
    if contact is not None:
        elements.append(ContactElement(contact.nodes, contact.body, contact.grid, contact.k_node))
    pattern = None
    if compiled:
        groups = [st.index for st in strands] + ([np.asarray(contact.nodes)[:, None]] if contact is not None else [])
        pattern = TangentPattern.build(len(X0), solid, groups, _point_dofs(free), _point_dofs(att_dyn))
    return Block(name, kind, level, X0, body, local, np.asarray(free, np.int64), n_fe, solid, tuple(strands), contact,
                 mass, damping, beta, tuple(dyn), att_dyn, slot, tuple(elements), info, plan, pattern)


def follower_points_mm(shift_mm=()) -> dict:
    """Follower guide particles (x, ±y, z) [mm] per vertebra: FOLLOWER_POINTS_MM with the sagittal
    shifts ``shift_mm`` ((vertebra, Δx [mm]), ...; a vertebra not named keeps its LSSBase.java particle)."""
    shift = dict(shift_mm)
    unknown = sorted(set(shift) - set(FOLLOWER_POINTS_MM))
    if unknown:
        raise ValueError(f"follower shift of unknown vertebra(e) {unknown}, expected some of {VERTEBRAE}")
    return {v: (x + float(shift.get(v, 0.0)), y, z) for v, (x, y, z) in FOLLOWER_POINTS_MM.items()}


def follower_block(mb: Multibody, verts, points_mm: dict, gravity: bool, kernels: str) -> Block:
    """The follower block: two constant-tension paths (left +y, right −y) through the guide particles
    ``points_mm`` of the vertebrae ``verts`` (top to bottom), half the follower force each."""
    pts, body = [], []
    for sgn in (+1.0, -1.0):                               # left, right
        for v in verts:
            x, y, z = points_mm[v]
            pts.append(np.array([x, sgn * y, z]) * 1e-3)
            body.append(VERTEBRAE.index(v))
    m = len(verts)
    idx = np.array([np.arange(m), np.arange(m, 2 * m)], np.int64)
    X0 = np.array(pts)
    return make_block(mb, "follower", "follower", None, X0, np.array(body), [], 0, None,
                      (StrandSet("FL", idx, ConstantTension(np.array([0.5, 0.5]))),), None,
                      np.zeros(2 * m), np.zeros(2 * m), 0.0, {"vertebrae": tuple(verts)}, gravity=gravity,
                      strand_element=FollowerPath, kernels=kernels)


def with_follower_shift(model: "SpineModel", shift_mm) -> "SpineModel":
    """A new model whose follower block runs through the guide particles shifted by ``shift_mm``
    ((vertebra, Δx [mm]), ...), everything else shared with ``model`` (the follower block has no free
    points and no stiffness at zero force, so states and the reference state of ``model`` stay
    valid). The multibody's ``FL_*`` marker frames (used by no force) keep the positions of ``model``."""
    blk = next((i for i, b in enumerate(model.blocks) if b.kind == "follower"), None)
    if blk is None:
        raise ValueError("the model has no follower block (SpineOptions.follower = False)")
    old = model.blocks[blk]
    new = follower_block(model.mb, old.info["vertebrae"], follower_points_mm(shift_mm), model.options.gravity,
                         model.options.kernels)
    blocks = model.blocks[:blk] + (new,) + model.blocks[blk + 1:]
    return dataclasses.replace(model, blocks=blocks,
                               options=dataclasses.replace(model.options, follower_x_shift_mm=tuple(shift_mm)))


def _point_dofs(points) -> np.ndarray:
    return (3 * np.asarray(points, np.int64)[:, None] + np.arange(3)).ravel()


_HEX_FACES = np.array([[0, 1, 2, 3], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


def _face_area(disc, nodes, n):
    """Area [m²] of the hex faces whose 4 nodes all lie in ``nodes``, projected on the unit normal n."""
    mask = np.zeros(len(disc.coords), bool)
    mask[nodes] = True
    F = np.asarray(disc.conn)[:, _HEX_FACES].reshape(-1, 4)
    F = F[mask[F].all(axis=1)]
    X = disc.coords
    a = 0.5 * np.cross(X[F[:, 2]] - X[F[:, 0]], X[F[:, 3]] - X[F[:, 1]])
    return float(np.abs(a @ n).sum())


def _disc_plane(disc):
    """Mid-plane (centre, upward normal) and cross-section area = mean of the bonded top and bottom
    face areas projected on the mid-plane (the endplate area used for IDP / (F/A))."""
    top = disc.coords[disc.top_nodes]
    bot = disc.coords[disc.bottom_nodes]

    def plane(P):
        c = P.mean(0)
        n = np.linalg.svd(P - c)[2][2]
        return c, n if n[2] > 0 else -n
    ct, nt = plane(top)
    cb, nb = plane(bot)
    n = nt + nb
    n /= np.linalg.norm(n)
    c = 0.5 * (ct + cb)
    area = 0.5 * (_face_area(disc, disc.top_nodes, n) + _face_area(disc, disc.bottom_nodes, n))
    return c, n, area


# ------------------------------------------------------------------------------------ build
def build_spine_model(data, options: SpineOptions = SpineOptions(), bodies: tuple | None = None,
                      frames: tuple = (), body_elements: tuple = (), gravity: np.ndarray | None = None) -> SpineModel:
    """Assemble the frozen model from the importer output (preprocessing.passive.passive_model).

    The active model extends it: ``bodies`` replaces the passive body table (it must begin with the
    rows of :data:`VERTEBRAE` in that order, which the blocks address by index; further rows such as
    the thorax or auxiliary bodies follow), ``frames`` adds Pinocchio point frames, ``body_elements``
    adds body force elements (muscles, FrameSpring, IAP) after gravity, ``gravity`` the world
    gravity vector (default: the ArtiSynth MechModel default of the passive model)."""
    levels = tuple(options.levels)
    for lv in levels:
        if lv not in LEVELS:
            raise ValueError(f"unknown level {lv!r}, expected one of {LEVELS}")
    if bodies is None:
        props = {v: mass_properties(data.vertebrae[v].whole, data.vertebrae[v].body) for v in VERTEBRAE}
        table = vertebra_bodies(props, options.dynamic)
    else:
        table = tuple(bodies)
    if tuple(b.name for b in table[:len(VERTEBRAE)]) != VERTEBRAE:
        raise ValueError(f"the body table must begin with {VERTEBRAE}, got {[b.name for b in table[:6]]}")
    verts_fl = [v for v in VERTEBRAE if any(v in LEVEL_BODIES[lv] for lv in levels)] if options.follower else []
    fpoints = follower_points_mm(options.follower_x_shift_mm)
    pframes = []
    for sgn, side in ((+1.0, "l"), (-1.0, "r")):
        for v in verts_fl:
            x, y, z = fpoints[v]
            if v in options.dynamic:
                pframes.append(PointFrame(f"FL_{v}_{side}", v, tuple(np.array([x, sgn * y, z]) * 1e-3)))
    for v in FRAME_AXES:
        if v in options.dynamic:
            # at the vertebral-body COM: the frame origin of the vertebra's row (vertebra_bodies)
            pframes.append(PointFrame(f"{v}_load_frame", v, tuple(table[VERTEBRAE.index(v)].origin_ref)))
    mb = build_multibody(table, tuple(pframes) + tuple(frames),
                         *(() if gravity is None else (np.asarray(gravity, float),)))
    G = options.gravity
    blocks = []
    disc_area, disc_normal, disc_centre = {}, {}, {}
    discs = {d.level: d for d in data.discs}
    mp = {}
    for lig in data.ligaments_mp:
        mp.setdefault(lig.level, []).append(lig)
    tables = tuple((np.asarray(data.fibre_tables[r].strain, float), np.asarray(data.fibre_tables[r].stress_pa, float))
                   for r in REGIONS)
    for lv in levels:
        d = discs[lv]
        up, lo = VERTEBRAE.index(d.upper), VERTEBRAE.index(d.lower)
        N = len(d.coords)
        mats = (fe.NP, fe.AN)
        solid = fe.prepare(d.coords, d.conn, "hex8", np.asarray(d.region, np.int64), mats,
                           element_ids=d.elem_ids, source=f"disc {lv}", volumetric=options.volumetric)
        body = -np.ones(N, np.int64)
        body[d.top_nodes] = up
        body[d.bottom_nodes] = lo
        X = [np.asarray(d.coords, float)]
        strands = []
        damping = np.zeros(N)
        if options.fibres:
            fr = np.array([f.radial_fraction for f in d.fibres])
            Ls = np.array([f.total_length_file_m for f in d.fibres])
            r_ref, areas = fibre_areas(d.volume_an_m3, fr, Ls)
            idx = np.vstack([f.node_index for f in d.fibres]).astype(np.int64)
            area = np.concatenate([np.full(len(f.node_index), a) for f, a in zip(d.fibres, areas)])
            region = np.concatenate([[REGIONS.index(r) for r in f.region] for f in d.fibres]).astype(np.int64)
            l0 = lengths(d.coords, idx)
            strands.append(StrandSet("CF", idx, TableLaw(l0, area, region, tables)))
            damping[np.unique(idx)] = FIBRE_NODE_DAMPING
        npts = N
        if options.ligaments:
            for lig in mp.get(lv, []):
                ns, m, _ = lig.points.shape
                mk = np.arange(npts, npts + 2 * ns)
                X.append(lig.points[:, 0, :])
                X.append(lig.points[:, -1, :])
                body = np.concatenate([body, np.full(ns, up), np.full(ns, lo)])
                idx = np.column_stack([mk[:ns], lig.interior_node_index, mk[ns:]]).astype(np.int64)
                npts += 2 * ns
                Xall = np.vstack(X)
                L_geo = lengths(Xall, idx)
                strands.append(StrandSet(lig.name, idx, UWLaw.from_geometry(L_geo, lig.eps_r, lig.eps_t, lig.k_N)))
        X0 = np.vstack(X)
        rho = np.where(np.asarray(d.region) == 0, NP_DENSITY, AN_DENSITY)
        mass = np.zeros(npts)
        mass[:N] = fe.lumped_mass(solid, rho, "equal")
        damp = np.zeros(npts)
        damp[:N] = damping
        c, n, area = _disc_plane(d)
        disc_area[lv], disc_normal[lv], disc_centre[lv] = area, n, c
        blocks.append(make_block(mb, f"disc {lv}", "disc", lv, X0, body, np.flatnonzero(body < 0), N, solid,
                                    strands, None, mass, damp, 0.0,
                                    {"np_nodes": np.asarray(d.np_nodes), "upper": d.upper, "lower": d.lower,
                                     "top_nodes": np.asarray(d.top_nodes), "bottom_nodes": np.asarray(d.bottom_nodes)},
                                    gravity=G, kernels=options.kernels))
    if options.facets:
        for fj in data.facets:
            if fj.level not in levels:
                continue
            fm = extruded_facet(fj.surface, fj.level, fj.side) if options.facet_variant == "v2_extruded" \
                else legacy_facet(fj)
            up, lo = VERTEBRAE.index(fj.upper), VERTEBRAE.index(fj.lower)
            solid = fe.prepare(fm.coords, fm.conn, "wedge6", np.zeros(len(fm.conn), np.int64), (fe.FACET,),
                               source=f"facet {fj.level}{fj.side} ({fm.variant})")
            body = -np.ones(len(fm.coords), np.int64)
            body[fm.attached] = up
            off = mb.origin_ref[lo]
            Y = fm.coords[fm.free] - off
            lo_box = Y.min(0) - options.sdf_margin_m
            hi_box = Y.max(0) + options.sdf_margin_m
            grid = build_sdf(fj.articular_process, lo_box, hi_box, options.sdf_spacing_m, off, options.sdf_cache_dir)
            cs = ContactSpec(fm.free.copy(), lo, grid, options.contact_stiffness_Pa_per_m * fm.contact_area)
            mass = fe.lumped_mass(solid, [FACET_DENSITY], "equal")
            blocks.append(make_block(mb, f"facet {fj.level}{fj.side}", "facet", fj.level, fm.coords, body,
                                        fm.free, len(fm.coords), solid, (), cs, mass, np.zeros(len(fm.coords)), 0.1,
                                        {"upper": fj.upper, "lower": fj.lower, "side": fj.side, "variant": fm.variant},
                                        gravity=G, kernels=options.kernels))
    if options.ligaments:
        for lv in levels:
            ligs = [lg for lg in data.ligaments_2p if lg.level == lv]
            if not ligs:
                continue
            P, body, strands = [], [], []
            npts = 0
            for lg in ligs:
                ns = len(lg.p_upper)
                P += [lg.p_upper, lg.p_lower]
                body += [np.full(ns, VERTEBRAE.index(lg.upper)), np.full(ns, VERTEBRAE.index(lg.lower))]
                idx = np.column_stack([np.arange(npts, npts + ns), np.arange(npts + ns, npts + 2 * ns)])
                npts += 2 * ns
                L_geo = np.linalg.norm(lg.p_upper - lg.p_lower, axis=1)
                strands.append(StrandSet(lg.name, idx, UWLaw.from_geometry(L_geo, lg.eps_r, lg.eps_t, lg.k_N)))
            X0 = np.vstack(P)
            blocks.append(make_block(mb, f"ligaments {lv}", "ligaments", lv, X0, np.concatenate(body), [], 0, None,
                                        strands, None, np.zeros(npts), np.zeros(npts), 0.0, {}, gravity=G,
                                        kernels=options.kernels))
    if options.follower:
        blocks.append(follower_block(mb, verts_fl, fpoints, G, options.kernels))
    load_frames = {}
    for v, (ax, az) in FRAME_AXES.items():
        Xa = np.asarray(ax, float); Xa /= np.linalg.norm(Xa)
        Za = np.asarray(az, float); Za -= Xa * (Za @ Xa); Za /= np.linalg.norm(Za)
        R0 = np.column_stack([Xa, np.cross(Za, Xa), Za])
        load_frames[v] = (mb.origin_ref[VERTEBRAE.index(v)].copy(), R0)
    elements = ((BodyGravity(),) if G else ()) + tuple(body_elements)
    return SpineModel(mb, tuple(blocks), elements, options, load_frames, disc_area, disc_normal, disc_centre)


def vertebra_bodies(props: dict, dynamic: tuple[str, ...]) -> tuple[Body, ...]:
    """Body table of the lumbar spine: L1…L5 dynamic (those in ``dynamic``; the others fixed), S1
    fixed. Each dynamic vertebra's joint parent is the next dynamic vertebra below it (or the
    ground); frame origin = vertebral-body COM; mass properties and damping (LSSBase.java l. 1884-1900) per row."""
    rows = []
    for k, v in enumerate(VERTEBRAE):
        mp = props[v]
        dyn = v in dynamic and v != "S1"
        below = [w for w in VERTEBRAE[k + 1:5] if w in dynamic]
        rows.append(Body(v, "dynamic" if dyn else "fixed", np.asarray(mp.body_com, float), mass=float(mp.mass),
                         com_ref=np.asarray(mp.com, float), inertia=np.asarray(mp.inertia, float),
                         damping=VERTEBRA_DAMPING.get(v, (0.0, 0.0)) if dyn else (0.0, 0.0),
                         parent=below[0] if (dyn and below) else None))
    return tuple(rows)
