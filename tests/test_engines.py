"""The compiled and reference engines agree through :func:`sim.simulate.simulate`.

Scenarios of the paper: Figs. 5-6 (frictionless, theta0 = 0.5232), Figs. 3-4 (LQR under
friction, theta0 = 0.2325; with Q = I, R = 1 it falls near 9 s), and the limit cycles of the
LQR with Q = diag(100, 1, 1, 1), R = 1 under classic and LuGre friction.
"""

import json
import shutil

import numpy as np
import pytest

from sim import metrics
from sim.cli import main
from sim.friction import from_name
from sim.simulate import prepare, simulate

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

TIGHT = {"rtol": 1e-11, "atol": 1e-13}


def both(*args, **kwargs):
    return [simulate(*args, engine=e, **TIGHT, **kwargs) for e in ("compiled", "reference")]


@pytest.mark.parametrize("controller", ["lqr", "noc3", "noc5"])
def test_frictionless_error_energy_agrees_to_1e_8(controller):
    compiled, reference = both(controller, "none", (0.0, 0.5232, 0.0, 0.0), 20.0)
    assert compiled.config["solver"]["engine"] == "compiled"
    assert reference.config["solver"]["engine"] == "reference"
    assert compiled.status == reference.status == "ok"
    assert compiled.t.shape == reference.t.shape
    a, b = compiled.metrics["error_energy"], reference.metrics["error_energy"]
    assert a == pytest.approx(b, rel=1e-8)


@pytest.mark.parametrize("friction", ["classic", "lugre"])
def test_limit_cycle_amplitude_and_period_agree_to_1e_6(friction):
    compiled, reference = both(
        "lqr", friction, (0.0, 0.2325, 0.0, 0.0), 30.0, q=(100.0, 1.0, 1.0, 1.0), r=1.0
    )
    assert compiled.status == reference.status == "ok"
    a = metrics.limit_cycle(compiled.t, compiled.x[:, 0], transient=12.0)
    b = metrics.limit_cycle(reference.t, reference.x[:, 0], transient=12.0)
    assert a.present and b.present and a.amplitude > 0.05
    assert a.amplitude == pytest.approx(b.amplitude, rel=1e-6)
    assert a.period == pytest.approx(b.period, rel=1e-6)


def test_fall_under_lugre_agrees_in_time_and_energy():
    compiled, reference = both("lqr", "lugre", (0.0, 0.2325, 0.0, 0.0), 20.0)
    assert compiled.fell and reference.fell
    assert compiled.fall_time == pytest.approx(reference.fall_time, rel=1e-8)
    assert compiled.t.shape == reference.t.shape
    a, b = compiled.metrics["error_energy"], reference.metrics["error_energy"]
    assert a == pytest.approx(b, rel=1e-6)


def test_auto_picks_compiled_when_supported_and_records_fallbacks():
    run = simulate("lqr", "lugre", (0.0, 0.1, 0.0, 0.0), 1.0)
    assert run.config["solver"]["engine"] == "compiled"
    assert run.config["solver"]["engine_fallback"] is None
    zoh = simulate("lqr", "lugre", (0.0, 0.1, 0.0, 0.0), 0.2, sample_time=0.01)
    assert zoh.config["solver"]["engine"] == "reference"
    assert "sampled-data" in zoh.config["solver"]["engine_fallback"]
    smoothed = simulate("lqr", from_name("classic").smoothed(1e-3), (0.0, 0.1, 0.0, 0.0), 0.2)
    assert smoothed.config["solver"]["engine"] == "reference"
    assert "smoothed" in smoothed.config["solver"]["engine_fallback"]
    dahl = simulate("lqr", "dahl", (0.0, 0.1, 0.0, 0.0), 0.2)  # every model runs compiled
    assert dahl.config["solver"]["engine"] == "compiled"


