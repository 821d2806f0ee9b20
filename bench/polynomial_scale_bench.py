"""PDE-sized plants from polynomial coefficients: synthesis time, unknowns and peak memory.

Run: ``.venv/bin/python bench/polynomial_scale_bench.py [--cases all] [--repeats 3]``.

Every case runs in its own subprocess, so that its peak resident memory (``ru_maxrss``) is
its own; the load average of the machine is printed with each row. ``--threads T`` sets
``OPENBLAS_NUM_THREADS`` and ``OMP_NUM_THREADS`` of those subprocesses (default: unset, the
BLAS's own choice, one thread per core); the row says which.

Cases
-----
``burgers128_d3``, ``burgers64_d4``, ``burgers512_d2``
    :func:`synth.plants.burgers.burgers` (two actuators), ``Q = h I``, ``R = 0.1 I``, through
    ``Plant.from_polynomial`` (sparse coefficients) and ``synthesize``.
``random32_today`` (rows ``random32_d3_today``, ``random32_d4_today``), ``random32_d3``, ``random32_d4``
    the n = 32 random cubic system of ``bench/synthesis_bench.py`` (drift degree 3, input map
    degree 1, seed 1, ``Q = I``, ``R = I``): *today* is the sympy plant through the solver
    that main's ``solver="auto"`` used at these sizes (``"schur"``; the time excludes building
    the sympy expressions, as in ``docs/benchmarks.md``, and includes the Taylor walk); the
    other row is the same coefficients given to ``Plant.from_polynomial`` (monomial form,
    read off the Taylor terms before the clock starts) with the default solver. The two
    controllers are compared (largest relative difference of any degree's coefficients).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

TARGETS = {
    "burgers128_d3": "≤ 60 s, ≤ 8 GB",
    "burgers64_d4": "≤ 300 s, ≤ 12 GB",
    "burgers512_d2": "≤ 60 s",
}
CASES = (
    "random32_today",  # must precede random32_d3, random32_d4 (it writes their data)
    "random32_d3",
    "random32_d4",
    "burgers512_d2",
    "burgers128_d3",
    "burgers64_d4",
)


def _unknowns(n: int, d: int) -> tuple[int, int]:
    from synth import polynomials as poly

    sizes = [poly.count(n, k) for k in range(3, d + 2)]
    return sum(sizes), max(sizes, default=0)


def _random_plant_data(path: str) -> dict:
    """Build the sympy plant of synthesis_bench.py once, read its coefficients off its Taylor
    terms as monomial dicts and time today's path on it; saved to ``path`` (npz)."""
    from synth import polynomials as poly
    from synth import synthesize
    from synth.plants.random_polynomial import random_control_affine
    from synth.taylor import taylor_terms

    n, m = 32, 2
    t0 = time.perf_counter()
    sym = random_control_affine(n, m, drift_degree=3, input_degree=1, seed=1)
    build = time.perf_counter() - t0
    F = taylor_terms(sym.rhs, sym.states + sym.inputs, 3, {})
    arrays = {f"drift{k}": F[k][:, : poly.count(n, k)] for k in range(1, 4)}
    for a in range(0, 2):
        alpha = poly.exponents(n, a)
        block = np.zeros((n, m, poly.count(n, a)))
        for l in range(m):
            joint = np.zeros((alpha.shape[0], n + m), dtype=np.int64)
            joint[:, :n] = alpha
            joint[:, n + l] = 1
            block[:, l, :] = F[a + 1][:, poly.rank_exponents(joint)]
        arrays[f"input{a}"] = block
    results = {}
    import synth.albrekht

    # the baseline is the path before issue 14, which had no size limit: MAX_TERMS (issue 11)
    # now refuses degree 4 on 32 sympy states, so it is lifted for this measurement only
    synth.albrekht.MAX_TERMS = 10**6
    for d in (3, 4):
        ctrl, times = _timed(
            lambda d=d: synthesize(sym, np.eye(n), np.eye(m), d, solver="schur", validity=False),
            TODAY_REPEATS,
        )
        results[d] = (times, list(CPU_TIMES))  # CPU_TIMES is reset by the next _timed
        for k, c in ctrl.value_terms.items():
            arrays[f"d{d}_value{k}"] = c
        for k, c in ctrl.feedback_terms.items():
            arrays[f"d{d}_feedback{k}"] = c
    np.savez(path, **arrays)
    return {"build": build, "times": results}


REPEATS = 3
TODAY_REPEATS = 1


CPU_TIMES: list[float] = []  # process CPU time (all threads) of each timed run


