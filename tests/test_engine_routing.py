"""Every plant runs in the compiled kernel through :func:`sim.simulate.simulate` (issue 13):
``engine="auto"`` picks it for the Furuta (two contacts) and the DIPC (three), and it agrees
with the reference engine (:mod:`sim.stick_slip`, scipy) run for run: the same status, the same
mode sequence at every contact, the trajectories within a tolerance set by the solver's.

The oracle is the reference engine, an independent integrator (DOP853 / LSODA with its own
stick-slip events and stuck-set solve). Both get ``max_step`` = 1 ms: the reference resamples
its steps by cubic Hermite interpolation, whose error grows as ``max_step**4`` (at 10 ms it is
1e-5 rad/s on the Furuta's fast start, above the solver tolerance).
"""

import json
import shutil

import numpy as np
import pytest

from sim.simulate import simulate
from synth.cli import main as synth_main

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

RTOL = 1e-10
SOLVER = {"rtol": RTOL, "atol": 1e-2 * RTOL, "max_step": 1e-3, "output_step": 0.01}
#: Trajectory tolerance per state, relative to its range: two integrators each held to RTOL per
#: step, over a few thousand steps and a few dozen located events, drift apart by at most
#: (steps x RTOL) of the range on a stable loop.
DRIFT = 1e3 * RTOL
#: Joint friction at the Furuta's scale (N m): a few percent of the motor's stall torque.
ARM = {"Fc": 2e-3, "Fs": 3e-3, "vs": 0.1, "sigma0": 5.0, "sigma1": 0.01, "Fv": 0.0}
#: The DIPC's cart friction: Table 2's Coulomb and viscous coefficients (the paper's cart).
CART = {"Fc": 0.431, "Fv": 3.0}
#: The DIPC example's joint friction (examples/dipc.py: FRICTION_PARAMS).
JOINTS = {"Fc": 0.01, "Fs": 0.02, "vs": 0.05, "Fv": 0.0}


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("routing")
    plants = {"furuta": "furuta", "dipc": "examples/dipc.py:dipc_joints"}
    for key, spec in plants.items():
        argv = ["design", "--plant", spec, "--degree", "1", "--out", str(root / key)]
        assert synth_main(argv) == 0
    return {key: root / key for key in plants}


def mode_sequence(mode: np.ndarray) -> list[int]:
    """The modes a contact goes through, each once per stay."""
    keep = np.r_[True, mode[1:] != mode[:-1]]
    return mode[keep].tolist()


def both_engines(controller, friction, x0, t_final, **options):
    return {
        engine: simulate(controller, friction, x0, t_final, engine=engine, **SOLVER, **options)
        for engine in ("compiled", "reference")
    }


def assert_same_run(runs):
    compiled, reference = runs["compiled"], runs["reference"]
    assert compiled.config["solver"]["engine"] == "compiled"
    assert reference.config["solver"]["engine"] == "reference"
    assert compiled.status == reference.status
    assert compiled.t.shape == reference.t.shape
    assert compiled.contact_names == reference.contact_names
    for k, contact in enumerate(compiled.contact_names):
        a, b = mode_sequence(compiled.mode[:, k]), mode_sequence(reference.mode[:, k])
        assert a == b, contact
    scale = np.abs(reference.x).max(axis=0)  # a state that stays within atol of 0 (a cart
    # held in its Karnopp band, moved by rounding) is compared to atol, the solvers' noise
    np.testing.assert_array_less(
        np.abs(compiled.x - reference.x).max(axis=0), DRIFT * scale + SOLVER["atol"]
    )
    u_scale = np.abs(reference.u).max()
    assert np.abs(compiled.u - reference.u).max() < DRIFT * u_scale


def test_auto_runs_the_furuta_and_the_dipc_compiled(folders):
    furuta = simulate("furuta_lqr", {"arm": "lugre", "pendulum": "classic"}, (0, 0.1, 0, 0),
                      0.5, friction_params={"arm": ARM, "pendulum": {"Fc": 0.0, "Fv": 2e-4}},
                      generated=folders["furuta"])  # fmt: skip
    dipc = simulate("dipc_joints_lqr", {"cart": "classic"}, (0, 0.05, 0, 0, 0, 0), 0.5,
                    friction_params={"cart": CART}, generated=folders["dipc"])  # fmt: skip
    for run in (furuta, dipc):
        assert run.config["solver"]["engine"] == "compiled"
        assert run.config["solver"]["engine_fallback"] is None
    assert furuta.friction.shape == furuta.mode.shape == (501, 2)
    assert furuta.z.shape == (501, 1)  # the LuGre arm's bristle state only, as the reference
    assert dipc.friction.shape == (501, 3) and dipc.z is None


