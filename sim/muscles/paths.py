"""Musculotendon path topology and the frozen-piece path kinematics (Remus et al. 2023, Sect. 2.2).

A fascicle is an ordered list of body-fixed points (origin, via points, insertion) on the table bodies of
:mod:`sim.bodies.multibody`; consecutive points bound a *segment*. Via points act as frictionless pulleys
(ArtiSynth ``MultiPointSpring``: the force on a via point is ``F (u_out - u_in)``). Wrapping obstacles
(the lumbar wrapping cylinder and the two thoracic ellipsoids of Remus et al. 2023, Table 1) are carried by
table bodies; which segments may wrap follows the ArtiSynth OpenSim importer
(``artisynth.core.opensim.components.ForceSpringBase.createComponent``): a ``PathWrap`` range ``i j``
(1-based OpenSim point indices, ``-1 -1`` = whole path) becomes the zero-based point range ``(i-1, j-1)``
of ``MultiPointSpring.addWrappable``, and a segment is made wrappable only if its two points lie on
different bodies, with ``round(length / 2 mm)`` knots (``ForceSpringBase.getNumWrapPoints``).

Within a time step the path geometry is **frozen** (ArtiSynth ``MultiPointSpring``: wrap paths and A/B
points are recomputed only in ``postadvance``): the path is a set of straight *pieces* between body-fixed
points - origin, via points and the tangent points A/B of each contact, fixed on the obstacle's body - plus
a frozen wrapped length per fascicle (:class:`PathGeometry`, built in :mod:`sim.muscles.wrapping`). This
module evaluates such a geometry: lengths, the length Jacobian with respect to the absolute increments δ of
the dynamic bodies, the exact weighted second derivative, and length rates (``MultiPointSpring.computeLength``
/ ``computeLengthDot``; the wrapped arc adds no rate term).

Units: SI (m, rad). Points on fixed or prescribed bodies do not move with δ; a point on a welded body moves
with its carrier.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from preprocessing.core.errors import LSSInputError
from preprocessing.muscle_model.auxiliary_bodies import AuxiliaryBodySet
from sim.bodies.multibody import Kinematics, Multibody, skew

KINDS = ("cylinder", "ellipsoid")


def _ro(*arrays) -> None:
    for a in arrays:
        a.setflags(write=False)


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A wrapping obstacle carried by a table body (pose X_BO in that body's frame, SI units).

    * ``cylinder``: axis = local z, radius ``radius_m``; **infinite for wrapping** (ArtiSynth
      ``RigidCylinder``: the height affects only the mesh and inertia);
    * ``ellipsoid``: semi-axes ``semi_axes_m`` along local x, y, z (ArtiSynth ``RigidEllipsoid``).
    """

    name: str
    kind: str
    body: str
    R_BO: np.ndarray
    p_BO: np.ndarray
    radius_m: float = float("nan")
    semi_axes_m: np.ndarray | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"obstacle {self.name}: kind {self.kind!r} not in {KINDS}")
        R = np.array(self.R_BO, float).reshape(3, 3)
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ValueError(f"obstacle {self.name}: R_BO is not a rotation")
        object.__setattr__(self, "R_BO", R)
        object.__setattr__(self, "p_BO", np.array(self.p_BO, float).reshape(3))
        if self.kind == "cylinder":
            if not self.radius_m > 0:
                raise ValueError(f"obstacle {self.name}: cylinder needs a positive radius")
            ax = np.array([self.radius_m, self.radius_m, np.inf])
        else:
            ax = np.array(self.semi_axes_m, float).reshape(3)
            if not np.all(ax > 0) or not np.all(np.isfinite(ax)):
                raise ValueError(f"obstacle {self.name}: ellipsoid needs three positive semi-axes")
        object.__setattr__(self, "semi_axes_m", ax)
        _ro(self.R_BO, self.p_BO, self.semi_axes_m)

    @property
    def hessian_diag(self) -> np.ndarray:
        """Diagonal of the quadric H of the implicit surface xᵀHx = 1 in obstacle coordinates [1/m²]."""
        return 1.0 / self.semi_axes_m ** 2


