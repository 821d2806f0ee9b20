"""The examples in examples/ run at smoke size and show what they claim."""

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_burgers_degree_3_law_lowers_the_cost_and_its_value_predicts_it():
    out = _load("burgers").main(["--n", "16", "--degree", "3", "--amplitude", "0.5"])
    lqr, cubic = out["results"]["LQR"], out["results"]["degree 3"]
    assert lqr["status"] == cubic["status"] == "ok"
    assert lqr["final_norm"] < 1e-3 and cubic["final_norm"] < 1e-3
    assert out["reduction"] > 0.0
    # V(z0) of the degree-3 law is the optimal cost to order 4: its own closed loop's cost
    # is close to it, much closer than the LQR's x'Px is to the LQR loop's cost
    assert cubic["cost"] == pytest.approx(cubic["predicted"], rel=0.01)
    assert abs(cubic["cost"] - cubic["predicted"]) < 0.2 * abs(lqr["cost"] - lqr["predicted"])


def test_furuta_example_designs_simulates_with_joint_friction_and_maps_a_region(tmp_path):
    out = _load("furuta").main(["--smoke", "--out", str(tmp_path)])
    # LuGre at the arm, a viscous pendulum joint (Classic, Fc = 0): the kernel runs both
    assert out["status"] == "ok" and out["engine"] == "compiled"
    assert abs(out["final_alpha"]) < 0.05  # from 0.2 rad, with LuGre at the arm joint
    assert 0.0 < out["max_arm_friction"] <= 1.5 * 3e-3  # the arm joint's friction acted
    assert out["roa_origin"] and 0.0 < out["roa_fraction"] <= 1.0
    assert (tmp_path / "roa.png").stat().st_size > 0
    assert (tmp_path / "design" / "manifest.json").is_file()


def test_dipc_in_joint_coordinates_is_bogdanovs_dipc_after_the_change_of_variables():
    """``examples/dipc.py:dipc_joints`` (phi = theta2 - theta1) linearises to the library DIPC's
    ``A, B`` transformed by ``S = blockdiag(T^-1, T^-1)``: ``S A S^-1``, ``S B``."""
    import numpy as np

    from synth.plants import dipc

    joints = _load("dipc").dipc_joints()
    absolute = dipc()
    T = np.array([[1.0, 0, 0], [0, 1, 0], [0, 1, 1]])
    S = np.kron(np.eye(2), np.linalg.inv(T))
    lin_abs, lin_rel = (p.taylor_terms(1)[1] for p in (absolute, joints))
    A, B = lin_abs[:, :6], lin_abs[:, 6:]
    np.testing.assert_allclose(lin_rel[:, :6], S @ A @ np.linalg.inv(S), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin_rel[:, 6:], S @ B, rtol=1e-12, atol=1e-12)
    assert [c.name for c in joints.contacts] == ["cart", "joint1", "joint2"]


def test_dipc_example_sticks_and_slips_at_three_contacts_and_maps_a_region(tmp_path):
    out = _load("dipc").main(["--smoke", "--out", str(tmp_path)])
    assert out["status"] == "ok" and out["contacts"] == ["cart", "joint1", "joint2"]
    assert out["mode_switches"] > 0  # true stick-slip somewhere
    limits = [0.5, 0.02, 0.02]  # Coulomb at the cart, Fs at the joints
    assert all(
        0.0 < f <= lim * (1 + 1e-9) for f, lim in zip(out["max_friction"], limits, strict=True)
    )
    assert out["roa_origin"] and (tmp_path / "roa.png").stat().st_size > 0
