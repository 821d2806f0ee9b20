"""Run only what the manifest vouches for: every generated file is checked against its sha256
before it is compiled or loaded (the closed-loop kernels included), and a cached shared library
against the digest recorded when it was built (issue 11, defect 2)."""

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sim.artifacts import ArtifactError, generated_dir
from sim.cli import main
from sim.compiled import CompiledError, load_kernel

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
GENERATED = generated_dir()
ROOT = Path(__file__).resolve().parents[1]
KERNEL = "sipc_lqr_closed_loop.c"


@pytest.fixture
def generated(tmp_path, monkeypatch):
    """A copy of generated/ and a cache of its own."""
    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "cache"))
    folder = tmp_path / "generated"
    shutil.copytree(GENERATED, folder)
    return folder


def _run(folder, engine="auto"):
    argv = ["run", "--controller", "lqr", "--friction", "none", "--t-final", "0.5"]
    return main([*argv, "--engine", engine, "--generated", str(folder), "--out", "out"])


def _vouch(folder, name):
    """Record ``name``'s current sha256 in the manifest, as a regeneration would."""
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"][name] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
    (folder / "manifest.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize("engine", ["auto", "compiled"])
def test_an_edited_gain_in_a_kernel_is_refused_in_one_line(generated, capsys, engine, tmp_path,
                                                           monkeypatch):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    source = generated / KERNEL
    text = source.read_text()
    gain = text.split("* theta", 1)[0].rsplit("+ ", 1)[1].strip()  # the theta gain of u
    source.write_text(text.replace(gain, str(float(gain) * 0.9), 1))
    assert _run(generated, engine) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and KERNEL in err[0] and "sha256" in err[0], err
    assert not (tmp_path / "out").exists()
    assert not list((tmp_path / "cache").rglob("*closed_loop.so"))  # the kernel: not compiled


@pytest.mark.parametrize("name", [KERNEL, "sipc_lqr_closed_loop.h", "sipc_lqr.coefficients.json"])
def test_an_emptied_kernel_file_is_a_clear_error_naming_it(generated, capsys, name, tmp_path,
                                                           monkeypatch):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    (generated / name).write_text("")
    assert _run(generated, "compiled") == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and name in err[0] and "Traceback" not in err[0], err


def test_a_file_the_manifest_does_not_list_is_not_loaded(generated):
    manifest = json.loads((generated / "manifest.json").read_text())
    del manifest["files"][KERNEL]
    (generated / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match=f"{KERNEL} is not listed"):
        load_kernel("lqr", generated)


def test_an_empty_kernel_the_manifest_vouches_for_is_a_compiled_error_not_attribute_error(
    generated,
):
    (generated / KERNEL).write_text("")
    _vouch(generated, KERNEL)
    with pytest.raises(CompiledError, match="defines no sipc_lqr_closed_loop_simulate"):
        load_kernel("lqr", generated)


LOAD_AND_RUN = """
import sys
from sim.compiled import load_kernel, run_compiled
kernel = load_kernel("lqr", sys.argv[1])
run = run_compiled("lqr", (0, 0.1, 0, 0), t_final=0.5, friction="none", generated=sys.argv[1])
print(kernel.library, run.status)
"""


def test_a_truncated_cached_library_is_rebuilt_not_loaded(generated, tmp_path):
    """dlopen of a truncated .so maps past its end: the process dies of SIGBUS (exit 135).
    Each load runs in its own process, so a crash shows as an exit code."""
    env = {**os.environ, "HJB_CACHE": str(tmp_path / "cache"), "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", LOAD_AND_RUN, str(generated)]
    first = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stderr
    library = Path(first.stdout.split()[0])
    size = library.stat().st_size
    with open(library, "r+b") as fh:
        fh.truncate(size // 2)
    second = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert second.returncode == 0, (second.returncode, second.stderr)
    assert second.stdout.split() == [str(library), "ok"]
    assert library.stat().st_size == size  # built again


def test_a_manifest_read_before_is_checked_again_once_its_text_changes(generated):
    """The folder's manifest, read once and found sound, is parsed again without the nesting
    check only while its text is the same: replaced in place by one nested 33 deep (valid
    JSON, past MAX_DEPTH), the next read refuses it; each read returns a fresh object."""
    from sim.artifacts import read_manifest

    first = read_manifest(generated)
    first["files"].clear()  # a caller's edit does not reach the next read
    assert read_manifest(generated)["files"]
    text = (generated / "manifest.json").read_text()
    deep = text.replace('"files":', '"deep": ' + "[" * 33 + "]" * 33 + ', "files":', 1)
    (generated / "manifest.json").write_text(deep)
    with pytest.raises(ArtifactError, match="nested deeper than 32 levels"):
        read_manifest(generated)
    (generated / "manifest.json").write_text(text)
    assert read_manifest(generated)["files"]
