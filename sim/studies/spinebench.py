"""SpineBench in vitro tests (farghea/SpineBench, CC BY-NC 4.0) mapped to simulations of the passive model.

**Measurements.** Every data row of a test is one measurement: a quantity (one-sided rotation at
peak moment, range flexion+extension / left+right, IDP, IDP increase, facet force per joint, disc
compression, posture change under a follower load) at a level (or a pool of levels whose model
values are averaged) under a load read from the row (``x``: direction; ``load``: moment, preload;
``level``; ``side``). A row the model cannot answer gets ``applicable = False`` and the reason
(specimen not intact, thoracic level, neutral zone, unknown or displacement-controlled protocol,
quantity not available in the model, ...). The rules are in :func:`plan` and docs/spinebench.md;
the protocol text (``how_to_simulate``) is kept for the report, the mapping reads the structured fields.

**Model.** The segment or segment range of the specimen (``levels``; for multi-segment specimens
the range named in the test id, e.g. ``L2L3_in_L1L4`` → L1–L4) is built with
``SpineOptions.levels``; its lowest vertebra is fixed (S1 always is), the others are dynamic, the
moment acts on the top vertebra about an axis of its load frame (``moment_in_load_frame``) as in
sim.studies.checks / sim.studies.rom. Preloads: the model's follower path
(``LoadCase.follower_N``) or an axial compression = a world-fixed force at the centre of the top
disc along its mid-plane normal (``PointForce``, as ``compression_check``). A thoracic top vertebra
of a specimen (T12–S1) is left out (L1–S1 simulated; noted).

**Simulations.** Measurements that share model, preload and direction share one
:class:`Simulation`: a moment ramp from 0 to the largest moment asked for, recording every moment
asked for plus intermediate increments (``max_increment_Nm``); or a preload ramp (no moment) to the
largest preload, recording every preload asked for (``max_increment_N``). With a follower preload
the follower is applied first and held (``follower_ramped=False``) while λ ramps the moment; with an
axial preload the compression is applied first and the moment is then stepped at λ = 1 with one
load case per increment (the load types ramp every point force with λ).
"""
from __future__ import annotations

import dataclasses
import logging
import math
import re
import time
from dataclasses import dataclass, field

import numpy as np

from preprocessing.spinebench.reader import DataRow, SpineBenchTest
from sim.bodies.multibody import kinematics
from sim.forces.elements import StepInputs
from sim.forces.loads import LoadCase, PointForce, moment_in_load_frame
from sim.model.outputs import cardan_yxz, summarise
from sim.model.spine import LEVEL_BODIES, LEVELS, VERTEBRAE, SpineOptions, build_spine_model
from sim.solver.newton import SolverOptions, assemble, new_workspace, reference_state, solve_static
from sim.studies.parallel import run_each

log = logging.getLogger(__name__)

#: moment direction -> (rotation component: 0 flexion, 1 lateral bending, 2 axial rotation; sign of the
#: one-sided rotation), sim.model.outputs sign conventions
DIRECTION_AXIS = {"flexion": (0, 1.0), "extension": (0, -1.0), "right_lateral_bending": (1, 1.0),
                  "left_lateral_bending": (1, -1.0), "left_axial_rotation": (2, 1.0),
                  "right_axial_rotation": (2, -1.0)}
_PAIRS = {"fe": ("flexion", "extension"), "lb": ("left_lateral_bending", "right_lateral_bending"),
          "ar": ("left_axial_rotation", "right_axial_rotation")}

#: condition words of a specimen the intact model does not represent
NOT_INTACT = ("injur", "nucleotomy", "denucleation", "resection", "w/o", "removed", "sectioning", "fusion",
              "implant", "instrument", "stiffened", "rib cage", "fixat", "creep")
#: patterns of load texts that are not a pure moment / follower / axial compression at a stated magnitude
LOAD_REJECT = (r"\bdeg", r"\bmm\b", "eccentric", "shear", "~", r"\bup to\b", r"\bkg\b", "imposed", "wedge",
               "posture", r"\btension\b", r"\.\.", "balance point", "displacement", "plateau", r"\bangle\b",
               "obliquity", "pelvic", "offset")


