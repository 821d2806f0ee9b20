"""Correctly rounded coefficients: the written doubles against an independent solution.

The oracle here shares nothing with ``synth`` but the problem: eq. (1) of the paper solved by
Cramer's rule with ``sin``/``cos`` replaced by their Taylor polynomials and ``1/det`` by
sympy's univariate series (exact rationals), the Riccati solution from the stable invariant
subspace of the Hamiltonian matrix (mpmath's ``eig``), and each value term from the degree-
``k`` part of the control-affine HJB ``∇V a - ¼ ∇V b R⁻¹ b'∇V' + x'Qx = 0`` solved by
mpmath's ``lu_solve``, all at 360 digits. At that precision an exactly zero coefficient comes
out below 1e-330, which rounds to 0.0, so the doubles can be compared exactly.
"""

import json
import math
from fractions import Fraction
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest
import scipy.linalg
import sympy as sp

from synth import polynomials as poly
from synth import synthesize
from synth.exact import correctly_rounded, refined_solve, riccati_enclosure, sign_symmetries
from synth.plants import scalar_cubic, two_input
from synth.specs import load_plant

GENERATED = Path(__file__).resolve().parents[1] / "generated"
DIGITS = 360


def _rational(x: float) -> sp.Rational:
    return sp.Rational(*float(x).as_integer_ratio())


def _mpf_to_double(x) -> float:
    """The correctly rounded double of an mpf (mpmath's float() may truncate)."""
    sign, man, exp, _ = mp.mpf(x)._mpf_
    return float((-1) ** sign * Fraction(int(man)) * Fraction(2) ** int(exp)) + 0.0


def _sipc_taylor(degree: int):
    """Taylor terms of eq. (1) (states X, theta, Xdot, thetadot; input u) as {exps: Rational}
    per state equation, split into the drift a(x) and the input column b(x)."""
    th, thd, u = sp.symbols("theta thetadot u")
    M1, M2, l, g = (_rational(v) for v in (0.815, 0.21, 0.305, 9.81))
    s = sum((-1) ** j * th ** (2 * j + 1) / sp.factorial(2 * j + 1) for j in range(degree))
    c = sum((-1) ** j * th ** (2 * j) / sp.factorial(2 * j) for j in range(degree + 1))
    a11, a12, a22 = M1 + M2, M2 * l * c, sp.Rational(4, 3) * M2 * l**2
    r1, r2 = u + M2 * l * thd**2 * s, M2 * g * l * s
    det = sp.expand(a11 * a22 - a12 * a12)
    inv = sp.series(1 / det, th, 0, degree + 1).removeO()
    Xdd = sp.expand((r1 * a22 - a12 * r2) * inv)
    thdd = sp.expand((a11 * r2 - a12 * r1) * inv)
    X, Xd = sp.symbols("X Xdot")
    gens = (X, th, Xd, thd, u)
    rows = [Xd, thd, Xdd, thdd]
    drift, column = [], []
    for row in rows:
        terms = sp.Poly(row, *gens).terms()
        keep = [(m, cf) for m, cf in terms if sum(m) <= degree]
        drift.append({m[:4]: cf for m, cf in keep if m[4] == 0})
        column.append({m[:4]: cf for m, cf in keep if m[4] == 1 and sum(m) - 1 <= degree - 1})
        assert all(m[4] <= 1 for m, _ in keep)  # control-affine
    return drift, column


def _mul(p: dict, q: dict, top: int) -> dict:
    out: dict = {}
    for a, x in p.items():
        for b, y in q.items():
            e = tuple(i + j for i, j in zip(a, b, strict=True))
            if sum(e) <= top:
                out[e] = out.get(e, 0) + x * y
    return out


def _add(*ps: dict) -> dict:
    out: dict = {}
    for p in ps:
        for e, c in p.items():
            out[e] = out.get(e, 0) + c
    return out


def _scale(p: dict, s) -> dict:
    return {e: c * s for e, c in p.items()}