def test_furuta_lugre_arm_and_sticking_pendulum_agree_with_the_reference(folders):
    runs = both_engines(
        "furuta_lqr",
        {"arm": "lugre", "pendulum": "classic"},
        (0.0, 0.2, 0.5, 0.0),
        3.0,
        friction_params={"arm": ARM, "pendulum": {"Fc": 1e-4, "Fv": 2e-4}},
        generated=folders["furuta"],
    )
    assert_same_run(runs)
    pendulum = mode_sequence(runs["reference"].mode[:, 1])
    assert pendulum.count(0) >= 2  # the pendulum joint sticks and breaks away again
    np.testing.assert_allclose(runs["compiled"].z, runs["reference"].z, rtol=0, atol=DRIFT)


def test_furuta_coulomb_arm_and_stribeck_pendulum_agree_with_the_reference(folders):
    runs = both_engines(
        "furuta_lqr",
        {"arm": "classic", "pendulum": "exponential"},
        (0.0, 0.2, 0.0, 0.0),
        3.0,
        friction_params={
            "arm": {"Fc": 3e-3, "Fv": 1e-4},
            "pendulum": {"Fc": 1e-4, "Fs": 2e-4, "vs": 0.05, "Fv": 2e-4},
        },
        generated=folders["furuta"],
    )
    assert_same_run(runs)
    assert 0 in mode_sequence(runs["reference"].mode[:, 0])  # the arm sticks


@pytest.mark.parametrize("x0", [(0, 0, 0, 0), (0, 0.2, 0, 0)], ids=["at-rest", "swinging"])
def test_a_joint_with_no_breakaway_force_runs_compiled_as_the_reference_engine(folders, x0):
    """Classic with Fc = 0 (a viscous joint): the reference engine integrates it as smooth; the
    kernel holds it at rest with zero force and lets it slip as soon as anything pushes (its
    at-rest rule: slip iff the slip would accelerate). Same status and states, from the
    equilibrium (where it once chattered at t = 0) and from a swing."""
    runs = both_engines("furuta_lqr", {"arm": "lugre", "pendulum": "classic"}, x0, 0.5,
                        friction_params={"arm": ARM, "pendulum": {"Fc": 0.0, "Fv": 2e-4}},
                        generated=folders["furuta"])  # fmt: skip
    compiled, reference = runs["compiled"], runs["reference"]
    assert compiled.config["solver"]["engine"] == "compiled"
    assert compiled.status == reference.status == "ok"
    scale = np.maximum(np.abs(reference.x).max(axis=0), 1e-12)
    np.testing.assert_array_less(np.abs(compiled.x - reference.x).max(axis=0), DRIFT * scale)


def test_dipc_coulomb_cart_and_stribeck_joints_agree_with_the_reference(folders):
    runs = both_engines(
        "dipc_joints_lqr",
        {"cart": "classic", "joint1": "exponential", "joint2": "exponential"},
        (0.0, 0.1, -0.05, 0.05, 0.1, -0.1),
        3.0,
        friction_params={"cart": CART, "joint1": JOINTS, "joint2": JOINTS},
        generated=folders["dipc"],
    )
    assert_same_run(runs)
    switches = [len(mode_sequence(runs["reference"].mode[:, k])) for k in range(3)]
    assert min(switches) > 2  # every contact switches


def test_dipc_contacts_all_at_rest_are_decided_in_contact_order_in_both_engines(folders):
    """The DIPC from rest with both links tilted (theta1 = 0.1, phi = -0.05): all three
    contacts start at rest, and each is decided in turn, cart first, under the modes the
    earlier ones took (the kernel's rule, sim/stick_slip.py's module docstring): the cart
    slips forward, joint 1 backward, joint 2 forward, and both engines go through the same
    modes at every contact. (The reference engine's earlier release, the largest holding-force
    ratio first, sent joint 1 forward at t = 0.)"""
    runs = both_engines(
        "dipc_joints_lqr",
        {"cart": "classic", "joint1": "exponential", "joint2": "exponential"},
        (0.0, 0.1, -0.05, 0.0, 0.0, 0.0),
        2.0,
        friction_params={"cart": CART, "joint1": JOINTS, "joint2": JOINTS},
        generated=folders["dipc"],
    )
    assert_same_run(runs)
    for run in runs.values():
        assert run.mode[0].tolist() == [1, -1, 1]
    assert runs["compiled"].config["solver"]["counts"]["switches"] == (
        runs["reference"].event_times.size
    )
    assert 0 in mode_sequence(runs["reference"].mode[:, 2])  # joint 2 sticks on the way


