"""Al'brekht synthesis against closed forms, the HJB residual's order and independent LQR tools."""

import numpy as np
import pytest
import scipy.linalg as la
import sympy as sp

from synth import polynomials as poly
from synth import synthesize
from synth.errors import StabilizabilityError, SynthesisError, WeightError
from synth.hjb_operator import apply_operator, solve_operator
from synth.plants import scalar_cubic, sipc, two_input
from synth.plants.random_polynomial import random_control_affine
from synth.taylor import taylor_terms
from synth.verify import expected_order, residual_slope


@pytest.fixture(scope="module")
def sipc_plant():
    return sipc()


@pytest.fixture(scope="module")
def sipc_noc7(sipc_plant):
    return synthesize(sipc_plant, np.eye(4), [[1.0]], 7)


@pytest.mark.parametrize("sign", [-1, 1])
def test_scalar_cubic_series_equals_taylor_series_of_exact_solution(sign):
    x = sp.Symbol("x", positive=True)
    drift = x + sign * x**3
    # HJB with u = -V'/2:  V' drift - V'^2/4 + x^2 = 0  →  V' = 2 (drift + sqrt(drift^2 + x^2)).
    dV = 2 * (drift + x * sp.sqrt((1 + sign * x**2) ** 2 + 1))
    u_exact = sp.series(-dV / 2, x, 0, 10).removeO()
    V_exact = sp.integrate(sp.series(dV, x, 0, 10).removeO(), x)
    ctrl = synthesize(scalar_cubic(sign), [[1.0]], [[1.0]], 9)
    for k in range(1, 10):
        assert ctrl.feedback_terms[k][0, 0] == pytest.approx(float(u_exact.coeff(x, k)), abs=1e-12)
    for k in range(2, 11):
        assert ctrl.value_terms[k][0] == pytest.approx(float(V_exact.coeff(x, k)), abs=1e-12)


