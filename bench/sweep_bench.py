"""Monte Carlo sweep and region-of-attraction timings (docs/benchmarks.md, "Sweeps" and
"Region of attraction").

    python bench/sweep_bench.py [--runs 10000] [--workers 2] [--roa]

Sweep: ``runs`` 20 s closed loops (LQR / NOC3 / NOC5, LuGre or classic friction, sampled
masses, initial angle and rate, Fc, sigma0) in the compiled kernel (method auto: DOPRI5 for
these sigma0; rtol 1e-8, metrics on a 10 ms grid) on ``workers`` local processes, into a fresh results folder; prints runs per
second (target: 10 000 runs in <= 30 s on 2 cores) and the share of runs that completed the 20 s.
Two weightings (``--weights``): Q = I, R = 1, under which most runs fall within seconds (so
it times short runs), and Q = I, R = 0.1, whose loops stay up under friction (limit cycles)
for the whole 20 s. Non-default weights are synthesised once into ``.cache`` (sim.artifacts)
by an untimed one-run warm-up sweep. ROA: ``sim.roa.estimate`` on a 41 x 41
grid for each friction model, with the weights whose LQR keeps a limit cycle under friction.
"""

from __future__ import annotations

import argparse
import collections
import tempfile
import time
from pathlib import Path

from sim.sweep import parse_config, run_sweep

CONFIG = {
    "sweep": {"runs": 10_000, "seed": 20261212, "t_final": 20.0},
    "parameters": {
        "controller": {"choice": ["lqr", "noc3", "noc5"]},
        "friction": {"choice": ["lugre", "classic"]},
        "scale": {"M1": {"uniform": [0.8, 1.2]}, "M2": {"uniform": [0.9, 1.1]}},
        "x0": {"theta": {"uniform": [-0.5, 0.5]}, "thetadot": {"uniform": [-0.5, 0.5]}},
        "Fc": {"uniform": [0.35, 0.5]},
        "sigma0": {"loguniform": [60.0, 240.0]},
    },
}


#: name -> (q, r) of the sweep's controllers.
WEIGHTS = {
    "q1_r1": ([1.0, 1.0, 1.0, 1.0], 1.0),
    "q1_r0.1": ([1.0, 1.0, 1.0, 1.0], 0.1),
}


def bench_sweep(runs: int, workers: int, weights: str = "q1_r1") -> None:
    q, r = WEIGHTS[weights]
    parameters = {**CONFIG["parameters"], "q": q, "r": r}
    config = {"sweep": {**CONFIG["sweep"], "runs": runs}, "parameters": parameters}
    sweep = parse_config(config)
    with tempfile.TemporaryDirectory() as tmp:
        run_sweep(parse_config({**config, "sweep": {**config["sweep"], "runs": 1}}),
                  Path(tmp) / "warm", workers=1, progress=False)  # fmt: skip
        start = time.perf_counter()
        rows = run_sweep(sweep, Path(tmp) / "out", workers=workers, progress=False)
        seconds = time.perf_counter() - start
    counts = collections.Counter(r["status"] for r in rows)
    steps = sum(r["n_steps"] or 0 for r in rows) / len(rows)
    completed = counts.get("ok", 0) / len(rows)
    print(f"sweep q={q}, r={r}: {len(rows)} runs of 20 s on {workers} processes in "
          f"{seconds:.2f} s: {len(rows) / seconds:.0f} runs/s ({1e3 * seconds * workers / len(rows):.2f} ms "
          f"per run per core; mean {steps:.0f} steps); completed 20 s: {100 * completed:.1f} %; "
          f"outcomes {dict(sorted(counts.items()))}", flush=True)  # fmt: skip


def bench_roa(workers: int) -> None:
    from sim.roa import estimate

    for friction, q, r in (("none", None, None), ("lugre", None, None),
                           ("lugre", (100.0, 1.0, 1.0, 1.0), 1.0),
                           ("classic", (100.0, 1.0, 1.0, 1.0), 1.0)):  # fmt: skip
        result = estimate(["lqr", "noc3", "noc5"], friction, q=q, r=r, workers=workers)
        print(f"roa {friction}, q={q}, r={r}: {result.seconds:.2f} s for 3 x 41 x 41 runs + "
              "bisection")  # fmt: skip
        for c in result.controllers.values():
            print(f"  {c.controller}: stabilised {c.fraction:.3f} of grid, {result.axes[0]}_max "
                  f"{c.edge:.4f} {result.units[0]} (grid edge {c.edge_grid}), {c.status_counts}, "
                  f"{c.seconds:.2f} s")  # fmt: skip


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--roa", action="store_true")
    parser.add_argument(
        "--weights", choices=[*WEIGHTS, "all"], default="all", help="controller weights"
    )
    args = parser.parse_args()
    for name in WEIGHTS if args.weights == "all" else [args.weights]:
        bench_sweep(args.runs, args.workers, name)
    if args.roa:
        bench_roa(args.workers)
