"""The closed-loop kernel on plants other than the SIPC (issue 13, contract A).

Oracles independent of the kernel: the plant's ``full_rhs`` lambdified by sympy, the controller's
CasADi function (another emitter), ``scipy.integrate.solve_ivp`` and the single-contact
reference engine :func:`sim.stick_slip.simulate`; for several contacts, a plant made of two
uncoupled SIPCs (each half must run as the SIPC alone) and the holding forces of coupled stuck
joints checked against the dynamics they must stop.
"""

import dataclasses
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from sim import stick_slip
from sim.compiled import load_kernel, run_compiled
from sim.friction import from_name
from synth.generate import write_generated
from synth.plant import Plant
from synth.plants import furuta, sipc, two_input
from synth.specs import ControllerSpec

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

HERE = Path(__file__).resolve()
DIPC_JOINTS = f"{HERE.parents[1] / 'examples' / 'dipc.py'}:dipc_joints"  # cart, joint1, joint2
#: the example's joint friction (examples/dipc.py: FRICTION_PARAMS)
JOINTS = {"Fc": 0.01, "Fs": 0.02, "vs": 0.05, "Fv": 0.0}


def dipc_joints() -> Plant:
    from synth.specs import load_plant

    return load_plant(DIPC_JOINTS)


def two_carts() -> Plant:
    """Two SIPCs side by side, uncoupled: states [X, theta, Xdot, thetadot] of each, inputs
    u_a, u_b, contacts a and b (Table 2 declared on both), failure of either pendulum."""
    one = sipc()
    halves = []
    for tag in ("a", "b"):
        rename = {s: sp.Symbol(f"{s}_{tag}", real=True) for s in (*one.states, *one.inputs)}
        rename.update({c.force: sp.Symbol(f"F_{tag}", real=True) for c in one.contacts})
        halves.append(rename)
    states = [h[s] for h in halves for s in one.states]
    inputs = [h[u] for h in halves for u in one.inputs]
    rhs = [e.xreplace(h) for h in halves for e in one.full_rhs]
    contacts = [
        type(c)(tag, velocity=h[c.velocity], force=h[c.force], parameters=c.parameters)
        for tag, h in zip("ab", halves, strict=True)
        for c in one.contacts
    ]
    failure = sp.Or(*(one.failure.xreplace(h) for h in halves))
    return Plant(states, inputs, sp.Matrix(rhs), one.parameters, name="two_carts",
                 contacts=contacts, failure=failure)  # fmt: skip


def _design(folder, name, plant_spec, n, m, q=None):
    q = q or [1.0] * n
    Q = tuple(tuple(q[i] if i == j else 0.0 for j in range(n)) for i in range(n))
    R = tuple(tuple(1.0 if i == j else 0.0 for j in range(m)) for i in range(m))
    write_generated(folder, [ControllerSpec(name, plant_spec, 1, Q, R)])
    return folder


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("plants")
    return {
        "furuta": _design(root / "furuta", "furuta_lqr", "furuta", 4, 1),
        "dipc_joints": _design(root / "dipc", "dipc_joints_lqr", DIPC_JOINTS, 6, 1),
        "two_input": _design(root / "two", "two_input_lqr", "two_input", 2, 2),
        "two_carts": _design(root / "carts", "two_carts_lqr", f"{HERE}:two_carts", 8, 2),
        "sipc": _design(root / "sipc", "sipc_lqr", "sipc", 4, 1),
    }


def _numeric(plant):
    """``f(x, u, F)`` of the plant's full_rhs at its default parameters (sympy, not the C)."""
    rhs = plant.full_rhs.subs(plant.parameters)
    f = sp.lambdify([list(plant.states), list(plant.inputs), list(plant.contact_forces)], list(rhs))
    return lambda x, u, F: np.asarray(f(x, u, F), dtype=float)


def _law(folder, name):
    law = ca.Function.load(str(folder / f"{name}.casadi"))
    return lambda x: np.asarray(law(x), dtype=float).ravel()