# ------------------------------------------------------------------------------------ levels
def level_key(label: str) -> str | None:
    """``L4-L5`` / ``L4L5`` / ``L4/L5`` → ``L45``; ``L5-S1`` → ``L51``; None if not a lumbar FSU label."""
    m = re.fullmatch(r"\s*L([1-5])\s*[-/]?\s*(L[1-5]|S1)\s*", label)
    if not m:
        return None
    up, lo = f"L{m.group(1)}", m.group(2)
    if VERTEBRAE.index(lo) != VERTEBRAE.index(up) + 1:
        return None
    return f"L{m.group(1)}{lo[1]}"


def vertebra_range(top: str, bottom: str) -> tuple[str, ...]:
    """Model levels from vertebra ``top`` down to ``bottom`` (L1…S1)."""
    i, j = VERTEBRAE.index(top), VERTEBRAE.index(bottom)
    return tuple(lv for lv in LEVELS if i <= VERTEBRAE.index(LEVEL_BODIES[lv][0]) < j)


def _range_label(levels: tuple[str, ...]) -> str:
    return f"{LEVEL_BODIES[levels[0]][0]}-{LEVEL_BODIES[levels[-1]][1]}"


def _parse_range(text: str):
    """(top, bottom, thoracic top) of a vertebra range ``L1-S1`` / ``L1S1`` / ``T12-S1``, or None."""
    m = re.fullmatch(r"\s*(T\d{1,2}|L[1-5])\s*-?\s*(L[1-5]|S1)\s*", text)
    if not m:
        return None
    top, bot = m.group(1), m.group(2)
    thoracic = top.startswith("T")
    top = "L1" if thoracic else top
    if VERTEBRAE.index(bot) <= VERTEBRAE.index(top):
        return None
    return top, bot, thoracic


def specimen_range(test: SpineBenchTest):
    """The specimen range named in the test id (``…L2L3_in_L1L4…`` → L1–L4, ``…L1S1_…`` → L1–S1):
    (levels, thoracic top omitted) or None."""
    tail = test.id.split(".", 2)[-1]
    m = re.search(r"_in_((?:T\d{1,2}|L[1-5])(?:L[1-5]|S1))(?:_|$)", tail) or \
        re.match(r"((?:T\d{1,2}|L[1-5])(?:L[1-5]|S1))(?:_|$)", tail)
    if not m:
        return None
    r = _parse_range(m.group(1))
    if r is None:
        return None
    return vertebra_range(r[0], r[1]), r[2]


# ------------------------------------------------------------------------------ plan objects
@dataclass(frozen=True)
class Simulation:
    """One load path on one model: a moment ramp (``direction``) with a held preload, or a preload
    ramp (``direction`` None). ``stations``: recorded moments [N m] or preloads [N], ascending, from 0."""

    levels: tuple[str, ...]
    preload: str                     # none | follower | axial
    preload_N: float                 # held preload of a moment ramp (0 for preload ramps)
    direction: str | None
    stations: tuple[float, ...] = ()

    @property
    def key(self) -> tuple:
        return (self.levels, self.preload, self.preload_N, self.direction)

    @property
    def name(self) -> str:
        p = "" if self.preload == "none" or self.direction is None else f"+{self.preload}{self.preload_N:g}N"
        what = self.direction if self.direction else f"{self.preload}_ramp"
        return f"{_range_label(self.levels)}_{what}{p}"


@dataclass(frozen=True)
class Probe:
    """One model output: simulation key, station (moment or preload), what to read."""

    sim: tuple
    station: float
    what: str                        # rotation | idp | facet | height
    level: str                       # model level or "total"
    component: int = 0               # rotation component
    sign: float = 1.0                # rotation sign (one-sided rotation = sign × component)
    side: str = "mean"               # facet: l | r | mean | sum | max | min


