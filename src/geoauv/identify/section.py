"""Two-dimensional added mass of a cross-section in unbounded ideal fluid (panel method).

Strip theory (Fossen, *Handbook of Marine Craft Hydrodynamics*, section 6.4; thesis section
4.2) needs the added mass per unit length of each cross-section. For circles it is ρπr²; for
the rectangles of a Lego hull no closed form exists, so it is computed here by a constant-
strength source-panel method (Hess and Smith; Katz and Plotkin, *Low-Speed Aerodynamics*,
section 11.2): the potential of unit motion satisfies ∂φ/∂n = n·(mode velocity) on the contour
and the added mass is m_ij = -ρ ∮ φ_i n_j ds (n out of the body, into the fluid).

Units: lengths in m, density in kg/m³; results in kg/m (translation) and kg m²/m (rotation
about the section's centre).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

Array = NDArray[np.float64]
PANELS_BASE = 40  # panels on a rectangle's shorter side: converged to ~0.05 % (tests)
RATIO_RANGE = (0.01, 100.0)  # side ratios of the tabulated sections
TABLE_POINTS = 41  # log-spaced ratios of the spline tables


def polygon_added_mass(vertices: Array, density: float = 1.0) -> Array:
    """3x3 added-mass matrix (modes: x, y translation, rotation about the origin) of a contour.

    ``vertices`` (n x 2, m) run counter-clockwise around the section and close implicitly.
    """
    start = np.asarray(vertices, dtype=float)
    end = np.roll(start, -1, axis=0)
    mid = 0.5 * (start + end)
    tangent = end - start
    length = np.linalg.norm(tangent, axis=1)
    tangent /= length[:, None]
    normal = np.column_stack((tangent[:, 1], -tangent[:, 0]))  # outward for CCW contours
    velocity_n, potential = _influence(mid, start, tangent, normal, length)
    modes = np.column_stack((normal, mid[:, 0] * normal[:, 1] - mid[:, 1] * normal[:, 0]))
    sigma = np.linalg.solve(velocity_n, modes)
    phi = potential @ sigma
    return -density * (phi * length[:, None]).T @ modes


def _influence(points: Array, start: Array, tangent: Array, normal: Array,
               length: Array) -> tuple[Array, Array]:
    """Normal velocity and potential at ``points`` of unit source density on each panel.

    Closed forms of the integrals of (1/2π) ln r along a straight panel, in panel coordinates
    (ξ along the panel from its start, η along its normal).
    """
    rel = points[:, None, :] - start[None, :, :]
    xi = np.einsum("ijk,jk->ij", rel, tangent)
    eta = np.einsum("ijk,jk->ij", rel, normal)
    a, b = xi, xi - length[None, :]  # distances along the panel to its two ends
    r2a, r2b = a * a + eta * eta, b * b + eta * eta
    u_xi = 0.25 / np.pi * np.log(r2a / r2b)
    u_eta = 0.5 / np.pi * (np.arctan2(eta, b) - np.arctan2(eta, a))
    np.fill_diagonal(u_eta, 0.5)  # the panel's own jump, on the fluid side
    np.fill_diagonal(u_xi, 0.0)
    vel = u_xi[..., None] * tangent[None] + u_eta[..., None] * normal[None]
    velocity_n = np.einsum("ijk,ik->ij", vel, normal)
    potential = (_log_integral(-b, eta) - _log_integral(-a, eta)) / (2.0 * np.pi)
    return velocity_n, potential


def _log_integral(u: Array, eta: Array) -> Array:
    """Antiderivative of ln sqrt(u² + η²) in u (the η = 0 limit taken where it applies)."""
    r2 = u * u + eta * eta
    with np.errstate(divide="ignore", invalid="ignore"):
        log_term = np.where(r2 > 0, u * np.log(np.where(r2 > 0, r2, 1.0)), 0.0)
        atan_term = np.where(eta != 0, eta * np.arctan(u / np.where(eta != 0, eta, 1.0)), 0.0)
    return 0.5 * log_term - u + atan_term


def rectangle_contour(width: float, height: float, base: int = PANELS_BASE) -> Array:
    """CCW vertices of a width x height rectangle centred at the origin.

    Panels are cosine-spaced along each side (smaller towards the corners, where the flow is
    singular); a side of length L gets base * sqrt(L / shorter side) of them, so thin sections
    stay resolved across their gap.
    """
    w, h = 0.5 * width, 0.5 * height
    corners = np.array([(-w, -h), (w, -h), (w, h), (-w, h)])
    short = min(width, height)
    sides = []
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        count = int(np.ceil(base * np.sqrt(np.linalg.norm(b - a) / short)))
        s = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, count + 1)))[:-1]
        sides.append(a + s[:, None] * (b - a))
    return np.vstack(sides)


@lru_cache(maxsize=1)
def _tables() -> tuple[CubicSpline, CubicSpline]:
    """Splines in log(ratio) of the unit-density rectangle coefficients (computed once).

    Translation: m / across² against along/across; rotation: j / longer⁴ against
    shorter/longer side.
    """
    ratios = np.geomspace(RATIO_RANGE[0], RATIO_RANGE[1], TABLE_POINTS)
    move = [polygon_added_mass(rectangle_contour(1.0, r))[1, 1] for r in ratios]
    small = ratios[ratios <= 1.0]
    turn = [polygon_added_mass(rectangle_contour(1.0, r))[2, 2] for r in small]
    return CubicSpline(np.log(ratios), move), CubicSpline(np.log(small), turn)


def _clamped_log(ratio: float) -> float:
    """log of a side ratio held inside RATIO_RANGE; beyond it a section is a thin plate and
    the tabulated end values are within 3 % of the plate's (ρπa² normal to it, 0 edgewise)."""
    return float(np.log(np.clip(ratio, *RATIO_RANGE)))


def rectangle_added_mass(across: float, along: float, density: float) -> float:
    """Added mass per unit length (kg/m) of a rectangle moving along its side ``along``.

    ``across`` is the side normal to the motion (m). DNV-RP-H103 Table A-1 tabulates the same
    quantity as C_A ρ π (across/2)² (C_A = 1.51 for a square).
    """
    return density * across**2 * float(_tables()[0](_clamped_log(along / across)))


def rectangle_rotational_added_mass(width: float, height: float, density: float) -> float:
    """Added moment of inertia per unit length (kg m²/m) of a rectangle turning about its centre."""
    longer, shorter = max(width, height), min(width, height)
    return density * longer**4 * float(_tables()[1](_clamped_log(shorter / longer)))


def circle_added_mass(radius: float, density: float) -> float:
    """Added mass per unit length of a circle, ρπr² (exact); its rotational one is zero."""
    return density * np.pi * radius**2
