"""The fascicles of the active model as one body force element (Remus et al. 2023, Sect. 2.3).

Per fascicle i, in one residual evaluation:

* path length l_i and its Jacobian J_l (m × 6n) with respect to the absolute increments δ of the
  dynamic bodies, from the step's frozen path geometry (``StepInputs.paths``,
  :mod:`sim.muscles.paths`: straight pieces between body-fixed points plus frozen wrapped arcs);
* length rate l̇ = J_l V from the body twists of the backward-Euler iterate (``Context.V``; 0 in
  static solves);
* activation a_i = min(a_rest + e_g(i), 1): the group excitation e_g of the fascicle's exciter
  (12 activation groups per side, Remus et al. 2023 Table 2) added to the resting tone a_rest
  (0.1 %, Remus et al. 2023 Sect. 2.9), as ArtiSynth sums a muscle's own excitation and its
  exciters' (combination rule SUM); the ArtiSynth TrackingController uses excitation as
  activation, there are no activation dynamics;
* tension F_i = Millard2012 rigid tendon (:func:`sim.muscles.millard.millard_force`), linear in a.

Generalised force W = −J_lᵀ F (tension pulls the path points together). Tangent
K = −∂W/∂δ = J_lᵀ diag(∂F/∂l) J_l + Σ_i F_i ∂²l_i/∂δ² + ½ [m_b]× on the rotation block of every body
(m_b: the muscles' moment on body b about its origin; the skew part of the rotation update); velocity term Cbb = −∂W/∂V =
J_lᵀ diag(∂F/∂l̇) J_l (the term (∂J_l/∂δ) V of l̇ is left out, as in ArtiSynth's
MultiPointSpring Jacobian); excitation derivative ∂W/∂e = −J_lᵀ diag(∂F/∂a) S with S the
fascicle → exciter map (zero where the activation is saturated at 1). The active force has no
potential: ``energy`` is 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.bodies.multibody import skew
from sim.forces.elements import Context, ElementResult
from sim.muscles.millard import MillardParameters, MuscleForces, millard_force
from sim.muscles.paths import PathGeometry, PathSet, evaluate_paths, path_hessian

#: resting muscle tone added to every fascicle's activation [-] (Remus et al. 2023, Sect. 2.9: 0.1 %)
RESTING_ACTIVATION = 0.001


@dataclass(frozen=True, eq=False)
class MuscleSet:
    """The fascicles of the model: path topology, Millard parameters (same order as ``paths.names``) and
    the fascicle → exciter map (``exciter_of`` (m,) into ``exciters``, e.g. ``MF_R``)."""

    paths: PathSet
    params: MillardParameters
    exciters: tuple[str, ...]
    exciter_of: np.ndarray
    groups: tuple[str, ...]                     # (m,) muscle group per fascicle (Remus et al. 2023 Table 2)
    sides: tuple[str, ...]                      # (m,) "R" | "L"
    resting_activation: float = RESTING_ACTIVATION

    def __post_init__(self):
        m = self.paths.n_muscles
        if tuple(self.params.names) != tuple(self.paths.names):
            raise ValueError("MuscleSet: parameter and path fascicle orders differ")
        e = np.asarray(self.exciter_of)
        if e.shape != (m,) or (m and (e.min() < 0 or e.max() >= len(self.exciters))):
            raise ValueError("MuscleSet: exciter_of must map every fascicle to an exciter")
        if len(self.groups) != m or len(self.sides) != m:
            raise ValueError("MuscleSet: one group and side per fascicle")
        if not 0.0 <= self.resting_activation < 1.0:
            raise ValueError(f"MuscleSet: resting activation {self.resting_activation} outside [0, 1)")
        e.setflags(write=False)

    @property
    def n_muscles(self) -> int:
        return self.paths.n_muscles

    @property
    def n_exciters(self) -> int:
        return len(self.exciters)

    @property
    def names(self) -> tuple[str, ...]:
        return self.paths.names

    def activations(self, excitations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fascicle activations a = min(a_rest + e_g, 1) and ∂a/∂e_g (1, or 0 where saturated); an
        empty excitation vector means all exciters at 0 (resting tone only)."""
        e = np.asarray(excitations, float)
        if e.size == 0:
            e = np.zeros(self.n_exciters)
        if e.shape != (self.n_exciters,):
            raise ValueError(f"expected {self.n_exciters} excitations ({', '.join(self.exciters[:3])}, ...), "
                             f"got shape {e.shape}")
        if not np.all(np.isfinite(e)):
            raise ValueError("non-finite excitation")
        s = self.resting_activation + np.clip(e, 0.0, None)[self.exciter_of]
        return np.minimum(s, 1.0), (s < 1.0).astype(float) * (e[self.exciter_of] >= 0)


def add_rotation_update_term(K: np.ndarray, W: np.ndarray) -> np.ndarray:
    """K += ½ [m_b]× on the rotation block of every body (m_b: the moment of W on body b about its origin).

    With H the symmetric second derivative of the lengths, −∂W/∂δ under the rotation update R <- exp(δθ) R
    adds this antisymmetric part: −∂(a × f)/∂δθ = (f·a) I − a fᵀ, whose skew part is ½ [a × f]×."""
    for i, m in enumerate(W.reshape(-1, 6)[:, 3:]):
        K[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] += 0.5 * skew(m)
    return K


@dataclass(frozen=True)
class MuscleState:
    """Per-fascicle results of one evaluation (SI): lengths, rates, activations, ∂a/∂e of each fascicle's
    exciter (0 where saturated), forces."""

    lengths_m: np.ndarray
    rates_m_s: np.ndarray
    activations: np.ndarray
    activation_slope: np.ndarray
    forces: MuscleForces


@dataclass(frozen=True, eq=False)
class MuscleElement:
    """Body force element of all fascicles (module docstring). The step's frozen path geometry comes in
    ``StepInputs.paths``; ``kernels`` selects the compiled or numpy Millard path."""

    muscles: MuscleSet
    name: str = "muscles"
    kernels: str = "compiled"

    def state(self, ctx: Context) -> tuple[MuscleState, object]:
        geom = ctx.inputs.paths
        if not isinstance(geom, PathGeometry):
            raise ValueError(f"{self.name}: StepInputs.paths must hold the step's PathGeometry "
                             f"(sim.muscles.paths), got {type(geom).__name__}")
        pe = evaluate_paths(geom, ctx.mb, ctx.kin)
        ldot = pe.J_l @ ctx.V if ctx.V is not None else np.zeros(self.muscles.n_muscles)
        a, da = self.muscles.activations(ctx.inputs.excitations)
        mf = millard_force(self.muscles.params, pe.lengths, ldot, a, kernels=self.kernels)
        return MuscleState(pe.lengths, ldot, a, da, mf), pe

    def evaluate(self, ctx: Context, tangent: bool = True) -> ElementResult:
        ms = self.muscles
        st, pe = self.state(ctx)
        mf = st.forces
        J = pe.J_l
        W = -J.T @ mf.F
        K = C = None
        if tangent:
            H = path_hessian(ctx.inputs.paths, ctx.mb, ctx.kin, pe, mf.F)
            K = add_rotation_update_term((J.T * mf.dF_dl) @ J + H, W)
            C = (J.T * mf.dF_dldot) @ J
        S = np.zeros((ms.n_muscles, ms.n_exciters))
        S[np.arange(ms.n_muscles), ms.exciter_of] = mf.dF_da * st.activation_slope
        dW = -J.T @ S
        return ElementResult(W=W, Kbb=K, Cbb=C, d_inputs={"excitations": (None, dW)}, detail=st)
