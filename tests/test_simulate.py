"""Closed-loop harness (sim.simulate): oracles independent of the harness's own code paths.

Linear oracles use A, B from a central finite-difference linearisation of the loaded CasADi
dynamics Function and K from the controller's coefficients file, not sim.plant/sim.controllers.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import casadi
import numpy as np
import pytest
from scipy.linalg import expm

from sim.artifacts import ArtifactError, generated_dir
from sim.simulate import prepare, simulate

GENERATED = generated_dir()
P_DESIGN = np.array([0.815, 0.21, 0.305, 9.81])
# Weights whose LQR shows a limit cycle under classic, exponential and LuGre friction
# (amplitude ~0.1 m, period ~3.5 s from theta0 = 0.2325), found by a sweep of Q and R.
LIMIT_CYCLE_Q = (100.0, 1.0, 1.0, 1.0)


def _dynamics():
    return casadi.Function.load(str(GENERATED / "sipc_dynamics.casadi"))


def _linearisation(p=P_DESIGN, h=1e-6):
    f = _dynamics()

    def xdot(x, u):
        return np.asarray(f(x, u, p)).ravel()

    A = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        A[:, j] = (xdot(e, 0.0) - xdot(-e, 0.0)) / (2 * h)
    B = ((xdot(np.zeros(4), h) - xdot(np.zeros(4), -h)) / (2 * h)).reshape(4, 1)
    return A, B


def _gain(name="sipc_lqr"):
    doc = json.loads((GENERATED / f"{name}.coefficients.json").read_text())
    return np.array(doc["K"], dtype=float)  # u = K x (generated/README.md)


def test_frictionless_lqr_matches_linear_closed_form_for_small_x0():
    A, B = _linearisation()
    K = _gain()
    x0 = np.array([0.0, 1e-4, 0.0, 0.0])
    res = simulate("lqr", "none", x0=x0, t_final=5.0)
    assert res.status == "ok"
    expected = np.array([expm((A + B @ K) * t) @ x0 for t in res.t[::100]])
    np.testing.assert_allclose(res.x[::100], expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.u[::100, 0], expected @ K[0], rtol=0, atol=1e-8)


def test_disturbance_pulse_splits_integration_and_matches_linear_response():
    A, B = _linearisation()
    K = _gain()
    amplitude, start, end = 1e-4, 1.0, 2.0
    res = simulate(
        "lqr",
        "none",
        x0=(0, 0, 0, 0),
        t_final=4.0,
        disturbance=f"pulse:{start}:{end}:{amplitude}",
        engine="reference",  # inspects the reference integrator's raw steps
    )
    raw = res.solution.t
    for b in (start, end):
        assert np.count_nonzero(raw == b) == 2  # left and right limits at each breakpoint
    assert np.all(res.disturbance[(res.t >= start) & (res.t < end)] == amplitude)
    assert np.all(res.disturbance[(res.t < start) | (res.t >= end)] == 0.0)
    # linear response to a step input: augmented-matrix exponential
    acl = A + B @ K
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = acl, B[:, 0] * amplitude

    def linear(t):
        if t <= start:
            return np.zeros(4)
        x1 = expm(M * (min(t, end) - start))[:4, 4]
        return x1 if t <= end else expm(acl * (t - end)) @ x1

    for t in (1.5, 2.0, 3.0, 4.0):
        k = int(round(t / 1e-3))
        np.testing.assert_allclose(res.x[k], linear(t), rtol=0, atol=1e-11)


def test_mass_scales_change_the_loaded_plant_parameters():
    setup = prepare(
        "lqr",
        "none",
        x0=(0, 0.1, 0, 0),
        t_final=1.0,
        parameter_scales={"M1": 1.2, "M2": 1.1},
    )
    params = setup.plant.parameters
    assert params["M1"] == pytest.approx(0.815 * 1.2, rel=1e-15)
    assert params["M2"] == pytest.approx(0.21 * 1.1, rel=1e-15)
    assert (params["l"], params["g"]) == (0.305, 9.81)
    x = np.array([0.1, 0.2, -0.3, 0.4])
    p = np.array([0.815 * 1.2, 0.21 * 1.1, 0.305, 9.81])
    np.testing.assert_allclose(
        setup.plant.rhs(0.0, x, 0.7), np.asarray(_dynamics()(x, 0.7, p)).ravel(), rtol=1e-14
    )
    assert setup.config["plant"]["design_parameters"]["M1"] == 0.815


def test_c_and_casadi_engines_agree():
    kw = dict(x0=(0, 0.2, 0, 0), t_final=3.0, q=LIMIT_CYCLE_Q)
    c = simulate("noc3", "classic", engine="c", **kw)
    ca = simulate("noc3", "classic", engine="casadi", **kw)
    np.testing.assert_allclose(c.x, ca.x, rtol=0, atol=1e-9)


def test_sampled_data_matches_zero_order_hold_discretisation():
    A, B = _linearisation()
    K = _gain()
    T = 0.01
    Md = expm(np.block([[A, B], [np.zeros((1, 5))]]) * T)
    Ad, Bd = Md[:4, :4], Md[:4, 4:]
    x0 = np.array([0.0, 1e-4, 0.0, 0.0])
    for delay in (False, True):
        res = simulate("lqr", "none", x0=x0, t_final=2.0, sample_time=T, delay=delay)
        x, u_prev, expected = x0.copy(), 0.0, [x0.copy()]
        for _ in range(200):
            u = float(K[0] @ x)
            x = Ad @ x + Bd[:, 0] * (u_prev if delay else u)
            u_prev = u
            expected.append(x.copy())
        np.testing.assert_allclose(res.x[::10], np.array(expected), rtol=0, atol=1e-10)


def test_sampled_data_at_1khz_stays_close_to_continuous():
    kw = dict(x0=(0, 0.2325, 0, 0), t_final=2.0, q=LIMIT_CYCLE_Q)
    cont = simulate("lqr", "classic", **kw)
    sampled = simulate("lqr", "classic", sample_time=1e-3, output_step=2.5e-4, **kw)
    assert sampled.status == cont.status == "ok"
    # a 1 kHz hold acts roughly as a 0.5 ms delay: close, but not identical
    err = np.max(np.abs(sampled.x[::4, :2] - cont.x[:, :2]))
    assert 1e-7 < err < 2e-3
    # held input: constant over each 1 ms period, on the grid of 0.25 ms
    u = sampled.u[:4000, 0].reshape(-1, 4)
    assert np.all(u == u[:, :1])
    assert np.all(u[1:, 0] != u[:-1, 0])


def test_default_tolerances_match_tight_reference_on_limit_cycle():
    kw = dict(x0=(0, 0.2325, 0, 0), t_final=20.0, q=LIMIT_CYCLE_Q)
    for friction in ("classic", "lugre"):
        default = simulate("lqr", friction, **kw)
        tight = simulate("lqr", friction, rtol=1e-12, atol=1e-14, max_step=0.005, **kw)
        assert default.status == tight.status == "ok"
        assert default.metrics["limit_cycle"]["present"]
        amp, amp_ref = (r.metrics["limit_cycle"]["amplitude"] for r in (default, tight))
        assert abs(amp - amp_ref) < 1e-6
        assert np.max(np.abs(default.x[:, 0] - tight.x[:, 0])) < 1e-6


def test_lqr_with_identity_weights_falls_under_classic_friction():
    res = simulate("lqr", "classic", x0=(0, 0.2325, 0, 0), t_final=20.0, engine="reference")
    assert res.status == "fell" and res.fell
    assert 5.0 < res.fall_time < 15.0
    assert res.solution.x[-1, 1] == pytest.approx(math.copysign(math.pi / 2, res.solution.x[-1, 1]))
    assert res.t[-1] <= res.fall_time
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.u))
    assert res.metrics["fell"] and res.metrics["time_of_fall"] == res.fall_time


def test_saturated_actuator_never_exceeds_its_limit():
    res = simulate("noc3", "exponential", x0=(0, 0.3, 0, 0), t_final=3.0, saturation=4.0)
    assert np.max(np.abs(res.u)) <= 4.0
    assert np.max(np.abs(res.u)) == 4.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(x0=(0, 0.1, 0)), "4 entries"),
        (dict(x0=(0, float("nan"), 0, 0)), "finite"),
        (dict(t_final=0.0), "t_final"),
        (dict(t_final=-1.0), "t_final"),
        (dict(controller="pid"), "unknown controller"),
        (dict(friction="stiction"), "unknown friction"),
        (dict(parameter_scales={"M1": -1.2}), "M1"),
        (dict(parameter_scales={"M2": 0.0}), "M2"),
        (dict(parameter_scales={"mass": 1.1}), "unknown parameter scale"),
        (dict(parameters={"M1": float("inf")}), "parameter M1 must be finite"),
        (dict(disturbance="pulse:1:2:1", disturbance_input="F"), "has no input 'F'"),
        (dict(saturation=[1.0, 2.0]), "one limit or 1 \\(one per input\\)"),
        (dict(friction={"wheel": "lugre"}), "has no contact 'wheel' \\(contacts: cart\\)"),
        (dict(friction_params={"wheel": {"Fc": 0.1}}), "has no contact 'wheel'"),
        (dict(x0=(0, 0.1, 0, 0, 0)), r"x0 must have 4 entries \(X, theta, Xdot, thetadot\)"),
        (dict(disturbance="pulse:4:6"), "disturbance"),
        (dict(disturbance="pulse:6:4:1"), "pulse"),
        (dict(delay=True), "sample_time"),
        (dict(design="coulomb"), "design"),
        (dict(q=(1, 1, 1)), "q"),
        (dict(friction_params={"Fc": -1.0}), "Fc"),
    ],
)
def test_bad_input_raises_value_error_before_integrating(kwargs, match):
    args = dict(controller="lqr", friction="classic", x0=(0, 0.1, 0, 0), t_final=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        prepare(args.pop("controller"), args.pop("friction"), **args)


def test_missing_generated_files_raise_artifact_error(tmp_path):
    with pytest.raises(ArtifactError, match="manifest.json"):
        prepare("lqr", "none", generated=tmp_path)


def test_config_records_versions_and_artifact_digests():
    res = simulate("noc3", "lugre", x0=(0, 0.1, 0, 0), t_final=0.5)
    config = res.config
    assert config["design"] == "frictionless"
    assert set(config["versions"]) >= {"numpy", "scipy", "casadi", "hjb-synth"}
    manifest = json.loads((GENERATED / "manifest.json").read_text())
    digests = config["artifacts"]["controller"]["sha256"]
    assert digests["sipc_noc3.c"] == manifest["files"]["sipc_noc3.c"]
    json.dumps(config)  # serialisable


def test_simulation_never_imports_sympy():
    code = (
        "import sys; from sim.simulate import simulate; "
        "r = simulate('noc3', 'classic', x0=(0, 0.2, 0, 0), t_final=0.5, q=(100, 1, 1, 1)); "
        "assert 'sympy' not in sys.modules, 'sympy imported'; print(r.status)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=Path(__file__).parent
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