def obstacles_from_table(aux: AuxiliaryBodySet, mb: Multibody, body_of: Mapping[str, str] | None = None,
                         names: Sequence[str] | None = None) -> tuple[Obstacle, ...]:
    """Obstacles from the auxiliary bodies of Remus et al. 2023, Table 1 (the validated rows of
    ``data/auxiliary_bodies.csv``, :func:`preprocessing.muscle_model.auxiliary_bodies.load_auxiliary_bodies`).

    The pose of each body is given in the world at the reference configuration; as every table body frame is
    world-aligned there with origin ``origin_ref``, X_BO = (R_WO, p_WO - origin_ref[body]). ``body_of``
    overrides the carrying body (e.g. a prescribed lumbar wrapping body instead of its parent, the sacrum).
    ``names``: bodies to use (default: those whose ``role`` starts with "wrap surface")."""
    if names is None:
        names = [b.name for b in aux if str(b.role).startswith("wrap surface")]
    body_of = dict(body_of or {})
    out = []
    for nm in names:
        try:
            ab = aux[nm]
        except KeyError:
            raise LSSInputError(aux.source, f"no auxiliary body named {nm!r}", location="column name") from None
        body = body_of.get(nm, ab.parent_body)
        if body not in mb.index:
            raise LSSInputError(aux.source, f"{nm}: body {body!r} is not in the body table", location="column parent_body",
                                expected=f"one of {sorted(mb.index)}")
        p = np.asarray(ab.translation_m, float) - mb.origin_ref[mb.index[body]]
        if ab.geometry == "cylinder":
            out.append(Obstacle(nm, "cylinder", body, ab.rotation, p, radius_m=float(ab.radius_m)))
        else:
            out.append(Obstacle(nm, "ellipsoid", body, ab.rotation, p, semi_axes_m=np.asarray(ab.semi_axes_m, float)))
    return tuple(out)


@dataclass(frozen=True)
class WrapSettings:
    """Knot-strand parameters (ArtiSynth ``MultiPointSpring`` defaults; knot spacing of the OpenSim importer).

    ``max_wrap_displacement_m``: None = ArtiSynth's ``computeDefaultMaxWrapDisplacement`` rule, a tenth of the
    model radius (here the radius of the bounding sphere of all path points), halved where an obstacle is
    thinner (half its smallest width below that value)."""

    knot_spacing_m: float = 0.002          # ForceSpringBase.getNumWrapPoints: round(d / 0.002)
    wrap_stiffness: float = 1.0            # K_w
    wrap_damping: float = -1.0             # D; < 0 -> 10 K_w
    contact_stiffness: float = 10.0        # K_c
    convergence_tol: float = 1e-5
    max_wrap_displacement_m: float | None = None
    initial_iterations: int = 100          # MultiPointSpring.preadvance at t = 0
    stiffness_margin_m: float = 1e-5       # free knots this close to a surface keep the contact stiffness
    line_search: bool = False              # ArtiSynth default true; see sim.muscles.wrapping (module doc)

    @property
    def damping(self) -> float:
        return 10.0 * self.wrap_stiffness if self.wrap_damping < 0 else self.wrap_damping


@dataclass(frozen=True, eq=False)
class PathSet:
    """Frozen path topology of m fascicles (built once by :func:`build_path_set`).

    Points (P): ``point_body`` (table body index), ``point_local`` (body-frame coordinates [m]),
    ``point_muscle``, ``point_is_via``; fascicle f owns points ``point_offset[f]:point_offset[f+1]``.
    Segments (S): ``seg_muscle``, ``seg_p0``/``seg_p1`` (global point indices), ``seg_wrap`` (index of the
    wrapped segment, -1 for a straight one). Wrapped segments (W): ``wseg_segment``, ``wseg_knots``,
    ``knot_offset`` (W+1,); candidate obstacles per wrapped segment as pairs ``pair_wseg``/``pair_obs``.
    ``wrap_specs[f]``: (obstacle index, first, last) with the zero-based point range (-1, -1 = whole path)."""

    names: tuple[str, ...]
    point_body: np.ndarray
    point_local: np.ndarray
    point_muscle: np.ndarray
    point_is_via: np.ndarray
    point_offset: np.ndarray
    obstacles: tuple[Obstacle, ...]
    obs_body: np.ndarray
    wrap_specs: tuple[tuple[tuple[int, int, int], ...], ...]
    seg_muscle: np.ndarray
    seg_p0: np.ndarray
    seg_p1: np.ndarray
    seg_wrap: np.ndarray
    wseg_segment: np.ndarray
    wseg_knots: np.ndarray
    knot_offset: np.ndarray
    pair_wseg: np.ndarray
    pair_obs: np.ndarray
    settings: WrapSettings
    max_wrap_displacement_m: float

    @property
    def n_muscles(self) -> int:
        return len(self.names)

    @property
    def n_wrapped_segments(self) -> int:
        return len(self.wseg_segment)

    @property
    def n_knots(self) -> int:
        return int(self.knot_offset[-1])

    def index(self, name: str) -> int:
        return self.names.index(name)


