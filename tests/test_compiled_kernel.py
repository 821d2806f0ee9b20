"""The compiled closed-loop kernel agrees with the reference Python engine.

Reference: :func:`sim.stick_slip.simulate` (or, for the frictionless error energy, the
``solve_ivp`` call it makes, with dense output) on the generated CasADi dynamics and
controller, at tight tolerances. Comparisons are made on the compiled run's uniform grid, the
reference resampled there by cubic Hermite interpolation on its own steps (slopes ``Xdot`` and
``thetadot``, which are states) with a small ``max_step``, so resampling errs far below the
tolerances checked.
"""

import functools
import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim import metrics, stick_slip
from sim.cbuild import FP_FLAGS
from sim.compiled import STIFF_BRISTLE_RATE, CompiledError, linearize, run_compiled
from sim.friction import from_name

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"
P = [0.815, 0.21, 0.305, 9.81]
X0_UP = (0.0, 0.1, 0.0, 0.0)
C_FLAGS = ["-std=c99", "-O2", *FP_FLAGS, "-Wall", "-Wextra", "-Werror"]
FRICTION_CODES = {"none": 0, "classic": 1, "exponential": 2, "lugre": 3}
METHOD_CODES = {"rk4": 0, "dopri5": 1, "dop853": 2, "rodas4": 3}
EXPLICIT = ["dopri5", "dop853"]
ADAPTIVE = [*EXPLICIT, "rodas4"]

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
pytestmark = needs_cc


@pytest.fixture(scope="module")
def dynamics():
    return ca.Function.load(str(GENERATED / "sipc_dynamics.casadi"))


@pytest.fixture(scope="module")
def cycling(tmp_path_factory):
    """An LQR with Q = diag(100, 100, 1, 1), R = 1: under friction its loop keeps a limit
    cycle of period about 3.7 s (Q = I, R = 1 falls instead)."""
    out = tmp_path_factory.mktemp("cycling") / "gen"
    cmd = [shutil.which("synth") or str(ROOT / ".venv/bin/synth")]
    cmd += ["sipc", "--degree", "1", "--q", "100,100,1,1", "--r", "1", "--name", "sipc_lqr"]
    subprocess.run([*cmd, "--out", str(out)], check=True, capture_output=True)
    return out


def reference(dynamics, folder, controller, friction, x0, t_final, **options):
    return _reference(str(folder), controller, friction, tuple(x0), t_final)


@functools.cache
def _reference(folder, controller, friction, x0, t_final):
    """The reference run, once per configuration (the tests compare several methods to it)."""
    dynamics = ca.Function.load(str(GENERATED / "sipc_dynamics.casadi"))
    law = ca.Function.load(str(Path(folder) / f"{controller}.casadi"))
    options = {"rtol": 1e-11, "atol": 1e-13, "max_step": 0.005}
    return stick_slip.simulate(
        lambda t, x, applied: np.asarray(dynamics(x, applied, P)).ravel(),
        x0,
        (0.0, t_final),
        from_name(friction),
        u=lambda t, x: float(law(x)),
        position_index=0,
        velocity_index=2,
        stop=lambda t, x: abs(x[1]) - np.pi / 2,
        **options,
    )


def resample(sol, grid):
    """``X`` and ``theta`` of a reference run at ``grid`` (cubic Hermite on its steps)."""
    t, x = sol.t, sol.x
    keep = np.flatnonzero(t[1:] > t[:-1])
    j = np.clip(np.searchsorted(t[keep], grid, side="right") - 1, 0, keep.size - 1)
    i0, i1 = keep[j], keep[j] + 1
    h = (t[i1] - t[i0])[:, None]
    s = (grid - t[i0])[:, None] / h
    y0, y1 = x[i0][:, :2], x[i1][:, :2]
    d0, d1 = x[i0][:, 2:4], x[i1][:, 2:4]
    return (
        (2 * s**3 - 3 * s**2 + 1) * y0
        + (s**3 - 2 * s**2 + s) * h * d0
        + (-2 * s**3 + 3 * s**2) * y1
        + (s**3 - s**2) * h * d1
    )


