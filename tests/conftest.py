"""Shared fixtures: the shipped LAUV and helpers for random states."""

import numpy as np
import pytest

from geoauv import Vehicle


@pytest.fixture(scope="session")
def lauv() -> Vehicle:
    return Vehicle.load("lauv")


@pytest.fixture(scope="session")
def vehicle(lauv: Vehicle) -> Vehicle:
    """The LAUV, under the name the station tests use."""
    return lauv


@pytest.fixture(scope="session")
def table6(lauv: Vehicle):
    """The thesis's maneuver map (Table 6) for the LAUV."""
    from geoauv.station.maneuvers import load_map

    return load_map(vehicle=lauv)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


def random_spd(rng: np.random.Generator, size: int = 6) -> np.ndarray:
    """A random symmetric positive-definite matrix with entries of order one."""
    a = rng.normal(size=(size, size))
    return a @ a.T + size * np.eye(size)
