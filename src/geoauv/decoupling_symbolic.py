"""Decoupling fields of pure-motion inputs, symbolically (sympy), and the 63-scenario catalogue.

For a diagonal metric G = diag(m1, m2, m3, j1, j2, j3) and inputs {I_i : i in S} (pure
motions), V = sum c_i X_i is in the span iff c_k = 0 for k not in S, and the drag term
G^-1 D |c| c is then always in the span. So the decoupling fields are the common zeros of the
quadrics q_k(c) = (nabla_V V)_k, k not in S, with the coefficients of Table 2 (derived by
:func:`geoauv.connection.symbolic_christoffel`). The zero set is decomposed by splitting every
quadric that factors into linear forms (sympy's ``factor_list``) and restricting to each
factor; what is left is a linear subspace or an irreducible quadric cone inside one. The
statements hold for generic parameters (no coincidences such as m1 = m2, j1 + j2 = j3).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import sympy as sp

from geoauv.connection import METRIC_SYMBOLS, symbolic_christoffel
from geoauv.decoupling import Family, is_subfamily
from geoauv.options import MOTION_NAMES

C = sp.symbols("c1:7")
H = sp.symbols("h1:7")


@dataclass(frozen=True)
class SymbolicFamily:
    """A family of decoupling fields: c = substitution(free), with quadrics(free) = 0.

    kind "linear subspace" (no quadric), "quadric cone" (one irreducible quadric) or
    "intersection of quadrics" (several; which real components it has depends on the signs
    of the parameters, so :meth:`numeric` decomposes it for a given vehicle).
    """

    kind: str
    actuated: tuple[int, ...]
    substitution: tuple[tuple[sp.Symbol, sp.Expr], ...]
    free: tuple[sp.Symbol, ...]
    quadrics: tuple[sp.Expr, ...] = ()

    @property
    def dimension(self) -> int:
        return len(self.free) - len(self.quadrics)

    def _zero_symbols(self) -> list[int]:
        forced = [C.index(v) for v, e in self.substitution if e == 0]
        return sorted(forced + [i for i in range(6) if i + 1 not in self.actuated])

    def equations(self, symbols: tuple[sp.Symbol, ...] = C) -> list[str]:
        """The defining equations in the coefficients c_i of X_i (V = sum c_i X_i).

        With ``symbols=H`` they are written in the thesis's h_i, V = sum h_i I_i^-1
        (c_i = h_i / G_ii).
        """
        to = {C[i]: symbols[i] * (1 if symbols is C else 1 / METRIC_SYMBOLS[i]) for i in range(6)}

        def show(expr: sp.Expr) -> sp.Expr:
            return sp.factor(sp.numer(sp.together(expr.subs(to))))

        zeros = [str(symbols[i]) for i in self._zero_symbols()]
        out = [" = ".join(zeros) + " = 0"] if zeros else []
        for v, e in self.substitution:
            if e != 0:
                i = C.index(v)
                lhs = symbols[i]
                rhs = e.subs(to) * (1 if symbols is C else METRIC_SYMBOLS[i])
                out.append(f"{lhs} = {sp.factor(rhs)}")
        out += [f"{show(q)} = 0" for q in self.quadrics]
        return out

    def numeric(self, metric: np.ndarray) -> Family:
        """The family for a given diagonal metric, as a numerical :class:`Family`."""
        values = dict(zip(METRIC_SYMBOLS, np.diag(metric), strict=True))
        full = dict(self.substitution)
        exprs = [full.get(C[i], C[i]) if i + 1 in self.actuated else sp.Integer(0)
                 for i in range(6)]
        a = np.array([[float(sp.diff(e, f).subs(values)) for f in self.free] for e in exprs])
        u, r = np.linalg.qr(a)
        r_inv = np.linalg.inv(r)
        quadrics = tuple(
            r_inv.T @ (np.array(sp.hessian(q, self.free).subs(values), dtype=float) / 2) @ r_inv
            for q in self.quadrics)
        return Family(self.kind, u, quadrics)


def pure_conditions(actuated: tuple[int, ...]) -> list[sp.Expr]:
    """The quadrics (nabla_V V)_k, k not actuated, for V = sum_{i in S} c_i X_i (symbolic)."""
    table = symbolic_christoffel()
    idx = [i - 1 for i in actuated]
    out = []
    for k in range(6):
        if k in idx:
            continue
        q = sp.expand(sum(C[i] * C[j] * table[i][j][k] for i in idx for j in idx))
        if q != 0:
            out.append(sp.factor(sp.numer(sp.together(q))))
    return out


def _linear_factors(poly: sp.Expr, free: tuple[sp.Symbol, ...]) -> list[sp.Expr] | None:
    """The distinct linear factors of a quadric in ``free``, or None if it is irreducible."""
    _, factors = sp.factor_list(poly)
    involved = [f for f, _ in factors if f.free_symbols & set(free)]
    if all(sp.Poly(f, *free).total_degree() == 1 for f in involved):
        return involved
    return None


def _solve_linear(factor: sp.Expr, free: tuple[sp.Symbol, ...]) -> tuple[sp.Symbol, sp.Expr]:
    var = next(v for v in free if sp.diff(factor, v) != 0)
    return var, sp.solve(factor, var)[0]


def _recurse(actuated, subs: dict, free: tuple, polys: list) -> list[SymbolicFamily]:
    live = [p for p in (sp.factor(sp.numer(sp.together(p.subs(subs)))) for p in polys) if p != 0]
    for p in live:
        factors = _linear_factors(p, free)
        if factors is None:
            continue
        out = []
        for f in factors:
            var, value = _solve_linear(f, free)
            new = {k: sp.simplify(v.subs(var, value)) for k, v in subs.items()}
            new[var] = value
            out += _recurse(actuated, new, tuple(v for v in free if v != var), live)
        return out
    ordered = tuple(sorted(subs.items(), key=lambda kv: C.index(kv[0])))
    kind = ("linear subspace" if not live else "quadric cone" if len(live) == 1
            else "intersection of quadrics")
    return [SymbolicFamily(kind, actuated, ordered, free, tuple(live))]


def symbolic_families(actuated: tuple[int, ...] | list[int]) -> list[SymbolicFamily]:
    """All families of decoupling fields for pure-motion inputs S (1-based), none redundant."""
    act = tuple(sorted(set(int(i) for i in actuated)))
    free = tuple(C[i - 1] for i in act)
    found = sorted(_recurse(act, {}, free, pure_conditions(act)),  # sympy's factor order
                   key=lambda fam: (fam.kind, fam.equations()))  # varies between releases
    generic = np.diag([2.3, 3.1, 4.7, 0.37, 0.53, 0.71])  # generic values, for containment
    numeric = [f.numeric(generic) for f in found]
    kept = []
    for k, fam in enumerate(found):
        redundant = any(
            is_subfamily(numeric[k], numeric[m]) and not (is_subfamily(numeric[m], numeric[k])
                                                         and m > k)
            for m in range(len(found)) if m != k)
        if not redundant:
            kept.append(fam)
    return kept


def scenario_name(actuated: tuple[int, ...]) -> str:
    return "+".join(MOTION_NAMES[i - 1] for i in actuated)


def scenarios() -> list[tuple[int, ...]]:
    """Every non-empty subset of the six pure motions (1-based), by size, then in order."""
    return [s for r in range(1, 7) for s in itertools.combinations(range(1, 7), r)]