@pytest.mark.parametrize("method", ADAPTIVE)
@pytest.mark.parametrize("controller", ["sipc_lqr", "sipc_noc3"])
def test_frictionless_error_energy_matches_reference_to_1e_8(dynamics, controller, method):
    law = ca.Function.load(str(GENERATED / f"{controller}.casadi"))
    x0 = [0.0, 0.5232, 0.0, 0.0]  # Figs. 5-6
    run = run_compiled(
        controller, x0, t_final=20.0, friction="none", method=method, rtol=1e-12, atol=1e-14
    )
    assert run.method == method
    assert run.status == "ok" and run.t[-1] == pytest.approx(20.0)
    ref = solve_ivp(
        lambda t, x: np.asarray(dynamics(x, float(law(x)), P)).ravel(),
        (0.0, 20.0),
        x0,
        method="DOP853",
        rtol=1e-13,
        atol=1e-15,
        dense_output=True,
    )
    ref_x = ref.sol(run.t).T
    compiled, expected = metrics.error_energy(run.t, run.x), metrics.error_energy(run.t, ref_x)
    assert abs(compiled - expected) <= 1e-8 * expected
    assert np.abs(run.x - ref_x).max() < 1e-9


@pytest.mark.parametrize("method", ADAPTIVE)
@pytest.mark.parametrize("friction", ["lugre", "classic", "exponential", "dahl", "karnopp"])
def test_trajectories_match_reference_up_to_the_fall(dynamics, friction, method):
    """Q = I, R = 1: the viscous friction destabilises the LQR loop; it falls near 9 s."""
    x0 = [0.0, 0.2325, 0.0, 0.0]  # Figs. 3-4
    run = run_compiled(
        "sipc_lqr", x0, t_final=20.0, friction=friction, method=method, rtol=1e-11, atol=1e-13
    )
    ref = reference(dynamics, GENERATED, "sipc_lqr", friction, x0, 20.0)
    assert run.status == ref.status == "fell"
    assert run.time_of_fall == pytest.approx(ref.t[-1], rel=1e-9)
    assert np.abs(run.x_end[:4] - ref.x[-1]).max() < 1e-6
    before = run.t < ref.t[-1] - 0.5
    err = np.abs(run.x[before, :2] - resample(ref, run.t[before]))
    assert err.max() < 1e-8
    if friction in ("classic", "exponential"):  # dynamic models count velocity reversals
        assert run.n_switches == ref.n_events


@pytest.mark.parametrize("method", ADAPTIVE)
@pytest.mark.parametrize("friction", ["classic", "lugre"])
def test_limit_cycle_amplitude_and_period_match_reference(dynamics, cycling, friction, method):
    x0 = [0.0, 0.2325, 0.0, 0.0]
    run = run_compiled(
        "sipc_lqr",
        x0,
        t_final=30.0,
        friction=friction,
        method=method,
        rtol=1e-11,
        atol=1e-13,
        generated=cycling,
    )
    ref = reference(dynamics, cycling, "sipc_lqr", friction, x0, 30.0)
    assert run.status == ref.status == "ok"
    compiled = metrics.limit_cycle(run.t, run.x[:, 0], transient=12.0)
    expected = metrics.limit_cycle(run.t, resample(ref, run.t)[:, 0], transient=12.0)
    assert compiled.present and expected.present
    assert compiled.amplitude > 0.05
    assert compiled.amplitude == pytest.approx(expected.amplitude, rel=1e-6)
    assert compiled.period == pytest.approx(expected.period, rel=1e-6)


def test_rk4_converges_to_dopri5_at_fourth_order(cycling):
    """Velocity reversals are located, so even LuGre's |v| does not cost RK4 its order."""
    x0 = [0.0, 0.2325, 0.0, 0.0]
    tight = run_compiled(
        "sipc_lqr", x0, t_final=10.0, friction="lugre", rtol=1e-13, atol=1e-15, generated=cycling
    )
    errors = []
    for h in (2e-3, 1e-3):
        run = run_compiled(
            "sipc_lqr", x0, t_final=10.0, friction="lugre", method="rk4", h=h, generated=cycling
        )
        assert run.n_steps >= 10.0 / h
        errors.append(np.abs(run.x - tight.x).max())
    assert errors[0] / errors[1] > 12.0  # 2^4 = 16
    assert errors[1] < 1e-7


#: A cart at rest pushed just past Fc by a push that falls fast (thetadot0 = 5 rad/s): it
#: slips and stops again within the first step. Both engines once located that slip's end at
#: its start (v = 0 there), re-decided FORWARD at the same instant, and ended as chattering at
#: t = 0 (1 to 6 in 20 000 random starts did; finding of the session-3 review).
SLIP_FROM_REST_X0 = (0.0, -1.0594289631395175 + 1e-5, 0.0, 5.0)


