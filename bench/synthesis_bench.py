"""Synthesis time: SIPC to degree 7 and random control-affine polynomial plants up to n = 32.

Run: ``.venv/bin/python bench/synthesis_bench.py [--max-n 32] [--repeats 3]``.
Prints, for each case, the Taylor-expansion time and the total ``synthesize`` time from the
sympy plant (the time to build the random sympy expressions is excluded and printed apart),
as medians over repeats with the first (cold-cache) call reported separately, and the ratio
to the figures quoted in the issue for the best MATLAB tool (n = 16: 25 s, n = 32: 480 s).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time

import numpy as np

from synth import synthesize
from synth.plants import sipc
from synth.plants.random_polynomial import random_control_affine
from synth.taylor import taylor_terms

MATLAB_SECONDS = {(16, 4): 25.0, (32, 4): 480.0}
TARGET_SECONDS = {(16, 4): 2.5, (32, 4): 60.0}


def timed(fn, repeats: int) -> tuple[float, float]:
    """(first call, median of the following ``repeats`` calls) in seconds."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return first, statistics.median(runs) if runs else first


def sipc_rows(repeats: int) -> list[str]:
    plant = sipc()
    variables = plant.states + plant.inputs
    rows = []
    for d in (1, 3, 5, 7):
        _, taylor = timed(
            lambda d=d: taylor_terms(plant.rhs, variables, d, plant.parameters), repeats
        )
        first, total = timed(
            lambda d=d: synthesize(plant, np.eye(4), [[1.0]], d, validity=False), repeats
        )
        rows.append(f"| SIPC | 4 | 1 | {d} | – | {taylor:.4f} | {first:.3f} | {total:.3f} | | |")
    return rows


def random_rows(max_n: int, repeats: int) -> list[str]:
    rows = []
    for n in (4, 8, 16, 32):
        if n > max_n:
            continue
        cases = [(2, 1), (3, 1), (3, 2), (2, 2)] if n < 32 else [(3, 1)]
        for drift, inp in cases:
            t0 = time.perf_counter()
            plant = random_control_affine(n, 2, drift_degree=drift, input_degree=inp, seed=1)
            build = time.perf_counter() - t0
            for d in (3, 4):
                reps = repeats if n < 32 else 1
                variables = plant.states + plant.inputs
                _, taylor = timed(
                    lambda d=d, p=plant, v=variables: taylor_terms(p.rhs, v, d, {}), reps
                )
                first, total = timed(
                    lambda d=d, p=plant, n=n: synthesize(
                        p, np.eye(n), np.eye(2), d, validity=False
                    ),
                    reps,
                )
                key = (n, d)
                extra = ""
                if key in MATLAB_SECONDS and (drift, inp) == (3, 1):
                    extra = f"{TARGET_SECONDS[key]:g} s | {MATLAB_SECONDS[key] / min(first, total):.0f}×"
                else:
                    extra = " | "
                rows.append(
                    f"| random (drift {drift}, input map {inp}) | {n} | 2 | {d} | {build:.1f} | "
                    f"{taylor:.4f} | {first:.3f} | {total:.3f} | {extra} |"
                )
                print(rows[-1], flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    header = [
        "| plant | n | m | d | sympy build (s) | Taylor (s, median) | synthesize, first call (s) "
        "| synthesize, median (s) | target | vs MATLAB |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    print("\n".join(header), flush=True)
    rows = sipc_rows(args.repeats)
    print("\n".join(rows), flush=True)
    random_rows(args.max_n, args.repeats)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    print(f"\npeak resident memory: {peak:.2f} GB")


if __name__ == "__main__":
    main()
