"""Region of attraction: the theta-axis edge separates runs the reference engine keeps up from
runs it lets fall, and stops at the first hole of a stabilised set that is not an interval;
outputs and CLI."""

import json
import math
import re
import shutil
from types import SimpleNamespace

import numpy as np
import pytest

import sim.roa
from sim.cli import main
from sim.roa import estimate
from sim.simulate import simulate

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

#: The fields of a hand-made :class:`sim.roa.ROAResult` over the SIPC's default axes.
SIPC_AXES = dict(
    axes=("theta", "thetadot"), units=("rad", "rad/s"),
    states=("X", "theta", "Xdot", "thetadot"), default_axes=True,
)  # fmt: skip


def _sipc_stabilised(run, t_final):
    """:func:`sim.roa.stabilised` of a SIPC run over theta (column 1), bounds by its manifest."""
    from sim.sweep import plant_names

    bounds = sim.roa.stability_bounds(plant_names(), ("theta", "thetadot"))
    return sim.roa.stabilised(run, t_final, 1, bounds)


@pytest.fixture(scope="module")
def frictionless():
    return estimate(
        ["lqr", "noc3"], "none", counts=[9, 5], t_final=10.0, workers=1,
        scan_step=0.02, bisection_tol=1e-4,
    )  # fmt: skip


def test_axis_edge_matches_the_reference_engine(frictionless):
    for name in ("lqr", "noc3"):
        edge = frictionless.controllers[name].edge
        assert 0.5 < edge < 1.5
        inside = simulate(name, "none", (0, edge - 0.01, 0, 0), 10.0, engine="reference")
        outside = simulate(name, "none", (0, edge + 0.01, 0, 0), 10.0, engine="reference")
        assert inside.status == "ok" and abs(inside.x[-1, 1]) < 1e-3
        assert outside.status == "fell"


def test_grid_contains_the_origin_and_agrees_with_the_axis_scan(frictionless):
    for c in frictionless.controllers.values():
        assert c.stable[2][4]  # theta0 = thetadot0 = 0
        assert c.edge_grid <= c.edge + 1e-9
        assert 0 < c.fraction <= 1
        # without friction the axis set is an interval: nothing stabilised past the edge
        assert c.edge_sampled == pytest.approx(c.edge, abs=1e-4)
        assert not sim.roa.not_an_interval(c)
        assert sim.roa.grid_hole_below_edge(frictionless, c) is None
    assert frictionless.scan_step <= 0.02 and frictionless.bisection_tol == 1e-4


def test_sim_roa_writes_plot_summary_and_grid(tmp_path, capsys):
    out = tmp_path / "roa"
    argv = ["roa", "--controller", "lqr", "--friction", "classic", "--grid", "3,3"]
    assert main([*argv, "--t-final", "4", "--workers", "1", "--out", str(out)]) == 0
    assert "lqr theta_max" in capsys.readouterr().out
    doc = json.loads((out / "roa.json").read_text())
    assert doc["controllers"]["lqr"]["stable"] and doc["definition"].startswith("stabilised")
    assert (out / "roa.png").stat().st_size > 0 and "| lqr |" in (out / "roa.md").read_text()
    lines = (out / "roa_grid.csv").read_text().splitlines()
    assert len(lines) == 1 + 9
    cells = [line.split(",") for line in lines[1:]]
    grid = [(a, b) for b in doc["thetadot0"] for a in doc["theta0"]]  # the first axis fastest
    for (name, a, b, flag), (ga, gb) in zip(cells, grid, strict=True):
        for text, value in ((a, ga), (b, gb)):  # plain decimals, each the double's shortest repr
            assert re.fullmatch(r"-?\d+\.\d+(e-?\d+)?", text), text
            assert text == repr(float(text)) and float(text) == pytest.approx(value, abs=1e-12)
        assert name == "lqr" and flag in ("true", "false")


