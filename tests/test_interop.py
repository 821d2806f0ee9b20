"""python-control interop: Plant.to_iosystem and Controller.to_iosystem."""

import numpy as np
import pytest

control = pytest.importorskip("control")

from synth import synthesize  # noqa: E402
from synth.plants import BUILTIN  # noqa: E402


def _weights(plant):
    Q = np.diag(np.linspace(1.0, 2.0, plant.n))
    R = np.eye(plant.m) * 0.5
    return Q, R


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_lqr_part_equals_control_lqr_on_control_linearisation(name):
    """Same cost ∫ x'Qx + u'Ru (no 1/2) in both; python-control writes u = -Kx, we u = Kx.
    A, B come from python-control's own finite-difference linearisation of to_iosystem()."""
    plant = BUILTIN[name]()
    Q, R = _weights(plant)
    ctrl = synthesize(plant, Q, R, 1)
    sys = plant.to_iosystem()
    assert sys.ninputs == plant.m + len(plant.contacts)
    lin = control.linearize(sys, np.zeros(plant.n), np.zeros(sys.ninputs))
    A, B = lin.A, lin.B[:, : plant.m]
    F1 = plant.taylor_terms(1)[1]
    np.testing.assert_allclose(A, F1[:, : plant.n], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(B, F1[:, plant.n :], rtol=1e-5, atol=1e-6)
    K, S, _ = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(ctrl.K, -K, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(ctrl.P, S, rtol=1e-4, atol=1e-6)


def test_contact_forces_are_extra_inputs_entering_as_u_minus_f():
    plant = BUILTIN["sipc"]()
    sys = plant.to_iosystem()
    assert sys.input_labels == ["u", "F"] and sys.state_labels == list(plant.state_names)
    x = np.array([0.1, 0.2, -0.3, 0.4])
    np.testing.assert_allclose(sys.dynamics(0, x, [0.7, 0.2]), sys.dynamics(0, x, [0.5, 0.0]))


def test_closed_loop_of_the_two_iosystems_settles_the_sipc():
    plant = BUILTIN["sipc"]()
    ctrl = synthesize(plant, np.eye(4), [[1.0]], 3)
    law = ctrl.to_iosystem()
    assert law.input_labels == list(plant.state_names) and law.output_labels == ["u"]
    x = np.array([0.1, 0.2, 0.0, -0.1])
    np.testing.assert_allclose(law.output(0, [], x), ctrl.feedback(x))
    loop = control.interconnect(
        [plant.to_iosystem(), law],
        connections=[["sipc.u", f"{law.name}.u"]]
        + [[f"{law.name}.{s}", f"sipc.{s}"] for s in plant.state_names],
        inplist=["sipc.F"],
        outlist=[f"sipc.{s}" for s in plant.state_names],
    )
    t = np.linspace(0.0, 10.0, 201)
    response = control.input_output_response(loop, t, 0.0, X0=[0.0, 0.3, 0.0, 0.0])
    assert np.abs(response.states[:, -1]).max() < 1e-2