def _grad(p: dict, n: int) -> list[dict]:
    out = [{} for _ in range(n)]
    for e, c in p.items():
        for i in range(n):
            if e[i]:
                d = list(e)
                d[i] -= 1
                out[i][tuple(d)] = out[i].get(tuple(d), 0) + c * e[i]
    return out


def _degree(p: dict, k: int) -> dict:
    return {e: c for e, c in p.items() if sum(e) == k}


def _oracle(degree: int, q=(1.0, 1.0, 1.0, 1.0), r=1.0):
    """K, P, {k: {exps: mpf}} value terms and {k: {exps: mpf}} feedback terms at DIGITS."""
    mp.mp.dps = DIGITS
    n = 4
    drift, column = _sipc_taylor(degree)
    drift = [{e: mp.mpf(sp.Rational(c).p) / sp.Rational(c).q for e, c in d.items()} for d in drift]
    column = [
        {e: mp.mpf(sp.Rational(c).p) / sp.Rational(c).q for e, c in d.items()} for d in column
    ]
    unit = [tuple(int(i == j) for j in range(n)) for i in range(n)]
    A = mp.matrix(n, n)
    for i in range(n):
        for j in range(n):
            A[i, j] = drift[i].get(unit[j], 0)
    B = mp.matrix([column[i].get((0,) * n, 0) for i in range(n)])
    Q = mp.diag([mp.mpf(_rational(v).p) / _rational(v).q for v in q])
    R = mp.mpf(_rational(r).p) / _rational(r).q
    S = B * B.T / R
    H = mp.matrix(2 * n, 2 * n)
    for i in range(n):
        for j in range(n):
            H[i, j], H[i, n + j] = A[i, j], -S[i, j]
            H[n + i, j], H[n + i, n + j] = -Q[i, j], -A[j, i]
    E, ER = mp.eig(H)
    stable = [k for k in range(2 * n) if mp.re(E[k]) < 0]
    X1 = mp.matrix(n, n)
    X2 = mp.matrix(n, n)
    for col, k in enumerate(stable):
        for i in range(n):
            X1[i, col], X2[i, col] = ER[i, k], ER[n + i, k]
    P = (X2 * mp.inverse(X1)).apply(mp.re)
    P = (P + P.T) / 2
    K = -(B.T * P) / R
    V = {2: {}}
    for i in range(n):
        for j in range(n):
            e = tuple(a + b for a, b in zip(unit[i], unit[j], strict=True))
            V[2][e] = V[2].get(e, 0) + P[i, j]
    cost = {tuple(2 * a for a in unit[i]): Q[i, i] for i in range(n)}
    Acl = A + B * K

    def hjb(value: dict, top: int) -> dict:
        """∇V a - ¼ R⁻¹ (∇V b)² + x'Qx, to degree ``top``."""
        gv = _grad(value, n)
        lie_a = _add(*(_mul(gv[i], drift[i], top) for i in range(n)))
        gb = _add(*(_mul(gv[i], column[i], top) for i in range(n)))
        return _add(lie_a, _scale(_mul(gb, gb, top), -1 / (4 * R)), cost)

    for k in range(3, degree + 2):
        basis = [tuple(int(x) for x in e) for e in poly.exponents(n, k)]
        index = {e: i for i, e in enumerate(basis)}
        L = mp.matrix(len(basis), len(basis))
        for col, e in enumerate(basis):
            g = _grad({e: 1}, n)
            for i in range(n):
                for j in range(n):
                    for d, c in g[i].items():
                        t = tuple(a + b for a, b in zip(d, unit[j], strict=True))
                        L[index[t], col] += c * Acl[i, j]
        value = _add(*V.values())
        rhs = _degree(hjb(value, k), k)
        b = mp.matrix([-rhs.get(e, 0) for e in basis])
        sol = mp.lu_solve(L, b)
        V[k] = {e: sol[i] for i, e in enumerate(basis)}
    value = _add(*V.values())
    gv = _grad(value, n)
    u = _scale(_add(*(_mul(gv[i], column[i], degree) for i in range(n))), -1 / (2 * R))
    U = {k: _degree(u, k) for k in range(1, degree + 1)}
    return K, P, V, U


