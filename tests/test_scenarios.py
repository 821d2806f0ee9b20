"""Scenario files (hjb_paper.scenarios) and the weight-sweep classifier (hjb_paper.weight_sweep)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hjb_paper import cli
from hjb_paper import weight_sweep as ws
from hjb_paper.scenarios import PANELS, ScenarioError, load_scenario, load_scenarios, scenario_paths

GOOD = """
title = "tiny"
paper_figures = ["Fig. 3"]
[model]
x0 = [0.0, 0.1, 0.0, 0.0]
t_final = 2.0
[controller]
names = ["lqr"]
design = "frictionless"
q = [1.0, 1.0, 1.0, 1.0]
r = 1.0
[friction]
models = ["none", "classic"]
[measure]
metrics = ["error_energy"]
[[figure]]
file = "tiny.png"
paper = "Fig. 3"
panels = ["X"]
"""


def _write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ----------------------------------------------------------------------------- shipped files


def test_shipped_scenarios_cover_figures_3_to_8_and_state_design_and_weights():
    scenarios = {s.name: s for s in load_scenarios()}
    papers = {p for s in scenarios.values() for p in s.paper_figures}
    assert {"Fig. 3", "Fig. 4", "Fig. 5", "Fig. 6", "Fig. 7", "Fig. 8"} <= papers
    for s in scenarios.values():
        assert s.design in ("frictionless", "viscous")
        assert len(s.q) == 4 and s.r > 0
        assert s.figures and all(set(f.panels) <= set(PANELS) for f in s.figures)
    # the initial states of NOTES.md
    theta0 = {name: s.x0[1] for name, s in scenarios.items()}
    assert theta0["fig3_4_lqr_friction"] == 0.2325
    assert theta0["fig5_6_noc_vs_lqr"] == 0.5232
    assert theta0["fig7_noc_friction"] == theta0["fig8_robustness"] == 0.4534
    fig8 = scenarios["fig8_robustness"]
    assert fig8.parameter_scales == {"M1": 1.2, "M2": 1.1}  # the cart's and pendulum's mass
    assert all(r.kwargs["parameter_scales"] == {"M1": 1.2, "M2": 1.1} for r in fig8.runs())
    assert "true masses M1 x 1.2, M2 x 1.1" in fig8.describe()
    assert fig8.disturbance == "pulse:4:6:1"
    assert set(fig8.frictions) == {"classic", "exponential"}


def test_scenario_runs_are_every_controller_under_every_friction_model():
    s = load_scenario("fig7_noc_friction")
    runs = s.runs()
    assert len(runs) == len(s.controllers) * len(s.frictions)
    assert {(r.controller, r.friction) for r in runs} == {
        (c, f) for c in s.controllers for f in s.frictions
    }
    for run in runs:
        assert run.kwargs["q"] == s.q and run.kwargs["r"] == s.r
        assert run.kwargs["design"] == s.design and run.kwargs["x0"] == s.x0


def test_shipped_scenarios_are_package_data_next_to_the_loader():
    names = [p.name for p in scenario_paths()]
    assert "fig3_4_lqr_friction.toml" in names and len(names) >= 5


# ----------------------------------------------------------------------------- bad files


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: t.replace("x0 = [0.0, 0.1, 0.0, 0.0]", "x0 = [0.0, 0.1]"), "x0"),
        (lambda t: t.replace("t_final = 2.0", "t_final = -1.0"), "t_final"),
        (lambda t: t.replace('models = ["none", "classic"]', 'models = ["stiction"]'), "stiction"),
        (lambda t: t.replace('names = ["lqr"]', 'names = ["pid"]'), "pid"),
        (lambda t: t.replace('design = "frictionless"', 'design = "coulomb"'), "design"),
        (lambda t: t.replace("q = [1.0, 1.0, 1.0, 1.0]\n", ""), "weights"),
        (lambda t: t.replace("r = 1.0", "r = 0.0"), "controller.r"),
        (lambda t: t.replace('panels = ["X"]', 'panels = ["voltage"]'), "voltage"),
        (lambda t: t.replace('file = "tiny.png"', 'file = "../x.png"'), "file"),
        (lambda t: t + "\ncolour = 3\n", "unknown key"),
        (lambda t: t.replace("[model]", "[model]\nmass = 3"), "unknown key"),
        (lambda t: t.replace("title = ", "title == "), "TOML"),
        (lambda t: t.replace("[model]", "[model]\ndisturbance = 'pulse:6:4:1'"), "disturbance"),
        (lambda t: t.replace("[model]", "[model]\nscale.mass = 1.2"), "unknown parameter mass"),
        (lambda t: t.replace("[model]", "[model]\nscale.M1 = 0"), "model.scale.M1"),
        (lambda t: t.replace("[model]", "[model]\nscale = 1.2"), "model.scale must be a table"),
    ],
)
def test_bad_scenario_file_gives_one_line_error_naming_the_file(tmp_path, edit, match):
    path = _write(tmp_path, edit(GOOD))
    with pytest.raises(ScenarioError, match=match) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message and "s.toml" in message


def test_good_tiny_scenario_loads(tmp_path):
    s = load_scenario(_write(tmp_path, GOOD))
    assert s.controllers == ("lqr",) and s.frictions == ("none", "classic")
    assert "Friction: none, classic" in s.describe()


@pytest.mark.parametrize("old, new", [("cart_mass_scale", "M1"), ("pendulum_mass_scale", "M2")])
def test_a_renamed_model_key_is_one_line_naming_the_new_one(tmp_path, capsys, old, new):
    """The scenarios' older mass scales are refused (never read as scales): one line naming
    model.scale.<parameter>, exit 2, nothing written."""
    bad = _write(tmp_path, GOOD.replace("[model]", f"[model]\n{old} = 1.2"))
    out = tmp_path / "figs"
    assert cli.main(["figures", "--scenario", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"sim: error: scenario s.toml: model.{old} was renamed: write model.scale.{new}"
                   " (the plant's names)"]  # fmt: skip
    assert not out.exists()


def test_sim_figures_with_a_bad_scenario_exits_2_and_writes_nothing(tmp_path, capsys):
    bad = _write(tmp_path, GOOD.replace("t_final = 2.0", "t_final = 0"))
    out = tmp_path / "figs"
    assert cli.main(["figures", "--scenario", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sim: error:") and len(err.splitlines()) == 1
    assert not out.exists()


# ----------------------------------------------------------------------------- classifier


def _metrics(**cycle):
    base = {"present": False, "amplitude": 0.0, "period": None}
    base.update(cycle)
    return {"settling_time": None, "settling_tolerance": 1e-3, "limit_cycle": base}


def test_classify_from_status_and_metrics_alone():
    fell = ws.classify("fell", {"time_of_fall": 9.2, "limit_cycle": {}}, [0.1, 1.5708])
    assert (fell.kind, fell.fall_time) == ("falls", 9.2)
    cycle = ws.classify("ok", _metrics(present=True, amplitude=0.1, period=3.5), [0.05, 0.0])
    assert (cycle.kind, cycle.amplitude, cycle.period) == ("limit cycle", 0.1, 3.5)
    settled = {**_metrics(amplitude=1e-9), "settling_time": 4.0}
    assert ws.classify("ok", settled, [1e-5, 1e-6]).kind == "settles"
    stuck = ws.classify("ok", _metrics(amplitude=0.0), [0.02, 0.0])
    assert (stuck.kind, stuck.final_x) == ("rests off origin", 0.02)
    assert ws.classify("ok", _metrics(amplitude=0.01), [0.3, 0.0]).kind == "still moving"
    assert ws.classify("chattering", {}, [0, 0]).kind == "chattering"


def _final_half_amplitude(result):
    keep = result.t >= result.t[-1] / 2
    x = result.x[keep, 0]
    return 0.5 * (x.max() - x.min())


def test_sweep_classifier_on_small_runs_settles_falls_and_limit_cycle():
    import sim

    x0 = (0.0, 0.2325, 0.0, 0.0)
    settling = sim.simulate("lqr", "none", x0, 20.0)
    assert ws.classify(settling.status, settling.metrics, settling.x[-1]).kind == "settles"
    assert np.max(np.abs(settling.x[-1, :2])) < 1e-3  # oracle: it is at the origin

    falling = sim.simulate("lqr", "classic", x0, 15.0)  # Q = I, R = 1: Fv destabilises it
    outcome = ws.classify(falling.status, falling.metrics, falling.x[-1])
    assert outcome.kind == "falls"
    assert abs(abs(falling.x[-1, 1]) - math.pi / 2) < 1e-3  # oracle: the angle reached pi/2
    assert 5.0 < outcome.fall_time < 15.0

    cycling = sim.simulate("lqr", "classic", x0, 40.0, q=(100, 1, 1, 1), r=1.0)
    outcome = ws.classify(cycling.status, cycling.metrics, cycling.x[-1])
    assert outcome.kind == "limit cycle"
    # oracle: half peak-to-peak of X in the second half, read off the trajectory directly
    assert outcome.amplitude == pytest.approx(_final_half_amplitude(cycling), rel=1e-6)
    assert 0.05 < outcome.amplitude < 0.2 and 2.0 < outcome.period < 6.0


def _run(q_label, r, friction, kind, controller="lqr", theta0=0.2325, amplitude=0.1):
    outcome = ws.Outcome(
        kind,
        amplitude=amplitude if kind == "limit cycle" else None,
        period=3.0 if kind == "limit cycle" else None,
        fall_time=5.0 if kind == "falls" else None,
        final_x=0.0,
    )
    return ws.SweepRun(
        q_label, ws.Q_GRID[q_label], r, controller, friction, "frictionless", theta0, outcome
    )


def _cells(q_label, r, kinds):
    frictions = ("none", "classic", "exponential", "lugre")
    return [_run(q_label, r, f, k) for f, k in zip(frictions, kinds, strict=True)]


def test_premise_weights_picks_the_premise_weight_closest_to_identity_and_one():
    lc = ("settles", "limit cycle", "limit cycle", "limit cycle")
    runs = (
        _cells("I", 1.0, ("settles", "falls", "falls", "falls"))
        + _cells("I", 0.01, lc)
        + _cells("I", 0.1, lc)
        + _cells("diag(100,1,1,1)", 1.0, lc)
        + _cells("diag(1,100,1,1)", 0.1, ("settles", "limit cycle", "settles", "limit cycle"))
    )
    assert ws.premise_weights(runs) == ("I", (1.0, 1.0, 1.0, 1.0), 0.1)
    assert ws.premise_weights(runs[:4]) is None


def test_sweep_runs_round_trip_through_the_json_file(tmp_path):
    runs = _cells("I", 0.1, ("settles", "limit cycle", "falls", "rests off origin"))
    path = tmp_path / "sweep.json"
    ws.write_sweep(path, runs, {"t_final": 60.0})
    back, meta = ws.load_sweep(path)
    assert back == runs and meta == {"t_final": 60.0}
    table = ws.sweep_table(back, "lqr", "frictionless", 0.2325)
    assert table == [["I", "0.1", "S", "LC 0.1/3", "F 5", "R 0"]]


def test_sim_weight_sweep_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "sweep.json"
    bad = (["--r", "-1"], ["--r", "1,nan"], ["--q", "diag(2,2,2,2)"], ["--t-final", "0"],
           ["--workers", "x"], ["--workers", "0"], ["--workers", "1.5"])  # fmt: skip
    for args in bad:
        assert cli.main(["weight-sweep", "--out", str(out), *args]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("sim: error:") and len(err.splitlines()) == 1
    assert not out.exists()


def test_sim_weight_sweep_small_grid_writes_classified_runs(tmp_path):
    out = tmp_path / "sweep.json"
    args = ["weight-sweep", "--out", str(out), "--q", "I", "--r", "1", "--t-final", "12"]
    assert cli.main([*args, "--workers", "1"]) == 0
    doc = json.loads(out.read_text())
    kinds = {
        (r["controller"], r["friction"], r["design"], r["theta0"]): r["outcome"]["kind"]
        for r in doc["runs"]
    }
    assert kinds[("lqr", "classic", "frictionless", 0.2325)] == "falls"
    assert kinds[("lqr", "none", "frictionless", ws.THETA0_ENERGY)] in ("settles", "still moving")
    assert set(kinds.values()) <= set(ws.OUTCOMES)


# ----------------------------------------------------------------------------- design model


def _linearisation(plant, eps=1e-6):
    """A, B of the simulated plant by central differences (independent of synth's Taylor)."""
    n = 4
    A, B = np.zeros((n, n)), np.zeros((n, 1))
    for j in range(n):
        dx = np.zeros(n)
        dx[j] = eps
        A[:, j] = (plant.rhs(0.0, dx, 0.0) - plant.rhs(0.0, -dx, 0.0)) / (2 * eps)
    B[:, 0] = (plant.rhs(0.0, np.zeros(n), eps) - plant.rhs(0.0, np.zeros(n), -eps)) / (2 * eps)
    return A, B


def test_viscous_design_lqr_gain_is_the_care_gain_of_the_plant_with_minus_fv_xdot():
    from scipy.linalg import solve_continuous_are

    from sim.simulate import prepare

    setup = prepare("lqr", "classic", (0, 0.1, 0, 0), 1.0, design="viscous")
    assert setup.config["controller"]["name"] == "sipc_viscous_lqr"
    assert setup.config["plant"]["design_parameters"]["Fv"] == 3.0
    A, B = _linearisation(setup.plant)
    A_viscous = A - 3.0 * B @ np.array([[0.0, 0.0, 1.0, 0.0]])  # cart force u - Fv Xdot
    P = solve_continuous_are(A_viscous, B, np.eye(4), np.eye(1))
    K = -(B.T @ P)[0]  # u = K x, R = 1, cost without 1/2
    assert np.allclose(setup.config["controller"]["K"], K, rtol=1e-6, atol=1e-8)
    frictionless = prepare("lqr", "classic", (0, 0.1, 0, 0), 1.0)
    assert not np.allclose(frictionless.config["controller"]["K"], K, rtol=1e-3)


def test_import_sim_is_lazy_and_sim_simulate_runs():
    import subprocess
    import sys

    code = (
        "import sys, sim; assert 'sim.simulate' not in sys.modules; "
        "r = sim.simulate('lqr', 'none', (0, 0.1, 0, 0), 0.5); print(r.status)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_sim_figures_refuses_scenarios_whose_figures_are_the_same_file(tmp_path, capsys):
    from hjb_paper.cli import main

    shipped = load_scenario("fig3_4_lqr_friction")
    twin = tmp_path / "twin.toml"
    twin.write_text(shipped.path.read_text())  # same figure file names
    argv = ["figures", "--scenario", "fig3_4_lqr_friction", "--scenario", str(twin)]
    assert main([*argv, "--out", str(tmp_path / "figs")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "figure file names clash" in err
    assert not (tmp_path / "figs").exists()


def test_sim_figures_refuses_two_scenario_files_with_one_stem(tmp_path, capsys):
    """a/s.toml and b/s.toml: their results are keyed by the stem, so the second would
    silently replace the first's data in the first's figure."""
    from hjb_paper.cli import main

    text = load_scenario("fig3_4_lqr_friction").path.read_text()
    paths = []
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        path = tmp_path / folder / "s.toml"
        path.write_text(text.replace('file = "', f'file = "{folder}_'))  # distinct figure files
        paths.append(str(path))
    argv = ["figures", "--scenario", paths[0], "--scenario", paths[1], "--out", str(tmp_path / "f")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "two scenarios named s" in err
    assert not (tmp_path / "f").exists()


# ----------------------------------------------------------------------------- the paper's names


def test_the_papers_cart_and_pendulum_are_the_states_x_and_theta(tmp_path):
    """The paper's per-body names come out where the paper uses them, mapped by state name on
    the generic metrics: the running energies of figs. 5b/6b (panels) and the results.json
    metrics ``cart_*``/``pendulum_*``, against trapezoid integrals of the trajectory's columns
    X and theta (the SIPC's state order [X, theta, Xdot, thetadot])."""
    from scipy.integrate import cumulative_trapezoid

    from hjb_paper.figures import RESULTS, _signal, run_scenario, write_figures
    from hjb_paper.names import paper_metrics

    panels = '["X", "cart_error_energy", "pendulum_error_energy", "error_energy"]'
    sc = load_scenario(_write(tmp_path, GOOD.replace('["X"]', panels)))
    res = run_scenario(sc)["lqr/classic"]
    X, theta = res.x[:, 0], res.x[:, 1]
    running = {"cart_error_energy": X * X, "pendulum_error_energy": theta * theta}
    running["error_energy"] = X * X + theta * theta
    for panel, square in running.items():
        expected = cumulative_trapezoid(square, res.t, initial=0.0)
        np.testing.assert_allclose(_signal(res, panel), expected, rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(_signal(res, "theta"), theta)

    named = paper_metrics(res.metrics)
    assert named["cart_error_energy"] == pytest.approx(np.trapezoid(X * X, res.t), rel=1e-12)
    assert named["pendulum_error_energy"] == pytest.approx(
        np.trapezoid(theta * theta, res.t), rel=1e-12
    )
    assert named["cart_settling_time"] == res.metrics["settling_time_X"]
    assert named["pendulum_settling_time"] == res.metrics["settling_time_theta"]
    assert not [k for k in res.metrics if "cart" in k or "pendulum" in k]  # sim's are generic

    write_figures([sc], tmp_path / "figs")
    record = json.loads((tmp_path / "figs" / RESULTS).read_text())
    written = record["scenarios"]["s"]["runs"]["lqr/classic"]["metrics"]
    assert written["cart_error_energy"] == pytest.approx(named["cart_error_energy"], rel=1e-5)
    assert written["pendulum_error_energy"] == written["error_energy_theta"]
    assert "cart_settling_time" in written and "pendulum_settling_time" in written