@pytest.mark.parametrize("method", ["dopri5", "dop853", "rodas4"])
def test_a_slip_from_rest_that_stops_within_the_first_step_ends_there(method):
    common = dict(t_final=5.0, friction="classic", method=method)
    run = run_compiled("noc3", SLIP_FROM_REST_X0, rtol=1e-10, atol=1e-12, **common)
    # steps of at most 0.1 ms resolve the short slip even in the kernel before the fix
    fine = run_compiled("noc3", SLIP_FROM_REST_X0, h=1e-4, **common)
    assert run.status == fine.status == "ok"
    assert run.n_switches == fine.n_switches == 2  # the short slip's end, a later breakaway
    assert np.abs(run.x_end[:4] - fine.x_end[:4]).max() < 1e-6


def test_reference_engine_ends_the_same_slip_from_rest_where_the_kernel_does():
    from sim.simulate import simulate

    runs = [
        simulate("noc3", "classic", x0=SLIP_FROM_REST_X0, t_final=5.0, q=(1, 1, 1, 1), r=1,
                 engine=engine, rtol=1e-10, atol=1e-12)
        for engine in ("reference", "compiled")
    ]  # fmt: skip
    assert [r.status for r in runs] == ["ok", "ok"]
    assert np.abs(runs[0].x[-1] - runs[1].x[-1]).max() < 1e-7


def test_stuck_cart_stays_exactly_at_rest_under_sub_breakaway_force():
    """Upright pendulum, cart at X = 0.01: the LQR pushes with |u| = 0.01 N < Fc."""
    run = run_compiled("sipc_lqr", [0.01, 0.0, 0.0, 0.0], t_final=2.0, friction="classic")
    assert run.status == "ok" and run.n_switches == 0
    assert np.all(run.x[:, 0] == 0.01) and np.all(run.x[:, 2] == 0.0)
    assert np.allclose(run.F, run.u, rtol=0, atol=1e-15)  # friction balances the push


@pytest.mark.parametrize("side", [-1, 0, 1])
def test_a_push_at_the_breakaway_limit_holds_the_cart_and_one_ulp_more_slips_it(side):
    """The stick-slip transition at its boundary. Cart at rest, pendulum upright (the law
    gives u = 0 there and the pendulum exerts no force): a pulse d on the cart from t = 0 needs
    F_req = d to hold it. d one ulp below Fc: stuck; d = Fc exactly: the slip would not
    accelerate (d - Fc = 0), so the cart is held (as Modelica's friction element holds it:
    breakaway only above the limit); the generic kernel before the fix sent it into that slip,
    which ended at once, was decided the same way at the same instant, and so on: 20
    switches at t = 0, "chattering". d one ulp above Fc: it slips forward."""

    Fc = from_name("classic").breakaway_force
    d = np.nextafter(Fc, side * np.inf) if side else Fc
    run = run_compiled("lqr", (0.0, 0.0, 0.0, 0.0), t_final=0.5, friction={"cart": "classic"},
                       disturbance=(0.0, 1.0, float(d)))  # fmt: skip
    assert run.status == "ok"
    if side <= 0:
        assert run.n_switches == 0 and np.all(run.mode == 0) and np.all(run.x == 0.0)
        assert np.all(run.F[:, 0] == d)  # friction balances the push exactly
    else:  # under way (the law then brings the cart to rest again)
        assert run.mode[0, 0] == run.mode[1, 0] == 1 and run.x[1, 2] > 0.0


