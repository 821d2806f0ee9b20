"""Plants from polynomial coefficients (Plant.from_polynomial) and their sympy-free synthesis."""

import itertools

import numpy as np
import pytest
import scipy.sparse as sps
import sympy as sp

from synth import Plant, synthesize, verify
from synth import polynomials as poly
from synth.plant import PlantError
from synth.plants.burgers import burgers
from synth.polynomial_albrekht import hjb_residual
from synth.polynomial_plant import PolynomialPlant, evaluate_rhs
from synth.verify import residual_slope


def _random_kronecker_system(n, m, seed, drift_degree=3, input_degree=2, scale=0.3):
    rng = np.random.default_rng(seed)
    drift = [rng.standard_normal((n, n)) / np.sqrt(n)]
    drift += [scale * rng.standard_normal((n, n**k)) for k in range(2, drift_degree + 1)]
    inputs = [rng.standard_normal((n, m))]
    inputs += [scale * rng.standard_normal((n, n**k * m)) for k in range(1, input_degree + 1)]
    return drift, inputs


def _sympy_plant(drift, inputs, n, m):
    """The same system written out in sympy from the Kronecker definition, index by index."""
    xs = sp.symbols(f"x1:{n + 1}", real=True)
    us = sp.symbols(f"u1:{m + 1}", real=True)
    rows = [sp.Integer(0)] * n
    for k, F in enumerate(drift, start=1):
        for i in range(n):
            for idx in itertools.product(range(n), repeat=k):
                flat = sum(j * n ** (k - 1 - p) for p, j in enumerate(idx))
                rows[i] += sp.Float(F[i, flat], 17) * sp.Mul(*[xs[j] for j in idx])
    for k, G in enumerate(inputs):
        for i in range(n):
            for idx in itertools.product(range(n), repeat=k):
                flat = sum(j * n ** (k - 1 - p) for p, j in enumerate(idx))
                for l in range(m):
                    coef = sp.Float(G[i, flat * m + l], 17)
                    rows[i] += coef * sp.Mul(*[xs[j] for j in idx]) * us[l]
    return Plant(xs, us, sp.Matrix(rows), name="kronecker_sympy")


def _assert_series_close(a, b, rtol=1e-12):
    assert a.value_terms.keys() == b.value_terms.keys()
    for k in a.value_terms:
        scale = np.abs(b.value_terms[k]).max()
        np.testing.assert_allclose(a.value_terms[k], b.value_terms[k], rtol=0, atol=rtol * scale)
    for k in a.feedback_terms:
        scale = np.abs(b.feedback_terms[k]).max()
        np.testing.assert_allclose(
            a.feedback_terms[k], b.feedback_terms[k], rtol=0, atol=rtol * scale
        )


@pytest.mark.parametrize("solver", ["auto", "modal"])
def test_polynomial_path_matches_sympy_path_on_the_same_system(solver):
    n, m = 3, 2
    drift, inputs = _random_kronecker_system(n, m, seed=4)
    Q, R = np.diag([1.0, 2.0, 0.5]), np.array([[1.0, 0.2], [0.2, 0.7]])
    fast = synthesize(Plant.from_polynomial(drift, inputs), Q, R, 4, solver=solver)
    reference = synthesize(_sympy_plant(drift, inputs, n, m), Q, R, 4)
    _assert_series_close(fast, reference)
    assert fast.degree == 4 and set(fast.feedback_terms) == {1, 2, 3, 4}


