"""The linear operator of eq. (18), ``L v = (∂v/∂x)(A + BK) x``, on degree-``k`` polynomials.

Every Al'brekht step solves ``L v^(k) = -r_k``. ``L`` maps the ``N_k`` coefficients of a
homogeneous polynomial into themselves; its eigenvalues are ``Σ_l λ_{i_l}`` over ``k``-tuples of
eigenvalues of ``A_cl = A + BK`` (Kronecker sum), so it is invertible when ``A_cl`` is Hurwitz.

Two exact solvers, checked against each other in the tests:

``lu``
    the sparse ``N_k x N_k`` matrix of ``L`` in the monomial basis, factorised by SuperLU.
``schur``
    complex Schur form ``A_cl = Z T Z⁻¹`` with ``Z`` unitary. With ``x = Z y`` the operator
    is triangular on monomials ordered by weight (``y^α ↦ (α·λ) y^α`` + heavier monomials),
    solved level by level; the changes of variables ``p(Z y)`` are applied in Kronecker
    (tensor) form mode by mode and are perfectly conditioned, unlike an eigenvector basis
    whose conditioning enters to the ``k``-th power. Polished by iterative refinement against
    the exact matrix-free ``L``. Memory ``~ 16 n^k`` bytes.
``modal``
    matrix-free, on unique monomials only (:mod:`synth.kronecker_solver`): the eigenbasis of
    ``A_cl`` in real arithmetic, changes of variables on partially symmetric storage, refined
    against the exact ``L``. Memory proportional to ``N_k``; what ``auto`` uses above
    ``LU_LIMIT`` unknowns, falling back, when the eigenbasis is too ill-conditioned, to the
    matrix-free Schur-form sweep of :func:`synth.kronecker_solver.solve_schur_sweep` (also
    on unique monomials, slower: up to ``k (n - 1)`` operator applications).
"""

from __future__ import annotations

from functools import cache, lru_cache

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from synth import polynomials as poly
from synth.errors import SynthesisError

__all__ = ["apply_operator", "operator_matrix", "solve_operator"]

#: below this many unknowns the sparse LU of the monomial matrix is used
LU_LIMIT = 1500


def apply_operator(v: np.ndarray, A_cl: np.ndarray, k: int) -> np.ndarray:
    """``L v = Σ_i ∂_i v · (A_cl x)_i`` (matrix-free)."""
    n = A_cl.shape[0]
    return poly.dot(poly.gradient(v, n, k), k - 1, A_cl, 1, n)


@cache
def _raise_matrix(n: int, k: int) -> sp.csr_matrix:
    """``U`` with ``U @ vec(w)`` = ``Σ_j x_j w_j(x)`` for ``w (n, N_{k-1})`` (row-major vec)."""
    table = poly._product_table(n, 1, k - 1)  # (n, N_{k-1}) -> rank of x_j * monomial
    size = table.size
    return sp.csr_matrix(
        (np.ones(size), (table.ravel(), np.arange(size))), shape=(poly.count(n, k), size)
    )


def operator_matrix(A_cl: np.ndarray, k: int) -> sp.csr_matrix:
    """Sparse matrix of ``L`` on degree-``k`` coefficients: ``U (A_cl' ⊗ I) D``."""
    n = A_cl.shape[0]
    D = poly._gradient_matrix(n, k)
    mix = sp.kron(sp.csr_matrix(A_cl.T), sp.identity(poly.count(n, k - 1)), format="csr")
    return (_raise_matrix(n, k) @ mix @ D).tocsc()


def _sorted_flat_index(n: int, k: int) -> np.ndarray:
    ms = poly.multisets(n, k).astype(np.int64)
    return ms @ (n ** np.arange(k - 1, -1, -1, dtype=np.int64))


def _to_tensor(c: np.ndarray, n: int, k: int) -> np.ndarray:
    """A (non-symmetric) tensor representing ``c``: each monomial at its sorted position."""
    T = np.zeros(n**k, dtype=complex)
    T[_sorted_flat_index(n, k)] = c
    return T.reshape((n,) * k)


def _from_tensor(T: np.ndarray, n: int, k: int) -> np.ndarray:
    """Monomial coefficients of the polynomial a tensor represents (sum over orderings)."""
    flat = T.reshape(-1)
    return poly.from_kronecker(flat.real, n, k) + 1j * poly.from_kronecker(flat.imag, n, k)