@dataclass(frozen=True)
class Measurement:
    test_id: str
    category: str
    source: str
    row: int
    quantity: str                    # rotation | idp | idp_increase | facet_force | disc_compression | posture_change
    level: str                       # the row's level label (or the pooled levels)
    load: str
    unit: str                        # the file's unit
    factor: float                    # SI = factor × file value
    stats: tuple                     # reference statistics (SI)
    applicable: bool
    reason: str = ""
    definition: str = ""             # what the model value is
    probes: tuple = ()               # model value = combine(probe values) (see evaluate)
    combine: str = "sum"             # sum | mean | diff (first − second probe: IDP increase, height loss)
    pool: int = 1                    # probes are averaged over this many pooled levels (groups of equal size)


@dataclass
class Plan:
    measurements: list
    simulations: list = field(default_factory=list)


# ------------------------------------------------------------------------------------ parsing
def parse_direction(x: str):
    """(kind, directions): kind one (one-sided), total (range of a pair), mean (side not stated), none."""
    t = re.sub(r"[\s\-]+", "_", x.strip().lower())
    one = {"flexion": "flexion", "extension": "extension", "lateral_bending_left": "left_lateral_bending",
           "left_lateral_bending": "left_lateral_bending", "lateral_bending_right": "right_lateral_bending",
           "right_lateral_bending": "right_lateral_bending", "axial_rotation_left": "left_axial_rotation",
           "left_axial_rotation": "left_axial_rotation", "axial_rotation_right": "right_axial_rotation",
           "right_axial_rotation": "right_axial_rotation"}
    if t in one:
        return "one", (one[t],)
    total = {"flexion_extension_total": "fe", "fe_total": "fe", "flexion+extension": "fe", "flexion_extension": "fe",
             "lateral_bending_total": "lb", "lb_total": "lb", "axial_rotation_total": "ar", "ar_total": "ar"}
    t = re.sub(r"_left\+right$", "_total", t)
    if t in total:
        return "total", _PAIRS[total[t]]
    if t in ("lateral_bending", "axial_rotation"):
        return "mean", _PAIRS["lb" if t.startswith("lateral") else "ar"]
    if t in ("neutral", "compression"):
        return "none", ()
    return None, ()


def parse_load(text: str, row: DataRow):
    """(moments {direction or '': N m}, preload kind, preload [N]) or a reason string."""
    t = text.lower()
    bad = [w for w in LOAD_REJECT if re.search(w, t)]
    if bad or re.search(r"\d\s*-\s*\d", t):
        return f"load is not a pure moment / follower / axial compression at a stated magnitude: {text!r}"
    moments = {}
    for v, d in re.findall(r"([\d.]+)\s*nm(?:\s+(flexion|extension))?", t):
        moments[d or ""] = float(v)
    if row.moment_Nm is not None:
        moments = {"": float(row.moment_Nm)}
    kind, P = "none", 0.0
    m = re.search(r"([\d.]+)\s*(k?)n\b(?!m)\s*(axial|follower|compression|preload)?", t)
    if m:
        P = float(m.group(1)) * (1000.0 if m.group(2) else 1.0)
        kind = "follower" if "follower" in t else "axial"
        if P == 0.0:
            kind = "none"
    if not moments and m is None and not re.search(r"\b0\s*nm|unloaded|no load", t):
        return f"no moment or preload magnitude in the load {text!r}"
    return moments, kind, P


def _quantity(test: SpineBenchTest):
    """(quantity kind, reason if not applicable)."""
    q = test.quantity.name.lower()
    u = test.quantity.unit_si
    if "neutral zone" in q or q.strip() == "nz":
        return None, "neutral zone: needs the hysteresis of cyclic loading (the quasi-static model has none)"
    if "coupled" in q:
        return None, "coupled motions under a principal moment are not mapped (principal rotations only)"
    if "flexibility" in q:
        return None, "flexibility coefficients need a fit of cyclic load-deformation curves (not mapped)"
    if u is None:
        return None, f"unit {test.quantity.unit!r} not understood"
    if u == "rad":
        if "angular change under follower" in q:
            return "posture_change", ""
        if "buckling" in q:
            return None, "post-buckling rotation under a vertical dead load needs a stability analysis (not mapped)"
        if re.search(r"\brom\b|rotation|moment-rotation", q):
            return "rotation", ""
    if u == "Pa" and "idp" in q:
        if "increase" in q or "change" in q:
            return "idp_increase", ""
        return "idp", ""
    if u == "N" and "facet" in q and ("force" in q or "load" in q) and "share" not in q:
        return "facet_force", ""
    if u == "m" and "disc compression" in q:
        return "disc_compression", ""
    return None, f"quantity {test.quantity.name!r} [{test.quantity.unit}] is not an output of the model mapping"


