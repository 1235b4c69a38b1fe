"""Millard2012 Hill-type muscle with a rigid tendon and fixed-width pennation, vectorised over m fascicles.

Force law: ArtiSynth ``EquilibriumAxialMuscle.computeF`` / ``computeDFdl`` / ``computeDFdldot``, rigid-tendon
branch (``artisynth/artisynth_core``, ``src/artisynth/core/materials/EquilibriumAxialMuscle.java``, with the
curves of ``Millard2012AxialMuscle.java``); model of Millard et al. (2013) "Flexing computational muscle:
modeling and simulation of musculotendon dynamics", J Biomech Eng 135:021005. For a path length l [m], its rate
l̇ [m/s] and activation a [-]:

* muscle length along the tendon l_m = l − T (T the tendon slack length: the tendon is rigid);
* fixed-width pennation (OpenSim ``MuscleFixedWidthPennationModel``; ``EquilibriumAxialMuscle`` "height"):
  H = l_opt sin α_opt is constant, the fibre length is l_f = √(H² + l_m²), cos α = l_m / l_f, so
  l_f sin α = H. Unpennated (H = 0): l_f = l_m, cos α = 1;
* normalised fibre length l̃ = l_f / l_opt and velocity ṽ = l̇ cos α / (l_opt V_max) (rigid tendon:
  l̇_m = l̇, l̇_f = l̇ cos α; shortening ṽ < 0);
* F = F_o (a fL(l̃) fV(ṽ) + fP(l̃) + β ṽ) cos α, with fV = 0 for ṽ < −1 (``Millard2012AxialMuscle
  .computeForceVelocity``) and fV = 1 when the force-velocity curve is switched off (``ignoreForceVelocity``).

F is linear in a: F = a ∂F/∂a + F_passive, ∂F/∂a = F_o fL fV cos α, F_passive = F_o (fP + β ṽ) cos α.

**Tension only.** The Millard muscle is a "tension-only force-generating spring-damper" (Millard et al. 2013):
F < 0 (possible only with fibre damping β > 0 during fast shortening, or with the unphysical cos α < 0 of a muscle
shorter than zero length) is set to F = 0 with zero derivatives, and ∂F/∂a and F_passive are then 0 as well so
that F = a ∂F/∂a + F_passive holds everywhere; :attr:`MuscleForces.clamped` flags those fascicles. ArtiSynth
itself does not clamp (it returns 0 only for cos α < 0); OpenSim's rigid-tendon path clamps the fibre force at 0 by
saturating the damping force (``OpenSim/Actuators/Millard2012EquilibriumMuscle.cpp``). With the ArtiSynth default
β = 0 the clamp never acts for a ≥ 0 and cos α ≥ 0, since fL, fV, fP ≥ 0. OpenSim's additional clamps of the
rigid-tendon path (minimum fibre length, fV = 1 for a slack tendon) are not applied, as in ArtiSynth.

Excitation = activation: the ArtiSynth ``TrackingController`` ignores excitation dynamics ("we actually mean
'activation', since we are currently ignoring the excitation dynamics", ``inverse/TrackingController.java``) and
``Muscle.setExcitation`` clamps to [0, 1] (:func:`clamp_activation`). :func:`activation_step` offers OpenSim's
first-order activation dynamics as an option; it is not part of the ArtiSynth model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from preprocessing.core.errors import LSSInputError
from sim.muscles.curves import MillardCurves, millard_curves
from sim.muscles.millard_kernels import millard_rigid_tendon

#: values of the ``kernels`` argument of :func:`millard_force`: numba-compiled loop, or the numpy reference path
KERNELS = ("compiled", "numpy")

#: ArtiSynth ``EquilibriumAxialMuscle.DEFAULT_MAX_CONTRACTION_VELOCITY`` (= OpenSim max_contraction_velocity) [l_opt/s]
DEFAULT_MAX_CONTRACTION_VELOCITY = 10.0
#: ArtiSynth ``EquilibriumAxialMuscle.DEFAULT_FIBRE_DAMPING`` (OpenSim's fiber_damping default is 0.1) [-]
DEFAULT_FIBRE_DAMPING = 0.0
#: OpenSim ``MuscleFirstOrderActivationDynamicModel`` activation / deactivation time constants [s]
DEFAULT_ACTIVATION_TIME_CONSTANT_S = 0.010
DEFAULT_DEACTIVATION_TIME_CONSTANT_S = 0.040

_ARRAY_FIELDS = ("max_isometric_force_N", "optimal_fibre_length_m", "tendon_slack_length_m", "pennation_rad",
                 "max_contraction_velocity", "fibre_damping")
# (lower bound, strict?, upper bound, strict?) per field; None = unbounded
_LIMITS = {
    "max_isometric_force_N": (0.0, True, None, False),
    "optimal_fibre_length_m": (0.0, True, None, False),
    "tendon_slack_length_m": (0.0, False, None, False),
    "pennation_rad": (0.0, False, math.pi / 2.0, True),
    "max_contraction_velocity": (0.0, True, None, False),
    "fibre_damping": (0.0, False, None, False),
}


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _expected(lo, lo_strict, hi, hi_strict) -> str:
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_strict else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_strict else '<='} {hi:g}")
    return "a finite number " + " and ".join(parts)


@dataclass(frozen=True, eq=False)
class MillardParameters:
    """Material of m Millard2012 fascicles (rigid tendon), one (m,) read-only array per property.

    Construct with :meth:`create` (broadcasts scalars, validates). Validation also runs on direct construction.
    """

    names: tuple[str, ...]                   # fascicle names, for messages
    max_isometric_force_N: np.ndarray        # F_o [N]
    optimal_fibre_length_m: np.ndarray       # l_opt [m]
    tendon_slack_length_m: np.ndarray        # T [m]
    pennation_rad: np.ndarray                # α_opt, pennation at the optimal fibre length [rad]
    max_contraction_velocity: np.ndarray     # V_max [l_opt/s]
    fibre_damping: np.ndarray                # β [-] (force per F_o per unit normalised fibre velocity)
    force_velocity: bool = True              # False: fV = 1 (ArtiSynth ignoreForceVelocity)
    curves: MillardCurves = field(default_factory=millard_curves)
    source: str | None = None                # where the values came from (file/table), for messages
    height_m: np.ndarray = field(init=False, repr=False)          # H = l_opt sin α_opt [m]
    _height_sq: np.ndarray = field(init=False, repr=False)
    _unpennated: np.ndarray = field(init=False, repr=False)       # 1.0 where H == 0, else 0.0
    _is_unpennated: np.ndarray = field(init=False, repr=False)
    _inv_lopt: np.ndarray = field(init=False, repr=False)
    _inv_lv: np.ndarray = field(init=False, repr=False)           # 1 / (l_opt V_max) [s/m]

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if not all(isinstance(n, str) for n in names):
            raise LSSInputError(self.source, "fascicle names must be strings", location="field names")
        object.__setattr__(self, "names", names)
        m = len(names)
        for f in _ARRAY_FIELDS:
            v = np.asarray(getattr(self, f), dtype=float)
            if v.shape != (m,):
                raise LSSInputError(self.source, f"field {f} has shape {v.shape}", location=f"field {f}",
                                    expected=f"shape ({m},), one value per fascicle of names")
            lo, lo_strict, hi, hi_strict = _LIMITS[f]
            bad = ~np.isfinite(v)
            if lo is not None:
                bad |= (v <= lo) if lo_strict else (v < lo)
            if hi is not None:
                bad |= (v >= hi) if hi_strict else (v > hi)
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise LSSInputError(self.source, f"{f} = {v[i]!r}", location=f"fascicle {names[i]!r}, field {f}",
                                    expected=_expected(lo, lo_strict, hi, hi_strict))
            object.__setattr__(self, f, _readonly(v))
        if not isinstance(self.force_velocity, bool):
            raise LSSInputError(self.source, f"force_velocity = {self.force_velocity!r}",
                                location="field force_velocity", expected="True or False")
        if not isinstance(self.curves, MillardCurves):
            raise LSSInputError(self.source, f"curves = {self.curves!r}", location="field curves",
                                expected="a MillardCurves (sim.muscles.curves.millard_curves)")
        H = self.optimal_fibre_length_m * np.sin(self.pennation_rad)
        H = np.where(self.pennation_rad == 0.0, 0.0, H)
        object.__setattr__(self, "height_m", _readonly(H))
        object.__setattr__(self, "_height_sq", _readonly(H * H))
        object.__setattr__(self, "_unpennated", _readonly((H == 0.0).astype(float)))
        is_unp = H == 0.0
        is_unp.setflags(write=False)
        object.__setattr__(self, "_is_unpennated", is_unp)
        object.__setattr__(self, "_inv_lopt", _readonly(1.0 / self.optimal_fibre_length_m))
        object.__setattr__(self, "_inv_lv", _readonly(1.0 / (self.optimal_fibre_length_m
                                                             * self.max_contraction_velocity)))

    @property
    def m(self) -> int:
        return len(self.names)

    @classmethod
    def create(cls, names, max_isometric_force_N, optimal_fibre_length_m, tendon_slack_length_m,
               pennation_rad=0.0, max_contraction_velocity=DEFAULT_MAX_CONTRACTION_VELOCITY,
               fibre_damping=DEFAULT_FIBRE_DAMPING, force_velocity: bool = True,
               curves: MillardCurves | str = "artisynth", source: str | None = None) -> "MillardParameters":
        """Validated parameters; scalars are broadcast to all fascicles, ``curves`` may be a curve-set name."""
        names = tuple(names)
        m = len(names)
        values = {}
        for f, v in zip(_ARRAY_FIELDS, (max_isometric_force_N, optimal_fibre_length_m, tendon_slack_length_m,
                                        pennation_rad, max_contraction_velocity, fibre_damping)):
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError) as exc:
                raise LSSInputError(source, f"field {f} is not numeric ({exc})", location=f"field {f}",
                                    expected="numbers") from None
            values[f] = np.full(m, float(a)) if a.ndim == 0 else a
        if isinstance(curves, str):
            curves = millard_curves(curves)
        return cls(names, force_velocity=force_velocity, curves=curves, source=source, **values)


@dataclass(frozen=True, eq=False)
class MuscleForces:
    """Rigid-tendon Millard forces of m fascicles (all (m,) arrays)."""

    F: np.ndarray                    # tension [N], >= 0 (pulls the path ends together)
    dF_dl: np.ndarray                # ∂F/∂l [N/m]
    dF_dldot: np.ndarray             # ∂F/∂l̇ [N s/m]
    dF_da: np.ndarray                # ∂F/∂a = F_o fL fV cos α [N] (active force per unit activation)
    passive: np.ndarray              # F_o (fP + β ṽ) cos α [N]; F = a dF_da + passive
    fibre_length_norm: np.ndarray    # l̃ = l_f / l_opt [-]
    fibre_velocity_norm: np.ndarray  # ṽ = l̇_f / (l_opt V_max) [-], shortening < 0
    cos_pennation: np.ndarray        # cos α [-]
    clamped: np.ndarray              # bool: tension-only clamp active (F, derivatives, dF_da, passive set to 0)


def millard_force(params: MillardParameters, l, ldot, a, kernels: str = "compiled") -> MuscleForces:
    """Rigid-tendon Millard2012 force (module docstring) at path lengths l [m], rates l̇ [m/s] and activations a
    [-] (used as given: F stays linear in a; clamp excitations with :func:`clamp_activation`).

    ``kernels``: "compiled" (numba loop of :mod:`sim.muscles.millard_kernels`) or "numpy" (reference path);
    both give the same numbers to round-off."""
    l = np.ascontiguousarray(l, dtype=float)
    ldot = np.ascontiguousarray(ldot, dtype=float)
    a = np.ascontiguousarray(a, dtype=float)
    m = len(params.names)
    if l.shape != (m,) or ldot.shape != (m,) or a.shape != (m,):
        raise ValueError(f"millard_force: l, ldot, a must have shape ({m},), got {l.shape}, {ldot.shape}, {a.shape}")
    if kernels == "compiled":
        out = np.empty((8, m))
        clamped = np.empty(m, dtype=bool)
        c = params.curves
        millard_rigid_tendon(params.max_isometric_force_N, params.tendon_slack_length_m, params._height_sq,
                             params._is_unpennated, params._inv_lopt, params._inv_lv, params.fibre_damping,
                             params.force_velocity, l, ldot, a, *c.afl.kernel_data, *c.pfl.kernel_data,
                             *c.fv.kernel_data, out, clamped)
        return MuscleForces(*out[:5], out[5], out[6], out[7], clamped)
    if kernels != "numpy":
        raise ValueError(f"millard_force: kernels must be one of {KERNELS}, got {kernels!r}")
    F0 = params.max_isometric_force_N
    H2 = params._height_sq
    unp = params._is_unpennated
    lm = l - params.tendon_slack_length_m
    den = np.sqrt(H2 + lm * lm) + params._unpennated          # never 0; replaced where unpennated
    lf = np.where(unp, lm, den)
    cos = np.where(unp, 1.0, lm / den)
    dcos = H2 / (den * den * den)                              # ∂cos α/∂l = H²/l_f³ (0 when unpennated)
    inv_lv = params._inv_lv
    ln = lf * params._inv_lopt
    vn = ldot * cos * inv_lv
    curves = params.curves
    fL, dfL = curves.afl.evaluate(ln)
    fP, dfP = curves.pfl.evaluate(ln)
    if params.force_velocity:
        fV, dfV = curves.fv.evaluate(vn)
        below = vn < -1.0
        fV = np.where(below, 0.0, fV)
        dfV = np.where(below, 0.0, dfV)
    else:
        fV = np.ones(m)
        dfV = np.zeros(m)
    beta = params.fibre_damping
    dln = cos * params._inv_lopt                               # ∂l̃/∂l
    dvn = ldot * dcos * inv_lv                                 # ∂ṽ/∂l
    fLfV = fL * fV
    g = a * fLfV + fP + beta * vn
    F0cos = F0 * cos
    F = g * F0cos
    dF_da = fLfV * F0cos
    passive = (fP + beta * vn) * F0cos
    dF_dl = F0 * ((a * (dfL * dln * fV + fL * dfV * dvn) + dfP * dln + beta * dvn) * cos + g * dcos)
    dF_dldot = F0cos * cos * inv_lv * (a * fL * dfV + beta)
    clamped = (F < 0.0) | (cos < 0.0)
    if np.any(clamped):
        keep = ~clamped
        F, dF_dl, dF_dldot, dF_da, passive = (v * keep for v in (F, dF_dl, dF_dldot, dF_da, passive))
    return MuscleForces(F, dF_dl, dF_dldot, dF_da, passive, ln, vn, cos, clamped)


def clamp_activation(e) -> np.ndarray:
    """Excitation used as activation, clamped to [0, 1] (ArtiSynth ``Muscle.setExcitation`` /
    ``MultiPointMuscle.setExcitation``: minActivation 0, maxActivation 1)."""
    return np.clip(np.asarray(e, dtype=float), 0.0, 1.0)


def activation_step(a_prev, e, h: float, tau_act: float = DEFAULT_ACTIVATION_TIME_CONSTANT_S,
                    tau_deact: float = DEFAULT_DEACTIVATION_TIME_CONSTANT_S) -> tuple[np.ndarray, np.ndarray]:
    """One backward-Euler step of first-order activation dynamics (optional; the ArtiSynth model has none).

    Rate of OpenSim ``MuscleFirstOrderActivationDynamicModel::calcDerivative`` (time constants 0.010 s / 0.040 s
    from its ``constructProperties``) with minimum activation 0: ȧ = (e − a) / τ(a), τ = τ_act (0.5 + 1.5 a) if
    e > a, else τ_deact (0.5 + 1.5 a); e and a_prev are clamped to [0, 1]. The step solves
    (a − a_prev) τ(a) = h (e − a) exactly (a quadratic in a; a lies between a_prev and e, so the branch is the
    one of e vs a_prev). Returns (a, ∂a/∂e), ∂a/∂e = 0 where e is clamped.
    """
    if not (h > 0 and tau_act > 0 and tau_deact > 0):
        raise ValueError(f"activation_step: need h > 0 and time constants > 0, got h={h}, "
                         f"tau_act={tau_act}, tau_deact={tau_deact}")
    e_raw = np.asarray(e, dtype=float)
    ec = np.clip(e_raw, 0.0, 1.0)
    ap = np.clip(np.asarray(a_prev, dtype=float), 0.0, 1.0)
    tau = np.where(ec > ap, tau_act, tau_deact)
    A = 1.5 * tau
    B = 0.5 * tau - 1.5 * tau * ap + h
    C = -(0.5 * tau * ap + h * ec)                              # <= 0
    sq = np.sqrt(B * B - 4.0 * A * C)
    # the non-negative root, in the cancellation-free form for either sign of B
    a = np.where(B > 0.0, -2.0 * C / np.where(B > 0.0, B + sq, 1.0), (sq - B) / (2.0 * A))
    inside = (e_raw > 0.0) & (e_raw < 1.0)
    da_de = np.where(inside, h / sq, 0.0)
    return a, da_de