def _parse_wraps(text, fascicle: str, obs_index: Mapping[str, int], source: str):
    if not isinstance(text, str) or not text.strip():
        return ()
    out = []
    for w in text.split(";"):
        if not w:
            continue
        parts = w.split(":")
        if len(parts) != 3:
            raise LSSInputError(source, f"fascicle {fascicle}: wrap entry {w!r}", location="column wrap_surfaces",
                                expected="obstacle:first:last")
        name, i, j = parts
        if name not in obs_index:
            raise LSSInputError(source, f"fascicle {fascicle}: unknown obstacle {name!r}", location="column wrap_surfaces",
                                expected=f"one of {sorted(obs_index)}")
        try:
            i, j = int(i), int(j)
        except ValueError:
            raise LSSInputError(source, f"fascicle {fascicle}: wrap range {w!r}", location="column wrap_surfaces",
                                expected="integer point indices") from None
        # OpenSim PathWrap range is 1-based, -1 -1 = whole path (ForceSpringBase: pntIdx-- unless -1);
        # MultiPointSpring.indexOfWrappable: a negative or reversed range means the whole path
        i0 = i - 1 if i != -1 else -1
        j0 = j - 1 if j != -1 else -1
        if i0 < 0 or j0 < 0 or i0 > j0:
            i0, j0 = -1, -1
        out.append((obs_index[name], i0, j0))
    return tuple(out)


def _as_bool(v) -> bool:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    return str(v).strip().lower() in ("true", "1", "yes")


