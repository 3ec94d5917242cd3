"""Decoupling vector fields (thesis section 3, Corollary 1, Proposition 2).

A constant-coefficient field V = sum c_i X_i is *decoupling* for an input distribution
I = span(inputs) iff V in I and nabla~_V V in I (the drag-modified connection of eq. 2.7).
nabla~_V V = nabla_V V + G^-1 D |c| c splits into a quadratic form in c and the drag term,
which is odd in c. geoauv characterises the fields for which both conditions hold for V *and*
-V, i.e. nabla_V V in I and G^-1 D |c| c in I, so that a kinematic motion can be run in either
direction. For pure-motion inputs with a diagonal metric the drag term always lies in I, and
the set is exactly the zero set of the quadrics nabla_V V = 0 mod I.

The set is decomposed into families (:class:`Family`): linear subspaces, irreducible quadric
cones inside a linear subspace, and (where nothing simpler is found) intersections of
quadrics. :func:`families` does it numerically for any inputs; :mod:`geoauv.decoupling_symbolic`
does it in sympy for pure-motion inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from geoauv.connection import christoffel, covariant_derivative, drag_correction
from geoauv.errors import InputError

Array = NDArray[np.float64]
RANK_TOL = 1e-9


def _span_basis(columns: Array) -> tuple[Array, Array]:
    """Orthonormal basis of the column span and of its Euclidean complement (rows)."""
    u, s, _ = np.linalg.svd(columns, full_matrices=True)
    rank = int(np.sum(s > RANK_TOL * max(s.max(initial=0.0), 1e-300)))
    return u[:, :rank], u[:, rank:].T


@dataclass(frozen=True)
class Inputs:
    """An input distribution on SE(3): the span of the input fields, in coefficients of X_i.

    ``fields`` holds the input fields as columns (I_i = G# pi_i, or G^-1 T_k for thrusters);
    ``basis`` and ``annihilator`` are orthonormal: x in I iff annihilator @ x = 0.
    ``linear`` is the linear damping L (6; None: none): a field V then decouples only if
    G^-1 L V is in I as well (the s_dot term of the motion's force).
    """

    label: str
    fields: Array
    metric: Array
    drag: Array
    pure: tuple[int, ...] | None = None
    linear: Array | None = None
    basis: Array = field(init=False, repr=False)
    annihilator: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        basis, annihilator = _span_basis(self.fields)
        object.__setattr__(self, "basis", basis)
        object.__setattr__(self, "annihilator", annihilator)

    @property
    def rank(self) -> int:
        return self.basis.shape[1]

    def outside(self, x: ArrayLike) -> Array:
        """The component of x outside I along the G-orthogonal complement of I."""
        x = np.asarray(x, dtype=float)
        b, g = self.basis, self.metric
        if b.shape[1] == 0:
            return x
        inside = b @ np.linalg.solve(b.T @ g @ b, b.T @ g @ x)
        return x - inside

    def g_norm(self, x: ArrayLike) -> float:
        x = np.asarray(x, dtype=float)
        return float(np.sqrt(max(x @ self.metric @ x, 0.0)))


def pure_inputs(indices: tuple[int, ...] | list[int], metric: ArrayLike,
                drag: ArrayLike) -> Inputs:
    """Inputs {I_i = G# pi_i : i in indices} (1-based: 1..3 surge, sway, heave; 4..6 rotations)."""
    idx = tuple(sorted(set(int(i) for i in indices)))
    if not idx or any(i < 1 or i > 6 for i in idx):
        raise InputError(f"actuated = {list(indices)}: expected distinct indices from 1 to 6")
    g_inv = np.linalg.inv(np.asarray(metric, dtype=float))
    label = "{" + ",".join(map(str, idx)) + "}"
    return Inputs(label, g_inv[:, [i - 1 for i in idx]], np.asarray(metric, float),
                  np.asarray(drag, float), pure=idx)


def thruster_inputs(vehicle, failed: tuple[int, ...] | list[int] = ()) -> Inputs:
    """The input distribution G^-1 T of a vehicle's thrusters, less the ``failed`` (1-based)."""
    n = len(vehicle.thrusters)
    bad = sorted(set(int(k) for k in failed))
    if any(k < 1 or k > n for k in bad):
        raise InputError(f"failed thrusters = {bad}: expected thruster numbers from 1 to {n}")
    keep = [k for k in range(n) if k + 1 not in bad]
    if not keep:
        raise InputError(f"failed thrusters = {bad}: expected at most {n - 1} of the {n} "
                         "thrusters (at least one must be left)")
    fields = np.linalg.solve(vehicle.metric, vehicle.thruster_matrix[:, keep])
    label = "thrusters " + ",".join(str(k + 1) for k in keep) + (
        f" (failed {','.join(map(str, bad))})" if bad else "")
    linear = vehicle.linear_drag if vehicle.has_linear_drag else None
    return Inputs(label, fields.reshape(6, len(keep)), vehicle.metric, vehicle.drag,
                  linear=linear)


@dataclass(frozen=True)
class FieldCheck:
    """Outcome of :func:`check_field` (norms in the metric G; relative ones per |V|_G^2)."""

    in_span: bool
    decoupling: bool
    reverse_decoupling: bool
    span_residual: float
    residual: float
    relative_residual: float
    levi_civita_residual: float
    drag_residual: float
    outside_component: Array

    def as_dict(self) -> dict:
        return {
            "in_span": self.in_span, "decoupling": self.decoupling,
            "reverse_decoupling": self.reverse_decoupling,
            "residual": self.residual, "relative_residual": self.relative_residual,
            "span_residual": self.span_residual,
            "levi_civita_residual": self.levi_civita_residual,
            "drag_residual": self.drag_residual,
            "outside_component": self.outside_component.tolist(),
        }


def check_field(inputs: Inputs, xi: ArrayLike, tol: float = 1e-9) -> FieldCheck:
    """Is V = sum xi_i X_i decoupling for ``inputs``? Residuals are G-norms off the span.

    ``residual`` is |nabla~_V V mod I|_G; V is decoupling when it is in I (relative residual
    below ``tol``) and residual <= tol |V|_G^2, and (with a linear damping L) G^-1 L V is in
    I to ``tol`` relative. ``reverse_decoupling`` is the same for -V.
    """
    xi = np.asarray(xi, dtype=float)
    if xi.shape != (6,) or not np.all(np.isfinite(xi)):
        raise InputError(f"xi = {xi.tolist()}: expected 6 finite coefficients of X1..X6")
    if not np.any(xi):
        raise InputError(f"xi = {xi.tolist()}: expected a non-zero field (some coefficient "
                         "of X1..X6 not 0)")
    scale = max(inputs.g_norm(xi), 1e-300)
    span_res = inputs.g_norm(inputs.outside(xi))
    lc = inputs.outside(covariant_derivative(inputs.metric, xi, xi))
    dr = inputs.outside(drag_correction(inputs.metric, inputs.drag, xi))
    forward, backward = inputs.g_norm(lc + dr), inputs.g_norm(lc - dr)
    in_span = span_res <= tol * scale and _linear_in_span(inputs, xi, tol)
    return FieldCheck(
        in_span=in_span,
        decoupling=in_span and forward <= tol * scale**2,
        reverse_decoupling=in_span and backward <= tol * scale**2,
        span_residual=span_res,
        residual=forward,
        relative_residual=forward / scale**2,
        levi_civita_residual=inputs.g_norm(lc),
        drag_residual=inputs.g_norm(dr),
        outside_component=lc + dr,
    )


def _linear_in_span(inputs: Inputs, xi: Array, tol: float) -> bool:
    """Is G^-1 L xi (the linear damping's acceleration) in I, to ``tol`` of its G-norm?"""
    if inputs.linear is None:
        return True
    damping = np.linalg.solve(inputs.metric, inputs.linear * xi)
    return inputs.g_norm(inputs.outside(damping)) <= tol * inputs.g_norm(damping)


# --------------------------------------------------------------------------------------------
# The set of decoupling fields, decomposed into families (numerically, for any inputs)


@dataclass(frozen=True)
class Family:
    """One family of decoupling fields: V = span @ g with g in the zero set of ``quadrics``.

    ``span`` is 6 x r with orthonormal columns (coefficients of X1..X6); ``quadrics`` are r x r
    symmetric matrices in g; ``drag_conditions`` are weight vectors a (6) of conditions
    sum_i a_i |c_i| c_i = 0 that could not be reduced to linear ones.
    kind: "linear subspace", "quadric cone" or "intersection of quadrics".
    """

    kind: str
    span: Array
    quadrics: tuple[Array, ...] = ()
    drag_conditions: tuple[Array, ...] = ()

    @property
    def span_dimension(self) -> int:
        return self.span.shape[1]

    @property
    def dimension(self) -> int:
        """Dimension of the family as a set (a cone in an r-space has dimension r - 1)."""
        return self.span_dimension - min(len(self.quadrics), self.span_dimension)

    def quadric_in_x(self, k: int = 0) -> Array:
        """Quadric k as a 6x6 form in the coefficients c of X1..X6: q(c) = c^T S c."""
        return self.span @ self.quadrics[k] @ self.span.T

    def linear_equations(self) -> Array:
        """Rows w (reduced echelon form) with w . c = 0 exactly on the span."""
        _, complement = _span_basis(self.span)
        return rref(complement)

    def contains(self, c: ArrayLike, tol: float = 1e-8) -> bool:
        """Is c (coefficients of X1..X6) in this family (relative tolerance)?"""
        c = np.asarray(c, dtype=float)
        scale = max(np.linalg.norm(c), 1e-300)
        g = self.span.T @ c
        if np.linalg.norm(self.span @ g - c) > tol * scale:
            return False
        on_quadrics = all(abs(g @ q @ g) <= tol * scale**2 * max(1.0, np.abs(q).max())
                          for q in self.quadrics)
        return on_quadrics and all(abs(a @ (np.abs(c) * c)) <= tol * scale**2 * np.abs(a).max()
                                   for a in self.drag_conditions)

    def sample(self, rng: np.random.Generator) -> Array:
        """A random member of the family (coefficients of X1..X6), of unit length."""
        g = rng.normal(size=self.span_dimension)
        if len(self.quadrics) == 1 and not self.drag_conditions:
            g = _point_on_cone(self.quadrics[0], rng)
        elif self.quadrics or self.drag_conditions:
            g = _point_on_intersection(self, rng)
        c = self.span @ g
        return c / np.linalg.norm(c)


def rref(rows: Array, tol: float = 1e-9) -> Array:
    """Reduced row echelon form with partial pivoting (numerical), zero rows dropped."""
    a = np.array(rows, dtype=float).reshape(-1, rows.shape[-1] if rows.size else 6)
    out, r = a.copy(), 0
    for col in range(out.shape[1]):
        if r == out.shape[0]:
            break
        pivot = r + int(np.argmax(np.abs(out[r:, col])))
        if abs(out[pivot, col]) < tol:
            continue
        out[[r, pivot]] = out[[pivot, r]]
        out[r] /= out[r, col]
        for other in range(out.shape[0]):
            if other != r:
                out[other] -= out[other, col] * out[r]
        r += 1
    out[np.abs(out) < tol] = 0.0
    return out[:r]


def _point_on_cone(q: Array, rng: np.random.Generator) -> Array:
    """A random g with g^T q g = 0 (q indefinite): on the segment between opposite signs."""
    while True:
        a, b = rng.normal(size=(2, q.shape[0]))
        qa, qb = a @ q @ a, b @ q @ b
        if qa * qb < 0:
            break
    # (a + t (b - a)) q (a + t (b - a)) = qa + 2 t a q (b - a) + t^2 (b - a) q (b - a)
    d = b - a
    roots = np.roots([d @ q @ d, 2 * a @ q @ d, qa])
    t = next(r.real for r in roots if abs(r.imag) < 1e-12 and 0 <= r.real <= 1)
    return a + t * d


def _point_on_intersection(family: Family, rng: np.random.Generator) -> Array:
    """A unit g on all quadrics and drag conditions, by least squares from random starts."""
    from scipy.optimize import least_squares

    def residuals(g: Array) -> list[float]:
        c = family.span @ g
        return ([g @ q @ g for q in family.quadrics]
                + [a @ (np.abs(c) * c) / np.abs(a).max() for a in family.drag_conditions]
                + [g @ g - 1.0])

    for _ in range(200):
        res = least_squares(residuals, rng.normal(size=family.span_dimension),
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        if np.max(np.abs(res.fun)) < 1e-12:
            return res.x
    raise RuntimeError("no real point found on the intersection of quadrics")


def _classify(q: Array) -> list[Array] | None:
    """Linear factors of the real zero set of the form g^T q g, or None if irreducible.

    Returns a list of branches, each a matrix of linear constraint rows on g: semidefinite ->
    one branch (its kernel); rank 2 indefinite -> two hyperplanes; otherwise None.
    """
    lam, vec = np.linalg.eigh(q)
    big = np.abs(lam) > RANK_TOL * max(np.abs(lam).max(), 1e-300)
    if not big.any():
        return [np.zeros((0, q.shape[0]))]
    pos, neg = lam[big] > 0, lam[big] < 0
    if not pos.any() or not neg.any():
        return [vec[:, big].T]
    if big.sum() == 2:
        (l1, l2), (u1, u2) = lam[big], vec[:, big].T
        a, b = np.sqrt(abs(l1)) * u1, np.sqrt(abs(l2)) * u2
        return [(a - b)[None, :], (a + b)[None, :]]
    return None


def _pencil_split(quadrics: list[Array]) -> tuple[int, list[Array]] | None:
    """A member q_i - lam q_j of a pencil of two quadrics that factors; (i, branches)."""
    for i, qi in enumerate(quadrics):
        for j, qj in enumerate(quadrics):
            if i == j:
                continue
            for lam in scipy.linalg.eigvals(qi, qj):
                if np.isfinite(lam) and abs(lam.imag) < 1e-9:
                    combo = qi - lam.real * qj
                    branches = _classify(combo) if np.abs(combo).max() > 1e-9 else None
                    if branches is not None:
                        return i, branches
    return None


@dataclass
class _State:
    span: Array
    quadrics: list[Array]
    drag: list[Array]

    def restrict(self, rows: Array) -> _State:
        """Impose rows @ g = 0 on the span's coordinates g."""
        if rows.size == 0:
            return self
        kernel = scipy.linalg.null_space(rows, rcond=RANK_TOL)
        return _State(self.span @ kernel, [kernel.T @ q @ kernel for q in self.quadrics],
                      self.drag)


def _normalised(q: Array) -> Array | None:
    scale = np.abs(q).max(initial=0.0)
    return q / scale if scale > RANK_TOL else None


def _drag_groups(state: _State) -> tuple[list[Array], Array]:
    """Coordinates c_i = row_i . g grouped by direction: unit rows u_g and, per drag condition
    l, the weight W[l, g] of |u_g . g| (u_g . g) in sum_i a_li |c_i| c_i."""
    units: list[Array] = []
    weights = np.zeros((len(state.drag), 6))
    for i, row in enumerate(state.span):
        norm = np.linalg.norm(row)
        if norm < RANK_TOL:
            continue
        unit = row / norm
        unit = unit * np.sign(unit[np.argmax(np.abs(unit) > RANK_TOL)])
        scale = float(row @ unit)  # row = scale * unit
        k = next((k for k, u in enumerate(units) if np.allclose(u, unit, atol=1e-9)), len(units))
        if k == len(units):
            units.append(unit)
        for cond, a in enumerate(state.drag):
            weights[cond, k] += a[i] * scale * abs(scale)
    return units, weights[:, : len(units)]


def _drag_constraint(state: _State) -> tuple[Array | None, list[Array]]:
    """Reduce the drag conditions sum_i a_li |c_i| c_i = 0 on the span.

    The functions |u_g . g| (u_g . g) of distinct directions are linearly independent, so the
    conditions are the rows of W phi = 0; in reduced echelon form a row with one term forces
    u_g . g = 0 and one with two terms w1 x|x| + w2 y|y| = 0 forces x = kappa y. Returns a
    linear constraint (or None) and the conditions left that have three terms or more.
    """
    if not state.drag:
        return None, []
    units, w = _drag_groups(state)
    reduced = rref(w) if w.size else w
    for row in reduced:
        terms = np.flatnonzero(np.abs(row) > RANK_TOL)
        if len(terms) == 1:
            return units[terms[0]][None, :], state.drag
        if len(terms) == 2:
            (g1, g2), (w1, w2) = terms, row[terms]
            kappa = np.sign(-w2 / w1) * np.sqrt(abs(w2 / w1))
            return (units[g1] - kappa * units[g2])[None, :], state.drag
    return None, state.drag if len(reduced) else []


def _decompose(state: _State) -> list[Family]:
    quads = [q for q in (_normalised(q) for q in state.quadrics) if q is not None]
    state = _State(state.span, quads, state.drag)
    if state.span.shape[1] == 0:
        return [Family("linear subspace", state.span)]
    rows, stuck = _drag_constraint(state)
    if rows is not None:
        return _decompose(state.restrict(rows))
    state = _State(state.span, quads, stuck)
    for k, q in enumerate(quads):
        branches = _classify(q)
        if branches is not None:
            rest = _State(state.span, quads[:k] + quads[k + 1:], state.drag)
            return [f for rows in branches for f in _decompose(rest.restrict(rows))]
    split = _pencil_split(quads) if len(quads) > 1 else None
    if split is not None:
        i, branches = split
        rest = _State(state.span, quads[:i] + quads[i + 1:], state.drag)
        return [f for rows in branches for f in _decompose(rest.restrict(rows))]
    if len(quads) > 1 or stuck:
        return _linear_components(state)
    kind = ("linear subspace" if not quads and not stuck else
            "quadric cone" if len(quads) == 1 and not stuck else "intersection of quadrics")
    return [Family(kind, state.span, tuple(quads), tuple(stuck))]


def _linear_components(state: _State, samples: int = 60, max_lines: int = 10) -> list[Family]:
    """Real linear components of a set of quadrics and drag conditions that did not split.

    Samples real points of the set (least squares from random starts). At each, the tangent
    space (kernel of the conditions' gradients) is a linear component when every condition
    vanishes on it, which is checked. Where it does not (a singular point, where a drag
    gradient 2 a_i |c_i| vanishes), the line through the point is taken: if the samples fall
    on at most ``max_lines`` such lines the set is that finite union; otherwise it is
    reported whole, as one "intersection of quadrics".
    """
    whole = Family("intersection of quadrics", state.span, tuple(state.quadrics),
                   tuple(state.drag))
    rng = np.random.default_rng(2024)
    planes: list[Family] = []
    lines: list[Family] = []
    for _ in range(samples):
        try:
            g = _point_on_intersection(whole, rng)
        except RuntimeError:
            break
        c = state.span @ g
        if any(f.contains(c, tol=1e-6) for f in planes + lines):
            continue
        gradients = [q @ g for q in state.quadrics]
        gradients += [state.span.T @ (a * np.abs(c)) for a in state.drag]
        tangent = scipy.linalg.null_space(np.array(gradients), rcond=1e-6)
        candidate = Family("linear subspace", _snap(state.span @ tangent))
        if tangent.shape[1] and all(whole.contains(candidate.sample(rng)) for _ in range(8)):
            planes.append(candidate)
        else:
            lines.append(_snapped_line(whole, c))
    if len(lines) > max_lines or not planes + lines:
        return planes + [whole]
    return planes + lines


def _snapped_line(whole: Family, c: Array) -> Family:
    """The line through a sampled point c, with entries below 1e-6 of it set to zero when the
    snapped line still satisfies every condition to 1e-9 (least squares reaches a point of a
    singular set only to about the square root of its tolerance)."""
    c = c / np.linalg.norm(c)
    snapped = np.where(np.abs(c) < 1e-6, 0.0, c)
    snapped /= np.linalg.norm(snapped)
    best = snapped if whole.contains(snapped, tol=1e-9) else c
    return Family("linear subspace", best[:, None])


def _snap(span: Array, tol: float = 1e-8) -> Array:
    """Orthonormal basis of a sampled subspace with round-off (below ``tol``) removed."""
    projector = span @ span.T
    projector[np.abs(projector) < tol] = 0.0
    return _span_basis(projector)[0]


def is_subfamily(a: Family, b: Family) -> bool:
    """Is family a contained in family b (checked on a's span and random members)?"""
    if a.drag_conditions or b.drag_conditions:
        return False
    if a.span_dimension > b.span_dimension:
        return False
    inside = np.linalg.norm(a.span - b.span @ (b.span.T @ a.span)) < 1e-8
    if not inside:
        return False
    rng = np.random.default_rng(7)
    return all(b.contains(a.sample(rng)) for _ in range(8))


def families(inputs: Inputs) -> list[Family]:
    """All families of (reversible) decoupling fields for ``inputs``, none inside another."""
    gamma = christoffel(inputs.metric)
    n = inputs.annihilator
    b = inputs.basis
    quadrics = [b.T @ (0.5 * (s + s.T)) @ b for s in np.einsum("lk,ijk->lij", n, gamma)]
    drag = [row * inputs.drag for row in n @ np.linalg.inv(inputs.metric)]
    state = _State(inputs.basis, quadrics, drag)
    if inputs.linear is not None:
        state = state.restrict(_linear_rows(inputs))
    found = [f for f in _decompose(state) if f.span_dimension]
    kept: list[Family] = []
    for k, fam in enumerate(found):
        bigger = [o for m, o in enumerate(found) if m != k and is_subfamily(fam, o)
                  and not (is_subfamily(o, fam) and m > k)]
        if not bigger:
            kept.append(fam)
    return sorted(kept, key=family_key)


def _linear_rows(inputs: Inputs) -> Array:
    """Rows w with w . g = 0 iff G^-1 L V is in I for V = basis g: the annihilator of I
    times G^-1 L, its round-off (singular values below RANK_TOL of |G^-1 L|) dropped (where
    G^-1 L maps I into itself the rows are zero, not a condition)."""
    damping = np.linalg.solve(inputs.metric, np.diag(inputs.linear))
    rows = inputs.annihilator @ damping @ inputs.basis
    if rows.size == 0:
        return rows
    _, sv, vt = np.linalg.svd(rows, full_matrices=False)
    return vt[sv > RANK_TOL * np.abs(damping).max()]


def family_key(family: Family) -> tuple:
    """The order families are listed in: kind, then dimension (largest first), then the text
    of their equations; computed from the family itself, never from the order an eigen- or
    root solver found them in (which differs between machines and BLAS builds)."""
    return (family.kind, -family.span_dimension, tuple(equations(family)))


def format_linear(row: ArrayLike, digits: int = 6) -> str:
    """'c1 - 0.5*c3 = 0' for a row w of w . c = 0."""
    terms = []
    for i, w in enumerate(np.asarray(row, dtype=float)):
        if abs(w) > 1e-12:
            coef = "" if abs(abs(w) - 1) < 1e-12 else f"{abs(w):.{digits}g}*"
            terms.append(("-" if w < 0 else "+") + f" {coef}c{i + 1}")
    text = " ".join(terms).lstrip("+ ")
    return (text if not text.startswith("- ") else "-" + text[2:]) + " = 0"


def format_quadric(form: ArrayLike, digits: int = 6) -> str:
    """'c1*c6 - 1.87*c3*c4 = 0' for c^T S c = 0, scaled so the largest coefficient is 1."""
    s = np.asarray(form, dtype=float)
    coefs = {(i, j): (s[i, i] if i == j else 2 * s[i, j]) for i in range(6) for j in range(i, 6)}
    scale = max(abs(v) for v in coefs.values())
    first = next(v for v in coefs.values() if abs(v) > 1e-9 * scale)
    terms = []
    for (i, j), v in coefs.items():
        v = v / (scale * np.sign(first))
        if abs(v) > 1e-9:
            mono = f"c{i + 1}^2" if i == j else f"c{i + 1}*c{j + 1}"
            coef = "" if abs(abs(v) - 1) < 1e-9 else f"{abs(v):.{digits}g}*"
            terms.append(("-" if v < 0 else "+") + f" {coef}{mono}")
    text = " ".join(terms).lstrip("+ ")
    return text + " = 0"


def equations(family: Family) -> list[str]:
    """The family's defining equations in the c_i of V = sum c_i X_i, as text."""
    rows = family.linear_equations()
    unit = [r for r in rows if np.count_nonzero(r) == 1]
    eqs = [" = ".join(f"c{int(np.flatnonzero(r)[0]) + 1}" for r in unit) + " = 0"] if unit else []
    eqs += [format_linear(r) for r in rows if np.count_nonzero(r) != 1]
    eqs += [format_quadric(family.quadric_in_x(k)) for k in range(len(family.quadrics))]
    eqs += [" + ".join(f"{a[i]:.6g}*|c{i + 1}|*c{i + 1}" for i in range(6) if abs(a[i]) > 1e-12)
            + " = 0" for a in family.drag_conditions]
    return eqs


def describe(family: Family, rng: np.random.Generator | None = None) -> dict:
    """A family as plain data: kind, dimensions, equations in c, basis, one member."""
    rng = rng or np.random.default_rng(0)
    return {
        "kind": family.kind,
        "dimension": family.dimension if not family.drag_conditions else None,
        "span_dimension": family.span_dimension,
        "equations": equations(family),
        "basis": family.span.T.round(12).tolist(),
        "example": family.sample(rng).round(12).tolist(),
    }