def _condition(test: SpineBenchTest) -> str:
    c = test.condition.lower()
    if "anterior column unit" in c or "posterior elements removed" in c:
        return "anterior column unit (posterior elements removed): no such variant of the model"
    g = re.search(r"grades?\s*([0-9])(?:\s*-\s*([0-9]))?", c)
    if g and (g.group(2) or int(g.group(1)) > 0) and "degenerat" in c:
        return f"degenerated discs ({test.condition}); the model's discs are not degenerated"
    for w in NOT_INTACT:
        if w in c:
            return f"specimen not intact ({test.condition})"
    return ""


def _levels_of_row(test: SpineBenchTest, row: DataRow):
    """(pooled FSU levels, total range or None, label) or a reason."""
    label = row.level if row.level else (test.levels[0] if len(test.levels) == 1 else ", ".join(test.levels))
    if row.level:
        k = level_key(row.level)
        if k:
            return (k,), None, row.level
        r = _parse_range(row.level.split(" (")[0])
        if r:
            if r[2]:
                return f"level {row.level} includes thoracic vertebrae (not in the model, L1–S1)"
            return (), vertebra_range(r[0], r[1]), row.level
        if "pooled" not in row.level.lower():
            return f"level label {row.level!r} not understood"
    keys = []
    for lv in test.levels:
        k = level_key(lv)
        if k is None:
            r = _parse_range(lv)
            if r and not r[2] and len(test.levels) == 1:
                return (), vertebra_range(r[0], r[1]), lv
            return f"level {lv!r} not in the model (lumbar FSUs L1-L2 … L5-S1 only)"
        keys.append(k)
    return tuple(keys), None, label


def _facet_side(side: str | None) -> tuple[str, str]:
    s = (side or "").lower()
    if s.startswith("left"):
        return "l", "left joint"
    if s.startswith("right"):
        return "r", "right joint"
    if "all" in s or "both" in s or "sum" in s:
        return "sum", "sum of both joints"
    if "contralateral" in s:
        return "max", "the more loaded joint (contralateral)"
    if "ipsilateral" in s:
        return "min", "the less loaded joint (ipsilateral)"
    return "mean", "mean of the two joints (per joint)"


def _na(test, row, level, reason, quantity="") -> Measurement:
    return Measurement(test.id, test.category, test.source.short, row.index, quantity, level, row.load,
                       test.quantity.unit, test.quantity.factor, row.stats, False, reason)