def test_sparse_dense_and_monomial_inputs_give_the_same_plant():
    n, m = 3, 2
    drift, inputs = _random_kronecker_system(n, m, seed=5, input_degree=1)
    dense = Plant.from_polynomial(drift, inputs)
    sparse = Plant.from_polynomial(
        [sps.csr_matrix(F) for F in drift], [sps.coo_matrix(G) for G in inputs]
    )
    mono_drift = {k: dense.taylor.drift[k].toarray() for k in dense.taylor.drift}
    mono_inputs = {
        k: np.stack([G.toarray() for G in cols], axis=1)
        for k, cols in dense.taylor.input_map.items()
    }
    mono = Plant.from_polynomial(mono_drift, mono_inputs)
    X = np.random.default_rng(0).standard_normal((5, n))
    U = np.random.default_rng(1).standard_normal((5, m))
    expected = np.array(
        [
            sum(np.asarray(F) @ _kron_power(x, k) for k, F in enumerate(drift, start=1))
            + sum(G @ np.kron(_kron_power(x, k), u) for k, G in enumerate(inputs))
            for x, u in zip(X, U, strict=True)
        ]
    )
    for plant in (dense, sparse, mono):
        assert isinstance(plant, PolynomialPlant) and plant.n == n and plant.m == m
        np.testing.assert_allclose(evaluate_rhs(plant.taylor, X, U), expected, rtol=1e-13)


def _kron_power(x, k):
    out = np.ones(1)
    for _ in range(k):
        out = np.kron(out, x)
    return out


def test_non_symmetric_placement_is_summed():
    # x1*x2 written once at (1, 2) and once at (2, 1): f = 3 x1 x2 either way
    F2 = np.zeros((2, 4))
    F2[0, 0 * 2 + 1] = 1.0
    F2[0, 1 * 2 + 0] = 2.0
    plant = Plant.from_polynomial([-np.eye(2), F2], [np.eye(2)])
    rank = poly.rank_exponents(np.array([[1, 1]]))[0]
    assert plant.taylor.drift[2][0, rank] == 3.0


@pytest.mark.parametrize("sign", [-1, 1])
def test_scalar_cubic_from_coefficients_equals_the_closed_form(sign):
    x = sp.Symbol("x", positive=True)
    drift = x + sign * x**3
    dV = 2 * (drift + x * sp.sqrt((1 + sign * x**2) ** 2 + 1))  # see synth.plants.examples
    u_exact = sp.series(-dV / 2, x, 0, 8).removeO()
    plant = Plant.from_polynomial([[[1.0]], [[0.0]], [[float(sign)]]], [[[1.0]]])
    ctrl = synthesize(plant, [[1.0]], [[1.0]], 7)
    for k in range(1, 8):
        assert ctrl.feedback_terms[k][0, 0] == pytest.approx(float(u_exact.coeff(x, k)), abs=1e-12)


def test_burgers_solves_are_checked_through_the_split_closed_loop_with_the_same_result(
    monkeypatch,
):
    """At n = 64 the stencil is sparse enough: the modal solves' checks take ``A + B K``
    apart (kronecker_solver.SplitClosedLoop), and the controller is the one the dense check
    gives."""
    from synth import kronecker_solver as ks

    n = 64
    plant = burgers(n)
    Q, R = np.eye(n) / (n + 1), 0.1 * np.eye(2)
    used = []
    real = ks.SplitClosedLoop.transpose_times
    monkeypatch.setattr(
        ks.SplitClosedLoop, "transpose_times", lambda self, G: used.append(1) or real(self, G)
    )
    split = synthesize(plant, Q, R, 2)
    assert used
    monkeypatch.setattr(ks.SplitClosedLoop, "of", classmethod(lambda cls, A, B, K: None))
    dense = synthesize(plant, Q, R, 2)
    for k, c in dense.value_terms.items():
        np.testing.assert_allclose(split.value_terms[k], c, rtol=0, atol=1e-12 * np.abs(c).max())


def test_hjb_residual_vanishes_to_order_d_plus_2_at_n_64():
    n, d = 64, 2
    plant = burgers(n)
    ctrl = synthesize(plant, np.eye(n) / (n + 1), 0.1 * np.eye(2), d)
    direction = np.random.default_rng(3).standard_normal(n)
    scales = 0.3 * np.array([1.0, 1.19, 1.41, 1.68, 2.0])
    assert residual_slope(plant, ctrl, direction, scales).slope == pytest.approx(d + 2, abs=0.05)
    # the LQR alone (d = 1) is one order worse: the test tells the degrees apart
    lqr = residual_slope(plant, ctrl.truncated(1), direction, scales).slope
    assert lqr == pytest.approx(3, abs=0.05)
    # the double-precision residual from the coefficients is the 40-digit one of verify
    X = scales[:2, None] * direction / np.linalg.norm(direction)
    small = burgers(4)
    small_ctrl = synthesize(small, np.eye(4) / 5, 0.1 * np.eye(2), 3)
    xs = sp.symbols("z1:5")
    us = sp.symbols("u1:3")
    rhs = _sympy_rhs_from_taylor(small, xs, us)
    sym = Plant(xs, us, rhs, name="burgers_sympy")
    Y = X[:, :4]
    np.testing.assert_allclose(
        hjb_residual(small, small_ctrl, Y), verify.hjb_residual(sym, small_ctrl, Y), rtol=1e-9
    )


