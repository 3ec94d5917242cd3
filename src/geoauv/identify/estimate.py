"""The identification's estimate of a vehicle from its components: mass properties, added
mass (strip theory, :mod:`geoauv.identify.components`, or the panel method,
:mod:`geoauv.identify.panel`) and the metric, with uncertainties by Monte Carlo."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from geoauv.identify.components import (
    AddedMass,
    Array,
    Component,
    Fluid,
    MassProperties,
    added_mass,
    mass_properties,
)
from geoauv.identify.panel import panel_added_mass

WATER = Fluid()  # the default fluid of the components' estimates


@dataclass(frozen=True)
class Estimate:
    """Mass properties and metric of a component list, with 1-σ uncertainties.

    ``metric`` is (m1, m2, m3, j1, j2, j3) = rigid body + added mass about the CG; its sigma
    combines the Monte Carlo spread from the components' mass and size sigmas with the strip-
    theory model spread (in quadrature).
    """

    properties: MassProperties
    added: AddedMass
    metric: Array
    metric_sigma: Array
    sigma: dict[str, Array]  # Monte Carlo 1-σ of the mass-property fields


def estimate(parts: tuple[Component, ...], fluid: Fluid = WATER, samples: int = 200,
             seed: int = 0, method: str = "strip", mesh=None,
             tick: Callable[[int, int], None] | None = None) -> Estimate:
    """Mass properties, added mass and metric, with uncertainties propagated by Monte Carlo
    over the components' ``mass_sigma_kg`` and ``size_sigma_m`` (normal, independent).

    ``method`` "strip" (strip theory, its Monte Carlo redone per draw) or "panel" (3-D panel
    method on ``mesh`` or the meshed components; the draws then vary the rigid-body part only
    and hold the panel added mass, whose spread is its discretisation change). ``tick(k, n)``
    before each draw, k of the n done (progress)."""
    props = mass_properties(parts, fluid)
    panel = method == "panel"
    added = panel_added_mass(parts, fluid, mesh=mesh) if panel else added_mass(parts, fluid)
    metric = _metric(props, added)
    rng = np.random.default_rng(seed)
    draws: dict[str, list] = {k: [] for k in ("mass", "volume", "weight", "buoyancy",
                                              "center_of_gravity", "center_of_buoyancy",
                                              "inertia", "metric")}
    if any(p.mass_sigma or p.size_sigma for p in parts):
        for k in range(samples):
            if tick:
                tick(k, samples)
            sample = tuple(_perturbed(p, rng) for p in parts)
            sp = mass_properties(sample, fluid)
            for key in draws:
                draws[key].append(_metric(sp, added if panel else added_mass(sample, fluid))
                                  if key == "metric" else getattr(sp, key))
    sigma = {k: np.std(np.array(v), axis=0) if v else np.zeros_like(
        np.asarray(metric if k == "metric" else getattr(props, k), dtype=float))
        for k, v in draws.items()}
    sigma = {k: float(v) if np.ndim(v) == 0 else v for k, v in sigma.items()}
    metric_sigma = np.hypot(sigma.pop("metric"), added.spread)
    return Estimate(properties=props, added=added, metric=metric, metric_sigma=metric_sigma,
                    sigma=sigma)


def _metric(props: MassProperties, added: AddedMass) -> Array:
    return np.concatenate((np.full(3, props.mass), props.inertia)) + added.values


def _perturbed(part: Component, rng: np.random.Generator) -> Component:
    mass = max(part.mass + part.mass_sigma * rng.standard_normal(), 1e-6 * part.mass)
    size = np.array(part.size) + part.size_sigma * rng.standard_normal(3)
    if part.shape == "cylinder":  # keep it round: one diameter for both cross directions
        i, j = (part.axis + 1) % 3, (part.axis + 2) % 3
        size[j] = size[i]
    return replace(part, mass=mass, size=tuple(np.maximum(size, 1e-3 * np.array(part.size))))
