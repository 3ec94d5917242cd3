"""Three-dimensional added mass by a panel (boundary element) method, with Capytaine.

The vehicle runs deeply submerged: potential flow in an unbounded fluid, no free surface and
no sea bottom (Capytaine's ``free_surface=inf``, ``water_depth=inf``; the Green function is
then the Rankine source 1/r and the added mass does not depend on frequency). Each rigid-body
mode (surge .. yaw, rotations about ``about``) is a radiation problem; the added-mass matrix
is A_ij = Re(F_i^(j)) / ω² (Newman, Marine Hydrodynamics, §4.11). The direct (Green's
identity) formulation is used: on a polyhedral sphere it converges much faster than the
source formulation (144 panels: 0.5 % against 8 %).

The surface is a mesh file (any format ``capytaine.load_mesh`` reads) or the wetted
components of a component file meshed as boxes and cylinders and joined, less the panels
inside or on another part (``components_mesh``). Where parts overlap or touch, the seams are
then not exactly closed: the result is approximate, and ``overlaps`` names the pairs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from geoauv.errors import DataFileError, InputError
from geoauv.identify.components import AddedMass, Component, Fluid, mass_properties

Array = NDArray[np.float64]
PANEL_SIZE = 0.02  # m, default largest panel edge for meshed components
OMEGA = 1.0  # rad/s: any; without a free surface the added mass is frequency-free

WATER = Fluid()  # the default fluid of the components' estimates


def _capytaine():
    """The capytaine module, or one clear line saying how to get it (an optional extra)."""
    try:
        import capytaine
    except ImportError:
        raise InputError("needs Capytaine: pip install 'geoauv[panel]' (capytaine >= 3, "
                         "GPL-3.0)", field="method", value="panel") from None
    return capytaine


def added_mass_matrix(mesh, rho: float, about: Array) -> Array:
    """6x6 added-mass matrix (kg, kg m, kg m²) of a closed surface mesh (body axes, rotations
    about ``about``, m) in an unbounded fluid of density ``rho``."""
    cpt = _capytaine()

    cpt.set_logging("WARNING")
    body = cpt.FloatingBody(mesh=mesh, dofs=cpt.rigid_body_dofs(
        rotation_center=tuple(float(v) for v in about)))
    problems = [cpt.RadiationProblem(body=body, radiating_dof=dof, omega=OMEGA,
                                     free_surface=np.inf, water_depth=np.inf, rho=rho)
                for dof in body.dofs]
    results = cpt.BEMSolver(method="direct").solve_all(problems, progress_bar=False)
    names = list(body.dofs)
    matrix = np.array([[r.added_mass[n] for r in results] for n in names])
    return 0.5 * (matrix + matrix.T)  # symmetric in theory; the discretisation is not exactly


def component_mesh(part: Component, panel: float = PANEL_SIZE):
    """A closed capytaine mesh of a box or cylinder component at its position (m)."""
    cpt = _capytaine()

    centre = np.array(part.position, dtype=float)
    if part.shape == "box":
        counts = tuple(max(2, int(np.ceil(s / panel))) for s in part.size)
        return cpt.mesh_parallelepiped(size=part.size, center=tuple(centre), resolution=counts)
    length, radius = part.size[part.axis], part.radius
    around = max(8, int(np.ceil(2 * np.pi * radius / panel)))
    mesh = cpt.mesh_horizontal_cylinder(
        length=length, radius=radius, center=(0.0, 0.0, 0.0),
        resolution=(max(2, int(np.ceil(radius / panel))), around,
                    max(2, int(np.ceil(length / panel)))))
    if part.axis == 1:
        mesh = mesh.rotated_z(np.pi / 2)
    elif part.axis == 2:
        mesh = mesh.rotated_y(np.pi / 2)
    return mesh.translated(tuple(centre))


def components_mesh(parts: tuple[Component, ...], panel: float = PANEL_SIZE):
    """The wetted components' meshes joined into one body, each less the panels whose centres
    lie inside or on another wetted component (touching faces would coincide and make the
    boundary-integral equations singular; what remains approximates the union's surface)."""
    wetted = [p for p in parts if p.wetted]
    if not wetted:
        raise DataFileError("no wetted component (added_mass = true) to mesh")
    mesh = None
    for k, part in enumerate(wetted):
        own = component_mesh(part, panel)
        centres = own.faces_centers
        covered = np.zeros(centres.shape[0], dtype=bool)
        for j, other in enumerate(wetted):
            if j != k:
                covered |= _inside(other, centres, 1e-3 * panel)
        if covered.all():
            continue
        if covered.any():
            own = own.extract_faces(np.flatnonzero(~covered))
        mesh = own if mesh is None else mesh + own
    return mesh


def _inside(part: Component, points: Array, tol: float) -> Array:
    """Points (n, 3) inside or on the surface of a box or cylinder component (within tol)."""
    d = points - np.array(part.position)
    half = 0.5 * np.array(part.size) + tol
    if part.shape == "box":
        return np.all(np.abs(d) <= half, axis=1)
    across = [i for i in range(3) if i != part.axis]
    radial = np.hypot(d[:, across[0]], d[:, across[1]])
    return (np.abs(d[:, part.axis]) <= half[part.axis]) & (radial <= part.radius + tol)


def overlaps(parts: tuple[Component, ...]) -> list[tuple[str, str]]:
    """Pairs of wetted components whose bounding boxes overlap (panels inside the union)."""
    wetted = [p for p in parts if p.wetted]
    out = []
    for i, a in enumerate(wetted):
        for b in wetted[i + 1:]:
            gap = np.abs(np.subtract(a.position, b.position)) - 0.5 * (np.add(a.size, b.size))
            if np.all(gap < -1e-9):
                out.append((a.name, b.name))
    return out


def load_hull_mesh(path: str | Path):
    """A mesh file read by capytaine (STL, GDF, MSH, ...), or one clear line."""
    cpt = _capytaine()

    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: no such mesh file")
    try:
        return cpt.load_mesh(str(path))
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bad file
        raise DataFileError(f"{path}: cannot read the mesh: {exc}") from None


def panel_added_mass(parts: tuple[Component, ...], fluid: Fluid = WATER,
                     about: Array | None = None, mesh=None,
                     panel: float | None = None) -> AddedMass:
    """3-D added masses (diagonal, rotations about ``about``, the CG by default) by the panel
    method on ``mesh`` or the wetted components meshed with panels of
    ``panel`` m; ``spread`` is the change from panels 1.5 times larger (discretisation)."""
    about = mass_properties(parts, fluid).center_of_gravity if about is None else about
    size = panel or PANEL_SIZE
    if mesh is not None:
        values = np.diag(added_mass_matrix(mesh, fluid.density, about))
        return AddedMass(values=values, spread=np.zeros(6),
                         method=f"panel method (Capytaine, mesh of {mesh.nb_faces} panels)")
    fine = components_mesh(parts, size)
    values = np.diag(added_mass_matrix(fine, fluid.density, about))
    coarse = np.diag(added_mass_matrix(components_mesh(parts, 1.5 * size), fluid.density, about))
    return AddedMass(values=values, spread=np.abs(values - coarse),
                     method=f"panel method (Capytaine, {fine.nb_faces} panels of <= {size:g} m)")
