"""Single inverted pendulum on a cart, eq. (1) of the paper (design model: no friction).

State ``x = [X, theta, Xdot, thetadot]`` (cart position, pendulum angle with theta = 0 upright,
their rates); input ``u`` = force on the cart. In simulation the friction force ``F`` enters as
``u - F``, exactly where eq. (1) has it.

    (M1 + M2) Xdd + M2 l cos(theta) thetadd - M2 l thetadot^2 sin(theta) = u
    (4/3) M2 l^2 thetadd - M2 g l sin(theta) + M2 l Xdd cos(theta) = 0

Parameters (Table 1): M1 = 0.815 kg cart, M2 = 0.210 kg pendulum, l = 0.305 m pivot to centre
of mass, g = 9.81 m/s^2.

Declared facts: the cart-ground contact ``cart`` (sliding velocity ``Xdot``, friction force
``F`` entering as ``u - F``; default friction parameters of Table 2, as in ``sim/friction.py``),
the failure predicate ``|theta| > pi/2`` (the pendulum has fallen) and the paper's initial state
``(0, 0.3488, 0, 0)`` (20 degrees, Figs. 3-8).
"""

from __future__ import annotations

import sympy as sp

from synth.plant import Contact, Plant

__all__ = ["sipc", "sipc_viscous", "STATE_ORDER", "TABLE_2_FRICTION"]

STATE_ORDER = ("X", "theta", "Xdot", "thetadot")

#: Table 2 of the paper: Coulomb and static levels (N), Stribeck velocity (m/s), viscous
#: coefficient (N s/m), LuGre bristle stiffness (N/m) and damping (N s/m).
TABLE_2_FRICTION = {
    "Fc": 0.431,
    "Fs": 0.844,
    "vs": 0.105,
    "Fv": 3.0,
    "sigma0": 121.0,
    "sigma1": 70.0,
}


def sipc() -> Plant:
    """The SIPC plant with Table 1 defaults; accelerations solved from the 2x2 mass matrix."""
    return _sipc(viscous=False)


def sipc_viscous() -> Plant:
    """SIPC with the smooth viscous part of the friction in the design model.

    The cart force is ``u - Fv Xdot`` (``Fv = 3 N s/m``, Table 2); the Coulomb/Stribeck/LuGre
    parts stay out of the design. NOTES.md: the paper designs on the frictionless plant (the
    default, :func:`sipc`); this is the named alternative. Parameters ``(M1, M2, l, g, Fv)``.
    """
    return _sipc(viscous=True)


def _sipc(viscous: bool) -> Plant:
    X, theta, Xdot, thetadot = sp.symbols("X theta Xdot thetadot", real=True)
    u = sp.Symbol("u", real=True)
    M1, M2, l, g = sp.symbols("M1 M2 l g", positive=True)
    Fv = sp.Symbol("Fv", nonnegative=True)
    F = sp.Symbol("F", real=True)  # cart-ground friction: a contact force, 0 in the design
    force = (u - Fv * Xdot if viscous else u) - F
    mass = sp.Matrix(
        [
            [M1 + M2, M2 * l * sp.cos(theta)],
            [M2 * l * sp.cos(theta), sp.Rational(4, 3) * M2 * l**2],
        ]
    )
    forcing = sp.Matrix([force + M2 * l * thetadot**2 * sp.sin(theta), M2 * g * l * sp.sin(theta)])
    det = sp.factor(mass.det())
    adj = mass.adjugate()
    Xdd, thetadd = (sp.simplify(e / det) for e in adj * forcing)
    parameters = {M1: 0.815, M2: 0.210, l: 0.305, g: 9.81}
    units = {X: "m", theta: "rad", Xdot: "m/s", thetadot: "rad/s", u: "N", F: "N"}
    units.update({M1: "kg", M2: "kg", l: "m", g: "m/s^2"})
    if viscous:
        parameters[Fv] = 3.0
        units[Fv] = "N*s/m"
    return Plant(
        states=[X, theta, Xdot, thetadot],
        inputs=[u],
        rhs=sp.Matrix([Xdot, thetadot, Xdd, thetadd]),
        parameters=parameters,
        name="sipc_viscous" if viscous else "sipc",
        units=units,
        contacts=[Contact("cart", velocity=Xdot, force=F, parameters=TABLE_2_FRICTION)],
        failure=sp.Abs(theta) > sp.pi / 2,
        initial_state=(0.0, 0.3488, 0.0, 0.0),
        # the paper's initial angle (0.3488 rad); a metre of track, 1 m/s, 1 rad/s
        typical={X: 1.0, theta: 0.35, Xdot: 1.0, thetadot: 1.0},
    )