@pytest.fixture(scope="module")
def oracle5():
    return _oracle(5)


def _written(name: str) -> dict:
    return json.loads((GENERATED / f"{name}.coefficients.json").read_text())


def _key(e) -> str:
    return ",".join(map(str, e))


@pytest.mark.parametrize("name,degree", [("sipc_lqr", 1), ("sipc_noc3", 3), ("sipc_noc5", 5)])
def test_written_coefficients_are_the_correctly_rounded_360_digit_solution(oracle5, name, degree):
    K, P, V, U = oracle5
    doc = _written(name)
    assert doc["precision"] == "exact"
    assert doc["K"] == [[_mpf_to_double(K[0, j]) for j in range(4)]]
    assert doc["P"] == [[_mpf_to_double(P[i, j]) for j in range(4)] for i in range(4)]
    value = {
        _key(e): _mpf_to_double(c)
        for k in range(2, degree + 2)
        for e, c in V[k].items()
        if _mpf_to_double(c) != 0.0
    }
    feedback = {
        _key(e): _mpf_to_double(c)
        for k in range(1, degree + 1)
        for e, c in U[k].items()
        if _mpf_to_double(c) != 0.0
    }
    assert doc["value"] == value
    assert doc["feedback"]["u"] == feedback


def test_exact_zeros_are_written_as_zero_and_k_x_as_exactly_one():
    """K_X = sqrt(Q11 / R) = 1 for the SIPC (the cart position enters only through the cost);
    the X^3 feedback term and every odd value term are exactly zero, not rounding noise."""
    doc = _written("sipc_noc5")
    assert doc["K"][0][0] == 1.0
    assert "3,0,0,0" not in doc["feedback"]["u"] and "5,0,0,0" not in doc["feedback"]["u"]
    assert all(sum(map(int, key.split(","))) % 2 == 0 for key in doc["value"])
    assert all(sum(map(int, key.split(","))) % 2 == 1 for key in doc["feedback"]["u"])


def test_scalar_cubic_series_is_the_correctly_rounded_closed_form():
    """xdot = x - x^3 + u, cost x^2 + u^2: u*(x) = -x(1 - x^2) - |x| sqrt((1 - x^2)^2 + 1),
    whose Taylor coefficients (x > 0) involve sqrt(2): irrational, so balls, not rationals."""
    degree = 7
    ctrl = synthesize(scalar_cubic(-1), [[1.0]], [[1.0]], degree, precision="exact")
    x = sp.Symbol("x", positive=True)
    closed = -x * (1 - x**2) - x * sp.sqrt((1 - x**2) ** 2 + 1)
    series = sp.series(closed, x, 0, degree + 1).removeO()
    for k in range(1, degree + 1):
        exact = sp.Rational(0) + series.coeff(x, k)
        expected = float(sp.Rational(sp.N(exact, 60)))  # 60 digits decide the rounding here
        assert ctrl.feedback_terms[k][0, 0] == expected, k
        assert (ctrl.feedback_terms[k][0, 0] == 0.0) == (exact == 0)


def test_exact_and_double_paths_agree_to_rounding_for_a_plant_without_symmetry():
    ctrl = synthesize(two_input(), np.eye(2), np.eye(2), 4, precision="exact")
    fast = synthesize(two_input(), np.eye(2), np.eye(2), 4)
    for k, c in ctrl.feedback_terms.items():
        scale = np.abs(c).max()
        assert np.allclose(c, fast.feedback_terms[k], rtol=0, atol=1e-12 * scale)
    assert ctrl.precision == "exact" and ctrl.error_bound is not None


def test_sign_symmetry_of_the_sipc_is_x_u_to_minus_x_minus_u():
    from synth.scalars import Balls
    from synth.taylor import taylor_terms

    plant = load_plant("sipc")
    balls = Balls(128)
    with balls.working():
        F = taylor_terms(plant.rhs, plant.states + plant.inputs, 3, plant.parameters, balls)
    F = {k: c for k, c in F.items() if k >= 1}
    found = sign_symmetries(F, np.eye(4), np.eye(1), 4, 1, balls.is_zero)
    assert [(s.tolist(), t.tolist()) for s, t in found] == [([1, 1, 1, 1], [1])]
    # a Q coupling X and theta keeps it; none of the plant's terms is even
    assert len(sign_symmetries(F, np.ones((4, 4)), np.eye(1), 4, 1, balls.is_zero)) == 1


