"""The CARE at PDE sizes: the Hamiltonian Schur path of ``synth.riccati.lqr`` against scipy's
pencil method (QZ on the extended pencil), both Newton-polished, in the same run.

Run: ``.venv/bin/python bench/riccati_bench.py [--sizes 128,256,512] [--repeats 3]``.

Plant: :func:`synth.plants.burgers.burgers` (two actuators), ``Q = I / (n + 1)``,
``R = 0.1 I``, as in ``bench/polynomial_scale_bench.py``. Prints the median wall time of each
path, their ratio, the relative CARE residual of each solution and their difference.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np


def _dense(M) -> np.ndarray:
    return np.asarray(M.toarray() if hasattr(M, "toarray") else M, dtype=float)


def _median_time(fn, args, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn(*args)
        times.append(time.perf_counter() - start)
    return out, statistics.median(times)


def main() -> None:
    from synth import riccati
    from synth.plants.burgers import burgers

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="128,256,512")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        "| n | Hamiltonian Schur + Newton (s) | pencil + Newton (s) | ratio | residual H | "
        "residual pencil | relative difference | load |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n in (int(v) for v in args.sizes.split(",")):
        data = burgers(n).taylor
        A, B = _dense(data.A), _dense(data.B)
        Q, R = np.eye(n) / (n + 1), 0.1 * np.eye(B.shape[1])
        load = os.getloadavg()[0]
        P_h, t_h = _median_time(riccati._hamiltonian_design, (A, B, Q, R), args.repeats)
        P_p, t_p = _median_time(riccati._pencil_design, (A, B, Q, R), args.repeats)
        if P_h is None:
            print(f"| {n} | refused | {t_p:.2f} | | | | | {load:.1f} |")
            continue
        res_h = riccati._relative_residual(A, B, Q, R, P_h)
        res_p = riccati._relative_residual(A, B, Q, R, P_p)
        diff = np.abs(P_h - P_p).max() / np.abs(P_p).max()
        print(
            f"| {n} | {t_h:.2f} | {t_p:.2f} | {t_p / t_h:.1f}x | {res_h:.1e} | {res_p:.1e} | "
            f"{diff:.1e} | {load:.1f} |"
        )


if __name__ == "__main__":
    main()
