"""The validity radius of a design (issue 11, defect 8): the HJB residual along rays.

Oracle: the residual ratio is recomputed here by hand at the reported extent (below the
fraction) and at ten times it (above), with the plant's own sympy right-hand side.
"""

import json
import warnings

import numpy as np
import pytest
import sympy as sp

from synth import plants, synthesize, validity
from synth.cli import main as synth_main
from synth.errors import SynthesisError, ValidityWarning
from synth.generate import coefficients_document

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
    with pytest.warns(ValidityWarning, match="check the weights"):
        ctrl = synthesize(sipc, HEAVY_Q, HEAVY_R, 3)
    v = ctrl.validity  # synthesize estimated it (issue 11: the Controller carries it)
    assert v == validity.estimate(ctrl, sipc)
    assert 5e-4 < v.extent["theta"] < 5e-3  # the issue: "about 1e-3 rad"
    assert v.bounded and v.warning is not None and "check the weights" in v.warning
    theta = v.extent["theta"]
    assert _ratio_on_theta_axis(ctrl, sipc, theta) < validity.RESIDUAL_FRACTION
    assert _ratio_on_theta_axis(ctrl, sipc, 10 * theta) > validity.RESIDUAL_FRACTION


@pytest.mark.parametrize("degree", [1, 3, 5])
def test_the_default_design_is_trusted_beyond_the_papers_angle_and_not_warned(sipc, degree):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ValidityWarning)
        ctrl = synthesize(sipc, np.eye(4), [[1.0]], degree)
    v = ctrl.validity
    assert isinstance(v, validity.Validity) and v.bounded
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
    assert "ValidityWarning" not in captured.err  # said once, by the CLI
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


def test_the_radius_can_be_skipped_forced_and_is_dropped_by_truncation(sipc, monkeypatch):
    assert synthesize(sipc, np.eye(4), [[1.0]], 3, validity=False).validity is None
    ctrl = synthesize(sipc, np.eye(4), [[1.0]], 3)
    assert ctrl.truncated(1).validity is None  # the estimate was of the degree-3 series
    # by default only while the scan stays within MAX_SCAN monomial values (degrees 2-4)
    assert validity.scan_size(4, 3) == (2 * 4 + validity.RANDOM_RAYS) * 51 * (10 + 20 + 35)
    monkeypatch.setattr(validity, "MAX_SCAN", validity.scan_size(4, 3) - 1)
    assert synthesize(sipc, np.eye(4), [[1.0]], 3).validity is None
    assert synthesize(sipc, np.eye(4), [[1.0]], 3, validity=True).validity == ctrl.validity
    with pytest.raises(SynthesisError, match="validity must be None, True or False"):
        synthesize(sipc, np.eye(4), [[1.0]], 3, validity="yes")


def test_the_coefficients_file_records_the_controllers_radius(sipc):
    ctrl = synthesize(sipc, np.eye(4), [[1.0]], 3)
    doc = coefficients_document(ctrl, "noc3")
    assert doc["validity"] == ctrl.validity.as_dict()
    assert "validity" not in coefficients_document(
        synthesize(sipc, np.eye(4), [[1.0]], 3, validity=False), "noc3"
    )