def _transform_modes(T: np.ndarray, M: np.ndarray, k: int) -> np.ndarray:
    """``T'[j_1..j_k] = Σ T[i_1..i_k] Π M[i_l, j_l]``: the polynomial ``p(M y)``."""
    for _ in range(k):
        T = np.tensordot(T, M, axes=([0], [0]))
    return T


def _substitute(c: np.ndarray, M: np.ndarray, k: int) -> np.ndarray:
    """Coefficients of ``p(M y)`` for degree-``k`` ``p`` with coefficients ``c``."""
    n = M.shape[0]
    if k == 1:
        return M.T @ c
    return _from_tensor(_transform_modes(_to_tensor(c, n, k), M, k), n, k)


@lru_cache(maxsize=8)
def _weight_levels(n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Monomials ordered by weight ``Σ_l i_l`` and the start of each weight level."""
    weight = poly.multisets(n, k).astype(np.int64).sum(axis=1)
    order = np.argsort(weight, kind="stable")
    starts = np.searchsorted(weight[order], np.arange(k * (n - 1) + 2))
    return order, starts


def _schur_solve(b: np.ndarray, A_cl: np.ndarray, k: int) -> np.ndarray:
    """``L v = b`` through the complex Schur form ``A_cl = Z T Z^H`` (unitary, triangular).

    With ``x = Z y`` the operator becomes ``w ↦ ∇w · T y``; ``T`` upper triangular maps
    ``y^α`` to ``(α·λ) y^α`` plus monomials of strictly larger weight ``Σ_l i_l``, so the
    system is triangular when ordered by weight and is solved level by level.
    """
    n = A_cl.shape[0]
    T, Z = la.schur(A_cl, output="complex")
    rhs = _substitute(b.astype(complex), Z, k)
    M = operator_matrix(T, k)  # complex, lower triangular in weight order
    order, starts = _weight_levels(n, k)
    M = M[order][:, order].tocsc()
    diag = M.diagonal()
    rhs = rhs[order]
    w = np.zeros_like(rhs)
    for lo, hi in zip(starts[:-1], starts[1:], strict=True):
        if lo == hi:
            continue
        w[lo:hi] = rhs[lo:hi] / diag[lo:hi]
        block = M[:, lo:hi]
        rhs[hi:] -= (block @ w[lo:hi])[hi:]
    solution = np.empty_like(w)
    solution[order] = w
    return _substitute(solution, Z.conj().T, k).real


#: Solvers of :func:`solve_operator`.
SOLVERS = ("auto", "lu", "schur", "modal")


def solve_operator(
    b: np.ndarray, A_cl: np.ndarray, k: int, method: str = "auto", split=None
) -> np.ndarray:
    """Solve ``L v = b`` for homogeneous ``v`` of degree ``k``.

    ``method``: ``"lu"``, ``"schur"``, ``"modal"`` or ``"auto"`` (``lu`` up to ``LU_LIMIT``
    unknowns, else ``modal``, else the Schur-form sweep if the modal solve is refused).
    ``split``: ``A_cl`` as :class:`synth.kronecker_solver.SplitClosedLoop` (sparse plus low
    rank), used by the matrix-free solves' backward-error checks.
    """
    n = A_cl.shape[0]
    N = poly.count(n, k)
    b = np.asarray(b, dtype=float)
    if method == "auto" and N > LU_LIMIT:
        from synth.kronecker_solver import ModalSolveError, solve_modal, solve_schur_sweep

        try:
            return solve_modal(b, A_cl, k, split=split)
        except ModalSolveError:
            return solve_schur_sweep(b, A_cl, k, split=split)
    if method == "auto":
        method = "lu"
    if method == "modal":
        from synth.kronecker_solver import solve_modal

        return solve_modal(b, A_cl, k, split=split)
    if method == "lu":
        return spla.splu(operator_matrix(A_cl, k)).solve(b)
    if method != "schur":
        raise ValueError(f"unknown operator solver {method!r}")
    from synth.kronecker_solver import refine

    # Backward error: what rounding permits whatever the conditioning of L.
    best, best_v = refine(
        b, lambda rhs: _schur_solve(rhs, A_cl, k), lambda v: apply_operator(v, A_cl, k), A_cl, k, 8
    )
    if best > 1e-11:
        raise SynthesisError(
            f"degree-{k} operator solve did not converge (backward error {best:.1e}); "
            "the closed loop may be close to defective"
        )
    return best_v
