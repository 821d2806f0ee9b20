"""Large-``n`` kernels for homogeneous polynomials stored by unique monomials.

The operator of eq. (18), ``L v = ∇v · A_cl x``, is the Kronecker sum
``Σ_l I ⊗ … ⊗ A_cl' ⊗ … ⊗ I`` restricted to symmetric tensors. Its matrix in the monomial
basis has ``≈ k n N_k`` non-zeros (10¹⁰ at ``n = 128, k = 4``) and is never formed here:

``apply``
    ``L v`` as one dense product ``A_cl' · ∇v`` (``n × n`` times ``n × N_{k-1}``, BLAS-3)
    followed by one scatter-add through the *raise table* (rank of ``x_j · x^μ``). Given the
    closed loop as ``A + B K`` with a sparse ``A`` (:class:`SplitClosedLoop`, e.g. a PDE's
    stencil and ``m`` actuators), the product is ``A' ∇v + K' (B' ∇v)``: ``nnz(A) + 2 m n``
    instead of ``n²`` multiply-adds per column (at ``n = 512``, ``k = 3``: 3.4·10¹⁰ → 5·10⁸).
``substitute``
    the change of variables ``p(x) ↦ p(M y)`` mode by mode on partially symmetric storage:
    after ``r`` modes the coefficients form an ``N_{k-r} × N_r`` array (symmetric in the
    untransformed and in the transformed modes), and mode ``r + 1`` is one dense product per
    block of new variables, computed only for the sorted index tuples (the prefix property
    of the graded-colex basis). Memory ``O(n N_{k-1} N_1)`` at most, never ``n^k``; work
    ``Σ_r N_{r+1} N_{k-r-1} n`` multiply-adds, ``(r+1)``-fold less than the full-tensor
    mode product (the monomial-basis analogue of the recursion of Chen & Kressner, 2020).
    At ``k = 3`` (the value term of feedback degree 2) the same work is arranged as a few
    large matrix products by the middle index of each sorted triple, without gathers of the
    partially transformed tensor (:func:`_substitute_cubic`).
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
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from synth import polynomials as poly
from synth.errors import SynthesisError
from synth.polynomials import multinomials, raise_table

__all__ = [
    "ModalSolveError",
    "SplitClosedLoop",
    "apply",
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
#: a group of middle indices of the cubic substitution is at most 1 / GROUP_SHARE of the
#: indices below and above it wide (the share of its work wasted on entries not kept)
GROUP_SHARE = 8


class ModalSolveError(SynthesisError):
    """The eigenbasis of ``A_cl`` is too ill-conditioned for the modal solve at this degree."""


#: :meth:`SplitClosedLoop.of` keeps the split when the sparse part has at most this share of
#: the ``n²`` entries (its product then costs at most about that share of the dense one)
SPLIT_DENSITY = 0.125


@dataclass(frozen=True)
class SplitClosedLoop:
    """The closed loop ``A + B K`` kept apart: ``A`` sparse (CSR, ``n × n``), ``B`` (``n × m``),
    ``K`` (``m × n``), so that ``(A + B K)' G = A' G + K' (B' G)`` never takes the dense
    ``n × n`` product. The same linear map as the dense ``A + B K`` up to rounding: the
    backward error of a solve checked through it is that of the operator itself."""

    A: sp.csr_matrix
    B: np.ndarray
    K: np.ndarray

    @classmethod
    def of(cls, A, B, K) -> SplitClosedLoop | None:
        """The split, or None when ``A`` is too dense for it to pay (:data:`SPLIT_DENSITY`)."""
        A = sp.csr_matrix(A)
        n = A.shape[0]
        if A.nnz + 2 * np.shape(B)[1] * n > SPLIT_DENSITY * n * n:
            return None
        return cls(A, np.asarray(B, dtype=float), np.asarray(K, dtype=float))

    def transpose_times(self, G: np.ndarray) -> np.ndarray:
        """``(A + B K)' G`` for ``G (n, cols)``: the low-rank product, then each row ``j`` of
        the sparse part added as the combination of the few rows of ``G`` that column ``j``
        of ``A`` touches (one result array beside ``G``; no copies of column slices)."""
        out = self.K.T @ (self.B.T @ G)
        At = self.A.T.tocsr()
        for j in range(At.shape[0]):
            lo, hi = At.indptr[j], At.indptr[j + 1]
            if hi > lo:
                out[j] += At.data[lo:hi] @ G[At.indices[lo:hi]]
        return out


def apply(v: np.ndarray, A: np.ndarray, k: int, split: SplitClosedLoop | None = None) -> np.ndarray:
    """``L v = ∇v · A x`` on degree-``k`` ``v``: ``Σ_j x_j (A' ∇v)_j`` (matrix-free); ``A'
    ∇v`` through ``split`` when given (the same ``A`` as ``split.A + split.B split.K``)."""
    n = A.shape[0]
    G = poly.gradient(v, n, k)
    return poly.raise_sum(A.T @ G if split is None else split.transpose_times(G), n, k - 1)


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
    complex ``M``, ``n × n``): :func:`_substitute_cubic` at ``k = 3``, else mode by mode
    (:func:`_substitute_modes`)."""
    if k == 3:
        return _substitute_cubic(c, M)
    return _substitute_modes(c, M, k)


def _substitute_modes(c: np.ndarray, M: np.ndarray, k: int) -> np.ndarray:
    """:func:`substitute` for any ``k``, one mode at a time through gathers of the partially
    symmetric storage (module docstring)."""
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


def _middle_groups(n: int) -> list[tuple[int, int]]:
    """Groups ``[b0, b1)`` of middle indices for :func:`_substitute_cubic`: about
    ``min(b0, n - b0) / GROUP_SHARE`` wide, so that computing the rows ``a < b1`` and the
    columns ``c >= b0`` for the whole group wastes at most about ``1 / GROUP_SHARE`` of its
    work, within :data:`CHUNK_ELEMENTS` for the unpacked ``(b1 - b0) n²`` slices."""
    out, b0 = [], 0
    most = max(1, CHUNK_ELEMENTS // (n * n))
    while b0 < n:
        b1 = min(n, b0 + max(1, min(b0 + 1, n - b0, GROUP_SHARE * most) // GROUP_SHARE))
        out.append((b0, b1))
        b0 = b1
    return out


def _substitute_cubic(c: np.ndarray, M: np.ndarray) -> np.ndarray:
    """:func:`substitute` at ``k = 3`` in large matrix products without gathers of the
    partially transformed tensor: ``T'[a, b, c] = Σ T[i, j, l] M[i, a] M[j, b] M[l, c]``.

    1. ``Y = M' T₍₁₎`` (``n × n`` times ``n × N_2``), ``T₍₁₎[i, (j ≤ l)] = ∂_i p / (3 mult(j, l))``
       read off the gradient (:func:`synth.polynomials.cubic_gradient_columns`, in column
       chunks): ``Y[b, j, l]`` has ``b`` transformed.
    2. For a group of ``b`` (:func:`_middle_groups`), each ``Y[b]`` unpacked to a full
       symmetric ``n × n`` matrix ``S_b``; ``M[:, :b1]' S_b M[:, b0:]`` gives
       ``T'[a, b, c]`` for ``a <= b <= c`` (and a few more): every sorted triple once, as
       ``b`` is its middle index; its colex ranks ``a + C(b+1, 2) + C(c+2, 3)`` are runs of
       ``b + 1`` consecutive entries.
    3. The product of three is associated so that its first product is the smaller: the
       ``b1`` rows first while ``b1 <= n - b0``, the ``n - b0`` columns first above
       (``Σ_b min(b, n - b) n² ≈ n⁴/4`` multiply-adds where one order takes ``n⁴/2``).

    Work about ``n²N_2 + n⁴/4 + n⁴/6`` multiply-adds (:func:`_substitute_modes`:
    ``n²N_2 + n⁴/2 + n⁴/6``), in a few large products (a loop of per-``b`` products of ``b × n × n`` ran at a tenth of the
    speed on 2 loaded cores), the only gathers being the gradient's and the unpacking of
    ``Y`` (``n³`` entries read from one row of ``N_2`` at a time).
    """
    n = M.shape[0]
    dtype = np.result_type(c, M, float)
    c = np.asarray(c, dtype=np.result_type(c, float))
    Y = np.empty((n, poly.count(n, 2)), dtype=dtype)
    b0 = 0
    while b0 < n:  # the gradient's columns of the pairs of largest index in [b0, b1)
        b1 = b0 + 1
        while b1 < n and n * ((b1 + 1) * (b1 + 2) - b0 * (b0 + 1)) // 2 <= CHUNK_ELEMENTS:
            b1 += 1
        Y[:, b0 * (b0 + 1) // 2 : b1 * (b1 + 1) // 2] = M.T @ poly.cubic_gradient_columns(
            c, n, b0, b1
        )
        b0 = b1
    Y /= 3.0 * multinomials(n, 2)
    j = np.arange(n)
    unpack = poly.pair_ranks(n)  # colex rank of the pair {j, l}
    tetra = j * (j + 1) * (j + 2) // 6  # C(c + 2, 3)
    out = np.empty(poly.count(n, 3), dtype=dtype)
    for b0, b1 in _middle_groups(n):
        nb = b1 - b0
        # S[t, j, l] = Y[b0 + t, j, l] (np.take, unlike Y[b0:b1][:, unpack], returns it in
        # C order); W[t, a, c] = T'[a, b0 + t, c] = (M[:, :b1]' S_t M[:, b0:])[a, c]
        S = np.take(Y[b0:b1], unpack, axis=1)
        if b1 <= n - b0:  # fewer rows a than columns c: M[:, :b1]' S_t first (b1 n² each)
            Z = np.matmul(M[:, :b1].T, S)  # Z[t, a, l] = T'[a, b0 + t, l], stacked in C order
            W = (Z.reshape(nb * b1, n) @ M[:, b0:]).reshape(nb, b1, n - b0)
        else:  # S_t M[:, b0:] first ((n - b0) n² each; S_t is symmetric)
            X = (S.reshape(nb * n, n) @ M[:, b0:]).reshape(nb, n, n - b0)
            W = np.matmul(M[:, :b1].T, X)
        for t in range(nb):
            b = b0 + t
            V = W[t, : b + 1, t:].T  # (n - b, b + 1): rows c >= b, columns a <= b
            V = V * 6.0  # the multinomial of a < b < c; 3 with one tie, 1 with two
            V[0, :] *= 0.5
            V[:, b] *= 0.5
            V[0, b] *= 2.0 / 3.0
            out[(tetra[b:] + b * (b + 1) // 2)[:, None] + j[None, : b + 1]] = V
    return out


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
    z = substitute(b, V, k)
    z /= poly.index_sums(lam, k)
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
            pushed += poly.scatter_add(target, contrib, size)
    return w


def _schur_sweep_pass(b: np.ndarray, T: np.ndarray, Z: np.ndarray, k: int) -> np.ndarray:
    c = substitute(b, Z, k)  # b(Z y)
    w = _forward_substitution(c, poly.index_sums(np.diag(T), k), np.triu(T, 1), k)
    return substitute(w, Z.conj().T, k).real


def solve_schur_sweep(
    b: np.ndarray, A: np.ndarray, k: int, tol: float = 1e-11, split: SplitClosedLoop | None = None
) -> np.ndarray:
    """Solve ``L v = b`` by the Schur-form sweep (module docstring), refined against the exact
    :func:`apply` like :func:`solve_modal` (through ``split`` when given)."""
    import scipy.linalg as la

    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    T, Z = la.schur(A, output="complex")
    best, best_v = refine(
        b,
        lambda rhs: _schur_sweep_pass(rhs, T, Z, k),
        lambda v: apply(v, A, k, split),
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


def solve_modal(
    b: np.ndarray, A: np.ndarray, k: int, tol: float = 1e-11, split: SplitClosedLoop | None = None
) -> np.ndarray:
    """Solve ``L v = b`` (degree ``k``) in the eigenbasis of ``A``, refined to a backward error
    ``‖b - Lv‖ / (‖L‖ ‖v‖ + ‖b‖) <= tol`` (else :class:`ModalSolveError`).

    The backward error is measured by :func:`apply` in the original coordinates (through
    ``split`` when given), independent of the eigenbasis: a wrong ``V``, ``Λ`` or change of
    variables shows as a large error and is refined or refused, never returned."""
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
        lambda v: apply(v, A, k, split),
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
