"""Soil springs and dashpots of the floating foundation (paper sec. 3, Figure 3), no ROS:
one per DOF [x, y, z, rx, ry, rz] (lab axes) at the centre P of the base, from the
block's footprint and the soil's shear modulus, Poisson ratio and density.
lab_env_node.foundation chooses the model (FoundationParams.stiffness_model) and builds
the rigid body on these springs.

* stiffness_model "gazetas" (default): static stiffness of a rigid rectangular
  surface foundation on a homogeneous half-space, Gazetas, G. (1991) "Formulas
  and charts for impedances of surface and embedded foundations", J. Geotech.
  Eng. 117(9), Table 1 (2L x 2B, L >= B, chi = B/L, I_bx = 4/3 B^3 L,
  I_by = 4/3 B L^3, J_t = I_bx + I_by)::

      K_z  = 2GL/(1-nu) (0.73 + 1.54 chi^0.75)
      K_y  = 2GL/(2-nu) (2 + 2.5 chi^0.85)                     (short direction)
      K_x  = K_y - 0.2/(0.75-nu) G L (1 - chi)                  (long direction)
      K_rx = G/(1-nu) I_bx^0.75 (L/B)^0.25 (2.4 + 0.5 chi)      (about long axis)
      K_ry = 3G/(1-nu) I_by^0.75 (L/B)^0.15
      K_t  = G J_t^0.75 (4 + 11 (1 - chi)^10)

  embedment D > 0 (sidewall contact d = D over the full depth): Gazetas (1991)
  Table 2 factors (see :func:`gazetas_embedment_factors`); the sidewall
  sway-rocking cross stiffness is neglected.
* stiffness_model "lysmer": equivalent-disc analogues (Lysmer vertical, Hall
  sliding/rocking), as used by the German Geotechnical Society's
  recommendations (DGGT Arbeitskreis Baugrunddynamik 1998, ref. [4] of the
  paper) and Richart, Hall & Woods (1970) Table 7-2.
* dashpots (both models): the same frequency-independent analogues with
  equivalent radii r (area, area moment, polar moment)::

      C_z = 3.4 r^2 sqrt(rho G)/(1-nu)         C_x = C_y = 18.4 (1-nu) r^2 sqrt(rho G)/(7-8nu)
      C_r = 0.8 r^4 sqrt(rho G)/((1-nu)(1+B_r)),  B_r = 3(1-nu) I_0/(8 rho r^5)
      C_t = sqrt(K_t I_t)/(1+2 B_t),              B_t = I_t/(rho r^5),  K_t = 16 G r^3/3

  (I_0, I_t: mass moments of inertia about the base axes).  Radiation damping
  only; material damping and the embedment's extra radiation are neglected.
"""

from __future__ import annotations

import numpy as np


def _long_short(lx: float, ly: float) -> tuple[float, float, np.ndarray]:
    """Half-dimensions L >= B and the permutation Gazetas axes -> lab DOFs."""
    if lx >= ly:
        return lx / 2, ly / 2, np.arange(6)
    return ly / 2, lx / 2, np.array([1, 0, 2, 4, 3, 5])


def gazetas_surface_stiffness(g: float, nu: float, lx: float, ly: float) -> np.ndarray:
    """Gazetas (1991) Table 1 static stiffnesses [x, y, z, rx, ry, rz] (lab axes)."""
    L, B, perm = _long_short(lx, ly)
    chi = B / L
    ibx, iby = 4 / 3 * B**3 * L, 4 / 3 * B * L**3
    k_y = 2 * g * L / (2 - nu) * (2 + 2.5 * chi**0.85)
    k = np.array([
        k_y - 0.2 / (0.75 - nu) * g * L * (1 - chi),
        k_y,
        2 * g * L / (1 - nu) * (0.73 + 1.54 * chi**0.75),
        g / (1 - nu) * ibx**0.75 * (L / B) ** 0.25 * (2.4 + 0.5 * chi),
        3 * g / (1 - nu) * iby**0.75 * (L / B) ** 0.15,
        g * (ibx + iby) ** 0.75 * (4 + 11 * (1 - chi) ** 10),
    ])
    return k[perm]


def gazetas_embedment_factors(lx: float, ly: float, depth: float) -> np.ndarray:
    """Gazetas (1991) Table 2 factors K_emb / K_surf, full sidewall contact d = D."""
    if depth <= 0.0:
        return np.ones(6)
    L, B, perm = _long_short(lx, ly)
    d = D = depth
    chi, a_w, h = B / L, 4 * d * (B + L), D - d / 2
    sway = 1 + 0.15 * np.sqrt(D / B)
    eta = np.array([
        sway * (1 + 0.52 * (h * a_w / (L * B**2)) ** 0.4),
        sway * (1 + 0.52 * (h * a_w / (B * L**2)) ** 0.4),
        (1 + D / (21 * B) * (1 + 1.3 * chi)) * (1 + 0.2 * (a_w / (4 * B * L)) ** (2 / 3)),
        1 + 1.26 * d / B * (1 + d / B * (d / D) ** -0.2 * np.sqrt(B / L)),
        1 + 0.92 * (d / L) ** 0.6 * (1.5 + (d / L) ** 1.9 * (d / D) ** -0.6),
        1 + 1.4 * (1 + B / L) * (d / B) ** 0.9,
    ])
    return eta[perm]


def equivalent_radii(lx: float, ly: float) -> np.ndarray:
    """Equivalent disc radii [x, y, z, rx, ry, rz]: same area / area moments."""
    area, ibx, iby = lx * ly, lx * ly**3 / 12, ly * lx**3 / 12
    r_a = np.sqrt(area / np.pi)
    return np.array([r_a, r_a, r_a, (4 * ibx / np.pi) ** 0.25,
                     (4 * iby / np.pi) ** 0.25, (2 * (ibx + iby) / np.pi) ** 0.25])


def lysmer_stiffness(g: float, nu: float, lx: float, ly: float) -> np.ndarray:
    """Disc analogues (Richart, Hall & Woods 1970; DGGT 1998) [x, y, z, rx, ry, rz]."""
    r = equivalent_radii(lx, ly)
    sway = 32 * (1 - nu) * g / (7 - 8 * nu)
    rock = 8 * g / (3 * (1 - nu))
    return np.array([sway * r[0], sway * r[1], 4 * g * r[2] / (1 - nu),
                     rock * r[3] ** 3, rock * r[4] ** 3, 16 * g * r[5] ** 3 / 3])


def analog_damping(g: float, nu: float, rho: float, lx: float, ly: float,
                   mass: float, base_inertia: np.ndarray) -> np.ndarray:
    """Radiation dashpots [x, y, z, rx, ry, rz] of the disc analogues (see module doc).

    base_inertia: mass moments of inertia (3,) about the base axes through P.
    """
    r, z = equivalent_radii(lx, ly), np.sqrt(rho * g)
    sway = 18.4 * (1 - nu) * z / (7 - 8 * nu)
    c = np.empty(6)
    c[0], c[1] = sway * r[0] ** 2, sway * r[1] ** 2
    c[2] = 3.4 * r[2] ** 2 * z / (1 - nu)
    for i in (3, 4):
        b_r = 3 * (1 - nu) * base_inertia[i - 3] / (8 * rho * r[i] ** 5)
        c[i] = 0.8 * r[i] ** 4 * z / ((1 - nu) * (1 + b_r))
    b_t = base_inertia[2] / (rho * r[5] ** 5)
    c[5] = np.sqrt(16 * g * r[5] ** 3 / 3 * base_inertia[2]) / (1 + 2 * b_t)
    return c
