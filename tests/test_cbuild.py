"""The one C builder (sim.cbuild.build_library) and the two loaders on it.

:func:`sim.artifacts.load_c_library` (controller and dynamics C) and
:func:`sim.compiled.load_kernel` (closed-loop kernels) both build through it: a cached library
keyed by sources, headers, compiler and flags, and a one-line error when the build fails.
"""

import ctypes
import hashlib
import json
import shutil

import pytest

from sim.artifacts import CLIB_FLAGS, ArtifactError, generated_dir, load_c_library
from sim.cbuild import BuildError, build_library
from sim.compiled import CFLAGS, CompiledError, load_kernel

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

GOOD = '#include "twice.h"\ndouble twice(double x) { return 2.0 * x; }\n'
HEADER = "double twice(double x);\n"
BAD = "double broken(double x) { return x +; }\n"
GENERATED = generated_dir()


@pytest.fixture
def twice(tmp_path):
    """A C source with its header beside it."""
    src = tmp_path / "src" / "twice.c"
    src.parent.mkdir()
    src.write_text(GOOD)
    src.with_suffix(".h").write_text(HEADER)
    return src


def _vouch(folder):
    """A manifest listing the sha256 of every file in ``folder``, as ``synth`` writes one."""
    files = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir()}
    files.pop("manifest.json", None)
    (folder / "manifest.json").write_text(json.dumps({"files": files}))


def _temporary_files(cache):
    return [p for p in cache.rglob(".lib*")]


def _assert_one_line(exc_info, *parts):
    exc = exc_info.value
    message = str(exc)
    assert "\n" not in message and all(part in message for part in parts), message
    assert exc.__cause__ is None  # no chained traceback
    assert exc.__context__ is None or exc.__suppress_context__


def test_same_sources_and_flags_reuse_the_cached_library(tmp_path, twice):
    cache = tmp_path / "cache"
    first = build_library([twice], "twice", cache, CLIB_FLAGS)
    built = first.stat().st_mtime_ns
    second = build_library([twice], "twice", cache, list(CLIB_FLAGS))
    assert second == first and second.stat().st_mtime_ns == built
    assert [p.name for p in cache.rglob("*.so")] == ["libtwice.so"]
    fn = ctypes.CDLL(str(first)).twice
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
    assert fn(1.5) == 3.0


def test_different_flags_give_a_different_library(tmp_path, twice):
    cache = tmp_path / "cache"
    o2 = build_library([twice], "twice", cache, CLIB_FLAGS)
    o3 = build_library([twice], "twice", cache, CFLAGS)
    assert o2 != o3 and o2.is_file() and o3.is_file()


def test_a_changed_header_gives_a_different_library(tmp_path, twice):
    cache = tmp_path / "cache"
    before = build_library([twice], "twice", cache, CLIB_FLAGS)
    twice.with_suffix(".h").write_text(HEADER + "/* changed */\n")
    assert build_library([twice], "twice", cache, CLIB_FLAGS) != before


def test_kernels_build_at_O3_and_libraries_at_O2():
    assert "-O3" in CFLAGS and "-O2" not in CFLAGS
    assert "-O2" in CLIB_FLAGS


def test_every_build_is_portable_and_does_not_fuse_multiply_adds():
    """The same bits on any CPU: no code for the build machine alone, no contraction into FMA."""
    for flags in (CFLAGS, CLIB_FLAGS):
        assert "-ffp-contract=off" in flags
        assert not [f for f in flags if f.startswith(("-march", "-mtune", "-mcpu", "-Ofast"))]
        assert not [f for f in flags if "fast-math" in f or "unsafe-math" in f]


def test_compile_error_is_one_line_and_leaves_no_temporary_file(tmp_path):
    src = tmp_path / "broken.c"
    src.write_text(BAD)
    cache = tmp_path / "cache"
    with pytest.raises(BuildError) as exc_info:
        build_library([src], "broken", cache, CLIB_FLAGS)
    _assert_one_line(exc_info, "compiling broken failed:", "broken.c")
    assert _temporary_files(cache) == [] and list(cache.rglob("*.so")) == []


