"""A vehicle as a list of components: mass properties and strip-theory added mass.

Thesis section 4.2: "The theoretical added masses were computed for each component of the LAUV
(hull, RCX motors, XL motors, motor multiplexer, and batteries) and summed up." Each component
is a box or a circular cylinder in body axes (b1 fore, b2 starboard, b3 keel), positioned by
its centre in the file's reference frame (m). File format: docs/identification.md.

Strip theory (Fossen 2011, section 6.4): the added mass for a translation along axis k is the
2-D added mass of the cross-sections normal to a strip axis l ⊥ k, integrated along l; for a
rotation about k, either ∫ s² a(s) ds of the sections normal to l ⊥ k (moving with speed Ωs)
or ∫ a_rot ds of the sections normal to k (turning in their plane). A non-slender component
admits several such choices; the one along its longest extent is used and the others give
the model spread reported as its uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geoauv.errors import DataFileError
from geoauv.identify.section import (
    circle_added_mass,
    rectangle_added_mass,
    rectangle_rotational_added_mass,
)
from geoauv.tomlread import Reader, open_data_file
from geoauv.vehicle import BODY_M, GRAVITY, MASS_KG, SIZE_M

Array = NDArray[np.float64]
AXIS_NAMES = ("x", "y", "z")
QUADRATURE = np.polynomial.legendre.leggauss(24)  # nodes on [-1, 1] for round sections
WATER = 1000.0  # kg/m^3, fresh water (the thesis's pool)


@dataclass(frozen=True)
class Component:
    """One part of the vehicle: a box (``size`` along x, y, z) or a cylinder along ``axis``.

    ``volume`` is the water it displaces (m³; the solid's volume unless the file says
    otherwise, 0 for free-flooding parts); ``inertia`` is "solid", "shell" (box walls) or an
    explicit diagonal inertia about its centre (kg m²). Sigmas are 1-σ uncertainties.
    """

    name: str
    shape: str
    size: tuple[float, float, float]  # box extents, or (2r, 2r, L) rotated onto the axes
    axis: int  # cylinder axis (0, 1, 2); -1 for boxes
    position: tuple[float, float, float]
    mass: float
    volume: float | None  # None: the solid's own volume
    inertia: str | tuple[float, float, float]
    wetted: bool
    mass_sigma: float = 0.0
    size_sigma: float = 0.0

    @property
    def radius(self) -> float:
        return 0.5 * self.size[(self.axis + 1) % 3]

    @property
    def displaced(self) -> float:
        """Displaced volume (m³)."""
        return solid_volume(self) if self.volume is None else self.volume


@dataclass(frozen=True)
class Fluid:
    density: float = WATER
    gravity: float = GRAVITY


@dataclass(frozen=True)
class MassProperties:
    """Totals of a component list about its centre of gravity (body axes, SI)."""

    mass: float
    volume: float
    weight: float
    buoyancy: float
    center_of_gravity: Array  # in the file's reference frame
    center_of_buoyancy: Array  # in the file's reference frame
    inertia: Array  # diagonal of the rigid-body inertia about the CG (kg m^2)
    products_of_inertia: Array  # Ixy, Ixz, Iyz about the CG (kg m^2), neglected in G

    @property
    def net_buoyancy(self) -> float:
        return self.buoyancy - self.weight


@dataclass(frozen=True)
class AddedMass:
    """Strip-theory added masses m_f (kg) and inertias j_f about the CG (kg m²).

    ``spread`` holds, per entry, the largest difference to the other admissible strip
    directions (the model uncertainty of strip theory on non-slender parts).
    """

    values: Array  # (m1, m2, m3, j1, j2, j3) added
    spread: Array
    method: str = "strip theory"


def load_components(path: str | Path) -> tuple[tuple[Component, ...], Fluid]:
    """Read a component file (docs/identification.md); errors name file, field and value."""
    path = Path(path)
    top = open_data_file(path, "component")
    fluid = _fluid(top)
    entries = top.get("component")
    if not isinstance(entries, list) or not entries:
        raise top.fail("component", entries, "one or more [[component]] tables")
    parts = tuple(_component(Reader(e, str(path), f"component[{k}].", DataFileError))
                  for k, e in enumerate(entries))
    top.finish()
    return parts, fluid


def _fluid(top: Reader) -> Fluid:
    if not top.has("fluid"):
        return Fluid()
    table = top.table("fluid")
    fluid = Fluid(
        density=table.number("density_kg_m3", "kg/m^3", positive=True, default=WATER),
        gravity=table.number("gravity_m_s2", "m/s^2", positive=True, default=GRAVITY),
    )
    table.finish()
    return fluid


def _component(c: Reader) -> Component:
    name = c.text("name")
    shape = c.text("shape")
    if shape == "box":
        size, axis = c.vector("size_m", 3, "", rng=SIZE_M), -1
    elif shape == "cylinder":
        axis_name = c.text("axis")
        if axis_name not in AXIS_NAMES:
            raise c.fail("axis", axis_name, "one of x, y, z (the body axis the cylinder lies on)")
        axis = AXIS_NAMES.index(axis_name)
        diameter = 2.0 * c.number("radius_m", "", rng=SIZE_M)
        size = [diameter] * 3
        size[axis] = c.number("length_m", "", rng=SIZE_M)
        size = tuple(size)
    else:
        raise c.fail("shape", shape, '"box" or "cylinder"')
    part = Component(
        name=name, shape=shape, size=size, axis=axis,
        position=c.vector("position_m", 3, "", rng=BODY_M),
        mass=c.number("mass_kg", "", rng=MASS_KG),
        volume=c.number("displaced_volume_m3", "m^3", nonneg=True, default=None),
        inertia=_inertia_spec(c, shape),
        wetted=c.flag("added_mass", True),
        mass_sigma=c.number("mass_sigma_kg", "kg", nonneg=True, default=0.0),
        size_sigma=c.number("size_sigma_m", "m", nonneg=True, default=0.0),
    )
    c.finish()
    return part


def _inertia_spec(c: Reader, shape: str) -> str | tuple[float, float, float]:
    value = c.get("inertia", "solid")
    if isinstance(value, list):
        return c.vector("inertia", 3, "kg m^2 about the component's centre", nonneg=True)
    if value == "shell" and shape != "box":
        raise c.fail("inertia", value, '"solid" or three numbers (shell is for boxes)')
    if value not in ("solid", "shell"):
        raise c.fail("inertia", value, '"solid", "shell" or three numbers (kg m^2)')
    return value


def solid_volume(part: Component) -> float:
    """Geometric volume of the component (m³)."""
    if part.shape == "box":
        return float(np.prod(part.size))
    return float(np.pi * part.radius**2 * part.size[part.axis])


def own_inertia(part: Component) -> Array:
    """Diagonal inertia of the component about its own centre (kg m²)."""
    if not isinstance(part.inertia, str):
        return np.array(part.inertia)
    a = np.array(part.size)
    if part.shape == "cylinder":
        r, length = part.radius, part.size[part.axis]
        out = np.full(3, part.mass * (3 * r * r + length * length) / 12.0)
        out[part.axis] = 0.5 * part.mass * r * r
        return out
    if part.inertia == "solid":
        return part.mass / 12.0 * np.array([a[1]**2 + a[2]**2, a[0]**2 + a[2]**2,
                                            a[0]**2 + a[1]**2])
    return _shell_inertia(part.mass, a)


def _shell_inertia(mass: float, a: Array) -> Array:
    """Thin closed box of uniform areal density: its six faces as plates."""
    areas = np.array([a[1] * a[2], a[0] * a[2], a[0] * a[1]])  # faces normal to x, y, z
    density = mass / (2.0 * areas.sum())
    out = np.zeros(3)
    for n in range(3):  # the pair of faces normal to axis n, at +-a[n]/2
        m_face = density * areas[n]
        for k in range(3):
            in_plane = [a[j] ** 2 for j in range(3) if j not in (n, k)]
            plate = m_face * sum(in_plane) / 12.0 if k == n else m_face * (
                a[3 - n - k] ** 2 / 12.0 + a[n] ** 2 / 4.0)
            out[k] += 2.0 * plate
    return out


def mass_properties(parts: tuple[Component, ...], fluid: Fluid = Fluid()) -> MassProperties:
    """Weight, displaced volume, centres and inertia about the CG of a component list."""
    masses = np.array([p.mass for p in parts])
    volumes = np.array([p.displaced for p in parts])
    where = np.array([p.position for p in parts])
    mass, volume = masses.sum(), volumes.sum()
    cg = masses @ where / mass
    cb = volumes @ where / volume if volume > 0 else cg.copy()
    d = where - cg
    squares = d * d
    inertia = sum(own_inertia(p) for p in parts) + masses @ (squares.sum(axis=1)[:, None]
                                                              - squares)
    products = -masses @ np.column_stack((d[:, 0] * d[:, 1], d[:, 0] * d[:, 2], d[:, 1] * d[:, 2]))
    return MassProperties(mass=float(mass), volume=float(volume),
                          weight=float(mass * fluid.gravity),
                          buoyancy=float(fluid.density * fluid.gravity * volume),
                          center_of_gravity=cg, center_of_buoyancy=cb, inertia=inertia,
                          products_of_inertia=products)


def added_mass(parts: tuple[Component, ...], fluid: Fluid = Fluid(),
               about: Array | None = None) -> AddedMass:
    """Strip-theory added masses of the wetted components, rotations about ``about`` (the CG
    by default): j_k = Σ own j_k + d_i² m_j + d_j² m_i for the other two axes i, j."""
    about = mass_properties(parts, fluid).center_of_gravity if about is None else about
    values, spread = np.zeros(6), np.zeros(6)
    for part in (p for p in parts if p.wetted):
        best, spans = _component_added_mass(part, fluid.density)
        d = np.array(part.position) - about
        shifted = best.copy()
        for k in range(3):
            i, j = (k + 1) % 3, (k + 2) % 3
            shifted[3 + k] += d[i] ** 2 * best[j] + d[j] ** 2 * best[i]
        values += shifted
        spread += spans
    return AddedMass(values=values, spread=spread)


def _component_added_mass(part: Component, rho: float) -> tuple[Array, Array]:
    """Own added masses (m_x, m_y, m_z, j_x, j_y, j_z about its centre) and their spreads."""
    best, spread = np.zeros(6), np.zeros(6)
    for k in range(3):
        for dof, candidates in ((k, _translation_candidates(part, k, rho)),
                                (3 + k, _rotation_candidates(part, k, rho))):
            extents = [extent for extent, _ in candidates]
            values = np.array([value for _, value in candidates])
            chosen = values[int(np.argmax(extents))]
            best[dof] = chosen
            spread[dof] = np.max(np.abs(values - chosen))
    return best, spread


def _translation_candidates(part: Component, k: int, rho: float) -> list[tuple[float, float]]:
    """(strip length, added mass) for a translation along k, per strip axis l ⊥ k."""
    return [(part.size[l_axis], _integrate(part, l_axis, ("move", k, 3 - k - l_axis), 0, rho))
            for l_axis in range(3) if l_axis != k]


def _rotation_candidates(part: Component, k: int, rho: float) -> list[tuple[float, float]]:
    """(strip length, added inertia) for a rotation about k: ∫ s² a_o ds per strip axis l ⊥ k
    (sections moving along o at speed Ωs), and ∫ a_rot ds along k."""
    out = [(part.size[l_axis], _integrate(part, l_axis, ("move", 3 - k - l_axis, k), 2, rho))
           for l_axis in range(3) if l_axis != k]
    out.append((part.size[k], _integrate(part, k, ("turn", (k + 1) % 3, (k + 2) % 3), 0, rho)))
    return out


def _integrate(part: Component, l_axis: int, mode: tuple[str, int, int], power: int,
               rho: float) -> float:
    """∫ s^power a(s) ds along l_axis over the component (s from its centre).

    ``mode`` is ("move", along, across) for a section translating along axis ``along``, or
    ("turn", i, j) for one turning in the (i, j) plane. Box sections are rectangles of
    constant extent. A cylinder cut along its axis has circular sections (ρπr² exactly, no
    added inertia when turning); cut across it, rectangles of width 2 sqrt(r² - s²), integrated
    by Gauss-Legendre quadrature.
    """
    half = 0.5 * part.size[l_axis]
    if part.shape == "box" or l_axis == part.axis:
        moment = 2.0 * half ** (power + 1) / (power + 1)
        if part.shape == "box":
            return _rectangle(np.array(part.size), mode, rho) * moment
        return (circle_added_mass(part.radius, rho) if mode[0] == "move" else 0.0) * moment
    nodes, weights = QUADRATURE  # s = r sin(θ): smooth in θ, no square-root end points
    third = 3 - l_axis - part.axis
    total = 0.0
    for theta, w in zip(nodes * np.pi / 2, weights * np.pi / 2, strict=True):
        extent = np.array(part.size, dtype=float)
        extent[third] = 2.0 * half * np.cos(theta)
        total += w * half * np.cos(theta) * (half * np.sin(theta)) ** power * _rectangle(
            extent, mode, rho)
    return total


def _rectangle(extent: Array, mode: tuple[str, int, int], rho: float) -> float:
    """2-D added mass (kg/m) or inertia (kg m²/m) of a rectangular section of ``extent``."""
    kind, a, b = mode
    if kind == "move":
        return rectangle_added_mass(extent[b], extent[a], rho)
    return rectangle_rotational_added_mass(extent[a], extent[b], rho)
