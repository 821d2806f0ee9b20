"""The monomial basis: ranking, products, derivatives and Kronecker form against direct evaluation."""

import math

import numpy as np
import pytest

from synth import polynomials as poly


@pytest.mark.parametrize("n,k", [(1, 4), (3, 3), (5, 4), (8, 2)])
def test_rank_of_each_exponent_row_is_its_position(n, k):
    exps = poly.exponents(n, k)
    assert exps.shape == (math.comb(n + k - 1, k), n)
    assert (exps.sum(axis=1) == k).all()
    assert len({tuple(r) for r in exps.tolist()}) == exps.shape[0]
    assert (poly.rank_exponents(exps) == np.arange(exps.shape[0])).all()


def test_basis_of_fewer_variables_is_a_prefix():
    for k in range(5):
        small = poly.exponents(3, k)
        big = poly.exponents(5, k)
        assert (big[: small.shape[0], :3] == small).all()
        assert (big[: small.shape[0], 3:] == 0).all()


def test_product_matches_pointwise_product():
    rng = np.random.default_rng(1)
    n = 4
    X = rng.standard_normal((7, n))
    for a, b in [(1, 1), (2, 3), (0, 2), (3, 1)]:
        p = rng.standard_normal(poly.count(n, a))
        q = rng.standard_normal(poly.count(n, b))
        lhs = poly.evaluate({a + b: poly.multiply(p, a, q, b, n)}, X)
        rhs = poly.evaluate({a: p}, X) * poly.evaluate({b: q}, X)
        np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-12)


def test_dot_is_sum_of_products():
    rng = np.random.default_rng(2)
    n = 3
    P = rng.standard_normal((5, poly.count(n, 2)))
    Qm = rng.standard_normal((5, poly.count(n, 1)))
    X = rng.standard_normal((6, n))
    lhs = poly.evaluate({3: poly.dot(P, 2, Qm, 1, n)}, X)
    rhs = sum(poly.evaluate({2: P[i]}, X) * poly.evaluate({1: Qm[i]}, X) for i in range(5))
    np.testing.assert_allclose(lhs, rhs, rtol=1e-12)


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(3)
    n, k = 4, 4
    c = rng.standard_normal(poly.count(n, k))
    X = rng.standard_normal((5, n))
    grad = poly.evaluate_gradient({k: c}, X, n)
    h = 1e-6
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        num = (poly.evaluate({k: c}, X + e) - poly.evaluate({k: c}, X - e)) / (2 * h)
        np.testing.assert_allclose(grad[:, i], num, rtol=1e-7, atol=1e-7)


def test_kronecker_form_evaluates_to_the_same_polynomial():
    rng = np.random.default_rng(4)
    n, k = 3, 3
    c = rng.standard_normal(poly.count(n, k))
    t = poly.to_kronecker(c, n, k)
    x = rng.standard_normal(n)
    assert np.isclose(t @ np.kron(np.kron(x, x), x), poly.evaluate({k: c}, x[None])[0], rtol=1e-12)
    T = t.reshape(n, n, n)
    assert np.allclose(T, T.transpose(1, 0, 2)) and np.allclose(T, T.transpose(2, 1, 0))
    np.testing.assert_allclose(poly.from_kronecker(t, n, k), c, rtol=1e-13)


def test_format_polynomial_reads_like_the_law():
    text = poly.format_polynomial(
        {1: np.array([1.0, -2.0]), 3: np.array([0, 0, 0.5, 0])}, ["a", "b"]
    )
    assert text == "1*a - 2*b + 0.5*a*b^2"


@pytest.mark.parametrize("n,k", [(1, 3), (4, 3), (6, 4)])
def test_exponent_rows_of_given_ranks_are_those_rows_of_the_full_table(n, k):
    ranks = np.random.default_rng(k).choice(poly.count(n, k), size=5)
    np.testing.assert_array_equal(poly.exponent_rows(n, k, ranks), poly.exponents(n, k)[ranks])
    assert poly.exponent_rows(n, k, []).shape == (0, n)