def plan(tests, max_range_levels: int = 5, max_increment_Nm: float = 2.5, max_increment_N: float = 300.0) -> Plan:
    """Map every data row of the tests to probes of grouped simulations (or a reason why not)."""
    out = []
    stations: dict = {}

    def want(levels, preload, P, direction, station):
        key = (levels, preload, P if direction else 0.0, direction)
        stations.setdefault(key, set()).add(float(station))
        return key

    for test in tests:
        cond = _condition(test)
        qkind, qreason = _quantity(test)
        spec = specimen_range(test) if test.category != "fe_rom_lumbar_fsu" else None
        for row in test.data:
            label = row.level or ", ".join(test.levels)
            lv = _levels_of_row(test, row)
            # precedence of the reasons: a level outside the model, the specimen, the quantity, the level label
            if isinstance(lv, str) and re.search(r"\bT\d", lv):
                out.append(_na(test, row, label, lv))
                continue
            if cond:
                out.append(_na(test, row, label, cond))
                continue
            if qkind is None:
                out.append(_na(test, row, label, qreason))
                continue
            if isinstance(lv, str):
                out.append(_na(test, row, label, lv, qkind))
                continue
            pooled, total, label = lv
            if not row.stats:
                out.append(_na(test, row, label, "no reference value in the file (all statistics null)", qkind))
                continue
            dkind, dirs = parse_direction(row.x) if qkind != "posture_change" else ("none", ())
            if dkind is None:
                out.append(_na(test, row, label, f"direction {row.x!r} not understood", qkind))
                continue
            load = parse_load(row.load, row)
            if isinstance(load, str):
                out.append(_na(test, row, label, load, qkind))
                continue
            moments, pkind, P = load
            if dkind == "mean" and qkind == "facet_force" or dkind == "mean" and re.search(r"\b(left|right)\b",
                                                                                           row.load.lower()):
                side = "right" if re.search(r"\bright\b", row.load.lower()) else "left"
                dirs = tuple(d for d in dirs if d.startswith(side))
                dkind = "one"
            # model: the specimen range (multi-segment specimens) or the isolated FSU(s)
            note = ""
            if total is not None:
                models = [total]
                lv_in_model = ["total"]
            elif spec is not None and len(spec[0]) > 1 and all(k in spec[0] for k in pooled):
                models = [spec[0]] * len(pooled)
                lv_in_model = list(pooled)
                if spec[1]:
                    note = "; thoracic top vertebra of the specimen omitted (L1 is the top)"
            else:
                models = [(k,) for k in pooled]
                lv_in_model = list(pooled)
            if any(len(m) > max_range_levels for m in models):
                out.append(_na(test, row, label, f"multi-segment model {_range_label(models[0])} larger than "
                                                 f"spinebench.max_range_levels = {max_range_levels}", qkind))
                continue
            probes, combine, definition = [], "sum", ""
            try:
                if qkind in ("rotation", "posture_change", "idp", "idp_increase", "facet_force") and dkind != "none":
                    if not moments:
                        raise _Skip(f"no moment magnitude in the load {row.load!r}")
                    for mdl, lvm in zip(models, lv_in_model):
                        for d in dirs:
                            M = moments.get(d, moments.get("", None))
                            if M is None:
                                raise _Skip(f"no moment for {d} in the load {row.load!r}")
                            key = want(mdl, pkind, P, d, M)
                            if qkind == "rotation":
                                comp, sgn = DIRECTION_AXIS[d]
                                probes.append(Probe(key, M, "rotation", lvm, comp, sgn))
                            elif qkind in ("idp", "idp_increase"):
                                probes.append(Probe(key, M, "idp", lvm))
                                if qkind == "idp_increase":
                                    probes.append(Probe(want(mdl, pkind, P, d, 0.0), 0.0, "idp", lvm))
                            elif qkind == "facet_force":
                                s, sd = _facet_side(row.side)
                                probes.append(Probe(key, M, "facet", lvm, side=s))
                            else:
                                raise _Skip("posture change under a moment not mapped")
                    combine = {"one": "sum", "total": "sum", "mean": "mean"}[dkind]
                    if qkind == "idp_increase":
                        combine = "diff"
                    definition = {"rotation": "one-sided rotation at peak moment" if dkind == "one" else
                                  ("range = sum of the two one-sided rotations" if dkind == "total" else
                                   "mean of the two one-sided rotations (side not stated)"),
                                  "idp": "IDP, mean nodal pressure of the nucleus nodes (absolute)",
                                  "idp_increase": "IDP at the moment minus IDP under the preload alone",
                                  "facet_force": "facet force Σ|f| of " + _facet_side(row.side)[1]}[qkind]
                else:                                                   # preload alone (or nothing)
                    if any(v != 0.0 for v in moments.values()):
                        raise _Skip("moment with direction 'neutral' / 'compression'")
                    kind = pkind if pkind != "none" else "axial"
                    for mdl, lvm in zip(models, lv_in_model):
                        key = want(mdl, kind, 0.0, None, P)
                        if qkind == "idp":
                            probes.append(Probe(key, P, "idp", lvm))
                            definition = "IDP, mean nodal pressure of the nucleus nodes (absolute)"
                        elif qkind == "facet_force":
                            s, sd = _facet_side(row.side)
                            probes.append(Probe(key, P, "facet", lvm, side=s))
                            definition = "facet force Σ|f| of " + sd
                        elif qkind == "disc_compression":
                            probes += [Probe(key, 0.0, "height", lvm), Probe(key, P, "height", lvm)]
                            combine, definition = "diff", "disc-height loss (centroid distance of the end plates)"
                        elif qkind == "posture_change":
                            if not row.x.lower().startswith("lordosis_change_neutral_posture"):
                                raise _Skip(f"posture change {row.x!r} needs a flexed posture or another path")
                            probes.append(Probe(key, P, "rotation", "total", 0, 1.0))
                            definition = "flexion(+)/extension(−) of the top vertebra vs the lowest, model's own path"
                        else:
                            raise _Skip(f"{qkind} without a moment")
            except _Skip as exc:
                out.append(_na(test, row, label, str(exc), qkind))
                continue
            pool = len(models)
            out.append(Measurement(test.id, test.category, test.source.short, row.index, qkind, label, row.load,
                                   test.quantity.unit, test.quantity.factor, row.stats, True, "",
                                   definition + (f"; mean over {pool} FSUs" if pool > 1 else "") + note,
                                   tuple(probes), combine, pool))
    sims = []
    for (levels, preload, P, direction), st in sorted(stations.items(), key=lambda kv: str(kv[0])):
        step = max_increment_Nm if direction else max_increment_N
        sims.append(Simulation(levels, preload, P, direction, _stations(st, step)))
    return Plan(out, sims)