def test_compiled_engine_refuses_what_it_cannot_run():
    with pytest.raises(ValueError, match="sampled-data"):
        simulate("lqr", "lugre", (0.0, 0.1, 0.0, 0.0), 1.0, sample_time=0.01, engine="compiled")
    with pytest.raises(ValueError, match="unknown engine"):
        simulate("lqr", "lugre", (0.0, 0.1, 0.0, 0.0), 1.0, engine="fortran")


def test_sim_run_engine_option_is_recorded(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--controller", "lqr", "--friction", "classic", "--t-final", "2"]
    assert main([*argv, "--x0", "0,0.1,0,0", "--engine", "compiled", "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["solver"]["engine"] == "compiled"
    assert main([*argv, "--sample-time", "0.01", "--engine", "compiled", "--out", str(out)]) == 2
    assert "compiled engine cannot run" in capsys.readouterr().err


def test_an_explicit_reference_engine_records_no_fallback():
    setup = prepare("lqr", "dahl", engine="reference")
    assert setup.config["solver"]["engine"] == "reference"
    assert setup.config["solver"]["engine_fallback"] is None


def mode_sequence(mode: np.ndarray) -> list[int]:
    """The modes a contact goes through, each once per stay."""
    keep = np.r_[True, mode[1:] != mode[:-1]]
    return mode[keep].tolist()


def _switches(run, rest, floor):
    """Mode switches on the output grid, ``(time, new mode)``, taken while the state is farther
    than ``floor`` from ``rest`` (row 0 left out: the engines report the initial mode there
    differently)."""
    mode = run.mode[:, 0]
    rows = [i for i in range(1, len(mode) - 1) if mode[i + 1] != mode[i]]
    return [
        (float(run.t[i + 1]), int(mode[i + 1]))
        for i in rows
        if np.max(np.abs(run.x[i + 1] - rest)) > floor
    ]


def test_high_gain_viscous_design_on_exponential_friction_sticks_alike_in_both_engines():
    """The weight-sweep cell that the generic kernel once reported as chattering at t = 11 s
    (docs/weight_sweep.json). The cart slides backward into rest at the edge of the stick set:
    X -> X* = -Fs / K_X (the law balances the breakaway force to the bit: the tie of the next
    test), v -> 0-. Both engines reach X* with the same single reversal on the way (0.288 s).
    From 10 s on both states are within 2e-15 of that rest point, far below atol (1e-10), where
    whether v touches 0 is decided by each engine's rounding, not by the rule at rest (both
    hold a tie there). Measured over the sweep's 240 s: the kernel's v touches 0 at 10.895 s
    (|v| ~ 5e-19 before), the cart sticks, the upright pendulum over it drifts and the cart
    slips backward again at 11.13 s: 3 switches, rest at -X*; the reference engine's v never
    touches 0: 1 switch, rest at -X* (the kernel at 2bcf21d was reported breaking away forward
    there, to rest at +X* after 5 switches). So the switches are compared while the state is
    farther than 1e-12 from X*, over 15 s."""
    runs = {
        engine: simulate(
            "lqr",
            "exponential",
            (0.0, 0.2325, 0.0, 0.0),
            15.0,
            design="viscous",
            q=(100, 1, 1, 1),
            r=0.01,
            engine=engine,
        )
        for engine in ("compiled", "reference")
    }
    compiled, reference = runs["compiled"], runs["reference"]
    assert compiled.status == reference.status == "ok"
    K_X = compiled.config["controller"]["K"][0]
    Fs = from_name("exponential").breakaway_force
    rest = np.array([-Fs / K_X, 0.0, 0.0, 0.0])
    for run in runs.values():  # at rest there (to rounding), and still near it at 15 s
        distance = np.max(np.abs(run.x - rest), axis=1)
        assert distance.min() < 1e-12 and distance[-1] < 1e-6
    a, b = _switches(compiled, rest, 1e-12), _switches(reference, rest, 1e-12)
    assert len(a) == len(b) >= 1
    for (ta, ma), (tb, mb) in zip(a, b, strict=True):
        assert ma == mb and ta == pytest.approx(tb, abs=2e-3)
    assert compiled.config["solver"]["counts"]["switches"] <= len(a) + 2


@pytest.mark.parametrize("friction", ["classic", "exponential"])
@pytest.mark.parametrize("side", [-1, 0, 1], ids=["ulp-below", "at", "ulp-above"])
def test_a_push_at_the_breakaway_limit_holds_in_both_engines_and_one_ulp_more_slips(friction, side):
    """The tie of tests/test_compiled_kernel.py through :func:`sim.simulate.simulate`, both
    engines: cart at rest, pendulum upright (the law gives u = 0, the pendulum no force), a
    pulse d on the cart from t = 0 that needs F_req = d to hold it. The slip would accelerate
    the cart by (d - limit) / M, exactly 0 at d = limit: both engines hold the cart there with
    no switch and friction = d (the reference engine's former strict rule made 57 switches in
    0.5 s); one ulp below holds too, one ulp above slips forward in both."""
    limit = from_name(friction).breakaway_force
    d = float(np.nextafter(limit, side * np.inf)) if side else limit
    compiled, reference = both(
        "lqr", friction, (0.0, 0.0, 0.0, 0.0), 0.5, disturbance=f"pulse:0:1:{d!r}"
    )
    assert compiled.status == reference.status == "ok"
    switches = compiled.config["solver"]["counts"]["switches"]
    if side <= 0:
        for run in (compiled, reference):
            assert np.all(run.mode == 0) and np.all(run.x == 0.0)
            np.testing.assert_array_equal(run.friction[:, 0], d)
        assert switches == reference.event_times.size == 0
    else:  # under way at once: the first row after t = 0 moves forward in both
        for run in (compiled, reference):
            assert run.mode[1, 0] == 1 and run.x[1, 2] > 0.0
        assert switches == reference.event_times.size


VISCOUS_CELL = {"design": "viscous", "q": (100, 1, 1, 1), "r": 0.01}


@pytest.mark.parametrize("ulps", [0, 1, -1], ids=["at-rest-point", "ulp-beyond", "ulp-inside"])
def test_the_weight_sweep_cells_rest_point_is_a_tie_both_engines_hold(ulps):
    """The rest point of the weight-sweep cell above, X* = -Fs / K_X, taken as the start
    (pendulum upright and still): the law gives u = K_X X*, which for this design is -Fs to the
    bit (K_X = 100: checked here), so the cart needs exactly the breakaway force to be held.
    Both engines hold it there with no switch for the whole run (the strict rule the reference
    engine had made 201 switches in 2 s); one ulp farther out the slip would accelerate
    it backward: both slip, then stick again with the same single switch; one ulp inside, both
    hold."""
    K_X = prepare("lqr", "exponential", **VISCOUS_CELL).config["controller"]["K"][0]
    Fs = from_name("exponential").breakaway_force
    rest = -Fs / K_X
    assert K_X * rest == -Fs  # the tie is exact in IEEE arithmetic
    X0 = rest
    for _ in range(abs(ulps)):
        X0 = np.nextafter(X0, ulps * -np.inf)
    runs = [
        simulate("lqr", "exponential", (float(X0), 0.0, 0.0, 0.0), 2.0, engine=e, **VISCOUS_CELL)
        for e in ("compiled", "reference")
    ]
    compiled, reference = runs
    assert compiled.status == reference.status == "ok"
    switches = compiled.config["solver"]["counts"]["switches"]
    assert switches == reference.event_times.size == (1 if ulps > 0 else 0)
    for run in runs:
        if ulps > 0:
            assert mode_sequence(run.mode[:, 0]) == [-1, 0]
        else:
            assert np.all(run.mode == 0) and np.all(run.x[:, 1:] == 0.0)
            assert np.abs(run.x[:, 0] - X0).max() < 1e-15  # (resampling rounds the reference's)
