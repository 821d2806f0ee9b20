"""Large-n kernels on unique monomials against the small-n reference implementations."""

import numpy as np
import pytest
import scipy.sparse as sps

from synth import hjb_operator
from synth import kronecker_solver as ks
from synth import polynomials as poly


@pytest.mark.parametrize("n, d", [(1, 3), (3, 0), (4, 2), (1, 2), (23, 2), (6, 3), (5, 4)])
def test_raise_table_equals_sorted_product_ranks(n, d):
    expected = poly._product_table(n, 1, d).reshape(n, -1)
    np.testing.assert_array_equal(poly.raise_table(n, d), expected)


@pytest.mark.parametrize("n, k", [(2, 3), (4, 3), (5, 4), (3, 6)])
def test_substitution_equals_full_tensor_mode_products(n, k):
    rng = np.random.default_rng(n + k)
    c = rng.standard_normal(poly.count(n, k))
    M = rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))
    expected = hjb_operator._substitute(c.astype(complex), M, k)
    got = ks.substitute(c, M, k)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13 * np.abs(expected).max())
    # and at points: p(M y) evaluated directly
    y = rng.standard_normal((3, n))
    direct = poly.evaluate({k: c}, (M @ y.T).T)
    np.testing.assert_allclose(poly.evaluate({k: got}, y), direct, rtol=1e-12)


def test_matrix_free_operator_and_products_match_the_reference():
    n, k = 5, 4
    rng = np.random.default_rng(0)
    v = rng.standard_normal(poly.count(n, k))
    A = rng.standard_normal((n, n))
    np.testing.assert_allclose(
        ks.apply(v, A, k), hjb_operator.apply_operator(v, A, k), rtol=0, atol=1e-12
    )
    D = poly._gradient_matrix(n, k)  # built from the exponent table, independently
    np.testing.assert_array_equal(poly.gradient(v, n, k), (D @ v).reshape(n, -1))
    P = rng.standard_normal((n, poly.count(n, 2)))
    Q = sps.random(n, poly.count(n, 3), density=0.2, random_state=1, format="csr")
    np.testing.assert_allclose(
        ks.sum_products(P, 2, Q, 3, n), poly.dot(P, 2, Q.toarray(), 3, n), rtol=0, atol=1e-12
    )


@pytest.mark.parametrize("spectrum", ["complex", "real"])
def test_modal_solve_inverts_the_operator(spectrum):
    n, k = 6, 4
    rng = np.random.default_rng(7)
    S = rng.standard_normal((n, n))
    if spectrum == "complex":
        A = S - S.T - np.eye(n)
    else:
        A = -np.diag(rng.uniform(1.0, 3.0, n)) + 0.3 * np.triu(S, 1)
    assert np.any(np.linalg.eigvals(A).imag != 0.0) == (spectrum == "complex")
    b = rng.standard_normal(poly.count(n, k))
    v = ks.solve_modal(b, A, k)
    np.testing.assert_allclose(v, hjb_operator.solve_operator(b, A, k, "lu"), rtol=0, atol=1e-12)


def test_modal_solve_refuses_a_defective_closed_loop():
    A = -np.eye(3) + np.diag([1.0, 1.0], 1)  # one Jordan block
    with pytest.raises(ks.ModalSolveError):
        ks.solve_modal(np.ones(poly.count(3, 4)), A, 4)
    # the Schur-form solver (the fallback of "auto" for small n^k) handles it
    b = np.random.default_rng(0).standard_normal(poly.count(3, 4))
    v = hjb_operator.solve_operator(b, A, 4, "schur")
    np.testing.assert_allclose(hjb_operator.apply_operator(v, A, 4), b, atol=1e-10)


def test_schur_sweep_solves_a_near_defective_closed_loop_that_the_modal_solve_refuses():
    n, k = 5, 4
    A = -np.eye(n) + np.diag(np.ones(n - 1), 1) + 1e-9 * np.diag(np.arange(n))  # near Jordan
    rng = np.random.default_rng(2)
    A += 0.1 * np.triu(rng.standard_normal((n, n)), 2)
    b = rng.standard_normal(poly.count(n, k))
    with pytest.raises(ks.ModalSolveError):
        ks.solve_modal(b, A, k)
    v = ks.solve_schur_sweep(b, A, k)
    np.testing.assert_allclose(v, hjb_operator.solve_operator(b, A, k, "lu"), rtol=1e-9)
    np.testing.assert_allclose(hjb_operator.apply_operator(v, A, k), b, atol=1e-12)


def test_modal_solve_takes_one_pass_when_its_backward_error_is_at_the_rounding_level(monkeypatch):
    """A perfectly conditioned eigenbasis (a diffusion-like closed loop): the first pass is already at rounding level, so the
    refinement (as costly as the solve) is skipped, and the result is still the LU one."""
    n, k = 12, 3
    rng = np.random.default_rng(3)
    S = rng.standard_normal((n, n))
    A = -(S @ S.T / n + np.eye(n))  # symmetric: orthogonal eigenvectors, cond(V) = 1
    passes = []
    real = ks._modal_pass
    monkeypatch.setattr(ks, "_modal_pass", lambda *a: passes.append(1) or real(*a))
    b = rng.standard_normal(poly.count(n, k))
    v = ks.solve_modal(b, A, k)
    assert passes == [1]
    norm_L = k * np.abs(A).sum(axis=1).max()
    backward = np.abs(b - ks.apply(v, A, k)).max() / (norm_L * np.abs(v).max() + np.abs(b).max())
    assert backward <= ks.rounding_level(n, k)
    np.testing.assert_allclose(v, hjb_operator.solve_operator(b, A, k, "lu"), rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 7, 23])
