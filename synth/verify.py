"""Independent checks of a synthesised controller: the HJB residual and its order of vanishing.

The residual uses the plant's own nonlinear ``f`` (sympy, lambdified), not its Taylor terms:

    ρ(x) = min_u [ ∇V(x) f(x, u) + x'Qx + u'Ru ]

For control-affine ``f = a(x) + g(x) u`` the minimiser is ``u = -1/2 R⁻¹ g(x)' ∇V(x)'``;
otherwise it is found numerically: the fixed-point iteration ``u <- -1/2 R⁻¹ f_u(x, u)' ∇V(x)'``
of the stationarity condition, from the law's ``u(x)`` (an error if it has not converged in
30 steps). If ``V`` is the Taylor polynomial of the optimal value to degree ``d + 1``,
``ρ = O(|x|^(d+2))`` (``d + 3`` for odd plants at odd ``d``), so along a ray ``x = s·dir``
the slope of ``log|ρ|`` against ``log s`` measures the order to which the series is right.
Evaluated in extended precision (mpmath, 40 digits) so that the high orders are not hidden
by rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import mpmath
import numpy as np
import sympy as sp

from synth import polynomials as poly
from synth.controller import Controller
from synth.plant import Plant

__all__ = [
    "ResidualSlope",
    "expected_order",
    "hjb_residual",
    "is_odd",
    "residual_slope",
    "summary",
]

_DIGITS = 40


def _poly_value_and_gradient(ctrl: Controller, x):
    """``V(x)`` and ``∇V(x)`` in mpmath from the stored coefficients."""
    n = ctrl.n
    value = mpmath.mpf(0)
    grad = [mpmath.mpf(0)] * n
    for k, c in ctrl.value_terms.items():
        c = np.asarray(c)
        nonzero = np.flatnonzero(c)
        for row, coef in zip(poly.exponent_rows(n, k, nonzero), c[nonzero], strict=True):
            coef = mpmath.mpf(float(coef))
            mono = mpmath.mpf(1)
            for i, e in enumerate(row):
                if e:
                    mono *= x[i] ** int(e)
            value += coef * mono
            for i, e in enumerate(row):
                if e:
                    d = coef * int(e)
                    for j, ej in enumerate(row):
                        if ej:
                            d *= x[j] ** (int(ej) - (i == j))
                    grad[i] += d
    return value, grad


@dataclass(frozen=True)
class _Residual:
    f: object
    fu: object
    affine: bool
    Q: list
    R: object
    Rinv: object


def _prepare(plant: Plant, ctrl: Controller) -> _Residual:
    f = plant.numeric_rhs(ctrl.parameters)
    xs, us = list(plant.states), list(plant.inputs)
    fu = f.jacobian(us)
    affine = all(sp.diff(e, v) == 0 for e in fu for v in us)
    mp = mpmath.mp
    lam_f = sp.lambdify([xs, us], f, modules="mpmath")
    lam_fu = sp.lambdify([xs, us], fu, modules="mpmath")
    R = mp.matrix(ctrl.R.tolist())
    return _Residual(lam_f, lam_fu, affine, ctrl.Q.tolist(), R, R**-1)


def _residual_at(prep: _Residual, ctrl: Controller, x) -> mpmath.mpf:
    n, m = ctrl.n, ctrl.m
    _, grad = _poly_value_and_gradient(ctrl, x)
    gradv = mpmath.matrix(grad)
    u = mpmath.matrix(
        [mpmath.mpf(float(v)) for v in ctrl.feedback(np.array([float(t) for t in x]))]
    )
    for _ in range(1 if prep.affine else 30):
        fu = mpmath.matrix(prep.fu(list(x), list(u)))
        u_new = -0.5 * prep.Rinv * (fu.T * gradv)
        if prep.affine:
            u = u_new
            break
        step = mpmath.norm(u_new - u)
        u = u_new
        if step < mpmath.mpf(10) ** (-_DIGITS + 5):
            break
    else:
        raise ValueError(
            f"the stationarity iteration for u did not converge at x = {[float(t) for t in x]} "
            "(30 steps): the residual there is not defined by this method"
        )
    fx = mpmath.matrix(prep.f(list(x), list(u)))
    total = sum(gradv[i] * fx[i] for i in range(n))
    total += sum(mpmath.mpf(prep.Q[i][j]) * x[i] * x[j] for i in range(n) for j in range(n))
    total += sum(u[i] * prep.R[i, j] * u[j] for i in range(m) for j in range(m))
    return total


def hjb_residual(plant: Plant, ctrl: Controller, X) -> np.ndarray:
    """``ρ(x)`` at each row of ``X (N, n)`` (computed in 40-digit arithmetic; for a plant
    given by polynomial coefficients, from them in double precision:
    :func:`synth.polynomial_albrekht.hjb_residual`)."""
    if getattr(plant, "taylor", None) is not None:
        from synth.polynomial_albrekht import hjb_residual as from_coefficients

        return from_coefficients(plant, ctrl, X)
    X = np.atleast_2d(np.asarray(X, dtype=float))
    with mpmath.workdps(_DIGITS):
        prep = _prepare(plant, ctrl)
        return np.array(
            [float(_residual_at(prep, ctrl, [mpmath.mpf(float(v)) for v in row])) for row in X]
        )


@dataclass(frozen=True)
class ResidualSlope:
    """Least-squares slope of ``log|ρ(s·dir)|`` against ``log s``."""

    slope: float
    scales: tuple
    residuals: tuple


def residual_slope(
    plant: Plant, ctrl: Controller, direction, scales=(0.1, 0.119, 0.141, 0.168, 0.2)
) -> ResidualSlope:
    """Order of vanishing of the HJB residual along the ray ``x = s · direction``."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    s = np.asarray(scales, dtype=float)
    rho = hjb_residual(plant, ctrl, s[:, None] * d[None, :])
    slope = float(np.polyfit(np.log(s), np.log(np.abs(rho)), 1)[0])
    return ResidualSlope(slope=slope, scales=tuple(s.tolist()), residuals=tuple(rho.tolist()))