def test_sim_roa_bad_friction_is_exit_2(tmp_path, capsys):
    argv = ["roa", "--friction", "stribeck", "--out", str(tmp_path / "o")]  # not a model
    assert main(argv) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_outputs_of_a_controller_that_stabilises_nothing_are_strict_json(tmp_path):
    """theta_max is NaN when theta0 = 0 is not stabilised: roa.json holds null, not NaN."""
    from sim.roa import ControllerROA, ROAResult, write_outputs

    c = ControllerROA("lqr", "sipc_lqr", 0.0, 0.0, edge=math.nan,
                      edge_sampled=math.nan, edge_grid=None,
                      status_counts={"fell": 4}, stable=[[False, False], [False, False]],
                      seconds=0.1, axis_runs=1)  # fmt: skip
    result = ROAResult("lugre", None, None, 1.0, [-0.1, 0.1], [-1.0, 1.0], {"lqr": c}, "d",
                       scan_step=0.005, scan_end=1.5, bisection_tol=1e-6, **SIPC_AXES)  # fmt: skip
    write_outputs(result, tmp_path / "roa")
    text = (tmp_path / "roa" / "roa.json").read_text()
    assert "NaN" not in text
    doc = json.loads(text)
    assert doc["controllers"]["lqr"]["theta_max"] is None
    assert {"python", "numpy", "scipy", "casadi", "hjb-synth"} <= set(doc["versions"])
    assert "theta0 = 0 not stabilised" in (tmp_path / "roa" / "roa.md").read_text()


def test_wall_times_are_written_apart_from_the_estimate(tmp_path):
    """roa.json and roa.md hold what the runs compute (the same on every run); the wall times
    go to timings.json (git-ignored under docs/), so a rerun of the main job changes nothing."""
    from sim.roa import TIMINGS, ControllerROA, ROAResult, write_outputs

    c = ControllerROA("lqr", "sipc_lqr", 0.5, 1.25, edge=0.1234567891,
                      edge_sampled=0.12, edge_grid=0.1, status_counts={"ok": 2},
                      stable=[[True, True], [False, False]], seconds=0.125, axis_runs=3)  # fmt: skip
    result = ROAResult("none", None, None, 1.0, [-0.1, 0.1], [-1.0, 1.0], {"lqr": c}, "d",
                       seconds=0.25, scan_step=0.005, scan_end=1.5, bisection_tol=1e-6,
                       **SIPC_AXES)  # fmt: skip
    paths = write_outputs(result, tmp_path / "roa")
    assert tmp_path / "roa" / TIMINGS in paths
    doc = json.loads((tmp_path / "roa" / "roa.json").read_text())
    assert "seconds" not in doc and "seconds" not in doc["controllers"]["lqr"]
    assert doc["controllers"]["lqr"]["theta_max"] == 0.123457  # sim.atomic.SIMULATION
    timings = json.loads((tmp_path / "roa" / TIMINGS).read_text())
    assert timings["seconds"] == 0.25 and timings["controllers"] == {"lqr": 0.125}
    markdown = (tmp_path / "roa" / "roa.md").read_text()
    assert "time (s)" not in markdown and f"`{TIMINGS}`" in markdown


def test_estimate_result_holds_every_controller(frictionless):
    assert list(frictionless.controllers) == ["lqr", "noc3"]
    assert frictionless.seconds > 0


def _holed(theta0: float) -> bool:
    """A synthetic stabilised set along the axis, [0, 0.1] U [0.2, 1.0], not an interval."""
    return abs(theta0) <= 0.1 or 0.2 <= abs(theta0) <= 1.0


@pytest.fixture
def holed_predicate(monkeypatch):
    """Every run 'stabilised' exactly when its theta0 lies in :func:`_holed`'s set."""

    def run(job, point):
        return SimpleNamespace(theta0=point["theta"], status="ok")

    monkeypatch.setattr(sim.roa, "_run", run)
    monkeypatch.setattr(sim.roa, "stabilised", lambda run, *args: _holed(run.theta0))