def test_a_contact_free_plant_with_two_inputs_and_no_failure_matches_solve_ivp(folders):
    plant = two_input()
    kernel = load_kernel("two_input_lqr", folders["two_input"])
    assert (kernel.nk, kernel.nu, kernel.has_failure) == (0, 2, False)
    assert kernel.parameter_names == ("a", "b")
    f, law = _numeric(plant), _law(folders["two_input"], "two_input_lqr")
    x0 = [0.3, -0.2]
    run = run_compiled(kernel, x0, t_final=5.0, rtol=1e-12, atol=1e-14, output_step=0.01)
    ref = solve_ivp(lambda t, x: f(x, law(x), []), (0, 5.0), x0, method="DOP853", rtol=1e-13,
                    atol=1e-15, dense_output=True)  # fmt: skip
    assert run.status == "ok" and run.F.shape == (run.t.size, 0)
    assert np.abs(run.x - ref.sol(run.t).T).max() < 1e-9
    assert np.abs(run.u - np.array([law(x) for x in run.x])).max() < 1e-12
    # a parameter by name, the other from the design
    moved = run_compiled(kernel, x0, t_final=5.0, parameters={"a": 0.0}, rtol=1e-12, atol=1e-14)
    changed = dict(zip(plant.parameters, (0.0, 0.3), strict=True))
    f0 = sp.lambdify([list(plant.states), list(plant.inputs)], list(plant.rhs.subs(changed)))
    ref0 = solve_ivp(lambda t, x: f0(x, law(x)), (0, 5.0), x0, method="DOP853", rtol=1e-13,
                     atol=1e-15)  # fmt: skip
    assert np.abs(moved.x_end - ref0.y[:, -1]).max() < 1e-9


@pytest.mark.parametrize("friction", ["classic", "exponential", "lugre"])
def test_furuta_arm_friction_matches_the_reference_engine(folders, friction):
    """The arm torque T enters the Furuta's equations inside its mass matrix solve, not as
    u - F: the reference gets f(x, Vm, T) through its applied-force argument, T = Vm - applied
    (the pendulum joint without friction in both)."""
    plant = furuta()
    f, law = _numeric(plant), _law(folders["furuta"], "furuta_lqr")
    fc = {"classic": 0.003, "exponential": 0.001, "lugre": 0.02}[friction]  # N m: it sticks
    arm = {"Fc": fc, "Fs": 1.6 * fc, "vs": 0.5, "Fv": 1e-4, "sigma0": 5.0, "sigma1": 0.01}
    fields = {f.name for f in dataclasses.fields(from_name(friction))}
    model = from_name(friction, **{k: v for k, v in arm.items() if k in fields})
    x0 = [0.0, 0.2, 0.0, 0.0]
    ref = stick_slip.simulate(
        lambda t, x, applied: f(x, law(x), [law(x)[0] - applied, 0.0]), x0, (0.0, 10.0), model,
        u=lambda t, x: float(law(x)[0]), position_index=0, velocity_index=2,
        stop=lambda t, x: abs(x[1]) - np.pi / 2, rtol=1e-11, atol=1e-13, max_step=0.005,
    )  # fmt: skip
    kernel = load_kernel("furuta_lqr", folders["furuta"])
    assert kernel.contact_names == ("arm", "pendulum") and kernel.state_names[2] == "thetadot"
    run = run_compiled(kernel, x0, t_final=10.0, friction={"arm": model}, rtol=1e-11, atol=1e-13)
    assert run.status == ref.status
    assert np.abs(run.x_end[:4] - ref.x[-1]).max() < 1e-7
    assert run.n_switches > 0  # stick-slip (static models) or bristle reversals (LuGre)
    if friction != "lugre":
        assert run.n_switches == ref.n_events