def test_load_c_library_compile_error_is_a_one_line_artifact_error(tmp_path, monkeypatch):
    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "cache"))
    src = tmp_path / "broken.c"
    src.write_text(BAD)
    with pytest.raises(ArtifactError) as exc_info:
        load_c_library([src], "broken")
    _assert_one_line(exc_info, "compiling broken failed:")
    assert _temporary_files(tmp_path / "cache") == []


def test_load_kernel_compile_error_is_a_one_line_compiled_error(tmp_path, monkeypatch):
    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "cache"))
    generated = tmp_path / "generated"
    generated.mkdir()
    (generated / "sipc_bad_closed_loop.c").write_text(BAD)
    (generated / "sipc_bad_closed_loop.h").write_text("")
    (generated / "sipc_bad.coefficients.json").write_text("{}")
    _vouch(generated)
    with pytest.raises(CompiledError) as exc_info:
        load_kernel("bad", generated)
    _assert_one_line(exc_info, "compiling sipc_bad_closed_loop failed:")
    assert _temporary_files(tmp_path / "cache") == []


def test_missing_compiler_is_one_line_for_every_loader(tmp_path, monkeypatch, twice):
    missing = str(tmp_path / "no" / "such" / "cc")
    monkeypatch.setenv("CC", missing)
    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "cache"))
    with pytest.raises(BuildError) as exc_info:
        build_library([twice], "twice", tmp_path / "cache", CLIB_FLAGS)
    _assert_one_line(exc_info, "cannot run the C compiler", missing)
    with pytest.raises(ArtifactError) as exc_info:
        load_c_library([twice], "twice")
    _assert_one_line(exc_info, "cannot run the C compiler", missing)
    with pytest.raises(CompiledError) as exc_info:
        load_kernel("lqr")
    _assert_one_line(exc_info, "cannot run the C compiler", missing)
    assert _temporary_files(tmp_path / "cache") == []
    assert list((tmp_path / "cache").rglob("*.so")) == []


def test_no_compiler_at_all_is_one_line(tmp_path, monkeypatch, twice):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(BuildError) as exc_info:
        build_library([twice], "twice", tmp_path / "cache", CLIB_FLAGS)
    _assert_one_line(exc_info, "no C compiler found")
    assert not (tmp_path / "cache").exists()


def test_load_kernel_returns_the_loaded_kernel_until_its_source_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "cache"))
    generated = tmp_path / "generated"
    generated.mkdir()
    for name in ("sipc_lqr_closed_loop.c", "sipc_lqr_closed_loop.h", "sipc_lqr.coefficients.json"):
        shutil.copy(GENERATED / name, generated / name)
    _vouch(generated)
    first = load_kernel("lqr", generated)
    assert load_kernel("lqr", generated) is first
    assert load_kernel("sipc_lqr", generated).library == first.library
    source = generated / "sipc_lqr_closed_loop.c"
    changed = generated / "changed.c"
    changed.write_text(source.read_text() + "/* a regenerated kernel */\n")
    changed.replace(source)  # as write_generated does: a new file renamed into place
    _vouch(generated)
    second = load_kernel("lqr", generated)
    assert second is not first and second.library != first.library
    assert load_kernel("lqr", generated) is second
    coefficients = generated / "sipc_lqr.coefficients.json"
    document = json.loads(coefficients.read_text())
    document["parameters"]["M1"] = 1.5  # only the design parameters change
    changed = generated / "changed.json"
    changed.write_text(json.dumps(document))
    changed.replace(coefficients)
    _vouch(generated)
    third = load_kernel("lqr", generated)
    assert third.library == second.library and third.design_parameters[0] == 1.5


def test_cc_may_be_a_command_line_with_arguments(tmp_path, monkeypatch, twice):
    compiler = shutil.which("cc") or shutil.which("gcc")
    monkeypatch.setenv("CC", f"{compiler} -DTWICE_UNUSED=1")
    library = build_library([twice], "twice", tmp_path / "cache", CLIB_FLAGS)
    fn = ctypes.CDLL(str(library)).twice
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
    assert fn(2.0) == 4.0
