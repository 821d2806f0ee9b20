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

import argparse
import json
from pathlib import Path

import numpy as np

FRICTION = {"cart": "classic", "joint1": "exponential", "joint2": "exponential"}
STRIBECK = {"Fc": 0.01, "Fs": 0.02, "vs": 0.05, "Fv": 0.0}
FRICTION_PARAMS = {"cart": {"Fc": 0.5, "Fv": 0.0}, "joint1": STRIBECK, "joint2": STRIBECK}


def dipc_joints():
    """Bogdanov's DIPC in joint coordinates with friction at the cart and both joints
    (module docstring): a :class:`synth.Plant`."""
    import sympy as sp

    from synth import Contact, Plant
    from synth.plants.dipc import BOGDANOV_2004

    x, t1, ph = sp.symbols("x theta1 phi", real=True)
    xd, t1d, phd = sp.symbols("xdot theta1dot phidot", real=True)
    u, F, T1, T2 = sp.symbols("u F T1 T2", real=True)
    p = {name: sp.Symbol(name, positive=True) for name in BOGDANOV_2004}
    m0, m1, m2, L1, L2, g = p.values()
    t2, t2d = t1 + ph, t1d + phd  # the absolute angle of link 2 and its rate
    d1, d2, d3 = m0 + m1 + m2, (m1 / 2 + m2) * L1, m2 * L2 / 2
    d4, d5, d6 = (m1 / 3 + m2) * L1**2, m2 * L1 * L2 / 2, m2 * L2**2 / 3
    f1, f2 = (m1 / 2 + m2) * L1 * g, m2 * L2 * g / 2
    D = sp.Matrix(
        [
            [d1, d2 * sp.cos(t1), d3 * sp.cos(t2)],
            [d2 * sp.cos(t1), d4, d5 * sp.cos(t1 - t2)],
            [d3 * sp.cos(t2), d5 * sp.cos(t1 - t2), d6],
        ]
    )
    C = sp.Matrix(
        [
            [0, -d2 * sp.sin(t1) * t1d, -d3 * sp.sin(t2) * t2d],
            [0, 0, d5 * sp.sin(t1 - t2) * t2d],
            [0, -d5 * sp.sin(t1 - t2) * t1d, 0],
        ]
    )
    G = sp.Matrix([0, -f1 * sp.sin(t1), -f2 * sp.sin(t2)])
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


def design(out: Path, degree: int) -> Path:
    """``synth design --plant examples/dipc.py:dipc_joints --degree D --out OUT/design``."""
    from synth.cli import main as synth_main

    folder = out / "design"
    spec = f"{Path(__file__).resolve()}:dipc_joints"
    argv = ["design", "--plant", spec, "--degree", str(degree), "--out", str(folder)]
    if synth_main(argv) != 0:
        raise SystemExit("synth design failed")
    return folder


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


def region_of_attraction(folder, controller, theta1s, phis, t_final) -> np.ndarray:
    """``stabilised[i, j]`` for ``theta1_0 = theta1s[i]``, ``phi_0 = phis[j]``."""
    out = np.zeros((theta1s.size, phis.size), dtype=bool)
    for i, a in enumerate(theta1s):
        for j, b in enumerate(phis):
            r = simulate(folder, controller, (0.0, a, b, 0.0, 0.0, 0.0), t_final)
            final = max(abs(r.state("theta1")[-1]), abs(r.state("phi")[-1]))
            out[i, j] = r.status == "ok" and final < 0.02
    return out


def figure(path: Path, theta1s, phis, stabilised, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 4), layout="constrained")
    ax = fig.subplots()
    A, B = np.meshgrid(theta1s, phis, indexing="ij")
    ax.scatter(A[stabilised], B[stabilised], c="tab:green", s=18, label="stabilised")
    ax.scatter(A[~stabilised], B[~stabilised], c="tab:red", marker="x", s=18, label="not")
    ax.set_xlabel("theta1_0 (rad)")
    ax.set_ylabel("phi_0 = theta2_0 - theta1_0 (rad)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=100)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="build/dipc")
    parser.add_argument("--degree", type=int, default=3)
    parser.add_argument("--grid", type=int, default=7, help="ROA grid points per axis")
    parser.add_argument("--t-final", type=float, default=10.0)
    parser.add_argument("--smoke", action="store_true", help="a small, fast run (the tests)")
    args = parser.parse_args(argv)
    grid, t_final = (3, 2.0) if args.smoke else (args.grid, args.t_final)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    folder = design(out, args.degree)
    controller = f"dipc_joints_noc{args.degree}" if args.degree > 1 else "dipc_joints_lqr"
    run = simulate(folder, controller, None, t_final)
    theta1s = np.linspace(-0.2, 0.2, grid)
    phis = np.linspace(-0.2, 0.2, grid)
    stabilised = region_of_attraction(folder, controller, theta1s, phis, t_final)
    title = f"{controller}, cart Coulomb, joints Stribeck: {stabilised.mean():.0%} stabilised"
    figure(out / "roa.png", theta1s, phis, stabilised, title)
    summary = {
        "controller": controller,
        "status": run.status,
        "engine": run.config["solver"]["engine"],
        "contacts": list(run.contact_names),
        "events": int(run.event_times.size),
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