def test_dipc_cart_friction_matches_the_reference_engine(folders):
    plant = dipc_joints()
    f, law = _numeric(plant), _law(folders["dipc_joints"], "dipc_joints_lqr")
    x0 = [0.0, 0.1, -0.05, 0.0, 0.0, 0.0]
    ref = stick_slip.simulate(
        lambda t, x, applied: f(x, [applied], [0.0, 0.0, 0.0]), x0, (0.0, 10.0),
        from_name("classic"), u=lambda t, x: float(law(x)[0]), position_index=0,
        velocity_index=3, stop=lambda t, x: max(abs(x[1]), abs(x[1] + x[2])) - np.pi / 2,
        rtol=1e-11, atol=1e-13, max_step=0.005,
    )  # fmt: skip
    run = run_compiled("dipc_joints_lqr", x0, t_final=10.0, friction={"cart": "classic"},
                       rtol=1e-11, atol=1e-13, generated=folders["dipc_joints"])  # fmt: skip
    assert run.status == ref.status
    assert run.n_switches == ref.n_events > 0
    assert np.abs(run.x_end[:6] - ref.x[-1]).max() < 1e-7


def test_stuck_coupled_joints_are_held_by_forces_that_stop_their_accelerations(folders):
    """Cart Coulomb, joints Stribeck: whenever a row has stuck contacts, the forces the kernel
    reports, put into the plant's own dynamics (sympy), leave those contacts' accelerations at
    0 and lie within their breakaway limits; the sliding ones accelerate as the kernel says."""
    plant = dipc_joints()
    f = _numeric(plant)
    kernel = load_kernel("dipc_joints_lqr", folders["dipc_joints"])
    friction = {"cart": "classic", "joint1": ("exponential", JOINTS),
                "joint2": ("exponential", JOINTS)}  # fmt: skip
    run = run_compiled(kernel, (0.0, 0.1, -0.05, 0.0, 0.0, 0.0), t_final=20.0,
                       friction=friction, output_step=0.01)  # fmt: skip
    assert run.status == "ok" and run.n_switches > 10
    velocity = [plant.states.index(c.velocity) for c in plant.contacts]
    limits = np.array([0.431, JOINTS["Fs"], JOINTS["Fs"]])  # classic: Fc (Table 2); Stribeck: Fs
    rows = np.flatnonzero((run.mode == stick_slip.STUCK).any(axis=1))
    assert rows.size > 20
    for i in rows:
        stuck = run.mode[i] == stick_slip.STUCK
        xdot = f(run.x[i], run.u[i], run.F[i])
        assert np.abs(xdot[np.array(velocity)[stuck]]).max() < 1e-9
        assert np.all(np.abs(run.F[i][stuck]) < limits[stuck])
        assert np.all(run.x[i][np.array(velocity)[stuck]] == 0.0)


def test_uncoupled_contacts_each_run_as_the_single_contact_plant(folders):
    """Two SIPCs in one plant, the cart of one on Coulomb friction and the other's on LuGre,
    from different starts, with a pulse on the second input: each half ends where the SIPC
    alone ends under its friction, its switches included."""
    x0 = {"a": [0.0, 0.2325, 0.0, 0.0], "b": [0.05, -0.1, 0.0, 0.0]}
    models = {"a": "classic", "b": "lugre"}
    both = run_compiled(
        "two_carts_lqr", x0["a"] + x0["b"], t_final=6.0, friction=models,
        disturbance=(1.0, 1.2, 2.0), disturbance_input="u_b", rtol=1e-11, atol=1e-13,
        generated=folders["two_carts"],
    )  # fmt: skip
    assert both.contact_names == ("a", "b") and both.z.shape == (both.t.size, 2)
    switches = 0
    for k, tag in enumerate("ab"):
        alone = run_compiled(
            "sipc_lqr", x0[tag], t_final=6.0, friction={"cart": models[tag]},
            disturbance=(1.0, 1.2, 2.0) if tag == "b" else None, rtol=1e-11, atol=1e-13,
            generated=folders["sipc"],
        )  # fmt: skip
        assert alone.status == "ok"
        assert np.abs(both.x_end[4 * k : 4 * k + 4] - alone.x_end[:4]).max() < 1e-7
        assert abs(both.x_end[8 + k] - alone.x_end[4]) < 1e-9  # its bristle state
        switches += alone.n_switches
    assert both.status == "ok" and both.n_switches == switches
