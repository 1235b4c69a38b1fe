"""Hyperelastic materials of the passive disc and facet FE parts (LSSBase.java l. 1379-1484).

Every material returns, per Gauss point, the strain-energy density and the second Piola–Kirchhoff
stress and material tangent in a compact *invariant basis*. With C = FᵀF, C⁻¹ and the basis
B = (I, C⁻¹, C):

    S  = Σ_p β_p B_p                                   (β: (..., 3), Pa)
    ℂ  = 2 ∂S/∂C = Σ_pq M_pq B_p ⊗ B_q + s_I 𝕀_I + s_c 𝕀_C⁻¹     (M: (..., 3, 3), s_I, s_c: Pa)

where 𝕀_Y,IJKL = ½ (Y_IK Y_JL + Y_IL Y_JK). Every isotropic invariant-based energy used here has
this form, and :mod:`sim.fe.assembly` contracts it with the shape-function gradients without ever
building the 3×3×3×3 tensors (see docs/fe.md).

* :class:`Yeoh` (NP) and :class:`MooneyRivlin` (AN) are *isochoric* energies in Ī1 = J^(-2/3) I1 and
  Ī2 = J^(-4/3) I2 plus the bulk term U(J) = K/2 (J-1)² (ArtiSynth's QUADRATIC bulk potential). The
  bulk term is not evaluated here; the solid kernel applies it per element by mean dilatation
  (LSSBase.java l. 1501-1528) or, as an ablation, per Gauss point.
* :class:`NeoHookean` (facets) is fully compressible, W = μ/2 (I1-3) - μ ln J + λ/2 (ln J)².
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_THIRD = 1.0 / 3.0


@dataclass(frozen=True)
class Yeoh:
    """W = C1(Ī1-3) + C2(Ī1-3)² + C3(Ī1-3)³ + K/2 (J-1)²; all in Pa."""

    C1: float
    C2: float
    C3: float
    K: float

    @property
    def bulk_modulus(self) -> float:
        return float(self.K)

    @property
    def shear_modulus(self) -> float:
        """Initial shear modulus μ0 = 2 C1 [Pa]."""
        return 2.0 * self.C1

    def isochoric_derivatives(self, I1b, I2b):
        t = I1b - 3.0
        W = t * (self.C1 + t * (self.C2 + t * self.C3))
        p1 = self.C1 + t * (2.0 * self.C2 + 3.0 * self.C3 * t)
        p11 = 2.0 * self.C2 + 6.0 * self.C3 * t
        return W, p1, None, p11, None, None

    def coefficients(self, J, I1, I2, tangent=True):
        return _isochoric(self, J, I1, I2, tangent)


@dataclass(frozen=True)
class MooneyRivlin:
    """W = C10(Ī1-3) + C01(Ī2-3) + K/2 (J-1)²; all in Pa."""

    C10: float
    C01: float
    K: float

    @property
    def bulk_modulus(self) -> float:
        return float(self.K)

    @property
    def shear_modulus(self) -> float:
        """Initial shear modulus μ0 = 2 (C10 + C01) [Pa]."""
        return 2.0 * (self.C10 + self.C01)

    def isochoric_derivatives(self, I1b, I2b):
        W = self.C10 * (I1b - 3.0) + self.C01 * (I2b - 3.0)
        one = np.ones_like(I1b)
        return W, self.C10 * one, self.C01 * one, None, None, None

    def coefficients(self, J, I1, I2, tangent=True):
        return _isochoric(self, J, I1, I2, tangent)


@dataclass(frozen=True)
class NeoHookean:
    """Compressible W = μ/2 (I1-3) - μ ln J + λ/2 (ln J)² (ArtiSynth NeoHookeanMaterial); Pa."""

    mu: float
    lam: float

    @classmethod
    def from_E_nu(cls, E: float, nu: float) -> "NeoHookean":
        """μ = E/(2(1+ν)), λ = Eν/((1+ν)(1-2ν)) from Young's modulus E [Pa] and Poisson's ratio ν."""
        return cls(mu=E / (2.0 * (1.0 + nu)), lam=E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)))

    @property
    def bulk_modulus(self) -> float:
        """0: no separate (mean-dilatation) bulk term; the volumetric response is in W itself."""
        return 0.0

    @property
    def shear_modulus(self) -> float:
        return float(self.mu)

    def coefficients(self, J, I1, I2, tangent=True):
        lnJ = np.log(J)
        W = 0.5 * self.mu * (I1 - 3.0) - self.mu * lnJ + 0.5 * self.lam * lnJ * lnJ
        beta = np.zeros(J.shape + (3,))
        beta[..., 0] = self.mu
        beta[..., 1] = self.lam * lnJ - self.mu
        if not tangent:
            return W, beta, None, None, None
        M = np.zeros(J.shape + (3, 3))
        M[..., 1, 1] = self.lam
        s_I = np.zeros(J.shape)
        s_c = 2.0 * (self.mu - self.lam * lnJ)
        return W, beta, M, s_I, s_c


def _isochoric(mat, J, I1, I2, tangent):
    """Coefficients of an energy Ψ(Ī1, Ī2) (see module docstring); J, I1, I2 arrays of equal shape."""
    Jm23 = np.cbrt(J) ** -2
    Jm43 = Jm23 * Jm23
    I1b = Jm23 * I1
    I2b = Jm43 * I2
    W, p1, p2, p11, p12, p22 = mat.isochoric_derivatives(I1b, I2b)
    # a_k = dĪ_k/dC in the basis (I, C^-1, C)
    a1 = np.zeros(J.shape + (3,))
    a1[..., 0] = Jm23
    a1[..., 1] = -_THIRD * I1b
    beta = 2.0 * p1[..., None] * a1
    if p2 is not None:
        a2 = np.empty(J.shape + (3,))
        a2[..., 0] = Jm43 * I1
        a2[..., 1] = -2.0 * _THIRD * I2b
        a2[..., 2] = -Jm43
        beta += 2.0 * p2[..., None] * a2
    if not tangent:
        return W, beta, None, None, None
    # M = 4 [ψ11 a1a1 + ψ12 (a1a2 + a2a1) + ψ22 a2a2 + ψ1 D1 + ψ2 D2]
    M = np.zeros(J.shape + (3, 3))
    if p11 is not None:
        M += p11[..., None, None] * (a1[..., :, None] * a1[..., None, :])
    # D1 = J^-2/3 [-1/3 (I⊗C⁻¹ + C⁻¹⊗I) + I1/9 C⁻¹⊗C⁻¹] (+ J^-2/3 I1/3 𝕀_C⁻¹ in s_c)
    M[..., 0, 1] -= _THIRD * p1 * Jm23
    M[..., 1, 0] -= _THIRD * p1 * Jm23
    M[..., 1, 1] += p1 * I1b / 9.0
    s_c = (4.0 * _THIRD) * p1 * I1b
    s_I = np.zeros(J.shape)
    if p2 is not None:
        if p22 is not None:
            M += p22[..., None, None] * (a2[..., :, None] * a2[..., None, :])
        if p12 is not None:
            M += p12[..., None, None] * (a1[..., :, None] * a2[..., None, :] + a2[..., :, None] * a1[..., None, :])
        # D2 = J^-4/3 [I⊗I - 2/3((I1 I - C)⊗C⁻¹ + C⁻¹⊗(I1 I - C)) + 4/9 I2 C⁻¹⊗C⁻¹]
        #      (- J^-4/3 𝕀_I in s_I, + 2/3 J^-4/3 I2 𝕀_C⁻¹ in s_c)
        q = p2 * Jm43
        M[..., 0, 0] += q
        M[..., 0, 1] -= 2.0 * _THIRD * p2 * Jm23 * I1b
        M[..., 1, 0] -= 2.0 * _THIRD * p2 * Jm23 * I1b
        M[..., 1, 2] += 2.0 * _THIRD * q
        M[..., 2, 1] += 2.0 * _THIRD * q
        M[..., 1, 1] += (4.0 / 9.0) * p2 * I2b
        s_I = -4.0 * q
        s_c = s_c + (8.0 * _THIRD) * p2 * I2b
    M *= 4.0
    return W, beta, M, s_I, s_c


# ---- values of LSSBase.java l. 1379-1484 ----------------------------------------------------------
#: Nucleus pulposus, Yeoh [Pa] (LSSBase.java l. 1456-1469): C1 = C2 = 0.2 MPa, C3 = 6 MPa, K = 180 MPa.
NP = Yeoh(C1=0.20e6, C2=0.20e6, C3=6.0e6, K=1.80e8)
#: Annulus ground substance, Mooney–Rivlin [Pa] (LSSBase.java l. 1471-1484): K = 2(C10+C01)/(1-2·0.4) = 2.25 MPa.
AN = MooneyRivlin(C10=0.18e6, C01=0.045e6, K=2.0 * (0.18e6 + 0.045e6) / (1.0 - 2.0 * 0.40))
#: Facet cartilage, compressible Neo-Hookean from E = 3.5 MPa, ν = 0.4 (LSSBase.java l. 1379-1447): μ = 1.25 MPa, λ = 5 MPa.
FACET = NeoHookean.from_E_nu(3.5e6, 0.40)

Material = Yeoh | MooneyRivlin | NeoHookean
