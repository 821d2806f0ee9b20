"""The ``synth`` and ``sim`` command lines: fast help, one-line errors with exit 2, no writes."""

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from synth import cli
from synth.errors import StabilizabilityError

GENERATED = Path(__file__).resolve().parents[1] / "generated"


def run(*args, cwd=None):
    """``python -m synth ARGS`` in a subprocess (the console script runs the same main)."""
    return subprocess.run(
        [sys.executable, "-m", "synth", *args], capture_output=True, text=True, cwd=cwd
    )


def test_importing_the_cli_pulls_in_no_numerical_library():
    code = (
        "import sys, synth.cli, sim.cli\n"
        "heavy = [m for m in ('sympy', 'numpy', 'scipy', 'casadi') if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.strip() == "", result.stdout


def test_help_and_version_are_fast():
    """The CPU time of the two processes, not the wall time: that follows the machine's load
    (1.4 s on 2 cores shared by a dozen jobs) and not what --help imports."""

    def cpu_seconds():
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime

    start = cpu_seconds()
    helped = run("--help")
    versioned = run("--version")
    elapsed = (cpu_seconds() - start) / 2
    assert helped.returncode == 0 and "generate" in helped.stdout and "sipc" in helped.stdout
    assert versioned.returncode == 0 and versioned.stdout.strip() == "synth (hjb-synth) 0.1.0"
    assert elapsed < 1.0, f"synth --help took {elapsed:.2f} s of CPU"


def test_sim_has_help_version_and_says_there_is_no_command_yet():
    def sim(*args):
        return subprocess.run([sys.executable, "-m", "sim", *args], capture_output=True, text=True)

    assert sim("--help").returncode == 0
    assert sim("--version").stdout.strip() == "sim (hjb-synth) 0.1.0"
    bare = sim()
    assert bare.returncode == 2 and bare.stderr.count("\n") == 1 and "no command" in bare.stderr


BAD_ARGS = {
    "no_command": [],
    "unknown_command": ["bogus"],
    "degree_zero": ["sipc", "--degree", "0"],
    "degree_13": ["sipc", "--degree", "13"],
    "degree_not_int": ["sipc", "--degree", "three"],
    "q_too_short": ["sipc", "--q", "1,1,1"],
    "q_not_numbers": ["sipc", "--q", "1,x,1,1"],
    "q_not_psd": ["sipc", "--q", "1,-1,1,1"],
    "r_not_pd": ["sipc", "--r", "0"],
    "r_too_long": ["sipc", "--r", "1,1"],
    "unstabilisable_q0": ["sipc", "--q", "0,0,0,0"],
    "undetectable_cart": ["sipc", "--q", "0,1,0,0"],
    "unknown_parameter": ["sipc", "--param", "mass=2"],
    "parameter_not_pair": ["sipc", "--param", "M1"],
    "parameter_two_values": ["sipc", "--param", "M2=1,2"],
    "unknown_method": ["sipc", "--method", "guess"],
    "bad_name": ["sipc", "--name", "my-law"],
    "name_a_c_keyword": ["sipc", "--name", "double"],
    "name_a_math_function": ["sipc", "--name", "exp"],
}


@pytest.mark.parametrize("argv", BAD_ARGS.values(), ids=BAD_ARGS.keys())
def test_bad_input_gives_one_error_line_exit_2_and_writes_nothing(tmp_path, capsys, argv):
    out = tmp_path / "out"
    if argv[:1] == ["sipc"]:
        argv = [*argv, "--out", str(out)]
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("synth: error: ") and captured.err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_bad_input_from_the_console_script_is_one_line(tmp_path):
    result = run("sipc", "--degree", "0", "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert result.stderr == "synth: error: degree must be an integer from 1 to 12, got 0\n"
    assert list(tmp_path.iterdir()) == []


def test_synthesis_errors_map_to_one_line(tmp_path, capsys, monkeypatch):
    import synth.generate

    def refuse(spec):
        raise StabilizabilityError("(A, B) is not stabilisable:\nno LQR design exists")

    monkeypatch.setattr(synth.generate, "synthesize_spec", refuse)
    assert cli.main(["sipc", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == "synth: error: (A, B) is not stabilisable: no LQR design exists\n"
    assert list(tmp_path.iterdir()) == []


def test_sipc_writes_the_controller_files_and_show_prints_its_law(tmp_path, capsys):
    out = tmp_path / "ctl"
    assert cli.main(["sipc", "--degree", "3", "--q", "1,1,1,1", "--r", "1", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        ".hjb-synth-output.json",
        "README.md",
        "manifest.json",
        "sipc_dynamics.c",
        "sipc_dynamics.casadi",
        "sipc_dynamics.h",
        "sipc_dynamics_contacts.c",
        "sipc_dynamics_contacts.casadi",
        "sipc_dynamics_contacts.h",
        "sipc_noc3.c",
        "sipc_noc3.casadi",
        "sipc_noc3.coefficients.json",
        "sipc_noc3.h",
        "sipc_noc3_closed_loop.c",
        "sipc_noc3_closed_loop.h",
        "sipc_noc3_value.casadi",
    ]
    # Same inputs as the default set's sipc_noc3: the same bytes.
    for name in (
        "sipc_noc3.c",
        "sipc_noc3.coefficients.json",
        "sipc_noc3.casadi",
        "sipc_noc3_closed_loop.c",
    ):
        assert (out / name).read_bytes() == (GENERATED / name).read_bytes()
    capsys.readouterr()
    assert cli.main(["show", str(out / "sipc_noc3")]) == 0
    shown = capsys.readouterr().out
    K = json.loads((out / "sipc_noc3.coefficients.json").read_text())["K"][0]
    assert shown.startswith("sipc_noc3: plant sipc, degree 3")
    assert f"u = {K[0]:.6g}*X + {K[1]:.6g}*theta" in shown


def test_sipc_name_and_parameter_overrides_are_recorded(tmp_path):
    out = tmp_path / "ctl"
    argv = ["sipc", "--degree", "1", "--param", "M2=0.25", "--name", "heavy", "--out", str(out)]
    assert cli.main(argv) == 0
    doc = json.loads((out / "heavy.coefficients.json").read_text())
    assert doc["parameters"]["M2"] == 0.25 and doc["name"] == "heavy"
    assert "void heavy(const double *x, double *u)" in (out / "heavy.c").read_text()


def test_sipc_refuses_to_replace_a_folder_it_did_not_write(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("mine")
    assert cli.main(["sipc", "--degree", "1", "--out", str(tmp_path)]) == 2
    assert "hjb-synth did not write it" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


CONFIG = """
plant = "sipc"
degree = 1
q = [1, 2, 3, 4]
r = 0.5
name = "from_config"
out = "ctl"
[parameters]
l = 0.3
"""


def test_config_file_synthesises_the_described_controller(tmp_path):
    (tmp_path / "c.toml").write_text(CONFIG)
    assert cli.main(["--config", str(tmp_path / "c.toml")]) == 0
    doc = json.loads((tmp_path / "ctl" / "from_config.coefficients.json").read_text())
    assert doc["Q"] == [[1.0, 0, 0, 0], [0, 2.0, 0, 0], [0, 0, 3.0, 0], [0, 0, 0, 4.0]]
    assert doc["R"] == [[0.5]] and doc["parameters"]["l"] == 0.3 and doc["degree"] == 1


BAD_CONFIGS = {
    "malformed_toml": "degree = = 3\nout = 'o'",
    "unknown_key": CONFIG.replace("[parameters]", "seed = 3\n[parameters]"),
    "unknown_plant": 'plant = "double_pendulum"\nout = "o"',
    "missing_out": "degree = 3",
    "degree_as_string": 'degree = "3"\nout = "o"',
    "q_wrong_length": 'q = [1, 1]\nout = "o"',
    "q_with_a_boolean": 'q = [true, 1, 1, 1]\nout = "o"',
    "q_with_a_string": 'q = [1, 1, 1, "1"]\nout = "o"',
    "r_boolean": 'r = true\nout = "o"',
    "parameters_not_table": 'parameters = 3\nout = "o"',
    "unknown_parameter": 'out = "o"\n[parameters]\nmass = 3',
    "not_utf8": b"\xff\xfe out = 'o'",
}


@pytest.mark.parametrize("text", BAD_CONFIGS.values(), ids=BAD_CONFIGS.keys())
def test_bad_config_gives_one_error_line_exit_2_and_writes_nothing(tmp_path, capsys, text):
    config = tmp_path / "c.toml"
    config.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert cli.main(["--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("synth: error: ") and err.count("\n") == 1
    assert [p.name for p in tmp_path.iterdir()] == ["c.toml"]


def test_unreadable_config_and_config_with_command_are_errors(tmp_path, capsys):
    assert cli.main(["--config", str(tmp_path / "missing.toml")]) == 2
    assert cli.main(["--config", str(tmp_path / "c.toml"), "generate"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2 and all(line.startswith("synth: error: ") for line in lines)


def test_show_rejects_a_file_that_is_not_a_coefficients_file(tmp_path, capsys):
    (tmp_path / "x.coefficients.json").write_text('{"name": 1}')
    assert cli.main(["show", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.parametrize(
    "key, value, message",
    [("0,0,0,0,1", 1.0, "expected 4 exponents"), ("1,0", 1.0, "expected 4 exponents"),
     ("1,0,0,0", None, "not a number"), ("1,0,0,0", "2", "not a number"),
     ("-1,0,0,2", 1.0, "exponents >= 0")],
)  # fmt: skip
def test_show_rejects_malformed_feedback_terms_in_one_line(tmp_path, capsys, key, value, message):
    document = json.loads((GENERATED / "sipc_noc3.coefficients.json").read_text())
    document["feedback"]["u"] = {key: value}
    (tmp_path / "x.coefficients.json").write_text(json.dumps(document))
    assert cli.main(["show", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("synth: error: ") and err.count("\n") == 1 and message in err


def test_verify_delegates_to_synth_verify_main(monkeypatch):
    import synth.verify

    seen = []
    monkeypatch.setattr(synth.verify, "main", lambda args: seen.append(args) or 0, raising=False)
    assert cli.main(["verify", "generated/sipc_noc3", "--samples", "10"]) == 0
    assert seen == [["generated/sipc_noc3", "--samples", "10"]]


@pytest.mark.parametrize(
    "argv", [["verify", "--q", "1,2"], ["verify", "--degrees", "0"], ["verify", "--bogus"]]
)
def test_verify_bad_input_is_one_line_exit_2(capsys, argv):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("synth: error:") and err.count("\n") == 1


def test_negative_option_values_are_values_not_options(tmp_path, capsys):
    # argparse would read "-1,1,1,1" as an unknown option; it must reach the weight check.
    assert cli.main(["sipc", "--q", "-1,1,1,1", "--out", str(tmp_path / "o")]) == 2
    assert "positive semidefinite" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_verify_out_is_written_with_the_usual_mode_and_no_temporary_left(tmp_path):
    import stat

    import synth.verify

    out = tmp_path / "docs" / "verification.md"
    assert synth.verify.main(["--degrees", "1", "--no-reference", "--out", str(out)]) == 0
    assert out.read_text().strip()
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask
    assert [p.name for p in out.parent.iterdir()] == ["verification.md"]