def add_simulation(sims, levels: tuple, preload: str, values, step: float, direction: str | None = None,
                   preload_N: float = 0.0) -> list:
    """The simulations with extra stations ``values`` on the simulation of that key (created if absent)."""
    key = (tuple(levels), preload, preload_N if direction else 0.0, direction)
    out, found = [], False
    for s in sims:
        if s.key == key:
            s = dataclasses.replace(s, stations=_stations(set(s.stations) | set(map(float, values)), step))
            found = True
        out.append(s)
    if not found:
        out.append(Simulation(tuple(levels), preload, key[2], direction, _stations(set(map(float, values)), step)))
    return out


class _Skip(Exception):
    pass


def _stations(values, step: float) -> tuple[float, ...]:
    """Stations 0 … max including every asked value, gaps ≤ step."""
    vals = sorted({0.0, *values})
    out = [0.0]
    for v in vals[1:]:
        n = max(1, math.ceil((v - out[-1]) / step - 1e-9))
        a = out[-1]
        out += [a + (v - a) * k / n for k in range(1, n + 1)]
    return tuple(round(x, 9) for x in out)


# ----------------------------------------------------------------------------- simulations
def segment_options(options: SpineOptions, sim: Simulation) -> SpineOptions:
    """Model options of a simulation: its levels, all vertebrae dynamic except the lowest, follower
    path only when the simulation uses it."""
    verts = [v for v in VERTEBRAE if any(v in LEVEL_BODIES[lv] for lv in sim.levels)]
    return dataclasses.replace(options, levels=tuple(sim.levels), dynamic=tuple(v for v in verts[:-1] if v != "S1"),
                               follower=sim.preload == "follower")


def _range_rotation(model, kin, kin_ref, up: str, lo: str) -> tuple:
    """Rotation of ``up`` relative to ``lo`` from the reference state, Cardan y–x′–z″ in the load
    frame of ``up`` (as sim.model.outputs.relative_rotations) [rad]."""
    R0 = model.frames[up][1]
    iu, il = model.mb.body_index(up), model.mb.body_index(lo)
    Rrel = (kin.R_WB[il] @ R0).T @ (kin.R_WB[iu] @ R0)
    Rref = (kin_ref.R_WB[il] @ R0).T @ (kin_ref.R_WB[iu] @ R0)
    return cardan_yxz(Rref.T @ Rrel)


