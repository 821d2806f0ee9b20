"""Synthesis from sympy.physics.mechanics input: Furuta, DIPC and triple pendulum on a cart.

Run: ``.venv/bin/python bench/mechanics_bench.py [--repeats 3]``.
For each plant: the time sympy.physics.mechanics takes to form the equations (printed apart:
it is the user's model, not synthesis), :meth:`synth.Plant.from_mechanics`, and at degrees
3, 5, 7 the Taylor expansion (``M^-1 F`` by series, :meth:`synth.Plant.taylor_terms`) and the
total synthesis from the formed method (``from_mechanics`` + ``synthesize``), as medians over
repeats (a single call where one takes more than 10 s). Weights ``Q = I``, ``R = 1``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from synth import Plant, synthesize
from synth.plants.mechanical import cart_pendulum_method, furuta_method

DEGREES = (3, 5, 7)
TARGET_SECONDS = {("DIPC", 5): 1.0}


def median_time(fn, repeats: int, budget: float = 10.0) -> float:
    """Median of up to ``repeats`` calls; no further call once ``budget`` seconds are spent."""
    runs = []
    while len(runs) < repeats and sum(runs) < budget:
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


CASES = {
    "Furuta (QUBE-Servo 2, Kane)": furuta_method,
    "DIPC (Bogdanov 2004, Lagrange)": lambda: cart_pendulum_method(2),
    "triple pendulum on a cart (Lagrange)": lambda: cart_pendulum_method(3),
}


def rows(repeats: int) -> list[str]:
    out = []
    for label, make in CASES.items():
        t0 = time.perf_counter()
        method, inputs, parameters, contacts = make()
        form = time.perf_counter() - t0

        def build(method=method, inputs=inputs, parameters=parameters, contacts=contacts):
            return Plant.from_mechanics(method, inputs, parameters, contacts=contacts)

        plant = build()
        convert = median_time(build, repeats)
        for d in DEGREES:
            taylor = median_time(lambda d=d, p=plant: p.taylor_terms(d), repeats)
            n = plant.n
            total = median_time(
                lambda d=d, n=n: synthesize(build(), np.eye(n), [[1.0]], d, validity=False), repeats
            )
            short = label.split(" ")[0]
            target = TARGET_SECONDS.get((short, d))
            verdict = (
                "" if target is None else f"< {target:g} s: {'yes' if total < target else 'NO'}"
            )
            out.append(
                f"| {label} | {n} | {d} | {form:.2f} | {convert:.3f} | {taylor:.3f} | "
                f"{total:.3f} | {verdict} |"
            )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        "| plant | n | degree | forming equations (s) | from_mechanics (s) | Taylor (s) "
        "| total synthesis (s) | target |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for row in rows(args.repeats):
        print(row, flush=True)


if __name__ == "__main__":
    main()
