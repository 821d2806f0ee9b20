"""The Furuta and DIPC library plants against independent sympy.physics.mechanics derivations."""

import json

import numpy as np
import pytest
import sympy as sp

from synth.plant import parse_failure
from synth.plants import BUILTIN, dipc, furuta
from synth.plants.dipc import BOGDANOV_2004
from synth.plants.furuta import QUBE_SERVO_2
from synth.plants.mechanical import cart_pendulum, furuta_mechanics


def _assert_same_taylor_terms(a, b, degree):
    assert a.state_names == b.state_names and a.input_names == b.input_names
    ta, tb = a.taylor_terms(degree), b.taylor_terms(degree)
    for k in range(degree + 1):
        np.testing.assert_allclose(ta[k], tb[k], rtol=0, atol=1e-12 * max(1.0, np.abs(tb[k]).max()))


def _same_matrices(a, b):
    """a == b symbolically once the parameter symbols are matched by name."""
    by_name = {str(s): s for s in b.free_symbols}
    a = a.xreplace({s: by_name.get(str(s), s) for s in a.free_symbols})
    return sp.simplify(sp.Matrix(a) - sp.Matrix(b)) == sp.zeros(*a.shape)


def test_dipc_equations_of_bogdanov_match_a_lagrange_derivation_from_bodies():
    hand, derived = dipc(), cart_pendulum(2)
    assert _same_matrices(derived.mass_matrix, hand.mass_matrix)
    assert _same_matrices(derived.forcing, hand.forcing)  # with the contact force F
    _assert_same_taylor_terms(hand, derived, 5)


def test_furuta_workbook_equations_match_a_kane_derivation_from_bodies():
    hand, derived = furuta(), furuta_mechanics()
    assert _same_matrices(derived.mass_matrix, hand.mass_matrix)
    assert _same_matrices(derived.forcing, hand.forcing)
    _assert_same_taylor_terms(hand, derived, 5)


def test_furuta_linearisation_is_the_published_upright_model():
    """A, B of the QUBE-Servo 2 rotary pendulum about the upright position written out by hand
    (Delta = J_t J_a - b^2; the equations of motion linearised at alpha = 0 by hand)."""
    p = QUBE_SERVO_2
    lp = p["Lp"] / 2
    Ja = p["mp"] * p["Lp"] ** 2 / 3
    Jt = p["Jm"] + p["Jh"] + p["mr"] * p["Lr"] ** 2 / 3 + p["mp"] * p["Lr"] ** 2
    b, h = p["mp"] * p["Lr"] * lp, p["mp"] * p["g"] * lp
    d, kv = p["Dr"] + p["kt"] * p["km"] / p["Rm"], p["kt"] / p["Rm"]
    delta = Jt * Ja - b**2
    A = np.array(
        [
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [0, b * h / delta, -Ja * d / delta, -b * p["Dp"] / delta],
            [0, Jt * h / delta, -b * d / delta, -Jt * p["Dp"] / delta],
        ]
    )
    B = np.array([0, 0, Ja * kv / delta, b * kv / delta])
    F1 = furuta().taylor_terms(1)[1]
    np.testing.assert_allclose(F1[:, :4], A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(F1[:, 4], B, rtol=1e-12)


def test_library_plants_declare_their_facts():
    assert BUILTIN["furuta"] is furuta and BUILTIN["dipc"] is dipc
    f, d = furuta(), dipc()
    assert f.state_names == ("theta", "alpha", "thetadot", "alphadot")
    assert f.input_names == ("Vm",) and f.units[f.inputs[0]] == "V"
    assert [(c.name, str(c.velocity), str(c.force)) for c in f.contacts] == [
        ("arm", "thetadot", "T"),
        ("pendulum", "alphadot", "Tp"),
    ]
    assert d.state_names == ("x", "theta1", "theta2", "xdot", "theta1dot", "theta2dot")
    assert [(c.name, str(c.velocity), str(c.force)) for c in d.contacts] == [("cart", "xdot", "F")]
    assert {str(s): v for s, v in f.parameters.items()} == QUBE_SERVO_2
    assert {str(s): v for s, v in d.parameters.items()} == BOGDANOV_2004
    t1, t2 = d.states[1:3]
    assert bool(d.failure.subs({t1: 0.1, t2: 1.6})) and not bool(d.failure.subs({t1: 1, t2: 1}))
    for plant in (f, d):  # the manifest's form: JSON, the failure read back without eval
        facts = json.loads(json.dumps(plant.facts()))
        assert parse_failure(facts["failure"], plant.states) == plant.failure
        assert [c["name"] for c in facts["contacts"]] == [c.name for c in plant.contacts]


@pytest.mark.parametrize("make", [furuta, dipc], ids=["furuta", "dipc"])
def test_library_plants_synthesise_and_their_feedback_stabilises_the_linearisation(make):
    from synth import synthesize

    plant = make()
    ctrl = synthesize(plant, np.eye(plant.n), [[1.0]], 3)
    F1 = plant.taylor_terms(1)[1]
    A, B = F1[:, : plant.n], F1[:, plant.n :]
    assert np.linalg.eigvals(A + B @ ctrl.K).real.max() < 0
    assert np.linalg.eigvals(A).real.max() > 0  # upright: open-loop unstable


def test_weights_of_the_wrong_size_name_the_size_the_plant_needs():
    from synth import synthesize
    from synth.errors import WeightError

    plant = dipc()
    with pytest.raises(WeightError, match="Q must be 6x6, got 4x4"):
        synthesize(plant, np.eye(4), [[1.0]], 1)
    with pytest.raises(WeightError, match="R must be 1x1, got 2x2"):
        synthesize(plant, np.eye(6), np.eye(2), 1)
