"""Double inverted pendulum on a cart (DIPC), after Bogdanov (2004).

State ``x = [x, theta1, theta2, xdot, theta1dot, theta2dot]``: the cart position, the angles of
the two links from the vertical (each absolute, ``0`` upright), their rates. Input ``u``, the
force on the cart; the cart-ground contact ``cart`` (sliding velocity ``xdot``) takes the
friction force ``F`` entering as ``u - F``. Uniform links (centres of mass at ``l_i = L_i / 2``,
inertias ``I_i = m_i L_i^2 / 12``); eq. (2.1)-(2.3) of the source,
``D(theta) theta'' + C(theta, theta') theta' + G(theta) = H (u - F)``:

    D = [[d1, d2 cos t1, d3 cos t2], [d2 cos t1, d4, d5 cos(t1 - t2)],
         [d3 cos t2, d5 cos(t1 - t2), d6]]
    C = [[0, -d2 sin t1 t1', -d3 sin t2 t2'], [0, 0, d5 sin(t1 - t2) t2'],
         [0, -d5 sin(t1 - t2) t1', 0]]
    G = [0, -f1 sin t1, -f2 sin t2],  H = [1, 0, 0]'

    d1 = m0 + m1 + m2, d2 = (m1/2 + m2) L1, d3 = m2 L2 / 2, d4 = (m1/3 + m2) L1^2,
    d5 = m2 L1 L2 / 2, d6 = m2 L2^2 / 3, f1 = (m1/2 + m2) L1 g, f2 = m2 L2 g / 2.

Parameters: ``m0 = 1.5`` kg (cart), ``m1 = 0.5`` kg, ``m2 = 0.75`` kg, ``L1 = 0.5`` m,
``L2 = 0.75`` m, ``g = 9.8`` m/s^2: A. Bogdanov, *Optimal Control of a Double Inverted Pendulum
on a Cart*, Technical Report CSE-04-006, OGI School of Science and Engineering, OHSU, 2004,
section 2 (the parameters of its simulations).
"""

from __future__ import annotations

import sympy as sp

from synth.plant import Contact, Plant

__all__ = ["dipc", "bogdanov_matrices", "BOGDANOV_2004"]

#: Bogdanov (2004), section 2: masses (kg), link lengths (m), gravity (m/s^2).
BOGDANOV_2004 = {"m0": 1.5, "m1": 0.5, "m2": 0.75, "L1": 0.5, "L2": 0.75, "g": 9.8}


def bogdanov_matrices(t1, t2, t1d, t2d, p):
    """``D(theta)``, ``C(theta, theta')``, ``G(theta)`` of eqs. (2.1)-(2.3) (module docstring) in
    the absolute link angles ``t1``, ``t2`` and their rates, parameters ``p`` (name -> symbol)."""
    m0, m1, m2, L1, L2, g = (p[name] for name in BOGDANOV_2004)
    d1, d2, d3 = m0 + m1 + m2, (m1 / 2 + m2) * L1, m2 * L2 / 2
    d4, d5, d6 = (m1 / 3 + m2) * L1**2, m2 * L1 * L2 / 2, m2 * L2**2 / 3
    f1, f2 = (m1 / 2 + m2) * L1 * g, m2 * L2 * g / 2
    D = sp.Matrix(
        [
            [d1, d2 * sp.cos(t1), d3 * sp.cos(t2)],
            [d2 * sp.cos(t1), d4, d5 * sp.cos(t1 - t2)],
            [d3 * sp.cos(t2), d5 * sp.cos(t1 - t2), d6],
        ]
    )
    C = sp.Matrix(
        [
            [0, -d2 * sp.sin(t1) * t1d, -d3 * sp.sin(t2) * t2d],
            [0, 0, d5 * sp.sin(t1 - t2) * t2d],
            [0, -d5 * sp.sin(t1 - t2) * t1d, 0],
        ]
    )
    G = sp.Matrix([0, -f1 * sp.sin(t1), -f2 * sp.sin(t2)])
    return D, C, G


def dipc() -> Plant:
    """The DIPC of Bogdanov (2004) (module docstring) as a mass-matrix plant, failure
    ``|theta1| > pi/2 or |theta2| > pi/2``."""
    x, t1, t2 = sp.symbols("x theta1 theta2", real=True)
    xd, t1d, t2d = sp.symbols("xdot theta1dot theta2dot", real=True)
    u, F = sp.symbols("u F", real=True)
    p = {name: sp.Symbol(name, positive=True) for name in BOGDANOV_2004}
    m0, m1, m2, L1, L2, g = p.values()
    D, C, G = bogdanov_matrices(t1, t2, t1d, t2d, p)
    H = sp.Matrix([1, 0, 0])
    forcing = H * (u - F) - C * sp.Matrix([xd, t1d, t2d]) - G
    units = {x: "m", t1: "rad", t2: "rad", xd: "m/s", t1d: "rad/s", t2d: "rad/s"}
    units.update({u: "N", F: "N", m0: "kg", m1: "kg", m2: "kg", L1: "m", L2: "m", g: "m/s^2"})
    return Plant.from_mass_matrix(
        [x, t1, t2],
        [xd, t1d, t2d],
        D,
        forcing,
        [u],
        parameters={p[name]: value for name, value in BOGDANOV_2004.items()},
        name="dipc",
        units=units,
        contacts=[Contact("cart", velocity=xd, force=F)],
        failure=(sp.Abs(t1) > sp.pi / 2) | (sp.Abs(t2) > sp.pi / 2),
    )
