"""The validity radius of a design (issue 11, defect 8): the HJB residual along rays.

Oracle: the residual ratio is recomputed here by hand at the reported extent (below the
fraction) and at ten times it (above), with the plant's own sympy right-hand side.
"""

import json

import numpy as np
import pytest
import sympy as sp

from synth import plants, synthesize, validity
from synth.cli import main as synth_main

HEAVY_Q, HEAVY_R = np.diag([1e8, 1.0, 1.0, 1.0]), [[1e-8]]


@pytest.fixture(scope="module")
def sipc():
    return plants.sipc()


def _ratio_on_theta_axis(ctrl, plant, theta):
    """|H| / (|dV f| + x'Qx + u'Ru) at x = (0, theta, 0, 0), by hand."""
    f = sp.lambdify(plant.states + plant.inputs, list(plant.numeric_rhs()), "numpy")
    x = np.array([0.0, theta, 0.0, 0.0])
    u = ctrl.feedback(x)
    drift = float(ctrl.value_gradient(x) @ np.array(f(*x, *u), dtype=float))
    cost = float(x @ ctrl.Q @ x + u @ ctrl.R @ u)
    return abs(drift + cost) / (abs(drift) + cost)


def test_heavy_weights_are_trusted_to_about_a_milliradian_and_warned_about(sipc):
    ctrl = synthesize(sipc, HEAVY_Q, HEAVY_R, 3)
    v = validity.estimate(ctrl, sipc)
    assert 5e-4 < v.extent["theta"] < 5e-3  # the issue: "about 1e-3 rad"
    assert v.bounded and v.warning is not None and "check the weights" in v.warning
    theta = v.extent["theta"]
    assert _ratio_on_theta_axis(ctrl, sipc, theta) < validity.RESIDUAL_FRACTION
    assert _ratio_on_theta_axis(ctrl, sipc, 10 * theta) > validity.RESIDUAL_FRACTION


@pytest.mark.parametrize("degree", [1, 3, 5])
def test_the_default_design_is_trusted_beyond_the_papers_angle_and_not_warned(sipc, degree):
    ctrl = synthesize(sipc, np.eye(4), [[1.0]], degree)
    v = validity.estimate(ctrl, sipc)
    assert v.warning is None
    assert v.extent["theta"] > 0.25  # the paper starts at 0.3488 rad
    assert _ratio_on_theta_axis(ctrl, sipc, v.extent["theta"]) < validity.RESIDUAL_FRACTION


def test_synth_records_prints_and_warns_about_the_radius(tmp_path, capsys):
    """Q = diag(1e3, 1, 1, 1), R = 1e-3: trusted to |X| <= 0.07 m (a tenth of the typical 1 m
    is 0.1). The CLI writes exact coefficients, whose rounding is not decided for the heavier
    1e8 / 1e-8 design: that one is checked through the API above."""
    out = tmp_path / "heavy"
    argv = ["sipc", "--degree", "3", "--q", "1e3,1,1,1", "--r", "1e-3", "--out", str(out)]
    assert synth_main(argv) == 0
    captured = capsys.readouterr()
    assert "validity: series trusted to" in captured.out
    warning = [line for line in captured.err.splitlines() if line.startswith("synth: warning:")]
    assert len(warning) == 1 and "check the weights" in warning[0]
    doc = json.loads((out / "sipc_noc3.coefficients.json").read_text())
    extent = doc["validity"]["extent"]
    assert extent["X"] < 0.1 < extent["theta"] < 0.35 and doc["validity"]["warning"]
    assert synth_main(["show", str(out / "sipc_noc3")]) == 0
    shown = capsys.readouterr()
    assert "|X| <= 0.07" in shown.out and "check the weights" in shown.err


def test_the_generated_default_set_carries_a_radius_and_no_warning():
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "generated"
    for name in ("sipc_lqr", "sipc_noc3", "sipc_noc5"):
        doc = json.loads((folder / f"{name}.coefficients.json").read_text())
        assert doc["validity"]["warning"] is None and doc["validity"]["extent"]["theta"] > 0.25
