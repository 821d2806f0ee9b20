"""The compiled closed-loop engine: the generated C kernel, built once and called via ctypes.

``synth generate`` writes ``generated/NAME_closed_loop.c`` for each controller ``NAME``: plant
dynamics, friction (none, classic, exponential, LuGre), controller, disturbance pulse, actuator
limit, fixed-step RK4 and adaptive Dormand-Prince 5(4) and 8(5,3), true stick-slip at step level
(methods in the header). This module compiles it with :data:`CFLAGS` into a shared library
cached under ``$HJB_CACHE/compiled`` (default ``<repo>/.cache/compiled``), keyed by the sha256
of the source, header, compiler and flags (:func:`sim.cbuild.build_library`); then one call
runs a whole simulation in C:

    from sim.compiled import run_compiled
    run = run_compiled("noc3", "lugre", (0, 0.3488, 0, 0), 30.0)
    run.status, run.t, run.x, run.u, run.F, run.time_of_fall, run.n_steps

The kernel's conventions are those of :mod:`sim.stick_slip` and :mod:`sim.plant`: the cart
feels ``sat(u) + d(t) - F``, a pulse acts for ``start <= t < end``, the static models stick
on a strict inequality and break away at ``Fc`` (classic) or ``Fs`` (exponential).
"""

from __future__ import annotations

import ctypes
import functools
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.artifacts import cache_dir, generated_dir, verify_files
from sim.cbuild import FP_FLAGS, BuildError, build_library, file_stamp
from sim.plant import PARAMETER_NAMES

__all__ = [
    "CFLAGS",
    "FRICTION_MODELS",
    "MAX_OUTPUT_ROWS",
    "RTOL_RANGE",
    "ATOL_RANGE",
    "METHODS",
    "MODES",
    "STATUSES",
    "STIFF_BRISTLE_RATE",
    "CompiledError",
    "CompiledRun",
    "Kernel",
    "auto_method",
    "check_output_rows",
    "check_tolerances",
    "kernel_source",
    "linearize",
    "load_kernel",
    "run_compiled",
]

#: Flags of the cached build (-O3: ~6% faster than -O2; -fno-math-errno: libm calls need not
#: set errno, so the compiler may schedule them freely, a few % faster, values unchanged;
#: FP_FLAGS: no fused multiply-add, the same bits on any CPU; the kernel also compiles with
#: -Wall -Wextra -Werror).
CFLAGS = ("-std=c99", "-O3", "-fno-math-errno", *FP_FLAGS, "-fPIC", "-shared")
#: friction_model codes of the kernel.
FRICTION_MODELS = {"none": 0, "classic": 1, "exponential": 2, "lugre": 3}
#: method codes of the kernel.
METHODS = {"rk4": 0, "dopri5": 1, "dop853": 2, "rodas4": 3}
#: Largest output grid of one run (the kernel counts rows in an int; 1e8 rows of t, y, u and
#: F are 6.4 GB).
MAX_OUTPUT_ROWS = 100_000_000
#: Status codes of the kernel.
STATUSES = {
    0: "ok",
    1: "fell",
    2: "diverged",
    3: "chattering",
    4: "max_steps",
    5: "step_too_small",
}
_BAD_INPUT = -1
_NOT_FINITE = -2
#: Accepted solver tolerances, both engines (the kernel's RTOL_MIN..ATOL_MAX): looser than
#: 1e-2 a run's outcome changes (LuGre from the paper's x0: the fall moves by 0.16 s at
#: atol 0.1, and atol 1e300 gives a false "diverged"); tighter ones are below rounding.
RTOL_RANGE = (1e-14, 1e-2)
ATOL_RANGE = (1e-16, 1e-2)
_NY = 5
_N_COUNTS = 5
_FP_NAMES = ("Fc", "Fs", "vs", "Fv", "sigma0", "sigma1")
_DP = ctypes.POINTER(ctypes.c_double)
_IP = ctypes.POINTER(ctypes.c_int)
_LP = ctypes.POINTER(ctypes.c_long)