def test_dipc_karnopp_at_every_contact_agrees_with_the_reference(folders):
    """Karnopp at all three DIPC contacts, from rest with both links tilted: the cart's band
    force is clipped at once (its Fs is below the push it needs to be held) while the joints
    stay in their bands. Both engines solve the joints' forces again with the cart's clipped
    (tests/test_stick_slip_tie.py: the closed form on two carts). The kernel once kept the
    forces that assumed the cart held, so the joints accelerated and the runs parted (by more
    than 1e-6 from the first output row at 0.01 s, by 7e-3 m in x at 0.2 s)."""
    band = {"Fc": 0.01, "Fs": 0.02, "Fv": 0.0, "dv": 1e-3}
    runs = both_engines(
        "dipc_joints_lqr",
        {"cart": "karnopp", "joint1": "karnopp", "joint2": "karnopp"},
        (0.0, 0.02, -0.01, 0.0, 0.0, 0.0),
        0.2,
        friction_params={
            "cart": {"Fc": 2.0, "Fs": 3.0, "Fv": 0.0, "dv": 1e-3},
            "joint1": band,
            "joint2": {**band, "Fs": 0.05},
        },
        generated=folders["dipc"],
    )
    assert_same_run(runs)


@pytest.mark.parametrize(
    "method, arm",
    [("coulomb-ff", ("classic", {"Fc": 3e-3, "Fv": 1e-4})), ("lugre-observer", ("lugre", ARM))],
)
def test_a_furuta_arm_compensator_runs_compiled_as_in_the_reference_engine(folders, method, arm):
    """A compensator on the arm joint, by the Furuta's names (its default: the first contact's
    velocity thetadot and the first input Vm): compiled and reference agree run for run, and
    its force is the arm friction it believes, at the measured arm velocity."""
    from sim.compensators.experiment import compensate
    from sim.friction import from_name

    model, params = arm
    friction = {"arm": model, "pendulum": "exponential"}
    pendulum = {"Fc": 1e-4, "Fs": 2e-4, "vs": 0.05, "Fv": 2e-4}
    runs = {
        engine: compensate(method, "furuta_lqr", friction, (0.0, 0.2, 0.5, 0.0), 3.0,
                           friction_params={"arm": params, "pendulum": pendulum},
                           generated=folders["furuta"], engine=engine, **SOLVER).result
        for engine in ("compiled", "reference")
    }  # fmt: skip
    assert_same_run(runs)
    compiled = runs["compiled"]
    force = compiled.compensator["force"]  # the compiled C, against the Python formula
    if method == "coulomb-ff":  # Fc tanh(v / width) + Fv v at the arm velocity
        v = compiled.state("thetadot")
        believed = params["Fc"] * np.tanh(v / 1e-3) + params["Fv"] * v
        np.testing.assert_allclose(force, believed, rtol=1e-12, atol=1e-15)
    else:  # the observer's force is the LuGre force of its own state z_hat at the arm velocity
        lugre = from_name("lugre", **params)
        z_hat = compiled.compensator["states"][:, 0]
        expected = [
            lugre.force(v, z) for v, z in zip(compiled.state("thetadot"), z_hat, strict=True)
        ]
        np.testing.assert_allclose(force, expected, rtol=1e-12, atol=1e-15)


