"""Homogeneous polynomials in a fixed monomial basis: the one convention for the whole toolkit.

Convention (written once, referred to everywhere else)
------------------------------------------------------
A polynomial in ``n`` variables is stored as its homogeneous parts: ``{k: c_k}`` where ``c_k``
is an array whose last axis runs over the ``N(n, k) = C(n + k - 1, k)`` monomials of degree
``k``. Leading axes make vector- or matrix-valued polynomials (``u`` is ``{k: (m, N_k)}``).

Monomials of degree ``k`` are ordered *graded colexicographically*: a monomial is the sorted
multiset of its variable indices ``i_1 <= ... <= i_k`` and its rank is

    rank = sum_j C(i_j + j, j + 1)        (j = 0..k-1, the combinatorial number system)

so monomials in the first ``p`` variables form a prefix of the basis. For ``(a, b, c)`` and
``k = 2`` the order is ``a², ab, b², ac, bc, c²``. Because of the prefix property, in the joint
basis of ``(x, u)`` (states first) the pure-state monomials of each degree come first.

Kronecker form: ``c_k`` corresponds to the symmetric tensor ``T`` with
``p(x) = sum_{i_1..i_k} T[i_1, ..., i_k] x_{i_1} ... x_{i_k}`` and
``T[i_1..i_k] = c_alpha / multinomial(alpha)`` for every ordering of the monomial ``alpha``
(:func:`to_kronecker`, :func:`from_kronecker`), i.e. the ``v_k`` of ``v(x) = v_k' (x ⊗ ... ⊗ x)``
used by Kronecker-form tools, in its symmetric representative.
"""

from __future__ import annotations

import math
from functools import cache, lru_cache

import numpy as np
import scipy.sparse as sp

__all__ = [
    "count",
    "multisets",
    "exponents",
    "rank_multisets",
    "rank_exponents",
    "exponent_rows",
    "exponent_counts",
    "raise_table",
    "multinomials",
    "index_sums",
    "index_products",
    "pair_ranks",
    "RUNS_FROM",
    "gradient",
    "cubic_gradient_columns",
    "scatter_add",
    "raise_sum",
    "multiply",
    "dot",
    "monomial_values",
    "evaluate",
    "evaluate_gradient",
    "kronecker_ranks",
    "to_kronecker",
    "from_kronecker",
    "format_polynomial",
]


def count(n: int, k: int) -> int:
    """Number of monomials of degree ``k`` in ``n`` variables, ``C(n + k - 1, k)``."""
    if k < 0:
        return 0
    return math.comb(n + k - 1, k)


@cache
def _binomials(top: int, k: int) -> np.ndarray:
    """Table ``B[a, j] = C(a, j)`` for ``a <= top``, ``j <= k`` (int64)."""
    table = np.zeros((top + 1, k + 1), dtype=np.int64)
    for a in range(top + 1):
        for j in range(min(a, k) + 1):
            table[a, j] = math.comb(a, j)
    return table