# ---------------------------------------------------------------------------------------------
# `synth verify`: the verification summary of the main job, and of any plant

#: rays along which the residual order is measured (state order X, theta, Xdot, thetadot)
SIPC_DIRECTIONS = ((0.0, 1.0, 0.0, 0.0), (1.0, 0.5, -0.3, 0.2), (0.3, -1.0, 0.5, 1.0))
#: the eq. (19) residual is dominated by its (wrong) quartic term only close to the origin
EQ19_SCALES = (0.01, 0.0119, 0.0141, 0.0168, 0.02)
#: the rays' scales, and the reference's initial states x0 = s * ray for s in REFERENCE_SCALES
RESIDUAL_SCALES = (0.1, 0.119, 0.141, 0.168, 0.2)
REFERENCE_SCALES = (0.1, 0.2, 0.4)


def expected_order(degree: int, odd: bool = True) -> int:
    """Order of vanishing of the HJB residual of a degree-``degree`` Al'brekht law: ``d + 2``
    (V is right to ``d + 1``); on an odd plant (``f(-x, -u) = -f(x, u)``, as the SIPC) ``d + 3``
    at odd ``d``, and at even ``d`` the law's degree-``d`` term vanishes, so it is the degree
    ``d - 1`` law: ``d + 2``."""
    return degree + 3 if odd and degree % 2 else degree + 2


def is_odd(plant: Plant, samples: int = 4, parameters=None) -> bool:
    """``f(-x, -u) = -f(x, u)`` at the parameters (defaults updated by ``parameters``), checked
    at seeded random points (to 1e-12 relative; an odd plant's even Taylor terms vanish)."""
    rhs = plant.numeric_rhs(parameters)
    f = sp.lambdify([plant.states, plant.inputs], rhs, modules="numpy")
    rng = np.random.default_rng(0)
    for _ in range(samples):
        x, u = rng.uniform(-0.5, 0.5, plant.n), rng.uniform(-0.5, 0.5, plant.m)
        a = np.asarray(f(x, u), dtype=float).ravel()
        b = np.asarray(f(-x, -u), dtype=float).ravel()
        if not np.allclose(a, -b, rtol=1e-12, atol=1e-12 * (1 + np.abs(a).max())):
            return False
    return True