def test_gradient_of_exact_coefficients_is_exact():
    from fractions import Fraction

    n, k = 3, 3
    c = np.array([Fraction(i + 1, 7) for i in range(poly.count(n, k))], dtype=object)
    g = poly.gradient(c, n, k)
    dense = poly.gradient(np.array([float(v) for v in c]), n, k)
    assert g.dtype == object and all(isinstance(v, Fraction) for v in g.ravel())
    np.testing.assert_allclose(np.array(g, dtype=float), dense, rtol=1e-15)


def test_large_basis_paths_never_build_the_dense_exponent_table(monkeypatch):
    """coefficients(), the gradient, the C plan and printing work from the nonzero ranks:
    the N_k x n exponent table (12 GB at n = 128, k = 4) is never formed."""
    from synth import Plant, synthesize
    from synth.emit.base import monomial_plan

    n = 5
    A = -np.eye(n) + np.diag(np.ones(n - 1), 1)
    F2 = np.zeros((n, n * n))
    F2[0, 1 * n + 2] = 0.5
    ctrl = synthesize(
        Plant.from_polynomial(drift=[A, F2], input_map=[np.eye(n)[:, :2]]), np.eye(n), np.eye(2), 3
    )
    monkeypatch.setattr(poly, "exponents", lambda *a: pytest.fail("dense exponent table"))
    coefficients = ctrl.coefficients()
    assert coefficients["value"] and all(len(e) == n for e in coefficients["value"])
    assert poly.gradient(ctrl.value_terms[4], n, 4).shape == (n, poly.count(n, 3))
    assert monomial_plan(n, {3: [0, 7]})[-1].degree == 3
    assert poly.format_polynomial({2: ctrl.value_terms[2]}, list("abcde")) != "0"


@pytest.mark.parametrize("n,k", [(1, 3), (4, 0), (5, 1), (6, 3), (3, 5)])
def test_index_sums_and_products_follow_the_exponent_rows(n, k):
    rng = np.random.default_rng(n + k)
    lam = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    s = rng.uniform(0.5, 2.0, n)
    exps = poly.exponents(n, k)  # the dense exponent table: an independent derivation
    np.testing.assert_allclose(poly.index_sums(lam, k), exps @ lam, rtol=0, atol=1e-14)
    np.testing.assert_allclose(poly.index_products(s, k), np.prod(s**exps, axis=1), rtol=1e-14)


def _assert_same_bits(got: np.ndarray, expected: np.ndarray) -> None:
    """The same numbers to the bit (so ``-0.0`` is not ``0.0``)."""
    assert got.shape == expected.shape and got.dtype == expected.dtype
    assert got.tobytes() == expected.tobytes()


def _gather(values: np.ndarray, n: int) -> np.ndarray:
    """The raise-table gather of the cubic gradient; complex part by part."""
    if values.dtype.kind != "c":
        return poly._gradient_gather(values, n, 3)
    out = np.empty(values.shape[:-1] + (n, poly.count(n, 2)), dtype=complex)
    out.real, out.imag = _gather(values.real, n), _gather(values.imag, n)
    return out