def test_lqr_gain_equals_scipy_and_python_control(sipc_plant, sipc_noc7):
    control = pytest.importorskip("control")
    F = taylor_terms(
        sipc_plant.rhs, sipc_plant.states + sipc_plant.inputs, 1, sipc_plant.parameters
    )
    A, B = F[1][:, :4], F[1][:, 4:]
    P = la.solve_continuous_are(A, B, np.eye(4), np.eye(1))
    K_ctrl, S, _ = control.lqr(A, B, np.eye(4), np.eye(1))
    np.testing.assert_allclose(sipc_noc7.P, P, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(sipc_noc7.K, -np.asarray(K_ctrl), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(sipc_noc7.P, np.asarray(S), rtol=1e-10, atol=1e-10)


def test_sipc_linearisation_matches_hand_derivation(sipc_plant):
    F = taylor_terms(
        sipc_plant.rhs, sipc_plant.states + sipc_plant.inputs, 1, sipc_plant.parameters
    )
    M1, M2, l, g = 0.815, 0.210, 0.305, 9.81
    den = 4 * M1 + M2  # (4/3)(M1+M2) M2 l^2 - (M2 l)^2 over M2 l^2/3
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 1] = -3 * M2 * g / den
    A[3, 1] = 3 * g * (M1 + M2) / (l * den)
    B = np.array([0, 0, 4 / den, -3 / (l * den)])
    np.testing.assert_allclose(F[1][:, :4], A, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(F[1][:, 4], B, rtol=1e-14)


def test_taylor_terms_match_symbolic_differentiation():
    for plant, degree in [(sipc(), 4), (two_input(), 4)]:
        variables = list(plant.states + plant.inputs)
        F = taylor_terms(plant.rhs, variables, degree, plant.parameters)
        f = plant.numeric_rhs()
        nv = len(variables)
        zero = dict.fromkeys(variables, 0)
        for k in range(degree + 1):
            for idx, row in enumerate(poly.exponents(nv, k)):
                expr = f
                for v, e in zip(variables, row, strict=True):
                    if e:
                        expr = expr.diff(v, int(e))
                expected = np.array(expr.subs(zero), dtype=float).ravel()
                expected /= float(np.prod([sp.factorial(int(e)) for e in row]))
                np.testing.assert_allclose(F[k][:, idx], expected, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("degree", [2, 3, 4, 5, 7])
def test_sipc_hjb_residual_vanishes_to_order_d_plus_3_at_odd_d_and_d_plus_2_at_even(
    sipc_plant, sipc_noc7, degree
):
    """The order synth verify prints as expected (odd plant: even d adds nothing to d - 1)."""
    ctrl = sipc_noc7.truncated(degree)
    expected = expected_order(degree)
    for direction in ([0, 1, 0, 0], [1, 0.5, -0.3, 0.2], [0.3, -1, 0.5, 1]):
        slope = residual_slope(sipc_plant, ctrl, direction).slope
        assert expected - 0.1 <= slope <= expected + 0.5


def test_paper_eq19_fails_degree4_hjb(sipc_plant):
    ctrl = synthesize(sipc_plant, np.eye(4), [[1.0]], 3, method="paper-eq19")
    right = synthesize(sipc_plant, np.eye(4), [[1.0]], 3)
    assert not np.allclose(ctrl.value_terms[4], right.value_terms[4], rtol=0.1)
    scales = 0.01 * np.array([1, 1.19, 1.41, 1.68, 2])
    for direction in ([0, 1, 0, 0], [1, 0.5, -0.3, 0.2]):
        slope = residual_slope(sipc_plant, ctrl, direction, scales).slope
        assert 3.8 <= slope <= 4.2


def test_odd_plant_has_only_odd_feedback_and_even_value_terms(sipc_noc7):
    assert all(np.abs(c).max() == 0 for k, c in sipc_noc7.feedback_terms.items() if k % 2 == 0)
    assert all(np.abs(c).max() == 0 for k, c in sipc_noc7.value_terms.items() if k % 2 == 1)


def test_two_input_nonaffine_plant_with_full_R_reaches_order_d_plus_2():
    plant = two_input()
    R = np.array([[2.0, 0.5], [0.5, 1.0]])
    Q = np.array([[1.0, 0.2], [0.2, 0.5]])
    ctrl = synthesize(plant, Q, R, 4)
    assert np.abs(ctrl.feedback_terms[2]).max() > 1e-3  # even-degree terms are present
    scales = 0.001 * np.array([1, 1.19, 1.41, 1.68, 2])
    for degree in range(1, 5):
        for direction in ([1, 0.3], [-0.4, 1]):
            slope = residual_slope(plant, ctrl.truncated(degree), direction, scales).slope
            assert slope >= degree + 2 - 0.1


def test_random_eight_state_two_input_plant_to_degree_four():
    plant = random_control_affine(8, 2, drift_degree=3, input_degree=1, seed=3)
    ctrl = synthesize(plant, np.eye(8), np.eye(2), 4)
    rng = np.random.default_rng(5)
    scales = 0.002 * np.array([1, 1.19, 1.41, 1.68, 2])
    for _ in range(2):
        direction = rng.standard_normal(8)
        for degree in (2, 4):
            slope = residual_slope(plant, ctrl.truncated(degree), direction, scales).slope
            assert slope >= degree + 2 - 0.15


def test_operator_solvers_agree_and_invert_the_operator():
    rng = np.random.default_rng(7)
    n, k = 5, 4
    A_cl = rng.standard_normal((n, n)) - 3 * np.eye(n)
    assert np.linalg.eigvals(A_cl).real.max() < 0
    b = rng.standard_normal(poly.count(n, k))
    v_lu = solve_operator(b, A_cl, k, "lu")
    v_schur = solve_operator(b, A_cl, k, "schur")
    np.testing.assert_allclose(apply_operator(v_lu, A_cl, k), b, atol=1e-12)
    np.testing.assert_allclose(v_schur, v_lu, rtol=1e-11, atol=1e-13)


def test_feedback_is_vectorised_over_a_batch(sipc_noc7):
    X = np.random.default_rng(0).standard_normal((6, 4)) * 0.1
    batch = sipc_noc7.feedback(X)
    assert batch.shape == (6, 1)
    # One row of a batch and the row alone reach BLAS as gemm and gemv, whose kernels sum in
    # other orders: each is within gamma_N sum |c m(x)| of the exact sum (N: the terms, plus
    # the degree for the products forming each monomial), so they differ by at most twice that
    # (Higham, Accuracy and Stability of Numerical Algorithms, sec. 3.1).
    scale = poly.evaluate({k: np.abs(c) for k, c in sipc_noc7.feedback_terms.items()}, abs(X))
    N = sum(c.size for c in sipc_noc7.feedback_terms.values()) + sipc_noc7.degree
    u = 2.0**-53
    gamma = N * u / (1 - N * u)
    assert np.abs(batch[2] - sipc_noc7.feedback(X[2])).max() <= 2 * gamma * scale[2].max()
    assert sipc_noc7.feedback(X[0]).shape == (1,)
    assert sipc_noc7.value(X).shape == (6,)


def test_lqr_design_matches_degree_one_truncation(sipc_plant, sipc_noc7):
    lqr_ctrl = synthesize(sipc_plant, np.eye(4), [[1.0]], 1)
    x = np.array([0.1, 0.2, -0.1, 0.05])
    assert lqr_ctrl.feedback(x) == pytest.approx(sipc_noc7.K @ x, rel=1e-14)
    assert lqr_ctrl.value(x) == pytest.approx(x @ sipc_noc7.P @ x, rel=1e-14)


def test_bad_designs_raise_clear_errors(sipc_plant):
    with pytest.raises(WeightError, match="positive semidefinite"):
        synthesize(sipc_plant, -np.eye(4), [[1.0]], 3)
    with pytest.raises(WeightError, match="positive definite"):
        synthesize(sipc_plant, np.eye(4), [[0.0]], 3)
    with pytest.raises(WeightError, match="4x4"):
        synthesize(sipc_plant, np.eye(3), [[1.0]], 3)
    with pytest.raises(SynthesisError, match="degree"):
        synthesize(sipc_plant, np.eye(4), [[1.0]], 0)
    with pytest.raises(SynthesisError, match="unknown method"):
        synthesize(sipc_plant, np.eye(4), [[1.0]], 3, method="magic")
    for solver in ("eig", "bogus"):  # refused even where degree 1 would never call it
        with pytest.raises(SynthesisError, match="unknown solver"):
            synthesize(sipc_plant, np.eye(4), [[1.0]], 1, solver=solver)
    x1, x2, u = sp.symbols("x1 x2 u")
    from synth import Plant

    unstabilisable = Plant([x1, x2], [u], [x1 + x1**3, -x2 + u])
    with pytest.raises(StabilizabilityError, match="not stabilisable"):
        synthesize(unstabilisable, np.eye(2), [[1.0]], 3)
    off_equilibrium = Plant([x1], [u], [1 + x1 + u])
    with pytest.raises(SynthesisError, match="not an equilibrium"):
        synthesize(off_equilibrium, [[1.0]], [[1.0]], 3)


def test_weights_blind_to_the_cart_are_not_detectable_and_refused(sipc_plant):
    """Q = diag(0, 1, 0, 0) leaves the cart's double integrator unweighted: no stabilising
    Riccati solution exists, though rounding puts the closed loop's poles at Re ~ -3e-16."""
    with pytest.raises(StabilizabilityError, match=r"\(Q, A\) is not detectable"):
        synthesize(sipc_plant, np.diag([0.0, 1.0, 0.0, 0.0]), [[1.0]], 3)
    assert synthesize(sipc_plant, np.diag([1.0, 0.0, 0.0, 0.0]), [[1.0]], 1).K[0, 0] != 0.0


@pytest.mark.parametrize("units", [(1, 1, 1, 1e-4), (1e-3, 1, 1, 1), (1e3, 1e-3, 1e4, 1e-5)])
def test_lqr_does_not_depend_on_the_units_of_the_states(sipc_plant, units):
    """x = S z: the design in z (A_z = S^-1 A S, B_z = S^-1 B, Q_z = S Q S) has K_z = K S; a
    rank test with a units-dependent tolerance had refused (1, 1, 1, 1e-4) as unstabilisable."""
    from synth.riccati import lqr

    F = taylor_terms(
        sipc_plant.rhs, sipc_plant.states + sipc_plant.inputs, 1, sipc_plant.parameters
    )
    A, B = np.array(F[1][:, :4], dtype=float), np.array(F[1][:, 4:], dtype=float)
    S = np.diag(units)
    K = lqr(A, B, np.eye(4), [[1.0]]).K
    K_z = lqr(np.linalg.solve(S, A @ S), np.linalg.solve(S, B), S @ S, [[1.0]]).K
    assert np.abs(K_z - K @ S).max() <= 1e-12 * np.abs(K @ S).max()


@pytest.mark.parametrize("q_x,r", [(1.0, 1.0), (4.0, 0.5), (10.0, 3.0)])
def test_lqr_cart_position_gain_is_sqrt_q_over_r(sipc_plant, q_x, r):
    """X does not enter f (first column of A is zero), so the (1,1) entry of the CARE reads
    (P B R^-1 B' P)_11 = Q_11, i.e. K_X^2 R = Q_11 exactly. The double P solves it up to its
    residual r_11 = Q_11 - s^2 / R, s = (B'P)_1, computed here exactly (rationals): then
    K_X(P) = -s / R = -sqrt((Q_11 - r_11) / R) exactly, and the computed K_X = fl(-fl(s) / R)
    lies within gamma_5 * sum_j |B_j P_j1| / R of it (gamma_k = k u / (1 - k u), u = 2^-53:
    the 4-term dot product and the division). Which ulp the BLAS kernel lands on is left
    free: OpenBLAS's Haswell and Sandybridge kernels give K_X = 1.0 and 0.9999999999999996 at
    Q_11 = R = 1 and differ again at Q_11 = 10, R = 3 (a 4e-16 test failed on one or the
    other). The residual must be at rounding level: 64 u Q_11 (measured: up to 7.2 u Q_11)."""
    from fractions import Fraction

    F = taylor_terms(
        sipc_plant.rhs, sipc_plant.states + sipc_plant.inputs, 1, sipc_plant.parameters
    )
    B = np.array(F[1][:, 4], dtype=float)
    Q = np.diag([q_x, 1.0, 1.0, 1.0])
    ctrl = synthesize(sipc_plant, Q, [[r]], 1)
    s = sum(Fraction(b) * Fraction(p) for b, p in zip(B, ctrl.P[:, 0], strict=True))
    residual = Fraction(q_x) - s * s / Fraction(r)
    u = 2.0**-53
    assert abs(residual) <= 64 * u * q_x  # P solves the (1,1) entry to rounding level
    exact_from_P = np.sqrt(float((Fraction(q_x) - residual) / Fraction(r)))  # to 1 ulp
    gamma5 = 5 * u / (1 - 5 * u)
    bound = gamma5 * float(np.abs(B) @ np.abs(ctrl.P[:, 0])) / r + 2 * u * exact_from_P
    assert abs(abs(ctrl.K[0, 0]) - exact_from_P) <= bound
    residual_effect = abs(float(residual)) / (2 * np.sqrt(q_x * r))  # d(K_X) = r_11 / (2 K_X R)
    assert abs(abs(ctrl.K[0, 0]) - np.sqrt(q_x / r)) <= bound + 2 * residual_effect


def test_riccati_solution_has_rounding_level_residual(sipc_plant, sipc_noc7):
    from synth.riccati import care_residual

    F = taylor_terms(
        sipc_plant.rhs, sipc_plant.states + sipc_plant.inputs, 1, sipc_plant.parameters
    )
    A, B = F[1][:, :4], F[1][:, 4:]
    res = care_residual(A, B, np.eye(4), np.eye(1), sipc_noc7.P)
    assert np.abs(res).max() < 1e-12


@pytest.mark.parametrize("units", [(1, 1e-3, 1, 1), (1e-3, 1, 1, 1)])
def test_law_does_not_depend_on_the_units_of_the_states(sipc_plant, units):
    """The SIPC designed in z with x = S z (theta in mrad, or X in mm): the same law, u_z(z) =
    u(S z), and no term of it set to zero as rounding noise (the noise test once compared raw
    coefficients of one degree, so units that shrink some of them dropped real terms:
    theta in mrad lost 2 of 197 terms at degree 7, and u erred 3e-4)."""
    S = np.array(units, dtype=float)
    z = sp.symbols("z0:4", real=True)
    subs = {x: s * zi for x, s, zi in zip(sipc_plant.states, S, z, strict=True)}
    rhs = sp.Matrix([sipc_plant.rhs[i].subs(subs, simultaneous=True) / S[i] for i in range(4)])
    from synth import Plant

    scaled = Plant(z, sipc_plant.inputs, rhs, parameters=sipc_plant.parameters, name="scaled")
    ctrl = synthesize(sipc_plant, np.eye(4), [[1.0]], 5)
    ctrl_z = synthesize(scaled, np.diag(S**2), [[1.0]], 5)
    for k, c in ctrl.feedback_terms.items():
        real = np.abs(c[0]) > 1e-12 * np.abs(c[0]).max()  # not rounding noise
        assert np.all(ctrl_z.feedback_terms[k][0][real] != 0.0), f"degree {k}: real term dropped"
    X = np.random.default_rng(3).uniform(-1, 1, (50, 4)) * [0.5, 0.5, 1.0, 1.0]
    u = np.array([ctrl.feedback(x)[0] for x in X])
    u_z = np.array([ctrl_z.feedback(x / S)[0] for x in X])
    assert np.abs(u_z - u).max() <= 1e-11 * np.abs(u).max()