def _sympy_rhs_from_taylor(plant, xs, us):
    """``f(x) + g(x) u`` in sympy from the stored monomial coefficients (exponent table)."""
    data = plant.taylor
    rows = [sp.Integer(0)] * data.n
    for k, F in data.drift.items():
        exps = poly.exponents(data.n, k)
        coo = F.tocoo()
        for i, r, v in zip(coo.row, coo.col, coo.data, strict=True):
            rows[i] += sp.Float(v, 17) * sp.Mul(*[x**e for x, e in zip(xs, exps[r], strict=True)])
    for k, cols in data.input_map.items():
        exps = poly.exponents(data.n, k)
        for l, G in enumerate(cols):
            coo = G.tocoo()
            for i, r, v in zip(coo.row, coo.col, coo.data, strict=True):
                mono = sp.Mul(*[x**e for x, e in zip(xs, exps[r], strict=True)])
                rows[i] += sp.Float(v, 17) * mono * us[l]
    return sp.Matrix(rows)


@pytest.mark.parametrize(
    "drift, input_map, match",
    [
        ([np.ones((2, 3))], [np.ones((2, 1))], "A must be a square"),
        ([np.eye(2), np.ones((2, 3))], [np.ones((2, 1))], r"drift term of degree 2 must be 2x4"),
        ([np.eye(2)], [np.ones((3, 1))], "B must be 2 x m"),
        (
            [np.eye(2)],
            [np.ones((2, 1)), np.ones((2, 4))],
            r"input-map term of degree 1 must be 2x2",
        ),
        ([np.eye(2), np.full((2, 4), np.nan)], [np.ones((2, 1))], "non-finite"),
        ([], [np.ones((2, 1))], "needs its linear term"),
        ("A", [np.ones((2, 1))], "must be a list"),
        ({0: np.eye(2)}, [np.ones((2, 1))], "keys must be integer degrees >= 1"),
    ],
)
def test_bad_coefficients_raise_a_named_error(drift, input_map, match):
    with pytest.raises(PlantError, match=match):
        Plant.from_polynomial(drift, input_map)


def test_names_must_match_the_dimensions():
    with pytest.raises(PlantError, match="3 state names for 2 states"):
        Plant.from_polynomial([np.eye(2)], [np.ones((2, 1))], state_names=["a", "b", "c"])
    plant = Plant.from_polynomial([np.eye(2)], [np.ones((2, 1))], name="p", input_names=["F"])
    assert plant.state_names == ("x1", "x2") and plant.input_names == ("F",)
    with pytest.raises(PlantError, match="no sympy"):
        plant.numeric_rhs()
    with pytest.raises(PlantError, match="no sympy"):
        plant.taylor_terms(3)
    assert plant.contacts == () and plant.failure is None


def test_coefficient_plants_refuse_parameter_overrides_and_agree_with_the_exact_path():
    plant = Plant.from_polynomial([[[1.0]], [[0.0]], [[-1.0]]], [[[1.0]]])
    with pytest.raises(PlantError, match="unknown parameter"):
        synthesize(plant, [[1.0]], [[1.0]], 3, parameters={"a": 1.0})
    double = synthesize(plant, [[1.0]], [[1.0]], 3)
    exact = synthesize(plant, [[1.0]], [[1.0]], 3, precision="exact")
    for k in double.feedback_terms:
        np.testing.assert_allclose(double.feedback_terms[k], exact.feedback_terms[k], rtol=1e-14)
