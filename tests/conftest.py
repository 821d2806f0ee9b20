"""Shared fixtures: building generated C into a shared library with the system compiler."""

import ctypes
import shutil
import subprocess

import pytest

from sim.cbuild import FP_FLAGS

C_FLAGS = ["-std=c99", "-O2", *FP_FLAGS, "-Wall", "-Wextra", "-Werror"]


@pytest.fixture
def build_c(tmp_path):
    """``build_c({"name.c": src, "name.h": hdr}) -> ctypes.CDLL`` compiled with -Werror."""
    compiler = shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler (cc) on this machine")
    counter = iter(range(1_000_000))

    def build(files: dict) -> ctypes.CDLL:
        folder = tmp_path / f"c{next(counter)}"
        folder.mkdir()
        for name, content in files.items():
            data = content.encode() if isinstance(content, str) else content
            (folder / name).write_bytes(data)
        sources = [str(folder / name) for name in files if name.endswith(".c")]
        lib = folder / "lib.so"
        cmd = [compiler, *C_FLAGS, "-shared", "-fPIC", "-o", str(lib), *sources, "-lm"]
        result = subprocess.run(cmd, capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        assert result.stderr == "", result.stderr
        return ctypes.CDLL(str(lib))

    return build