def test_axis_estimate_stops_at_the_first_hole(holed_predicate):
    job = SimpleNamespace(t_final=1.0, axes=("theta", "thetadot"), watch=1, bounds=())
    axis = sim.roa.scan_first_axis(job, 1.5, 0.005, 1e-6)
    assert axis.edge == pytest.approx(0.1, abs=1e-6)
    assert axis.edge_sampled == pytest.approx(1.0, abs=0.005)
    # a bisection on the whole of [0, 1.5] would step over the hole and land near 1.0
    whole, _ = sim.roa.bisect_edge(_holed, 0.0, 1.5, 1e-6)
    assert whole == pytest.approx(1.0, abs=1e-5)


def test_axis_scan_spacing_is_at_most_the_step_and_ends_at_hi():
    samples = sim.roa.axis_samples(1.5, 0.007)
    assert samples[0] == 0.0 and samples[-1] == 1.5
    assert max(abs(d) for d in (samples[1:] - samples[:-1])) <= 0.007
    assert len(sim.roa.axis_samples(1.5, 0.005)) == 301


def test_axis_edge_when_the_origin_fails_or_everything_holds():
    samples = sim.roa.axis_samples(1.0, 0.1)
    origin_fails = sim.roa.axis_edge(samples, samples > 0.25, lambda t: t > 0.25, 1e-6)
    assert math.isnan(origin_fails.edge) and origin_fails.edge_sampled == 1.0
    solid = sim.roa.axis_edge(samples, [True] * samples.size, lambda t: True, 1e-6)
    assert solid.edge == solid.edge_sampled == 1.0
    assert solid.runs == samples.size


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
def test_estimate_reports_the_contiguous_edge_and_notes_the_hole(holed_predicate, tmp_path):
    result = estimate(["lqr"], "none", counts=[7, 3], t_final=1.0, workers=1)
    c = result.controllers["lqr"]
    assert c.edge == pytest.approx(0.1, abs=1e-6)
    assert c.edge_sampled == pytest.approx(1.0, abs=0.005)
    assert c.edge_grid == pytest.approx(0.8)  # the 0.4 rad grid steps over the hole
    assert sim.roa.not_an_interval(c) and sim.roa.grid_hole_below_edge(result, c) is None
    sim.roa.write_outputs(result, tmp_path / "roa")
    text = (tmp_path / "roa" / "roa.md").read_text()
    assert "Not an interval (lqr)" in text and "scanned every 0.005 rad" in text
    doc = json.loads((tmp_path / "roa" / "roa.json").read_text())
    assert doc["scan_step"] == pytest.approx(0.005) and doc["controllers"]["lqr"]["axis_runs"] > 301


def test_roa_summary_cautions_when_the_grid_sees_a_hole_below_the_edge():
    from sim.roa import grid_hole_below_edge, not_an_interval

    theta0 = [-0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.4]
    row = [True, True, True, True, False, True, True]
    result = SimpleNamespace(first_values=theta0, second_values=[-1.0, 0.0, 1.0])
    stable = [row, row, row]
    narrow = SimpleNamespace(edge=0.38, edge_sampled=0.38, stable=stable)
    assert grid_hole_below_edge(result, narrow) == pytest.approx(0.2)
    assert not not_an_interval(narrow)
    short = SimpleNamespace(edge=0.15, edge_sampled=0.9, stable=stable)
    assert grid_hole_below_edge(result, short) is None and not_an_interval(short)
    none = SimpleNamespace(edge=math.nan, edge_sampled=math.nan, stable=stable)
    assert grid_hole_below_edge(result, none) is None and not not_an_interval(none)


# ------------------------------------------------------------------ the growth test (stabilised)


def _stick_slip(s, period):
    """A bounded wave like the LuGre stick-slip cycle of theta: a narrow spike up (0.06 rad)
    and a smaller one down (0.036 rad) each period over a slow sine, so a window shorter than
    the period sees the largest |theta| or not depending on its phase."""
    ph = 2 * np.pi * s / period
    spikes = np.exp(50 * (np.cos(ph) - 1)) - 0.6 * np.exp(50 * (np.cos(ph - 0.9 * np.pi) - 1))
    return 0.02 * np.sin(ph) + 0.06 * spikes


