"""The cubic gradient and the quadratic raise: raise-table gather/scatter against colex runs.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/polynomial_kernels_bench.py
[--n 8,16,32,64,128,192,256,512] [--rounds 9]``.

The two paths of :func:`synth.polynomials.gradient` at ``k = 3`` (``_gradient_gather``,
``_cubic_gradient_runs``) and of :func:`synth.polynomials.raise_sum` at ``d = 2``
(``scatter_add`` through ``raise_table``, ``_raise_quadratic_runs``) on random real
coefficients. The machine is shared, so the four calls alternate within each round (order
reversed every other round) and each sample is CPU time (``time.process_time``) of enough
calls to last about ``--sample`` seconds. Printed per ``n``: the median CPU time per call of
each path, the ratio of the medians and the median of the per-round ratios (the two samples of
a round are seconds apart, so their ratio sees the same load), and the load average. The
threshold ``synth.polynomials.RUNS_FROM`` (one for both) is about the smallest ``n`` from which
the runs win (ratio below 1).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from synth import polynomials as poly


def _calls_per_sample(fn, seconds: float) -> int:
    calls = 1
    while True:
        t0 = time.process_time()
        for _ in range(calls):
            fn()
        if time.process_time() - t0 >= seconds:
            return calls
        calls *= 2


def _paths(n: int) -> dict:
    rng = np.random.default_rng(n)
    c = rng.standard_normal(poly.count(n, 3))
    H = rng.standard_normal((n, poly.count(n, 2)))
    table, size = poly.raise_table(n, 2), poly.count(n, 3)
    poly.exponent_counts(n, 2), poly.pair_ranks(n)  # the cached tables, built once
    return {
        "gradient gather": lambda: poly._gradient_gather(c, n, 3),
        "gradient runs": lambda: poly._cubic_gradient_runs(c, n, 0, n),
        "raise scatter": lambda: poly.scatter_add(table, H, size),
        "raise runs": lambda: poly._raise_quadratic_runs(H, n),
    }


def measure(n: int, rounds: int, seconds: float) -> dict:
    paths = _paths(n)
    calls = {name: _calls_per_sample(fn, seconds) for name, fn in paths.items()}
    samples: dict = {name: [] for name in paths}
    for r in range(rounds):
        for name, fn in paths.items() if r % 2 == 0 else reversed(paths.items()):
            t0 = time.process_time()
            for _ in range(calls[name]):
                fn()
            samples[name].append((time.process_time() - t0) / calls[name])
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", default="8,16,32,64,128,192,256,512")
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--sample", type=float, default=0.05, help="seconds per sample")
    args = parser.parse_args()
    print(
        f"threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; "
        f"threshold in synth.polynomials: RUNS_FROM = {poly.RUNS_FROM}\n"
    )
    print(
        "| n | gradient gather (ms) | gradient runs (ms) | runs / gather (medians; per round) "
        "| raise scatter (ms) | raise runs (ms) | runs / scatter (medians; per round) | load |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n in (int(v) for v in args.n.split(",")):
        load0 = os.getloadavg()[0]
        rounds = args.rounds if n < 512 else max(3, args.rounds // 3)
        s = measure(n, rounds, args.sample)
        med = {name: statistics.median(v) for name, v in s.items()}
        cells = []
        for a, b in (("gradient gather", "gradient runs"), ("raise scatter", "raise runs")):
            per_round = statistics.median(y / x for x, y in zip(s[a], s[b], strict=True))
            cells.append(
                f"{1e3 * med[a]:.4g} | {1e3 * med[b]:.4g} | {med[b] / med[a]:.2f}; {per_round:.2f}"
            )
        print(
            f"| {n} | {cells[0]} | {cells[1]} | {load0:.1f} / {os.getloadavg()[0]:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
