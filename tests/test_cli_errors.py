"""Bad input to every ``sim`` command: one line ``sim: error: ...``, exit 2, nothing written.

Missing generated artefacts, a C compiler that fails, negative numbers as option values, and
the shared number parsing of :mod:`sim.args` (one rule for every option of every command).
"""

import json
import os
import subprocess
import sys

import pytest

from hjb_paper.cli import main
from sim import args as _args


def _one_line_error(capsys, *needles) -> str:
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sim: error: "), captured.err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ missing generated files


@pytest.mark.parametrize(
    "argv, out_name",
    [
        (["weight-sweep", "--q", "I", "--r", "1", "--t-final", "1", "--workers", "1"], "w.json"),
        (["figures"], "figures"),
        (["report", "--no-verify"], "report.md"),
        (["compensate-report", "--t-final", "10", "--jobs", "1"], "comp.md"),
        (["run", "--t-final", "1"], "run"),
        (["compensate", "--method", "none", "--t-final", "1"], "comp"),
    ],
)
def test_missing_generated_files_is_one_line_exit_2(tmp_path, monkeypatch, capsys, argv, out_name):
    monkeypatch.setenv("HJB_GENERATED", str(tmp_path / "nonexistent"))
    out = tmp_path / "out" / out_name
    out.parent.mkdir()
    assert main([*argv, "--out", str(out)]) == 2
    _one_line_error(capsys, "manifest.json is missing")
    assert list(out.parent.iterdir()) == []