def _awkward(rng, shape) -> np.ndarray:
    """Random numbers of very different sizes (the order of a sum shows), signed zeros and a
    few near the overflow limit (``5e307``: 3x is finite, 4x is not; ``1.7e308``: x is
    finite, 2x is not)."""
    out = rng.standard_normal(shape) * rng.choice([1.0, 1e-16, 1e16], size=shape)
    out[rng.random(shape) < 0.1] = -0.0
    big = rng.random(shape) < 0.02
    out[big] = rng.choice([5e307, -1.7e308], size=int(big.sum()))
    return out


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("n", [1, 2, 3, 8, 23])
def test_cubic_gradient_and_quadratic_raise_by_runs_are_the_gather_and_scatter_to_the_bit(n):
    """The colex-run paths against the raise-table gather and scatter (the table itself is
    checked against sorted product ranks in test_kronecker_solver): the same bytes, signed
    zeros and overflow included, real and complex, with leading axes and in column ranges."""
    rng = np.random.default_rng(n)
    N2, N3 = poly.count(n, 2), poly.count(n, 3)
    c = _awkward(rng, N3)
    b = np.arange(n)
    c[b + b * (b + 1) // 2 + b * (b + 1) * (b + 2) // 6] = 5e307  # x_b³: ∂_b is 3 · 5e307
    for values in (c, _awkward(rng, (2, N3)), c + 1j * _awkward(rng, N3)):
        parts = [values] if values.dtype.kind == "f" else [values.real, values.imag]
        for part in parts:  # complex goes part by part through the real kernel
            _assert_same_bits(poly._cubic_gradient_runs(part, n, 0, n), _gather(part, n))
        for b0, b1 in [(0, n), (0, (n + 1) // 2), (n // 3, n), (n // 2, n // 2 + 1)]:
            if b0 < b1 <= n:
                cols = slice(b0 * (b0 + 1) // 2, b1 * (b1 + 1) // 2)
                for part in parts:
                    got = poly._cubic_gradient_runs(part, n, b0, b1)
                    _assert_same_bits(got, _gather(part, n)[..., cols])
                got = poly.cubic_gradient_columns(values, n, b0, b1)
                _assert_same_bits(got, _gather(values, n)[..., cols])
    H = _awkward(rng, (n, N2))
    for weights in (H, H + 1j * _awkward(rng, H.shape)):
        scatter = poly.scatter_add(poly.raise_table(n, 2), weights, N3)
        _assert_same_bits(poly._raise_quadratic_runs(weights, n), scatter)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("n", [poly.RUNS_FROM - 1, poly.RUNS_FROM])
def test_gradient_and_raise_sum_give_the_table_paths_bits_on_both_sides_of_the_threshold(n):
    """What the callers get (:func:`poly.gradient`, :func:`poly.raise_sum`) just below and at
    ``RUNS_FROM``, where they switch paths: the gather's and the scatter's bytes."""
    rng = np.random.default_rng(n)
    c = _awkward(rng, poly.count(n, 3))
    _assert_same_bits(poly.gradient(c, n, 3), _gather(c, n))
    H = _awkward(rng, (n, poly.count(n, 2)))
    expected = poly.scatter_add(poly.raise_table(n, 2), H, poly.count(n, 3))
    _assert_same_bits(poly.raise_sum(H, n, 2), expected)


def test_the_run_paths_are_taken_from_their_thresholds_on(monkeypatch):
    """:func:`poly.gradient` and :func:`poly.raise_sum` switch at the measured thresholds."""
    taken = []
    for name in ("_gradient_gather", "_cubic_gradient_runs", "_raise_quadratic_runs"):
        real = getattr(poly, name)
        monkeypatch.setattr(
            poly, name, lambda *a, name=name, real=real: taken.append(name) or real(*a)
        )
    for n in (poly.RUNS_FROM - 1, poly.RUNS_FROM):
        taken.clear()
        poly.gradient(np.zeros(poly.count(n, 3)), n, 3)
        assert taken == ["_gradient_gather" if n < poly.RUNS_FROM else "_cubic_gradient_runs"]
    for n in (poly.RUNS_FROM - 1, poly.RUNS_FROM):
        taken.clear()
        poly.raise_sum(np.zeros((n, poly.count(n, 2))), n, 2)
        assert taken == ([] if n < poly.RUNS_FROM else ["_raise_quadratic_runs"])
    taken.clear()
    exact = np.zeros(poly.count(poly.RUNS_FROM, 3), dtype=object)
    poly.gradient(exact, poly.RUNS_FROM, 3)  # exact numbers: always the gather
    assert taken == ["_gradient_gather"]