def _record(model, ws, st, load, kin_ref, sim, station, converged, iterations, seconds) -> dict:
    asm = assemble(model, ws, st, load, StepInputs(st.load_factor), tangent=False)
    s = summarise(model, asm, kin_ref)
    up, lo = LEVEL_BODIES[sim.levels[0]][0], LEVEL_BODIES[sim.levels[-1]][1]
    rot = {lv: tuple(math.radians(a) for a in v) for lv, v in s["rotation_deg"].items() if lv in sim.levels}
    rot["total"] = _range_rotation(model, asm.kin, kin_ref, up, lo)
    facet = {lv: (s["facet_force_N"].get(f"{lv}l", 0.0), s["facet_force_N"].get(f"{lv}r", 0.0)) for lv in sim.levels}
    return {"simulation": sim.name, "station": float(station), "converged": bool(converged),
            "iterations": int(iterations), "seconds": float(seconds), "rotation_rad": rot,
            "idp_Pa": dict(s["idp_Pa"]), "idp_volume_mean_Pa": dict(s["idp_volume_mean_Pa"]), "facet_N": facet,
            "disc_height_m": dict(s["disc_height_m"])}


def run_simulation(data, options: SpineOptions, opts: SolverOptions, sim: Simulation) -> list[dict]:
    """Solve one simulation from the reference state; one record per station reached (the ramp stops
    at the first station that does not converge, which is recorded with converged = False)."""
    model = build_spine_model(data, segment_options(options, sim))
    ws = new_workspace(model)
    ref, rr = reference_state(model, ws, opts)
    kin_ref = kinematics(model.mb, ws.data, ref.q, jacobian=False)
    top = LEVEL_BODIES[sim.levels[0]][0]
    c, n = model.disc_centre[sim.levels[0]], model.disc_normal[sim.levels[0]]
    rows = [_record(model, ws, ref, LoadCase(), kin_ref, sim, 0.0, rr.converged, rr.iterations, rr.seconds)]
    if not rr.converged:
        return rows

    def axial(F):
        return (PointForce(top, tuple(c), tuple(-F * n)),)
    st = ref
    if sim.direction is None:                                     # preload ramp
        Fmax = max(sim.stations)
        load = LoadCase("FL", follower_N=Fmax) if sim.preload == "follower" else \
            LoadCase("axial", point_forces=axial(Fmax))
        for a, b in zip(sim.stations[:-1], sim.stations[1:]):
            t0 = time.perf_counter()
            st, r = solve_static(model, ws, st, load, opts, lam_start=a / Fmax, lam_end=b / Fmax,
                                 raise_on_failure=False)
            rows.append(_record(model, ws, st, load, kin_ref, sim, b, r.converged, r.iterations,
                                time.perf_counter() - t0))
            if not r.converged:
                break
        return rows
    P = sim.preload_N
    if sim.preload != "none" and P > 0:                          # phase 1: the preload alone
        t0 = time.perf_counter()
        pre = LoadCase("FL", follower_N=P) if sim.preload == "follower" else LoadCase("axial", point_forces=axial(P))
        st, r = solve_static(model, ws, st, pre, opts, lam_start=0.0, lam_end=1.0, raise_on_failure=False)
        rows[0] = _record(model, ws, st, pre, kin_ref, sim, 0.0, r.converged, r.iterations, time.perf_counter() - t0)
        if not r.converged:
            return rows
    Mmax = max(sim.stations)
    Mvec = np.asarray(moment_in_load_frame(model, 1.0, sim.direction, body=top))
    for a, b in zip(sim.stations[:-1], sim.stations[1:]):
        t0 = time.perf_counter()
        if sim.preload == "axial" and P > 0:
            # the point force is ramped with λ like the moment: hold it at λ = 1, one load case per moment
            # (halving the moment increment up to 3 times if a jump does not converge)
            load = LoadCase(f"{sim.name}@{b:g}", moment_Nm=tuple(b * Mvec), moment_body=top, point_forces=axial(P))
            st, r = _moment_jump(model, ws, st, sim.name, top, Mvec, axial(P), a, b, opts, 3)
        else:
            load = LoadCase(sim.name, moment_Nm=tuple(Mmax * Mvec), moment_body=top, follower_N=P,
                            follower_ramped=False)
            st, r = solve_static(model, ws, st.replace(load_factor=a / Mmax), load, opts, lam_start=a / Mmax,
                                 lam_end=b / Mmax, raise_on_failure=False)
        rows.append(_record(model, ws, st, load, kin_ref, sim, b, r.converged, r.iterations, time.perf_counter() - t0))
        if not r.converged:
            log.warning("%s: stopped at %g N m: %s", sim.name, a, r.message)
            break
    return rows


