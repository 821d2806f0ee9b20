"""CasADi backend: the feedback law, the value function and the plant dynamics as SX Functions.

The plant is translated node by node from its sympy expression tree (no string round trip,
no ``eval``); a sympy subexpression that occurs several times becomes one SX node. A saved
Function (``Function.save``) holds no timestamp or path: saving the same Function twice, in the
same or another process, gives the same bytes (checked by ``tests/test_emit.py``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import sympy as sp

from synth.emit.base import monomial_plan, used_terms

__all__ = [
    "UnsupportedExpressionError",
    "controller_function",
    "value_function",
    "contact_dynamics_function",
    "dynamics_function",
    "sympy_to_casadi",
]


class UnsupportedExpressionError(ValueError):
    """A sympy node with no CasADi counterpart in :func:`sympy_to_casadi`."""


_FUNCTIONS = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.tanh: ca.tanh,
    sp.sinh: ca.sinh,
    sp.cosh: ca.cosh,
    sp.asin: ca.asin,
    sp.acos: ca.acos,
    sp.atan: ca.atan,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
}


def sympy_to_casadi(exprs, symbols: dict) -> ca.SX:
    """Translate sympy expressions to an SX column, given ``{sympy Symbol: SX}``.

    ``exprs`` is one expression or a sequence (a Matrix is read column-major); a subexpression
    shared between rows is translated once.

    Supported: numbers (integers, rationals, floats, pi, E), symbols, Add, Mul, Pow (sqrt is
    ``Pow(., 1/2)``), sin, cos, tan, exp, log, tanh, sinh, cosh, asin, acos, atan, Abs, sign, Min, Max.
    Anything else raises :class:`UnsupportedExpressionError`.
    """
    memo: dict = {}

    def visit(e):
        if e in memo:
            return memo[e]
        if e.is_Symbol:
            if e not in symbols:
                raise UnsupportedExpressionError(f"no CasADi value given for symbol {e}")
            out = symbols[e]
        elif e.is_Integer:
            out = ca.SX(float(int(e)))
        elif e.is_Rational:
            out = ca.SX(float(e.p)) / float(e.q)
        elif e.is_Float or isinstance(e, sp.NumberSymbol):
            out = ca.SX(float(e))
        elif e.is_Add:
            args = [visit(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
        elif e.is_Mul:
            args = [visit(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = out * a
        elif e.is_Pow:
            base, exponent = e.args
            b = visit(base)
            if exponent == sp.S.Half:
                out = ca.sqrt(b)
            elif exponent == -sp.S.Half:
                out = 1 / ca.sqrt(b)
            elif exponent.is_Integer and int(exponent) == -1:
                out = 1 / b
            elif exponent.is_Integer and int(exponent) < 0:
                out = 1 / ca.constpow(b, float(-int(exponent)))
            elif exponent.is_number:
                out = ca.constpow(b, float(exponent))
            else:
                out = ca.power(b, visit(exponent))
        elif e.func in _FUNCTIONS and len(e.args) == 1:
            out = _FUNCTIONS[e.func](visit(e.args[0]))
        elif e.func in (sp.Min, sp.Max):
            pick = ca.fmin if e.func is sp.Min else ca.fmax
            args = [visit(a) for a in e.args]
            out = args[0]
            for a in args[1:]:
                out = pick(out, a)
        else:
            raise UnsupportedExpressionError(
                f"cannot translate sympy {type(e).__name__} node to CasADi: {e}"
            )
        memo[e] = out
        return out

    if isinstance(exprs, sp.MatrixBase):
        exprs = list(exprs.T)
    elif not isinstance(exprs, (list, tuple)):
        exprs = [exprs]
    return ca.vertcat(*(visit(sp.sympify(e)) for e in exprs))


def _polynomial_sx(terms: dict, x: ca.SX, n: int) -> ca.SX:
    """Rows of ``{k: (rows, N_k)}`` at SX ``x``, each monomial once (parent times a state)."""
    terms = {k: np.atleast_2d(np.asarray(c, dtype=float)) for k, c in terms.items()}
    rows = next(iter(terms.values())).shape[0] if terms else 1
    value = {(0, 0): ca.SX(1.0)}
    for mono in monomial_plan(n, used_terms(terms)):
        parent = value[mono.parent] if mono.parent else ca.SX(1.0)
        value[mono.key] = x[mono.variable] if mono.degree == 1 else parent * x[mono.variable]
    out = []
    for j in range(rows):
        total = ca.SX(0.0)
        for k in sorted(terms):
            c = terms[k][j]
            for r in np.nonzero(c)[0]:
                total = total + float(c[r]) * value[(k, int(r))]
        out.append(total)
    return ca.vertcat(*out)


def controller_function(controller, name: str) -> ca.Function:
    """``name(x) -> u``: the feedback ``u(x)`` of a :class:`~synth.controller.Controller`."""
    x = ca.SX.sym("x", controller.n)
    u = _polynomial_sx(controller.feedback_terms, x, controller.n)
    return ca.Function(name, [x], [u], ["x"], ["u"])


def value_function(controller, name: str) -> ca.Function:
    """``name(x) -> V``: the value ``V(x)`` of a :class:`~synth.controller.Controller`."""
    x = ca.SX.sym("x", controller.n)
    terms = {
        k: np.asarray(c, dtype=float).reshape(1, -1) for k, c in controller.value_terms.items()
    }
    V = _polynomial_sx(terms, x, controller.n)
    return ca.Function(name, [x], [V], ["x"], ["V"])


def dynamics_function(plant, name: str) -> ca.Function:
    """``name(x, u, p) -> xdot``: ``f(x, u, p)`` with ``p`` the parameters in declaration order."""
    x = ca.SX.sym("x", plant.n)
    u = ca.SX.sym("u", plant.m)
    params = list(plant.parameters)
    p = ca.SX.sym("p", len(params))
    symbols = {s: x[i] for i, s in enumerate(plant.states)}
    symbols.update({s: u[i] for i, s in enumerate(plant.inputs)})
    symbols.update({s: p[i] for i, s in enumerate(params)})
    xdot = sympy_to_casadi(list(plant.rhs), symbols)
    return ca.Function(name, [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


def contact_dynamics_function(plant, name: str) -> ca.Function:
    """``name(x, u, p, F) -> (xdot, g)``: the plant with its contact forces ``F`` (in the order of
    ``plant.contacts``) as inputs, ``f(x, u, p, F)`` (:attr:`~synth.plant.Plant.full_rhs`), and
    the failure margin ``g(x)`` (:func:`synth.plant.failure_margin`; ``-1`` if the plant
    declares no failure): what a simulator integrates, with friction, and stops on."""
    from synth.plant import failure_margin

    x = ca.SX.sym("x", plant.n)
    u = ca.SX.sym("u", plant.m)
    params = list(plant.parameters)
    p = ca.SX.sym("p", len(params))
    forces = plant.contact_forces
    F = ca.SX.sym("F", len(forces))
    symbols = {s: x[i] for i, s in enumerate(plant.states)}
    symbols.update({s: u[i] for i, s in enumerate(plant.inputs)})
    symbols.update({s: p[i] for i, s in enumerate(params)})
    symbols.update({s: F[i] for i, s in enumerate(forces)})
    xdot = sympy_to_casadi(list(plant.full_rhs), symbols)
    g = sp.S(-1) if plant.failure is None else failure_margin(plant.failure)
    return ca.Function(
        name, [x, u, p, F], [xdot, sympy_to_casadi(g, symbols)], ["x", "u", "p", "F"], ["xdot", "g"]
    )
