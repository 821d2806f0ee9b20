"""Installed, not only editable: the package lists every module folder and ships the default
set, and an installed sim runs from any folder without the repository."""

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("synth", "sim", "hjb_paper")
        for p in (ROOT / top).rglob("__init__.py")
    }
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"
    assert config["package-dir"]["hjb_synth_generated"] == "generated"


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_installed_package_runs_sim_from_any_folder_without_the_repository(tmp_path):
    """``pip install`` (not editable) of a copy of the sources into a folder, then ``sim run``
    from an unrelated folder: the default set comes from the installed package data and the
    kernel cache from the user cache, keyed by version, never from a repository path."""
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for name in ("synth", "sim", "hjb_paper", "generated"):
        shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    target = tmp_path / "site"
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
         "--no-build-isolation", "--target", str(target), str(source)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert install.returncode == 0, install.stderr[-2000:]
    shipped = {p.name for p in (target / "hjb_synth_generated").iterdir() if p.is_file()}
    assert shipped >= {p.name for p in (ROOT / "generated").iterdir() if p.is_file()}
    assert not (target / "generated").exists()
    kernel = {p.name for p in (target / "synth" / "kernel").iterdir()}  # the fixed C
    assert kernel >= {p.name for p in (ROOT / "synth" / "kernel").iterdir()}
    shutil.rmtree(source)  # nothing may read the sources any more
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("HJB_GENERATED", "HJB_CACHE")}
    env.update(PYTHONPATH=str(target), HOME=str(tmp_path / "home"), XDG_CACHE_HOME="")
    run = subprocess.run(
        [sys.executable, "-m", "sim", "run", "--controller", "noc3", "--friction", "lugre",
         "--t-final", "1", "--out", "run"],
        cwd=elsewhere, capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert (elsewhere / "run").is_dir()
    cache = tmp_path / "home" / ".cache" / "hjb-synth"
    assert cache.is_dir() and any(cache.rglob("*.so")), "kernel not built in the user cache"
    # the paper's commands come from the installed entry point (sim imports nothing of them)
    paper = subprocess.run(
        [sys.executable, "-m", "sim", "weight-sweep", "--out", "."],
        cwd=elsewhere, capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert paper.returncode == 2 and "is a folder" in paper.stderr, paper.stderr[-2000:]
    scenarios = subprocess.run(
        [sys.executable, "-c", "import hjb_paper; print(len(hjb_paper.load_scenario("
         "'fig7_noc_friction').runs()))"],
        cwd=elsewhere, capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert scenarios.returncode == 0 and int(scenarios.stdout) > 0, scenarios.stderr[-2000:]
    located = subprocess.run(
        [sys.executable, "-c", "import sim.artifacts as a; print(a.generated_dir())"],
        cwd=elsewhere, capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert Path(located.stdout.strip()) == target / "hjb_synth_generated"
    # another plant from the installed package: designed, then simulated with joint friction
    design = subprocess.run(
        [sys.executable, "-m", "synth", "design", "--plant", "furuta", "--degree", "1",
         "--out", "furuta"],
        cwd=elsewhere, capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert design.returncode == 0, design.stderr[-2000:]
    furuta = subprocess.run(
        [sys.executable, "-m", "sim", "run", "--generated", "furuta", "--controller",
         "furuta_lqr", "--friction", "arm=classic", "--friction-param", "arm.Fc=0.002",
         "--friction-param", "arm.Fv=0", "--x0", "0,0.2,0,0", "--t-final", "1", "--out",
         "furuta_run"],
        cwd=elsewhere, capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert furuta.returncode == 0, furuta.stderr[-2000:]
    header = (elsewhere / "furuta_run" / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,theta,alpha,thetadot,alphadot,Vm,") and "friction_arm" in header