def _moment_jump(model, ws, st, name, top, Mvec, forces, a: float, b: float, opts: SolverOptions, depth: int):
    """Moment a → b [N m] with the point forces held (λ = 1): one Newton solve per load case; a solve
    that fails is retried as two half increments (``depth`` times)."""
    jump = dataclasses.replace(opts, min_step=1.0)               # no λ cut-back: λ is fixed at 1
    load = LoadCase(f"{name}@{b:g}", moment_Nm=tuple(b * Mvec), moment_body=top, point_forces=forces)
    new, r = solve_static(model, ws, st.replace(load_factor=1.0), load, jump, lam_start=1.0, lam_end=1.0,
                          raise_on_failure=False)
    if r.converged or depth <= 0:
        return (new if r.converged else st), r
    mid = 0.5 * (a + b)
    s1, r1 = _moment_jump(model, ws, st, name, top, Mvec, forces, a, mid, opts, depth - 1)
    if not r1.converged:
        return s1, r1
    s2, r2 = _moment_jump(model, ws, s1, name, top, Mvec, forces, mid, b, opts, depth - 1)
    r2.iterations += r.iterations + r1.iterations
    return s2, r2


@dataclass(frozen=True, eq=False)
class SimulationRunner:
    """What a worker needs: the importer output, the model and solver options."""

    data: object
    options: SpineOptions
    opts: SolverOptions

    def __call__(self, sim: Simulation) -> list[dict]:
        t0 = time.perf_counter()
        rows = run_simulation(self.data, self.options, self.opts, sim)
        log.info("%s: %d stations, %.1f s", sim.name, len(rows), time.perf_counter() - t0)
        return rows


def run_simulations(data, options: SpineOptions, opts: SolverOptions, sims, workers: int = 1, progress=None) -> dict:
    """Run the simulations (independent; ``workers`` > 1: forked processes); sim key -> records.
    ``progress(sim, records)`` is called after each simulation (e.g. to write a progress file)."""
    runner = SimulationRunner(data, options, opts)
    out = {}
    # small models first: an interrupted run has answered most tests (the progress file keeps them)
    order = sorted(sims, key=lambda s: (len(s.levels), len(s.stations), s.name))
    for s, r in run_each(runner, order, workers):
        out[s.key] = r
        if progress is not None:
            progress(s, r)
    return out


# ----------------------------------------------------------------------------------- values
def probe_value(records: list[dict], p: Probe) -> tuple[float, str]:
    """(value [SI], problem) of one probe from the records of its simulation."""
    rec = next((r for r in records if abs(r["station"] - p.station) < 1e-9), None)
    if rec is None:
        last = records[-1]["station"] if records else float("nan")
        return math.nan, f"simulation stopped before {p.station:g} (last converged {last:g})"
    if not rec["converged"]:
        return math.nan, f"simulation did not converge at {p.station:g}"
    if p.what == "rotation":
        return p.sign * rec["rotation_rad"][p.level][p.component], ""
    if p.what == "idp":
        return rec["idp_Pa"][p.level], ""
    if p.what == "height":
        return rec["disc_height_m"][p.level], ""
    left, right = rec["facet_N"][p.level]
    return {"l": left, "r": right, "mean": 0.5 * (left + right), "sum": left + right, "max": max(left, right),
            "min": min(left, right)}[p.side], ""


def evaluate(m: Measurement, results: dict) -> tuple[float, str]:
    """Model value [SI] of a measurement, and a problem text if it could not be computed."""
    vals = []
    for p in m.probes:
        v, problem = probe_value(results.get(p.sim, []), p)
        if problem:
            return math.nan, problem
        vals.append(v)
    groups = np.array_split(np.asarray(vals), m.pool)        # one group of probes per pooled level
    per = []
    for g in groups:
        if m.combine == "diff":
            per.append(g[0] - g[1])
        elif m.combine == "mean":
            per.append(float(np.mean(g)))
        else:
            per.append(float(np.sum(g)))
    return float(np.mean(per)), ""