def build_path_set(table: pd.DataFrame, mb: Multibody, obstacles: Sequence[Obstacle] = (),
                   settings: WrapSettings = WrapSettings(), source: str = "muscle table") -> PathSet:
    """Path topology from muscle-table rows (one row per path point: ``fascicle, point_index, n_points, body,
    is_via, x_m, y_m, z_m, wrap_surfaces``; reference-configuration world coordinates).

    Bad rows raise :class:`LSSInputError` naming the fascicle and the column."""
    obstacles = tuple(obstacles)
    obs_index = {o.name: k for k, o in enumerate(obstacles)}
    if len(obs_index) != len(obstacles):
        raise ValueError("duplicate obstacle names")
    for o in obstacles:
        if o.body not in mb.index:
            raise LSSInputError(source, f"obstacle {o.name}: body {o.body!r} not in the body table",
                                location="obstacle body", expected=f"one of {sorted(mb.index)}")
    for col in ("fascicle", "point_index", "body", "x_m", "y_m", "z_m"):
        if col not in table.columns:
            raise LSSInputError(source, f"column {col} missing", location=f"column {col}")
    names = list(dict.fromkeys(str(f) for f in table["fascicle"]))
    groups = {n: g for n, g in table.groupby(table["fascicle"].astype(str), sort=False)}
    pb, pl, pm, pv, off = [], [], [], [], [0]
    specs = []
    for fi, name in enumerate(names):
        g = groups[name]
        idx = g["point_index"].astype(int).to_numpy()
        if len(set(idx)) != len(idx):
            raise LSSInputError(source, f"fascicle {name}: duplicate point index", location="column point_index",
                                expected="each point index once per fascicle")
        if sorted(idx) != list(range(len(idx))):
            raise LSSInputError(source, f"fascicle {name}: point indices {sorted(idx)}", location="column point_index",
                                expected=f"0..{len(idx) - 1}")
        if len(idx) < 2:
            raise LSSInputError(source, f"fascicle {name}: {len(idx)} point", location="column point_index",
                                expected="at least two points")
        if "n_points" in g.columns and not np.all(g["n_points"].astype(int).to_numpy() == len(idx)):
            raise LSSInputError(source, f"fascicle {name}: n_points disagrees with the rows", location="column n_points",
                                expected=str(len(idx)))
        g = g.iloc[np.argsort(idx)]
        for b in g["body"].astype(str):
            if b not in mb.index:
                raise LSSInputError(source, f"fascicle {name}: unknown body {b!r}", location="column body",
                                    expected=f"one of {sorted(mb.index)}")
        bodies = np.array([mb.index[b] for b in g["body"].astype(str)])
        xyz = g[["x_m", "y_m", "z_m"]].to_numpy(float)
        if not np.all(np.isfinite(xyz)):
            raise LSSInputError(source, f"fascicle {name}: non-finite coordinate", location="columns x_m, y_m, z_m")
        ws = g["wrap_surfaces"].tolist() if "wrap_surfaces" in g.columns else [""]
        ws = ["" if not isinstance(w, str) else w for w in ws]
        if len(set(ws)) != 1:
            raise LSSInputError(source, f"fascicle {name}: wrap surfaces differ between its rows",
                                location="column wrap_surfaces", expected="one value per fascicle")
        specs.append(_parse_wraps(ws[0], name, obs_index, source))
        pb.append(bodies)
        pl.append(xyz - mb.origin_ref[bodies])
        pm.append(np.full(len(idx), fi))
        pv.append(np.array([_as_bool(v) for v in g["is_via"]]) if "is_via" in g.columns else np.zeros(len(idx), bool))
        off.append(off[-1] + len(idx))
    point_body = np.concatenate(pb).astype(np.int64)
    point_local = np.concatenate(pl)
    point_world = point_local + mb.origin_ref[point_body]
    point_muscle = np.concatenate(pm).astype(np.int64)
    point_offset = np.array(off, dtype=np.int64)
    seg_m, seg0, seg1, segw = [], [], [], []
    wseg, wknots, pair_w, pair_o = [], [], [], []
    for fi in range(len(names)):
        a, b = point_offset[fi], point_offset[fi + 1]
        for s in range(1, b - a):
            i0, i1 = a + s - 1, a + s
            # MultiPointSpring: a wrappable applies to segment s (ending at point s) if its range is the
            # whole path or first < s <= last
            obs = sorted({k for k, lo, hi in specs[fi] if lo == -1 or (lo < s <= hi)})
            wrappable = bool(obs) and point_body[i0] != point_body[i1]
            seg_m.append(fi)
            seg0.append(i0)
            seg1.append(i1)
            if wrappable:
                w = len(wseg)
                segw.append(w)
                wseg.append(len(seg_m) - 1)
                d = float(np.linalg.norm(point_world[i1] - point_world[i0]))
                m = int(round(d / settings.knot_spacing_m))
                if m <= 0:                      # MultiPointSpring: numKnots <= 0 -> wrapKnotDensity 50 / m
                    m = max(1, int(50.0 * d))
                wknots.append(m)
                for k in obs:
                    pair_w.append(w)
                    pair_o.append(k)
            else:
                segw.append(-1)
    wknots = np.array(wknots, dtype=np.int64)
    knot_offset = np.concatenate([[0], np.cumsum(wknots)]).astype(np.int64)
    if settings.max_wrap_displacement_m is not None:
        maxd = float(settings.max_wrap_displacement_m)
    else:
        c = 0.5 * (point_world.min(0) + point_world.max(0))
        maxd = float(np.linalg.norm(point_world - c, axis=1).max()) / 10.0
        for o in obstacles:
            w = np.min(np.where(np.isfinite(o.semi_axes_m), o.semi_axes_m, np.inf))   # half the smallest width
            if w < maxd:
                maxd = w / 2.0
    arrays = dict(point_body=point_body, point_local=point_local, point_muscle=point_muscle,
                  point_is_via=np.concatenate(pv), point_offset=point_offset,
                  obs_body=np.array([mb.index[o.body] for o in obstacles], dtype=np.int64),
                  seg_muscle=np.array(seg_m, np.int64), seg_p0=np.array(seg0, np.int64), seg_p1=np.array(seg1, np.int64),
                  seg_wrap=np.array(segw, np.int64), wseg_segment=np.array(wseg, np.int64), wseg_knots=wknots,
                  knot_offset=knot_offset, pair_wseg=np.array(pair_w, np.int64), pair_obs=np.array(pair_o, np.int64))
    _ro(*arrays.values())
    return PathSet(names=tuple(names), obstacles=obstacles, wrap_specs=tuple(specs), settings=settings,
                   max_wrap_displacement_m=maxd, **arrays)