def _timed(fn, repeats: int | None = None) -> tuple[object, list[float]]:
    times, out = [], None
    CPU_TIMES.clear()
    for _ in range(REPEATS if repeats is None else repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t0)
        CPU_TIMES.append(time.process_time() - c0)
    return out, times


def _row(name: str, n: int, d: int, times: list[float], load0: float, cpu=None, **extra) -> dict:
    total, largest = _unknowns(n, d)
    cpu = CPU_TIMES if cpu is None else cpu
    return {
        "case": name,
        "n": n,
        "d": d,
        "unknowns": total,
        "largest": largest,
        "first": times[0],
        "median": statistics.median(times),
        "runs": len(times),
        "cpu": statistics.median(cpu) if cpu else float("nan"),
        "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
        "load": (load0, os.getloadavg()[0]),
        "threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
        **extra,
    }


def _c_case(name: str, load0: float) -> dict:
    """``c_burgers<n>_d<d>``: the emitted C of a Burgers controller (table form above the
    threshold): source size, ``cc -O2`` time, time per call in a C loop, error against
    ``Controller.feedback``."""
    import ctypes
    import shutil
    import tempfile

    from synth import synthesize
    from synth.emit.c import controller_c
    from synth.emit.c_tables import TABLE_THRESHOLD, used_monomials
    from synth.plants.burgers import burgers

    n = int(name[len("c_burgers") : name.index("_d")])
    d = int(name[-1])
    plant = burgers(n)
    ctrl = synthesize(plant, np.eye(n) / (n + 1), 0.1 * np.eye(plant.m), d)
    t0 = time.perf_counter()
    src, hdr = controller_c(ctrl, "law")
    emit = time.perf_counter() - t0
    driver = (
        '#define _POSIX_C_SOURCE 199309L\n#include <time.h>\n#include "law.h"\n'
        "double bench(const double *x, double *u, long calls) {\n"
        "    struct timespec a, b; long i;\n"
        "    clock_gettime(CLOCK_MONOTONIC, &a);\n"
        "    for (i = 0; i < calls; ++i) law(x, u);\n"
        "    clock_gettime(CLOCK_MONOTONIC, &b);\n"
        "    return (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);\n}\n"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for fname, text in (("law.c", src), ("law.h", hdr), ("driver.c", driver)):
            with open(os.path.join(tmp, fname), "w") as f:
                f.write(text)
        flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC"]
        lib = os.path.join(tmp, "law.so")
        t0 = time.perf_counter()
        subprocess.run(
            [
                shutil.which("cc"),
                *flags,
                "-o",
                lib,
                os.path.join(tmp, "law.c"),
                os.path.join(tmp, "driver.c"),
            ],
            check=True,
        )
        compile_s = time.perf_counter() - t0
        so = ctypes.CDLL(lib)
        so.bench.restype = ctypes.c_double
        so.bench.argtypes = [ctypes.POINTER(ctypes.c_double)] * 2 + [ctypes.c_long]
        x = np.random.default_rng(0).uniform(-0.5, 0.5, n)
        xs = (ctypes.c_double * n)(*x)
        u = (ctypes.c_double * plant.m)()
        calls = 200
        per_call = so.bench(xs, u, calls) / calls
        expected = ctrl.feedback(x)
        err = np.abs(np.array(u[:]) - expected).max() / np.abs(expected).max()
        t0 = time.perf_counter()
        for _ in range(20):
            ctrl.feedback(x)
        numpy_call = (time.perf_counter() - t0) / 20
    return {
        "case": name,
        "n": n,
        "d": d,
        "used": used_monomials(ctrl.feedback_terms),
        "threshold": TABLE_THRESHOLD,
        "source_mb": len(src) / 1e6,
        "lines": src.count("\n"),
        "emit_s": emit,
        "compile_s": compile_s,
        "c_call_us": 1e6 * per_call,
        "numpy_call_us": 1e6 * numpy_call,
        "relative_error": err,
        "load": (load0, os.getloadavg()[0]),
    }


def _run_case(name: str, data: str) -> list[dict]:
    from synth import Plant, synthesize

    load0 = os.getloadavg()[0]
    if name.startswith("burgers"):
        from synth.plants.burgers import burgers

        n = int(name[len("burgers") : name.index("_")])
        d = int(name[-1])
        plant = burgers(n)
        Q, R = np.eye(n) / (n + 1), 0.1 * np.eye(plant.m)
        ctrl, times = _timed(lambda: synthesize(plant, Q, R, d, validity=False))
        row = _row(name, n, d, times, load0)
        from synth.verify import residual_slope

        direction = np.random.default_rng(0).standard_normal(n)
        scales = 0.3 * np.array([1.0, 1.19, 1.41, 1.68, 2.0])
        row["order"] = residual_slope(plant, ctrl, direction, scales).slope
        return [row]
    if name.startswith("c_"):
        return [_c_case(name, load0)]
    if name == "random32_today":
        info = _random_plant_data(data)
        return [
            _row(f"random32_d{d}_today", 32, d, t, load0, cpu, build=info["build"])
            for d, (t, cpu) in info["times"].items()
        ]
    d = int(name[-1])
    arrays = np.load(data)
    drift = {k: arrays[f"drift{k}"] for k in range(1, 4)}
    inputs = {a: arrays[f"input{a}"] for a in range(0, 2)}
    plant = Plant.from_polynomial(drift, inputs, name="random_n32_m2_seed1")
    ctrl, times = _timed(lambda: synthesize(plant, np.eye(32), np.eye(2), d, validity=False))
    worst = 0.0
    for kind, terms in (("value", ctrl.value_terms), ("feedback", ctrl.feedback_terms)):
        for k, c in terms.items():
            ref = arrays[f"d{d}_{kind}{k}"]
            worst = max(worst, np.abs(c - ref).max() / np.abs(ref).max())
    return [_row(name, 32, d, times, load0, difference=worst)]


def main() -> None:
    global REPEATS, TODAY_REPEATS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="all", help="comma-separated, or 'all'")
    parser.add_argument("--repeats", type=int, default=3, help="runs per case below n = 100")
    parser.add_argument("--today-repeats", type=int, default=1, help="runs of today's path")
    parser.add_argument("--threads", type=int, help="BLAS threads of each case (default: unset)")
    parser.add_argument("--case", help=argparse.SUPPRESS)  # one case, in this process
    parser.add_argument("--data", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        big = args.case.startswith("burgers") and int(args.case[7 : args.case.index("_")]) >= 100
        REPEATS = 1 if big else args.repeats
        TODAY_REPEATS = args.today_repeats
        print(json.dumps(_run_case(args.case, args.data)))
        return
    cases = CASES if args.cases == "all" else tuple(args.cases.split(","))
    env = dict(os.environ)
    if args.threads:
        env.update(OPENBLAS_NUM_THREADS=str(args.threads), OMP_NUM_THREADS=str(args.threads))
    print(
        "| case | n | d | unknowns (largest degree) | first (s) | median (s) | runs "
        "| CPU time, median (s) | peak memory (GB) | load at start / end | BLAS threads | target |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "random32.npz")
        for case in cases:
            proc = subprocess.run(
                [sys.executable, __file__, "--case", case, "--repeats", str(args.repeats)]
                + ["--today-repeats", str(args.today_repeats), "--data", data],
                capture_output=True,
                text=True,
                env=env,
            )
            if proc.returncode:
                print(f"| {case} | failed: {proc.stderr.strip().splitlines()[-1]} |", flush=True)
                continue
            for r in json.loads(proc.stdout.strip().splitlines()[-1]):
                rows[r["case"]] = r
                if r["case"].startswith("c_"):
                    print(f"<!-- {r['case']}: {json.dumps(r)} -->", flush=True)
                    continue
                note = TARGETS.get(r["case"], "")
                if "difference" in r:
                    note = f"max relative difference to today {r['difference']:.1e}"
                if "order" in r:
                    note += f"; HJB residual order {r['order']:.2f} (expected {r['d'] + 2})"
                print(
                    f"| {r['case']} | {r['n']} | {r['d']} | {r['unknowns']:,} ({r['largest']:,}) "
                    f"| {r['first']:.2f} | {r['median']:.2f} | {r['runs']} | {r['cpu']:.1f} "
                    f"| {r['peak_gb']:.2f} "
                    f"| {r['load'][0]:.1f} / {r['load'][1]:.1f} | {r['threads']} | {note} |",
                    flush=True,
                )
    for d in (3, 4):
        today, new = rows.get(f"random32_d{d}_today"), rows.get(f"random32_d{d}")
        if today and new:
            ratio = today["median"] / new["median"]
            print(
                f"\nn = 32, d = {d}: today {today['median']:.2f} s, from_polynomial "
                f"{new['median']:.2f} s: {ratio:.1f}x (target >= 3x)"
            )


if __name__ == "__main__":
    main()
