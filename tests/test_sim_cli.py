"""The ``sim run`` command: outputs, bad input (one line, exit 2, nothing written), lazy imports."""

import json
import subprocess
import sys

import numpy as np
import pytest

from sim.cli import UsageError, main
from sim.provenance import REPOSITORY
from synth.files import MARKER

METRIC_KEYS = {
    "error_energy",
    "error_energy_X",
    "error_energy_theta",
    "settling_time",
    "settling_time_X",
    "control_energy_u",
    "control_energy",
    "max_abs_u",
    "fell",
    "limit_cycle",
}


def test_run_writes_trajectory_metrics_plot_and_config(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--controller", "noc3", "--friction", "lugre", "--x0", "0,0.3488,0,0"]
    argv += ["--t-final", "2", "--disturbance", "pulse:0.5:1:1", "--out", str(out)]
    assert main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["config.json", "metrics.json", "trajectory.csv", "trajectory.npz", "trajectory.png"]
        + [MARKER]
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert METRIC_KEYS <= set(metrics)
    assert {"present", "amplitude", "period", "frequencies"} <= set(metrics["limit_cycle"])
    config = json.loads((out / "config.json").read_text())
    assert config["controller"]["name"] == "sipc_noc3"
    assert config["plant"]["disturbance"] == "pulse:0.5:1.0:1.0"
    assert {"numpy", "scipy", "casadi"} <= set(config["versions"])
    assert "sipc_noc3.casadi" in config["artifacts"]["controller"]["sha256"]
    # no absolute path into this checkout: artefacts inside the repository are relative to it
    assert config["controller"]["folder"] == "generated"
    assert config["solver"]["method"] == "dopri5"  # method=auto, Table 2 bristles
    assert str(REPOSITORY) not in json.dumps(config)
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["t", "X", "theta", "Xdot", "thetadot", "u"]
    assert "z" in header and "friction" in header
    data = np.load(out / "trajectory.npz")
    assert data["x"].shape == (data["t"].size, 4)
    assert data["t"][-1] == pytest.approx(2.0)
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no temporary folder left
    assert "ok" in capsys.readouterr().out


def test_run_replaces_an_output_folder_it_wrote(tmp_path):
    out = tmp_path / "run"
    argv = ["run", "--controller", "lqr", "--friction", "none", "--t-final", "0.5"]
    assert main([*argv, "--out", str(out)]) == 0
    (out / "metrics.json").write_text("stale")
    assert main([*argv, "--out", str(out)]) == 0
    assert (out / "metrics.json").read_text() != "stale"


@pytest.mark.parametrize(
    "extra",
    [
        ["--controller", "pid"],
        ["--friction", "stiction"],
        ["--x0", "0,0.1,0"],
        ["--x0", "0,nan,0,0"],
        ["--x0", "0,a,0,0"],
        ["--t-final", "0"],
        ["--t-final", "-3"],
        ["--parameter-scale", "M1=-1.2"],
        ["--parameter-scale", "M2=0"],
        ["--parameter-scale", "M9=1.2"],
        ["--disturbance", "pulse:4:6"],
        ["--disturbance", "step:4:6:1"],
        ["--friction-param", "Fc"],
        ["--friction-param", "Fc=-1"],
        ["--friction-param", "sigma9=1"],
        ["--sample-time", "0"],
        ["--delay"],
        ["--q", "1,1"],
        ["--r", "-1"],
        ["--saturation", "-5"],
        ["--engine", "fortran"],
        ["--bogus"],
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, extra):
    out = tmp_path / "run"
    code = main(["run", "--controller", "lqr", "--friction", "classic", *extra, "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sim: error: "), captured.err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv, replacement",
    [
        (["run", "--cart-mass-scale", "1.2"], "--parameter-scale M1=VALUE"),
        (["run", "--pendulum-mass-scale=1.1"], "--parameter-scale M2=VALUE"),
        (["compensate", "--cart-mass-scale", "1.2"], "--parameter-scale M1=VALUE"),
        (["roa", "--theta-range", "-1,1"], "--range theta=LOW,HIGH"),
        (["roa", "--thetadot-range", "-3,3"], "--range thetadot=LOW,HIGH"),
    ],
)
def test_a_removed_sipc_option_is_one_line_naming_its_replacement(tmp_path, capsys, argv,
                                                                   replacement):  # fmt: skip
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    flag = argv[1].partition("=")[0]
    assert err == [f"sim: error: {flag} was removed: write {replacement}"]
    assert list(tmp_path.iterdir()) == []


def test_missing_generated_files_is_bad_input(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "run"
    assert main(["run", "--generated", str(empty), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "manifest.json" in err[0]
    assert not out.exists()


def test_no_command_is_bad_input(capsys):
    assert main([]) == 2
    assert capsys.readouterr().err.startswith("sim: error: no command")


def test_help_imports_nothing_heavy_and_module_entry_point_works():
    code = (
        "import sys; import sim.cli; "
        "heavy = {'numpy', 'scipy', 'casadi', 'sympy', 'matplotlib'} & set(sys.modules); "
        "assert not heavy, heavy"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    proc = subprocess.run(
        [sys.executable, "-m", "sim", "run", "--help"], capture_output=True, text=True
    )
    assert proc.returncode == 0 and "--sample-time" in proc.stdout
    proc = subprocess.run(
        [sys.executable, "-m", "sim", "run", "--t-final", "0", "--out", "unused"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1


def test_outputs_write_non_finite_metrics_as_null(tmp_path):
    import dataclasses

    from sim.output import write_outputs
    from sim.simulate import simulate

    result = simulate("lqr", "none", x0=(0.0, 0.1, 0.0, 0.0), t_final=0.5)
    metrics = {**result.metrics, "settling_time": float("nan"), "max_abs_u": np.float64(np.inf)}
    config = {**result.config, "extra": np.float64(np.nan)}
    result = dataclasses.replace(result, metrics=metrics, config=config)
    out = write_outputs(tmp_path / "run", result)
    text = (out / "metrics.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    written = json.loads(text)
    assert written["settling_time"] is None and written["max_abs_u"] is None
    assert json.loads((out / "config.json").read_text())["extra"] is None


def test_run_with_stiff_bristles_takes_the_linearly_implicit_integrator(tmp_path):
    out = tmp_path / "stiff"
    argv = ["run", "--controller", "lqr", "--friction", "lugre", "--t-final", "2"]
    argv += ["--friction-param", "sigma0=1e5", "--friction-param", "sigma1=316", "--out", str(out)]
    assert main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["solver"]["method"] == "rodas4"
    # the step counts stay out of the written config (they follow libm's last bits,
    # sim.provenance.portable) and are in the run's own config
    from sim.simulate import simulate

    params = {"sigma0": 1e5, "sigma1": 316.0}
    run = simulate("lqr", "lugre", t_final=2.0, friction_params=params)
    assert run.config["solver"]["method"] == "rodas4"
    assert run.config["solver"]["counts"]["steps"] < 5000  # DOPRI5 would need ~19 000 for 2 s


def test_roa_default_axes_are_the_failure_predicates_state_and_its_rate():
    """By the manifest, not by the SIPC's names: the SIPC's theta (|theta| > pi/2) and
    thetadot; a Furuta-like plant's pendulum alpha, not its arm theta; no failure predicate,
    no default (one line asking for --axes)."""
    from sim.sweep import PlantNames, plant_names
    from sim.sweep_cli import default_axes

    assert default_axes(plant_names()) == ["theta", "thetadot"]
    furuta = PlantNames(
        "furuta", ("theta", "alpha", "thetadot", "alphadot"), ("Jr",), (0, 0.1, 0, 0),
        ("rad", "rad", "rad/s", "rad/s"), ("arm", "pendulum"), "Abs(alpha) > pi/2",
    )  # fmt: skip
    assert default_axes(furuta) == ["alpha", "alphadot"]
    odd = PlantNames("odd", ("a", "b", "c"), (), (0, 0, 0), failure="Abs(b) > 1")
    assert default_axes(odd) == ["b"]
    with pytest.raises(UsageError, match="--axes: give one or two states of vdp"):
        default_axes(PlantNames("vdp", ("x", "xdot"), ("mu",), (1, 0)))


def test_roa_default_ranges_go_by_the_axis_unit(tmp_path, capsys):
    """An angle and an angular rate have default ranges (the SIPC's), a position none: the
    command asks for it in one line before any run, nothing written."""
    from sim.sweep_cli import RANGES

    assert RANGES == {"rad": (-1.2, 1.2), "rad/s": (-3.0, 3.0)}
    out = tmp_path / "roa"
    assert main(["roa", "--axes", "theta,X", "--out", str(out)]) == 2
    assert (
        capsys.readouterr().err
        == "sim: error: --range: give X=LOW,HIGH (no default range for it)\n"
    )
    assert not out.exists()


def test_a_viscous_design_is_the_plants_own_and_never_the_sipcs(tmp_path, capsys):
    """``--design viscous`` asks for ``<plant>_viscous`` (the SIPC's sipc_viscous): a Furuta
    folder holds no furuta_viscous design, so it is one line naming what the folder holds,
    nothing written, and no SIPC controller is synthesised or simulated instead."""
    from synth.cli import main as synth

    folder = tmp_path / "furuta"
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(folder)]) == 0
    capsys.readouterr()
    out = tmp_path / "run"
    argv = ["run", "--generated", str(folder), "--controller", "lqr", "--design", "viscous",
            "--x0", "0,0.1,0,0", "--t-final", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 2 and not out.exists()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plant furuta_viscous" in err and "furuta_lqr" in err, err
    assert "sipc" not in err