@cache
def _multisets_with_parent(n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Sorted multisets of degree ``k`` in rank order, and each one's parent (last index dropped).

    Colex order = ordered by the largest index, then recursively by the rest, so the basis of
    degree ``k`` is the concatenation over ``m`` of (degree-``k-1`` basis in ``m + 1`` variables,
    followed by ``m``).
    """
    if k == 0:
        return np.zeros((1, 0), dtype=np.int16), np.zeros(1, dtype=np.int64)
    prev, _ = _multisets_with_parent(n, k - 1)
    blocks, parents = [], []
    for m in range(n):
        size = count(m + 1, k - 1)
        block = np.empty((size, k), dtype=np.int16)
        block[:, :-1] = prev[:size]
        block[:, -1] = m
        blocks.append(block)
        parents.append(np.arange(size, dtype=np.int64))
    out = np.concatenate(blocks)
    out.setflags(write=False)
    parent = np.concatenate(parents)
    parent.setflags(write=False)
    return out, parent


def multisets(n: int, k: int) -> np.ndarray:
    """Monomials of degree ``k`` as sorted variable-index rows, ``(N(n, k), k)``, in rank order."""
    return _multisets_with_parent(n, k)[0]


@cache
def exponents(n: int, k: int) -> np.ndarray:
    """Monomials of degree ``k`` as exponent rows, ``(N(n, k), n)``, in rank order."""
    ms = multisets(n, k).astype(np.int64)
    out = np.zeros((ms.shape[0], n), dtype=np.int64)
    rows = np.repeat(np.arange(ms.shape[0]), k)
    np.add.at(out, (rows, ms.ravel()), 1)
    out.setflags(write=False)
    return out


def rank_multisets(sorted_rows: np.ndarray, n: int) -> np.ndarray:
    """Rank of each sorted multiset row (combinatorial number system, see module docstring)."""
    rows = np.asarray(sorted_rows, dtype=np.int64)
    k = rows.shape[-1]
    if k == 0:
        return np.zeros(rows.shape[:-1], dtype=np.int64)
    binom = _binomials(n + k, k)
    j = np.arange(k)
    return binom[rows + j, j + 1].sum(axis=-1)


def rank_exponents(exps: np.ndarray) -> np.ndarray:
    """Rank of each exponent row (all rows of one degree)."""
    exps = np.asarray(exps, dtype=np.int64)
    n = exps.shape[1]
    k = int(exps[0].sum()) if exps.shape[0] else 0
    if k == 0:
        return np.zeros(exps.shape[0], dtype=np.int64)
    ms = np.repeat(np.tile(np.arange(n), exps.shape[0]), exps.ravel()).reshape(-1, k)
    return rank_multisets(ms, n)


# ---------------------------------------------------------------------------------------------
# Differentiation


def _index_dtype(size: int):
    return np.int32 if size < 2**31 else np.int64


@lru_cache(maxsize=8)
def raise_table(n: int, d: int) -> np.ndarray:
    """``T[i, μ]`` = rank (degree ``d + 1``) of ``x_i · x^μ`` for every degree-``d`` ``μ``.

    Inserting ``i`` at position ``p`` (the number of entries of ``μ`` below ``i``) of the
    sorted multiset keeps the combinatorial-number terms before ``p`` and shifts those after
    it by one place (module docstring of :mod:`synth.polynomials`): no sorting. At ``d = 2``
    the table is a few runs of consecutive ranks (:func:`_raise_table_pairs`).
    """
    if d == 2:
        out = _raise_table_pairs(n)
        out.setflags(write=False)
        return out
    ms = multisets(n, d).astype(np.int64)
    N = ms.shape[0]
    binom = _binomials(n + d + 1, d + 1)
    j = np.arange(d)
    keep = binom[ms + j, j + 1] if d else np.zeros((N, 0), dtype=np.int64)
    shift = binom[ms + j + 1, j + 2] if d else np.zeros((N, 0), dtype=np.int64)
    prefix = np.zeros((N, d + 1), dtype=np.int64)
    np.cumsum(keep, axis=1, out=prefix[:, 1:])
    suffix = np.zeros((N, d + 1), dtype=np.int64)
    suffix[:, :d] = np.cumsum(shift[:, ::-1], axis=1)[:, ::-1]
    out = np.empty((n, N), dtype=_index_dtype(count(n, d + 1)))
    base = np.arange(N) * (d + 1)
    prefix, suffix = prefix.ravel(), suffix.ravel()
    p = np.zeros(N, dtype=np.int64)  # entries of μ below i, updated as i grows
    counts = exponent_counts(n, d) if d else None
    for i in range(n):
        if i and d:
            p += counts[i - 1]
        at = base + p
        out[i] = np.take(prefix, at) + np.take(suffix, at) + binom[i + p, p + 1]
    out.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def pair_ranks(n: int) -> np.ndarray:
    """``U[x, y]`` = colex rank of the pair ``{x, y}``, ``min + C(max + 1, 2)`` (``n × n``,
    int64, read-only). Ranks do not depend on ``n``: the top-left ``(b+1)²`` corner is the
    table of ``b + 1`` variables, and it unpacks the run of triples of largest index ``b``
    (their pairs ``{i, a}`` below ``b``, see :func:`_raise_table_pairs`)."""
    j = np.arange(n, dtype=np.int64)
    low, high = np.minimum.outer(j, j), np.maximum.outer(j, j)
    out = low + high * (high + 1) // 2
    out.setflags(write=False)
    return out


# The colex ranks of degree 3: a sorted triple (a <= b <= c) has rank a + C(b+1, 2) + C(c+2, 3),
# so the triples of largest index c are the run [C(c+2, 3), C(c+3, 3)), a packed symmetric
# (c+1) x (c+1) matrix (the pair (a, b) at a + C(b+1, 2)); and a pair (a <= b) has rank
# a + C(b+1, 2), so the pairs of largest index b are the run [C(b+1, 2), C(b+2, 2)).


def _raise_table_pairs(n: int) -> np.ndarray:
    """:func:`raise_table` at ``d = 2`` from the colex runs: the triple ``(a <= b <= c)`` has
    rank ``a + C(b+1, 2) + C(c+2, 3)`` and the pair ``(a <= b)`` rank ``a + C(b+1, 2)``, so
    row ``i`` at the pairs of largest index ``b < i`` is ``C(i+2, 3)`` plus their ranks, and
    the rows ``i <= b`` at the pairs ``(a, b)`` are ``C(b+2, 3)`` plus the rank of ``{i, a}``:
    ``2n`` slice assignments instead of ``n`` passes over ``N_2`` gathers."""
    out = np.empty((n, count(n, 2)), dtype=_index_dtype(count(n, 3)))
    pair = pair_ranks(n)
    for i in range(1, n):
        width = i * (i + 1) // 2
        out[i, :width] = i * (i + 1) * (i + 2) // 6 + np.arange(width)
    for b in range(n):
        col = b * (b + 1) // 2
        out[: b + 1, col : col + b + 1] = b * (b + 1) * (b + 2) // 6 + pair[: b + 1, : b + 1]
    return out


@lru_cache(maxsize=8)
def exponent_counts(n: int, d: int) -> np.ndarray:
    """``E[i, μ]`` = exponent of ``x_i`` in the degree-``d`` monomial ``μ`` (int8)."""
    ms = multisets(n, d)
    out = np.zeros((n, ms.shape[0]), dtype=np.int8)
    cols = np.arange(ms.shape[0])
    for j in range(d):
        out[ms[:, j], cols] += 1  # one entry per column for each j: no repeated index
    out.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def multinomials(n: int, k: int) -> np.ndarray:
    """``k! / Π α_i!`` per degree-``k`` monomial: the number of orderings of its indices."""
    ms = multisets(n, k)
    run = np.ones(ms.shape[0], dtype=np.int64)
    prod = np.ones(ms.shape[0], dtype=np.float64)
    for j in range(1, k):
        run = np.where(ms[:, j] == ms[:, j - 1], run + 1, 1)
        prod *= run
    out = math.factorial(k) / prod
    out.setflags(write=False)
    return out


def _fold_indices(values: np.ndarray, k: int, combine: np.ufunc) -> np.ndarray:
    """``combine`` of ``values[i_1], ..., values[i_k]`` for every degree-``k`` monomial, in rank
    order, from the colex blocks (degree ``k`` = for each largest index ``m``, degree ``k - 1``
    in the first ``m + 1`` variables, then ``m``): no ``N_k × k`` index table."""
    values = np.asarray(values)
    n = values.shape[0]
    out = np.full(1, combine.identity, dtype=values.dtype)
    for d in range(1, k + 1):
        out = np.concatenate([combine(out[: count(m + 1, d - 1)], values[m]) for m in range(n)])
    return out


def index_sums(values, k: int) -> np.ndarray:
    """``Σ_j values[i_j]`` for every degree-``k`` monomial ``x_{i_1} ⋯ x_{i_k}`` (rank order):
    ``α · λ`` for ``values = λ``."""
    return _fold_indices(values, k, np.add)


def index_products(values, k: int) -> np.ndarray:
    """``Π_j values[i_j]`` for every degree-``k`` monomial (rank order): the monomials'
    values at the point ``values``."""
    return _fold_indices(values, k, np.multiply)


@cache
def _gradient_matrix(n: int, k: int) -> sp.csr_matrix:
    """Sparse ``D`` with ``(D @ c).reshape(n, N_{k-1})`` the gradient of degree-``k`` ``c``: the
    operator matrices of the small-``n`` solvers (:mod:`synth.hjb_operator`) are built from it."""
    exps = exponents(n, k)
    rows, cols, vals = [], [], []
    for v in range(n):
        has = np.nonzero(exps[:, v])[0]
        if has.size == 0:
            continue
        lowered = exps[has].copy()
        lowered[:, v] -= 1
        rows.append(v * count(n, k - 1) + rank_exponents(lowered))
        cols.append(has)
        vals.append(exps[has, v].astype(float))
    shape = (n * count(n, k - 1), count(n, k))
    if not rows:
        return sp.csr_matrix(shape)
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape
    )


#: From this many variables on, :func:`gradient` of a cubic (and the column ranges of it that
#: :func:`synth.kronecker_solver.substitute` reads) and :func:`raise_sum` of quadratics run by
#: colex runs (:func:`_cubic_gradient_runs`, :func:`_raise_quadratic_runs`) instead of the
#: gather and scatter through the raise table: about ``2n`` slice operations of Python
#: overhead against ``n N_2`` scattered entries, which stay in cache below about this size.
#: The same numbers either way. Crossover measured by ``bench/polynomial_kernels_bench.py``
#: (docs/benchmarks.md, "The cubic gradient and the quadratic raise"): runs / table 1.07
#: (gradient) and 1.08 (raise) at n = 128, 1.06 and 0.98 at 144, 1.00 and 0.80 at 160.
RUNS_FROM = 144


def _gradient_gather(c: np.ndarray, n: int, k: int, cols=slice(None)) -> np.ndarray:
    """:func:`gradient` (its columns ``cols``) by the gather through the raise table; complex
    ``c`` gathered once and scaled part by part (a product by the complex ``(f + 0j)`` would
    turn signed zeros in one part by the sign of the other)."""
    table = raise_table(n, k - 1)[:, cols]
    factor = exponent_counts(n, k - 1)[:, cols] + 1
    if c.dtype == object:
        factor = factor.astype(np.int64).astype(object)
    if c.dtype.kind == "c":
        out = c[..., table]
        out.real *= factor
        out.imag *= factor
        return out
    return c[..., table] * factor


def gradient(c: np.ndarray, n: int, k: int) -> np.ndarray:
    """Gradient of homogeneous ``c`` (``(..., N_k)``) → ``(..., n, N_{k-1})``: a gather through
    the raise table, ``∂_i x^μ⁺ = (E[i, μ] + 1) x^μ`` read off ``x^μ⁺ = x_i x^μ`` (no sparse
    matrix of ``k N_k`` entries, no ``N_k × n`` exponent table). Float arrays and object
    arrays (exact or ball numbers, see :mod:`synth.exact`) alike: each output takes one term.
    Cubics of float or complex numbers in :data:`RUNS_FROM` or more variables take
    :func:`_cubic_gradient_runs` instead: the same numbers, bit for bit.
    """
    c = np.asarray(c)
    if k == 0:
        return np.zeros(c.shape[:-1] + (n, 1), dtype=c.dtype)
    if k == 3:
        return cubic_gradient_columns(c, n, 0, n)
    return _gradient_gather(c, n, k)


def cubic_gradient_columns(c: np.ndarray, n: int, b0: int, b1: int) -> np.ndarray:
    """Columns ``[C(b0+1, 2), C(b1+1, 2))`` of :func:`gradient` of cubic ``c``, i.e. those of
    the pairs of largest index ``b0 <= b < b1`` (``(..., n, C(b1+1, 2) - C(b0+1, 2))``): by
    colex runs from :data:`RUNS_FROM` variables on (float and complex ``c``), else
    by the gather. Complex ``c`` part by part (a complex product by the real factor, ``(f +
    0j)``, would turn signed zeros in one part by the sign of the other)."""
    c = np.asarray(c)
    if n >= RUNS_FROM and c.dtype.kind == "c":  # each part by the runs, as a real cubic
        real = _cubic_gradient_runs(c.real, n, b0, b1)
        out = np.empty(real.shape, dtype=c.dtype)
        out.real, out.imag = real, _cubic_gradient_runs(c.imag, n, b0, b1)
        return out
    if n >= RUNS_FROM and c.dtype.kind == "f":
        return _cubic_gradient_runs(c, n, b0, b1)
    return _gradient_gather(c, n, 3, slice(b0 * (b0 + 1) // 2, b1 * (b1 + 1) // 2))


def _cubic_gradient_runs(c: np.ndarray, n: int, b0: int, b1: int) -> np.ndarray:
    """:func:`cubic_gradient_columns` without the ``n × N_2`` raise-table gather.

    ``∂_i`` at the pair ``μ = (a <= b)`` reads the triple ``sort(i, a, b)``: for ``i > b`` the
    triple ``(a, b, i)``, ranks ``C(i+2, 3) + rank(μ)``: one contiguous copy per row ``i``; for
    ``i <= b`` the triple of largest index ``b``, entry ``[i, a]`` of its unpacked run: one
    ``(b+1) × (b+1)`` block per ``b``, times ``1 + [i = a] + [i = b]`` (the exponent of
    ``x_i`` in ``x^μ``, plus one; ``3`` as ``2 · 1.5``, the first product exact, so every
    entry is the gather's product to the bit, overflow included). About ``n`` slice operations in all,
    each reading one contiguous run, where the table gather reads ``n N_2`` scattered
    entries."""
    lo, hi = b0 * (b0 + 1) // 2, b1 * (b1 + 1) // 2
    G = np.empty(c.shape[:-1] + (n, hi - lo), dtype=c.dtype)
    for i in range(b0 + 1, n):  # rows i > b: the pairs of largest index < i in the range
        top = min(hi, i * (i + 1) // 2)
        start = i * (i + 1) * (i + 2) // 6
        G[..., i, : top - lo] = c[..., start + lo : start + top]
    unpack = pair_ranks(n)
    for b in range(b0, b1):
        start, size = b * (b + 1) * (b + 2) // 6, (b + 1) * (b + 2) // 2
        block = c[..., start : start + size][..., unpack[: b + 1, : b + 1]]  # T[i, a, b]
        flat = block.reshape(block.shape[:-2] + (-1,))
        flat[..., :: b + 2] *= 2.0  # i = a (the diagonal as a strided view)
        block[..., b, :b] *= 2.0  # i = b
        block[..., b, b] *= 1.5  # i = a = b: 3 = 2 · 1.5, one rounding as the gather's 3x
        G[..., : b + 1, b * (b + 1) // 2 - lo : (b + 1) * (b + 2) // 2 - lo] = block
    return G


def scatter_add(index: np.ndarray, weights: np.ndarray, size: int) -> np.ndarray:
    """``out[index] += weights`` (repeated indices add up, in the order of ``weights``
    flattened) → ``(size,)``, real or complex (``np.bincount`` takes real weights: a complex
    scatter is two of them)."""
    index, weights = index.ravel(), weights.ravel()
    if np.iscomplexobj(weights):
        out = np.bincount(index, weights=weights.real, minlength=size).astype(complex)
        out.imag = np.bincount(index, weights=weights.imag, minlength=size)
        return out
    return np.bincount(index, weights=weights, minlength=size)


def raise_sum(H: np.ndarray, n: int, d: int) -> np.ndarray:
    """``Σ_j x_j h_j(x)`` for ``H (n, N_d)`` (float or complex) → degree ``d + 1``: the
    scatter through :func:`raise_table`, the adjoint of :func:`gradient`'s gather without its
    factors (``L v = raise_sum(A' ∇v)`` is the operator of eq. (18)). Quadratics in
    :data:`RUNS_FROM` or more variables take :func:`_raise_quadratic_runs`: the same
    sums in the same order, bit for bit."""
    H = np.asarray(H)
    if d == 2 and n >= RUNS_FROM and H.ndim == 2:
        return _raise_quadratic_runs(H, n)
    return scatter_add(raise_table(n, d), H, count(n, d + 1))


def _raise_quadratic_runs(H: np.ndarray, n: int) -> np.ndarray:
    """:func:`raise_sum` of quadratics by the runs of :func:`_cubic_gradient_runs`, each run
    added at once.

    The scatter adds the (at most three) terms of the triple ``a <= b <= c`` in the order of
    their rows, ``(H[a, bc] + H[b, ac]) + H[c, ab]`` from ``0``; here the terms of rows
    ``a, b <= c`` come first, folded as ``block + block'`` from the unpacked block of largest
    index ``c`` (a single term where ``a = b``: the diagonal is copied, not halved), then the
    row ``c`` (``b < c``) by contiguous adds: the same additions in the same order, so the
    same bits (two terms commute; the first addition to ``0`` is exact, also for ``-0``)."""
    dtype = np.result_type(H, float)
    out = np.zeros(count(n, 3), dtype=dtype)
    rows, cols = np.tril_indices(n)  # the pairs (a <= y) in colex order, as (y, a)
    packed = rows * n + cols  # their places in an n × n buffer, whatever the block size
    buffer = np.empty((n, n), dtype=dtype)
    flat, diagonal = buffer.reshape(-1), buffer.reshape(-1)[:: n + 1]
    for b in range(n):
        start, col = b * (b + 1) * (b + 2) // 6, b * (b + 1) // 2
        block = H[: b + 1, col : col + b + 1]  # [i, a] → the triple sort(i, a, b)
        # [y, a] = H[a, (y, b)] + H[y, (a, b)]: row a first; one term on the diagonal
        np.add(block.T, block, out=buffer[: b + 1, : b + 1])
        diagonal[: b + 1] = np.diagonal(block)
        size = (b + 1) * (b + 2) // 2
        out[start : start + size] += flat[packed[:size]]  # 0 + x, as the scatter
    for j in range(1, n):  # rows j > b: contiguous adds, after rows a, b
        start, width = j * (j + 1) * (j + 2) // 6, j * (j + 1) // 2
        out[start : start + width] += H[j, :width]
    return out


def exponent_rows(n: int, k: int, ranks) -> np.ndarray:
    """Exponent rows ``(len(ranks), n)`` of the degree-``k`` monomials of the given ranks: the
    rows of :func:`exponents` without its ``N_k × n`` table."""
    ranks = np.asarray(ranks, dtype=np.int64)
    out = np.zeros((ranks.size, n), dtype=np.int64)
    if k and ranks.size:
        ms = multisets(n, k)[ranks]
        np.add.at(out, (np.repeat(np.arange(ranks.size), k), ms.ravel()), 1)
    return out


# ---------------------------------------------------------------------------------------------
# Multiplication


@cache
def _product_table(n: int, a: int, b: int) -> np.ndarray:
    """``T[i, j]`` = rank of (monomial i of degree a) · (monomial j of degree b)."""
    ma, mb = multisets(n, a), multisets(n, b)
    joined = np.concatenate(
        [
            np.broadcast_to(ma[:, None, :], (ma.shape[0], mb.shape[0], a)),
            np.broadcast_to(mb[None, :, :], (ma.shape[0], mb.shape[0], b)),
        ],
        axis=2,
    ).reshape(-1, a + b)
    joined = np.sort(joined, axis=1)
    table = rank_multisets(joined, n).astype(np.int64)
    table.setflags(write=False)
    return table


@cache
def _scatter_matrix(n: int, a: int, b: int) -> sp.csr_matrix:
    """0/1 matrix mapping the flattened outer product of degree a, b coefficients to a + b."""
    table = _product_table(n, a, b)
    return sp.csr_matrix(
        (np.ones(table.size), (np.arange(table.size), table)),
        shape=(table.size, count(n, a + b)),
    )


def _numeric(c) -> np.ndarray:
    """``c`` as a float array, or as it is if it holds objects (exact or ball numbers)."""
    c = np.asarray(c)
    return c if c.dtype == object else c.astype(float, copy=False)


def _scatter_objects(table: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    """``out[table[j]] += values[..., j]`` for object arrays (``np.bincount`` takes floats)."""
    out = np.zeros(values.shape[:-1] + (size,), dtype=object)
    for row_out, row in zip(
        out.reshape(-1, size), values.reshape(-1, values.shape[-1]), strict=True
    ):
        np.add.at(row_out, table.ravel(), row)
    return out


def multiply(p: np.ndarray, a: int, q: np.ndarray, b: int, n: int) -> np.ndarray:
    """Elementwise product of homogeneous polynomials (broadcast over leading axes)."""
    p = _numeric(p)
    q = _numeric(q)
    outer = p[..., :, None] * q[..., None, :]
    lead = outer.shape[:-2]
    flat = outer.reshape(-1, outer.shape[-2] * outer.shape[-1])
    if flat.dtype == object:
        out = _scatter_objects(_product_table(n, a, b), flat, count(n, a + b))
    elif flat.shape[0] == 1:
        out = np.bincount(_product_table(n, a, b), weights=flat[0], minlength=count(n, a + b))[None]
    else:
        out = np.asarray(flat @ _scatter_matrix(n, a, b))
    return out.reshape(lead + (count(n, a + b),))


def dot(P: np.ndarray, a: int, Q: np.ndarray, b: int, n: int) -> np.ndarray:
    """``sum_i P_i Q_i`` over the first axis of ``P (r, N_a)`` and ``Q (r, N_b)`` → ``(N_{a+b},)``.

    Evaluated as one matrix product ``P' Q`` followed by one scatter-add: the work is that of
    a dense ``N_a x r x N_b`` product, whatever ``r``.
    """
    outer = _numeric(P).T @ _numeric(Q)
    if outer.dtype == object:
        return _scatter_objects(_product_table(n, a, b), outer.ravel(), count(n, a + b))
    return np.bincount(_product_table(n, a, b), weights=outer.ravel(), minlength=count(n, a + b))


# ---------------------------------------------------------------------------------------------
# Evaluation


def monomial_values(X: np.ndarray, k: int, cache: dict | None = None) -> np.ndarray:
    """Values of all degree-``k`` monomials at points ``X (N, n)`` → ``(N, N_k)``.

    Each monomial is its parent (largest index dropped) times one variable, so all degrees up
    to ``k`` cost one multiplication per monomial and point. ``cache`` (dict) shares the lower
    degrees between calls.
    """
    X = np.asarray(X)
    n = X.shape[1]
    cache = {} if cache is None else cache
    if k in cache:
        return cache[k]
    if k == 0:
        out = np.ones((X.shape[0], 1), dtype=X.dtype)
    else:
        prev = monomial_values(X, k - 1, cache)
        ms, parent = _multisets_with_parent(n, k)
        out = prev[:, parent] * X[:, ms[:, -1]]
    cache[k] = out
    return out


def evaluate(poly: dict[int, np.ndarray], X: np.ndarray) -> np.ndarray:
    """Evaluate ``{k: c_k (..., N_k)}`` at points ``X (N, n)`` → ``(N, ...)``."""
    X = np.atleast_2d(np.asarray(X))
    cache: dict = {}
    total = None
    for k, c in sorted(poly.items()):
        c = np.asarray(c)
        term = np.tensordot(monomial_values(X, k, cache), c, axes=([1], [c.ndim - 1]))
        total = term if total is None else total + term
    if total is None:
        return np.zeros((X.shape[0],))
    return total


def evaluate_gradient(poly: dict[int, np.ndarray], X: np.ndarray, n: int) -> np.ndarray:
    """Gradient of scalar ``{k: c_k (N_k,)}`` at ``X (N, n)`` → ``(N, n)``."""
    grad = {k - 1: gradient(c, n, k) for k, c in poly.items() if k >= 1}
    return evaluate(grad, X)


# ---------------------------------------------------------------------------------------------
# Kronecker form


@lru_cache(maxsize=4)
def kronecker_ranks(n: int, k: int) -> np.ndarray:
    """Monomial rank of every entry of an ``n^k`` Kronecker vector (C order), as int32.

    Sorted as small integers and ranked one position at a time, so ``n = 32, k = 5``
    (33.5 M entries) needs a few hundred MB, not the several GB of an int64 index array.
    """
    small = np.int8 if n <= 127 else np.int16
    idx = np.sort(np.indices((n,) * k, dtype=small).reshape(k, -1), axis=0)
    binom = _binomials(n + k, k).astype(np.int32)
    ranks = np.zeros(idx.shape[1], dtype=np.int32)
    for j in range(k):
        ranks += binom[idx[j].astype(np.int32) + j, j + 1]
    ranks.setflags(write=False)
    return ranks


def to_kronecker(c: np.ndarray, n: int, k: int) -> np.ndarray:
    """Coefficients of degree ``k`` → symmetric Kronecker vector of length ``n**k``.

    ``p(x) = T · (x ⊗ ... ⊗ x)`` with ``T[i_1..i_k] = c_alpha / multinomial(alpha)``; index
    ``i_1`` varies slowest (C order), as ``np.kron`` builds ``x ⊗ x``.
    """
    c = np.asarray(c, dtype=float)
    ranks = kronecker_ranks(n, k)
    return c[ranks] / multinomials(n, k)[ranks]


def from_kronecker(t: np.ndarray, n: int, k: int) -> np.ndarray:
    """Any (not necessarily symmetric) Kronecker vector of length ``n**k`` → coefficients."""
    t = np.asarray(t)
    if t.dtype == object:
        return _scatter_objects(kronecker_ranks(n, k), t, count(n, k))
    return np.bincount(
        kronecker_ranks(n, k), weights=np.asarray(t, dtype=float), minlength=count(n, k)
    )


# ---------------------------------------------------------------------------------------------
# Printing


def format_polynomial(
    poly: dict[int, np.ndarray], names: list[str], digits: int = 6, tol: float = 0.0
) -> str:
    """Readable ``c * x^a * y^b + ...`` form of a scalar polynomial (degree by degree)."""
    n = len(names)
    parts = []
    for k in sorted(poly):
        c = np.asarray(poly[k])
        shown = [r for r, coef in enumerate(c) if coef != 0 and abs(coef) > tol]
        for row, coef in zip(exponent_rows(n, k, shown), c[shown], strict=True):
            mono = "*".join(
                names[v] if e == 1 else f"{names[v]}^{e}" for v, e in enumerate(row) if e
            )
            term = f"{abs(coef):.{digits}g}" + (f"*{mono}" if mono else "")
            parts.append(("- " if coef < 0 else "+ ") + term)
    if not parts:
        return "0"
    text = " ".join(parts)
    return text[2:] if text.startswith("+ ") else "-" + text[1:]
