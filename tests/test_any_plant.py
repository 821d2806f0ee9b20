"""sim for a plant other than the SIPC: the Furuta pendulum from ``synth design`` to ``sim run``,
driven by its manifest's facts, with friction at its two joints."""

import csv
import json
import math

import numpy as np
import pytest

import sim
from sim.cli import main as sim_main
from synth.cli import main as synth_main

#: Joint friction of the QUBE-Servo 2 scale (N m): a few percent of the motor's stall torque.
ARM = {"Fc": 2e-3, "Fs": 3e-3, "vs": 0.1, "sigma0": 5.0, "sigma1": 0.01, "Fv": 0.0}
PENDULUM_FV = 2e-4  # N m s/rad, a viscous pendulum joint: Classic with Fc = 0


@pytest.fixture(scope="module")
def furuta_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("furuta") / "design"
    assert synth_main(["design", "--plant", "furuta", "--degree", "3", "--out", str(out)]) == 0
    return out


def test_the_folder_names_the_plant_and_its_contacts(furuta_folder):
    result = sim.simulate(
        "furuta_noc3", {"arm": "none"}, x0=(0, 0.1, 0, 0), t_final=0.5, generated=furuta_folder
    )
    assert result.state_names == ("theta", "alpha", "thetadot", "alphadot")
    assert result.input_names == ("Vm",) and result.contact_names == ("arm", "pendulum")
    assert result.x.shape == (501, 4) and result.u.shape == (501, 1)
    assert result.friction.shape == result.mode.shape == (501, 2)
    assert result.config["solver"]["engine"] == "compiled"  # two contacts: the kernel runs them
    assert result.config["solver"]["engine_fallback"] is None
    assert result.config["plant"]["coordinates"] == ["theta", "alpha"]
    assert set(result.config["friction"]["contacts"]) == {"arm", "pendulum"}


def test_a_viscous_pendulum_joint_is_the_same_plant_as_a_larger_damping_parameter(furuta_folder):
    """Two routes to one physics: Classic(Fc = 0, Fv = b) at the pendulum joint, or the
    parameter Dp raised by b with no friction there (Dp alphadot is in the dynamics)."""
    common = dict(
        x0=(0.1, 0.15, 0, 0), t_final=3.0, generated=furuta_folder, rtol=1e-10, engine="reference"
    )  # one engine: the Fc = 0 joint runs in it (sim.engine)
    viscous = {"Fc": 0.0, "Fv": PENDULUM_FV}
    by_friction = sim.simulate(
        "furuta_noc3",
        {"pendulum": "classic"},
        friction_params={"pendulum": viscous},
        **common,
    )
    dp = json.loads((furuta_folder / "manifest.json").read_text())["plants"]["furuta"]
    dp = next(p["default"] for p in dp["parameters"] if p["name"] == "Dp")
    by_parameter = sim.simulate(
        "furuta_noc3", {"pendulum": "none"}, parameters={"Dp": dp + PENDULUM_FV}, **common
    )
    assert by_friction.status == by_parameter.status == "ok"
    assert np.all(by_friction.mode[:, 1] == 2)  # no breakaway force: a smooth contact
    np.testing.assert_allclose(by_friction.x, by_parameter.x, rtol=0, atol=1e-7)
    np.testing.assert_allclose(
        by_friction.contact_force("pendulum"),
        PENDULUM_FV * by_friction.state("alphadot"),
        rtol=0,
        atol=1e-12,
    )


def test_the_failure_predicate_of_the_plant_stops_the_run(furuta_folder):
    """|alpha| > pi/2 (the manifest's failure) ends the run as "fell", at |alpha| = pi/2, in
    both engines at the same time."""
    runs = {
        engine: sim.simulate(
            "furuta_noc3",
            {},
            x0=(0, 1.2, 0, 6.0),
            t_final=5.0,
            generated=furuta_folder,
            engine=engine,
        )  # fmt: skip
        for engine in ("auto", "reference")
    }
    result = runs["reference"]
    assert result.status == "fell" and result.fall_time is not None
    assert abs(result.solution.x[-1, 1]) == pytest.approx(math.pi / 2, abs=1e-9)
    assert result.metrics["fell"] and result.metrics["time_of_fall"] == result.fall_time
    compiled = runs["auto"]
    assert compiled.config["solver"]["engine"] == "compiled" and compiled.status == "fell"
    assert compiled.fall_time == pytest.approx(result.fall_time, rel=1e-6)  # rtol 1e-8


def test_the_furuta_at_rest_is_at_rest_in_radians(furuta_folder):
    """The limit-cycle notes of the settled pendulum name its joints' unit, rad (the
    manifest's), not the SIPC cart's metre."""
    result = sim.simulate("furuta_noc3", {"arm": "none"}, x0=(0, 0.1, 0, 0), t_final=30.0,
                          generated=furuta_folder)  # fmt: skip
    assert result.config["plant"]["units"]["theta"] == "rad"
    for state in ("theta", "alpha"):
        notes = result.metrics[f"limit_cycle_{state}"]["notes"]
        assert notes.startswith("at rest:") and notes.endswith(" rad <= floor 1e-06 rad"), notes


