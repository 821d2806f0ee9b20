"""The committed ``generated/`` folder is current, reproducible, and computes what it claims."""

import ctypes
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from synth import polynomials as poly
from synth.generate import MANIFEST, OutputError, build_files, synthesize_spec, write_generated
from synth.plants import sipc
from synth.specs import DEFAULT_SPECS, ControllerSpec, DynamicsSpec, SpecError, spec_from_dict

GENERATED = Path(__file__).resolve().parents[1] / "generated"
CONTROLLERS = [s for s in DEFAULT_SPECS if isinstance(s, ControllerSpec)]
DOUBLE_P = ctypes.POINTER(ctypes.c_double)
SAMPLES = 1000


@pytest.fixture(scope="module")
def fresh():
    return build_files(DEFAULT_SPECS)


@pytest.fixture(scope="module")
def controllers():
    return {spec.name: synthesize_spec(spec) for spec in CONTROLLERS}


def sample_states(n=SAMPLES, seed=0):
    """States around upright: |X| < 0.5 m, |theta| < 0.6 rad, rates < 2."""
    return np.random.default_rng(seed).uniform(-1, 1, (n, 4)) * [0.5, 0.6, 2.0, 2.0]


def test_generated_folder_matches_fresh_regeneration(fresh):
    """Fails when generated/ is stale: run `make synth` and commit the result."""
    on_disk = {p.name: p.read_bytes() for p in GENERATED.iterdir() if p.is_file()}
    assert sorted(on_disk) == sorted(fresh), "generated/ has other files than `make synth` writes"
    stale = sorted(name for name in fresh if on_disk[name] != fresh[name])
    assert not stale, f"generated/ is stale ({', '.join(stale)}): run `make synth`"


def test_generation_twice_gives_identical_bytes(tmp_path, fresh):
    first = write_generated(tmp_path / "a", DEFAULT_SPECS)
    assert first == fresh
    on_disk = {p.name: p.read_bytes() for p in (tmp_path / "a").iterdir()}
    assert on_disk == fresh


def test_generation_in_another_process_with_other_hash_seed_cwd_and_locale_is_identical(tmp_path):
    """Set iteration order (PYTHONHASHSEED), the working folder, time zone and locale do not
    reach the bytes: `synth generate` in a fresh interpreter writes generated/ exactly."""
    out = tmp_path / "gen"
    env = {**os.environ, "PYTHONHASHSEED": "4242", "TZ": "Asia/Tokyo", "LC_ALL": "C"}
    cmd = [sys.executable, "-m", "synth", "generate", "--out", str(out)]
    subprocess.run(cmd, cwd=tmp_path, env=env, check=True, capture_output=True)
    written = {p.name: p.read_bytes() for p in out.iterdir()}
    committed = {p.name: p.read_bytes() for p in GENERATED.iterdir() if p.is_file()}
    assert written == committed


def test_manifest_lists_every_file_with_its_sha256_and_the_default_specs():
    manifest = json.loads((GENERATED / MANIFEST).read_text())
    files = {p.name for p in GENERATED.iterdir()} - {MANIFEST}
    assert set(manifest["files"]) == files
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((GENERATED / name).read_bytes()).hexdigest() == digest
    assert tuple(spec_from_dict(d) for d in manifest["specs"]) == DEFAULT_SPECS
    assert manifest["versions"]["hjb-synth"] == "0.1.0"


def test_default_set_uses_identity_weights():
    for spec in CONTROLLERS:
        assert np.array_equal(spec.Q, np.eye(4)) and np.array_equal(spec.R, np.eye(1))
    assert [s.degree for s in CONTROLLERS] == [1, 3, 5]


@pytest.mark.parametrize("spec", CONTROLLERS, ids=lambda s: s.name)
def test_coefficients_json_reads_back_to_the_synthesised_series(spec, controllers):
    controller = controllers[spec.name]
    doc = json.loads((GENERATED / f"{spec.name}.coefficients.json").read_text())
    assert np.array_equal(doc["K"], controller.K) and np.array_equal(doc["P"], controller.P)
    assert doc["degree"] == spec.degree and doc["state_names"] == list(controller.state_names)
    for k, c in controller.feedback_terms.items():
        for row, v in zip(poly.exponents(4, k), c[0], strict=True):
            key = ",".join(map(str, row))
            assert doc["feedback"]["u"].get(key, 0.0) == v  # exact: floats round-trip
    for k, c in controller.value_terms.items():
        for row, v in zip(poly.exponents(4, k), c, strict=True):
            assert doc["value"].get(",".join(map(str, row)), 0.0) == v
    assert len(doc["value"]) == sum(np.count_nonzero(c) for c in controller.value_terms.values())


