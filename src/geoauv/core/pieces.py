"""A motion's profile s = p(u) as the piecewise polynomial the kernels evaluate
(:func:`geoauv.core.forcing.profile_eval`)."""

from __future__ import annotations

import numpy as np

from geoauv.core.forcing import profile_eval

PIECE_TOLERANCE = (1e-12, 1e-10, 1e-10)  # p, p', p'' relative to max(1, |value|)


def profile_pieces(profile, max_pieces: int = 4096):
    """(breaks, coefs) of a rest-to-rest profile p(u) on [0, 1] as a piecewise quintic.

    A piecewise-polynomial profile (``breaks`` and ``coefficients``, one row per interval,
    highest power first, as scipy's PPoly and the planner's time-optimal profiles hold them)
    is used as it is. Otherwise p is interpolated by quintic Hermite pieces from p, p', p''
    at equally spaced knots (exact for polynomials of degree <= 5, such as the cubic and the
    quintic), refined until p, p', p'' agree with the profile to :data:`PIECE_TOLERANCE` at
    seven points inside every piece (interpolating values, the derivatives lose accuracy as
    1e-16 / h^2: hence their looser bound). None when no refinement reaches it: the caller
    then keeps the reference path.
    """
    if hasattr(profile, "breaks") and hasattr(profile, "coefficients"):
        coefs = np.atleast_2d(np.asarray(profile.coefficients, dtype=float))[:, ::-1]
        return (np.ascontiguousarray(profile.breaks, dtype=float),
                np.ascontiguousarray(coefs))
    pieces = 1
    while pieces <= max_pieces:
        breaks = np.linspace(0.0, 1.0, pieces + 1)
        coefs = _hermite_quintic(breaks, *profile(breaks))
        inner = (breaks[:-1, None] + np.diff(breaks)[:, None] * np.linspace(0, 1, 9)[1:-1]).ravel()
        want = profile(inner)
        got = np.array([profile_eval(breaks, coefs, u) for u in inner]).T
        if all(np.all(np.abs(g - w) <= tol * np.maximum(1.0, np.abs(w)))
               for g, w, tol in zip(got, want, PIECE_TOLERANCE, strict=True)):
            return breaks, coefs
        pieces *= 2
    return None


def _hermite_quintic(breaks, p, dp, ddp) -> np.ndarray:
    """Coefficients (ascending powers of u - u_k) matching p, p', p'' at both ends of each piece."""
    h = np.diff(breaks)
    c0, c1, c2 = p[:-1], dp[:-1], ddp[:-1] / 2.0
    # remaining c3..c5 from the conditions at u_k + h
    r0 = p[1:] - (c0 + c1 * h + c2 * h**2)
    r1 = dp[1:] - (c1 + 2 * c2 * h)
    r2 = ddp[1:] - 2 * c2
    mat = np.stack([np.stack([h**3, h**4, h**5], -1), np.stack([3 * h**2, 4 * h**3, 5 * h**4], -1),
                    np.stack([6 * h, 12 * h**2, 20 * h**3], -1)], 1)
    c345 = np.linalg.solve(mat, np.stack([r0, r1, r2], -1)[..., None])[..., 0]
    return np.ascontiguousarray(np.column_stack((c0, c1, c2, c345)))
