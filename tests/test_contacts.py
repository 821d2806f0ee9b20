"""A plant's declared facts: contacts, failure predicate, initial state, and facts()."""

import json

import numpy as np
import pytest
import sympy as sp

from synth import Plant, synthesize
from synth.plant import Contact, PlantError, parse_failure
from synth.plants import sipc

SYMBOLS = th, om, u, T, c = sp.symbols("th om u T c", real=True)


def _pendulum(**kwargs):
    """A damped pendulum with a joint-friction torque T: theta'' = sin(theta) - T + u."""
    rhs = [om, sp.sin(th) - c * om - T + u]
    return Plant([th, om], [u], rhs, parameters={c: 0.1}, name="pend", **kwargs)


def test_contact_force_is_zero_in_the_design_model_and_kept_in_full_rhs():
    plant = _pendulum(contacts=[Contact("joint", velocity=om, force=T)])
    assert plant.rhs == sp.ImmutableMatrix([om, sp.sin(th) - c * om + u])
    assert plant.full_rhs[1] == sp.sin(th) - c * om - T + u
    assert plant.contact_forces == (T,)
    assert plant.numeric_rhs()[1] == sp.sin(th) - 0.1 * om + u
    # synthesis of the contact plant equals synthesis of the same plant written without T
    bare = Plant([th, om], [u], [om, sp.sin(th) - c * om + u], parameters={c: 0.1})
    a = synthesize(plant, np.eye(2), [[1.0]], 3)
    b = synthesize(bare, np.eye(2), [[1.0]], 3)
    for k in a.feedback_terms:
        np.testing.assert_array_equal(a.feedback_terms[k], b.feedback_terms[k])


def test_contact_velocity_must_be_a_state_and_its_force_must_appear_in_rhs():
    with pytest.raises(PlantError, match="velocity w is not a state"):
        _pendulum(contacts=[Contact("joint", velocity=sp.Symbol("w"), force=T)])
    with pytest.raises(PlantError, match="force G does not appear in rhs"):
        _pendulum(contacts=[Contact("joint", velocity=om, force=sp.Symbol("G"))])
    with pytest.raises(PlantError, match="is a state, input or parameter"):
        _pendulum(contacts=[Contact("joint", velocity=om, force=c)])
    with pytest.raises(PlantError, match="two contacts are named"):
        _pendulum(contacts=[Contact("j", velocity=om, force=T)] * 2)
    with pytest.raises(PlantError, match="not a C identifier"):
        Contact("arm joint", velocity=om, force=T)
    with pytest.raises(PlantError, match="must be finite"):
        Contact("joint", velocity=om, force=T, parameters={"Fc": float("nan")})
    # a contact force that is not declared is an unknown symbol, as before
    with pytest.raises(PlantError, match="neither states"):
        _pendulum()


def test_failure_and_initial_state_are_checked():
    with pytest.raises(PlantError, match="not states"):
        _pendulum(contacts=[Contact("j", velocity=om, force=T)], failure=sp.Abs(c) > 1)
    with pytest.raises(PlantError, match="sympy Boolean"):
        _pendulum(contacts=[Contact("j", velocity=om, force=T)], failure=th + 1)
    with pytest.raises(PlantError, match="1 entries for 2 states"):
        _pendulum(contacts=[Contact("j", velocity=om, force=T)], initial_state=[0.1])


def test_facts_are_json_and_the_failure_string_parses_back_to_the_same_predicate():
    plant = sipc()
    facts = json.loads(json.dumps(plant.facts()))
    assert [s["name"] for s in facts["states"]] == ["X", "theta", "Xdot", "thetadot"]
    assert facts["inputs"] == [{"name": "u", "unit": "N"}]
    assert {p["name"]: (p["default"], p["unit"]) for p in facts["parameters"]} == {
        "M1": (0.815, "kg"),
        "M2": (0.210, "kg"),
        "l": (0.305, "m"),
        "g": (9.81, "m/s^2"),
    }
    (contact,) = facts["contacts"]
    assert (contact["name"], contact["velocity"], contact["force"]) == ("cart", "Xdot", "F")
    assert contact["parameters"]["Fc"] == 0.431 and contact["parameters"]["sigma0"] == 121.0
    assert facts["initial_state"] == [0.0, 0.3488, 0.0, 0.0]
    failure = parse_failure(facts["failure"], plant.states)
    assert failure == plant.failure
    theta = plant.states[1]
    assert bool(failure.subs(theta, 1.6)) and not bool(failure.subs(theta, -1.5))


def test_parse_failure_evaluates_nothing():
    x, y = sp.symbols("x y")
    both = parse_failure("(Abs(x) > pi/2) | (y**2 >= 4) & ~(x < -1)", [x, y])
    assert both == sp.Or(sp.Abs(x) > sp.pi / 2, sp.And(y**2 >= 4, sp.Not(x < -1)))
    for text in ("__import__('os').system('true')", "x.__class__ > 1", "open('f') > 1", "z > 1"):
        with pytest.raises(PlantError):
            parse_failure(text, [x, y])
    with pytest.raises(PlantError, match="not a condition"):
        parse_failure("x + 1", [x, y])


def _renamed(plant, name, **changes):
    fields = dict(
        parameters=plant.parameters,
        units=plant.units,
        contacts=plant.contacts,
        failure=plant.failure,
        initial_state=plant.initial_state,
    )
    fields.update(changes)
    return Plant(plant.states, plant.inputs, plant.full_rhs, name=name, **fields)


def test_the_closed_loop_kernel_reads_the_contact_from_the_plant_not_its_name():
    """Any plant whose contact forces enter its dynamics affinely gets a kernel (issue 13):
    renamed, without contacts, or with a force entering other than as u - F; a force entering
    nonlinearly is refused with one line."""
    from synth.emit.closed_loop import kernel_refusal

    own = _renamed(sipc(), "my_cart_pendulum")
    assert kernel_refusal(own) is None
    (F,) = own.contact_forces
    with pytest.raises(PlantError, match="neither states"):
        _renamed(sipc(), "sipc", contacts=())  # F undeclared: an unknown symbol
    frictionless = Plant(own.states, own.inputs, own.rhs, own.parameters, name="sipc")
    assert kernel_refusal(frictionless) is None
    theta = own.states[1]

    def with_extra(term):
        return Plant(
            own.states, own.inputs, own.full_rhs + sp.Matrix([0, 0, 0, term]), own.parameters,
            contacts=own.contacts, failure=own.failure,
        )  # fmt: skip

    assert kernel_refusal(with_extra(F * theta)) is None  # affine in F: the kernel takes it
    assert "do not enter affinely" in kernel_refusal(with_extra(F**2))


def test_viscous_design_is_simulated_on_the_frictionless_plant():
    from synth.emit.closed_loop import simulated_plant
    from synth.plants import sipc_viscous

    sim = simulated_plant(sipc_viscous())
    assert sim.parameter_names == ("M1", "M2", "l", "g")
    point = dict(zip(sipc().states, (0.1, 0.3, -0.4, 0.7), strict=True))
    point.update({sipc().inputs[0]: 0.9})
    a = sp.Matrix(sim.numeric_rhs()).subs(point)
    b = sp.Matrix(sipc().numeric_rhs()).subs(point)
    assert max(abs(float(e)) for e in a - b) < 1e-12
