"""Intra-abdominal pressure (IAP) from the abdominal-wall compression, as a body element
(Remus et al. 2023, Sect. 2.5, Fig. 6, Eq. 3).

The abdominal muscles EO, IO and TA pull the quasi-massless plate AP_IAP against the kinematic plate
AP; the FrameSpring between them (sim.forces.frame_spring) transmits the compression F_AP along the
plate normal. The abdominal cavity is a cylinder of height h_AC and diameter d_AC at constant volume
V_AC = π d_AC² h_AC / 4, with rigid diaphragm and pelvic floor (Remus et al. 2023 after Stokes et
al. 2011). With an effective muscle entwinement c_w = 0.6 (Eq. 3)

    F_IAP = (1/c_w) · d_AC/(4 h_AC) · F_AP = π d_AC²/4 · p_IAP,   i.e.  p_IAP = F_AP / (c_w π d_AC h_AC),

plus an offset of 4 mmHg in the unloaded state (Andersson et al. 1977; Schultz et al. 1982;
Nachemson et al. 1986; Mueller et al. 1998) and capped at 200 mmHg (Essendrop 2003):

    s = p_0 + max(F_AP, 0) / (c_w π d_AC h_AC),    p_IAP = cap(s),

where only compression (F_AP > 0: AP_IAP displaced inward, along the spring's ``normal_C``, relative
to AP) raises the pressure (kink at F_AP = 0, one-sided derivative 0 for F_AP ≤ 0). The cap is
C1-smooth: cap(s) = s below p_max − w, p_max above p_max + w, and s − (s − p_max + w)²/(4w) between
(w = ``cap_blend_Pa``, a modelling choice). h_AC = |x_D − x_P| is the current distance between the
diaphragm centre x_D (on the thorax, 5.1 cm anterior of T12, Remus et al. 2023, Sect. 2.5) and a
pelvic-floor point x_P (on the pelvis); d_AC = √(4 V_AC/(π h_AC)), so F_IAP = V_AC p_IAP / h_AC.

F_IAP acts on the thorax at x_D along u = R_thorax u_B, a direction fixed in the thorax frame
("perpendicular to the diaphragm ... changed its direction with the thorax"); by default the
cylinder axis x_D − x_P at the reference, the normal of the rigid diaphragm face of the cylinder
(Fig. 6C). It is reacted at x_P on the pelvis (−F_IAP u; dropped when the pelvis is fixed). The
element has no potential (energy 0). Its exact tangent includes the dependence through F_AP (both
spring frames, incl. the prescribed plate AP through its pose callback if the spring's
``prescribed_coupling`` is on), through h_AC and through the rotating direction u.

Pressures are in Pa inside; mmHg only in outputs (:attr:`IAPState.iap_mmHg`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.bodies.multibody import Kinematics, Multibody, skew
from sim.forces.elements import Context, ElementResult
from sim.forces.frame_spring import FrameSpring, add_wrench, point_twist_jacobian

#: 1 mmHg [Pa] (conventional millimetre of mercury, 101325/760 Pa)
MMHG_PA = 101325.0 / 760.0


@dataclass(frozen=True)
class AbdominalCavity:
    """Parameters of the IAP model (SI units). ``d_AC_ref_m``, the cavity diameter at the reference, is not
    sourced (it fixes V_AC with the reference h_AC): the model derives it from its geometry or takes it from
    the configuration, so it has no default."""

    d_AC_ref_m: float
    c_w: float = 0.6                            # effective muscle entwinement [-], Remus et al. 2023, Eq. 3
    p_offset_Pa: float = 4.0 * MMHG_PA          # unloaded IAP: Andersson et al. 1977; Schultz et al. 1982;
    #                                             Nachemson et al. 1986; Mueller et al. 1998 (Remus et al. 2023)
    p_max_Pa: float = 200.0 * MMHG_PA           # maximum IAP: Essendrop 2003 (Remus et al. 2023)
    cap_blend_Pa: float = 2.0 * MMHG_PA         # half-width of the C1 blend of the cap: not sourced (modelling choice)
    diaphragm_anterior_of_T12_m: float = 0.051  # diaphragm centre anterior of T12: Remus et al. 2023, Sect. 2.5

    def __post_init__(self):
        if not 0 < self.c_w <= 1:
            raise ValueError(f"AbdominalCavity: c_w = {self.c_w}, expected 0 < c_w <= 1")
        if not 0 <= self.p_offset_Pa < self.p_max_Pa - self.cap_blend_Pa or self.cap_blend_Pa < 0:
            raise ValueError("AbdominalCavity: need 0 <= p_offset < p_max - cap_blend and cap_blend >= 0")
        if self.d_AC_ref_m <= 0:
            raise ValueError(f"AbdominalCavity: d_AC_ref_m = {self.d_AC_ref_m}, expected > 0")

    def pressure(self, s: float) -> tuple[float, float]:
        """Capped pressure cap(s) [Pa] and its derivative (C1 blend of half-width cap_blend_Pa)."""
        pm, w = self.p_max_Pa, self.cap_blend_Pa
        if s <= pm - w:
            return float(s), 1.0
        if s >= pm + w:
            return float(pm), 0.0
        t = s - pm + w
        return float(s - t * t / (4 * w)), float(1 - t / (2 * w))


def diaphragm_centre(T12_W, anterior_W, cavity: AbdominalCavity) -> np.ndarray:
    """Diaphragm centre 5.1 cm anterior of T12 (Remus et al. 2023, Sect. 2.5) [m], world."""
    a = np.asarray(anterior_W, float)
    return np.asarray(T12_W, float) + cavity.diaphragm_anterior_of_T12_m * a / np.linalg.norm(a)


@dataclass(frozen=True)
class IAPState:
    """IAP results of one evaluation (SI)."""

    p_IAP_Pa: float
    F_AP_N: float
    F_IAP_N: float
    h_AC_m: float
    d_AC_m: float
    capped: bool                  # the cap blend is active (s > p_max − w)

    @property
    def iap_mmHg(self) -> float:
        return self.p_IAP_Pa / MMHG_PA


@dataclass(frozen=True, eq=False)
class IntraAbdominalPressure:
    """IAP force on the thorax from the compression F_AP of ``spring`` (module docstring).
    Points are body-frame coordinates (``*_B``: r = R_WBᵀ (x − p_WB)), ``direction_B`` a unit vector in
    the thorax frame, ``V_AC_m3`` the constant cavity volume."""

    name: str
    spring: FrameSpring
    thorax: str
    diaphragm_B: np.ndarray
    direction_B: np.ndarray
    pelvis: str
    pelvic_floor_B: np.ndarray
    V_AC_m3: float
    cavity: AbdominalCavity = field(default_factory=AbdominalCavity)

    def __post_init__(self):
        u = np.asarray(self.direction_B, float)
        if u.shape != (3,) or abs(np.linalg.norm(u) - 1) > 1e-12:
            raise ValueError(f"{self.name}: direction_B must be a unit 3-vector, got {self.direction_B}")
        if not self.V_AC_m3 > 0:
            raise ValueError(f"{self.name}: V_AC_m3 = {self.V_AC_m3}, expected > 0")

    @classmethod
    def from_reference(cls, name: str, spring: FrameSpring, mb: Multibody, kin: Kinematics, thorax: str,
                       diaphragm_W, pelvis: str, pelvic_floor_W, cavity: AbdominalCavity,
                       direction_W=None) -> "IntraAbdominalPressure":
        """Element from world points at the reference configuration ``kin``: h_AC,ref = |x_D − x_P|,
        V_AC = π d_AC,ref² h_AC,ref / 4; direction (default) the unit cylinder axis x_D − x_P."""
        t, p = mb.body_index(thorax), mb.body_index(pelvis)
        xD, xP = np.asarray(diaphragm_W, float), np.asarray(pelvic_floor_W, float)
        h = float(np.linalg.norm(xD - xP))
        if h <= 0:
            raise ValueError(f"{name}: diaphragm centre and pelvic-floor point coincide")
        u = (xD - xP) / h if direction_W is None else np.asarray(direction_W, float) / np.linalg.norm(direction_W)
        RT = kin.R_WB[t]
        return cls(name, spring, thorax, RT.T @ (xD - kin.p_WB[t]), RT.T @ u, pelvis,
                   kin.R_WB[p].T @ (xP - kin.p_WB[p]), np.pi * cavity.d_AC_ref_m ** 2 * h / 4, cavity)

    def points(self, kin: Kinematics, mb: Multibody):
        t, p = mb.body_index(self.thorax), mb.body_index(self.pelvis)
        xD = kin.p_WB[t] + kin.R_WB[t] @ self.diaphragm_B
        xP = kin.p_WB[p] + kin.R_WB[p] @ self.pelvic_floor_B
        return xD, xP, kin.R_WB[t] @ self.direction_B

    def evaluate(self, ctx: Context, tangent: bool = True) -> ElementResult:
        mb, kin = ctx.mb, ctx.kin
        cav = self.cavity
        t, pl = mb.body_index(self.thorax), mb.body_index(self.pelvis)
        n6 = 6 * mb.n_bodies
        xD, xP, u = self.points(kin, mb)
        hv = xD - xP
        h = float(np.linalg.norm(hv))
        V = self.V_AC_m3
        d_AC = float(np.sqrt(4 * V / (np.pi * h)))
        F_AP, dF_AP = self.spring.axial_force(ctx, gradient=tangent)
        comp = max(F_AP, 0.0)
        a = cav.c_w * np.pi * d_AC * h               # = c_w √(4π V h)
        s = cav.p_offset_Pa + comp / a
        p, dp_ds = cav.pressure(s)
        F = V * p / h
        f = F * u
        W = np.zeros(n6)
        K = np.zeros((n6, n6)) if tangent else None
        dwD = dwP = None
        if tangent:
            sp = self.spring
            cc = sp.coupling_columns == "all"
            G_D = point_twist_jacobian(mb, kin, t, xD, sp.prescribed_coupling, sp.fd_step, cc)
            G_P = point_twist_jacobian(mb, kin, pl, xP, sp.prescribed_coupling, sp.fd_step, cc)
            dh = (hv / h) @ (G_D[:3] - G_P[:3])
            dcomp = dF_AP if F_AP > 0 else np.zeros(n6)
            ds = dcomp / a - 0.5 * (s - cav.p_offset_Pa) / h * dh      # a ∝ √h
            dF = (V / h) * dp_ds * ds - (V * p / h ** 2) * dh
            df = np.outer(u, dF) - F * skew(u) @ G_D[3:]               # δu = ω_thorax × u
            dwD = np.vstack([df, np.zeros((3, n6))])
            dwP = -dwD
        add_wrench(W, K, mb, kin, t, xD, np.concatenate([f, np.zeros(3)]), dwD)
        add_wrench(W, K, mb, kin, pl, xP, np.concatenate([-f, np.zeros(3)]), dwP)
        st = IAPState(p, F_AP, F, h, d_AC, s > cav.p_max_Pa - cav.cap_blend_Pa)
        return ElementResult(energy=0.0, W=W, Kbb=K, detail=st)