@dataclass(frozen=True, eq=False)
class PathGeometry:
    """One step's frozen path: straight pieces between body-fixed points plus a frozen extra length.

    Per piece: ``piece_muscle``, start ``piece_body0``/``piece_r0`` and end ``piece_body1``/``piece_r1``
    (table body index, body-frame coordinates [m]). ``extra_length_m`` (m,): the wrapped length not carried
    by the pieces (knot-polyline length minus the pieces' lengths at the wrap solve; 0 without contact)."""

    n_muscles: int
    piece_muscle: np.ndarray
    piece_body0: np.ndarray
    piece_r0: np.ndarray
    piece_body1: np.ndarray
    piece_r1: np.ndarray
    extra_length_m: np.ndarray

    def __post_init__(self):
        _ro(self.piece_muscle, self.piece_body0, self.piece_r0, self.piece_body1, self.piece_r1, self.extra_length_m)


def straight_geometry(paths: PathSet) -> PathGeometry:
    """The unwrapped path: one piece per segment, no extra length."""
    return PathGeometry(paths.n_muscles, paths.seg_muscle.copy(), paths.point_body[paths.seg_p0].copy(),
                        paths.point_local[paths.seg_p0].copy(), paths.point_body[paths.seg_p1].copy(),
                        paths.point_local[paths.seg_p1].copy(), np.zeros(paths.n_muscles))


@dataclass(frozen=True, eq=False)
class PathEval:
    """Frozen-piece path kinematics at one configuration (SI units).

    ``lengths`` (m,); ``piece_u`` (Np,3) unit vectors start → end; ``piece_length`` (Np,); ``J_l`` (m, 6n):
    ∂l/∂δ for absolute increments δ of the dynamic bodies; ``H`` (6n,6n): Σ_i F_i ∂²l_i/∂δ² (or None)."""

    lengths: np.ndarray
    piece_u: np.ndarray
    piece_length: np.ndarray
    p0_W: np.ndarray
    p1_W: np.ndarray
    J_l: np.ndarray
    H: np.ndarray | None


def _ends(geom: PathGeometry, mb: Multibody, kin: Kinematics, body: np.ndarray, r: np.ndarray):
    p = kin.p_WB[body] + np.einsum("nij,nj->ni", kin.R_WB[body], r)
    dof = mb.dof_of_body[body]
    car = mb.carrier[body]
    arm = p - kin.p_WB[np.where(car >= 0, car, 0)]
    return p, dof, arm


def evaluate_paths(geom: PathGeometry, mb: Multibody, kin: Kinematics, tangent: bool = False,
                   weights: np.ndarray | None = None) -> PathEval:
    """Lengths, unit vectors, J_l and (``tangent`` and ``weights``) Σ F_i ∂²l_i/∂δ², vectorised over pieces.

    A body-fixed point p on a body with carrier c moves under the exact increment rule
    (R_c ← exp(δθ) R_c, p_c ← p_c + δp) as p(δ) = p_c + δp + exp(δθ) a with a = p − p_c, so
    ∂p/∂δ = [I, −[a]×] and wᵀ∂²p/∂δθ² = ½(w aᵀ + a wᵀ) − (w·a) I. With l = |p1 − p0| and u its unit vector,
    ∂l/∂δ = uᵀ(∂p1/∂δ − ∂p0/∂δ) and
    ∂²l/∂δ² = (∂d/∂δ)ᵀ (I − u uᵀ)/l (∂d/∂δ) + uᵀ∂²p1/∂δ² − uᵀ∂²p0/∂δ² (d = p1 − p0), which is symmetric."""
    n = mb.n_bodies
    m = geom.n_muscles
    p0, dof0, a0 = _ends(geom, mb, kin, geom.piece_body0, geom.piece_r0)
    p1, dof1, a1 = _ends(geom, mb, kin, geom.piece_body1, geom.piece_r1)
    d = p1 - p0
    L = np.linalg.norm(d, axis=1)
    Ls = np.where(L > 0, L, 1.0)
    u = d / Ls[:, None]
    lengths = np.bincount(geom.piece_muscle, L, minlength=m) + geom.extra_length_m
    J = np.zeros((m, n, 6))
    for dof, a, sgn in ((dof1, a1, 1.0), (dof0, a0, -1.0)):
        mv = dof >= 0
        if np.any(mv):
            row = np.concatenate([u[mv], np.cross(a[mv], u[mv])], axis=1) * sgn
            np.add.at(J, (geom.piece_muscle[mv], dof[mv]), row)
    J = J.reshape(m, 6 * n)
    pe = PathEval(lengths, u, L, p0, p1, J, None)
    if tangent and weights is not None:
        pe = dataclasses.replace(pe, H=path_hessian(geom, mb, kin, pe, weights))
    return pe


