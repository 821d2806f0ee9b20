"""Plant specs: a built-in name, ``path/to/file.py:function`` or ``package.module:function``,
accepted by ``load_plant``, ``ControllerSpec.plant`` and configuration files alike."""

import hashlib
import json
import textwrap

import pytest
import sympy as sp

from synth import cli
from synth.generate import build_files
from synth.plants import two_input
from synth.specs import ControllerSpec, SpecError, load_plant, plant_source, spec_from_dict

# The same plant as synth.plants.examples.two_input, written out again as a user would.
TWO_INPUT_FILE = """
import sympy as sp
from synth import Plant


def make():
    x1, x2 = sp.symbols("x1 x2", real=True)
    u1, u2 = sp.symbols("u1 u2", real=True)
    a, b = sp.symbols("a b", real=True)
    rhs = [x2 + a * x1**2 - x1 * u2, sp.sin(x1) + x1 * x2 + (1 + x2**2) * u1 + b * u2**2 + u2]
    return Plant([x1, x2], [u1, u2], rhs, parameters={a: 0.5, b: 0.3}, name="mine")
"""


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


def _same_dynamics(p, q):
    assert p.state_names == q.state_names and p.input_names == q.input_names
    assert sp.simplify(p.numeric_rhs() - q.numeric_rhs()) == sp.zeros(p.n, 1)


def test_plant_file_and_module_specs_give_the_plant_their_function_returns(tmp_path):
    path = _write(tmp_path / "plants" / "mine.py", TWO_INPUT_FILE)
    from_file = load_plant(f"{path}:make")
    _same_dynamics(from_file, two_input())
    assert from_file.name == "mine"
    from_module = load_plant("synth.plants.examples:two_input")
    _same_dynamics(from_module, two_input())
    source = plant_source("synth.plants.examples:two_input")
    assert source.module == "synth.plants.examples" and source.path.name == "examples.py"
    assert plant_source("sipc") is None


def test_relative_plant_file_is_resolved_against_the_current_folder(tmp_path, monkeypatch):
    _write(tmp_path / "plants" / "mine.py", TWO_INPUT_FILE)
    monkeypatch.chdir(tmp_path)
    assert load_plant("plants/mine.py:make").name == "mine"
    monkeypatch.chdir(tmp_path / "plants")
    with pytest.raises(SpecError, match="plant file plants/mine.py does not exist"):
        load_plant("plants/mine.py:make")


def test_a_changed_plant_file_is_loaded_again(tmp_path):
    path = _write(tmp_path / "p.py", TWO_INPUT_FILE)
    assert load_plant(f"{path}:make").name == "mine"
    path.write_text(TWO_INPUT_FILE.replace('name="mine"', 'name="changed"'))
    assert load_plant(f"{path}:make").name == "changed"


def test_manifest_records_the_spec_as_given_and_the_plant_files_sha256(tmp_path, monkeypatch):
    path = _write(tmp_path / "plants" / "mine.py", TWO_INPUT_FILE)
    monkeypatch.chdir(tmp_path)
    spec = ControllerSpec("mine_lqr", "plants/mine.py:make", 1, ((1.0, 0.0), (0.0, 2.0)),
                          ((1.0, 0.0), (0.0, 1.0)), parameters=(("a", 0.25),))  # fmt: skip
    files = build_files([spec])
    (record,) = json.loads(files["manifest.json"])["specs"]
    assert record["plant"] == "plants/mine.py:make"
    assert record["plant_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert json.loads(files["mine_lqr.coefficients.json"])["parameters"] == {"a": 0.25, "b": 0.3}
    # regeneration from the record (same folder, same file) gives the same bytes
    assert spec_from_dict(record) == spec and build_files([spec_from_dict(record)]) == files
    # a built-in plant records no sha256 (the default set's manifest is unchanged)
    builtin = ControllerSpec("s", "two_input", 1, spec.Q, spec.R)
    assert "plant_sha256" not in json.loads(build_files([builtin])["manifest.json"])["specs"][0]


def test_config_file_plant_path_is_relative_to_the_config_folder(tmp_path, monkeypatch):
    _write(tmp_path / "project" / "plants" / "mine.py", TWO_INPUT_FILE)
    config = tmp_path / "project" / "c.toml"
    config.write_text('plant = "plants/mine.py:make"\ndegree = 2\nq = [1, 3]\nout = "ctl"\n')
    monkeypatch.chdir(tmp_path)
    assert cli.main(["--config", "project/c.toml"]) == 0
    out = tmp_path / "project" / "ctl"
    doc = json.loads((out / "mine_noc2.coefficients.json").read_text())
    assert doc["Q"] == [[1.0, 0.0], [0.0, 3.0]] and doc["R"] == [[1.0, 0.0], [0.0, 1.0]]
    records = json.loads((out / "manifest.json").read_text())["specs"]
    assert [r["kind"] for r in records] == ["controller", "dynamics"]  # the plant, for sim
    for record in records:
        assert record["plant"] == "project/plants/mine.py:make"  # as synth resolved it, from cwd


@pytest.mark.parametrize(
    "spec, message",
    [
        ("", "plant must be a name"),
        ("nonsense", "unknown plant 'nonsense'"),
        ("p.py:", "expected PATH.py:FUNCTION"),
        ("p.py:not-a-name", "expected PATH.py:FUNCTION"),
        ("no_such_package_xyz.mod:f", "cannot import no_such_package_xyz.mod"),
        ("synth.no_such_module:f", "no module named 'synth.no_such_module'"),
        ("synth.plants.examples:nothing", "module synth.plants.examples has no function"),
        ("synth.plants:BUILTIN", "BUILTIN is not a function"),
    ],
)
def test_malformed_or_unknown_specs_are_spec_errors(spec, message):
    with pytest.raises(SpecError, match=message):
        load_plant(spec)
