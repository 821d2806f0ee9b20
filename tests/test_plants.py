"""Plant declarations: the SIPC equations against an independent Lagrangian derivation."""

import pytest
import sympy as sp

from synth import Plant
from synth.plant import PlantError
from synth.plants import sipc, two_input


def test_sipc_equations_match_euler_lagrange_derivation():
    plant = sipc()
    X, theta, Xdot, thetadot = plant.states
    (u,) = plant.inputs
    (F,) = plant.contact_forces  # cart-ground friction, entering as u - F (eq. (1))
    M1, M2, l, g = plant.parameters
    t = sp.Symbol("t")
    q1, q2 = sp.Function("q1")(t), sp.Function("q2")(t)
    # Pendulum as a uniform rod: centre of mass at distance l, inertia about it (1/3) M2 l^2,
    # so the inertia about the pivot is (4/3) M2 l^2, as in eq. (1). theta = 0 upright.
    xc, yc = q1 + l * sp.sin(q2), l * sp.cos(q2)
    T = (
        M1 * q1.diff(t) ** 2 / 2
        + M2 * (xc.diff(t) ** 2 + yc.diff(t) ** 2) / 2
        + sp.Rational(1, 6) * M2 * l**2 * q2.diff(t) ** 2
    )
    Lag = T - M2 * g * yc
    eqs = [Lag.diff(q.diff(t)).diff(t) - Lag.diff(q) - force for q, force in [(q1, u - F), (q2, 0)]]
    acc = sp.solve(eqs, [q1.diff(t, 2), q2.diff(t, 2)], dict=True)[0]
    subs = {q1.diff(t): Xdot, q2.diff(t): thetadot}
    subs_q = {q1: X, q2: theta}
    Xdd = acc[q1.diff(t, 2)].subs(subs).subs(subs_q)
    thetadd = acc[q2.diff(t, 2)].subs(subs).subs(subs_q)
    assert sp.simplify(plant.full_rhs[2] - Xdd) == 0
    assert sp.simplify(plant.full_rhs[3] - thetadd) == 0
    assert plant.full_rhs[0] == Xdot and plant.full_rhs[1] == thetadot
    assert plant.rhs == plant.full_rhs.subs(F, 0)  # the design model: no friction


def test_sipc_defaults_are_table_1():
    plant = sipc()
    assert plant.state_names == ("X", "theta", "Xdot", "thetadot")
    assert dict(zip(plant.parameter_names, plant.parameters.values(), strict=True)) == {
        "M1": 0.815,
        "M2": 0.210,
        "l": 0.305,
        "g": 9.81,
    }


def test_plant_rejects_unknown_symbols_and_wrong_shapes():
    x, u, c = sp.symbols("x u c")
    with pytest.raises(PlantError, match="neither states"):
        Plant([x], [u], [x + c * u])
    with pytest.raises(PlantError, match="rows"):
        Plant([x], [u], [x, u])
    with pytest.raises(PlantError, match="unknown parameter"):
        two_input().resolve_parameters({"zz": 1.0})


def test_viscous_design_model_adds_minus_fv_xdot_to_the_cart_force():
    from synth.plants import sipc_viscous

    plain, viscous = sipc(), sipc_viscous()
    X, theta, Xdot, thetadot = plain.states
    (u,) = plain.inputs
    Fv = next(s for s in viscous.parameters if str(s) == "Fv")
    assert viscous.parameters[Fv] == 3.0
    shifted = plain.rhs.subs(u, u - Fv * Xdot)
    assert sp.simplify(viscous.rhs - shifted) == sp.zeros(4, 1)