def test_c_program_drives_the_kernel_and_matches_python_reference(dynamics, tmp_path):
    """The embedded use case: a C program, no Python inside, against Python's reference."""
    cases = []
    for friction, method, h, t_final, theta0 in [
        ("none", "dopri5", 0.0, 5.0, 0.3),
        ("classic", "dopri5", 0.0, 5.0, 0.2325),
        ("lugre", "dopri5", 0.0, 5.0, 0.2325),
        ("lugre", "rk4", 1e-3, 5.0, 0.2325),
        ("lugre", "dop853", 0.0, 5.0, 0.2325),
        ("lugre", "rodas4", 0.0, 5.0, 0.2325),
        ("classic", "rodas4", 0.0, 5.0, 0.2325),
        ("exponential", "dopri5", 0.0, 12.0, 0.2325),  # falls near 9.2 s
    ]:
        x0 = [0.0, theta0, 0.0, 0.0]
        ref = reference(dynamics, GENERATED, "sipc_lqr", friction, x0, t_final)
        status = {"ok": 0, "fell": 1}[ref.status]
        tol = 1e-6 if method == "rk4" else 1e-7
        row = [FRICTION_CODES[friction], METHOD_CODES[method], 1e-10, 1e-12, h]
        row += [t_final, *x0, status, ref.t[-1], *ref.x[-1], tol]
        cases.append(" ".join(repr(float(v)) if isinstance(v, float) else str(v) for v in row))
    data = tmp_path / "reference.txt"
    data.write_text("# written by tests/test_compiled_kernel.py\n" + "\n".join(cases) + "\n")
    exe = tmp_path / "test_closed_loop"
    build = subprocess.run(
        [
            "cc",
            *C_FLAGS,
            f"-I{GENERATED}",
            "-o",
            str(exe),
            str(ROOT / "tests/c/test_closed_loop.c"),
            str(GENERATED / "sipc_lqr_closed_loop.c"),
            "-lm",
        ],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0 and build.stderr == "", build.stderr
    result = subprocess.run([str(exe), str(data)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"{len(cases)} cases, 0 failures" in result.stdout


@pytest.mark.parametrize("name", ["sipc_lqr", "sipc_noc3", "sipc_noc5"])
def test_kernel_is_one_self_contained_translation_unit(tmp_path, name):
    source = GENERATED / f"{name}_closed_loop.c"
    includes = [line for line in source.read_text().splitlines() if line.startswith("#include")]
    assert includes == [
        f'#include "{name}_closed_loop.h"',
        "#include <math.h>",
        "#include <stddef.h>",
        "#include <string.h>",
    ]
    header = (GENERATED / f"{name}_closed_loop.h").read_text()
    assert "#include" not in header
    obj = tmp_path / "k.o"
    flags = [*C_FLAGS, "-pedantic", f"-I{GENERATED}", "-c", str(source), "-o", str(obj)]
    build = subprocess.run(["cc", *flags], capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr


def test_bad_input_is_a_clear_error():
    x0 = [0.0, 0.1, 0.0, 0.0]
    with pytest.raises(ValueError, match="rejected"):
        run_compiled("lqr", x0, t_final=1.0, friction="lugre", parameters=(-1.0, 0.21, 0.305, 9.81))
    with pytest.raises(ValueError, match="t_final"):
        run_compiled("lqr", x0, t_final=-1.0, friction="lugre")
    with pytest.raises(ValueError, match="rejected"):
        run_compiled("lqr", x0, t_final=1.0, friction="lugre", method="rk4", h=-1e-3)
    with pytest.raises(ValueError, match="unknown method"):
        run_compiled("lqr", x0, t_final=1.0, friction="lugre", method="dop54")
    with pytest.raises(ValueError, match=r"rtol must be in \[1e-14, 0.01\]"):
        run_compiled("lqr", x0, t_final=1.0, friction="lugre", method="dop853", rtol=-1.0)
    with pytest.raises(ValueError, match="unknown contact arm; expected cart"):
        run_compiled("lqr", x0, t_final=1.0, friction={"arm": "lugre"})
    with pytest.raises(ValueError, match="x0 must have 4 entries"):
        run_compiled("lqr", [0.0, 0.1], t_final=1.0)
    with pytest.raises(ValueError, match="unknown parameter M3"):
        run_compiled("lqr", x0, t_final=1.0, parameters={"M3": 1.0})
    with pytest.raises(ValueError, match="contact cart: friction model 'classic' has no parameter"):
        run_compiled("lqr", x0, t_final=1.0, friction={"cart": ("classic", {"sigma0": 1.0})})
    with pytest.raises(ValueError, match="smoothed"):
        run_compiled("lqr", x0, t_final=1.0, friction=from_name("classic").smoothed(1e-3))
    with pytest.raises(CompiledError, match="no closed-loop kernel"):
        run_compiled("nope", x0, t_final=1.0, friction="lugre")


@pytest.mark.parametrize(
    "args, options, got",
    [
        (("none", X0_UP, 1.0), {}, "4 positional arguments, a friction model as x0"),
        ((from_name("classic"), X0_UP, 1.0), {}, "a friction model as x0"),
        ((X0_UP, 1.0), {}, "3 positional arguments"),
        ((X0_UP,), {"t_final": 1.0, "out_step": 0.01}, "the keyword out_step"),
        ((X0_UP,), {"t_final": 1.0, "plant_params": P, "friction_params": {}}, "keywords"),
        ((X0_UP,), {}, "no t_final"),
    ],
)
def test_a_call_in_the_form_of_before_issue_13_is_one_type_error_naming_the_form(args, options,
                                                                                 got):  # fmt: skip
    """The form ``run_compiled(controller, friction, x0, t_final, plant_params=...,
    friction_params=..., out_step=...)`` is gone: one TypeError that shows the form to use."""
    form = "run_compiled(kernel, x0, t_final=..., parameters={name: value}, friction={contact: "
    with pytest.raises(TypeError, match=re.escape(form)) as error:
        run_compiled("lqr", *args, **options)
    assert got in str(error.value) and "\n" not in str(error.value)


def test_missing_compiler_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("HJB_CACHE", str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(CompiledError, match="C compiler"):
        run_compiled("lqr", [0.0, 0.1, 0.0, 0.0], t_final=1.0, friction="none")


def test_fall_is_a_status_with_its_time():
    run = run_compiled("lqr", [0.0, 1.2, 0.0, 0.0], t_final=5.0, friction="none")
    assert run.status == "fell" and 0.0 < run.time_of_fall < 5.0
    assert abs(run.x_end[1]) == pytest.approx(np.pi / 2, abs=1e-9)
    assert run.t[-1] == run.time_of_fall and np.all(np.isfinite(run.x))


def test_dop853_dense_output_is_seventh_order_and_built_only_when_needed():
    """Grid output comes from the 7th-order interpolant (3 extra right-hand sides on the
    steps that need it); every-step output needs none."""
    x0 = [0.0, 0.5232, 0.0, 0.0]
    ends = run_compiled(
        "lqr", x0, t_final=5.0, friction="none", method="dop853", rtol=1e-10, output_step=0.0
    )
    assert ends.n_dense == 0
    grid = run_compiled(
        "lqr", x0, t_final=5.0, friction="none", method="dop853", rtol=1e-10, output_step=1e-3
    )
    assert grid.n_steps == ends.n_steps and 0 < grid.n_dense <= grid.n_steps
    assert grid.n_rhs == ends.n_rhs + 3 * grid.n_dense
    np.testing.assert_allclose(grid.x_end, ends.x_end, rtol=0, atol=0)
    # the interpolant against the step ends of a much tighter run, between step ends
    tight = run_compiled(
        "lqr", x0, t_final=5.0, friction="none", method="dop853", rtol=1e-13, atol=1e-15
    )
    assert np.abs(grid.x - tight.x).max() < 1e-8


def test_dop853_grid_output_is_as_accurate_as_dopri5_on_the_stiff_bristle_mode(cycling):
    """Sliding under LuGre, DOP853's steps would reach its stability bound on the bristle mode,
    where its 7th-order interpolant errs about 600x more than DOPRI5's on a 10 ms grid (1.5e-4
    against 2.3e-7 at rtol 1e-7, measured without the step cap); capped at h * rate <= 2 the
    two agree within a small factor."""
    x0 = [0.0, 0.2325, 0.0, 0.0]
    common = dict(t_final=10.0, friction="lugre", generated=cycling)
    tight = run_compiled("sipc_lqr", x0, rtol=1e-13, atol=1e-15, **common)
    errors = {}
    for method in EXPLICIT:
        run = run_compiled("sipc_lqr", x0, method=method, rtol=1e-7, atol=1e-9, **common)
        assert run.status == "ok" and run.t.size == tight.t.size
        errors[method] = np.abs(run.x - tight.x).max()
    assert errors["dop853"] <= 3.0 * errors["dopri5"]
    assert errors["dopri5"] < 1e-6


def test_rodas4_converges_at_fourth_order():
    """Frictionless, steps fixed by the step bound h (tolerances too loose to matter)."""
    x0 = [0.0, 0.2325, 0.0, 0.0]
    tight = run_compiled(
        "lqr", x0, t_final=2.0, friction="none", rtol=1e-13, atol=1e-15, output_step=0.0
    )
    errors = []
    for h in (0.02, 0.01, 0.005):
        run = run_compiled(
            "lqr",
            x0,
            t_final=2.0,
            friction="none",
            method="rodas4",
            rtol=1e-2,
            atol=1e-2,
            h=h,
            output_step=0.0,
        )
        assert run.n_steps == pytest.approx(2.0 / h, abs=1) and run.n_rejected == 0
        errors.append(np.abs(run.x_end - tight.x_end).max())
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(12.0 < r < 24.0 for r in ratios), ratios  # 2^4 = 16


@pytest.mark.parametrize("sigma0, sigma1", [(1e4, 100.0), (1e5, 316.0)])
def test_rodas4_follows_stiff_bristles_at_a_fraction_of_the_explicit_cost(sigma0, sigma1):
    """sigma0 = 1e5 N/m (typical of the LuGre literature; Table 2 has 121): the bristle rate
    sigma0 |v| / h(v) reaches ~1e5 1/s, DOPRI5's steps are set by stability (about 190 000 for
    20 s), the linearly implicit RODAS4's by accuracy."""
    x0 = [0.0, 0.2325, 0.0, 0.0]
    fp = {"sigma0": sigma0, "sigma1": sigma1}
    common = dict(friction={"cart": ("lugre", fp)}, output_step=0.01)
    ref = run_compiled("lqr", x0, t_final=10.0, rtol=1e-11, atol=1e-13, **common)
    explicit = run_compiled("lqr", x0, t_final=10.0, method="dopri5", rtol=1e-6, atol=1e-8,
                            **common)  # fmt: skip
    implicit = run_compiled("lqr", x0, t_final=10.0, method="rodas4", rtol=1e-6, atol=1e-8,
                            **common)  # fmt: skip
    assert ref.status == explicit.status == implicit.status
    # rtol 1e-6: an error relative to the state (this lqr falls, X reaches -14 m at 10 s)
    scale = np.maximum(1.0, np.abs(ref.x[:, :2]))
    assert (np.abs(implicit.x[:, :2] - ref.x[:, :2]) / scale).max() < 2e-6
    assert implicit.n_rhs * 3 < explicit.n_rhs


def test_auto_method_takes_rodas4_only_for_stiff_bristles():
    x0 = [0.0, 0.2325, 0.0, 0.0]
    table2 = run_compiled("lqr", x0, t_final=1.0, friction="lugre")
    stiff = run_compiled(
        "lqr", x0, t_final=1.0, friction={"cart": ("lugre", {"sigma0": 1e5, "sigma1": 316.0})}
    )
    classic = run_compiled("lqr", x0, t_final=1.0, friction="classic")
    assert (table2.method, stiff.method, classic.method) == ("dopri5", "rodas4", "dopri5")
    # the threshold: sigma0 * 0.5 m/s / Fc against STIFF_BRISTLE_RATE
    fc = 0.431
    below = {"sigma0": 0.99 * STIFF_BRISTLE_RATE * fc / 0.5}
    above = {"sigma0": 1.01 * STIFF_BRISTLE_RATE * fc / 0.5}
    assert (
        run_compiled("lqr", x0, t_final=0.1, friction={"cart": ("lugre", below)}).method == "dopri5"
    )
    assert (
        run_compiled("lqr", x0, t_final=0.1, friction={"cart": ("lugre", above)}).method == "rodas4"
    )


def _central_differences(f, y, scale=1e-6):
    J = np.empty((y.size, y.size))
    for j in range(y.size):
        step = scale * max(1.0, abs(y[j]))
        up, down = y.copy(), y.copy()
        up[j] += step
        down[j] -= step
        J[:, j] = (f(up) - f(down)) / (2.0 * step)
    return J


@pytest.mark.parametrize(
    "friction, mode, saturation",
    [
        ("lugre", "forward", None),
        ("lugre", "backward", None),
        ("classic", "forward", None),
        ("exponential", "backward", None),
        ("exponential", "stuck", None),
        ("none", "forward", None),
        ("lugre", "forward", 0.5),  # saturated: the law's gradient drops out
    ],
)
def test_linearize_jacobian_matches_differences_of_the_right_hand_side(friction, mode, saturation):
    """The analytic Jacobian RODAS4 uses (sympy plant Jacobians, the law's gradient term by
    term, the friction derivatives) against central differences of the same kernel's ydot."""
    y = np.array([0.1, 0.2, 0.3, -0.4, 0.002])
    opts = dict(saturation=saturation, d=0.3)
    ydot, J = linearize("noc5", friction, y, mode, **opts)
    numeric = _central_differences(lambda x: linearize("noc5", friction, x, mode, **opts)[0], y)
    assert np.abs(J - numeric).max() <= 1e-7 * max(1.0, np.abs(J).max())
    if friction != "lugre":
        assert np.all(J[4] == 0.0) and np.all(J[:, 4] == 0.0)  # z does not move
    if saturation is not None:
        assert abs(linearize("noc5", friction, y, mode, d=0.3)[0][2] - ydot[2]) > 1e-3


def test_linearize_rejects_a_mode_the_model_has_not():
    y = [0.0, 0.1, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="mode"):
        linearize("lqr", "lugre", y, "sideways")
    with pytest.raises(ValueError, match="rejected"):
        linearize("lqr", "lugre", y, "stuck")  # LuGre has no stuck mode


LU_PROGRAM = r"""
#include "sipc_lqr_closed_loop.c"
#include <stdio.h>
/* RODAS4's linear algebra on matrices that need row exchanges: residual of G x = b. */
int main(void)
{
    unsigned long seed = 12345;
    double worst = 0.0;
    for (int trial = 0; trial < 200; ++trial) {
        double A[NY][NY], G[NY][NY], b[NY], x[NY];
        int piv[NY];
        for (int i = 0; i < NY; ++i) {
            for (int j = 0; j < NY; ++j) {
                seed = seed * 6364136223846793005UL + 1442695040888963407UL;
                A[i][j] = (double)(seed >> 11) / 9007199254740992.0 - 0.5;
            }
            b[i] = x[i] = (double)(i + 1);
        }
        memcpy(G, A, sizeof G);
        if (!lu_factor(G, piv)) continue;
        lu_solve(G, piv, x);
        for (int i = 0; i < NY; ++i) {
            double r = -b[i];
            for (int j = 0; j < NY; ++j) r += A[i][j] * x[j];
            if (fabs(r) > worst) worst = fabs(r);
        }
    }
    printf("%.3e\n", worst);
    return 0;
}
"""


def test_rodas4_lu_solves_systems_that_need_row_exchanges(tmp_path):
    """lu_factor and lu_solve of the kernel (static: the test includes the .c) on random
    5 x 5 matrices, whose pivoting exchanges rows: residual at rounding level."""
    src = tmp_path / "lu.c"
    src.write_text(LU_PROGRAM)
    exe = tmp_path / "lu"
    build = subprocess.run(
        ["cc", "-std=c99", "-O2", *FP_FLAGS, f"-I{GENERATED}", "-o", str(exe), str(src), "-lm"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr
    worst = float(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout)
    assert worst < 1e-12


@pytest.mark.parametrize("method", ["dopri5", "dop853", "rodas4"])
def test_a_pulse_too_large_to_integrate_ends_as_step_too_small_at_once(method):
    """1e300 N overflows the starting-step estimate to h = 0: the kernel once accepted steps of
    no length (uncounted) for ever; a step the clock cannot resolve now ends the run."""
    common = dict(t_final=1.0, friction="none", method=method)
    run = run_compiled("lqr", X0_UP, disturbance=(0.0, 0.5, 1e300), max_steps=10**9, **common)
    assert run.status == "step_too_small" and run.t_end == 0.0
    big = run_compiled("lqr", X0_UP, disturbance=(0.0, 0.5, 1e12), **common)
    assert big.status in ("fell", "diverged") and 0.0 < big.t_end < 1e-3


def _cc(tmp_path, flags, sources, exe=None):
    out = ["-o", str(exe)] if exe else ["-c", "-o", str(tmp_path / "k.o")]
    cmd = ["cc", *C_FLAGS, "-Wconversion", f"-I{GENERATED}", *flags, *out, *map(str, sources)]
    return subprocess.run([*cmd, *(["-lm"] if exe else [])], capture_output=True, text=True)


@pytest.mark.parametrize("name", ["sipc_lqr", "sipc_noc3", "sipc_noc5"])
def test_kernels_compile_clean_under_wconversion(tmp_path, name):
    build = _cc(tmp_path, ["-pedantic"], [GENERATED / f"{name}_closed_loop.c"])
    assert build.returncode == 0 and build.stderr == "", build.stderr


SANITIZE = ["-O1", "-g", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all"]
SANITIZE += ["-fsanitize=address,undefined,float-cast-overflow"]


@pytest.fixture(scope="module")
def sanitizers(tmp_path_factory):
    """Skip unless this compiler builds and runs an ASan + UBSan program."""
    folder = tmp_path_factory.mktemp("sanitize")
    (folder / "t.c").write_text("int main(void) { return 0; }\n")
    exe = folder / "t"
    cmd = ["cc", *SANITIZE, "-o", str(exe), str(folder / "t.c")]
    if subprocess.run(cmd, capture_output=True).returncode != 0:
        pytest.skip("the C compiler has no ASan/UBSan")
    if subprocess.run([str(exe)], capture_output=True).returncode != 0:
        pytest.skip("ASan programs do not run here")
    return SANITIZE


def test_c_driver_meets_hostile_inputs_without_undefined_behaviour(tmp_path, sanitizers):
    """tests/c/test_closed_loop.c --hostile under ASan + UBSan (float-cast-overflow included:
    ``(long)floor(t_final / out_step)`` at out_step = 1e-300 was undefined), -Wconversion."""
    exe = tmp_path / "hostile"
    sources = [ROOT / "tests/c/test_closed_loop.c", GENERATED / "sipc_lqr_closed_loop.c"]
    build = _cc(tmp_path, sanitizers, sources, exe)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    result = subprocess.run([str(exe), "--hostile"], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "hostile: 0 failures" in result.stdout and result.stderr == "", result.stderr


# ------------------------------------------------------------------ the call's cached parts


def test_a_run_sets_every_field_of_compiled_run_as_its_constructor_would():
    """``_run`` builds the record without the frozen ``__init__``: the same fields, no other."""
    import dataclasses

    from sim.compiled import CompiledRun

    run = run_compiled("lqr", X0_UP, t_final=0.5, friction="lugre", output_step=0.1)
    assert set(vars(run)) == {f.name for f in dataclasses.fields(CompiledRun)}
    assert CompiledRun(**vars(run)).status == run.status == "ok" and not run.fell
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.status = "fell"


def test_a_friction_setting_is_kept_by_its_content_not_by_the_object_given():
    """The same parameter dict, changed between two calls, gives the second call its new
    values (the setting is cached by content): the method "auto" picks follows sigma0."""
    fc = from_name("lugre").Fc
    fp = {"sigma0": 0.99 * STIFF_BRISTLE_RATE * fc / 0.5}
    friction = {"cart": ("lugre", fp)}
    assert run_compiled("lqr", X0_UP, t_final=0.1, friction=friction).method == "dopri5"
    fp["sigma0"] = 1.01 * STIFF_BRISTLE_RATE * fc / 0.5
    assert run_compiled("lqr", X0_UP, t_final=0.1, friction=friction).method == "rodas4"
    fp["sigma0"] = -1.0  # and bad values are still refused, however often the key was seen
    with pytest.raises(ValueError, match="sigma0"):
        run_compiled("lqr", X0_UP, t_final=0.1, friction=friction)


@pytest.fixture
def own_generated(tmp_path, monkeypatch):
    """A folder holding sipc_lqr's kernel files and a manifest vouching for them."""
    import hashlib
    import json

    monkeypatch.setenv("HJB_CACHE", str(tmp_path / "cache"))
    folder = tmp_path / "generated"
    folder.mkdir()
    names = ("sipc_lqr_closed_loop.c", "sipc_lqr_closed_loop.h", "sipc_lqr.coefficients.json")
    for name in names:
        shutil.copy(GENERATED / name, folder / name)
    files = {n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in names}
    (folder / "manifest.json").write_text(json.dumps({"files": files}))
    return folder


@pytest.mark.parametrize("name", ["sipc_lqr_closed_loop.h", "sipc_lqr.coefficients.json"])
def test_a_kernel_file_edited_in_place_is_noticed_by_the_next_call(own_generated, name):
    """Each of the kernel's three files is stat'ed per call: an edit in place (same inode) of
    the header or the coefficients is seen, and its digest refused, as the source's is."""
    from sim.artifacts import ArtifactError

    run = run_compiled("lqr", X0_UP, t_final=0.1, generated=own_generated)
    assert run.status == "ok"
    path = own_generated / name
    with open(path, "a") as fh:  # the same file, longer
        fh.write("\n")
    with pytest.raises(ArtifactError, match=f"{name}.*sha256"):
        run_compiled("lqr", X0_UP, t_final=0.1, generated=own_generated)


def test_a_kernel_of_the_short_name_appearing_later_is_noticed(own_generated):
    """``"lqr"`` resolves to sipc_lqr_closed_loop.c while no lqr_closed_loop.c exists; one that
    appears later wins (here it has no header: the error shows it was looked at)."""
    assert run_compiled("lqr", X0_UP, t_final=0.1, generated=own_generated).status == "ok"
    shutil.copy(own_generated / "sipc_lqr_closed_loop.c", own_generated / "lqr_closed_loop.c")
    with pytest.raises(CompiledError, match="lqr_closed_loop.h is missing"):
        run_compiled("lqr", X0_UP, t_final=0.1, generated=own_generated)


def test_kernels_once_resolves_a_kernel_once_and_pickles_empty(own_generated):
    """A batch's :class:`KernelsOnce` keeps the kernel it loaded (no checks again: the batch
    runs one kernel throughout); a pickled copy, as a worker receives, starts empty and loads
    the files as they are then."""
    import pickle

    from sim.artifacts import ArtifactError
    from sim.compiled import KernelsOnce

    once = KernelsOnce()
    kernel = once("lqr", own_generated)
    assert once("lqr", str(own_generated)) is kernel
    with open(own_generated / "sipc_lqr.coefficients.json", "a") as fh:
        fh.write("\n")
    assert once("lqr", own_generated) is kernel
    copy = pickle.loads(pickle.dumps(once))
    with pytest.raises(ArtifactError, match="sha256"):
        copy("lqr", own_generated)