def _fake_run(t_final, theta_of, X_of=None, phase=0.0, gain=1.0, status="ok"):
    """A stand-in for :class:`sim.compiled.CompiledRun`: ``t`` every 0.01 s to ``t_final``,
    ``x[:, 0] = X_of(t + phase)`` (0 if None), ``x[:, 1] = theta_of(t + phase)`` times
    ``gain ** (t / PERIOD)`` (growing or decaying by ``gain`` a period)."""
    t = np.arange(round(t_final / 0.01) + 1) * 0.01
    x = np.zeros((t.size, 4))
    x[:, 1] = theta_of(t + phase) * gain ** (t / PERIOD)
    if X_of is not None:
        x[:, 0] = X_of(t + phase)
    return SimpleNamespace(t=t, x=x, status=status, t_end=float(t[-1]))


def _old_rule(run, t_final):
    """The growth test before the period-long windows: last eighth against the eighth before."""
    t, theta = run.t, run.x[:, 1]
    late = t >= 0.875 * t_final
    before = (t >= 0.75 * t_final) & ~late
    growth = np.abs(theta[late]).max() - 1.1 * np.abs(theta[before]).max()
    return bool(growth <= 0.005)


PERIOD = 6.4  # s, the stick-slip cycle's period under LuGre at Q = I, R = 0.1
PHASES = np.linspace(0.0, PERIOD, 64, endpoint=False)


def test_a_sustained_cycle_longer_than_an_eighth_is_stabilised_at_every_phase():
    """A bounded cycle of period 6.4 s > t_final / 8 = 2.5 s ending at 64 phases: all count as
    stabilised (windows of 1.1 P = 7.04 s); the old rule (2.5 s windows) rejected 27 of 64."""
    wave = lambda s: _stick_slip(s, PERIOD)  # noqa: E731
    cart = lambda s: 0.4 * np.sin(2 * np.pi * s / PERIOD)  # noqa: E731
    runs = [_fake_run(20.0, wave, cart, phase) for phase in PHASES]
    assert all(_sipc_stabilised(run, 20.0) for run in runs)
    rejected = sum(not _old_rule(run, 20.0) for run in runs)
    assert rejected >= 20  # 27: the old verdict depended on the phase at t_final
    run = runs[0]
    assert sim.roa.oscillation_period(run.t, run.x[:, 1], 20.0) == pytest.approx(PERIOD, rel=0.01)
    window = sim.roa.growth_window(run.t, run.x[:, 1], 20.0)
    assert window == pytest.approx(sim.roa.PERIOD_MARGIN * PERIOD, rel=0.01)


def test_a_growing_cycle_is_not_stabilised_and_a_decaying_one_is():
    """Amplitude x1.3 a period (within SETTLED_BOUND to the end): rejected at every phase (the
    old rule let 36 of 64 through); x0.8 a period: stabilised at every phase (the old rule
    rejected 25 of 64)."""
    wave = lambda s: _stick_slip(s, PERIOD)  # noqa: E731
    growing = [_fake_run(20.0, wave, phase=phase, gain=1.3) for phase in PHASES]
    assert max(np.abs(r.x[r.t >= 15, 1]).max() for r in growing) <= sim.roa.SETTLED_BOUND
    assert not any(_sipc_stabilised(run, 20.0) for run in growing)
    assert sum(_old_rule(run, 20.0) for run in growing) > 0
    decaying = [_fake_run(20.0, wave, phase=phase, gain=0.8) for phase in PHASES]
    assert all(_sipc_stabilised(run, 20.0) for run in decaying)


