"""What a repeated ``simulate()`` no longer reads again (issue 13, the routing cost), and that
each of those caches still sees every change: a file edited in place or renamed into place,
another folder, other weights or parameters. The integrity rules themselves are
tests/test_artifact_integrity.py's; here they must hold on the second call as on the first."""

import ctypes
import hashlib
import json
import os
import shutil
import types

import numpy as np
import pytest

import sim.artifacts as artifacts
import sim.cbuild as cbuild
import sim.simulate as simulate_module
from sim.artifacts import (
    ArtifactError,
    generated_dir,
    load_c_library,
    load_controller,
    load_dynamics,
    verify_files,
)

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
GENERATED = generated_dir()
CONTROLLER = ("sipc_lqr.c", "sipc_lqr.casadi", "sipc_lqr.h", "sipc_lqr.coefficients.json")
DYNAMICS = ("sipc_dynamics_contacts.c", "sipc_dynamics_contacts.casadi", "sipc_dynamics_contacts.h")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One cache for the module (keyed by content: the kernel is compiled once)."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture
def generated(tmp_path, monkeypatch, cache):
    """A copy of generated/, the module's cache, and files trusted by their stamps at once
    (``SETTLE_NS = 0``: the copy is seconds old at most, which the default window would
    hash again on every call)."""
    monkeypatch.setenv("HJB_CACHE", str(cache))
    monkeypatch.setattr(cbuild, "SETTLE_NS", 0)
    folder = tmp_path / "generated"
    shutil.copytree(GENERATED, folder)
    return folder


@pytest.fixture
def hashed(monkeypatch):
    """The names of the files sim.artifacts hashes, in order."""
    names = []
    real = artifacts.sha256_file

    def counting(path):
        names.append(os.path.basename(path))
        return real(path)

    monkeypatch.setattr(artifacts, "sha256_file", counting)
    return names


def _vouch(folder, name):
    """Record ``name``'s current sha256 in the manifest (rewritten in place), as a
    regeneration would."""
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"][name] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(manifest))


def _run(folder, **options):
    return simulate_module.simulate("lqr", "none", (0.0, 0.1, 0.0, 0.0), 0.2, generated=folder,
                                    output_step=0.01, **options)  # fmt: skip


def test_a_second_run_hashes_no_artefact_again(generated, hashed):
    _run(generated)
    assert set(CONTROLLER) | set(DYNAMICS) <= set(hashed)
    hashed.clear()
    _run(generated)
    assert hashed == []


@pytest.mark.parametrize("name", CONTROLLER + DYNAMICS)
def test_an_artefact_edited_in_place_after_a_run_is_refused_by_the_next(generated, name):
    _run(generated)
    with open(generated / name, "a") as fh:  # the same file (inode), one byte longer
        fh.write("\n")
    with pytest.raises(ArtifactError, match=f"{name} does not match the sha256"):
        _run(generated)


def test_an_artefact_renamed_into_place_with_the_same_size_and_times_is_refused(generated):
    """A regenerated file renamed over the old one keeps the size and, here, the
    modification time: its inode shows the change."""
    name = "sipc_lqr.casadi"
    path = generated / name
    _run(generated)
    old = path.stat()
    data = bytearray(path.read_bytes())
    data[-1] ^= 1
    other = generated / "other.casadi"
    other.write_bytes(bytes(data))
    os.utime(other, ns=(old.st_atime_ns, old.st_mtime_ns))
    other.replace(path)
    assert path.stat().st_size == old.st_size and path.stat().st_mtime_ns == old.st_mtime_ns
    with pytest.raises(ArtifactError, match=f"{name} does not match the sha256"):
        _run(generated)


def test_a_file_younger_than_the_settle_window_is_hashed_on_every_call(tmp_path, monkeypatch,
                                                                       hashed):  # fmt: skip
    """Within :data:`sim.cbuild.SETTLE_NS` of its last change a file may change again and keep
    its stamp (the file system's clock is coarse): it is hashed on every call until it has
    settled, and from then on by its stamp."""
    folder = tmp_path / "young"
    folder.mkdir()
    path = folder / "data.c"
    path.write_text("double x = 1.0;\n")
    (folder / "manifest.json").write_text(
        json.dumps({"files": {"data.c": hashlib.sha256(path.read_bytes()).hexdigest()}})
    )
    monkeypatch.setattr(cbuild, "SETTLE_NS", 3600 * 10**9)  # every file here is young
    for _ in range(3):
        assert verify_files(folder, ["data.c"])
    assert hashed == ["data.c"] * 3
    monkeypatch.setattr(cbuild, "SETTLE_NS", 0)  # settled
    for _ in range(3):
        assert verify_files(folder, ["data.c"])
    assert hashed == ["data.c"] * 4
    assert not cbuild.settled(cbuild.file_stamp(path), path.stat().st_ctime_ns)
    assert not cbuild.settled(None, 2**62)


