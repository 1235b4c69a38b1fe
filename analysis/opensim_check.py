"""Independent check of the model's musculotendon lengths and moment arms with OpenSim (the ``.osim`` export).

The exported model (:mod:`preprocessing.muscle_model.osim_export`) welds every body at the neutral pose. A
*posable variant* is written per level (XML edit of a copy, :func:`posable_variant`):

* the block above the level (L4 for L4/5, L5 for L5/S1, and everything welded above it) is attached to the
  vertebra below by a ``BallJoint`` whose parent and child frames sit at the disc mid-plane centre (world
  axes): its three coordinates are body-fixed x-y-z rotations, so a single non-zero coordinate is a
  rotation about that world axis through the centre, the motion of :mod:`sim.muscles.moment_arms`;
* the kinematic bodies of the model, the abdominal plate (AP) and the lumbar wrapping body, get a
  ``FreeJoint`` to the ground; their six coordinates are set from the model's poses
  (:func:`set_free_body`) - so OpenSim sees exactly the model's geometry, including the prescribed motion
  (the exported file welds both to the sacrum);
* the dynamic abdominal plate AP_IAP of the model (where the EO, IO and TA plate points sit, Remus et al.
  2023 Sect. 2.5) is added as a body welded to the block (it moves rigidly with the block in the posing of
  :mod:`sim.muscles.moment_arms`), and every path point is re-attached to the body the model uses.

Compared (:func:`compare_level`): lengths at the poses; the total moment arm −dl/dθ by central
differences of ``GeometryPath.getLength`` with the same step and the kinematic bodies following the model
(model: method ``central``); OpenSim's ``Muscle.computeMomentArm`` about the ball coordinate (the
kinematic bodies held; model: ``central_fixed_prescribed``). OpenSim wraps analytically (``WrapCylinder``,
finite length; ``WrapEllipsoid`` hybrid method), the model with the ArtiSynth knot strand
(:mod:`sim.muscles.wrapping`).

OpenSim is an optional dependency (the ``test`` extra, installed by the Makefile): without it the
active-model stage writes the model's moment arms and states that the OpenSim check was not run.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from sim.bodies.multibody import Kinematics, Multibody
from sim.muscles.moment_arms import AXES, LEVEL_BLOCK, PoseSample, block_bodies, posed_kinematics
from sim.muscles.paths import PathSet

try:                                   # optional dependency (the ``test`` extra the Makefile installs)
    import opensim
except ImportError:                    # pragma: no cover - depends on the environment
    opensim = None


def available() -> bool:
    """Whether the OpenSim Python package is importable (the check is skipped with a note otherwise)."""
    return opensim is not None


#: model (body table) name -> exported body name
OSIM_BODY = {"S1": "sacrum", "lumbar_wrap": "lumbar_wrapping_body"}
#: kinematic (prescribed) bodies of the model given a FreeJoint in the variant
FREE_BODIES = ("abdominal_plate", "lumbar_wrap")
AXIS_COORD = {"lateral_bending": 0, "flexion": 1, "axial_rotation": 2}
FREE_BODY_MASS_KG = 1e-3
BELOW = {"L12": "L2", "L23": "L3", "L34": "L4", "L45": "L5", "L51": "sacrum"}


def osim_body(name: str) -> str:
    return OSIM_BODY.get(name, name)


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrib) -> ET.Element:
    e = ET.SubElement(parent, tag, attrib)
    if text is not None:
        e.text = text
    return e


def _v(x) -> str:
    return " ".join(repr(float(a)) for a in x)


def _joint(objs: ET.Element, kind: str, name: str, child: str, parent: str, at: Sequence[float],
           coords: Sequence[str] = ()) -> None:
    j = _sub(objs, kind, name=name)
    _sub(j, "socket_parent_frame", f"{parent}_offset")
    _sub(j, "socket_child_frame", f"{child}_offset")
    if coords:
        cs = _sub(j, "coordinates")
        for c in coords:
            e = _sub(cs, "Coordinate", name=c)
            _sub(e, "default_value", "0")
            _sub(e, "range", "-10 10")
            _sub(e, "clamped", "false")
    frames = _sub(j, "frames")
    for fr, path in ((f"{parent}_offset", "/ground" if parent == "ground" else f"/bodyset/{parent}"),
                     (f"{child}_offset", f"/bodyset/{child}")):
        f = _sub(frames, "PhysicalOffsetFrame", name=fr)
        _sub(f, "socket_parent", path)
        _sub(f, "translation", _v(at))
        _sub(f, "orientation", "0 0 0")


def ball_coordinates(level: str) -> tuple[str, str, str]:
    return tuple(f"{level}_r{a}" for a in "xyz")


def free_coordinates(body: str) -> tuple[str, ...]:
    return tuple(f"{osim_body(body)}_{c}" for c in ("rx", "ry", "rz", "tx", "ty", "tz"))


def free_bodies(mb: Multibody) -> tuple[str, ...]:
    """The kinematic bodies of :data:`FREE_BODIES` that are prescribed in ``mb``."""
    return tuple(b for b in FREE_BODIES if b in mb.index and mb.body(b).kind == "prescribed")


def posable_variant(src: str | Path, dst: str | Path, level: str, centre: np.ndarray, paths: PathSet,
                    mb: Multibody) -> None:
    """Write the posable variant of the exported model ``src`` for ``level`` to ``dst`` (module doc)."""
    free = free_bodies(mb)
    root = ET.parse(src).getroot()
    model = root.find("Model")
    block_root = LEVEL_BLOCK[level][-1]
    below = BELOW[level]
    joints = model.find("JointSet/objects")
    for j in list(joints):
        child = j.find("socket_child_frame").text.removesuffix("_offset")
        if child == block_root or child in (osim_body(b) for b in free):
            joints.remove(j)
    _joint(joints, "BallJoint", f"{block_root}_to_{below}", block_root, below, centre, ball_coordinates(level))
    for b in free:
        _joint(joints, "FreeJoint", f"{osim_body(b)}_to_ground", osim_body(b), "ground", (0.0, 0.0, 0.0),
               free_coordinates(b))
    bodies = model.find("BodySet/objects")
    for b in bodies:      # OpenSim rejects massless bodies on a FreeJoint; kinematics only, any mass will do
        if b.get("name") in (osim_body(x) for x in free) and float(b.find("mass").text) <= 0:
            b.find("mass").text = repr(FREE_BODY_MASS_KG)
            b.find("inertia").text = _v([FREE_BODY_MASS_KG * 1e-4] * 3 + [0.0] * 3)
    if "AP_IAP" in mb.index and not any(b.get("name") == "AP_IAP" for b in bodies):
        b = _sub(bodies, "Body", name="AP_IAP")
        _sub(b, "mass", "0")
        _sub(b, "mass_center", "0 0 0")
        _sub(b, "inertia", "0 0 0 0 0 0")
        _joint(joints, "WeldJoint", f"AP_IAP_to_{block_root}", "AP_IAP", block_root, (0.0, 0.0, 0.0))
    index = {n: i for i, n in enumerate(paths.names)}
    for mus in model.find("ForceSet/objects"):
        name = mus.get("name")
        if name not in index:
            continue
        f = index[name]
        a = paths.point_offset[f]
        pts = mus.findall("GeometryPath/PathPointSet/objects/PathPoint")
        if len(pts) != paths.point_offset[f + 1] - a:
            raise ValueError(f"{src}: {name}: {len(pts)} path points, the model has {paths.point_offset[f + 1] - a}")
        for k, p in enumerate(pts):
            p.find("socket_parent_frame").text = f"/bodyset/{osim_body(mb.bodies[paths.point_body[a + k]].name)}"
    ET.ElementTree(root).write(dst, encoding="UTF-8", xml_declaration=True)


class PosableModel:
    """An initialised OpenSim variant (work object of one check; not shared)."""

    def __init__(self, path: str | Path, level: str, mb: Multibody):
        self.model = opensim.Model(str(path))
        self.state = self.model.initSystem()
        self.level = level
        self.mb = mb
        cs = self.model.getCoordinateSet()
        self.ball = [cs.get(c) for c in ball_coordinates(level)]
        self.free = {b: [cs.get(c) for c in free_coordinates(b)] for b in free_bodies(mb)}
        ms = self.model.getMuscles()
        self.muscles = {ms.get(i).getName(): ms.get(i) for i in range(ms.getSize())}

    def set_pose(self, axis: str, angle_rad: float, kin: Kinematics) -> None:
        """Ball coordinates (one rotation about ``axis``) and the free bodies at the poses of ``kin``."""
        for c in self.ball:
            c.setValue(self.state, 0.0, False)
        self.ball[AXIS_COORD[axis]].setValue(self.state, float(angle_rad), False)
        for b in self.free:
            set_free_body(self.free[b], self.state, self.mb, kin, b)
        self.model.realizePosition(self.state)

    def lengths(self, names: Sequence[str]) -> np.ndarray:
        return np.array([self.muscles[n].getLength(self.state) for n in names])

    def moment_arms(self, names: Sequence[str], axis: str) -> np.ndarray:
        c = self.ball[AXIS_COORD[axis]]
        return np.array([self.muscles[n].computeMomentArm(self.state, c) for n in names])

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        X = self.model.getBodySet().get(osim_body(name)).getTransformInGround(self.state)
        R = np.array([[X.R().get(i, j) for j in range(3)] for i in range(3)])
        p = np.array([X.p().get(i) for i in range(3)])
        return R, p


def set_free_body(coords, state, mb: Multibody, kin: Kinematics, body: str) -> None:
    """FreeJoint coordinates (body-fixed x-y-z angles, translation) of the exported body whose frame is the
    world frame at the reference: R = R_WB, t = p_WB − R_WB origin_ref (a point x_ref maps to R x_ref + t)."""
    b = mb.index[body]
    R = kin.R_WB[b]
    t = kin.p_WB[b] - R @ mb.origin_ref[b]
    ang = Rotation.from_matrix(R).as_euler("XYZ")
    for c, v in zip(coords, np.r_[ang, t]):
        c.setValue(state, float(v), False)


def compare_level(variant: str | Path, paths: PathSet, mb: Multibody, level: str,
                  centre: np.ndarray, samples: Sequence[PoseSample], step_deg: float, groups: Sequence[str],
                  carried: Sequence[str] = ("AP_IAP",)) -> pd.DataFrame:
    """OpenSim lengths and moment arms at the poses of ``samples`` (from :func:`sim.muscles.moment_arms.pose_sweep`
    of this level) next to the model's: columns fascicle, group, wrapped, axis, pose_deg, quantity
    (length | moment_arm_total | moment_arm_held), model, opensim, diff (model − OpenSim) [m]."""
    pm = PosableModel(variant, level, mb)
    data = mb.model.createData()
    block = block_bodies(mb, level, carried)
    names = list(paths.names)
    wrapped = np.zeros(paths.n_muscles, bool)
    wrapped[paths.seg_muscle[paths.wseg_segment]] = True
    h = np.deg2rad(step_deg)
    rows = []
    for s in samples:
        th = np.deg2rad(s.pose_deg)
        pm.set_pose(s.axis, th, s.kin)
        L0 = pm.lengths(names)
        held = pm.moment_arms(names, s.axis)
        Lpm = []
        for sg in (1.0, -1.0):
            k = posed_kinematics(mb, data, s.kin, block, centre, AXES[s.axis], sg * h)
            pm.set_pose(s.axis, th + sg * h, k)
            Lpm.append(pm.lengths(names))
        total = -(Lpm[0] - Lpm[1]) / (2 * h)
        for q, mod, osv in (("length", s.lengths, L0), ("moment_arm_total", s.arms["central"], total),
                            ("moment_arm_held", s.arms["central_fixed_prescribed"], held)):
            rows.append(pd.DataFrame({"fascicle": names, "group": list(groups), "wrapped": wrapped, "level": level,
                                      "axis": s.axis, "pose_deg": s.pose_deg, "quantity": q, "model": mod,
                                      "opensim": osv, "diff": mod - osv, "point_inside": s.point_inside}))
    return pd.concat(rows, ignore_index=True)


def summary(comparison: pd.DataFrame) -> pd.DataFrame:
    """Median and max |diff| [m] per quantity, level, axis, wrapped flag, point-inside flag and group."""
    c = comparison.assign(absdiff=comparison["diff"].abs())
    return (c.groupby(["quantity", "level", "axis", "wrapped", "point_inside", "group"])["absdiff"]
            .agg(n="size", median="median", max="max").reset_index())


def check_free_bodies(pm: PosableModel, kin: Kinematics) -> float:
    """Largest pose mismatch (rotation [rad] + translation [m] of the reference world point) between the
    variant's free bodies and the model's poses (a consistency check of :func:`set_free_body`)."""
    err = 0.0
    for b in pm.free:
        R, p = pm.body_pose(b)
        i = pm.mb.index[b]
        err = max(err, float(np.abs(R - kin.R_WB[i]).max()),
                  float(np.abs(p + R @ pm.mb.origin_ref[i] - kin.p_WB[i]).max()))
    return err