def test_a_slow_divergence_is_not_stabilised_and_a_settled_run_is():
    # theta = 0.002 e^(t/6): 0.056 rad at 20 s, within the bound, no period: t_final/8 windows
    slow = _fake_run(20.0, lambda s: 0.002 * np.exp(s / 6.0))
    assert math.isnan(sim.roa.oscillation_period(slow.t, slow.x[:, 1], 20.0))
    assert sim.roa.growth_window(slow.t, slow.x[:, 1], 20.0) == 2.5
    assert not _sipc_stabilised(slow, 20.0)
    # decaying to the origin, below GROWTH_SLACK over the last quarter
    settled = _fake_run(20.0, lambda s: 0.5 * np.exp(-s) * np.cos(3 * s))
    assert _sipc_stabilised(settled, 20.0)


def test_a_run_too_short_for_two_periods_is_not_stabilised():
    """P = 7.2 s at t_final = 20 s: two windows of 1.1 P do not fit after t_final / 4, so the
    growth cannot be judged (not stabilised); at 40 s the same cycle is stabilised."""
    wave = lambda s: _stick_slip(s, 7.2)  # noqa: E731
    short, long = _fake_run(20.0, wave), _fake_run(40.0, wave)
    assert sim.roa.oscillation_period(short.t, short.x[:, 1], 20.0) == pytest.approx(7.2, rel=0.01)
    assert not _sipc_stabilised(short, 20.0)
    assert _sipc_stabilised(long, 40.0)


def test_bounds_status_and_length_still_decide_first():
    wave = lambda s: _stick_slip(s, PERIOD)  # noqa: E731
    assert _sipc_stabilised(_fake_run(20.0, wave), 20.0)
    assert not _sipc_stabilised(_fake_run(20.0, wave, status="fell"), 20.0)
    assert not _sipc_stabilised(_fake_run(20.0, lambda s: 3 * wave(s)), 20.0)  # > SETTLED_BOUND
    far = _fake_run(20.0, wave, lambda s: 2.5 + 0 * s)  # |X| > 2 m (DRIFT_BOUNDS)
    assert not _sipc_stabilised(far, 20.0)
    assert not _sipc_stabilised(_fake_run(20.0, wave), 25.0)  # ended before t_final


def test_lugre_stick_slip_cycle_counts_along_the_axis_whatever_its_phase():
    """LQR at Q = I, R = 0.1 under LuGre: runs from theta0 in (0, 0.3] settle on one bounded
    stick-slip cycle (period ~6.4 s, peaks ~0.083 rad). The old 2.5 s windows rejected
    theta0 = 0.005-0.015 and 0.175-0.285 at t_final = 20 s (theta_max 0.0032 rad); now the
    whole scanned axis is stabilised."""
    from sim.artifacts import load_controller
    from sim.compiled import run_compiled

    result = estimate(
        ["lqr"], "lugre", q=[1, 1, 1, 1], r=0.1, counts=[3, 3], t_final=20.0,
        scan_end=0.3, scan_step=0.005, bisection_tol=1e-4, workers=1,
    )  # fmt: skip
    c = result.controllers["lqr"]
    assert c.edge == pytest.approx(0.3) and not sim.roa.not_an_interval(c)
    artifact = load_controller("lqr", [1, 1, 1, 1], 0.1)
    for theta0 in (0.01, 0.2):
        run = run_compiled(
            artifact.name,
            [0, theta0, 0, 0],
            t_final=20.0,
            friction="lugre",
            output_step=0.01,
            generated=artifact.folder,
            max_steps=50_000,
        )
        assert np.abs(run.x[run.t >= 15, 1]).max() == pytest.approx(0.083, abs=0.003)
        period = sim.roa.oscillation_period(run.t, run.x[:, 1], 20.0)
        assert 6.2 < period < 6.6
        assert _sipc_stabilised(run, 20.0) and not _old_rule(run, 20.0)


# ------------------------------------------------------------------ axes by the plant's names


