"""Cost of the generated controllers: C (ctypes loop and in-C loop), CasADi, numpy.

Run: ``.venv/bin/python bench/codegen_bench.py`` (``make bench``). Prints one line per
controller in generated/ with the time per evaluation of u(x) and the ratios.
"""

import ctypes
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from sim.cbuild import FP_FLAGS
from synth.generate import synthesize_spec
from synth.specs import DEFAULT_SPECS, ControllerSpec

GENERATED = Path(__file__).resolve().parents[1] / "generated"
N = 20_000

LOOP = """
#include "{name}.h"
void loop_{name}(const double *X, double *U, int n)
{{
    for (int i = 0; i < n; ++i) {name}(X + 4 * i, U + i);
}}
"""


def per_call(fn, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best / N


def main():
    cc = shutil.which("cc")
    X = np.random.default_rng(0).uniform(-0.5, 0.5, (N, 4))
    U = np.empty(N)
    dp = ctypes.POINTER(ctypes.c_double)
    XT = ca.DM(X.T)
    print(f"{'controller':<10} {'compile':>8} {'C loop':>9} {'CasADi map':>11} {'numpy':>9}")
    for spec in DEFAULT_SPECS:
        if not isinstance(spec, ControllerSpec):
            continue
        name = spec.name
        controller = synthesize_spec(spec)
        with tempfile.TemporaryDirectory() as tmp:
            for ext in ("c", "h"):
                shutil.copy(GENERATED / f"{name}.{ext}", tmp)
            Path(tmp, "loop.c").write_text(LOOP.format(name=name))
            start = time.perf_counter()
            subprocess.run(
                [cc, "-std=c99", "-O2", *FP_FLAGS, "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC",
                 "-o", f"{tmp}/lib.so", f"{tmp}/{name}.c", f"{tmp}/loop.c"],
                check=True,
            )  # fmt: skip
            compile_s = time.perf_counter() - start
            lib = ctypes.CDLL(f"{tmp}/lib.so")
            loop = getattr(lib, f"loop_{name}")
            loop.argtypes = [dp, dp, ctypes.c_int]
            c_t = per_call(lambda loop=loop: loop(X.ctypes.data_as(dp), U.ctypes.data_as(dp), N))
            assert np.allclose(U, controller.feedback(X)[:, 0], rtol=1e-12, atol=1e-12)
        f = ca.Function.load(str(GENERATED / f"{name}.casadi")).map(N)
        ca_t = per_call(lambda f=f: f(XT))
        np_t = per_call(lambda c=controller: c.feedback(X))
        print(
            f"{name:<10} {compile_s:>7.2f}s {c_t * 1e9:>7.1f}ns {ca_t * 1e9:>9.1f}ns "
            f"{np_t * 1e9:>7.1f}ns   numpy/C {np_t / c_t:.0f}x, CasADi/C {ca_t / c_t:.1f}x"
        )


if __name__ == "__main__":
    main()