def test_riccati_enclosure_holds_the_hamiltonian_solution():
    from flint import ctx

    mp.mp.dps = 60
    A = np.array([[0, 1], [2, -1]], dtype=object)
    B = np.array([[0], [1]], dtype=object)
    Q = np.array([[1, 0], [0, 3]], dtype=object)
    R = np.array([[2]], dtype=object)
    P0 = scipy.linalg.solve_continuous_are(
        A.astype(float), B.astype(float), Q.astype(float), R.astype(float)
    )
    ctx.prec = 200
    try:
        P = riccati_enclosure(A, B, Q, R, P0)
    finally:
        ctx.prec = 53
    # against the stable invariant subspace of the Hamiltonian matrix (mpmath)
    H = mp.matrix([[0, 1, 0, 0], [2, -1, 0, -0.5], [-1, 0, 0, -2], [0, -3, -1, 1]])
    E, ER = mp.eig(H)
    st = [k for k in range(4) if mp.re(E[k]) < 0]
    X1 = mp.matrix([[ER[i, k] for k in st] for i in range(2)])
    X2 = mp.matrix([[ER[2 + i, k] for k in st] for i in range(2)])
    exact = (X2 * mp.inverse(X1)).apply(mp.re)
    for i in range(2):
        for j in range(2):
            mid = mp.mpf(P[i, j].mid().str(80, radius=False))
            rad = mp.mpf(P[i, j].rad().str(10, radius=False))
            assert abs(mid - exact[i, j]) <= rad + mp.mpf(10) ** -55
            assert rad < 1e-50
    far = riccati_enclosure(A, B, Q, R, np.array([[6.0, 3.0], [3.0, 3.0]]))
    assert far is None  # Newton from far away found another solution: refused


def test_refined_solve_encloses_the_exact_rational_solution():
    from flint import arb_mat, ctx, fmpq, fmpq_mat

    rng = np.random.default_rng(3)
    N = 12
    num = rng.integers(-9, 10, (N, N)) + 30 * np.eye(N, dtype=int)
    rhs = rng.integers(-9, 10, N)
    exact = fmpq_mat(N, N, [fmpq(int(v)) for v in num.ravel()]).solve(
        fmpq_mat(N, 1, [fmpq(int(v)) for v in rhs])
    )
    ctx.prec = 600
    try:
        L = arb_mat(N, N, [int(v) for v in num.ravel()])
        b = arb_mat(N, 1, [int(v) for v in rhs])
        x = refined_solve(L, b)
        for i in range(N):
            assert x[i].contains(exact[i, 0])
            assert float(x[i].rad()) < 1e-170
    finally:
        ctx.prec = 53


def test_a_ball_whose_rounding_is_undecided_is_refused_not_guessed():
    from flint import arb, ctx

    from synth.exact import _UndecidedError

    ctx.prec = 200
    try:
        one = arb(1)
        tie = one + arb(2) ** -53  # exactly halfway between 1 and the next double
        assert correctly_rounded(one + arb(0, 2.0**-60))[0] == 1.0
        with pytest.raises(_UndecidedError):
            correctly_rounded(tie + arb(0, 2.0**-80))
        assert correctly_rounded(arb(0, 2.0**-1100))[0] == 0.0
        with pytest.raises(_UndecidedError):
            correctly_rounded(arb(0, 2.0**-1000))
    finally:
        ctx.prec = 53
    assert math.isinf(correctly_rounded(arb(3))[1])


