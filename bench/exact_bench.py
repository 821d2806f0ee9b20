"""Correctly rounded coefficients: their cost, and why python-flint rather than mpmath.

Run: ``.venv/bin/python bench/exact_bench.py [--repeats 3]``. Prints medians over repeats
(CPU seconds: robust to the other processes on a shared machine) of

- ``synthesize(sipc, I, 1, d, precision=...)`` for d = 1, 3, 5, 7, double against exact,
  and the ratio (issue 10: degree 7 exact under 5 s);
- ``build_files`` of the default set (what ``synth generate`` writes) with the exact path
  against the same with the double path, and the ratio (issue 10: at most 3x);
- one dense solve of the degree-6 operator (84 unknowns, the size of noc5's largest step) by
  flint's ``refined_solve`` at 1216 bits against mpmath's ``lu_solve`` at 366 digits (the
  same precision): the reason for flint, beside its rigorous radii.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def median_time(fn, repeats: int) -> float:
    """Median CPU time of this process (``time.process_time``) over ``repeats`` calls: the
    code is single-threaded, and CPU time does not grow with other processes' load."""
    runs = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        runs.append(time.process_time() - t0)
    return statistics.median(runs)


def command_row(repeats: int) -> str:
    """``synth sipc --degree 7`` as a whole process (imports, plant, exact synthesis, C,
    CasADi, closed-loop kernel): median CPU time (user + sys) and wall time."""
    cpu, wall = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "synth", "sipc", "--degree", "7", "--out", f"{tmp}/d7"],
                check=True, capture_output=True,
            )  # fmt: skip
            wall.append(time.perf_counter() - t0)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return (
        f"| `synth sipc --degree 7` (whole process, exact) | – | {statistics.median(cpu):.2f} "
        f"CPU, {statistics.median(wall):.2f} wall | target < 5 s |"
    )


def synthesis_rows(repeats: int) -> list[str]:
    from synth import synthesize
    from synth.specs import load_plant

    plant = load_plant("sipc")
    rows = []
    for d in (1, 3, 5, 7):
        fast = median_time(
            lambda d=d: synthesize(plant, np.eye(4), [[1.0]], d, validity=False), repeats
        )
        exact = median_time(
            lambda d=d: synthesize(plant, np.eye(4), [[1.0]], d, precision="exact", validity=False),
            repeats,
        )
        rows.append(f"| SIPC degree {d} | {fast:.3f} | {exact:.3f} | {exact / fast:.1f}x |")
    return rows


def generate_row(repeats: int) -> str:
    """``build_files`` of the default set (what ``synth generate`` writes) with what is
    written synthesised exactly, against the same with the double path patched in."""
    import functools

    from synth import generate
    from synth.specs import DEFAULT_SPECS

    exact_spec = generate.synthesize_spec

    def run(precision: str) -> None:
        generate.synthesize_spec = functools.partial(exact_spec, precision=precision)
        try:
            generate.build_files(DEFAULT_SPECS)
        finally:
            generate.synthesize_spec = exact_spec

    run("double")  # warm the import and sympy caches
    fast = median_time(lambda: run("double"), repeats)
    exact = median_time(lambda: run("exact"), repeats)
    return f"| default set (`build_files`: sympy, C, CasADi, kernels) | {fast:.2f} | {exact:.2f} | {exact / fast:.2f}x |"


def solver_row(repeats: int) -> str:
    import mpmath as mp
    from flint import arb_mat, ctx

    from synth.exact import refined_solve

    rng = np.random.default_rng(0)
    N = 84
    M = rng.standard_normal((N, N)) + N**0.5 * np.eye(N)
    b = rng.standard_normal(N)

    def flint_solve():
        ctx.prec = 1216
        try:
            refined_solve(
                arb_mat(N, N, [float(v) for v in M.ravel()]),
                arb_mat(N, 1, [float(v) for v in b]),
            )
        finally:
            ctx.prec = 53

    def mpmath_solve():
        mp.mp.dps = 366
        mp.lu_solve(mp.matrix(M.tolist()), mp.matrix(b.tolist()))

    tf = median_time(flint_solve, repeats)
    tm = median_time(mpmath_solve, repeats)
    return f"| dense solve, 84 unknowns at 1216 bits: mpmath lu_solve vs flint refined_solve | {tm:.3f} | {tf:.3f} | {tm / tf:.1f}x faster (flint) |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"exact-coefficient bench, {time.strftime('%Y-%m-%d %H:%M')}, load {os.getloadavg()[0]:.1f}"
    )
    print("| case | double / mpmath (s) | exact / flint (s) | ratio |")
    print("|---|---|---|---|")
    for row in synthesis_rows(args.repeats):
        print(row, flush=True)
    print(generate_row(args.repeats), flush=True)
    print(command_row(args.repeats), flush=True)
    print(solver_row(args.repeats), flush=True)


if __name__ == "__main__":
    main()