def test_a_dipc_sweep_with_friction_at_each_contact_runs_compiled_as_the_reference_engine(
    folders, tmp_path
):
    """``sim sweep``'s runner on the DIPC by its own names (issue 13): Coulomb at the cart with
    its Fc drawn, Stribeck at both joints, the link mass m1 scaled and theta1 drawn. The runs
    are the kernel's; each row's status and final state are those of an independent run of the
    reference engine with the row's drawn values."""
    from sim.sweep import parse_config, run_sweep

    friction = {"cart": "classic", "joint1": "exponential", "joint2": "exponential"}
    config = {
        "sweep": {"runs": 3, "seed": 3, "t_final": 2.0},
        "solver": {"out_step": 0.01, "rtol": RTOL, "atol": 1e-2 * RTOL},
        "parameters": {
            "controller": "dipc_joints_lqr", "friction": friction,
            "cart": {"Fc": {"uniform": [0.3, 0.6]}, "Fv": 0.0}, "joint1": JOINTS,
            "joint2": JOINTS, "x0": {"theta1": {"uniform": [-0.1, 0.1]}, "phi": -0.05},
            "scale": {"m1": {"uniform": [0.9, 1.1]}},
        },
    }  # fmt: skip
    out = tmp_path / "sweep"
    rows = run_sweep(
        parse_config(config, folders["dipc"]), out, workers=1, progress=False,
        generated=folders["dipc"],
    )  # fmt: skip
    kernels = json.loads((out / "sweep.json").read_text())["kernels"]
    assert [k["engine"] for k in kernels.values()] == ["compiled"]
    assert len({row["cart.Fc"] for row in rows}) == len({row["scale.m1"] for row in rows}) == 3
    for row in rows:
        again = simulate(
            "dipc_joints_lqr", friction, [0.0, row["x0.theta1"], -0.05, 0.0, 0.0, 0.0], 2.0,
            parameter_scales={"m1": row["scale.m1"]},
            friction_params={"cart": {"Fc": row["cart.Fc"], "Fv": 0.0}, "joint1": JOINTS,
                             "joint2": JOINTS},
            generated=folders["dipc"], engine="reference", rtol=RTOL, atol=1e-2 * RTOL,
            output_step=0.01,
        )  # fmt: skip
        assert row["status"] == again.status == "ok"
        for k, state in enumerate(again.state_names):
            assert row[f"final.{state}"] == pytest.approx(float(again.x[-1, k]), abs=DRIFT)
        assert all(len(mode_sequence(again.mode[:, k])) > 1 for k in range(3))  # all switch


def test_a_dipc_roa_over_two_of_its_states_gives_the_reference_engines_verdicts(
    folders, tmp_path, capsys
):
    """``sim roa`` on the DIPC over (theta1, phi), 3 x 3, friction at all three contacts (the
    DIPC example's): the grid runs in the kernel, and each cell's verdict is stabilised() of an
    independent reference-engine run from that cell; the grid holds both verdicts."""
    import sim.roa
    from sim.cli import main

    params = {"cart": CART, "joint1": JOINTS, "joint2": JOINTS}
    friction = {"cart": "classic", "joint1": "exponential", "joint2": "exponential"}
    out = tmp_path / "roa"
    argv = ["roa", "--generated", str(folders["dipc"]), "--controller", "dipc_joints_lqr",
            "--axes", "theta1,phi", "--range", "theta1=-0.3,0.3", "--range", "phi=-0.15,0.15",
            "--grid", "3,3", "--scan-end", "0.3", "--t-final", "4",
            "--friction", ",".join(f"{c}={m}" for c, m in friction.items()),
            *[a for c, p in params.items() for k, v in p.items()
              for a in ("--friction-param", f"{c}.{k}={v!r}")],
            "--workers", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    capsys.readouterr()
    doc = json.loads((out / "roa.json").read_text())
    assert doc["axes"] == ["theta1", "phi"]
    c = doc["controllers"]["dipc_joints_lqr"]
    assert "engine" not in c  # stated only when not compiled
    assert {v for row in c["stable"] for v in row} == {True, False}
    # theta1, the first axis, is the DIPC's state 1; its cart position (state 0, in metres)
    # within 2 m, by the manifest's units (sim.roa.stability_bounds)
    bounds = ((1, sim.roa.SETTLED_BOUND), (0, sim.roa.DRIFT_BOUNDS["m"]))
    from sim.sweep import plant_names

    assert sim.roa.stability_bounds(plant_names(folders["dipc"]), ("theta1", "phi")) == bounds
    for i, phi in enumerate(doc["phi0"]):
        for j, theta1 in enumerate(doc["theta10"]):
            run = simulate("dipc_joints_lqr", friction, [0.0, theta1, phi, 0.0, 0.0, 0.0], 4.0,
                           friction_params=params, generated=folders["dipc"],
                           engine="reference", output_step=0.01)  # fmt: skip
            assert c["stable"][i][j] == sim.roa.stabilised(run, 4.0, 1, bounds), (theta1, phi)
