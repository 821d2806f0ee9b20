"""Correctly rounded coefficients: the Al'brekht series in ball arithmetic (python-flint).

The problem as given is exact: plant parameters, ``Q`` and ``R`` are the rationals their
doubles denote, and the Taylor data follow exactly (:class:`synth.scalars.Balls` keeps them
rational while the plant's functions allow, and encloses them in balls otherwise). From
there every quantity is a ball (``arb``: midpoint and rigorous radius) at ``prec`` bits:

1. ``P``: Newton's method on the CARE ``A'P + PA - P S P + Q = 0`` (``S = B R⁻¹ B'``) at
   ``prec`` bits from the double solution, then a Krawczyk test on a box around the result:
   ``P̃ - Y F(P̃) + (I - Y F'(X))(X - P̃) ⊂ int X`` proves that ``X`` holds exactly one
   solution and encloses it (``F'(X) H = (A - S X)'H + H(A - S X)``).
2. ``K = -R⁻¹B'P``, ``A_cl = A + BK`` and each ``L v_k = -r_k`` (eq. 17) solved by flint's
   rigorous dense solver on the monomials the plant's symmetries allow.
3. A coefficient is written when its ball decides its rounding: both ends round to the
   same double. Otherwise the whole computation is repeated at twice the precision (up to
   :data:`MAX_PRECISION` bits). A ball inside ``(-2⁻¹⁰⁷⁵, 2⁻¹⁰⁷⁵)`` rounds to 0.

Exact zeros come from sign symmetries (:func:`sign_symmetries`): if ``f(Sx, Tu) = S f(x, u)``
for diagonal ``±1`` matrices ``S``, ``T`` that leave the cost unchanged, then ``V(Sx) = V(x)``
and ``u(Sx) = T u(x)`` (the recursion has one solution, and maps solutions to solutions), so
a monomial that changes sign under the symmetry has coefficient exactly 0 (the SIPC:
``(x, u) -> (-x, -u)``: ``V`` even, ``u`` odd).

Why flint and not mpmath: arb gives rigorous radii through every operation and a rigorous
dense solver, so the rounding is decided, not estimated; it is also faster (a 165-unknown
solve at 256 bits in about 0.1 s, where mpmath's ``lu_solve`` at 77 digits takes seconds:
``bench/exact_bench.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache

import numpy as np

from synth import polynomials as poly
from synth.errors import SynthesisError
from synth.scalars import Balls, to_fraction

__all__ = [
    "ExactSeries",
    "exact_series",
    "sign_symmetries",
    "riccati_enclosure",
    "correctly_rounded",
    "format_bound",
    "refined_solve",
    "START_PRECISION",
    "MAX_PRECISION",
    "MAX_UNKNOWNS",
    "exact_feasible",
]

#: first working precision in bits: enough, with the refined solves, for an exact zero that
#: no symmetry explains to shrink below 2^-1075 (and so round to 0) in one pass; raised
#: until every rounding is decided
START_PRECISION = 1216
#: beyond this the computation stops with an error instead of guessing
MAX_PRECISION = 4096
#: largest dense ball system (operator of eq. 18, or the n² Riccati unknowns) of the exact
#: path: 800 unknowns at 1216 bits hold about 130 MB and take seconds
MAX_UNKNOWNS = 800


def exact_feasible(n: int, degree: int) -> bool:
    """Whether the exact path's dense systems for ``n`` states and feedback degree ``degree``
    stay within :data:`MAX_UNKNOWNS` (the largest is the value term of degree ``degree + 1``)."""
    return max(n * n, poly.count(n, degree + 1) if degree >= 2 else 0) <= MAX_UNKNOWNS


@dataclass(frozen=True)
class ExactSeries:
    """Correctly rounded ``K``, ``P``, value and feedback terms (float arrays), the largest
    relative radius among the enclosures they were rounded from (decimal, as a string:
    it is far below the doubles' range) and the precision used."""

    K: np.ndarray
    P: np.ndarray
    value_terms: dict
    feedback_terms: dict
    error_bound: str
    bits: int


# ---------------------------------------------------------------------------------------------
# Symmetries


def _null_space_gf2(rows: set[int], size: int) -> list[int]:
    """Basis of ``{s in GF(2)^size : popcount(row & s) even for every row}`` (bit masks)."""
    pivots: dict[int, int] = {}  # pivot bit -> reduced row
    for row in rows:
        for bit, prow in pivots.items():
            if row >> bit & 1:
                row ^= prow
        if row:
            bit = row.bit_length() - 1
            for b, prow in list(pivots.items()):
                if prow >> bit & 1:
                    pivots[b] = prow ^ row
            pivots[bit] = row
    basis = []
    for free in range(size):
        if free in pivots:
            continue
        s = 1 << free
        for bit, prow in pivots.items():
            if (prow & ~(1 << bit)) >> free & 1:
                s |= 1 << bit
        basis.append(s)
    return basis


def sign_symmetries(F: dict, Q: np.ndarray, R: np.ndarray, n: int, m: int, is_zero) -> list:
    """The sign symmetries ``(σ, τ)`` (0/1 arrays for ``x_i -> (-1)^σ_i x_i``,
    ``u_l -> (-1)^τ_l u_l``) of the Taylor data and the cost, as a GF(2) basis.

    A term ``x^α u^β`` of ``f_i`` requires ``α·σ + β·τ = σ_i`` and ``Q_ij ≠ 0`` requires
    ``σ_i = σ_j`` (``R`` likewise), all mod 2: a homogeneous linear system over GF(2) in the
    ``n + m`` bits, whose solutions are the symmetries.
    """
    nv = n + m
    rows: set[int] = set()
    bits = 1 << np.arange(nv, dtype=object)
    for k, c in F.items():
        parity = (poly.exponents(nv, k) % 2) @ bits
        for i in range(n):
            for j in np.nonzero([not is_zero(v) for v in c[i]])[0]:
                rows.add(int(parity[j]) ^ (1 << i))
    for W, offset in ((Q, 0), (R, n)):
        size = W.shape[0]
        for i in range(size):
            for j in range(i + 1, size):
                if W[i, j] != 0:
                    rows.add((1 << (offset + i)) | (1 << (offset + j)))
    rows.discard(0)
    basis = _null_space_gf2(rows, nv)
    return [
        (np.array([s >> i & 1 for i in range(n)]), np.array([s >> (n + l) & 1 for l in range(m)]))
        for s in basis
    ]


def _allowed(symmetries: list, n: int, k: int, target: int | None, tau_index: int = 0):
    """Mask of degree-``k`` monomials whose coefficient may be nonzero: ``α·σ ≡ 0`` for a
    value term (``target`` None), ``α·σ ≡ τ_l`` for input ``l`` (``tau_index``)."""
    exps = poly.exponents(n, k)
    mask = np.ones(exps.shape[0], dtype=bool)
    for sigma, tau in symmetries:
        want = 0 if target is None else tau[tau_index]
        mask &= (exps @ sigma) % 2 == want
    return mask


# ---------------------------------------------------------------------------------------------
# Ball linear algebra (flint's arb_mat) on numpy object arrays


def _arb_mat(M: np.ndarray):
    from flint import arb, arb_mat

    M = np.atleast_2d(M)
    return arb_mat(M.shape[0], M.shape[1], [arb(v) for v in M.ravel()])


def _objects(M) -> np.ndarray:
    return np.array(M.tolist(), dtype=object)


def _care_residual(A, S, Q, X):
    return A.transpose() * X + X * A - X * S * X + Q


def _lyapunov_matrix(Acl):
    """``vec(Acl'H + H Acl) = (I ⊗ Acl' + Acl' ⊗ I) vec(H)``, row-major ``vec`` (arb_mat)."""
    from flint import arb_mat

    n = Acl.nrows()
    M = arb_mat(n * n, n * n)
    for i in range(n):
        for j in range(n):
            for p in range(n):
                # (Acl' H)_ij = Σ_p Acl[p, i] H[p, j];  (H Acl)_ij = Σ_p H[i, p] Acl[p, j]
                M[i * n + j, p * n + j] += Acl[p, i]
                M[i * n + j, i * n + p] += Acl[p, j]
    return M


def _vec(M):
    from flint import arb_mat

    n = M.nrows()
    return arb_mat(n * n, 1, [M[i, j] for i in range(n) for j in range(n)])


def _unvec(v, n):
    from flint import arb_mat

    return arb_mat(n, n, [v[i, 0] for i in range(n * n)])


def _approximate_inverse(M):
    """An approximate inverse of the midpoints of ``M`` (arb_mat), from LAPACK in doubles, as
    an exact arb_mat. Any approximation serves: the bounds that use it are rigorous for every
    one, so its last bits (which may follow the machine) never reach a decided rounding."""
    from flint import arb_mat

    N = M.nrows()
    mid = np.array([[float(M[i, j].mid()) for j in range(N)] for i in range(N)])
    with np.errstate(all="ignore"):
        try:
            inverse = np.linalg.inv(mid)
        except np.linalg.LinAlgError:
            raise _UndecidedError from None
    if not np.all(np.isfinite(inverse)):
        raise _UndecidedError
    return arb_mat(N, N, inverse.ravel().tolist())


def riccati_enclosure(A, B, Q, R, P0: np.ndarray):
    """A ball matrix proven to hold the CARE solution near ``P0`` (see the module docstring),
    or None when the Krawczyk test fails at this precision.

    Newton's steps solve their Lyapunov equations by :func:`refined_solve`; the Krawczyk
    operator ``K(X) = P̃ - Y F(P̃) + (I - Y F'(X))(X - P̃)`` takes ``Y`` from
    :func:`_approximate_inverse` (flint's inverse at the working precision when the double one
    is too ill-conditioned to contract) and forms ``I - Y F'(X)`` at :data:`INVERSE_PRECISION` bits
    (it multiplies a box of radius ~2^-prec: its own accuracy hardly matters)."""
    from flint import arb_mat, ctx

    A, B, Q, R = (_arb_mat(M) for M in (A, B, Q, R))
    n = A.nrows()
    S = B * R.inv() * B.transpose()
    X = _arb_mat(P0)
    try:
        for _ in range(int(math.log2(ctx.prec / 40)) + 3):  # quadratic from ~1e-16
            step = refined_solve(_lyapunov_matrix(A - S * X), _vec(-(Q + X * S * X)))
            X = _unvec(arb_mat(n * n, 1, step), n).mid()
            X = ((X + X.transpose()) / 2).mid()
    except _UndecidedError:
        return None
    J = _lyapunov_matrix(A - S * X)
    for inverse in (_approximate_inverse, lambda M: M.mid().inv().mid()):  # doubles, else flint
        try:
            K = _krawczyk(A, S, Q, X, inverse(J), P0)
        except (_UndecidedError, ZeroDivisionError):
            continue
        if K is not None:
            return K
    return None


def _krawczyk(A, S, Q, X, Y, P0):
    """``K(box)`` if it lies inside the box around ``X`` (and near ``P0``), else None."""
    from flint import arb, arb_mat, ctx

    n = A.nrows()
    step = Y * _vec(_care_residual(A, S, Q, X))
    size = max(abs(step[i, 0]).upper() for i in range(n * n))
    scale = max(abs(X[i, j]).upper() for i in range(n) for j in range(n))
    r = arb(10) * size + scale * arb(2) ** (-ctx.prec + 8)
    box = arb_mat(n, n, [arb(0, r.upper())] * (n * n))  # X - P̃
    Xbox = X + box
    prec = ctx.prec
    ctx.prec = INVERSE_PRECISION
    try:
        defect = -(Y * _lyapunov_matrix(A - S * Xbox))
        for i in range(n * n):
            defect[i, i] += 1
        contraction = defect * _vec(box)
    finally:
        ctx.prec = prec
    K = _vec(X) - step + contraction
    Xv = _vec(Xbox)
    if not all(Xv[i, 0].contains_interior(K[i, 0]) for i in range(n * n)):
        return None
    # the solution P0 approximated (the stabilising one, checked in double), not another
    near = arb(2) ** -20 * (scale + 1)
    if not all(abs(K[i * n + j, 0] - P0[i, j]) < near for i in range(n) for j in range(n)):
        return None
    return _unvec(K, n)


# ---------------------------------------------------------------------------------------------
# The operator of eq. (18) in balls


@lru_cache(maxsize=64)
def _operator_pattern(n: int, k: int):
    """``(rows, cols, coefficients, i, j)`` of ``L[rank(α - e_i + e_j), rank(α)] += α_i
    A_cl[i, j]``: the entries of ``L v = ∇v · A_cl x`` on degree-``k`` monomials."""
    exps = poly.exponents(n, k)
    rows, cols, coefs, ii, jj = [], [], [], [], []
    for i in range(n):
        has = np.nonzero(exps[:, i])[0]
        for j in range(n):
            moved = exps[has].copy()
            moved[:, i] -= 1
            moved[:, j] += 1
            rows.append(poly.rank_exponents(moved))
            cols.append(has)
            coefs.append(exps[has, i])
            ii.append(np.full(has.size, i))
            jj.append(np.full(has.size, j))
    return tuple(np.concatenate(a) for a in (rows, cols, coefs, ii, jj))


def _operator_solve(b: np.ndarray, A_cl: np.ndarray, k: int, mask: np.ndarray) -> np.ndarray:
    """``L v = b`` on the monomials of ``mask`` (the others are 0 by symmetry), rigorously."""
    n = A_cl.shape[0]
    index = -np.ones(mask.size, dtype=np.int64)
    index[mask] = np.arange(int(mask.sum()))
    rows, cols, coefs, ii, jj = _operator_pattern(n, k)
    keep = mask[cols] & mask[rows]
    size = int(mask.sum())
    dense = np.zeros((size, size), dtype=object)
    for r, c, a, i, j in zip(*(x[keep] for x in (rows, cols, coefs, ii, jj)), strict=True):
        dense[index[r], index[c]] = dense[index[r], index[c]] + int(a) * A_cl[i, j]
    v = np.zeros(mask.size, dtype=object)
    if size:
        v[mask] = refined_solve(_arb_mat(dense), _arb_mat(b[mask].reshape(-1, 1)))
    return v


#: bits of the approximate inverse that drives the refinement in :func:`refined_solve`
INVERSE_PRECISION = 128


def refined_solve(L, b) -> list:
    """Enclosures of the solution of ``L x = b`` (arb_mat, ``b`` a column) at the working
    precision, by iterative refinement with an approximate inverse ``C`` (doubles; its
    defect ``I - CL`` bounded at :data:`INVERSE_PRECISION` bits) and the rigorous bound

        ‖x - x̃‖∞ <= ‖C (b - L x̃)‖∞ / (1 - ‖I - C L‖∞)    when ‖I - C L‖∞ < 1

    (``x - x̃ = (CL)⁻¹ C (b - L x̃)``). The costs: one ``O(N³)`` inverse and product at
    low precision, then ``O(N²)`` per step at the working precision, each step gaining about
    ``-log2 ‖I - CL‖`` bits; flint's own solver at a thousand bits is ``O(N³)`` there."""
    from flint import arb, arb_mat, ctx

    N = L.nrows()
    prec = ctx.prec
    C, eta = None, None
    for bits in (INVERSE_PRECISION, prec):  # a double inverse; if too ill-conditioned, flint's
        ctx.prec = bits
        try:
            try:
                C = _approximate_inverse(L) if bits == INVERSE_PRECISION else L.mid().inv().mid()
            except (_UndecidedError, ZeroDivisionError):
                continue
            E = C * L
            for i in range(N):
                E[i, i] -= 1
            eta = max(sum((abs(E[i, j]).upper() for j in range(N)), arb(0)) for i in range(N))
        finally:
            ctx.prec = prec
        if eta < 0.5:
            break
    if eta is None or not eta < 0.5:
        raise _UndecidedError
    x = arb_mat(N, 1)
    gain = max(1.0, -float(eta.log()) / math.log(2))
    for _ in range(int(prec / gain) + 3):
        x = (x + C * (b - L * x)).mid()
    d = C * (b - L * x)
    err = max((abs(d[i, 0]).upper() for i in range(N)), default=arb(0)) / (1 - eta)
    err = err.upper()
    return [x[i, 0] + arb(0, err) for i in range(N)]


# ---------------------------------------------------------------------------------------------
# Rounding


class _UndecidedError(Exception):
    """Some rounding (or solve) cannot be decided at this precision; ``balls`` are the
    undecided ones (to choose the next precision)."""

    def __init__(self, balls=()):
        super().__init__()
        self.balls = list(balls)


#: below this magnitude every real rounds to 0 (half the smallest subnormal, 2^-1075)
_UNDERFLOW = Fraction(1, 2**1075)


def correctly_rounded(x) -> tuple[float, float]:
    """``(double, log2 of the relative radius)`` of an exact number (``-inf``) or of a ball
    whose rounding is decided: both ends round to the same double, or both lie within
    ``2^-1075`` of 0 (then the double is 0). Raises :class:`_UndecidedError` otherwise."""
    if isinstance(x, int) or type(x).__name__ == "fmpq" or x.is_exact():
        return _double(to_fraction(x)), -math.inf
    if not x.is_finite():
        raise _UndecidedError
    mid, rad = to_fraction(x.mid()), to_fraction(x.rad())
    lo, hi = mid - rad, mid + rad
    if -_UNDERFLOW <= lo and hi <= _UNDERFLOW:
        return 0.0, -math.inf
    low, high = _double(lo), _double(hi)
    if low != high:
        raise _UndecidedError
    return low + 0.0, _log2(rad) - _log2(abs(mid))


def _double(q: Fraction) -> float:
    """The correctly rounded double of a rational (CPython's int/int division rounds
    correctly, subnormals included); -0.0 is written 0.0."""
    try:
        return float(q) + 0.0
    except OverflowError:
        raise SynthesisError("a coefficient exceeds the range of doubles") from None


def _log2(q: Fraction) -> float:
    """``log2 q`` for a positive rational of any size (no float overflow or underflow)."""
    shift = q.numerator.bit_length() - q.denominator.bit_length()
    return shift + math.log2(q / Fraction(2) ** shift)


def format_bound(log2_bound: float) -> str:
    """A relative error bound ``2^log2_bound`` in decimal (``"3.2e-365"``; ``"0"`` if exact)."""
    if log2_bound == -math.inf:
        return "0"
    x = log2_bound * math.log10(2)
    e = math.floor(x)
    m = 10 ** (x - e)
    if m >= 9.95:
        m, e = 1.0, e + 1
    return f"{m:.1f}e{e:+d}"


def _round_array(c: np.ndarray, undecided: list) -> tuple[np.ndarray, float]:
    """Each entry rounded, and the largest log2 relative radius; the undecided entries are
    appended to ``undecided`` (and left 0 here)."""
    values, bound = np.zeros(np.shape(c)), -math.inf
    flat = values.reshape(-1)
    for i, v in enumerate(np.ravel(c)):
        try:
            flat[i], b = correctly_rounded(v)
            bound = max(bound, b)
        except _UndecidedError:
            undecided.append(v)
    return values, bound


# ---------------------------------------------------------------------------------------------
# The driver


def exact_series(plant, Q, R, degree: int, values: dict, method: str, P0) -> ExactSeries:
    """Correctly rounded LQR and Al'brekht terms for ``plant`` (parameter ``values``),
    ``Q``, ``R`` (doubles, taken exactly), from the double Riccati solution ``P0``.

    The precision starts at :data:`START_PRECISION` bits. An undecided ball that holds 0 (an
    exact zero no symmetry explains, such as the SIPC's ``X^3`` feedback term) needs a radius
    below 2⁻¹⁰⁷⁵: the next precision is chosen from its observed radius; other undecided
    balls double it.
    """
    prec = START_PRECISION
    F = None
    while prec <= MAX_PRECISION:
        balls = Balls(prec)
        with balls.working():
            if F is None or not _all_exact(F):
                F = _exact_taylor_terms(plant, degree, values, balls)
            try:
                return _attempt(plant, F, Q, R, degree, method, P0, balls)
            except _UndecidedError as undecided:
                prec = _next_precision(prec, undecided.balls)
    raise SynthesisError(
        f"the exact coefficients are not decided at {MAX_PRECISION} bits: a value on a "
        "rounding boundary, or a design too ill-conditioned (use precision='double')"
    )


def _exact_taylor_terms(plant, degree: int, values: dict, balls: Balls) -> dict:
    """The plant's Taylor terms in exact rationals and balls; a plant given by polynomial
    coefficients (:class:`synth.polynomial_plant.PolynomialPlant`) has them as doubles,
    which are exact rationals."""
    from synth.scalars import exact_rational

    if getattr(plant, "taylor", None) is not None:
        to_exact = np.vectorize(exact_rational, otypes=[object])
        return {k: to_exact(c) for k, c in plant.taylor.joint_terms(degree).items()}
    return plant.taylor_terms(degree, values, balls)


def _all_exact(F: dict) -> bool:
    return all(isinstance(v, int) or type(v).__name__ == "fmpq" for c in F.values() for v in c.flat)


def _next_precision(prec: int, balls: list) -> int:
    """Twice ``prec``, or enough bits for the zero-holding balls to shrink below 2⁻¹⁰⁷⁶
    (radius scales as 2^-prec), with 64 bits to spare, in multiples of 64."""
    need = 2 * prec
    for x in balls:
        if x.is_finite() and x.contains(0) and not x.rad().is_zero():
            log2_rad = float(x.rad().log()) / math.log(2)
            need = max(need, int(prec + log2_rad + 1076 + 64))
    return -(-need // 64) * 64


def _attempt(plant, F, Q, R, degree, method, P0, balls: Balls) -> ExactSeries:
    from synth.albrekht import albrekht_series
    from synth.scalars import exact_rational

    n, m = plant.n, plant.m
    if any(balls.sign(v) in (-1, 1) for v in F[0].ravel()):  # a ball around 0 may be 0
        raise SynthesisError("x = 0, u = 0 is not an equilibrium of the plant (f(0, 0) != 0)")
    F = {k: c for k, c in F.items() if k >= 1}
    Qx = np.vectorize(exact_rational, otypes=[object])(Q)
    Rx = np.vectorize(exact_rational, otypes=[object])(R)
    symmetries = sign_symmetries(F, Q, R, n, m, balls.is_zero)
    A, B = F[1][:, :n], F[1][:, n:]
    P = riccati_enclosure(A, B, Qx, Rx, P0)
    if P is None:
        raise _UndecidedError
    Rinv = _objects(_arb_mat(Rx).inv())
    P = _objects(P)
    P_mask = np.array(
        [[all(s[i] == s[j] for s, _ in symmetries) for j in range(n)] for i in range(n)]
    )
    P = np.where(P_mask, P, 0)
    K = -(Rinv @ B.T @ P)
    K_mask = np.array(
        [[all(s[j] == t[l] for s, t in symmetries) for j in range(n)] for l in range(m)]
    )
    K = np.where(K_mask, K, 0)
    A_cl = A + B @ K
    value_masks: dict = {}
    feedback_masks: dict = {}

    def value_mask(k):
        if k not in value_masks:
            value_masks[k] = _allowed(symmetries, n, k, None)
        return value_masks[k]

    def project(kind, k, c):
        if kind == "value":
            return np.where(value_mask(k), c, 0)
        if k not in feedback_masks:
            feedback_masks[k] = np.array(
                [_allowed(symmetries, n, k, 1, tau_index=l) for l in range(m)]
            )
        return np.where(feedback_masks[k], c, 0)

    V, U = albrekht_series(
        F, K, P, Rx, Rinv, degree, method,
        lambda b, k: _operator_solve(b, A_cl, k, value_mask(k)), project,
    )  # fmt: skip
    undecided: list = []
    bounds = []

    def rounded(c):
        values, b = _round_array(c, undecided)
        bounds.append(b)
        return values

    K_out, P_out = rounded(K), rounded(P)
    V_out = {k: rounded(c) for k, c in V.items()}
    U_out = {k: rounded(c) for k, c in U.items()}
    if undecided:
        raise _UndecidedError(undecided)
    return ExactSeries(
        K=K_out,
        P=P_out,
        value_terms=V_out,
        feedback_terms=U_out,
        error_bound=format_bound(max(bounds)),
        bits=balls.prec,
    )
