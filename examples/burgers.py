"""Unstable viscous Burgers equation: the LQR against the degree-3 Al'brekht law.

Run: ``python examples/burgers.py [--n 128] [--degree 3] [--amplitude 3] [--t-final 10]``.

Model (:mod:`synth.plants.burgers`): ``z_t = ν z_xx - z z_x + μ z + χ_1 u_1 + χ_2 u_2`` on
``(0, 1)`` with ``ν = 0.05``, ``μ = 1`` (the first mode grows at ``≈ 0.51 /s``), ``n``
finite-difference states, actuators on ``[0.2, 0.4]`` and ``[0.6, 0.8]``, built from its
sparse polynomial coefficients (no sympy). Controller: ``synthesize`` with ``Q = h I`` (the
L² norm of ``z``) and ``R = 0.1 I``, truncated to degree 1 for the LQR. Simulation: the
closed loop from ``z(0, x) = a sin(πx) + (a/2) sin(2πx)``, integrated by BDF with its
Jacobian (the diffusion is stiff), with the running cost as an extra state. Measured: the
closed-loop cost of each law, its reduction by the degree-3 law, and each law's prediction
``V(z0)`` of the value series (the optimal cost to the series' order: the degree-3 law's
cost should be close to its ``V(z0)``). Far from the origin (``a >~ 1.5`` at these weights)
the degree-3 law, a polynomial, loses the state in finite time where the LQR does not; the
run reports that as its status.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from synth import polynomials as poly
from synth import synthesize
from synth.plants.burgers import burgers
from synth.polynomial_plant import evaluate_rhs


def _feedback_jacobian(grads: dict, x: np.ndarray) -> np.ndarray:
    """``∂u/∂x`` at ``x`` from the gradients ``{k: (m, n, N_{k-1})}`` of the law: ``(m, n)``."""
    cache: dict = {}
    return sum(g @ poly.monomial_values(x[None, :], k - 1, cache)[0] for k, g in grads.items())


def closed_loop_cost(plant, ctrl, x0: np.ndarray, t_final: float) -> dict:
    """Integrate ``xdot = f(x) + g(x) u(x)``, ``Jdot = x'Qx + u'Ru`` from ``x0``."""
    data = plant.taylor
    n = data.n
    A = data.drift[1]
    F2 = data.drift.get(2)
    B = data.B
    Q, R = ctrl.Q, ctrl.R
    grads = {k: poly.gradient(c, n, k) for k, c in ctrl.feedback_terms.items()}  # (m, n, N_{k-1})

    def rhs(_t, y):
        x = y[:n]
        u = ctrl.feedback(x)
        dx = evaluate_rhs(data, x[None, :], u[None, :])[0]
        return np.concatenate([dx, [x @ Q @ x + u @ R @ u]])

    def jac(_t, y):
        x = y[:n]
        J = np.zeros((n + 1, n + 1))
        J[:n, :n] = A.toarray()
        if F2 is not None:  # ∂/∂x of F2 (monomial basis) at x
            J[:n, :n] += np.einsum(
                "ijk,k->ij", _dense_gradient(F2, n), poly.monomial_values(x[None], 1)[0]
            )
        Du = _feedback_jacobian(grads, x)
        J[:n, :n] += B @ Du
        u = ctrl.feedback(x)
        J[n, :n] = 2.0 * x @ Q + 2.0 * u @ R @ Du
        return J

    y0 = np.concatenate([x0, [0.0]])
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, t_final), y0, method="BDF", jac=jac, rtol=1e-8, atol=1e-10)
    return {
        "status": "ok" if sol.success else f"failed at t = {sol.t[-1]:.3g}: {sol.message}",
        "cost": float(sol.y[n, -1]) if sol.success else float("inf"),
        "final_norm": float(np.linalg.norm(sol.y[:n, -1])),
        "steps": int(sol.t.size),
        "seconds": time.perf_counter() - t0,
    }


_GRADIENTS: dict = {}


def _dense_gradient(F2, n: int) -> np.ndarray:
    """``∂F2_i/∂x_j`` as linear forms: ``(n, n, n)`` (the drift's quadratic part, sparse)."""
    key = id(F2)
    if key not in _GRADIENTS:
        _GRADIENTS[key] = poly.gradient(F2.toarray(), n, 2)
    return _GRADIENTS[key]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=128, help="finite-difference states")
    parser.add_argument("--degree", type=int, default=3, help="feedback degree")
    parser.add_argument("--amplitude", type=float, default=0.5, help="a of z(0, x)")
    parser.add_argument("--t-final", type=float, default=10.0)
    args = parser.parse_args(argv)

    n = args.n
    plant = burgers(n)
    h = 1.0 / (n + 1)
    t0 = time.perf_counter()
    ctrl = synthesize(plant, h * np.eye(n), 0.1 * np.eye(plant.m), args.degree)
    synthesis = time.perf_counter() - t0
    grid = h * np.arange(1, n + 1)
    a = args.amplitude
    x0 = a * np.sin(np.pi * grid) + 0.5 * a * np.sin(2 * np.pi * grid)

    laws = {"LQR": ctrl.truncated(1), f"degree {args.degree}": ctrl}
    results = {}
    print(
        f"Burgers, n = {n}, m = {plant.m}: synthesis to degree {args.degree} in {synthesis:.1f} s"
    )
    print("| law | closed-loop cost | predicted V(z0) | |z(T)| | BDF steps | time (s) | status |")
    print("|---|---|---|---|---|---|---|")
    for name, law in laws.items():
        r = closed_loop_cost(plant, law, x0, args.t_final)
        r["predicted"] = float(law.value(x0))
        results[name] = r
        print(
            f"| {name} | {r['cost']:.6g} | {r['predicted']:.6g} | {r['final_norm']:.2e} | "
            f"{r['steps']} | {r['seconds']:.1f} | {r['status']} |"
        )
    lqr, nonlinear = results["LQR"]["cost"], results[f"degree {args.degree}"]["cost"]
    reduction = (lqr - nonlinear) / lqr
    print(f"\ncost reduction by the degree-{args.degree} law: {100 * reduction:.2f} %")
    return {"synthesis_seconds": synthesis, "results": results, "reduction": reduction}


if __name__ == "__main__":
    main()
