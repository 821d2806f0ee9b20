"""Double inverted pendulum on a cart: design, generate, simulate with friction at three contacts.

Run: ``python examples/dipc.py [--out build/dipc] [--degree 3] [--grid 7] [--smoke]``.

- Plant: Bogdanov's DIPC (:mod:`synth.plants.dipc`, eqs. (2.1)-(2.3)) written here in joint
  coordinates, so that each joint's sliding velocity is a state: ``x`` (cart), ``theta1``
  (link 1 from the vertical, the joint between cart and link 1), ``phi = theta2 - theta1``
  (the joint between the links), and their rates. With ``q_abs = T q``,
  ``T = [[1, 0, 0], [0, 1, 0], [0, 1, 1]]``: ``M = T' D T``, forcing ``T' (H (u - F) - C
  q_abs' - G + Q)``, ``Q = [0, T2 - T1, -T2]`` the joint friction torques (each opposing its
  joint's relative rotation), so ``T' Q = [0, -T1, -T2]``. Contacts: ``cart`` (``xdot``),
  ``joint1`` (``theta1dot``), ``joint2`` (``phidot``). ``dipc_joints`` is a plant function:
  ``synth design --plant examples/dipc.py:dipc_joints`` takes it as any plant file.
- Friction: Coulomb at the cart (``classic``), Stribeck at both joints (``exponential``).
  Bogdanov gives no friction; the figures below are illustrative: ``Fc = 0.5 N`` at the cart
  (a third of a percent of the 13.5 kg m/s^2 weight of the whole), ``Fc = 0.01, Fs = 0.02 N m,
  vs = 0.05 rad/s`` at the joints, no viscous term.
- Simulation: :func:`sim.simulate` from ``theta1 = 0.1, phi = -0.05`` rad; the reference
  engine (three contacts; the compiled kernel is the cart-pendulum's).
- ROA: a grid over ``(theta1_0, phi_0)``, everything else at rest, each start run through
  the public API; stabilised where the run ends ``ok`` with both angles below 0.02 rad.
  Figure ``OUT/roa.png``.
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

FRICTION = {"cart": "classic", "joint1": "exponential", "joint2": "exponential"}
STRIBECK = {"Fc": 0.01, "Fs": 0.02, "vs": 0.05, "Fv": 0.0}
FRICTION_PARAMS = {"cart": {"Fc": 0.5, "Fv": 0.0}, "joint1": STRIBECK, "joint2": STRIBECK}


def dipc_joints():
    """Bogdanov's DIPC in joint coordinates with friction at the cart and both joints
    (module docstring): a :class:`synth.Plant`."""
    import sympy as sp

    from synth import Contact, Plant
    from synth.plants.dipc import BOGDANOV_2004, bogdanov_matrices

    x, t1, ph = sp.symbols("x theta1 phi", real=True)
    xd, t1d, phd = sp.symbols("xdot theta1dot phidot", real=True)
    u, F, T1, T2 = sp.symbols("u F T1 T2", real=True)
    p = {name: sp.Symbol(name, positive=True) for name in BOGDANOV_2004}
    t2, t2d = t1 + ph, t1d + phd  # the absolute angle of link 2 and its rate
    D, C, G = bogdanov_matrices(t1, t2, t1d, t2d, p)
    joints = sp.Matrix([0, T2 - T1, -T2])
    forcing_abs = sp.Matrix([u - F, 0, 0]) - C * sp.Matrix([xd, t1d, t2d]) - G + joints
    T = sp.Matrix([[1, 0, 0], [0, 1, 0], [0, 1, 1]])
    units = {x: "m", t1: "rad", ph: "rad", xd: "m/s", t1d: "rad/s", phd: "rad/s", u: "N"}
    units.update({F: "N", T1: "N*m", T2: "N*m"})
    return Plant.from_mass_matrix(
        [x, t1, ph],
        [xd, t1d, phd],
        T.T * D * T,
        T.T * forcing_abs,
        [u],
        parameters={p[name]: value for name, value in BOGDANOV_2004.items()},
        name="dipc_joints",
        units=units,
        contacts=[
            Contact("cart", velocity=xd, force=F),
            Contact("joint1", velocity=t1d, force=T1),
            Contact("joint2", velocity=phd, force=T2),
        ],
        failure=(sp.Abs(t1) > sp.pi / 2) | (sp.Abs(t1 + ph) > sp.pi / 2),
        initial_state=(0.0, 0.1, -0.05, 0.0, 0.0, 0.0),
    )


def simulate(folder: Path, controller: str, x0, t_final: float):
    """The closed loop with friction at the cart and both joints (module docstring)."""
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
    args, grid, t_final = _shared.arguments(argv, __doc__, "build/dipc", 7)
    out = Path(args.out)
    folder = _shared.design(out, f"{Path(__file__).resolve()}:dipc_joints", args.degree)
    controller = f"dipc_joints_noc{args.degree}" if args.degree > 1 else "dipc_joints_lqr"
    run = simulate(folder, controller, None, t_final)

    def start(x0):
        return simulate(folder, controller, x0, t_final)

    start.n_states = 6
    axes = {1: (-0.2, 0.2), 2: (-0.2, 0.2)}  # theta1_0, phi_0
    settled = ("theta1", "phi")
    theta1s, phis, stabilised = _shared.region_of_attraction(start, grid, axes, settled, 0.02)
    title = f"{controller}, cart Coulomb, joints Stribeck: {stabilised.mean():.0%} stabilised"
    labels = ("theta1_0 (rad)", "phi_0 = theta2_0 - theta1_0 (rad)")
    _shared.figure(out / "roa.png", theta1s, phis, stabilised, labels, title)
    summary = {
        "controller": controller,
        "status": run.status,
        "engine": run.config["solver"]["engine"],
        "contacts": list(run.contact_names),
        # mode changes on the output grid (either engine; the compiled one keeps no event list)
        "mode_switches": int(np.count_nonzero(np.diff(run.mode, axis=0))),
        "final_angles": [float(run.state("theta1")[-1]), float(run.state("phi")[-1])],
        "max_friction": [float(v) for v in np.max(np.abs(run.friction), axis=0)],
        "roa_fraction": float(stabilised.mean()),
        "roa_origin": bool(stabilised[grid // 2, grid // 2]),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
