"""The number systems the series arithmetic runs on: doubles, or exact rationals and balls.

:class:`Doubles` is the fast path (numpy float64). :class:`Balls` is the exact path: numbers
are :class:`flint.fmpq` (exact rationals) while every operation keeps them rational, and
:class:`flint.arb` (ball arithmetic: a midpoint and a rigorous radius) once an irrational
value enters (``sqrt``, ``exp(a0)`` with ``a0 != 0``, the Riccati solution). Arrays of them
are numpy object arrays, on which :mod:`synth.polynomials` works unchanged. A double given
as input (a parameter, a weight) is taken as the exact rational it is.

The Taylor coefficients ``F^(j)(a0) / j!`` of the smooth unary functions a plant may use
come from here: in floating point for :class:`Doubles`, from ``flint.arb_series`` (rigorous)
or exactly (``sin``, ``cos``, ``exp`` at ``a0 = 0``) for :class:`Balls`.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import sympy as sp

from synth.errors import SynthesisError

__all__ = ["Doubles", "Balls", "DOUBLES", "exact_rational", "to_fraction"]


def exact_rational(value):
    """A Python float, int or sympy number as the exact :class:`flint.fmpq` it denotes, or
    None when it is not rational (``pi``, ``sqrt(2)``)."""
    from flint import fmpq

    if isinstance(value, bool):
        raise TypeError("a boolean is not a number")
    if isinstance(value, int | np.integer):
        return fmpq(int(value))
    if isinstance(value, float | np.floating):
        if not math.isfinite(value):
            raise SynthesisError(f"non-finite number {value!r}")
        return fmpq(*float(value).as_integer_ratio())
    if isinstance(value, sp.Basic):
        if value.is_Rational:
            return fmpq(int(value.p), int(value.q))
        if value.is_Float:
            return fmpq(*Fraction(*_float_ratio(value)).as_integer_ratio())
        return None
    if type(value).__name__ == "fmpq":
        return value
    return None


def _float_ratio(value: sp.Float) -> tuple[int, int]:
    """The exact rational of a sympy Float (its binary mantissa and exponent)."""
    sign, man, exp, _ = value._mpf_
    man = -man if sign else man
    return (man * 2**exp, 1) if exp >= 0 else (man, 2**-exp)


def to_fraction(x) -> Fraction:
    """An exact number (int, fmpq, or an arb with zero radius) as a :class:`Fraction`."""
    if isinstance(x, int):
        return Fraction(x)
    if type(x).__name__ == "fmpq":
        return Fraction(int(x.p), int(x.q))
    man, exp = x.man_exp()
    man, exp = int(man), int(exp)
    return Fraction(man * 2**exp) if exp >= 0 else Fraction(man, 2**-exp)


class Doubles:
    """IEEE doubles: numpy float64 arrays, ``math`` and sympy's ``evalf`` for coefficients."""

    exact = False

    def zeros(self, shape) -> np.ndarray:
        return np.zeros(shape)

    def number(self, value) -> float:
        if isinstance(value, sp.Basic):
            z = complex(value.evalf(30))
            if z.imag != 0.0:
                raise SynthesisError(f"complex constant {value} in the plant")
            return z.real
        return float(value)

    def is_zero(self, x) -> bool:
        return x == 0.0

    def any_nonzero(self, c: np.ndarray) -> bool:
        return bool(np.any(c))

    def sign(self, x) -> int:
        """-1, 0 or 1."""
        return int(x > 0) - int(x < 0)

    def power(self, base, exponent):
        """``base ** exponent`` for a positive base and any real exponent."""
        return base ** float(exponent)

    def unary_coefficients(self, func, a0: float, D: int) -> list[float]:
        """Univariate Taylor coefficients ``F^(j)(a0) / j!`` of a sympy function class."""
        name = func.__name__
        if name in ("sin", "cos"):
            s, c = math.sin(a0), math.cos(a0)
            cyc = [s, c, -s, -c] if name == "sin" else [c, -s, -c, s]
            return [cyc[j % 4] / math.factorial(j) for j in range(D + 1)]
        if name == "exp":
            e = math.exp(a0)
            return [e / math.factorial(j) for j in range(D + 1)]
        return [float(v) for v in _sympy_coefficients(func, a0, D, 30)]


