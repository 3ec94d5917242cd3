"""Proof that a whitelisted formula is real and finite over a whole interval (no pole between
check points): interval arithmetic on its SymPy tree, with bisection.

The expression is one that :mod:`geoauv.formula` built (numbers, one variable, ``+ * **``
with constant exponents, and the functions sin ... sqrt) or a derivative of one. Its range
over [a, b] is bounded by evaluating every node on intervals (outward by a relative 1e-12, so
rounding cannot hide a zero); a node that may be undefined on its interval (a divisor that may
be 0, ``log`` or ``sqrt`` of a possibly non-positive value, ``tan`` across pi/2, ``asin``
outside [-1, 1], a value beyond 1e300) makes the interval doubtful, and it is bisected.
:func:`finite_on` answers True when every piece is proved, else the place where the formula
is (or cannot be shown not to be) undefined: a pole at u = 0.5 is found within 1e-9 in about
60 evaluations; at most :data:`BUDGET` pieces are tried.
"""

from __future__ import annotations

import math

import sympy as sp

BUDGET = 4096  # interval evaluations per expression
WIDTH = 1e-9  # narrowest piece bisected
HUGE = 1e300  # beyond this a value counts as infinite (float overflow in the flight)
_PAD = 1e-12


class _Doubt(Exception):
    """The expression may be undefined or infinite on this interval."""


Interval = tuple[float, float]


def finite_on(expr: sp.Expr, symbol: sp.Symbol, low: float, high: float) -> float | None:
    """None when ``expr`` is proved real and finite on [low, high]; else a u where it is
    undefined or could not be shown defined (the middle of the narrowest doubtful piece)."""
    try:
        bound = _compile(expr, symbol)
    except _Doubt:
        return 0.5 * (low + high)  # a constant that is not real and finite, or an unknown node
    pieces, tried = [(low, high)], 0
    while pieces:
        a, b = pieces.pop()
        tried += 1
        if tried > BUDGET:
            return 0.5 * (a + b)
        try:
            bound((a, b))
        except _Doubt:
            if b - a < WIDTH:
                return 0.5 * (a + b)
            middle = 0.5 * (a + b)
            pieces += [(middle, b), (a, middle)]
    return None


def _out(lo: float, hi: float) -> Interval:
    """[lo, hi] widened outward; beyond HUGE is doubt."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or max(abs(lo), abs(hi)) > HUGE:
        raise _Doubt
    return lo - _PAD * abs(lo) - 1e-300, hi + _PAD * abs(hi) + 1e-300


def _compile(expr: sp.Expr, symbol: sp.Symbol):
    """A function of an interval of ``symbol`` bounding ``expr`` on it (built once)."""
    if expr == symbol:
        return lambda x: x
    if expr.is_number:
        value = complex(expr.evalf())
        if value.imag != 0 or not math.isfinite(value.real):
            raise _Doubt
        constant = _out(value.real, value.real)
        return lambda x: constant
    if expr.is_Pow:
        base, exponent = _compile(expr.base, symbol), expr.exp
        if not exponent.is_number or not exponent.is_real:
            raise _Doubt
        p = float(exponent)
        return lambda x: _power(base(x), p)
    args = [_compile(a, symbol) for a in expr.args]
    if expr.is_Add:
        return lambda x: _add([f(x) for f in args])
    if expr.is_Mul:
        return lambda x: _multiply([f(x) for f in args])
    function = _FUNCTIONS.get(type(expr))
    if function is None or len(args) != 1:
        raise _Doubt  # not built by geoauv.formula: no proof
    (arg,) = args
    return lambda x: function(*arg(x))


def _add(terms: list[Interval]) -> Interval:
    return _out(sum(a for a, _ in terms), sum(b for _, b in terms))


def _multiply(factors: list[Interval]) -> Interval:
    lo, hi = factors[0]
    for a, b in factors[1:]:
        products = (lo * a, lo * b, hi * a, hi * b)
        if any(math.isnan(q) for q in products):
            raise _Doubt
        lo, hi = _out(min(products), max(products))
    return lo, hi


def _power(base: Interval, p: float) -> Interval:
    lo, hi = base
    if p.is_integer():
        n = int(p)
        if n < 0:
            if lo <= 0 <= hi:
                raise _Doubt  # a pole: the divisor may be 0
            return _power(_out(1.0 / hi, 1.0 / lo), float(-n))
        try:
            values = (lo ** n, hi ** n)
        except OverflowError:
            raise _Doubt from None
        if n % 2 == 0 and lo <= 0 <= hi:
            return _out(0.0, max(values))
        return _out(min(values), max(values))
    if lo < 0 or (p < 0 and lo <= 0):
        raise _Doubt  # a root of a negative number (complex) or a pole at 0
    try:
        values = (lo ** p, hi ** p)
    except (OverflowError, ZeroDivisionError):
        raise _Doubt from None
    return _out(min(values), max(values))


def _monotone(function, increasing: bool = True):
    def apply(lo: float, hi: float) -> Interval:
        try:
            a, b = function(lo), function(hi)
        except (OverflowError, ValueError):
            raise _Doubt from None
        return _out(a, b) if increasing else _out(b, a)
    return apply


def _periodic(function, peak: float):
    """sin (peak pi/2) or cos (peak 0): endpoints, and +-1 where a peak or trough lies inside."""
    def apply(lo: float, hi: float) -> Interval:
        if hi - lo >= 2 * math.pi:
            return -1.0, 1.0
        values = [function(lo), function(hi)]
        k = math.ceil((lo - peak) / math.pi)
        while peak + k * math.pi <= hi:
            values.append(1.0 if k % 2 == 0 else -1.0)
            k += 1
        return _out(min(values), max(values))
    return apply


def _tan(lo: float, hi: float) -> Interval:
    pole = math.ceil((lo - math.pi / 2) / math.pi) * math.pi + math.pi / 2  # first >= lo
    if pole <= hi or hi - lo >= math.pi:
        raise _Doubt  # a pole of tan inside
    return _out(math.tan(lo), math.tan(hi))


def _domain(function, low: float, high: float, open_low: bool = False,
            increasing: bool = True):
    """A monotone function defined on [low, high] (``open_low``: low excluded)."""
    def apply(lo: float, hi: float) -> Interval:
        if lo < low or hi > high or (open_low and lo <= low):
            raise _Doubt
        return _monotone(function, increasing)(lo, hi)
    return apply


def _cosh(lo: float, hi: float) -> Interval:
    top = _monotone(math.cosh)(max(abs(lo), abs(hi)), max(abs(lo), abs(hi)))[1]
    return _out(1.0 if lo <= 0 <= hi else min(math.cosh(lo), math.cosh(hi)), top)


_FUNCTIONS = {
    sp.sin: _periodic(math.sin, math.pi / 2), sp.cos: _periodic(math.cos, 0.0), sp.tan: _tan,
    sp.asin: _domain(math.asin, -1.0, 1.0),
    sp.acos: _domain(math.acos, -1.0, 1.0, increasing=False),
    sp.atan: _monotone(math.atan), sp.sinh: _monotone(math.sinh), sp.cosh: _cosh,
    sp.tanh: _monotone(math.tanh), sp.exp: _monotone(math.exp),
    sp.log: _domain(math.log, 0.0, math.inf, open_low=True),
}