def test_an_edited_manifest_is_read_again(generated):
    """The manifest is kept per stamp: one that no longer lists the controller's C, or no
    longer holds the weights a short name resolved to, is seen by the next call."""
    assert load_controller("lqr", generated=generated).name == "sipc_lqr"
    manifest = json.loads((generated / "manifest.json").read_text())
    for spec in manifest["specs"]:
        if spec.get("name") == "sipc_lqr":
            spec["Q"][0][0] = 2.0  # the spec no longer has the identity weights
    (generated / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match="no controller 'lqr'"):
        load_controller("lqr", generated=generated, synthesize=False)
    assert load_controller("sipc_lqr", generated=generated).name == "sipc_lqr"  # by its name
    del manifest["files"]["sipc_lqr.c"]
    (generated / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match="sipc_lqr.c is not listed"):
        load_controller("sipc_lqr", generated=generated)


def test_edited_and_vouched_coefficients_give_the_new_design(generated):
    """A controller read before is read again when a file's digest changes (a regeneration):
    its design parameters come from the new coefficients file."""
    first = load_controller("lqr", generated=generated)
    path = generated / "sipc_lqr.coefficients.json"
    doc = json.loads(path.read_text())
    doc["parameters"]["M1"] = 2.5
    path.write_text(json.dumps(doc))
    _vouch(generated, path.name)
    second = load_controller("lqr", generated=generated)
    assert second is not first
    assert second.design_parameters["M1"] == 2.5 and first.design_parameters["M1"] != 2.5
    assert second.sha256[path.name] == hashlib.sha256(path.read_bytes()).hexdigest()


def test_another_folder_gives_its_own_artefacts(generated, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(generated, other)
    path = other / "sipc_lqr.coefficients.json"
    doc = json.loads(path.read_text())
    doc["parameters"]["M2"] = 0.5
    path.write_text(json.dumps(doc))
    _vouch(other, path.name)
    mine = load_controller("lqr", generated=generated)
    theirs = load_controller("lqr", generated=other)
    assert theirs.folder == other and theirs.design_parameters["M2"] == 0.5
    assert mine.design_parameters["M2"] != 0.5
    assert load_dynamics(other, "sipc").folder == other
    assert _run(other).config["controller"]["folder"] == str(other)


def test_other_weights_resolve_to_another_controller(generated):
    """The short name's resolution is kept per weights: ``noc3`` with other weights than the
    folder's is not the cached ``sipc_noc3``."""
    assert load_controller("noc3", generated=generated).name == "sipc_noc3"
    with pytest.raises(ArtifactError, match="no controller 'noc3'"):
        load_controller("noc3", q=(2, 1, 1, 1), generated=generated, synthesize=False)
    assert load_controller("noc3", q=[1, 1, 1, 1], generated=generated).name == "sipc_noc3"


def test_a_result_cannot_change_the_next_results_record(generated):
    """The artefacts are shared between calls; what a result records of them is its own."""
    first = _run(generated)
    first.config["artifacts"]["controller"]["sha256"].clear()
    first.config["artifacts"]["generator_versions"]["hjb-synth"] = "edited"
    second = _run(generated)
    assert set(second.config["artifacts"]["controller"]["sha256"]) == set(CONTROLLER)
    assert second.config["artifacts"]["generator_versions"].get("hjb-synth") != "edited"


def test_a_c_library_is_rebuilt_when_its_source_or_header_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "cache"))
    src = tmp_path / "src" / "twice.c"
    src.parent.mkdir()
    src.write_text('#include "twice.h"\ndouble twice(double x) { return 2.0 * x; }\n')
    src.with_suffix(".h").write_text("double twice(double x);\n")

    def value(lib):
        fn = lib.twice
        fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
        return fn(2.0)

    first = load_c_library([src], "twice")
    assert load_c_library([src], "twice") is first and value(first) == 4.0
    with open(src, "w") as fh:  # in place, the same size: young files are not kept by stamp
        fh.write('#include "twice.h"\ndouble twice(double x) { return 3.0 * x; }\n')
    second = load_c_library([src], "twice")
    assert second is not first and value(second) == 6.0

    builds = []
    real = artifacts.build_library
    monkeypatch.setattr(artifacts, "build_library", lambda *a: builds.append(a) or real(*a))
    monkeypatch.setattr(cbuild, "SETTLE_NS", 0)  # settled: kept by stamp
    load_c_library([src], "twice")
    assert load_c_library([src], "twice") is second and len(builds) == 1
    with open(src.with_suffix(".h"), "a") as fh:
        fh.write("/* the header changed */\n")
    third = load_c_library([src], "twice")
    assert len(builds) == 2 and third is not second and value(third) == 6.0
    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "another"))  # another cache: built there
    load_c_library([src], "twice")
    assert len(builds) == 3 and list((tmp_path / "another").rglob("libtwice.so"))


