"""The Levi-Civita connection of the kinetic-energy metric G on SE(3) (thesis section 2.2).

Left-invariant fields are written by their constant coefficients in the standard basis
X1..X6 (X1..X3 body translations, X4..X6 body rotations), i.e. as body twists (nu, Omega).
For left-invariant fields G(X, Y) is constant and the Koszul formula reduces to

    2 G(nabla_X Y, Z) = G([X, Y], Z) - G([Y, Z], X) + G([Z, X], Y),

so nabla_X Y = 1/2 ([X, Y] - G^-1 (ad_X^T G Y + ad_Y^T G X)), with the bracket of
:func:`geoauv.se3.ad`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geoauv.se3 import ad

Array = NDArray[np.float64]


def covariant_derivative(metric: ArrayLike, x: ArrayLike, y: ArrayLike) -> Array:
    """nabla_X Y for left-invariant fields with coefficients x, y (standard basis X1..X6)."""
    g = np.asarray(metric, dtype=float)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ad_x, ad_y = ad(x), ad(y)
    return 0.5 * (ad_x @ y - np.linalg.solve(g, ad_x.T @ g @ y + ad_y.T @ g @ x))
