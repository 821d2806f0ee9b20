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
- Simulation: :func:`sim.simulate` from ``alpha0 = 0.2 rad``, in the compiled kernel (every
  contact with its own model, :mod:`sim.engine`).
- ROA: a grid over ``(alpha0, alphadot0)`` with the arm at rest, each start run through the
  public API; stabilised where the run ends ``ok`` with ``|alpha| < 0.05`` rad. Figure
  ``OUT/roa.png``.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np


def _load_shared():
    """The examples' shared helper ``examples/_shared.py`` (a script folder, not a package)."""
    spec = importlib.util.spec_from_file_location("_shared", Path(__file__).with_name("_shared.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_shared = _load_shared()

ARM_LUGRE = {"Fc": 2e-3, "Fs": 3e-3, "vs": 0.1, "sigma0": 5.0, "sigma1": 0.01, "Fv": 0.0}
PENDULUM_VISCOUS = {"Fc": 0.0, "Fv": 2e-4}
FRICTION = {"arm": "lugre", "pendulum": "classic"}
FRICTION_PARAMS = {"arm": ARM_LUGRE, "pendulum": PENDULUM_VISCOUS}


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


def main(argv=None) -> dict:
    args, grid, t_final = _shared.arguments(argv, __doc__, "build/furuta", 9)
    out = Path(args.out)
    folder = _shared.design(out, "furuta", args.degree)
    controller = f"furuta_noc{args.degree}" if args.degree > 1 else "furuta_lqr"
    run = simulate(folder, controller, (0.0, 0.2, 0.0, 0.0), t_final)

    def start(x0):
        return simulate(folder, controller, x0, t_final)

    start.n_states = 4
    axes = {1: (-0.6, 0.6), 3: (-4.0, 4.0)}  # alpha0, alphadot0
    alphas, rates, stabilised = _shared.region_of_attraction(start, grid, axes, ("alpha",), 0.05)
    title = f"{controller}, arm LuGre, pendulum viscous: {stabilised.mean():.0%} stabilised"
    labels = ("alpha0 (rad)", "alphadot0 (rad/s)")
    _shared.figure(out / "roa.png", alphas, rates, stabilised, labels, title)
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