def test_sim_run_with_joint_friction_writes_columns_named_after_the_plant(furuta_folder, tmp_path):
    out = tmp_path / "run"
    params = [f"arm.{k}={v!r}" for k, v in ARM.items()] + [f"pendulum.Fv={PENDULUM_FV!r}"]
    argv = ["run", "--generated", str(furuta_folder), "--controller", "furuta_noc3"]
    argv += ["--friction", "arm=lugre,pendulum=classic", "--friction-param", "pendulum.Fc=0"]
    for p in params:
        argv += ["--friction-param", p]
    argv += ["--x0", "0,0.1,0,0", "--t-final", "2", "--out", str(out)]
    assert sim_main(argv) == 0
    with open(out / "trajectory.csv") as fh:
        header = next(csv.reader(fh))
    assert header == [
        "t", "theta", "alpha", "thetadot", "alphadot", "Vm", "disturbance",
        "friction_arm", "friction_pendulum", "mode_arm", "mode_pendulum", "z_arm",
    ]  # fmt: skip
    config = json.loads((out / "config.json").read_text())
    assert config["friction"]["contacts"]["arm"] == {
        "model": "lugre", "class": "LuGre", **ARM,
    }  # fmt: skip
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"error_energy_alpha", "control_energy_Vm", "settling_time_theta"} <= set(metrics)
    assert metrics["error_energy"] == pytest.approx(
        metrics["error_energy_theta"] + metrics["error_energy_alpha"], rel=1e-12
    )


def test_friction_repeated_per_contact_is_one_comma_separated_value(
    furuta_folder, tmp_path, capsys
):
    """``--friction arm=lugre --friction pendulum=classic`` sets both contacts, as the
    comma-separated value does (it once kept the last only); a contact named twice across the
    options is one line, exit 2, nothing written."""
    params = [f"arm.{k}={v!r}" for k, v in ARM.items()] + [f"pendulum.Fv={PENDULUM_FV!r}"]
    base = ["run", "--generated", str(furuta_folder), "--controller", "furuta_noc3",
            "--friction-param", "pendulum.Fc=0", "--x0", "0,0.1,0,0", "--t-final", "0.2"]  # fmt: skip
    for p in params:
        base += ["--friction-param", p]
    configs = []
    for name, friction in (
        ("joined", ["--friction", "arm=lugre,pendulum=classic"]),
        ("repeated", ["--friction", "arm=lugre", "--friction", "pendulum=classic"]),
    ):
        assert sim_main([*base, *friction, "--out", str(tmp_path / name)]) == 0
        configs.append(json.loads((tmp_path / name / "config.json").read_text())["friction"])
    assert configs[0] == configs[1]
    assert configs[1]["contacts"]["pendulum"]["model"] == "classic"
    capsys.readouterr()
    twice = ["--friction", "arm=lugre", "--friction", "arm=classic"]
    assert sim_main([*base, *twice, "--out", str(tmp_path / "twice")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'arm' given twice" in err[0]
    assert not (tmp_path / "twice").exists()


def test_the_readme_furuta_walkthrough_runs(furuta_folder, tmp_path, monkeypatch):
    """README's two commands: its ``synth design`` is the one this module's folder was made
    by; its ``sim run`` runs on that folder as written."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    block = text.split("### The Furuta pendulum from `synth design` to `sim run`")[1]
    design = re.search(r"^synth (design --plant furuta .*)$", block, re.M).group(1).split()
    assert design == ["design", "--plant", "furuta", "--degree", "3", "--out", "build/furuta"]
    run = re.search(r"^sim (run --generated build/furuta .*)$", block, re.M).group(1).split()
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "furuta").symlink_to(furuta_folder)
    monkeypatch.chdir(tmp_path)
    assert sim_main(run) == 0
    metrics = json.loads((tmp_path / "build" / "furuta_run" / "metrics.json").read_text())
    assert metrics["status"] == "ok"


def test_a_contact_without_declared_friction_needs_every_physical_parameter(
    furuta_folder, tmp_path, capsys
):
    """The Furuta's joints declare no friction parameters: the Table 2 defaults (the paper's
    cart, in N) must not fill in at a joint in N m. One line, exit 2; the numerical widths
    (smoothing, Karnopp's band) keep their defaults."""
    argv = ["run", "--generated", str(furuta_folder), "--controller", "furuta_noc3",
            "--friction", "arm=lugre", "--friction-param", "arm.Fc=0.002",
            "--x0", "0,0.1,0,0", "--t-final", "0.1", "--out", str(tmp_path / "run")]  # fmt: skip
    assert sim_main(argv) == 2
    assert not (tmp_path / "run").exists()
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "contact arm" in err and "Fs, vs, sigma0, sigma1, Fv" in err
    karnopp = {"Fc": 2e-3, "Fs": 3e-3, "Fv": 0.0}  # dv left to its default
    run = sim.simulate("furuta_noc3", {"arm": "karnopp"}, friction_params={"arm": karnopp},
                       x0=(0, 0.1, 0, 0), t_final=0.1, generated=furuta_folder)  # fmt: skip
    assert run.status == "ok"