def test_exact_path_refuses_dense_systems_beyond_its_limit_and_writers_fall_back():
    from synth.errors import SynthesisError
    from synth.exact import MAX_UNKNOWNS, exact_feasible

    assert exact_feasible(4, 7) and exact_feasible(6, 5)  # SIPC to 7, DIPC to 5
    assert not exact_feasible(12, 3) and poly.count(12, 4) > MAX_UNKNOWNS
    from synth.plants.random_polynomial import random_control_affine

    plant = random_control_affine(12, m=1, drift_degree=2, input_degree=0)
    with pytest.raises(SynthesisError, match="precision='double'"):
        synthesize(plant, np.eye(12), np.eye(1), 3, precision="exact")


def test_an_equilibrium_known_only_as_a_ball_around_zero_is_accepted():
    """f(0) = sin(pi) - 0 is a ball around 0 in arb: not refused as a non-equilibrium."""
    x, u = sp.symbols("x u", real=True)
    from synth.plant import Plant

    plant = Plant([x], [u], sp.Matrix([x + sp.sin(sp.pi + x) + 2 * x + u]), name="shifted")
    ctrl = synthesize(plant, [[1.0]], [[1.0]], 3, precision="exact")
    fast = synthesize(plant, [[1.0]], [[1.0]], 3)
    assert ctrl.K[0, 0] == pytest.approx(fast.K[0, 0], rel=1e-15)


def test_polynomial_coefficient_plant_gives_the_same_correctly_rounded_law_as_its_sympy_twin():
    """Plant.from_polynomial (monomial dictionaries, doubles) and the same plant written in
    sympy: both exact paths solve the same exact problem, so the doubles are identical."""
    from synth.plant import Plant

    n, m = 3, 1
    rng = np.random.default_rng(11)
    drift = {1: rng.standard_normal((n, n)), 2: 0.3 * rng.standard_normal((n, poly.count(n, 2)))}
    drift[3] = 0.1 * rng.standard_normal((n, poly.count(n, 3)))
    inputs = {0: rng.standard_normal((n, m)), 1: 0.2 * rng.standard_normal((n, m, n))}
    xs = sp.symbols("x1:4", real=True)
    us = sp.symbols("u1:2", real=True)
    rows = [sp.Integer(0)] * n
    for k, c in drift.items():
        for j, e in enumerate(poly.exponents(n, k)):
            mono = sp.Mul(*[x ** int(p) for x, p in zip(xs, e, strict=True)])
            for i in range(n):
                rows[i] += _rational(c[i, j]) * mono
    for i in range(n):
        rows[i] += _rational(inputs[0][i, 0]) * us[0]
        for j in range(n):
            rows[i] += _rational(inputs[1][i, 0, j]) * xs[j] * us[0]
    twin = Plant(xs, us, sp.Matrix(rows), name="twin")
    coefficients = Plant.from_polynomial(drift=drift, input_map=inputs)
    Q, R = np.diag([1.0, 2.0, 0.5]), np.array([[0.7]])
    a = synthesize(coefficients, Q, R, 3, precision="exact")
    b = synthesize(twin, Q, R, 3, precision="exact")
    assert a.precision == b.precision == "exact"
    assert np.array_equal(a.K, b.K) and np.array_equal(a.P, b.P)
    for k in b.feedback_terms:
        assert np.array_equal(a.feedback_terms[k], b.feedback_terms[k]), k
    for k in b.value_terms:
        assert np.array_equal(a.value_terms[k], b.value_terms[k]), k


def test_an_ill_conditioned_design_is_decided_with_flints_inverse():
    """Q = diag(1e8, 1, 1, 1), R = 1e-8: the Lyapunov and Krawczyk systems are too
    ill-conditioned for a double approximate inverse; flint's at the working precision
    decides them. K_X = sqrt(Q11 / R) = 1e8 exactly, as K_X = 1 for Q = I, R = 1."""
    ctrl = synthesize(load_plant("sipc"), np.diag([1e8, 1, 1, 1]), [[1e-8]], 3, precision="exact")
    assert ctrl.K[0, 0] == 1e8
    fast = synthesize(load_plant("sipc"), np.diag([1e8, 1, 1, 1]), [[1e-8]], 3)
    assert np.allclose(ctrl.K, fast.K, rtol=1e-9, atol=0)
