"""The Levi-Civita connection of the kinetic-energy metric G on SE(3) (thesis section 2.2).

Left-invariant fields are written by their constant coefficients in the standard basis
X1..X6 (X1..X3 body translations, X4..X6 body rotations), i.e. as body twists (nu, Omega).
For left-invariant fields G(X, Y) is constant, the Lie derivatives in the Koszul formula
vanish, and what is left is

    2 G(nabla_X Y, Z) = G([X, Y], Z) - G([Y, Z], X) + G([Z, X], Y),            (Koszul)

equivalently nabla_X Y = 1/2 ([X, Y] - G^-1 (ad_X^T G Y + ad_Y^T G X)) with the bracket of
:func:`geoauv.se3.ad`. The table of all nabla_{X_i} X_j is thesis Table 2.

Drag (eq. 2.7): the modified connection absorbs the drag force, nabla~_V V = nabla_V V -
G#(F_drag(V)) = nabla_V V + G^-1 D |v| v for V = sum v_i X_i. The printed (2.7) writes the
correction as the tensor -D_i/G_ii on the diagonal; Table 2 prints +D_i/G_ii, which is the
sign that reproduces the dynamics (2.6) as (2.8), and only for v_i >= 0: geoauv keeps |v| v
so that both directions of motion are right. See docs/table2.md.
"""

from __future__ import annotations

import numpy as np
import sympy as sp
from numpy.typing import ArrayLike, NDArray

from geoauv.se3 import ad

Array = NDArray[np.float64]
METRIC_SYMBOLS = sp.symbols("m1 m2 m3 j1 j2 j3", positive=True)
DRAG_SYMBOLS = sp.symbols("D1:7", nonnegative=True)


def covariant_derivative(metric: ArrayLike, x: ArrayLike, y: ArrayLike) -> Array:
    """nabla_X Y for left-invariant fields with coefficients x, y (standard basis X1..X6)."""
    g = np.asarray(metric, dtype=float)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ad_x, ad_y = ad(x), ad(y)
    return 0.5 * (ad_x @ y - np.linalg.solve(g, ad_x.T @ g @ y + ad_y.T @ g @ x))


def drag_correction(metric: ArrayLike, drag: ArrayLike, v: ArrayLike) -> Array:
    """-G#(F_drag(V)) = G^-1 D |v| v: what eq. (2.7) adds to nabla_V V."""
    v = np.asarray(v, dtype=float)
    return np.linalg.solve(np.asarray(metric, float), np.asarray(drag, float) * np.abs(v) * v)


def modified_geodesic_term(metric: ArrayLike, drag: ArrayLike, v: ArrayLike) -> Array:
    """nabla~_V V = nabla_V V + G^-1 D |v| v, the left side of eq. (2.8) for a constant V."""
    return covariant_derivative(metric, v, v) + drag_correction(metric, drag, v)


def bracket_constants() -> Array:
    """Structure constants C[i, j, k]: [X_i, X_j] = sum_k C[i, j, k] X_k on se(3)."""
    basis = np.eye(6)
    return np.array([[ad(basis[i]) @ basis[j] for j in range(6)] for i in range(6)])


def christoffel(metric: ArrayLike) -> Array:
    """Gamma[i, j, k]: nabla_{X_i} X_j = sum_k Gamma[i, j, k] X_k, from the Koszul formula."""
    g = np.asarray(metric, dtype=float)
    c = bracket_constants()
    # lowered[i, j, k] = G(nabla_{X_i} X_j, X_k)
    #                  = 1/2 (G([Xi,Xj],Xk) - G([Xj,Xk],Xi) + G([Xk,Xi],Xj))
    gc = np.einsum("ijl,lk->ijk", c, g)
    lowered = 0.5 * (gc - np.einsum("jki->ijk", gc) + np.einsum("kij->ijk", gc))
    return np.einsum("ijk,kl->ijl", lowered, np.linalg.inv(g))


def symbolic_christoffel(metric: sp.Matrix | None = None) -> list[list[sp.Matrix]]:
    """Table[i][j] = coefficients of nabla_{X_i} X_j (sympy), default G = diag(m1..j3)."""
    g = sp.diag(*METRIC_SYMBOLS) if metric is None else sp.Matrix(metric)
    g_inv = g.inv()
    c = bracket_constants()
    basis = [sp.Matrix(6, 1, lambda k, _, i=i: int(k == i)) for i in range(6)]

    def bracket(i: int, j: int) -> sp.Matrix:
        return sp.Matrix([int(round(v)) for v in c[i, j]])

    table = []
    for i in range(6):
        row = []
        for j in range(6):
            lowered = sp.Matrix([
                (bracket(i, j).T * g * basis[k] - bracket(j, k).T * g * basis[i]
                 + bracket(k, i).T * g * basis[j])[0] / 2
                for k in range(6)
            ])
            row.append((g_inv * lowered).applyfunc(sp.factor))
        table.append(row)
    return table


def symbolic_modified_table(metric: sp.Matrix | None = None) -> list[list[sp.Matrix]]:
    """Table 2 as printed in kind: nabla~_{X_i} X_j with +D_i/G_ii X_i on the diagonal.

    The diagonal entries hold for a positive velocity component; for a negative one the drag
    term flips sign (|v| v). Only for a diagonal G (the drag tensor is diagonal in X_i).
    """
    g = sp.diag(*METRIC_SYMBOLS) if metric is None else sp.Matrix(metric)
    table = symbolic_christoffel(g)
    for i in range(6):
        table[i][i] = table[i][i] + sp.Matrix(6, 1, lambda k, _, i=i: DRAG_SYMBOLS[i] / g[i, i]
                                              if k == i else 0)
    return table


def input_basis_table(metric: ArrayLike) -> Array:
    """Gamma in the input fields: [i, j, :] = coefficients (in X1..X6) of nabla_{I_i} I_j.

    I_i = G# pi_i is column i of G^-1 (X_i / G_ii for a diagonal G); nabla is bilinear over
    constants, so nabla_{I_i} I_j = sum_ab (G^-1)_ai (G^-1)_bj nabla_{X_a} X_b.
    """
    g_inv = np.linalg.inv(np.asarray(metric, dtype=float))
    return np.einsum("ai,bj,abk->ijk", g_inv, g_inv, christoffel(metric))