def test_roa_over_the_cart_position_matches_the_reference_engine(tmp_path):
    """One axis, another state (X): the edge along it is where the reference engine's runs
    from (X0, 0, 0, 0) turn from stabilised to not, and the files name the axis."""
    result = estimate(
        ["lqr"], "none", axes=("X",), ranges=[(-4.0, 4.0)], counts=[5], t_final=10.0,
        scan_end=40.0, scan_step=0.5, bisection_tol=1e-3, workers=1,
    )  # fmt: skip
    c = result.controllers["lqr"]
    assert result.units == ("m",) and len(c.stable) == 1 and len(c.stable[0]) == 5
    edge = c.edge
    assert 1.0 < edge < 40.0, edge
    bounds = ((0, sim.roa.SETTLED_BOUND),)  # X's own bound: the first axis
    inside = simulate("lqr", "none", (edge - 0.05, 0, 0, 0), 10.0, engine="reference")
    outside = simulate("lqr", "none", (edge + 0.05, 0, 0, 0), 10.0, engine="reference")
    assert sim.roa.stabilised(inside, 10.0, 0, bounds)
    assert not sim.roa.stabilised(outside, 10.0, 0, bounds)
    sim.roa.write_outputs(result, tmp_path / "roa")
    doc = json.loads((tmp_path / "roa" / "roa.json").read_text())
    assert doc["axes"] == ["X"] and len(doc["X0"]) == 5 and "theta0" not in doc
    assert doc["controllers"]["lqr"]["X_max"] == pytest.approx(edge)
    header = (tmp_path / "roa" / "roa_grid.csv").read_text().splitlines()[0]
    assert header == "controller,X0,stabilised"
    assert "x0 = (X0, 0, 0, 0)" in (tmp_path / "roa" / "roa.md").read_text()


def test_the_default_axes_are_the_sipcs_and_name_the_files_as_before(frictionless, tmp_path):
    sim.roa.write_outputs(frictionless, tmp_path / "roa")
    doc = json.loads((tmp_path / "roa" / "roa.json").read_text())
    assert "axes" not in doc and {"theta0", "thetadot0", "theta_hi"} <= set(doc)
    assert "theta_max" in doc["controllers"]["lqr"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--axes", "phi"], "has no state phi"),
        (["--axes", "X,Xdot"], "--range: give X=LOW,HIGH"),
        (["--axes", "theta,theta"], "one or two different states"),
        (["--axes", "theta", "--range", "X=0,1"], "X is not an axis"),
        (["--axes", "theta", "--grid", "5,5"], "--grid: expected 1 integer"),
    ],
)
def test_bad_axes_are_one_line_and_nothing_written(tmp_path, capsys, argv, message):
    from sim.cli import main

    out = tmp_path / "out"
    code = main(["roa", "--controller", "lqr", "--friction", "none", "--t-final", "1",
                 *argv, "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_roa_of_a_furuta_by_its_own_states_runs_compiled_as_the_reference_engine(tmp_path):
    """Another plant (synth design --plant furuta, two contacts): ROA over (alpha, alphadot)
    runs in its closed-loop kernel, names the files after the Furuta's states, and each cell's
    verdict is stabilised() of an independent reference-engine run from that cell."""
    from synth.cli import main as synth

    folder = tmp_path / "furuta"
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(folder)]) == 0
    result = estimate(  # the axes by default: the failure predicate's alpha and its rate
        ["furuta_lqr"], "none", ranges=[(-0.4, 0.4), (-1.0, 1.0)],
        counts=[2, 2], t_final=5.0, scan_end=0.4, scan_step=0.2, bisection_tol=0.05,
        workers=1, generated=folder,
    )  # fmt: skip
    c = result.controllers["furuta_lqr"]
    assert c.engine == "compiled"
    assert result.axes == ("alpha", "alphadot") and result.units == ("rad", "rad/s")
    bounds = ((1, sim.roa.SETTLED_BOUND),)  # alpha is the Furuta's state 1
    for i, alphadot in enumerate(result.second_values):
        for j, alpha in enumerate(result.first_values):
            run = simulate("furuta_lqr", {"arm": "none", "pendulum": "none"},
                           [0.0, alpha, 0.0, alphadot], 5.0, generated=folder,
                           engine="reference", output_step=0.01)  # fmt: skip
            assert c.stable[i][j] == sim.roa.stabilised(run, 5.0, 1, bounds), (alpha, alphadot)
    sim.roa.write_outputs(result, tmp_path / "roa")
    doc = json.loads((tmp_path / "roa" / "roa.json").read_text())
    assert "axes" not in doc  # the Furuta's default axes, like the SIPC's
    assert len(doc["alpha0"]) == len(doc["alphadot0"]) == 2 and doc["alpha_hi"] == 0.4
    assert "alpha_max" in doc["controllers"]["furuta_lqr"] and "theta0" not in doc
    md = (tmp_path / "roa" / "roa.md").read_text()
    assert "x0 = (0, alpha0, 0, alphadot0)" in md and "|alpha| <= 0.15 rad" in md