class Balls:
    """Exact rationals (:class:`flint.fmpq`) and rigorous balls (:class:`flint.arb`) at
    ``prec`` bits. Set :attr:`prec` into ``flint.ctx`` with :meth:`working`."""

    exact = True

    def __init__(self, prec: int):
        self.prec = int(prec)

    @property
    def digits(self) -> int:
        """Decimal digits for values only sympy can give: the working precision plus 20."""
        return int(self.prec * 0.302) + 20

    def working(self):
        """Context manager running flint at this precision (and restoring it)."""
        return _Precision(self.prec)

    def zeros(self, shape) -> np.ndarray:
        return np.zeros(shape, dtype=object)  # int 0: exact, and neutral for fmpq and arb

    def number(self, value):
        q = exact_rational(value)
        if q is not None:
            return q
        from flint import arb

        if value == sp.pi:
            return arb.pi()
        if value == sp.E:
            return arb(1).exp()
        # another closed-form constant: evaluated to the working precision plus 20 digits
        digits = self.digits
        z = sp.sympify(value).evalf(digits)
        if not z.is_real:
            raise SynthesisError(f"complex constant {value} in the plant")
        return _ball(z, digits)

    def is_zero(self, x) -> bool:
        """Exactly zero (a ball of radius > 0 around 0 is not)."""
        if isinstance(x, int) or type(x).__name__ == "fmpq":
            return x == 0
        return x.is_zero()

    def any_nonzero(self, c: np.ndarray) -> bool:
        return any(not self.is_zero(v) for v in np.ravel(c))

    def sign(self, x) -> int | None:
        """-1, 0 or 1, or None when a ball contains zero but is not zero."""
        if isinstance(x, int) or type(x).__name__ == "fmpq":
            return int(x > 0) - int(x < 0)
        if x.is_zero():
            return 0
        if x > 0:
            return 1
        if x < 0:
            return -1
        return None

    def power(self, base, exponent):
        from flint import arb

        q = exact_rational(exponent)
        return arb(base) ** (arb(q) if q is not None else self.number(exponent))

    def unary_coefficients(self, func, a0, D: int) -> list:
        from flint import arb, arb_series, fmpq

        name = func.__name__
        if self.is_zero(a0) and name in ("sin", "cos", "exp"):
            fact = [fmpq(1, math.factorial(j)) for j in range(D + 1)]
            cyc = {"sin": [0, 1, 0, -1], "cos": [1, 0, -1, 0], "exp": [1, 1, 1, 1]}[name]
            return [fmpq(cyc[j % 4]) * fact[j] for j in range(D + 1)]
        s = arb_series([arb(a0), 1], prec=D + 1)
        direct = ("sin", "cos", "tan", "exp", "log", "atan", "asin", "acos", "sqrt", "erf")
        if name in direct:
            out = getattr(s, name)()
        elif name in ("sinh", "cosh", "tanh"):
            e, f = s.exp(), (-s).exp()
            out = {"sinh": (e - f) / 2, "cosh": (e + f) / 2, "tanh": (e - f) / (e + f)}[name]
        elif name == "asinh":
            out = (s + (s * s + 1).sqrt()).log()
        elif name == "acosh":
            out = (s + (s * s - 1).sqrt()).log()
        elif name == "atanh":
            out = ((1 + s) / (1 - s)).log() / 2
        else:
            return [_ball(v, self.digits) for v in _sympy_coefficients(func, a0, D, self.digits)]
        coeffs = list(out.coeffs()) + [arb(0)] * (D + 1 - out.length())
        for c in coeffs:
            if not c.is_finite():
                raise SynthesisError(f"{name} is not smooth and real at the equilibrium")
        return coeffs[: D + 1]


def _ball(value: sp.Float, digits: int):
    """A sympy value good to ``digits`` digits (mpmath's evalf) as a ball covering ten units
    of its last digit: the one place a radius is not derived (functions flint lacks)."""
    from flint import arb

    mid = arb(sp.Rational(sp.Float(value, digits)).p) / arb(sp.Rational(sp.Float(value, digits)).q)
    return mid + arb(0, 10 * abs(mid).upper() * arb(10) ** (1 - digits) + arb(10) ** (-digits * 3))


class _Precision:
    def __init__(self, prec: int):
        self.prec = prec

    def __enter__(self):
        from flint import ctx

        self.saved = ctx.prec
        ctx.prec = self.prec
        return self

    def __exit__(self, *exc):
        from flint import ctx

        ctx.prec = self.saved
        return False


#: Functions whose presence in a derivative marks a kink or a jump: not a smooth plant.
_NON_SMOOTH = (sp.Abs, sp.sign, sp.Heaviside, sp.DiracDelta, sp.floor, sp.ceiling, sp.frac,
               sp.Piecewise, sp.Min, sp.Max)  # fmt: skip


def _sympy_coefficients(func, a0, D: int, digits: int) -> list:
    """``F^(j)(a0) / j!`` by sympy's derivatives to ``digits`` digits, a removable singularity
    (``sinc`` at 0) by its limit; a function not smooth and real there is a SynthesisError."""
    name = func.__name__
    t = sp.Dummy("t")
    expr = func(t)
    if isinstance(a0, float):
        point = a0
    else:  # an exact number, or a ball's midpoint (documented: not rigorous here)
        point = sp.Rational(*to_fraction(a0 if _is_exact(a0) else a0.mid()).as_integer_ratio())
    out = []
    try:
        for j in range(D + 1):
            if expr.has(*_NON_SMOOTH):
                raise SynthesisError(f"{name} is not smooth: a derivative of it is {expr}")
            value = expr.subs(t, point).evalf(digits)
            if not _finite_real(value):
                value = sp.limit(expr, t, sp.nsimplify(point)).evalf(digits)
            if not _finite_real(value):
                raise SynthesisError(f"{name} is not smooth and real at the equilibrium")
            out.append(value / math.factorial(j))
            expr = sp.diff(expr, t)
    except SynthesisError:
        raise
    except (RecursionError, TypeError, ValueError, NotImplementedError) as exc:
        raise SynthesisError(
            f"cannot expand {name} in a Taylor series ({type(exc).__name__})"
        ) from None
    return out


def _finite_real(value) -> bool:
    z = complex(value)
    return z.imag == 0.0 and math.isfinite(z.real)


def _is_exact(x) -> bool:
    return isinstance(x, int) or type(x).__name__ == "fmpq" or x.is_exact()


DOUBLES = Doubles()
