"""One array type for every kernel input.

numba compiles a kernel once for each type of its arguments, and a read-only array is another
type than a writable one: a :class:`~geoauv.core.rigid_body.Body` of the shipped LAUV (its
arrays frozen by :class:`~geoauv.vehicle.Vehicle`) and one of a truth made by
``dataclasses.replace(lauv, drag=0.7 * lauv.drag)`` (a writable drag) compiled the whole
flight loop twice, 1-3 minutes each on a cold cache (issue 25: CI no slower). The tuples the
kernels read are therefore built of :func:`kernel_array` arrays only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def kernel_array(values: ArrayLike) -> NDArray[np.float64]:
    """``values`` as a C-contiguous, writable float64 array: the array itself when it is one
    already, else a copy (a frozen vehicle field, a transposed or integer array)."""
    return np.require(values, dtype=np.float64, requirements=("C", "W"))
