#!/usr/bin/env python3
"""Set up a local virtual environment and run the project's main job or its tests.

    python3 bootstrap.py main     # synthesis (make synth), verification, sweep, figures, report
    python3 bootstrap.py test     # the test suite (what CI runs)

Needs only Python >= 3.11, pip and a C compiler. The environment lives in ``.venv`` and is
reinstalled when ``pyproject.toml`` changes.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PY = BIN / ("python.exe" if os.name == "nt" else "python")


def run(*cmd) -> None:
    print("+", " ".join(str(c) for c in cmd), flush=True)
    code = subprocess.call([str(c) for c in cmd], cwd=ROOT)
    if code:
        sys.exit(code)


def ensure_venv() -> None:
    stamp = VENV / ".hjb-synth-installed"
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if PY.exists() and stamp.exists() and stamp.read_text() == digest:
        return
    if not PY.exists():
        venv.EnvBuilder(with_pip=True).create(VENV)
    run(PY, "-m", "pip", "install", "--quiet", "--upgrade", "pip")
    run(PY, "-m", "pip", "install", "--quiet", "-e", ".[dev]")
    stamp.write_text(digest)


def main_job() -> None:
    run(BIN / "synth", "generate", "--out", "generated")
    run(BIN / "synth", "verify", "--out", "docs/verification.md")
    # the paper's figures 3-8: weight sweep, scenarios (PNGs), report with the claims table;
    # these sim commands are the hjb_paper package's, a plugin of sim (its entry point is
    # installed by ensure_venv, which reinstalls whenever pyproject.toml changes)
    run(BIN / "sim", "weight-sweep", "--out", "docs/weight_sweep.json")
    run(BIN / "sim", "figures", "--out", "docs/figures")
    # region of attraction (issue 4) and friction compensation, sections 4-5 (issue 5)
    roa = {"none": ["--friction", "none"],
           "lugre": ["--friction", "lugre", "--q", "1,1,1,1", "--r", "0.1"]}  # fmt: skip
    for name, options in roa.items():
        run(BIN / "sim", "roa", "--controller", "lqr,noc3,noc5", *options, "--out",
            f"docs/roa/{name}")  # fmt: skip
    run(BIN / "sim", "compensate-report", "--out", "docs/compensation.md")
    # figures 11-15: the paper's ANC (signal reading) on the LuGre limit cycle, NOC3
    run(BIN / "sim", "compensate", "--method", "anc-signal", "--signal-only", "--controller",
        "noc3", "--friction", "lugre", "--q", "100,1,1,1", "--r", "1", "--t-final", "120",
        "--output-step", "0.01", "--out", "docs/compensation_run")  # fmt: skip
    run(BIN / "sim", "report", "--out", "docs/report.md", "--roa", "docs/roa/none",
        "--roa", "docs/roa/lugre", "--compensation", "docs/compensation.md",
        "--compensation-run", "docs/compensation_run")  # fmt: skip


def tests() -> None:
    # one worker per core (at most 4), whole test files per worker so that a module's
    # expensive fixtures (e.g. the other-machine runs of test_generated_on_any_cpu) run once
    run(PY, "-m", "pytest", "-p", "no:cacheprovider", "--numprocesses=auto", "--maxprocesses=4",
        "--dist=loadfile")  # fmt: skip


if __name__ == "__main__":
    jobs = {"main": main_job, "test": tests}
    if len(sys.argv) != 2 or sys.argv[1] not in jobs:
        print("usage: python3 bootstrap.py main|test", file=sys.stderr)
        sys.exit(2)
    if sys.version_info < (3, 11):  # noqa: UP036 (bootstrap runs under any python3)
        print("bootstrap: error: Python >= 3.11 is needed", file=sys.stderr)
        sys.exit(2)
    ensure_venv()
    jobs[sys.argv[1]]()
