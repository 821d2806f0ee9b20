"""Taylor terms of general smooth expressions against symbolic differentiation."""

import numpy as np
import pytest
import sympy as sp

from synth import polynomials as poly
from synth.errors import SynthesisError
from synth.taylor import taylor_terms

x, y, u = sp.symbols("x y u", real=True)
c = sp.Symbol("c", positive=True)

ZOO = [
    sp.exp(x) * sp.cos(y + u) - 1 + sp.sin(x * u),
    sp.log(1 + x + y**2) / (2 + sp.cosh(u)),
    sp.sqrt(4 + x - u) * sp.tanh(y) + sp.atan(x * y) - 2,
    (1 + x) ** sp.Rational(3, 2) * (c + y) ** -2 + x**3 * u,
    sp.exp(-((x / c) ** 2)) * u + c ** (x + y) - 1,
    sp.asin(x / 2) * (3 + y) + sp.asinh(u) + sp.acos(y / 3) - sp.acos(0),
]


@pytest.mark.parametrize("expr", ZOO, ids=[f"expr{i}" for i in range(len(ZOO))])
def test_taylor_terms_of_smooth_expressions_match_derivatives(expr):
    variables = [x, y, u]
    values = {c: 1.7}
    degree = 5
    F = taylor_terms(sp.Matrix([expr]), variables, degree, values)
    f = expr.subs(values)
    zero = dict.fromkeys(variables, 0)
    for k in range(degree + 1):
        for idx, row in enumerate(poly.exponents(3, k)):
            d = f
            for v, e in zip(variables, row, strict=True):
                if e:
                    d = sp.diff(d, v, int(e))
            expected = float(d.subs(zero)) / float(np.prod([sp.factorial(int(e)) for e in row]))
            assert F[k][0, idx] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_expressions_singular_at_the_equilibrium_are_rejected():
    with pytest.raises(SynthesisError):
        taylor_terms(sp.Matrix([1 / x]), [x, u], 3)
    with pytest.raises(SynthesisError):
        taylor_terms(sp.Matrix([sp.sqrt(x)]), [x, u], 3)


@pytest.mark.parametrize("expr", [sp.sign(x), sp.floor(x), sp.Abs(x) * u, sp.Heaviside(x)])
def test_non_smooth_functions_are_a_synthesis_error_not_a_recursion(expr):
    with pytest.raises(SynthesisError, match="not smooth|cannot expand"):
        taylor_terms(sp.Matrix([expr]), [x, u], 3)


def test_a_float_exponent_is_taken_exactly_and_sinc_by_its_limits():
    """x**1.9999999999 is not x**2 (it is not smooth at 0); x**2.0 is; sinc's derivatives are
    0/0 at 0, and their limits give 1 - x^2/6 + x^4/120."""
    with pytest.raises(SynthesisError, match="non-integer power"):
        taylor_terms(sp.Matrix([x**1.9999999999]), [x, u], 3)
    square = taylor_terms(sp.Matrix([x**2.0]), [x, u], 3)
    assert square[2][0, poly.rank_exponents(np.array([[2, 0]]))[0]] == 1.0
    F = taylor_terms(sp.Matrix([sp.sinc(x)]), [x, u], 4)
    series = [F[k][0, poly.rank_exponents(np.array([[k, 0]]))[0]] for k in range(5)]
    assert series == pytest.approx([1.0, 0.0, -1.0 / 6.0, 0.0, 1.0 / 120.0], rel=1e-14, abs=1e-15)


@pytest.mark.parametrize("expr", ZOO, ids=[f"expr{i}" for i in range(len(ZOO))])
def test_taylor_terms_in_exact_and_ball_arithmetic_enclose_the_double_ones(expr):
    """The exact path's Taylor data (rationals, or balls where a function's value is
    irrational) hold the double path's values to rounding, and are finite balls."""
    from synth.scalars import Balls

    variables = [x, y, u]
    values = {c: 1.7}
    F = taylor_terms(sp.Matrix([expr]), variables, 5, values)
    balls = Balls(256)
    with balls.working():
        G = taylor_terms(sp.Matrix([expr]), variables, 5, values, balls)
        for k in range(6):
            for got, want in zip(G[k].ravel(), F[k].ravel(), strict=True):
                value = float(got.mid()) if hasattr(got, "mid") else float(got)
                assert value == pytest.approx(want, rel=1e-12, abs=1e-12)
                if hasattr(got, "rad"):
                    assert float(got.rad()) < 1e-60
