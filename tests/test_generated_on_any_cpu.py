"""`synth generate` writes the same bytes whichever BLAS kernels, SIMD paths and thread count
the machine gives it (issue 10): generated/ is a function of the specifications alone."""

import os
import platform
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

#: OpenBLAS kernels (OPENBLAS_CORETYPE) and the /proc/cpuinfo flags each needs: OpenBLAS falls
#: back to another kernel, or dies on an illegal instruction, where the CPU lacks them (SSE3
#: shows as "pni").
CORETYPES = {
    "Prescott": {"pni"},
    "Nehalem": {"sse4_2"},
    "Sandybridge": {"avx"},
    "Haswell": {"avx2", "fma"},
}
#: Subprocesses at a time (each `synth generate` takes seconds of one core).
PARALLEL = 2


def cpu_flags() -> set[str]:
    """The feature flags of the first CPU in /proc/cpuinfo (empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):  # x86 and arm64 spellings
            return set(value.split())
    return set()


def numpy_dispatched_features() -> list[str]:
    """The CPU features numpy's dispatch may pick beyond its build's baseline (in numpy 2.4 on
    x86-64: X86_V3 (AVX2, FMA), X86_V4 and the AVX-512 groups); disabling them all through
    NPY_DISABLE_CPU_FEATURES leaves the baseline's SIMD paths alone."""
    from numpy._core._multiarray_umath import __cpu_dispatch__

    return list(__cpu_dispatch__)


def environments() -> dict[str, dict[str, str]]:
    """Name -> environment overrides: the default, each OpenBLAS kernel this CPU can run,
    numpy's and libm's baseline SIMD paths only; the last OpenBLAS kernel with one thread."""
    envs = {"default": {}}
    if platform.machine().lower() in ("x86_64", "amd64"):
        flags = cpu_flags()
        for core, needs in CORETYPES.items():
            if needs <= flags:
                envs[core] = {"OPENBLAS_CORETYPE": core}
    elif platform.machine().lower() in ("aarch64", "arm64"):
        envs["ARMV8"] = {"OPENBLAS_CORETYPE": "ARMV8"}  # the generic arm64 kernel
    features = numpy_dispatched_features()
    if features:
        # numpy's baseline SIMD only, and glibc's libm without its FMA/AVX2 variants of
        # sin, exp, log, pow (selected per CPU at load time): the paths of an older CPU
        envs["baseline SIMD"] = {
            "NPY_DISABLE_CPU_FEATURES": " ".join(features),
            "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA",
        }
    # one BLAS thread (the others use the default, one per core), with the last kernel
    one_thread = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    kernels = [name for name, env in envs.items() if "OPENBLAS_CORETYPE" in env]
    if kernels:
        envs[kernels[-1]] = {**envs[kernels[-1]], **one_thread}
    else:
        envs["one BLAS thread"] = one_thread
    return envs