class CompiledError(RuntimeError):
    """The kernel cannot be built or loaded (no C compiler, missing source, compile error)."""


@dataclass(frozen=True)
class CompiledRun:
    """Outcome of :func:`run_compiled`.

    Attributes
    ----------
    t : (N,) output times (s): the grid ``k * out_step`` up to ``t_end``, plus ``t_end``
        when the run stopped between grid times; every step end when ``out_step <= 0``.
    x : (N, 4) state ``[X, theta, Xdot, thetadot]``. z : (N,) LuGre bristle state, or None.
    u : (N,) actuator force ``sat(u(x))`` (N). F : (N,) friction force (N).
    status : ``"ok"``, ``"fell"``, ``"diverged"``, ``"chattering"``, ``"max_steps"`` or
        ``"step_too_small"``. time_of_fall : time ``|theta|`` reached ``pi/2``, or None.
    t_end : last time reached. x_end : (5,) state there (``z`` last).
    n_steps, n_rejected, n_rhs, n_switches : accepted steps, rejected steps, right-hand-side
        evaluations (integration only; DOP853's dense-output stages included), stick-slip mode
        switches (LuGre: velocity reversals).
    n_dense : DOP853 steps whose 7th-order dense output was built (3 right-hand sides each).
    method : the integrator that ran (``"rk4"``, ``"dopri5"``, ``"dop853"`` or ``"rodas4"``).
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray | None
    u: np.ndarray
    F: np.ndarray
    status: str
    time_of_fall: float | None
    t_end: float
    x_end: np.ndarray
    n_steps: int
    n_rejected: int
    n_rhs: int
    n_switches: int
    n_dense: int = 0
    method: str = "dopri5"

    @property
    def fell(self) -> bool:
        return self.status == "fell"


def _cache_dir() -> Path:
    """Folder of the cached kernels: ``cache_dir()/compiled``."""
    return cache_dir() / "compiled"


def kernel_source(controller: str, generated=None) -> Path:
    """Path of ``NAME_closed_loop.c`` for ``controller`` (``"noc3"`` means ``sipc_noc3``)."""
    folder = generated_dir(generated)
    for name in (controller, f"sipc_{controller}"):
        path = folder / f"{name}_closed_loop.c"
        if path.is_file():
            return path
    raise CompiledError(
        f"no closed-loop kernel for controller {controller!r} in {folder} "
        "(run `make synth`, or `synth sipc ... --out DIR`)"
    )


class Kernel:
    """A loaded kernel: :meth:`simulate` is the C ``NAME_closed_loop_simulate``."""

    def __init__(self, source: Path, library: Path):
        self.source = source
        self.name = source.stem
        self.library = library
        self._lib = ctypes.CDLL(str(library))
        try:
            fn = getattr(self._lib, f"{self.name}_simulate")
        except AttributeError:
            raise CompiledError(
                f"{source} defines no {self.name}_simulate: not a closed-loop kernel"
            ) from None
        fn.restype = ctypes.c_int
        vp, c_int, c_double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        fn.argtypes = [
            vp, vp, c_int, vp, vp, c_double,  # model
            c_double, c_int, c_double, c_double, c_double, c_double, c_double,  # run
            vp, vp, vp, vp, c_int, vp, vp, vp, ctypes.POINTER(ctypes.c_long),  # output
        ]  # fmt: skip
        self._simulate = fn
        header = source.with_suffix(".h").read_text()
        self._linearize = None
        if f"int {self.name}_linearize(" in header:  # kernels of this session on
            lin = getattr(self._lib, f"{self.name}_linearize")
            lin.restype = ctypes.c_int
            lin.argtypes = [
                _DP, _DP, ctypes.c_int, _DP, ctypes.c_double, ctypes.c_int, ctypes.c_double,
                _DP, _DP,
            ]  # fmt: skip
            self._linearize = lin
        #: Methods this kernel has (kernels emitted before DOP853 lack it).
        self.methods = tuple(
            m for m in METHODS if f"#define {self.name.upper()}_{m.upper()} " in header
        )
        params = json.loads(_coefficients_path(source).read_text())["parameters"]
        #: Design parameters of the controller: the default plant.
        self.design_parameters = tuple(float(params[k]) for k in PARAMETER_NAMES)

    def simulate(
        self, y0, plant_p, friction_model, friction_p, disturbance, saturation, t_final,
        method, rtol, atol, h, out_step, max_out, bound=1e6,
    ):  # fmt: skip
        """Raw call: arrays in, ``(status, t, y, u, F, n_out, t_end, y_end, counts)`` out.

        One input block (y0, plant, friction, pulse) and one output block (t, y, u, F, y_end,
        t_end): two allocations and two address lookups a call.
        """
        n_fp = len(friction_p)
        inputs = np.empty(_NY + 4 + n_fp + 3)
        inputs[:_NY] = y0
        inputs[_NY : _NY + 4] = plant_p
        inputs[_NY + 4 : _NY + 4 + n_fp] = friction_p
        if disturbance is not None:
            inputs[_NY + 4 + n_fp :] = disturbance
        rows = (_NY + 3) * max_out  # t, y, u, F
        out = np.empty(rows + _NY + 1)  # then y_end, t_end
        counts = (ctypes.c_long * _N_COUNTS)()
        n_out = ctypes.c_int(0)
        at, o = inputs.ctypes.data, out.ctypes.data
        status = self._simulate(
            at, at + 8 * _NY, int(friction_model), at + 8 * (_NY + 4),
            None if disturbance is None else at + 8 * (_NY + 4 + n_fp), float(saturation),
            float(t_final), int(method), float(rtol), float(atol), float(h), float(bound),
            float(out_step), o, o + 8 * max_out, o + 8 * (_NY + 1) * max_out,
            o + 8 * (_NY + 2) * max_out, int(max_out), ctypes.byref(n_out), o + 8 * (rows + _NY),
            o + 8 * rows, counts,
        )  # fmt: skip
        t = out[:max_out]
        y = out[max_out : (_NY + 1) * max_out].reshape(max_out, _NY)
        u = out[(_NY + 1) * max_out : (_NY + 2) * max_out]
        F = out[(_NY + 2) * max_out : rows]
        y_end = out[rows : rows + _NY]
        return status, t, y, u, F, n_out.value, float(out[rows + _NY]), y_end, list(counts)


#: Contact modes of :func:`linearize` (the kernel's FORWARD, BACKWARD, STUCK).
MODES = {"forward": 1, "backward": -1, "stuck": 0}


def linearize(
    controller_name: str,
    friction,
    y,
    mode: str = "forward",
    *,
    d: float = 0.0,
    plant_params=None,
    friction_params: dict | None = None,
    saturation: float | None = None,
    generated=None,
) -> tuple[np.ndarray, np.ndarray]:
    """The closed loop's right-hand side and Jacobian at ``y = [X, theta, Xdot, thetadot, z]``.

    ``(ydot, J)`` with ``J[i, j] = d ydot_i / d y_j`` (5 x 5), from the kernel's
    ``NAME_linearize`` (the analytic Jacobian RODAS4 uses). ``mode``: ``"forward"`` or
    ``"backward"`` (the sign of ``|v|`` for LuGre, the slipping direction for the static
    models) or ``"stuck"`` (static models; central differences); ignored without friction.
    ``d``: disturbance force (N). Other arguments as for :func:`run_compiled`.

    Raises
    ------
    ValueError
        Bad input. CompiledError: no kernel, no compiler, or a kernel without linearize.
    """
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected {', '.join(MODES)}")
    kernel = load_kernel(controller_name, generated)
    if kernel._linearize is None:
        raise CompiledError(f"the kernel {kernel.source} has no linearize (regenerate it)")
    code, fp = _friction_arrays(friction, friction_params)
    plant_p = _plant_array(kernel, plant_params)
    y = np.ascontiguousarray(y, dtype=float)
    if y.shape != (_NY,):
        raise ValueError(f"y must have {_NY} entries (X, theta, Xdot, thetadot, z), got {y.shape}")
    fp_arr = np.ascontiguousarray(fp, dtype=float)
    p_arr = np.ascontiguousarray(plant_p, dtype=float)
    ydot, J = np.empty(_NY), np.empty((_NY, _NY))
    sat = 0.0 if saturation is None else float(saturation)
    status = kernel._linearize(
        y.ctypes.data_as(_DP), p_arr.ctypes.data_as(_DP), code, fp_arr.ctypes.data_as(_DP), sat,
        MODES[mode], float(d), ydot.ctypes.data_as(_DP), J.ctypes.data_as(_DP),
    )  # fmt: skip
    if status == _BAD_INPUT:
        raise ValueError(f"compiled engine rejected the input (y={y.tolist()}, mode={mode})")
    if status == _NOT_FINITE:
        raise ValueError(
            f"the closed loop's right-hand side or Jacobian is not finite at y={y.tolist()}"
        )
    return ydot, J


_LOADED: dict[tuple, Kernel] = {}
#: (controller, generated, max_steps, environment) -> (the kernel's source, header and
#: coefficients paths, and a higher-priority candidate's that may appear; their stamps; the
#: kernel): a repeated load costs three or four stat calls, not the path resolution and build.
_RECENT: dict[tuple, tuple[tuple[str, ...], tuple, Kernel]] = {}
_ENVIRONMENT = ("HJB_GENERATED", "HJB_CACHE", "CC", "PATH")


def load_kernel(controller: str, generated=None, max_steps: int | None = None) -> Kernel:
    """Build (once, cached by content) and load the kernel of ``controller``.

    ``max_steps`` compiles a variant whose step budget (accepted + rejected steps per run,
    default 1e8) is that number: a run that needs more ends with status ``"max_steps"``.
    A repeated call returns the loaded kernel unless a candidate source or header changed
    (checked by stat).

    The kernel's source, header and coefficients file are checked against the sha256 in their
    folder's ``manifest.json`` before anything is compiled or loaded.

    Raises
    ------
    CompiledError
        No kernel source, no C compiler, or compilation failed.
    sim.artifacts.ArtifactError
        No manifest, or a kernel file it does not list or whose digest differs (edited,
        damaged, emptied): one line naming the file, never a fallback.
    """
    key = (controller, None if generated is None else os.fspath(generated), max_steps)
    key += tuple(os.environ.get(name) for name in _ENVIRONMENT)
    recent = _RECENT.get(key)
    if recent is not None and tuple(map(file_stamp, recent[0])) == recent[1]:
        return recent[2]
    source = kernel_source(controller, generated)
    paths = (str(source), str(source.with_suffix(".h")), str(_coefficients_path(source)))
    if source.name != f"{controller}_closed_loop.c":  # "lqr" found as sipc_lqr: a later
        paths += (str(source.with_name(f"{controller}_closed_loop.c")),)  # lqr_... would win
    stamps = tuple(map(file_stamp, paths))  # before the build: a change during it shows next
    kernel = _load_kernel(source, max_steps)
    _RECENT[key] = (paths, stamps, kernel)
    return kernel


def _coefficients_path(source: Path) -> Path:
    """``NAME.coefficients.json`` beside ``NAME_closed_loop.c``: the design parameters."""
    return source.with_name(source.name[: -len("_closed_loop.c")] + ".coefficients.json")


def _load_kernel(source: Path, max_steps: int | None) -> Kernel:
    header = source.with_suffix(".h")
    if not header.is_file():
        raise CompiledError(f"{header} is missing")
    verify_files(source.parent, [source.name, header.name, _coefficients_path(source).name])
    flags = list(CFLAGS)
    if max_steps is not None:
        if int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps!r}")
        flags.append(f"-D{source.stem.upper()}_MAX_STEPS_DEFAULT={int(max_steps)}L")
    try:
        library = build_library([source], source.stem, _cache_dir(), flags)
    except BuildError as exc:
        raise CompiledError(str(exc)) from None
    key = (library, file_stamp(_coefficients_path(source)))  # the design comes from the latter
    kernel = _LOADED.get(key)
    if kernel is None:
        kernel = _LOADED[key] = Kernel(source, library)
    return kernel


def check_output_rows(t_final: float, step: float, name: str) -> None:
    """ValueError if a grid of ``step`` over ``t_final`` has more than :data:`MAX_OUTPUT_ROWS`
    rows (``name``: the option, for the message)."""
    if t_final / step > MAX_OUTPUT_ROWS:
        raise ValueError(
            f"{name} {step:g} s gives more than {MAX_OUTPUT_ROWS:.0e} output rows over "
            f"t_final = {t_final:g} s"
        )


def check_tolerances(rtol: float, atol: float, prefix: str = "") -> None:
    """ValueError unless ``rtol`` and ``atol`` lie in :data:`RTOL_RANGE` and
    :data:`ATOL_RANGE` (``prefix`` names them in the message, e.g. ``"solver."``)."""
    for name, value, (low, high) in (("rtol", rtol, RTOL_RANGE), ("atol", atol, ATOL_RANGE)):
        if not low <= value <= high:
            raise ValueError(
                f"{prefix}{name} must be in [{low:g}, {high:g}] (the sane range), got {value!r}"
            )


def _plant_array(kernel: Kernel, plant_params) -> tuple[float, ...]:
    """``(M1, M2, l, g)`` from a tuple, a mapping, an object with ``as_dict``, or the design."""
    if plant_params is None:
        return kernel.design_parameters
    if isinstance(plant_params, dict) or hasattr(plant_params, "as_dict"):
        mapping = plant_params.as_dict() if hasattr(plant_params, "as_dict") else plant_params
        return tuple(float(mapping[k]) for k in PARAMETER_NAMES)
    return tuple(float(v) for v in plant_params)


def _friction_arrays(friction, friction_params):
    """``(code, fp)`` of a friction model given by name (+ overrides) or as an instance."""
    if isinstance(friction, str):
        try:
            key = tuple(sorted((friction_params or {}).items()))
            hash(key)
        except TypeError:  # unhashable overrides: resolved (and rejected) below, unmemoised
            pass
        else:
            return _named_friction_arrays(friction, key)
    return _model_arrays(friction, friction_params)


@functools.lru_cache(maxsize=64)
def _named_friction_arrays(name: str, params: tuple) -> tuple[int, tuple[float, ...]]:
    """:func:`_model_arrays` of a model given by name, memoised (a sweep repeats a few)."""
    return _model_arrays(name, dict(params))


def _model_arrays(friction, friction_params) -> tuple[int, tuple[float, ...]]:
    from sim.friction import Classic, Exponential, LuGre, NoFriction, resolve

    model = resolve(friction, friction_params)
    codes = {NoFriction: "none", Classic: "classic", Exponential: "exponential", LuGre: "lugre"}
    kind = codes.get(type(model))
    if kind is None:
        raise ValueError(
            f"the compiled engine has no {type(model).__name__} friction "
            f"(it has: {', '.join(FRICTION_MODELS)})"
        )
    if getattr(model, "is_smoothed", False):
        raise ValueError("the compiled engine has no smoothed (tanh) friction; use the reference")
    return FRICTION_MODELS[kind], tuple(float(getattr(model, name, 0.0)) for name in _FP_NAMES)


def _pulse(disturbance):
    """``(start, end, amplitude)`` or None from None, ``"pulse:S:E:A"``, a
    :class:`sim.plant.Disturbance` (at most one pulse: the kernel takes one) or a triple;
    parsed and checked by :meth:`sim.plant.Disturbance.parse` and :class:`sim.plant.Pulse`."""
    from sim.plant import Disturbance, Pulse

    if disturbance is None:
        return None
    if isinstance(disturbance, str):
        disturbance = Disturbance.parse(disturbance)
    if hasattr(disturbance, "pulses"):
        if not disturbance.pulses:
            return None
        if len(disturbance.pulses) > 1:
            raise ValueError("the compiled engine takes one disturbance pulse")
        pulse = disturbance.pulses[0]
    else:
        values = tuple(float(v) for v in disturbance)
        if len(values) != 3:
            raise ValueError(f"disturbance: need (start, end, amplitude), got {values}")
        pulse = Pulse(*values)
    return float(pulse.start), float(pulse.end), float(pulse.amplitude)


#: Bristle relaxation rate (1/s) above which ``method="auto"`` takes RODAS4: the rate
#: ``sigma0 |v| / h(v)`` at 0.5 m/s, with ``h(v) >= Fc``, bounds DOPRI5's step by stability
#: near 3.3 / rate. Measured crossover (20 s LQR + LuGre runs, docs/benchmarks.md): sigma0 about
#: 3e3 N/m at rtol 1e-6 and 1e4 N/m at 1e-8 (rates 3.5e3 and 1.2e4 1/s at Fc = 0.431 N).
STIFF_BRISTLE_RATE = 1e4


def auto_method(friction_code: int, fp) -> str:
    """The integrator ``method="auto"`` runs: ``"rodas4"`` for LuGre bristles stiffer than
    :data:`STIFF_BRISTLE_RATE` (``sigma0 * 0.5 / Fc``), else ``"dopri5"``."""
    if friction_code != FRICTION_MODELS["lugre"]:
        return "dopri5"
    fc, sigma0 = fp[_FP_NAMES.index("Fc")], fp[_FP_NAMES.index("sigma0")]
    return "rodas4" if sigma0 * 0.5 / fc > STIFF_BRISTLE_RATE else "dopri5"


def run_compiled(
    controller_name: str,
    friction,
    x0,
    t_final: float,
    *,
    plant_params=None,
    friction_params: dict | None = None,
    disturbance=None,
    saturation: float | None = None,
    method: str = "auto",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    h: float | None = None,
    out_step: float = 1e-3,
    z0: float = 0.0,
    generated=None,
    max_steps: int | None = None,
    bound: float = 1e6,
) -> CompiledRun:
    """One closed-loop run in the compiled kernel.

    Parameters
    ----------
    controller_name : ``"sipc_noc3"`` or ``"noc3"`` (a kernel in ``generated``).
    friction : ``"none"``, ``"classic"``, ``"exponential"``, ``"lugre"``, or a model of
        :mod:`sim.friction` of those kinds (not smoothed).
    x0 : ``[X, theta, Xdot, thetadot]``. t_final : s, > 0.
    plant_params : ``(M1, M2, l, g)`` or a mapping; default the controller's design values.
    friction_params : overrides of the Table 2 defaults, for a model given by name.
    disturbance : None, ``(start, end, amplitude)``, ``"pulse:S:E:A"`` or an object with one
        pulse in ``pulses``.
    saturation : actuator limit (N), or None.
    method : ``"auto"`` (default: :func:`auto_method`, DOPRI5 unless the LuGre bristles are
        stiff, then RODAS4), ``"dopri5"``, ``"dop853"`` or ``"rodas4"`` (adaptive, ``rtol``,
        ``atol``; ``h`` the largest step, default none) or ``"rk4"`` (fixed step ``h``,
        default 1e-3 s). On a 10 ms output grid DOPRI5 is about as fast as DOP853 at 1e-8
        (docs/benchmarks.md, "Compiled closed loop"); RODAS4 (linearly implicit) is for stiff
        LuGre parameters (large ``sigma0``), where the explicit methods' steps are bounded by
        stability. The run records the method it used. Kernels emitted before a method existed
        lack it (a CompiledError).
    out_step : output grid (s); ``<= 0`` for every step.
    z0 : initial LuGre bristle state.
    max_steps : step budget of the run (:func:`load_kernel`); default 1e8.
    bound : status ``"diverged"`` when ``max |x_i|`` (z included) exceeds it, at t = 0 too,
        or a state is not finite; ``inf`` for no bound but the latter.

    Raises
    ------
    ValueError
        Bad input (the kernel's validation or this function's).
    CompiledError
        No kernel or no compiler.
    """
    if method != "auto" and method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected auto, {', '.join(METHODS)}")
    if method != "rk4":
        check_tolerances(rtol, atol)
    bound = float(bound)
    if not bound > 0.0:
        raise ValueError(f"bound must be > 0, got {bound!r}")
    code, fp = _friction_arrays(friction, friction_params)
    if method == "auto":
        method = auto_method(code, fp)
    kernel = load_kernel(controller_name, generated, max_steps)
    if method not in kernel.methods:
        raise CompiledError(
            f"the kernel {kernel.source} has no {method} (emitted by an older synth: "
            "regenerate it, or use another method)"
        )
    plant_p = _plant_array(kernel, plant_params)
    x0 = [float(v) for v in x0]
    if len(x0) != 4:
        raise ValueError(f"x0 must have 4 entries (X, theta, Xdot, thetadot), got {len(x0)}")
    t_final = float(t_final)
    if not (math.isfinite(t_final) and t_final > 0.0):
        raise ValueError(f"t_final must be finite and > 0, got {t_final!r}")
    out_step = float(out_step)
    if not math.isfinite(out_step):
        raise ValueError(f"out_step must be finite, got {out_step!r}")
    if h is None:
        h = 1e-3 if method == "rk4" else 0.0
    sat = 0.0 if saturation is None else float(saturation)
    if saturation is not None and not sat > 0.0:
        raise ValueError(f"saturation must be > 0, got {saturation!r}")
    if out_step > 0:
        check_output_rows(t_final, out_step, "out_step")
        max_out = int(math.floor(t_final / out_step + 1e-9)) + 3
    else:
        max_out = 1 << 16
    pulse = _pulse(disturbance)
    while True:
        status, t, y, u, F, n_out, t_end, y_end, counts = kernel.simulate(
            x0 + [float(z0)], plant_p, code, fp, pulse, sat, t_final, METHODS[method],
            rtol, atol, h, out_step, max_out, bound,
        )  # fmt: skip
        if status == _BAD_INPUT:
            raise ValueError(
                f"compiled engine rejected the input (x0={x0}, plant={plant_p}, friction={fp}, "
                f"disturbance={pulse}, t_final={t_final}, method={method}, rtol={rtol}, "
                f"atol={atol}, h={h}, out_step={out_step})"
            )
        if n_out <= max_out:
            break
        max_out = n_out + 1
    n = n_out
    return CompiledRun(
        t=t[:n].copy(),
        x=y[:n, :4].copy(),
        z=y[:n, 4].copy() if code == FRICTION_MODELS["lugre"] else None,
        u=u[:n].copy(),
        F=F[:n].copy(),
        status=STATUSES.get(status, f"status {status}"),
        time_of_fall=t_end if status == 1 else None,
        t_end=t_end,
        x_end=y_end.copy(),
        n_steps=counts[0],
        n_rejected=counts[1],
        n_rhs=counts[2],
        n_switches=counts[3],
        n_dense=counts[4],
        method=method,
    )
