"""geoauv: geometric motion planning for under-actuated underwater vehicles.

The package follows M. R. C. Andonian, *Geometric Path Planning for a Lego AUV*: the submerged
rigid body on SE(3) (``vehicle``, ``se3``, ``dynamics``, ``simulate``) and the geometric engine
(``connection``, ``decoupling``). Conventions are in ``docs/conventions.md``.
"""

from geoauv.errors import GeoauvError

__all__ = ["GeoauvError", "Vehicle"]
__version__ = "0.1.0"


def __getattr__(name: str):
    """``geoauv.Vehicle`` on first use, so that ``geoauv --help`` does not import numpy."""
    if name == "Vehicle":
        from geoauv.vehicle import Vehicle

        return Vehicle
    raise AttributeError(f"module 'geoauv' has no attribute {name!r}")