def test_missing_generated_files_prints_no_traceback_from_the_entry_point(tmp_path):
    env = {**os.environ, "HJB_GENERATED": str(tmp_path / "nonexistent")}
    proc = subprocess.run(
        [sys.executable, "-m", "hjb_paper", "figures", "--out", str(tmp_path / "f")],
        capture_output=True,
        text=True,
        env=env,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("sim: error: ")
    assert not (tmp_path / "f").exists()


# ------------------------------------------------------------------ a C compiler that fails


@pytest.fixture
def failing_cc(monkeypatch):
    """``$CC`` is ``/bin/false``: every kernel build fails (the compiler is part of the cache
    key, so no kernel built by the real compiler is reused)."""
    monkeypatch.setenv("CC", "/bin/false")


def test_compiled_engine_with_a_failing_compiler_is_one_line_exit_2(tmp_path, capsys, failing_cc):
    out = tmp_path / "run"
    argv = ["run", "--controller", "lqr", "--friction", "none", "--t-final", "1"]
    assert main([*argv, "--engine", "compiled", "--out", str(out)]) == 2
    _one_line_error(capsys, "compiled engine", "does not build")
    assert list(tmp_path.iterdir()) == []


def test_auto_engine_falls_back_to_reference_when_the_kernel_does_not_build(
    tmp_path, capsys, failing_cc
):
    out = tmp_path / "run"
    argv = ["run", "--controller", "lqr", "--friction", "none", "--t-final", "1"]
    assert main([*argv, "--engine", "auto", "--out", str(out)]) == 0
    solver = json.loads((out / "config.json").read_text())["solver"]
    assert solver["engine"] == "reference" and solver["engine_requested"] == "auto"
    assert "does not build" in solver["engine_fallback"]


def test_compensate_with_a_failing_compiler_runs_on_the_reference_engine(
    tmp_path, capsys, failing_cc
):
    out = tmp_path / "comp"
    argv = ["compensate", "--method", "none", "--controller", "lqr", "--t-final", "1"]
    assert main([*argv, "--output-step", "0.01", "--out", str(out)]) == 0
    assert (out / "metrics.json").is_file()


def test_roa_with_a_failing_compiler_is_one_line_exit_2(tmp_path, capsys, failing_cc):
    out = tmp_path / "roa"
    argv = ["roa", "--controller", "lqr", "--friction", "none", "--grid", "2,2"]
    assert main([*argv, "--t-final", "1", "--workers", "1", "--out", str(out)]) == 2
    _one_line_error(capsys, "compiling")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ negative option values


def test_join_negative_values_glues_a_negative_number_to_its_option():
    argv = ["run", "--x0", "-0.1,0.3,0,0", "--q", "1,1,1,1", "--r", "-1", "--delay", "-x"]
    assert _args.join_negative_values(argv) == [
        "run", "--x0=-0.1,0.3,0,0", "--q", "1,1,1,1", "--r=-1", "--delay", "-x",
    ]  # fmt: skip
    assert _args.join_negative_values(["--t-final", "-.5"]) == ["--t-final=-.5"]
    assert _args.join_negative_values(["--x0=-1", "-2"]) == ["--x0=-1", "-2"]


def test_run_accepts_a_negative_initial_state(tmp_path):
    out = tmp_path / "run"
    argv = ["run", "--controller", "lqr", "--friction", "none", "--x0", "-0.1,0.3,0,0"]
    assert main([*argv, "--t-final", "1", "--engine", "reference", "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["x0"] == [-0.1, 0.3, 0.0, 0.0]


@pytest.mark.parametrize(
    "argv, message",
    [
        # negative values reach the value checks (not argparse's "expected one argument")
        (["run", "--t-final", "-3", "--out", "o"], "--t-final: must be > 0"),
        (["compensate", "--method", "dob", "--x0", "-0.1,0.3,0", "--out", "o"], "x0 must have 4"),
        (["compensate-report", "--x0", "-0.1,0.3", "--out", "o.md"], "--x0: expected 4"),
        (["compensate-report", "--jobs", "-3", "--out", "o.md"], "--jobs: must be >= 0"),
        (["roa", "--scan-end", "-1.5", "--out", "o"], "--scan-end: must be > 0"),
        (["weight-sweep", "--r", "-1", "--out", "o.json"], "--r: must be > 0"),
        (["sweep", "c.toml", "--replay", "-1"], "--replay: must be >= 0"),
    ],
)
def test_negative_values_are_option_values_for_every_command(
    tmp_path, monkeypatch, capsys, argv, message
):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    _one_line_error(capsys, message)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ one way to read numbers


@pytest.mark.parametrize(
    "argv, message",
    [
        (["roa", "--grid", "2.5,3"], "--grid: expected 2 integers"),
        (["roa", "--grid", "1,3"], "--grid: must be >= 2"),
        (["roa", "--controller", ","], "--controller: give at least one"),
        (["roa", "--controller", "lqr,,noc3"], "--controller: empty name"),
        (["roa", "--workers", "0"], "--workers: must be >= 1"),
        (["compensate-report", "--jobs", "x"], "--jobs: expected 1 integer"),
        (["compensate-report", "--controllers", ","], "--controllers: give at least one"),
        (["compensate-report", "--t-final", "0"], "--t-final: must be > 0"),
        (["compensate-report", "--r", "1,2"], "--r: expected 1 number"),
        (["compensate", "--method", "dob", "--parameter-error", "nan"], "--parameter-error"),
        (["compensate", "--method", "anc-signal", "--count", "2.5"], "--count"),
        (["run", "--x0", "0,0.1,0,0,0"], "x0 must have 4 entries (X, theta, Xdot, thetadot)"),
        (["run", "--output-step", "0"], "--output-step: must be > 0"),
        (["weight-sweep", "--t-final", "inf"], "--t-final: must be finite"),
        (["sweep", "c.toml", "--out", "o", "--connect-timeout", "0"], "--connect-timeout"),
    ],
)
def test_malformed_numbers_are_one_line_exit_2_nothing_written(
    tmp_path, monkeypatch, capsys, argv, message
):
    monkeypatch.chdir(tmp_path)
    out = [] if "--out" in argv else ["--out", "o.md" if "report" in argv[0] else "o"]
    assert main([*argv, *out]) == 2
    _one_line_error(capsys, message)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--out", "o"],
        ["compensate", "--method", "dob", "--out", "o"],
        ["compensate-report", "--out", "o.md"],
        ["roa", "--out", "o"],
        ["weight-sweep", "--out", "o.json"],
    ],
)
def test_every_command_reads_t_final_the_same_way(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    for bad, message in (("nan", "must be finite"), ("0", "must be > 0"), ("2x", "expected 1")):
        assert main([*argv, "--t-final", bad]) == 2
        _one_line_error(capsys, f"--t-final: {message}")
    assert list(tmp_path.iterdir()) == []


def test_numbers_integers_and_names():
    assert _args.numbers("1, 2.5,-3", "--q") == [1.0, 2.5, -3.0]
    assert _args.numbers("1e-3", "--x", 1, positive=True) == [1e-3]
    assert _args.number("nan", "--x", finite=False) != _args.number("0", "--x")
    assert _args.integers("41,41", "--grid", 2, minimum=2) == [41, 41]
    assert _args.integer("0", "--jobs", minimum=0) == 0
    assert _args.names(" lqr ,noc3", "--controller") == ["lqr", "noc3"]
    bad = [
        lambda: _args.numbers("1,,2", "--q"),
        lambda: _args.numbers("1,2", "--q", 4),
        lambda: _args.numbers("inf", "--x"),
        lambda: _args.number("0", "--x", positive=True),
        lambda: _args.integer("2.5", "--n"),
        lambda: _args.integer("-3", "--jobs", minimum=0),
        lambda: _args.names("", "--controller"),
        lambda: _args.names("a,", "--controller"),
    ]
    for call in bad:
        with pytest.raises(_args.UsageError):
            call()
