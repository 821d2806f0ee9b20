"""Furuta pendulum (Quanser QUBE-Servo 2): design, generate, simulate with joint friction, ROA.

Run: ``python examples/furuta.py [--out build/furuta] [--degree 3] [--grid 9] [--smoke]``.

- Plant: :func:`synth.plants.furuta` (published parameters, motor-voltage input ``Vm``), two
  contacts: the arm joint ``arm`` (velocity ``thetadot``) and the pendulum joint ``pendulum``
  (velocity ``alphadot``).
- Controller: ``synth design --plant furuta --degree D`` (Q = I, R = 1) into ``OUT/design``:
  the law, the plant's dynamics with its contact forces, the manifest with its facts.
- Friction: LuGre at the arm joint, viscous at the pendulum joint (Classic with ``Fc = 0``).
  The QUBE's documents give only the viscous ``Dr``, ``Dp`` (already in the model); the LuGre
  figures below are illustrative, a few percent of the motor's stall torque
  (``kt Vm / Rm = 0.05 N m`` at 10 V): ``Fc = 2 mN m``, ``Fs = 3 mN m``.
- Simulation: :func:`sim.simulate` from ``alpha0 = 0.2 rad`` (the reference engine: the
  compiled kernel is the cart-pendulum's until the generic kernel lands).
- ROA: a grid over ``(alpha0, alphadot0)`` with the arm at rest, each start run through the
  public API; stabilised where the run ends ``ok`` with ``|alpha| < 0.05`` rad. Figure
  ``OUT/roa.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ARM_LUGRE = {"Fc": 2e-3, "Fs": 3e-3, "vs": 0.1, "sigma0": 5.0, "sigma1": 0.01, "Fv": 0.0}
PENDULUM_VISCOUS = {"Fc": 0.0, "Fv": 2e-4}
FRICTION = {"arm": "lugre", "pendulum": "classic"}
FRICTION_PARAMS = {"arm": ARM_LUGRE, "pendulum": PENDULUM_VISCOUS}


def design(out: Path, degree: int) -> Path:
    """``synth design --plant furuta --degree D --out OUT/design``; the folder."""
    from synth.cli import main as synth_main

    folder = out / "design"
    argv = ["design", "--plant", "furuta", "--degree", str(degree), "--out", str(folder)]
    if synth_main(argv) != 0:
        raise SystemExit("synth design failed")
    return folder


def simulate(folder: Path, controller: str, x0, t_final: float):
    """The closed loop with joint friction (module docstring)."""
    import sim

    return sim.simulate(
        controller,
        FRICTION,
        friction_params=FRICTION_PARAMS,
        x0=x0,
        t_final=t_final,
        generated=folder,
        output_step=0.01,
    )


def region_of_attraction(folder, controller, alphas, rates, t_final) -> np.ndarray:
    """``stabilised[i, j]`` for ``alpha0 = alphas[i]``, ``alphadot0 = rates[j]``."""
    out = np.zeros((alphas.size, rates.size), dtype=bool)
    for i, a in enumerate(alphas):
        for j, w in enumerate(rates):
            r = simulate(folder, controller, (0.0, a, 0.0, w), t_final)
            out[i, j] = r.status == "ok" and abs(r.state("alpha")[-1]) < 0.05
    return out


def figure(path: Path, alphas, rates, stabilised, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 4), layout="constrained")
    ax = fig.subplots()
    A, W = np.meshgrid(alphas, rates, indexing="ij")
    ax.scatter(A[stabilised], W[stabilised], c="tab:green", s=18, label="stabilised")
    ax.scatter(A[~stabilised], W[~stabilised], c="tab:red", marker="x", s=18, label="not")
    ax.set_xlabel("alpha0 (rad)")
    ax.set_ylabel("alphadot0 (rad/s)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=100)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/furuta")
    parser.add_argument("--degree", type=int, default=3)
    parser.add_argument("--grid", type=int, default=9, help="ROA grid points per axis")
    parser.add_argument("--t-final", type=float, default=10.0)
    parser.add_argument("--smoke", action="store_true", help="a small, fast run (the tests)")
    args = parser.parse_args(argv)
    grid, t_final = (3, 2.0) if args.smoke else (args.grid, args.t_final)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    folder = design(out, args.degree)
    controller = f"furuta_noc{args.degree}" if args.degree > 1 else "furuta_lqr"
    run = simulate(folder, controller, (0.0, 0.2, 0.0, 0.0), t_final)
    alphas = np.linspace(-0.6, 0.6, grid)
    rates = np.linspace(-4.0, 4.0, grid)
    stabilised = region_of_attraction(folder, controller, alphas, rates, t_final)
    title = f"{controller}, arm LuGre, pendulum viscous: {stabilised.mean():.0%} stabilised"
    figure(out / "roa.png", alphas, rates, stabilised, title)
    summary = {
        "controller": controller,
        "status": run.status,
        "engine": run.config["solver"]["engine"],
        "final_alpha": float(run.state("alpha")[-1]),
        "max_arm_friction": float(np.max(np.abs(run.contact_force("arm")))),
        "error_energy": run.metrics.get("error_energy"),
        "roa_fraction": float(stabilised.mean()),
        "roa_origin": bool(stabilised[grid // 2, grid // 2]),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