def generate(out: Path, overrides: dict[str, str]) -> dict[str, bytes]:
    env = {**os.environ, **overrides}
    cmd = [sys.executable, "-m", "synth", "generate", "--out", str(out)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, f"{overrides}: {proc.stderr}"
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def test_environments_cover_the_kernels_this_cpu_runs():
    envs = environments()
    assert "default" in envs
    assert any(env.get("OPENBLAS_NUM_THREADS") == "1" for env in envs.values())
    if platform.machine().lower() == "x86_64" and "avx2" in cpu_flags():
        assert {"Prescott", "Nehalem", "Sandybridge", "Haswell"} <= set(envs)
        assert "X86_V3" in envs["baseline SIMD"]["NPY_DISABLE_CPU_FEATURES"]


def test_synth_generate_writes_identical_bytes_under_every_blas_kernel_and_simd_path(tmp_path):
    envs = environments()
    with ThreadPoolExecutor(PARALLEL) as pool:
        futures = {
            name: pool.submit(generate, tmp_path / f"gen{i}", overrides)
            for i, (name, overrides) in enumerate(envs.items())
        }
        written = {name: future.result() for name, future in futures.items()}
    reference = written["default"]
    differing = {
        name: sorted(f for f in set(files) | set(reference) if files.get(f) != reference.get(f))
        for name, files in written.items()
    }
    differing = {name: files for name, files in differing.items() if files}
    assert not differing, "bytes differ from the default environment's: " + "; ".join(
        f"{name} ({envs[name]}): {', '.join(files)}" for name, files in differing.items()
    )


#: The documents the main job writes from simulations (issue 10), at a small size: the
#: compensation run's figures 11-15 (30 s instead of 120 s), a LuGre ROA grid and a weight
#: sweep cell. Their floats and pixels follow the CPU's libm and SIMD paths unless written
#: to the digits that carry meaning (sim.atomic.SIMULATION) or drawn at quantised pixels
#: (sim.plotting: a residual chance of a flip, measured by bench/plot_flip_bench.py).
SIM_COMMANDS = {
    "compensation_run": ["compensate", "--method", "anc-signal", "--signal-only",
                         "--controller", "noc3", "--friction", "lugre", "--q", "100,1,1,1",
                         "--t-final", "30", "--output-step", "0.01"],
    "roa": ["roa", "--controller", "noc3", "--friction", "lugre", "--r", "0.1", "--grid", "5,5",
            "--t-final", "10", "--workers", "1"],
    "weight_sweep.json": ["weight-sweep", "--q", "I", "--r", "1", "--t-final", "20",
                          "--workers", "1"],
}  # fmt: skip
#: Files that change on every run or are not committed (trajectory.* is git-ignored).
UNCOMMITTED = ("trajectory.csv", "trajectory.npz", "timings.json")


def other_machine() -> dict[str, str]:
    """The environment furthest from the default one: an older OpenBLAS kernel (Sandybridge,
    else Nehalem or Prescott) with numpy's baseline SIMD and glibc's libm without FMA/AVX2."""
    envs = environments()
    kernel = next((envs[k] for k in ("Sandybridge", "Nehalem", "Prescott") if k in envs), {})
    return {**kernel, **envs.get("baseline SIMD", {})}


def sim_documents(out: Path, overrides: dict[str, str]) -> dict[str, bytes]:
    env = {**os.environ, **overrides}
    out.mkdir()
    for name, args in SIM_COMMANDS.items():
        cmd = [sys.executable, "-m", "sim", *args, "--out", str(out / name)]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        assert proc.returncode == 0, f"{overrides} {name}: {proc.stderr}"
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and p.name not in UNCOMMITTED
    }


@pytest.fixture(scope="module")
def sim_written(tmp_path_factory):
    """``{environment: {file: bytes}}`` of :data:`SIM_COMMANDS` under the default environment
    and :func:`other_machine`."""
    envs = {"default": {}, "other machine": other_machine()}
    assert envs["other machine"], "no other SIMD or BLAS path to try on this machine"
    root = tmp_path_factory.mktemp("sim")
    with ThreadPoolExecutor(PARALLEL) as pool:
        futures = {
            name: pool.submit(sim_documents, root / f"sim{i}", overrides)
            for i, (name, overrides) in enumerate(envs.items())
        }
        return {name: future.result() for name, future in futures.items()}


def _differing(written, suffix: bool) -> list[str]:
    reference, other = written["default"], written["other machine"]
    assert sorted(other) == sorted(reference)
    return sorted(f for f in reference if f.endswith(".png") == suffix and other[f] != reference[f])


def test_sim_writes_identical_documents_on_another_machines_paths(sim_written):
    assert "roa/roa.json" in sim_written["default"]
    differing = _differing(sim_written, suffix=False)
    assert not differing, f"differ under {other_machine()}: {', '.join(differing)}"


def test_sim_draws_identical_figures_on_another_machines_paths(sim_written):
    assert any(f.endswith(".png") for f in sim_written["default"])
    differing = _differing(sim_written, suffix=True)
    assert not differing, f"differ under {other_machine()}: {', '.join(differing)}"
