"""Plants given by their polynomial coefficients, ``xdot = f(x) + g(x) u``, without sympy.

Kronecker form (the convention of QQR and PPR, so that their example systems port directly):

    f(x) = A x + F_2 (x ⊗ x) + F_3 (x ⊗ x ⊗ x) + ...
    g(x) u = B u + G_1 (x ⊗ u) + G_2 (x ⊗ x ⊗ u) + ...

``F_k`` is ``n × n^k``: ``F_k[i, j_1 n^(k-1) + ... + j_k]`` multiplies ``x_{j_1} ⋯ x_{j_k}`` in
``f_i`` (any placement over the orderings of a monomial; they are summed). ``G_k`` is
``n × (n^k m)`` with column ``(j_1 n^(k-1) + ... + j_k) m + l`` multiplying
``x_{j_1} ⋯ x_{j_k} u_l`` (the input index fastest, ``G_k (x^{⊗k} ⊗ I_m)`` in PPR's notation).
Dense numpy arrays and scipy.sparse matrices are accepted and kept sparse.

The coefficients are converted once into the project's monomial basis
(:mod:`synth.polynomials`) and stored as CSR matrices: ``drift[k]`` is ``(n, N_k)``,
``input_map[k]`` a tuple of ``m`` matrices ``(n, N_k)`` (column ``l`` of ``g``; ``k = 0`` is
``B``). The monomial dictionaries are accepted too: ``drift={k: (n, N_k)}`` and
``input_map={k: (n, m, N_k)}`` (``k = 0``: ``(n, m)``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from synth import polynomials as poly
from synth.plant import Plant, PlantError

__all__ = [
    "PolynomialPlant",
    "TaylorData",
    "evaluate_input_map",
    "evaluate_rhs",
    "from_polynomial",
]


@dataclass(frozen=True)
class TaylorData:
    """The Taylor terms of a control-affine polynomial plant in the monomial basis."""

    n: int
    m: int
    drift: dict  # {k >= 1: csr (n, N_k)}
    input_map: dict  # {k >= 0: tuple of m csr (n, N_k)}

    @property
    def A(self) -> np.ndarray:
        return self.drift[1].toarray() if 1 in self.drift else np.zeros((self.n, self.n))

    @property
    def B(self) -> np.ndarray:
        return np.column_stack([g.toarray()[:, 0] for g in self.input_map[0]])

    @property
    def degree(self) -> int:
        return max(list(self.drift) + [k + 1 for k in self.input_map])

    def joint_terms(self, degree: int) -> dict:
        """Dense joint Taylor terms ``{k: (n, N_k(n + m))}``, ``k = 0..degree``, in the basis of
        ``(x, u)`` that :func:`synth.taylor.taylor_terms` uses: what the exact path
        (:mod:`synth.exact`) takes. Dense in ``N_k(n + m)``: for small plants only."""
        n, m = self.n, self.m
        nv = n + m
        out = {k: np.zeros((n, poly.count(nv, k))) for k in range(degree + 1)}

        def place(block, k: int, extra: np.ndarray) -> None:
            if k + int(extra.sum()) > degree:
                return
            coo = sp.coo_matrix(block)
            exps = poly.exponent_rows(n, k, coo.col)
            joint = np.hstack([exps, np.broadcast_to(extra, (exps.shape[0], m))])
            ranks = poly.rank_exponents(joint) if joint.shape[0] else joint[:, 0]
            np.add.at(out[k + int(extra.sum())], (coo.row, ranks), coo.data)

        for k, block in self.drift.items():
            place(block, k, np.zeros(m, dtype=np.int64))
        for k, columns in self.input_map.items():
            for l, block in enumerate(columns):
                place(block, k, np.eye(m, dtype=np.int64)[l])
        return out


class PolynomialPlant(Plant):
    """A :class:`synth.plant.Plant` that carries its Taylor data (``taylor``) instead of a
    sympy right-hand side (``rhs`` is None; the states and inputs are their names)."""

    def __init__(self, taylor: TaylorData, name: str, state_names, input_names):
        object.__setattr__(self, "states", tuple(state_names))
        object.__setattr__(self, "inputs", tuple(input_names))
        object.__setattr__(self, "rhs", None)
        object.__setattr__(self, "parameters", {})
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "units", {})
        object.__setattr__(self, "contacts", ())
        object.__setattr__(self, "full_rhs", None)
        object.__setattr__(self, "failure", None)
        object.__setattr__(self, "initial_state", None)
        object.__setattr__(self, "typical", {})
        object.__setattr__(self, "taylor", taylor)

    def _no_sympy(self):
        return PlantError(
            f"plant {self.name} is given by polynomial coefficients and has no sympy "
            "right-hand side (use synth.polynomial_plant.evaluate_rhs and its .taylor data)"
        )

    def numeric_rhs(self, overrides=None):
        raise self._no_sympy()

    def taylor_terms(self, degree, values=None):
        raise self._no_sympy()

    def __repr__(self) -> str:
        return f"PolynomialPlant(name={self.name!r}, n={self.n}, m={self.m})"


def _kronecker_to_monomials(M, n: int, k: int, m: int, what: str) -> list[sp.csr_matrix]:
    """Kronecker-form term (``n × n^k m``) → ``m`` monomial-basis matrices ``(n, N_k)``."""
    width = n**k * m
    shape = M.shape if hasattr(M, "shape") else np.shape(M)
    if len(shape) != 2 or tuple(shape) != (n, width):
        got = "x".join(str(s) for s in shape)
        raise PlantError(
            f"{what} must be {n}x{width} (n x n^{k}" + ("·m" if m > 1 else "") + f"), got {got}"
        )
    coo = sp.coo_matrix(M) if sp.issparse(M) else sp.coo_matrix(np.asarray(M, dtype=float))
    data = np.asarray(coo.data, dtype=float)
    if not np.all(np.isfinite(data)):
        raise PlantError(f"{what} has non-finite coefficients")
    col = coo.col.astype(np.int64)
    inp, flat = col % m, col // m
    digits = np.empty((flat.size, k), dtype=np.int64)
    for j in range(k - 1, -1, -1):
        flat, digits[:, j] = np.divmod(flat, n)
    ranks = poly.rank_multisets(np.sort(digits, axis=1), n) if k else np.zeros(col.size, int)
    N = poly.count(n, k)
    out = []
    for l in range(m):
        sel = inp == l
        mat = sp.csr_matrix((data[sel], (coo.row[sel], ranks[sel])), shape=(n, N))
        mat.sum_duplicates()
        mat.eliminate_zeros()
        out.append(mat)
    return out


def _monomial_term(M, n: int, k: int, m: int | None, what: str) -> list[sp.csr_matrix]:
    """Monomial-basis term: ``(n, N_k)`` (drift) or ``(n, m, N_k)`` / ``(n, m)`` at k = 0."""
    N = poly.count(n, k)
    if m is None:
        expected = (n, N)
        arr = M if sp.issparse(M) else np.asarray(M, dtype=float)
        if tuple(arr.shape) != expected:
            raise PlantError(f"{what} must be {n}x{N} (n x N_{k}), got {arr.shape}")
        mats = [sp.csr_matrix(arr, dtype=float)]
    else:
        arr = np.asarray(M, dtype=float)
        if k == 0 and arr.shape == (n, m):
            arr = arr[:, :, None]
        if arr.shape != (n, m, N):
            raise PlantError(f"{what} must have shape {(n, m, N)} (n, m, N_{k}), got {arr.shape}")
        mats = [sp.csr_matrix(arr[:, l, :]) for l in range(m)]
    for mat in mats:
        if not np.all(np.isfinite(mat.data)):
            raise PlantError(f"{what} has non-finite coefficients")
        mat.eliminate_zeros()
    return mats


def _terms(spec, first: int, what: str) -> dict:
    """``{degree: term}`` from a list (entry ``i`` is degree ``first + i``) or a mapping."""
    if isinstance(spec, Mapping):
        out = {}
        for key, value in spec.items():
            if not isinstance(key, (int, np.integer)) or isinstance(key, bool) or key < first:
                raise PlantError(f"{what} keys must be integer degrees >= {first}, got {key!r}")
            out[int(key)] = value
        return out, True
    if isinstance(spec, (str, bytes)) or not isinstance(spec, Sequence):
        raise PlantError(f"{what} must be a list of Kronecker-form matrices or a dict of degrees")
    return {first + i: value for i, value in enumerate(spec) if value is not None}, False


def from_polynomial(
    drift,
    input_map,
    name: str | None = None,
    state_names: Sequence[str] | None = None,
    input_names: Sequence[str] | None = None,
) -> PolynomialPlant:
    """Plant ``xdot = f(x) + g(x) u`` from its polynomial coefficients (module docstring).

    Parameters
    ----------
    drift : list ``[A, F_2, F_3, ...]`` or dict ``{k: (n, N_k)}``
        ``A`` is ``n × n`` (its shape sets ``n``); ``F_k`` is ``n × n^k``.
    input_map : list ``[B, G_1, G_2, ...]`` or dict ``{k: (n, m, N_k)}``
        ``B`` is ``n × m`` (its shape sets ``m``); ``G_k`` is ``n × n^k m``.
    name, state_names, input_names : optional
        Defaults ``"polynomial_n<n>_m<m>"``, ``x1..xn``, ``u1..um``.

    Raises
    ------
    PlantError
        Wrong shapes (non-square ``A``, ``F_k`` or ``G_k`` not matching ``n``, ``m``),
        non-finite coefficients, names of the wrong length.
    """
    drift_terms, drift_dict = _terms(drift, 1, "drift")
    input_terms, input_dict = _terms(input_map, 0, "input_map")
    if 0 in input_terms and np.ndim(input_terms[0]) == 1:
        input_terms[0] = np.asarray(input_terms[0], dtype=float)[:, None]
    if 1 not in drift_terms:
        raise PlantError("drift needs its linear term A (n x n)")
    if 0 not in input_terms:
        raise PlantError("input_map needs its constant term B (n x m)")
    A_shape = np.shape(drift_terms[1]) if not sp.issparse(drift_terms[1]) else drift_terms[1].shape
    if len(A_shape) != 2 or A_shape[0] != A_shape[1] or A_shape[0] == 0:
        raise PlantError(f"A must be a square n x n matrix, got shape {A_shape}")
    n = A_shape[0]
    B_shape = input_terms[0].shape if sp.issparse(input_terms[0]) else np.shape(input_terms[0])
    if len(B_shape) < 2 or B_shape[0] != n or B_shape[1] == 0:
        raise PlantError(f"B must be {n} x m with m >= 1, got shape {B_shape}")
    m = B_shape[1]
    drift_mono = {}
    for k, term in sorted(drift_terms.items()):
        what = f"drift term of degree {k}"
        mats = (
            _monomial_term(term, n, k, None, what)
            if drift_dict
            else _kronecker_to_monomials(term, n, k, 1, what)
        )
        if mats[0].nnz or k == 1:
            drift_mono[k] = mats[0]
    input_mono = {}
    for k, term in sorted(input_terms.items()):
        what = f"input-map term of degree {k}"
        mats = (
            _monomial_term(term, n, k, m, what)
            if input_dict
            else _kronecker_to_monomials(term, n, k, m, what)
        )
        if any(mat.nnz for mat in mats) or k == 0:
            input_mono[k] = tuple(mats)
    states = tuple(state_names) if state_names is not None else tuple(f"x{i + 1}" for i in range(n))
    inputs = tuple(input_names) if input_names is not None else tuple(f"u{j + 1}" for j in range(m))
    if len(states) != n:
        raise PlantError(f"{len(states)} state names for {n} states")
    if len(inputs) != m:
        raise PlantError(f"{len(inputs)} input names for {m} inputs")
    if len(set(states + inputs)) != n + m:
        raise PlantError("state and input names must be distinct")
    taylor = TaylorData(n=n, m=m, drift=drift_mono, input_map=input_mono)
    return PolynomialPlant(taylor, name or f"polynomial_n{n}_m{m}", states, inputs)


def evaluate_input_map(taylor: TaylorData, X) -> np.ndarray:
    """``g(x)`` at points ``X (N, n)`` → ``(N, n, m)``."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    cache: dict = {}
    out = np.zeros((X.shape[0], taylor.n, taylor.m))
    for k, cols in taylor.input_map.items():
        mono = poly.monomial_values(X, k, cache).T
        for l, G in enumerate(cols):
            out[:, :, l] += (G @ mono).T
    return out


def evaluate_rhs(taylor: TaylorData, X, U) -> np.ndarray:
    """``f(x) + g(x) u`` at points ``X (N, n)``, ``U (N, m)`` → ``(N, n)``."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    U = np.atleast_2d(np.asarray(U, dtype=float))
    cache: dict = {}
    out = np.zeros_like(X)
    for k, F in taylor.drift.items():
        out += (F @ poly.monomial_values(X, k, cache).T).T
    return out + np.einsum("nij,nj->ni", evaluate_input_map(taylor, X), U)