def _parse_list(text: str, cast, option: str):
    try:
        return [cast(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{option}: expected a comma-separated list, got {text!r}") from None


def _directions(plant_spec: str, n: int) -> tuple:
    """The SIPC's rays, or three seeded random unit rays (generic: not along a symmetry axis)."""
    if plant_spec == "sipc":
        return SIPC_DIRECTIONS
    rays = np.random.default_rng(n).standard_normal((3, n))
    return tuple(tuple(float(v) for v in row / np.linalg.norm(row)) for row in rays)


def _count(k: int) -> str:
    return f"{k} value" if k == 1 else f"{k} values"


def _diagonal(values) -> str:
    return ", ".join(f"{v:g}" for v in values)


def summary(
    plant_spec: str,
    q,
    r,
    degrees,
    reference: bool = True,
    horizon: float = 25.0,
    intervals: int = 40,
    parameters=None,
    scale: float = 1.0,
) -> str:
    """Markdown summary for the plant ``plant_spec`` (a name or plant file,
    :func:`synth.specs.load_plant`) at ``Q = diag(q)``, ``R = diag(r)``: residual slopes for
    each degree (and the paper's eq. (19) for the SIPC) and the IPOPT reference; ``parameters``
    ({name: value}) overrides the plant's defaults; ``scale`` multiplies every ray scale and
    reference state (for a plant whose series holds only closer to 0, as the DIPC's).

    Residual rays: :data:`SIPC_DIRECTIONS` for the SIPC, otherwise three seeded random unit
    rays; reference initial states ``x0 = s * dir`` for ``s`` in :data:`REFERENCE_SCALES`, along
    the pendulum angle for the SIPC and along the first ray otherwise.
    """
    from synth.albrekht import synthesize
    from synth.specs import load_plant

    plant = load_plant(plant_spec)
    if len(q) != plant.n:
        raise ValueError(f"--q needs {_count(plant.n)} for plant {plant_spec}, got {len(q)}")
    if len(r) != plant.m:
        raise ValueError(f"--r needs {_count(plant.m)} for plant {plant_spec}, got {len(r)}")
    sipc = plant_spec == "sipc"
    values = plant.resolve_parameters(parameters)  # unknown names: one-line PlantError
    odd = is_odd(plant, parameters=parameters)
    Q, R = np.diag(q), np.diag(r)
    top = max(degrees)
    ctrl = synthesize(plant, Q, R, top, parameters=parameters)
    directions = _directions(plant_spec, plant.n)
    if sipc:
        title, weights = "SIPC", f"R = {r[0]:g}"
        expected = (
            "expected d + 3 for this\nodd plant at odd d, d + 2 at even d, whose even term "
            "vanishes; 4 for the eq. (19)\nshortcut)."
        )
    else:
        title, weights = f"plant {plant_spec}", f"R = diag({_diagonal(r)})"
        expected = (
            "expected d + 3 for this\nodd plant at odd d, d + 2 at even d, whose even term "
            "vanishes)."
            if odd
            else "expected d + 2: V is\nright to degree d + 1)."
        )
    overrides = ", ".join(f"{k} = {v:g}" for k, v in sorted((parameters or {}).items()))
    overrides = f"; parameters {overrides}" if overrides else ""
    lines = [
        f"# Verification summary ({title})",
        "",
        f"Weights: Q = diag({_diagonal(q)}), {weights}{overrides}; cost ∫ x'Qx + u'Ru dt.",
        "",
        "## HJB residual order",
        "",
        "ρ(x) = min_u [∇V·f(x,u) + x'Qx + u'Ru] with the nonlinear plant, evaluated in 40-digit",
        f"arithmetic along rays x = s·dir; slope of log|ρ| against log s ({expected}",
        "",
    ]
    if not sipc:
        rays = "; ".join("[" + ", ".join(f"{v:.3f}" for v in d) + "]" for d in directions)
        lines += [f"Rays (x = [{', '.join(plant.state_names)}]): {rays}.", ""]
    lines += ["| controller | s range | expected | slopes along the rays |", "|---|---|---|---|"]

    def _scaled(scales):
        return tuple(scale * v for v in scales)

    rows = [
        (f"albrekht d={d}", ctrl.truncated(d), _scaled(RESIDUAL_SCALES), expected_order(d, odd))
        for d in degrees
    ]
    if sipc:
        eq19 = synthesize(plant, Q, R, 3, parameters=parameters, method="paper-eq19")
        rows.append(("paper-eq19 d=3", eq19, _scaled(EQ19_SCALES), 4))
    for label, c, scales, order in rows:
        slopes = [residual_slope(plant, c, d, scales).slope for d in directions]
        text = ", ".join(f"{s:.3f}" for s in slopes)
        lines.append(f"| {label} | {scales[0]:g}–{scales[-1]:g} | {order} | {text} |")
    if reference:
        p = [values[s] for s in plant.parameters]
        lines += _reference_lines(
            plant, ctrl, Q, R, degrees, sipc, directions, p, horizon, intervals, scale
        )
    return "\n".join(lines) + "\n"


def _reference_lines(
    plant, ctrl, Q, R, degrees, sipc, directions, p, horizon, intervals, scale
) -> list:
    from synth.emit.casadi import dynamics_function
    from synth.trajectory_optimization import optimal_cost

    f = dynamics_function(plant, "f")
    columns = sorted({1, *degrees})
    lines = [
        "",
        "## Value against a trajectory-optimisation reference",
        "",
        f"V*(x0) from Radau collocation + IPOPT on a graded mesh (T = {horizon:g} s, tail x'Px);",
        "|V_d(x0) − V*(x0)| for the Taylor value truncated at feedback degree d.",
        "",
        "| x0 | V* | " + " | ".join(f"d={d}" for d in columns) + " |",
        "|---|---|" + "---|" * len(columns),
    ]
    ray = np.array(SIPC_DIRECTIONS[0] if sipc else directions[0])
    for size in (scale * v for v in REFERENCE_SCALES):
        x0 = size * ray
        ref = optimal_cost(
            lambda x, u, f=f, p=p: f(x, u, p),
            x0,
            Q,
            R,
            horizon=horizon,
            intervals=intervals,
            terminal_weight=ctrl.P,
        )
        if not ref.success:
            raise ValueError(f"the IPOPT reference failed at x0 = {x0.tolist()}: {ref.status}")
        errs = [abs(ctrl.truncated(d).value(x0) - ref.cost) for d in columns]
        cells = " | ".join(f"{e:.2e}" for e in errs)
        label = f"θ0 = {size:g}" if sipc else f"{size:g}·dir1"
        lines.append(f"| {label} | {ref.cost:.10f} | {cells} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    """``synth verify [--plant SPEC] [--q 1,...] [--r 1,...] [--param NAME=VALUE] [--degrees 3,5,7]
    [--no-reference] [--scale 1] [--horizon 25] [--intervals 40] [--out FILE]``."""
    import argparse

    from synth.cli import add_param_option

    class Parser(argparse.ArgumentParser):
        def error(self, message):
            raise ValueError(message)

    parser = Parser(prog="synth verify", description=main.__doc__)
    parser.add_argument(
        "--plant",
        default="sipc",
        metavar="SPEC",
        help="a built-in plant name, path/to/file.py:function or package.module:function (sipc)",
    )
    parser.add_argument("--q", help="diagonal of Q, n values in the plant's state order (all 1)")
    parser.add_argument("--r", help="diagonal of R, m values (all 1)")
    add_param_option(parser)
    parser.add_argument("--degrees", default="3,5,7", help="feedback degrees to check")
    parser.add_argument("--no-reference", action="store_true", help="skip the IPOPT reference")
    parser.add_argument(
        "--scale", default="1", help="multiplies the rays' scales and the reference states (1)"
    )
    parser.add_argument("--horizon", default="25", help="IPOPT reference horizon T in s (25)")
    parser.add_argument("--intervals", default="40", help="IPOPT reference mesh intervals (40)")
    parser.add_argument("--out", help="also write the summary (markdown) to this file")
    args = parser.parse_args(argv)
    degrees = _parse_list(args.degrees, int, "--degrees")
    horizon = _parse_list(args.horizon, float, "--horizon")
    intervals = _parse_list(args.intervals, int, "--intervals")
    scale = _parse_list(args.scale, float, "--scale")
    from synth.specs import MAX_DEGREE, load_plant, parameter_assignments

    if not degrees or min(degrees) < 1 or max(degrees) > MAX_DEGREE:
        raise ValueError(f"--degrees must be integers between 1 and {MAX_DEGREE}")
    if len(horizon) != 1 or not np.isfinite(horizon[0]) or horizon[0] <= 0:
        raise ValueError(f"--horizon: expected one number > 0, got {args.horizon!r}")
    if len(scale) != 1 or not np.isfinite(scale[0]) or scale[0] <= 0:
        raise ValueError(f"--scale: expected one number > 0, got {args.scale!r}")
    if len(intervals) != 1 or intervals[0] < 2:
        raise ValueError(f"--intervals: expected one integer >= 2, got {args.intervals!r}")
    plant = load_plant(args.plant)
    q = [1.0] * plant.n if args.q is None else _parse_list(args.q, float, "--q")
    r = [1.0] * plant.m if args.r is None else _parse_list(args.r, float, "--r")
    if args.out:
        from synth.files import check_file

        check_file(args.out)  # before the (minutes of) computing
    text = summary(
        args.plant,
        q,
        r,
        sorted(set(degrees)),
        reference=not args.no_reference,
        horizon=horizon[0],
        intervals=intervals[0],
        parameters=parameter_assignments(args.param),
        scale=scale[0],
    )
    print(text, end="")
    if args.out:
        from synth.files import write_text  # nothing half-written is left behind

        write_text(args.out, text)
    return 0