def test_find_compiler_searches_again_when_the_compiler_goes_or_the_path_changes(
    tmp_path, monkeypatch
):
    monkeypatch.delenv("CC", raising=False)
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        cc = tmp_path / name / "cc"
        cc.write_text("#!/bin/sh\n")
        cc.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path / "a"))
    assert cbuild.find_compiler() == str(tmp_path / "a" / "cc")
    monkeypatch.setenv("PATH", str(tmp_path / "b"))
    assert cbuild.find_compiler() == str(tmp_path / "b" / "cc")
    (tmp_path / "b" / "cc").unlink()
    assert cbuild.find_compiler() is None
    monkeypatch.setenv("CC", "my-cc -O0")
    assert cbuild.find_compiler() == "my-cc -O0"


class _FakePlant:
    """What :func:`sim.simulate.kinematic_rows` asks of a plant: ``xdot = P x`` with the
    permutation ``P`` of ``rates`` (row i has its 1 in column ``rates[i]``; None: a dynamic
    row), counting its evaluations."""

    def __init__(self, rates, folder="f", sha="0", parameters=None):
        self.rates, self.calls = rates, 0
        n = len(rates)
        self.facts = types.SimpleNamespace(n=n, m=1, k=0)
        self.artifact = types.SimpleNamespace(folder=folder, name="p", sha256={"p.c": sha})
        self.engine, self.parameters = "c", dict(parameters or {"m": 1.0})

    def rhs(self, t, x, u, F):
        self.calls += 1
        return np.array([x[j] if j is not None else 3.0 * x[i] + 1.0
                         for i, j in enumerate(self.rates)])  # fmt: skip


def test_kinematic_rows_are_found_once_per_dynamics_folder_and_parameters():
    rates = (3, 4, 5, None, None, None)  # a plant of three coordinates and their rates
    plant = _FakePlant(rates)
    assert simulate_module.kinematic_rows(plant) == {0: 3, 1: 4, 2: 5}
    calls = plant.calls
    assert simulate_module.kinematic_rows(plant) == {0: 3, 1: 4, 2: 5} and plant.calls == calls
    edited = _FakePlant((None, 2, None), sha="1")  # other dynamics under the same name
    assert simulate_module.kinematic_rows(edited) == {1: 2} and edited.calls > 0
    for other in (_FakePlant((1, None), folder="g"), _FakePlant((1, None), parameters={"m": 2})):
        assert simulate_module.kinematic_rows(other) == {0: 1} and other.calls > 0
    stand_in = types.SimpleNamespace(facts=plant.facts, rhs=plant.rhs)  # no dynamics' identity
    calls = plant.calls
    assert simulate_module.kinematic_rows(stand_in) == {0: 3, 1: 4, 2: 5} and plant.calls > calls


def test_a_manifest_that_has_not_settled_is_read_on_every_call(tmp_path, monkeypatch, cache):
    """With the default window a folder written a moment ago is read afresh each time."""
    monkeypatch.setenv("HJB_CACHE", str(cache))
    folder = tmp_path / "generated"
    shutil.copytree(GENERATED, folder)
    assert load_controller("lqr", generated=folder).name == "sipc_lqr"
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["specs"] = [s for s in manifest["specs"] if s.get("name") != "sipc_lqr"]
    text = json.dumps(manifest)
    (folder / "manifest.json").write_text(text)
    with pytest.raises(ArtifactError, match="no controller 'lqr'"):
        load_controller("lqr", generated=folder, synthesize=False)


def test_a_source_edited_within_one_tick_of_a_coarse_clock_is_rebuilt(tmp_path, monkeypatch):
    # A file system with a coarse clock (stamps rounded to 1000 s): an edit
    # in place at the same size within the tick keeps the stamp. The source is young, so no
    # cache (load_c_library's, build_library's) may hand back the library of the old text.
    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "cache"))
    real_stamp = cbuild.file_stamp

    def coarse(path, **kw):
        st = real_stamp(path, **kw)
        second = 1000 * 10**9  # one tick: the whole test, unless it crosses one (then skip)
        return None if st is None else (*st[:3], st[3] // second * second, st[4] // second * second)

    monkeypatch.setattr(cbuild, "file_stamp", coarse)
    monkeypatch.setattr(artifacts, "file_stamp", coarse)
    monkeypatch.setattr(cbuild, "SETTLE_NS", 3600 * 10**9)  # every file here is young
    src = tmp_path / "src" / "times.c"
    src.parent.mkdir()
    src.with_suffix(".h").write_text("double times(double x);\n")
    for k in range(2, 6):
        stamp = coarse(src) if src.exists() else None
        src.write_text(f'#include "times.h"\ndouble times(double x) {{ return {k}.0 * x; }}\n')
        if stamp is not None and coarse(src) != stamp:
            continue  # the tick passed between the two writes: nothing to show this round
        fn = load_c_library([src], "times").times
        fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
        assert fn(1.0) == float(k)
