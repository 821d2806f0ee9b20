"""Taylor terms of a smooth ``f(x, u)`` about ``(0, 0)``, jointly in ``x`` and ``u``.

The sympy expression tree is evaluated once in truncated multivariate power-series arithmetic
(the ``x -> εx, u -> εu`` scaling trick with the series in ``ε`` truncated at every node), so
the cost grows with the size of the expression and the number of monomials, never with
repeated symbolic differentiation. Polynomial parts (``c * x1^a * u2^b`` terms of an ``Add``)
are read off directly. Smooth unary functions are composed through their univariate Taylor
series ``F(a0 + ã) = Σ_j F^(j)(a0) ã^j / j!``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import sympy as sp

from synth import polynomials as poly
from synth.errors import SynthesisError
from synth.scalars import DOUBLES

__all__ = ["taylor_terms", "mass_matrix_taylor_terms", "check_mass_matrix", "Series"]


class Series:
    """Truncated power series in ``nv`` variables to total degree ``D``: ``terms[k] (N_k,)``,
    its numbers from ``scalars`` (:mod:`synth.scalars`: doubles, or exact rationals and balls)."""

    __slots__ = ("nv", "D", "terms", "scalars")

    def __init__(self, nv: int, D: int, terms: list[np.ndarray], scalars=DOUBLES):
        self.nv, self.D, self.terms, self.scalars = nv, D, terms, scalars

    @classmethod
    def constant(cls, nv: int, D: int, value, scalars=DOUBLES) -> Series:
        terms = [scalars.zeros(poly.count(nv, k)) for k in range(D + 1)]
        terms[0][0] = value
        return cls(nv, D, terms, scalars)

    @classmethod
    def variable(cls, nv: int, D: int, index: int, scalars=DOUBLES) -> Series:
        s = cls.constant(nv, D, 0, scalars)
        if D >= 1:
            s.terms[1][index] = 1
        return s

    @property
    def c0(self):
        return self.terms[0][0]

    def _like(self, terms: list[np.ndarray]) -> Series:
        return Series(self.nv, self.D, terms, self.scalars)

    def __add__(self, other: Series) -> Series:
        return self._like([a + b for a, b in zip(self.terms, other.terms, strict=True)])

    def __mul__(self, other: Series) -> Series:
        nv, D, scalars = self.nv, self.D, self.scalars
        out = [scalars.zeros(poly.count(nv, k)) for k in range(D + 1)]
        nz_a = [a for a in range(D + 1) if scalars.any_nonzero(self.terms[a])]
        nz_b = [b for b in range(D + 1) if scalars.any_nonzero(other.terms[b])]
        for a in nz_a:
            for b in nz_b:
                if a + b > D:
                    continue
                if a == 0:
                    term = self.terms[0][0] * other.terms[b]
                elif b == 0:
                    term = other.terms[0][0] * self.terms[a]
                else:
                    term = poly.multiply(self.terms[a], a, other.terms[b], b, nv)
                out[a + b] = out[a + b] + term
        return self._like(out)

    def compose(self, coefficients: Sequence) -> Series:
        """``Σ_j coefficients[j] (self - c0)^j`` truncated at ``D`` (Horner in the nilpotent part)."""
        nilpotent = self._like([self.scalars.zeros(1)] + [t.copy() for t in self.terms[1:]])
        result = Series.constant(self.nv, self.D, coefficients[self.D], self.scalars)
        for j in range(self.D - 1, -1, -1):
            result = result * nilpotent
            result.terms[0] = result.terms[0] + coefficients[j]
        return result

    def reciprocal(self) -> Series:
        a0 = self.c0
        if self.scalars.sign(a0) in (0, None):
            raise SynthesisError("division by an expression that vanishes at the equilibrium")
        # 1/(a0 + t) = Σ (-1)^j t^j / a0^(j+1)
        inverse = 1 / a0
        return self.compose([(-1) ** j * inverse ** (j + 1) for j in range(self.D + 1)])

    def power(self, exponent) -> Series:
        if exponent.is_Integer:
            e = int(exponent)
            base = self if e >= 0 else self.reciprocal()
            result = Series.constant(self.nv, self.D, 1, self.scalars)
            square, e = base, abs(e)
            while e:
                if e & 1:
                    result = result * square
                e >>= 1
                if e:
                    square = square * square
            return result
        a0 = self.c0
        if self.scalars.sign(a0) != 1:
            raise SynthesisError(
                f"non-integer power {exponent} of an expression <= 0 at the equilibrium"
            )
        # (a0 + t)^p = Σ_j binom(p, j) a0^(p - j) t^j
        top = self.scalars.power(a0, exponent)
        p = self.scalars.number(exponent)
        coefficients = []
        for j in range(self.D + 1):
            binom = math.prod((p - i for i in range(j)), start=1) / math.factorial(j)
            coefficients.append(binom * top / a0**j)
        return self.compose(coefficients)


class _Evaluator:
    """Evaluates a sympy expression tree in :class:`Series` arithmetic, memoised per node."""

    def __init__(self, variables: Sequence[sp.Symbol], values: dict, D: int, scalars=DOUBLES):
        self.index = {v: i for i, v in enumerate(variables)}
        self.scalars = scalars
        self.values = {k: scalars.number(v) for k, v in values.items()}
        self.nv, self.D = len(variables), D
        self.memo: dict = {}

    def __call__(self, expr) -> Series:
        hit = self.memo.get(expr)
        if hit is None:
            hit = self._evaluate(expr)
            self.memo[expr] = hit
        return hit

    def _monomial(self, term):
        """``(coefficient, exponents)`` if ``term`` is ``c * Π var^int``, else None."""
        if term.is_Mul:
            factors = term.args
        else:
            factors = (term,)
        coeff = 1
        exps = [0] * self.nv
        for factor in factors:
            if factor.is_Number:
                if not factor.is_real:
                    return None
                coeff = coeff * self.scalars.number(factor)
                continue
            if factor.is_Pow:
                base, e = factor.args
                if not (e.is_Integer and e >= 0):
                    return None
                e = int(e)
            else:
                base, e = factor, 1
            i = self.index.get(base)
            if i is None:
                return None
            exps[i] += e
        return coeff, exps

    def _evaluate(self, expr) -> Series:
        nv, D, scalars = self.nv, self.D, self.scalars
        if expr in self.index:
            return Series.variable(nv, D, self.index[expr], scalars)
        if expr.is_Symbol:
            if expr not in self.values:
                raise SynthesisError(f"symbol {expr} has no value")
            return Series.constant(nv, D, self.values[expr], scalars)
        if expr.is_Number or expr.is_NumberSymbol or (expr.is_number and not scalars.exact):
            return Series.constant(nv, D, scalars.number(expr), scalars)
        if expr.is_Add:
            total = Series.constant(nv, D, 0, scalars)
            monomials: dict[int, tuple[list, list]] = {}
            for term in expr.args:
                mono = self._monomial(term)
                if mono is None:
                    total = total + self(term)
                    continue
                coeff, exps = mono
                k = sum(exps)
                if k <= D:
                    rows, coeffs = monomials.setdefault(k, ([], []))
                    rows.append(exps)
                    coeffs.append(coeff)
            for k, (rows, coeffs) in monomials.items():
                ranks = poly.rank_exponents(np.array(rows, dtype=np.int64))
                dense = scalars.zeros(poly.count(nv, k))
                np.add.at(dense, ranks, np.array(coeffs, dtype=dense.dtype))
                total.terms[k] = total.terms[k] + dense
            return total
        if expr.is_Mul:
            result = None
            for factor in expr.args:
                s = self(factor)
                result = s if result is None else result * s
            return result
        if expr.is_Pow:
            base, exponent = expr.args
            if not exponent.is_number:
                # a^b = exp(b log a)
                return self(sp.exp(exponent * sp.log(base)))
            if exponent.is_Float and float(exponent).is_integer():
                exponent = sp.Integer(int(exponent))  # 2.0: an integer power, exactly
            return self(base).power(exponent)
        if isinstance(expr, sp.Function) and len(expr.args) == 1:
            arg = self(expr.args[0])
            return arg.compose(scalars.unary_coefficients(expr.func, arg.c0, D))
        raise SynthesisError(f"cannot expand {type(expr).__name__} in a Taylor series: {expr}")


def taylor_terms(
    rhs: sp.MatrixBase,
    variables: Sequence[sp.Symbol],
    degree: int,
    values: dict | None = None,
    scalars=DOUBLES,
) -> dict[int, np.ndarray]:
    """Homogeneous Taylor terms ``{k: (r, N_k(nv))}``, ``k = 0..degree``, of ``rhs`` about 0.

    ``variables`` fixes the joint basis (states first, then inputs); ``values`` gives numbers
    for every other symbol. ``scalars`` (:mod:`synth.scalars`) chooses doubles (float arrays)
    or exact rationals and balls (object arrays, run inside ``scalars.working()``).
    """
    from synth.plant import require_expressions

    require_expressions(rhs, "rhs")  # sympify below evaluates strings as code
    values = dict(values or {})
    ev = _Evaluator(list(variables), values, degree, scalars)
    rows = [ev(sp.sympify(e)) for e in list(rhs)]
    nv = len(variables)
    dtype = object if scalars.exact else float
    return {
        k: np.array([r.terms[k] for r in rows], dtype=dtype).reshape(len(rows), poly.count(nv, k))
        for k in range(degree + 1)
    }


def mass_matrix_taylor_terms(
    explicit: Sequence,
    mass: sp.MatrixBase,
    forcing: sp.MatrixBase,
    variables: Sequence[sp.Symbol],
    degree: int,
    values: dict | None = None,
    scalars=DOUBLES,
) -> dict[int, np.ndarray]:
    """Taylor terms of ``xdot = [explicit; M^-1 forcing]`` about 0, never inverting ``M``
    symbolically: ``explicit``, ``M`` and ``forcing`` are expanded as series (one evaluator,
    so shared subexpressions such as ``cos(q2)`` are expanded once) and ``M a = forcing`` is
    solved in power-series arithmetic. With ``M = M0 + ΔM`` (``M0`` the value at 0), the
    Neumann series ``a = Σ_j (-M0^-1 ΔM)^j M0^-1 forcing`` truncated at ``degree`` is, degree by
    degree, ``a_k = M0^-1 (forcing_k - Σ_{j=1}^{k} ΔM_j a_{k-j})``: one solve with ``M0`` per
    degree and ``r^2`` polynomial products per pair of degrees. ``scalars`` as for
    :func:`taylor_terms` (exact scalars solve with ``M0`` by Gauss-Jordan elimination).
    """
    values = dict(values or {})
    ev = _Evaluator(list(variables), values, degree, scalars)
    nv = len(variables)
    r = mass.shape[0]
    dtype = object if scalars.exact else float
    rows = [ev(sp.sympify(e)) for e in explicit]
    M = [[ev(sp.sympify(mass[i, j])) for j in range(r)] for i in range(r)]
    f = [ev(sp.sympify(e)) for e in forcing]
    M0 = np.array([[M[i][j].c0 for j in range(r)] for i in range(r)], dtype=dtype)
    solve = _exact_solver(M0, scalars) if scalars.exact else _double_solver(M0)
    dM = {
        k: np.array([[M[i][j].terms[k] for j in range(r)] for i in range(r)], dtype=dtype)
        for k in range(1, degree + 1)
    }
    dM = {k: c for k, c in dM.items() if scalars.any_nonzero(c)}
    acc: dict[int, np.ndarray] = {}
    for k in range(degree + 1):
        b = np.array([fi.terms[k] for fi in f], dtype=dtype).reshape(r, poly.count(nv, k))
        for j, Mj in dM.items():
            if j <= k and scalars.any_nonzero(acc[k - j]):
                for i in range(r):
                    b[i] = b[i] - poly.dot(Mj[i], j, acc[k - j], k - j, nv)
        acc[k] = solve(b)
    return {
        k: np.concatenate(
            [
                np.array([s.terms[k] for s in rows], dtype=dtype).reshape(
                    len(rows), poly.count(nv, k)
                ),
                acc[k],
            ]
        )
        for k in range(degree + 1)
    }


def check_mass_matrix(M0: np.ndarray) -> None:
    """A SynthesisError if the mass matrix at the equilibrium is singular (to rounding)."""
    s = np.linalg.svd(np.asarray(M0, dtype=float), compute_uv=False)
    if not np.all(np.isfinite(s)) or s[-1] <= 1e3 * np.finfo(float).eps * s[0]:
        raise SynthesisError(
            "the mass matrix is singular at the equilibrium x = 0 "
            f"(singular values {', '.join(f'{v:.3g}' for v in s)})"
        )


def _double_solver(M0: np.ndarray):
    check_mass_matrix(M0)
    return lambda b: np.linalg.solve(M0, b)


def _exact_solver(M0: np.ndarray, scalars):
    """``b -> M0^-1 b`` by Gauss-Jordan elimination in ``scalars`` (pivot: the first entry of
    the column whose sign is decided and not 0)."""
    r = M0.shape[0]
    A = M0.copy()
    inverse = np.zeros((r, r), dtype=object)
    for i in range(r):
        inverse[i, i] = 1
    for col in range(r):
        pivot = next((i for i in range(col, r) if scalars.sign(A[i, col]) not in (0, None)), None)
        if pivot is None:
            raise SynthesisError("the mass matrix is singular at the equilibrium x = 0")
        A[[col, pivot]], inverse[[col, pivot]] = A[[pivot, col]], inverse[[pivot, col]]
        scale = 1 / A[col, col]
        A[col], inverse[col] = A[col] * scale, inverse[col] * scale
        for i in range(r):
            if i != col and not scalars.is_zero(A[i, col]):
                factor = A[i, col]
                A[i], inverse[i] = A[i] - factor * A[col], inverse[i] - factor * inverse[col]
    return lambda b: inverse @ b
