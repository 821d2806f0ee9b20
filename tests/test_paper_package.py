"""The paper is an example on the public API: sim imports nothing of hjb_paper, hjb_paper uses
no private name of sim or synth, and sim finds the paper's commands as a plugin."""

import ast
import tomllib
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

import sim.cli

ROOT = Path(__file__).resolve().parents[1]
PAPER_COMMANDS = ("weight-sweep", "figures", "report", "compensate-report")


def _imports(path: Path):
    """``(module, names)`` of every import statement in ``path`` (any depth)."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ()
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module, tuple(alias.name for alias in node.names)


def test_no_module_of_the_generic_simulator_imports_the_paper():
    found = [
        f"{path.relative_to(ROOT)}: {module}"
        for path in sorted((ROOT / "sim").rglob("*.py"))
        for module, names in _imports(path)
        if module.split(".")[0] == "hjb_paper"
    ]
    assert not found, found


def test_the_paper_uses_only_public_names_of_sim_and_synth():
    """No ``sim._x`` module, no ``_name`` imported from sim or synth."""
    private = [
        f"{path.relative_to(ROOT)}: {module} {names}"
        for path in sorted((ROOT / "hjb_paper").rglob("*.py"))
        for module, names in _imports(path)
        if module.split(".")[0] in ("sim", "synth")
        and (
            any(part.startswith("_") for part in module.split("."))
            or any(name.startswith("_") for name in names)
        )
    ]
    assert not private, private


def test_pyproject_ships_the_paper_and_registers_its_commands():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert {"hjb_paper", "hjb_paper.scenarios"} <= set(config["tool"]["setuptools"]["packages"])
    assert config["tool"]["setuptools"]["package-data"]["hjb_paper.scenarios"] == ["*.toml"]
    assert config["project"]["entry-points"][sim.cli.PLUGIN_GROUP] == {"paper": "hjb_paper.cli"}


@pytest.fixture
def registered(monkeypatch):
    """The paper's entry point as an installed package registers it (whatever this
    environment's install holds)."""
    point = EntryPoint(name="paper", value="hjb_paper.cli", group=sim.cli.PLUGIN_GROUP)
    gone = EntryPoint(name="stale", value="no_such_package.cli", group=sim.cli.PLUGIN_GROUP)
    import importlib.metadata

    def entry_points(group=None):
        return [point, gone] if group == sim.cli.PLUGIN_GROUP else []

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)


def test_sim_runs_the_commands_a_plugin_registers(registered, tmp_path, capsys):
    """``sim weight-sweep`` reaches the paper's command through the entry point (its own
    check of --out answers), and a stale entry point is skipped."""
    import hjb_paper.cli

    assert hjb_paper.cli in sim.cli.find_plugins()
    assert sim.cli.main(["weight-sweep", "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_without_the_plugin_sim_has_no_paper_commands(monkeypatch, capsys):
    import importlib.metadata

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group=None: [])
    for command in PAPER_COMMANDS:
        assert sim.cli.main([command, "--out", "x"]) == 2
        assert "invalid choice" in capsys.readouterr().err


def test_python_m_hjb_paper_is_sim_with_the_paper_commands(monkeypatch, tmp_path, capsys):
    import importlib.metadata

    from hjb_paper.cli import main

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group=None: [])
    assert main(["weight-sweep", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sim: error: ") and "is a folder" in err