@pytest.mark.parametrize("kind", ["real", "complex"])
def test_cubic_substitution_equals_the_mode_by_mode_one_and_the_full_tensor_reference(n, kind):
    """The k = 3 fast path (large products) against the general mode-by-mode gathers and
    against the dense n^3 mode products of the small-n solver (one middle index a group, the
    rows first below n / 2 and the columns first above). Each coefficient within what
    rounding permits both: three length-n sums (``3n`` roundings) and the multinomial
    scalings, relative to ``Σ |T| |M| |M| |M|``, the same change of variables of ``|c|`` by
    ``|M|``."""
    rng = np.random.default_rng(n)
    c = rng.standard_normal(poly.count(n, 3))
    M = rng.standard_normal((n, n))
    if kind == "complex":
        M = M + 1j * rng.standard_normal((n, n))
    got = ks._substitute_cubic(c, M)
    slow = ks._substitute_modes(c, M, 3)
    full = hjb_operator._substitute(c.astype(complex), M, 3)
    bound = 2 * (3 * n + 8) * np.finfo(float).eps * ks._substitute_modes(abs(c), abs(M), 3)
    assert np.all(np.abs(got - slow) <= bound)
    assert np.all(np.abs(got - full) <= bound)
    assert np.iscomplexobj(got) == (kind == "complex")


def test_cubic_substitution_in_groups_of_middle_indices_is_the_same_polynomial(monkeypatch):
    monkeypatch.setattr(ks, "GROUP_SHARE", 1)  # groups as wide as the indices below/above
    monkeypatch.setattr(ks, "CHUNK_ELEMENTS", 4 * 30**2)  # but at most 4 middle indices
    groups = ks._middle_groups(30)
    assert [b for b0, b1 in groups for b in range(b0, b1)] == list(range(30))
    assert max(b1 - b0 for b0, b1 in groups) == 4
    rng = np.random.default_rng(5)
    c, M = rng.standard_normal(poly.count(30, 3)), rng.standard_normal((30, 30))
    y = rng.standard_normal((4, 30))
    direct = poly.evaluate({3: c}, (M @ y.T).T)  # p(M y) at points
    np.testing.assert_allclose(poly.evaluate({3: ks._substitute_cubic(c, M)}, y), direct, 1e-12)


def _stencil(n: int, diagonal: float) -> sps.csr_matrix:
    return sps.diags(
        [np.ones(n - 1), diagonal * np.ones(n), np.ones(n - 1)], [-1, 0, 1], format="csr"
    )


def test_the_closed_loop_is_split_only_when_its_sparse_part_is_sparse_enough():
    rng = np.random.default_rng(0)
    B, K = rng.standard_normal((64, 2)), rng.standard_normal((2, 64))
    assert ks.SplitClosedLoop.of(_stencil(64, -2.0), B, K) is not None  # 446 of 4096 entries
    assert ks.SplitClosedLoop.of(_stencil(9, -2.0), B[:9], K[:, :9]) is None  # 61 of 81
    assert ks.SplitClosedLoop.of(rng.standard_normal((64, 64)), B, K) is None


@pytest.mark.parametrize("k", [3, 4])
def test_split_closed_loop_applies_the_same_operator_as_the_dense_one(k, monkeypatch):
    """``(A + B K)' ∇v`` as ``A' ∇v + K' (B' ∇v)`` with a sparse stencil ``A``: the same ``L v``
    as the dense product and as the operator matrix of the small-n solver."""
    monkeypatch.setattr(ks, "SPLIT_DENSITY", 1.0)  # split at this small n too
    n, m = 9, 2
    rng = np.random.default_rng(k)
    A = _stencil(n, -2.0)
    B, K = rng.standard_normal((n, m)), rng.standard_normal((m, n))
    split = ks.SplitClosedLoop.of(A, B, K)
    A_cl = A.toarray() + B @ K
    v = rng.standard_normal(poly.count(n, k))
    expected = hjb_operator.apply_operator(v, A_cl, k)
    got = ks.apply(v, A_cl, k, split)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_modal_solve_checked_through_the_split_catches_a_wrong_solve(monkeypatch):
    """The backward error through the split is the operator's own: the modal solve with it
    equals the LU solve, and a modal pass for the wrong closed loop is refused."""
    monkeypatch.setattr(ks, "SPLIT_DENSITY", 1.0)
    n, m, k = 10, 2, 3
    rng = np.random.default_rng(5)
    A = _stencil(n, -3.0)
    B, K = rng.standard_normal((n, m)), -0.1 * rng.standard_normal((m, n))
    A_cl = A.toarray() + B @ K
    split = ks.SplitClosedLoop.of(A, B, K)
    b = rng.standard_normal(poly.count(n, k))
    v = ks.solve_modal(b, A_cl, k, split=split)
    np.testing.assert_allclose(v, hjb_operator.solve_operator(b, A_cl, k, "lu"), rtol=0, atol=1e-12)
    wrong = ks._modal_factors((3.0 * A_cl).tobytes(), n)  # each pass solves 3 L w = r
    monkeypatch.setattr(ks, "_modal_factors", lambda key, n: wrong)
    with pytest.raises(ks.ModalSolveError):
        ks.solve_modal(b, A_cl, k, split=split)