@pytest.mark.parametrize("spec", CONTROLLERS, ids=lambda s: s.name)
def test_generated_c_and_casadi_controllers_match_synthesised_feedback(build_c, spec, controllers):
    name = spec.name
    controller = controllers[name]
    lib = build_c(
        {
            f"{name}.c": (GENERATED / f"{name}.c").read_bytes(),
            f"{name}.h": (GENERATED / f"{name}.h").read_bytes(),
        }
    )
    fn = getattr(lib, name)
    fn.argtypes = [DOUBLE_P, DOUBLE_P]
    fn.restype = None
    X = sample_states()
    expected = controller.feedback(X)[:, 0]
    u = (ctypes.c_double * 1)()
    from_c = np.empty(SAMPLES)
    for i, x in enumerate(X):
        fn((ctypes.c_double * 4)(*x), u)
        from_c[i] = u[0]
    # Rounding-error scale: the sum of the absolute values of the terms.
    scale = poly.evaluate({k: np.abs(c) for k, c in controller.feedback_terms.items()}, abs(X))
    scale = scale[:, 0]
    assert np.all(np.abs(from_c - expected) <= 1e-12 * scale)
    f = ca.Function.load(str(GENERATED / f"{name}.casadi"))
    from_casadi = np.array(f.map(SAMPLES)(X.T)).ravel()
    assert np.all(np.abs(from_casadi - expected) <= 1e-12 * scale)
    V = ca.Function.load(str(GENERATED / f"{name}_value.casadi"))
    values = controller.value(X)
    assert np.allclose(np.array(V.map(SAMPLES)(X.T)).ravel(), values, rtol=1e-12, atol=0)


def test_generated_dynamics_match_lambdified_plant_at_default_parameters(build_c):
    plant = sipc()
    f = sp.lambdify(
        list(plant.states) + list(plant.inputs) + list(plant.parameters),
        list(plant.rhs),
        modules="math",
    )
    p = list(plant.parameters.values())
    lib = build_c(
        {
            "sipc_dynamics.c": (GENERATED / "sipc_dynamics.c").read_bytes(),
            "sipc_dynamics.h": (GENERATED / "sipc_dynamics.h").read_bytes(),
        }
    )
    fn = lib.sipc_dynamics
    fn.argtypes = [DOUBLE_P] * 4
    fn.restype = None
    F = ca.Function.load(str(GENERATED / "sipc_dynamics.casadi"))
    rng = np.random.default_rng(3)
    xdot = (ctypes.c_double * 4)()
    for x in sample_states(200, seed=4) * 3:
        u = rng.uniform(-10, 10)
        expected = np.array(f(*x, u, *p), dtype=float)
        fn((ctypes.c_double * 4)(*x), (ctypes.c_double * 1)(u), (ctypes.c_double * 4)(*p), xdot)
        tol = 1e-12 * np.maximum(np.abs(expected), 1.0)
        assert np.all(np.abs(np.array(xdot[:]) - expected) <= tol)
        assert np.all(np.abs(np.array(F(x, u, p)).ravel() - expected) <= tol)


def test_readme_states_conventions_and_each_law():
    readme = (GENERATED / "README.md").read_text()
    assert "Q = I4" in readme and "R = 1" in readme and "no 1/2" in readme
    for spec in DEFAULT_SPECS:
        assert f"## {spec.name}:" in readme
    K = json.loads((GENERATED / "sipc_lqr.coefficients.json").read_text())["K"][0]
    assert f"{K[1]:.6g}*theta" in readme


# ---------------------------------------------------------------------------------------------
# Atomic replacement (small, fast specifications)

SMALL = [
    ControllerSpec("cubic3", "scalar_cubic", 3, ((1.0,),), ((1.0,),)),
    DynamicsSpec("cubic_dynamics", "scalar_cubic"),
]


def leftovers(folder: Path):
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith("."))


def test_write_generated_replaces_the_folder_as_a_whole(tmp_path):
    out = tmp_path / "gen"
    write_generated(out, DEFAULT_SPECS[:1])
    write_generated(out, SMALL)
    assert sorted(p.name for p in out.iterdir()) == sorted(build_files(SMALL))
    assert leftovers(out) == []


def test_invalid_spec_leaves_existing_folder_untouched(tmp_path):
    out = tmp_path / "gen"
    before = write_generated(out, SMALL)
    bad = ControllerSpec("bad", "scalar_cubic", 3, ((-1.0,),), ((1.0,),))
    with pytest.raises(ValueError, match="semidefinite"):
        write_generated(out, [bad])
    with pytest.raises(SpecError, match="unknown plant"):
        write_generated(out, [DynamicsSpec("d", "nope")])
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert leftovers(out) == []


def test_failure_while_writing_leaves_existing_folder_untouched(tmp_path, monkeypatch):
    out = tmp_path / "gen"
    before = write_generated(out, SMALL)
    calls = []
    original = Path.write_bytes

    def failing(self, data):
        calls.append(self)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return original(self, data)

    monkeypatch.setattr(Path, "write_bytes", failing)
    with pytest.raises(OSError):
        write_generated(out, SMALL[:1])
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert leftovers(out) == []


def test_write_generated_refuses_a_folder_it_did_not_write(tmp_path):
    out = tmp_path / "notes"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    with pytest.raises(OutputError, match="hjb-synth did not write it"):
        write_generated(out, SMALL)
    assert (out / "mine.txt").read_text() == "keep me"


def test_spec_names_whose_files_clash_are_refused():
    from synth.specs import ControllerSpec

    eye = tuple(tuple(1.0 if i == j else 0.0 for j in range(4)) for i in range(4))
    specs = [ControllerSpec("a", "sipc", 1, eye, ((1.0,),)),
             ControllerSpec("a_value", "sipc", 1, eye, ((1.0,),))]  # fmt: skip
    with pytest.raises(OutputError, match="clashing"):
        build_files(specs)  # a's value function is a_value.casadi, a_value's function too