def test_roa_of_a_furuta_gives_each_joint_its_own_friction(tmp_path, capsys):
    """``sim roa --friction arm=classic --friction-param arm.Fc=...`` (sim run's options):
    the arm joint has Coulomb friction, the pendulum joint none; each cell's verdict is
    stabilised() of an independent reference-engine run with that friction, and the files
    name the setting."""
    from synth.cli import main as synth

    folder = tmp_path / "furuta"
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(folder)]) == 0
    out = tmp_path / "roa"
    argv = ["roa", "--generated", str(folder), "--controller", "furuta_lqr", "--axes", "alpha",
            "--range", "alpha=-0.3,0.3", "--grid", "3", "--scan-end", "0.3", "--t-final", "4",
            "--friction", "arm=classic", "--friction-param", "arm.Fc=0.003",
            "--friction-param", "arm.Fv=0.0001", "--workers", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert "arm=classic(Fc=0.003, Fv=0.0001), pendulum=none" in capsys.readouterr().out
    doc = json.loads((out / "roa.json").read_text())
    assert doc["friction"] == "arm=classic(Fc=0.003, Fv=0.0001), pendulum=none"
    assert "engine" not in doc["controllers"]["furuta_lqr"]  # stated only when not compiled
    stable = doc["controllers"]["furuta_lqr"]["stable"][0]
    bounds = ((1, sim.roa.SETTLED_BOUND),)
    for alpha, verdict in zip(doc["alpha0"], stable, strict=True):
        run = simulate("furuta_lqr", {"arm": "classic"}, [0.0, alpha, 0.0, 0.0], 4.0,
                       friction_params={"arm": {"Fc": 0.003, "Fv": 1e-4}}, generated=folder,
                       engine="reference", output_step=0.01)  # fmt: skip
        assert verdict == sim.roa.stabilised(run, 4.0, 1, bounds), alpha


# ------------------------------------------------------------------ names by axis, bounds by unit


def test_stability_bounds_go_by_the_manifests_units_not_the_sipcs_names():
    """The watched state (the first axis) within SETTLED_BOUND in its unit, every other state
    in metres within DRIFT_BOUNDS['m']: the SIPC's |theta| <= 0.15 rad and |X| <= 2 m, a DIPC's
    cart the same when its first joint is watched, a Furuta's arm (an angle) free."""
    from sim.sweep import PlantNames, plant_names

    settled, cart = sim.roa.SETTLED_BOUND, sim.roa.DRIFT_BOUNDS["m"]
    assert (settled, cart) == (0.15, 2.0)  # the SIPC's bounds before they went by unit
    sipc = plant_names()
    assert sim.roa.stability_bounds(sipc, ("theta", "thetadot")) == ((1, settled), (0, cart))
    assert sim.roa.stability_bounds(sipc, ("X",)) == ((0, settled),)
    dipc = PlantNames(
        "dipc", ("x", "phi1", "phi2", "xdot", "phi1dot", "phi2dot"), (), (0,) * 6,
        ("m", "rad", "rad", "m/s", "rad/s", "rad/s"), ("cart", "joint1", "joint2"),
    )  # fmt: skip
    assert sim.roa.stability_bounds(dipc, ("phi1", "phi1dot")) == ((1, settled), (0, cart))
    furuta = PlantNames(
        "furuta", ("theta", "alpha", "thetadot", "alphadot"), (), (0,) * 4,
        ("rad", "rad", "rad/s", "rad/s"), ("arm", "pendulum"), "Abs(alpha) > pi/2",
    )  # fmt: skip
    assert sim.roa.stability_bounds(furuta, ("alpha",)) == ((1, settled),)
    assert sim.roa.default_axes(furuta) == ("alpha", "alphadot")
    assert sim.roa.default_ranges(furuta, ("alpha", "alphadot")) == [(-1.2, 1.2), (-3.0, 3.0)]
    with pytest.raises(ValueError, match="ranges: give one for x"):
        sim.roa.default_ranges(dipc, ("x",))
    with pytest.raises(ValueError, match="axes: give one or two states of dipc"):
        sim.roa.default_axes(dipc)  # no failure predicate: no default


@pytest.mark.parametrize(
    "old, new",
    [
        ("theta_range", "ranges="),
        ("thetadot_range", "ranges="),
        ("n_theta", "counts="),
        ("n_thetadot", "counts="),
        ("theta_hi", "scan_end"),
    ],
)
def test_the_sipc_keywords_of_estimate_are_refused_naming_the_new_ones(old, new):
    with pytest.raises(TypeError, match=f"{old}= was renamed: write {re.escape(new)}"):
        estimate(["lqr"], "none", **{old: 3})
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_phi'"):
        estimate(["lqr"], "none", n_phi=3)


def test_the_sipc_result_fields_are_refused_naming_the_new_ones():
    from sim.roa import AxisEstimate, ControllerROA, ROAResult

    c = ControllerROA("lqr", "sipc_lqr", 1.0, 1.0, 0.5, 0.5, 0.4, {}, [[True]], 0.0, 1)
    result = ROAResult("none", None, None, 1.0, [0.0], [], {"lqr": c}, **SIPC_AXES)
    for obj, old, new in (
        (c, "theta_max", "edge"), (c, "theta_max_sampled", "edge_sampled"),
        (c, "theta_max_grid", "edge_grid"), (result, "theta0", "first_values"),
        (result, "thetadot0", "second_values"), (result, "theta_hi", "scan_end"),
        (AxisEstimate(0.5, 0.5, 3), "theta_max", "edge"),
    ):  # fmt: skip
        with pytest.raises(AttributeError, match=f"{old} was renamed: use {new}$"):
            getattr(obj, old)
    assert c.edge == 0.5 and result.first_values == [0.0]
    with pytest.raises(AttributeError, match="no attribute 'phi0'"):
        result.phi0  # noqa: B018


def test_estimate_checks_a_folders_plant_once_and_the_friction_before_any_controller(
    monkeypatch,
):
    """Controllers of one folder share its checks (axes, friction at its contacts): one
    :func:`sim.roa.contact_friction` for three controllers; a friction parameter for a contact
    the plant does not have is refused before any controller is loaded or synthesised."""
    import sim.artifacts

    real, calls = sim.roa.contact_friction, []

    def counted(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(sim.roa, "contact_friction", counted)
    result = estimate(
        ["lqr", "noc3", "noc5"], "none", counts=[2, 2], t_final=1.0, scan_end=0.1,
        scan_step=0.05, bisection_tol=0.01, workers=1,
    )  # fmt: skip
    assert set(result.controllers) == {"lqr", "noc3", "noc5"} and len(calls) == 1

    def refused(*args, **kwargs):
        raise AssertionError("a controller was loaded before the friction was checked")

    monkeypatch.setattr(sim.artifacts, "load_controller", refused)
    with pytest.raises(ValueError, match="friction_params: plant sipc has no contact 'nope'"):
        estimate(["lqr"], {"cart": "lugre"}, friction_params={"nope": {"Fc": 0.1}})