def path_hessian(geom: PathGeometry, mb: Multibody, kin: Kinematics, pe: PathEval, weights: np.ndarray) -> np.ndarray:
    """Σ_i F_i ∂²l_i/∂δ² (6n, 6n) from an existing evaluation ``pe`` of ``geom`` at ``kin`` (the formula of
    :func:`evaluate_paths`), without recomputing the pieces."""
    n = mb.n_bodies
    L, u = pe.piece_length, pe.piece_u
    Ls = np.where(L > 0, L, 1.0)
    dof1, dof0 = mb.dof_of_body[geom.piece_body1], mb.dof_of_body[geom.piece_body0]
    c1, c0 = mb.carrier[geom.piece_body1], mb.carrier[geom.piece_body0]
    a1 = pe.p1_W - kin.p_WB[np.where(c1 >= 0, c1, 0)]
    a0 = pe.p0_W - kin.p_WB[np.where(c0 >= 0, c0, 0)]
    F = np.asarray(weights, float)[geom.piece_muscle]
    Np = len(L)
    G = np.zeros((Np, 3, 12))                      # ∂d/∂[δ_dof1; δ_dof0]
    I3 = np.broadcast_to(np.eye(3), (Np, 3, 3))
    m1 = (dof1 >= 0)[:, None, None]
    m0 = (dof0 >= 0)[:, None, None]
    G[:, :, 0:3] = I3 * m1
    G[:, :, 3:6] = -skew(a1) * m1
    G[:, :, 6:9] = -I3 * m0
    G[:, :, 9:12] = skew(a0) * m0
    P = (np.eye(3)[None] - u[:, :, None] * u[:, None, :]) / Ls[:, None, None]
    Hp = np.einsum("nki,nkl,nlj->nij", G, P, G, optimize=True)
    for off, a, w, mk in ((3, a1, u, dof1 >= 0), (9, a0, -u, dof0 >= 0)):
        wa = w[:, :, None] * a[:, None, :]
        T = 0.5 * (wa + np.swapaxes(wa, 1, 2)) - np.einsum("ni,ni->n", w, a)[:, None, None] * np.eye(3)[None]
        Hp[:, off:off + 3, off:off + 3] += T * mk[:, None, None]
    Hp *= (F * (L > 0))[:, None, None]
    idx = np.concatenate([6 * np.maximum(dof1, 0)[:, None] + np.arange(6)[None],
                          6 * np.maximum(dof0, 0)[:, None] + np.arange(6)[None]], axis=1)
    keep = np.concatenate([np.repeat((dof1 >= 0)[:, None], 6, 1), np.repeat((dof0 >= 0)[:, None], 6, 1)], axis=1)
    Hp *= keep[:, :, None] * keep[:, None, :]
    flat = (idx[:, :, None] * (6 * n) + idx[:, None, :]).ravel()
    return np.bincount(flat, Hp.ravel(), minlength=36 * n * n).reshape(6 * n, 6 * n)



def length_rates(geom: PathGeometry, mb: Multibody, kin: Kinematics, V: np.ndarray) -> np.ndarray:
    """l̇ (m,) for absolute twists V (6n,) = (v, ω) per dynamic body at its frame origin, world axes:
    l̇ = Σ_pieces uᵀ(v_end − v_start) with body-fixed end points (MultiPointSpring.computeLengthDot; the
    frozen wrapped arc adds no rate term)."""
    return evaluate_paths(geom, mb, kin).J_l @ np.asarray(V, float)
