"""Large-``n`` kernels for homogeneous polynomials stored by unique monomials.

The operator of eq. (18), ``L v = ∇v · A_cl x``, is the Kronecker sum
``Σ_l I ⊗ … ⊗ A_cl' ⊗ … ⊗ I`` restricted to symmetric tensors. Its matrix in the monomial
basis has ``≈ k n N_k`` non-zeros (10¹⁰ at ``n = 128, k = 4``) and is never formed here:

``apply``
    ``L v`` as one dense product ``A_cl' · ∇v`` (``n × n`` times ``n × N_{k-1}``, BLAS-3)
    followed by one scatter-add through the *raise table* (rank of ``x_j · x^μ``).
``substitute``
    the change of variables ``p(x) ↦ p(M y)`` mode by mode on partially symmetric storage:
    after ``r`` modes the coefficients form an ``N_{k-r} × N_r`` array (symmetric in the
    untransformed and in the transformed modes), and mode ``r + 1`` is one dense product per
    block of new variables, computed only for the sorted index tuples (the prefix property
    of the graded-colex basis). Memory ``O(n N_{k-1} N_1)`` at most, never ``n^k``; work
    ``Σ_r N_{r+1} N_{k-r-1} n`` multiply-adds, ``(r+1)``-fold less than the full-tensor
    mode product (the monomial-basis analogue of the recursion of Chen & Kressner, 2020).
``solve_modal``
    ``L v = b`` in the eigenbasis of ``A_cl = V Λ V⁻¹``, where ``L`` is the diagonal
    ``z^α ↦ (α · λ) z^α``: two changes of variables (complex when ``A_cl`` has complex
    eigenvalues). The conditioning of ``V`` enters to the ``k``-th power, so the result is
    polished by iterative refinement against the exact :func:`apply`, judged by the backward
    error, and refused (:class:`ModalSolveError`) when that stalls.
``solve_schur_sweep``
    the fallback for ill-conditioned (near-defective) closed loops: complex Schur form
    ``A_cl = Z T Z^H`` (unitary: perfectly conditioned changes of variables), where
    ``L = D + N`` with ``D`` the diagonal ``y^α ↦ (α · λ) y^α`` and ``N`` (the strictly upper
    part of ``T``) raising the weight ``Σ_l i_l`` of every monomial: ``(D + N) w = c`` is
    solved by forward substitution level by level, the pushes of each finished level into
    the levels above costing one matrix-free application of ``N`` in all.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from synth import polynomials as poly
from synth.errors import SynthesisError
from synth.polynomials import gradient, multinomials, raise_table

__all__ = [
    "ModalSolveError",
    "apply",
    "gradient",
    "multinomials",
    "product_ranks",
    "raise_table",
    "refine",
    "solve_modal",
    "solve_schur_sweep",
    "substitute",
    "sum_products",
]

#: largest temporary array (elements) a kernel builds at once; work is chunked beyond it
CHUNK_ELEMENTS = 1 << 25
#: a block of new variables ends where its prefix of transformed rows grows by this factor
GROWTH = 3.0


class ModalSolveError(SynthesisError):
    """The eigenbasis of ``A_cl`` is too ill-conditioned for the modal solve at this degree."""


def _raise_sum(H: np.ndarray, n: int, d: int) -> np.ndarray:
    """``Σ_j x_j h_j(x)`` for ``H (n, N_d)`` → degree ``d + 1``."""
    table = raise_table(n, d)
    size = poly.count(n, d + 1)
    if np.iscomplexobj(H):
        return _raise_sum(H.real, n, d) + 1j * _raise_sum(H.imag, n, d)
    return np.bincount(table.ravel(), weights=H.ravel(), minlength=size)


def apply(v: np.ndarray, A: np.ndarray, k: int) -> np.ndarray:
    """``L v = ∇v · A x`` on degree-``k`` ``v``: ``Σ_j x_j (A' ∇v)_j`` (matrix-free)."""
    n = A.shape[0]
    return _raise_sum(A.T @ gradient(v, n, k), n, k - 1)


# ---------------------------------------------------------------------------------------------
# Products of homogeneous polynomials without product tables of N_a × N_b entries


def product_ranks(n: int, a: int, rows: np.ndarray, b: int, cols: np.ndarray) -> np.ndarray:
    """Ranks (degree ``a + b``) of ``x^μ x^ν`` for ``μ`` in ``rows`` (degree ``a``) and ``ν``
    in ``cols`` (degree ``b``) → ``(len(rows), len(cols))``: ``b`` raise-table gathers."""
    out = np.broadcast_to(np.asarray(rows)[:, None], (len(rows), len(cols)))
    ms = poly.multisets(n, b)[np.asarray(cols)]
    for t in range(b):
        out = raise_table(n, a + t)[ms[:, t][None, :], out]
    return np.asarray(out)


def _nonzero_columns(M) -> np.ndarray:
    if hasattr(M, "tocsc"):
        return np.unique(M.tocoo().col)
    return np.nonzero(np.any(M != 0, axis=0))[0]


def sum_products(P, a: int, Q, b: int, n: int) -> np.ndarray:
    """``Σ_r P_r(x) Q_r(x)`` for ``P (r, N_a)``, ``Q (r, N_b)`` (dense or scipy.sparse) →
    degree ``a + b``: the outer products restricted to the non-zero columns of both, as one
    matrix product per chunk, scattered into the monomial basis."""
    size = poly.count(n, a + b)
    pc, qc = _nonzero_columns(P), _nonzero_columns(Q)
    out = np.zeros(size)
    if pc.size == 0 or qc.size == 0:
        return out
    Pd = P[:, pc]
    Pd = np.asarray(Pd.toarray() if hasattr(Pd, "toarray") else Pd, dtype=float)
    Qd = Q[:, qc]
    Qd = np.asarray(Qd.toarray() if hasattr(Qd, "toarray") else Qd, dtype=float)
    step = max(1, CHUNK_ELEMENTS // max(1, qc.size))
    for lo in range(0, pc.size, step):
        hi = min(pc.size, lo + step)
        outer = Pd[:, lo:hi].T @ Qd
        ranks = product_ranks(n, a, pc[lo:hi], b, qc)
        out += np.bincount(ranks.ravel(), weights=outer.ravel(), minlength=size)
    return out


# ---------------------------------------------------------------------------------------------
# Change of variables on partially symmetric storage


@lru_cache(maxsize=64)
def _blocks(n: int, r: int) -> tuple[tuple[int, int], ...]:
    """Blocks ``[j0, j1)`` of new variables for mode ``r + 1``: a block computes the rows
    ``μ`` with ``max μ < j1`` for all its ``j``, so blocks are cut where that prefix grows by
    more than ``GROWTH`` (a little wasted work for few, large matrix products)."""
    out, j0 = [], 0
    while j0 < n:
        j1 = j0 + 1
        while j1 < n and poly.count(j1 + 1, r) <= GROWTH * poly.count(j0 + 1, r):
            j1 += 1
        out.append((j0, j1))
        j0 = j1
    return tuple(out)


def _mode_block(G, M, j0: int, j1: int, r: int, out, lo: int, hi: int) -> None:
    """Rows of the new variables ``j0 <= j < j1`` (columns ``lo:hi``) of the next mode:
    ``T'[μ ∪ j, ν] = Σ_i T[μ, i, ν] M[i, j]`` for ``max μ <= j``, from ``G[μ, ν, i]``."""
    width = G.shape[0]
    R = (G.reshape(-1, M.shape[0]) @ M[:, j0:j1]).reshape(width, hi - lo, j1 - j0)
    for j in range(j0, j1):
        start, cnt = poly.count(j, r + 1), poly.count(j + 1, r)
        out[start : start + cnt, lo:hi] = R[:cnt, :, j - j0]


def substitute(c: np.ndarray, M: np.ndarray, k: int) -> np.ndarray:
    """Coefficients of ``p(M y)`` for degree-``k`` ``p`` with coefficients ``c`` (real or
    complex ``M``, ``n × n``)."""
    n = M.shape[0]
    if k == 0:
        return np.array(c, dtype=np.result_type(c, M))
    dtype = np.result_type(c, M, float)
    # Y[μ, ν]: tensor entries, μ the transformed (new, sorted) indices in rows, ν the
    # untransformed (old, sorted) ones in columns; the rows with max μ < j form a prefix.
    Y = (np.asarray(c, dtype=dtype) / multinomials(n, k))[None, :]
    for r in range(k):
        table = raise_table(n, k - r - 1)  # the untransformed rest has degree k - r - 1
        cols = table.shape[1]
        out = np.empty((poly.count(n, r + 1), cols), dtype=dtype)
        step = max(1, CHUNK_ELEMENTS // max(1, Y.shape[0] * n))
        for lo in range(0, cols, step):
            hi = min(cols, lo + step)
            # G[μ, ν, i] = T[μ, i, ν]: one gather per column chunk; each block of new
            # variables then reads a contiguous prefix of it as a (rows, n) matrix
            G = np.take(Y, table[:, lo:hi].T, axis=1)
            for j0, j1 in _blocks(n, r):
                _mode_block(G[: poly.count(j1, r)], M, j0, j1, r, out, lo, hi)
        Y = out
    return Y[:, 0] * multinomials(n, k)


# ---------------------------------------------------------------------------------------------
# The modal solve


@lru_cache(maxsize=4)
def _modal_factors(key: bytes, n: int):
    """``A = V Λ V⁻¹`` (``V`` real when every eigenvalue is) and ``cond(V)``."""
    A = np.frombuffer(key).reshape(n, n)
    lam, V = np.linalg.eig(A)
    if np.all(lam.imag == 0.0):
        lam, V = lam.real, V.real
    return lam, V, np.linalg.inv(V), np.linalg.cond(V)


def _modal_pass(b: np.ndarray, factors, k: int) -> np.ndarray:
    """One solve in the eigenbasis: ``b(V z)``, divided by ``α · λ``, then ``z = V⁻¹ x``."""
    lam, V, Vinv, _ = factors
    n = V.shape[0]
    z = substitute(b, V, k)
    ms = poly.multisets(n, k)
    eig = np.zeros(ms.shape[0], dtype=lam.dtype)
    for j in range(k):
        eig += lam[ms[:, j]]
    z /= eig
    return substitute(z, Vinv, k).real


def rounding_level(n: int, k: int) -> float:
    """``k √n ε``: the backward error that rounding alone leaves in :func:`apply` (``k`` terms,
    each a length-``n`` dot product whose errors add up like a random walk). A solve whose
    backward error is below it is accepted without a refinement pass, which would cost as
    much as the solve (two changes of variables) and could not be told from rounding."""
    return k * math.sqrt(n) * np.finfo(float).eps


def refine(
    b, solve, operator, A: np.ndarray, k: int, steps: int, enough: float = 1e-16
) -> tuple[float, np.ndarray]:
    """Iterative refinement ``v <- v + solve(b - L v)`` from ``v = solve(b)``: the best
    backward error ``‖b - Lv‖ / (‖L‖‖v‖ + ‖b‖)`` reached and its ``v``. Stops when the error
    is below ``enough`` or no longer halves (rounding level, or divergence);
    ``‖L‖_∞ <= k ‖A‖_∞`` on monomial coefficients, up to multiplicities."""
    norm_L = k * np.abs(A).sum(axis=1).max()
    v = solve(b)
    best, best_v = np.inf, v
    for _ in range(steps):
        r = b - operator(v)
        err = np.abs(r).max() / (norm_L * np.abs(v).max() + np.abs(b).max() + 1e-300)
        if not err < 0.5 * best:
            break
        best, best_v = err, v
        if err < enough:
            break
        v = v + solve(r)
    return best, best_v


@lru_cache(maxsize=4)
def _levels(n: int, k: int):
    """The weight ``Σ_l i_l`` of each degree-``k`` monomial (its level), the ranks grouped by
    level (``order``, ``starts``), and the degree-``k - 1`` monomials sorted by level
    (``lower``, ``lower_levels``)."""
    level = poly.multisets(n, k).sum(axis=1, dtype=np.int64)
    order = np.argsort(level, kind="stable")
    starts = np.searchsorted(level[order], np.arange(k * (n - 1) + 2))
    below = poly.multisets(n, k - 1).sum(axis=1, dtype=np.int64)
    lower = np.argsort(below, kind="stable")
    return order, starts, lower, below[lower]


def _forward_substitution(c: np.ndarray, diag: np.ndarray, U: np.ndarray, k: int) -> np.ndarray:
    """``(D + N) w = c`` level by level, ``N w = ∇w · U y`` with ``U`` strictly upper.

    ``N`` maps a monomial of level ``s`` only to levels above ``s`` (``∂_i`` then ``y_j``,
    ``j > i``): once the level-``s`` part ``w_s = (c_s - (N w)_s) / D_s`` is known, ``N w_s``
    is pushed into the levels above. The monomials ``μ`` of degree ``k - 1`` that the
    level-``s`` part reaches through ``∂_i`` are those of level ``s - i``: one ``i`` per ``μ``,
    so the pushes over all levels cost one matrix-free application of ``N`` in total.
    """
    n = U.shape[0]
    order, starts, lower, lower_levels = _levels(n, k)
    table, counts = raise_table(n, k - 1), poly.exponent_counts(n, k - 1)
    w = np.zeros(c.shape, dtype=complex)
    pushed = np.zeros(c.shape, dtype=complex)  # (N w) from the finished levels
    size = c.shape[0]
    for s in range(k * (n - 1) + 1):
        ranks = order[starts[s] : starts[s + 1]]
        w[ranks] = (c[ranks] - pushed[ranks]) / diag[ranks]
        lo = np.searchsorted(lower_levels, s - (n - 1))
        hi = np.searchsorted(lower_levels, s, side="right")
        step = max(1, CHUNK_ELEMENTS // n)
        for a in range(lo, hi, step):
            mu = lower[a : min(hi, a + step)]
            i = s - lower_levels[a : min(hi, a + step)]  # the one ∂_i from level s to μ
            g = w[table[i, mu]] * (counts[i, mu] + 1)  # ∂_i w_s at μ
            contrib = U[i, :] * g[:, None]  # (μ, j): U[i, j] ∂_i w_s, zero for j <= i
            target = table[:, mu].T  # rank of y_j x^μ
            pushed += np.bincount(target.ravel(), weights=contrib.real.ravel(), minlength=size)
            pushed += 1j * np.bincount(target.ravel(), weights=contrib.imag.ravel(), minlength=size)
    return w


def _schur_sweep_pass(b: np.ndarray, T: np.ndarray, Z: np.ndarray, k: int) -> np.ndarray:
    n = T.shape[0]
    c = substitute(b, Z, k)  # b(Z y)
    ms = poly.multisets(n, k)
    diag = np.zeros(ms.shape[0], dtype=complex)
    lam = np.diag(T)
    for j in range(k):
        diag += lam[ms[:, j]]
    w = _forward_substitution(c, diag, np.triu(T, 1), k)
    return substitute(w, Z.conj().T, k).real


def solve_schur_sweep(b: np.ndarray, A: np.ndarray, k: int, tol: float = 1e-11) -> np.ndarray:
    """Solve ``L v = b`` by the Schur-form sweep (module docstring), refined against the exact
    :func:`apply` like :func:`solve_modal`."""
    import scipy.linalg as la

    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    T, Z = la.schur(A, output="complex")
    best, best_v = refine(
        b,
        lambda rhs: _schur_sweep_pass(rhs, T, Z, k),
        lambda v: apply(v, A, k),
        A,
        k,
        steps=8,
        enough=rounding_level(A.shape[0], k),
    )
    if best > tol:
        raise SynthesisError(
            f"degree-{k} operator solve did not converge (backward error {best:.1e}); "
            "the closed loop may be close to defective"
        )
    return best_v


def solve_modal(b: np.ndarray, A: np.ndarray, k: int, tol: float = 1e-11) -> np.ndarray:
    """Solve ``L v = b`` (degree ``k``) in the eigenbasis of ``A``, refined to a backward error
    ``‖b - Lv‖ / (‖L‖ ‖v‖ + ‖b‖) <= tol`` (else :class:`ModalSolveError`)."""
    A = np.ascontiguousarray(A, dtype=float)
    n = A.shape[0]
    b = np.asarray(b, dtype=float)
    factors = _modal_factors(A.tobytes(), n)
    if factors[-1] ** k * np.finfo(float).eps > 0.1:
        raise ModalSolveError(
            f"eigenvector condition number {factors[-1]:.1e} is too large for degree {k}"
        )
    # a pass is accepted at the rounding level of the operator (each pass costs two changes
    # of variables: with a well-conditioned eigenbasis the first one is already there)
    best, best_v = refine(
        b,
        lambda rhs: _modal_pass(rhs, factors, k),
        lambda v: apply(v, A, k),
        A,
        k,
        steps=10,
        enough=rounding_level(n, k),
    )
    if best > tol:
        raise ModalSolveError(
            f"degree-{k} modal solve did not converge (backward error {best:.1e})"
        )
    return best_v
