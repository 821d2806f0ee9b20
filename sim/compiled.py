"""The compiled closed-loop engine: the generated C kernel, built once and called via ctypes.

``synth generate`` writes ``generated/NAME_closed_loop.c`` for each controller ``NAME`` whose
plant the kernel accepts: the fixed C of ``synth/kernel/`` (integrators RK4, DOPRI5, DOP853,
RODAS4; events; stick-slip per contact; the friction models; output) amalgamated with the plant
part (dynamics, Jacobians, law, failure predicate, contact table). This module compiles it with
:data:`CFLAGS` into a shared library cached under ``$HJB_CACHE/compiled`` (keyed by the sha256 of
the source, header, compiler and flags, :func:`sim.cbuild.build_library`) and reads the plant's
facts and the kernel's tables (friction models, methods) from the library itself: nothing here
keeps a copy of them. Then one call runs a whole simulation in C:

    from sim.compiled import load_kernel, run_compiled
    kernel = load_kernel("noc3")
    run = run_compiled(kernel, (0, 0.3488, 0, 0), t_final=30.0, friction={"cart": "lugre"})
    run.status, run.t, run.x, run.u, run.F, run.mode, run.time_of_fall

Contract A of issue 13: the state is the plant's states, then one internal state per contact
(``z``, used by LuGre and Dahl); the inputs are ``sat(law(x)) + d(t)`` on one input; each contact
has its own friction model and parameters by name (defaults: the model's, overridden by those
the plant declares for the contact); parameters by name (defaults: the controller's design).
"""

from __future__ import annotations

import ctypes
import functools
import json
import math
import os
import struct
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.artifacts import cache_dir, generated_dir, verify_files
from sim.cbuild import FP_FLAGS, BuildError, build_library, file_stamp, settled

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
    "FrictionModel",
    "Kernel",
    "KernelsOnce",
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
#: -Wall -Wextra -Werror -Wconversion).
CFLAGS = ("-std=c99", "-O3", "-fno-math-errno", *FP_FLAGS, "-fPIC", "-shared")


def _friction_names() -> tuple[str, ...]:
    from sim.friction import MODEL_NAMES

    return MODEL_NAMES


#: Friction models the kernel runs: every model of :mod:`sim.friction` (the kernel's C table
#: has the same names; ``tests/test_compiled_kernel.py`` checks both registries agree).
FRICTION_MODELS = _friction_names()
#: Integrators by name (the codes are the kernel's: :attr:`Kernel.methods`).
METHODS = ("rk4", "dopri5", "dop853", "rodas4")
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
_N_COUNTS = 5
#: Contact modes by name (the kernel's FORWARD, BACKWARD, STUCK).
MODES = {"forward": 1, "backward": -1, "stuck": 0}
_KIND_NAMES = {0: "free", 1: "sticking", 2: "dynamic", 3: "band"}


class CompiledError(RuntimeError):
    """The kernel cannot be built or loaded (no C compiler, missing source, compile error)."""


@dataclass(frozen=True)
class FrictionModel:
    """A friction model of the kernel's table, as the library reports it.

    Attributes
    ----------
    name : as :func:`sim.friction.from_name`. code : its index in the table.
    parameters : the parameter names it reads. n_states : 0, or 1 (the bristle state z).
    kind : ``"free"`` (no force), ``"sticking"`` (stick-slip automaton), ``"dynamic"`` (z),
        ``"band"`` (Karnopp's stick band).
    """

    name: str
    code: int
    parameters: tuple[str, ...]
    n_states: int
    kind: str


class _CFriction(ctypes.Structure):
    _fields_ = [
        ("name", ctypes.c_char_p),
        ("parameters", ctypes.c_char_p),
        ("n_states", ctypes.c_int),
        ("kind", ctypes.c_int),
        *((f, ctypes.c_void_p) for f in ("force", "derivatives", "sliding", "breakaway", "rate")),
        ("valid", ctypes.c_void_p),
    ]


class _CContact(ctypes.Structure):
    _fields_ = [
        ("name", ctypes.c_char_p),
        ("velocity", ctypes.c_int),
        ("position", ctypes.c_int),
        ("parameters", ctypes.c_char_p),
    ]


@dataclass(frozen=True)
class CompiledRun:
    """Outcome of :func:`run_compiled`.

    Attributes
    ----------
    t : (N,) output times (s): the grid ``k * output_step`` up to ``t_end``, plus ``t_end``
        when the run stopped between grid times; every step end when ``output_step <= 0``.
    x : (N, n) plant states. z : (N, k) the contacts' internal states (0 for a model without
        one), or None when no contact has one.
    u : (N, m) actuator command ``sat(law(x))``. F : (N, k) contact forces. mode : (N, k)
        contact modes as :mod:`sim.stick_slip` reports them (FORWARD 1, STUCK 0, BACKWARD -1
        for static models, CONTINUOUS 2 otherwise).
    status : ``"ok"``, ``"fell"`` (the failure predicate fired), ``"diverged"``,
        ``"chattering"``, ``"max_steps"`` or ``"step_too_small"``. time_of_fall : time the
        failure predicate fired, or None.
    t_end : last time reached. x_end : (n + k,) the state there (the z last).
    n_steps, n_rejected, n_rhs, n_switches : accepted steps, rejected steps, right-hand-side
        evaluations (integration only; DOP853's dense-output stages included), mode switches
        (dynamic models: velocity reversals).
    n_dense : DOP853 steps whose 7th-order dense output was built (3 right-hand sides each).
    method : the integrator that ran. state_names, input_names, contact_names : the plant's.
    compensator : with a compensator, ``{"states", "force", "measured", "command"}`` per row
        (its states, its force, the state the controller sees, the law's command there).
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
    mode: np.ndarray | None = None
    state_names: tuple = ()
    input_names: tuple = ()
    contact_names: tuple = ()
    compensator: dict | None = None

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
        "(run `make synth`, or `synth design ... --out DIR`)"
    )


def _names(lib, symbol: str, count: int) -> tuple[str, ...]:
    if count == 0:
        return ()
    array = (ctypes.c_char_p * count).in_dll(lib, symbol)
    return tuple(v.decode() for v in array)


def _declared(text: str) -> dict[str, float]:
    """``"Fc=0.431 Fs=0.844"`` as a mapping."""
    pairs = (item.split("=", 1) for item in text.split())
    return {k: float(v) for k, v in pairs}


def _address(array: np.ndarray) -> int:
    """Address of a writable C-contiguous array's data (a third of ``array.ctypes.data``'s
    cost)."""
    return ctypes.addressof(ctypes.c_char.from_buffer(array))


_NO_PULSE = (0.0, 0.0, 0.0)
#: Friction settings a kernel keeps (:meth:`Kernel._setting`), then forgets at once.
_SETTINGS_KEPT = 256


class Kernel:
    """A loaded kernel: the plant's facts and the kernel's tables, read from the library;
    :meth:`simulate` is the C ``NAME_closed_loop_simulate``.

    Attributes
    ----------
    state_names, input_names, parameter_names, contact_names : the plant's, in its order.
    parameter_defaults : the plant's declared values. design : the controller's design values
        by name (the default plant); design_parameters : the same in parameter order.
    contact_velocity : index of each contact's velocity in x. contact_parameters : the
        friction parameters the plant declares per contact.
    friction_models : name -> :class:`FrictionModel`. friction_parameter_names : the order of
        a contact's parameter block. methods : name -> code. has_failure : the plant has a
        failure predicate.
    """

    def __init__(self, source: Path, library: Path):
        self.source = source
        self.name = source.stem
        self.library = library
        lib = self._lib = ctypes.CDLL(str(library))
        prefix = self.name
        try:
            fn = getattr(lib, f"{prefix}_simulate")
            dims = (ctypes.c_int * 11).in_dll(lib, f"{prefix}_dimensions")
        except (AttributeError, ValueError):
            raise CompiledError(
                f"{source} defines no {prefix}_simulate or {prefix}_dimensions: not a "
                "closed-loop kernel of this version (regenerate it)"
            ) from None
        self.nx, self.nu, self.n_parameters, self.nk, self.ny, failure = list(dims)[:6]
        n_friction, n_fp, n_methods, self.nc, compensated = list(dims)[6:]
        self.compensated = bool(compensated)
        self.has_failure = bool(failure)
        self.state_names = _names(lib, f"{prefix}_state_names", self.nx)
        self.input_names = _names(lib, f"{prefix}_input_names", self.nu)
        self.parameter_names = _names(lib, f"{prefix}_parameter_names", self.n_parameters)
        defaults = (ctypes.c_double * max(self.n_parameters, 1)).in_dll(
            lib, f"{prefix}_parameter_defaults"
        )
        self.parameter_defaults = dict(zip(self.parameter_names, defaults, strict=False))
        contacts = (_CContact * max(self.nk, 1)).in_dll(lib, f"{prefix}_contacts")
        contacts = list(contacts)[: self.nk]
        self.contact_names = tuple(c.name.decode() for c in contacts)
        self.contact_velocity = tuple(c.velocity for c in contacts)
        self.contact_parameters = {
            c.name.decode(): _declared(c.parameters.decode()) for c in contacts
        }
        table = (_CFriction * n_friction).in_dll(lib, f"{prefix}_friction_models")
        self.friction_models = {
            m.name.decode(): FrictionModel(
                m.name.decode(), code, tuple(m.parameters.decode().split()), m.n_states,
                _KIND_NAMES[m.kind],
            )
            for code, m in enumerate(table)
        }  # fmt: skip
        #: internal states of each model, by code
        self.n_states = tuple(m.n_states for m in table)
        self.friction_parameter_names = _names(lib, f"{prefix}_friction_parameter_names", n_fp)
        methods = _names(lib, f"{prefix}_method_names", n_methods)
        self.methods = {m: code for code, m in enumerate(methods)}
        fn.restype = ctypes.c_int
        vp, c_int, c_double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        fn.argtypes = [
            vp, vp, vp, vp, vp, c_int, c_double, vp,  # model
            c_double, c_int, c_double, c_double, c_double, c_double, c_double,  # run
            vp, vp, vp, vp, vp, c_int, vp, vp, vp, vp,  # output
        ]  # fmt: skip
        self._simulate = fn
        self._settings: dict = {}  # friction settings by key: a sweep repeats a few
        # the input array of Kernel.simulate: y0, plant (one 0 when there are none),
        # friction, pulse; the byte offsets of the last three; the models' array
        ends = [int(e) for e in np.cumsum([self.ny, max(self.n_parameters, 1), self.nk * n_fp, 3])]
        self._pad = () if self.n_parameters else (0.0,)
        self._inputs, self._pack = ctypes.c_double * ends[-1], struct.Struct(f"={ends[-1]}d").pack
        self._offsets = tuple(8 * e for e in ends[:3])
        self._codes = ctypes.c_int * max(self.nk, 1)
        lin = getattr(lib, f"{prefix}_linearize")
        lin.restype = ctypes.c_int
        lin.argtypes = [vp, vp, vp, vp, c_double, vp, c_double, c_int, vp, vp]
        self._linearize = lin
        name_of = lib[f"{prefix}_compensator_name"]
        name_of.restype, name_of.argtypes = ctypes.c_char_p, [c_int]
        #: compensators of the kernel's table, by name -> code (compensators.h)
        self.compensators = {}
        while (found := name_of(len(self.compensators))) is not None:
            self.compensators[found.decode()] = len(self.compensators)
        signals = lib[f"{prefix}_compensator_signals"]
        signals.restype, signals.argtypes = None, [vp, vp, c_int, vp, vp, vp]
        self._signals = signals
        design = json.loads(_coefficients_path(source).read_text())["parameters"]
        #: Design parameters of the controller (the default plant): by name, and in order.
        self.design = {k: float(design[k]) for k in self.parameter_names}
        self.design_parameters = tuple(self.design.values())

    def simulate(
        self, y0, plant_p, models, friction_p, disturbance, disturbance_input, saturation,
        t_final, method, rtol, atol, h, out_step, max_out, bound=1e6, compensator_p=None,
    ):  # fmt: skip
        """Raw call: arrays in, ``(status, t, y, u, F, mode, n_out, t_end, y_end, counts)``,
        the arrays views of the rows written (``min(n_out, max_out)``).

        ``friction_p``: the contacts' parameter blocks one after the other. The inputs (y0,
        plant, friction, pulse) go in one C array, the outputs (t, y, u, F, y_end, t_end) come
        back in one array of doubles and one of modes.
        """
        ny, nu, nk = self.ny, self.nu, self.nk
        values = self._pack(*y0, *plant_p, *self._pad, *friction_p, *(disturbance or _NO_PULSE))
        inputs = self._inputs.from_buffer_copy(values)
        codes = self._codes(*models)
        u_at, f_at = (1 + ny) * max_out, (1 + ny + nu) * max_out  # after t and y; after u
        rows = f_at + nk * max_out
        out = np.empty(rows + ny + 1)  # then y_end, t_end
        mode = np.empty(nk * max_out + 1, dtype=np.intc)  # then n_out
        counts = (ctypes.c_long * _N_COUNTS)()
        at, o, m = ctypes.addressof(inputs), _address(out), _address(mode)
        plant, friction, pulse = self._offsets
        status = self._simulate(
            at, at + plant, codes, at + friction, None if disturbance is None else at + pulse,
            disturbance_input, saturation,
            None if compensator_p is None else _address(compensator_p), t_final, method, rtol,
            atol, h, bound, out_step, o, o + 8 * max_out, o + 8 * u_at, o + 8 * f_at, m,
            max_out, m + 4 * nk * max_out, o + 8 * (rows + ny), o + 8 * rows, counts,
        )  # fmt: skip
        n_out = int(mode[-1])
        n = min(n_out, max_out)  # the rows written (n_out > max_out: call again with more)
        t = out[:n]
        y = out[max_out : max_out + n * ny].reshape(n, ny)
        u = out[u_at : u_at + n * nu].reshape(n, nu)
        F = out[f_at : f_at + n * nk].reshape(n, nk)
        modes = mode[: n * nk].reshape(n, nk)
        return (status, t, y, u, F, modes, n_out, float(out[rows + ny]), out[rows : rows + ny],
                counts[:])  # fmt: skip

    def compensator_signals(self, block: np.ndarray, rows: np.ndarray):
        """``(force, measured, command)`` of the compensator ``block`` on state rows (N, ny):
        the C functions of the run, evaluated on its output."""
        rows = np.ascontiguousarray(rows, dtype=float)
        n = rows.shape[0]
        force, measured = np.empty(n), np.empty((n, self.nx))
        command = np.empty((n, self.nu))
        self._signals(block.ctypes.data, rows.ctypes.data, n, force.ctypes.data,
                      measured.ctypes.data, command.ctypes.data)  # fmt: skip
        return force, measured, command

    # ------------------------------------------------------------------------- arguments

    def parameter_vector(self, parameters=None, scales=None) -> tuple[float, ...]:
        """The plant parameters in order: the design values, overridden by ``parameters``
        (a mapping by name, an object with ``as_dict``, or a sequence in order), times
        ``scales`` (by name).

        Raises
        ------
        ValueError
            An unknown name, or a sequence of the wrong length.
        """
        if parameters is None and not scales:
            return self.design_parameters
        values = dict(self.design)
        if parameters is not None:
            if hasattr(parameters, "as_dict"):
                parameters = parameters.as_dict()
            if isinstance(parameters, Mapping):
                self._check_names(parameters, self.parameter_names, "parameter")
                values.update({k: float(v) for k, v in parameters.items()})
            else:
                seq = [float(v) for v in parameters]
                if len(seq) != self.n_parameters:
                    raise ValueError(
                        f"{len(seq)} plant parameters for {self.n_parameters} "
                        f"({', '.join(self.parameter_names)})"
                    )
                values = dict(zip(self.parameter_names, seq, strict=True))
        for name, scale in dict(scales or {}).items():
            self._check_names({name: 0}, self.parameter_names, "parameter")
            values[name] *= float(scale)
        return tuple(values[k] for k in self.parameter_names)

    @staticmethod
    def _check_names(given, known, what):
        unknown = sorted(set(given) - set(known))
        if unknown:
            raise ValueError(
                f"unknown {what} {', '.join(unknown)}; expected {', '.join(known) or 'none'}"
            )

    def friction_arrays(self, friction=None) -> tuple[tuple[int, ...], tuple[tuple, ...]]:
        """``(codes, parameter blocks)`` per contact from ``friction``: None (no friction), a
        model name or :mod:`sim.friction` model (at every contact), or a mapping
        ``{contact: name | model | (name, {parameter: value})}`` (contacts left out: none).

        Raises
        ------
        ValueError
            An unknown contact or model, a parameter the model has not, or a smoothed model.
        """
        return self._setting(friction)[:2]

    def _setting(self, friction):
        """``(codes, blocks, the blocks in one sequence, the method "auto" takes, whether a
        contact has an internal state)`` of a friction setting; kept per setting given by
        names (a model instance or unhashable parameters: checked again each call)."""
        key = _hashable(friction)
        setting = None if key is None else self._settings.get(key)
        if setting is None:
            codes, blocks = self._friction_arrays(friction)
            flat = tuple(v for block in blocks for v in block)
            dynamic = any(self.n_states[c] for c in codes)
            setting = (codes, blocks, flat, auto_method(self, codes, blocks), dynamic)
            if key is not None:
                if len(self._settings) >= _SETTINGS_KEPT:  # a sweep drawing parameters
                    self._settings.clear()
                self._settings[key] = setting
        return setting

    def _friction_arrays(self, friction):
        if friction is None:
            friction = {}
        elif not isinstance(friction, Mapping):  # one model: at every contact
            if self.nk == 0 and friction != "none":
                raise ValueError(f"the plant has no contacts: no friction {friction!r}")
            friction = dict.fromkeys(self.contact_names, friction)
        self._check_names(friction, self.contact_names, "contact")
        codes, blocks = [], []
        for contact in self.contact_names:
            spec = friction.get(contact, "none")
            params = None
            if isinstance(spec, tuple):
                spec, params = spec
            model = self._model(contact, spec, params)
            codes.append(self.friction_models[_model_name(model)].code)
            blocks.append(_parameter_block(model, self.friction_parameter_names))
        return tuple(codes), tuple(blocks)

    def _model(self, contact: str, spec, params):
        import dataclasses

        from sim.friction import from_name, resolve

        if isinstance(spec, str):
            fields = {f.name for f in dataclasses.fields(from_name(spec))}
            declared = {
                k: v for k, v in self.contact_parameters.get(contact, {}).items() if k in fields
            }
            try:
                return from_name(spec, **{**declared, **dict(params or {})})
            except ValueError as exc:
                raise ValueError(f"contact {contact}: {exc}") from None
        return resolve(spec, params)


def _hashable(friction):
    """A cache key of a friction setting, or None (a model instance, unhashable parameters)."""
    if friction is None or isinstance(friction, str):
        return friction
    if not isinstance(friction, Mapping):
        return None
    items = []
    for contact, spec in friction.items():
        if isinstance(spec, tuple) and len(spec) == 2 and isinstance(spec[0], str):
            try:
                params = tuple(sorted(dict(spec[1] or {}).items()))
                hash(params)
            except TypeError:
                return None
            items.append((contact, spec[0], params))
        elif isinstance(spec, str):
            items.append((contact, spec, ()))
        else:
            return None
    return ("mapping", tuple(sorted(items)))


@functools.cache
def _class_names() -> dict[type, str]:
    from sim.friction import MODEL_NAMES, from_name

    return {type(from_name(name)): name for name in MODEL_NAMES}


def _model_name(model) -> str:
    if getattr(model, "is_smoothed", False):
        raise ValueError("the compiled engine has no smoothed (tanh) friction; use the reference")
    name = _class_names().get(type(model))
    if name is None:
        raise ValueError(f"the compiled engine has no {type(model).__name__} friction")
    return name


def _parameter_block(model, names) -> tuple[float, ...]:
    """A model's parameters in the kernel's order (0 for those it does not read)."""
    return tuple(float(getattr(model, name, 0.0)) for name in names)


def linearize(
    controller_name,
    friction,
    y,
    mode="forward",
    *,
    d: float = 0.0,
    plant_params=None,
    friction_params: dict | None = None,
    saturation: float | None = None,
    generated=None,
) -> tuple[np.ndarray, np.ndarray]:
    """The closed loop's right-hand side and Jacobian at ``y`` (plant states, then each
    contact's z).

    ``(ydot, J)`` with ``J[i, j] = d ydot_i / d y_j``, from the kernel's ``NAME_linearize`` (the
    analytic Jacobian RODAS4 uses). ``controller_name``: a name or a :class:`Kernel`.
    ``friction``: as :meth:`Kernel.friction_arrays` (with ``friction_params`` for a model given
    by name on a one-contact plant). ``mode``: ``"forward"`` or ``"backward"`` (the sign of
    ``|v|`` for the dynamic models, the slipping direction for the static ones) or ``"stuck"``
    (static models; central differences), or a sequence of those per contact; ignored without
    friction. ``d``: disturbance on the first input.

    Raises
    ------
    ValueError
        Bad input. CompiledError: no kernel or no compiler.
    """
    kernel = _kernel_of(controller_name, generated)
    if isinstance(friction, str) and friction_params:
        friction = (friction, friction_params)
    codes, fp = kernel.friction_arrays(friction)
    modes = [mode] * kernel.nk if isinstance(mode, str) else list(mode)
    for m in modes:
        if m not in MODES:
            raise ValueError(f"unknown mode {m!r}; expected {', '.join(MODES)}")
    if len(modes) != kernel.nk:
        raise ValueError(f"{len(modes)} modes for {kernel.nk} contacts")
    plant_p = np.ascontiguousarray(kernel.parameter_vector(plant_params) or (0.0,), dtype=float)
    y = np.ascontiguousarray(y, dtype=float)
    if y.shape != (kernel.ny,):
        raise ValueError(
            f"y must have {kernel.ny} entries ({', '.join(kernel.state_names)} and a z per "
            f"contact), got {y.shape}"
        )
    fp_arr = np.ascontiguousarray(fp or (0.0,), dtype=float)
    code_arr = np.ascontiguousarray(codes or (0,), dtype=np.intc)
    mode_arr = np.ascontiguousarray([MODES[m] for m in modes] or (0,), dtype=np.intc)
    ydot, J = np.empty(kernel.ny), np.empty((kernel.ny, kernel.ny))
    sat = 0.0 if saturation is None else float(saturation)
    status = kernel._linearize(
        y.ctypes.data, plant_p.ctypes.data, code_arr.ctypes.data, fp_arr.ctypes.data, sat,
        mode_arr.ctypes.data, float(d), 0, ydot.ctypes.data, J.ctypes.data,
    )  # fmt: skip
    if status == _BAD_INPUT:
        raise ValueError(f"compiled engine rejected the input (y={y.tolist()}, mode={mode})")
    if status == _NOT_FINITE:
        raise ValueError(
            f"the closed loop's right-hand side or Jacobian is not finite at y={y.tolist()}"
        )
    return ydot, J


_LOADED: dict[tuple, Kernel] = {}
#: (controller, generated, max_steps, compensator states, environment) -> (the kernel's
#: source, header and coefficients paths; their stamps; a higher-priority candidate's path
#: that may appear, or None; the kernel): a repeated load costs three stat calls (and one
#: access call for a candidate), not the path resolution and build.
_RECENT: dict[tuple, tuple[tuple[str, ...], tuple, str | None, Kernel]] = {}
#: The environment a kernel's build reads (the cache, the compiler); ``$HJB_GENERATED`` too
#: when no folder is given.
_ENVIRONMENT = ("HJB_CACHE", "CC", "PATH")


def load_kernel(
    controller: str, generated=None, max_steps: int | None = None, compensator_states=None
) -> Kernel:
    """Build (once, cached by content) and load the kernel of ``controller``.

    ``max_steps`` compiles a variant whose step budget (accepted + rejected steps per run,
    default 1e8) is that number: a run that needs more ends with status ``"max_steps"``.
    ``compensator_states`` (an int >= 0) compiles the variant that runs a compensator with that
    many states (``NAME_CLOSED_LOOP_COMPENSATED``, ``_NC``).
    A repeated call returns the loaded kernel unless the environment it was built under
    changed, one of its three files changed, or a file of a higher-priority name appeared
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
    get = os.environ.get
    where = get("HJB_GENERATED", "") if generated is None else os.fspath(generated)
    key = (controller, generated is None, where, max_steps, compensator_states,
           *map(get, _ENVIRONMENT))  # fmt: skip
    recent = _RECENT.get(key)
    if recent is not None and _unchanged(*recent[:3]):
        return recent[3]
    source = kernel_source(controller, generated)
    paths = (str(source), str(source.with_suffix(".h")), str(_coefficients_path(source)))
    candidate = None  # "lqr" found as sipc_lqr: a later lqr_closed_loop.c would win
    if source.name != f"{controller}_closed_loop.c":
        candidate = str(source.with_name(f"{controller}_closed_loop.c"))
    now = time.time_ns()
    stamps = tuple(map(file_stamp, paths))  # before the build: a change during it shows next
    kernel = _load_kernel(source, max_steps, compensator_states)
    kernel.controller, kernel.max_steps = controller, max_steps
    if all(s is None or settled(s, now) for s in stamps):  # else checked in full next time
        _RECENT[key] = (paths, stamps, candidate, kernel)
    return kernel


def _unchanged(paths, stamps, candidate) -> bool:
    """The files have their stamps (:func:`sim.cbuild.file_stamp`; taken when they existed)
    and no ``candidate`` has appeared: one stat per file, one access call for the candidate."""
    if tuple(map(file_stamp, paths)) != stamps:
        return False
    return candidate is None or not os.access(candidate, os.F_OK)


class KernelsOnce:
    """Kernels loaded once each while this object lives, for a batch of runs: a study's chunk
    in a worker process, or a whole study in this one. ``once(controller, generated,
    max_steps)`` is :func:`load_kernel`'s kernel, looked up again without its environment
    and stat checks (about half of a short run's Python cost). Pickled empty: each worker's
    copy loads its own."""

    def __init__(self):
        self._kernels: dict = {}

    def __reduce__(self):
        return (KernelsOnce, ())

    def __call__(self, controller: str, generated=None, max_steps: int | None = None) -> Kernel:
        key = (controller, None if generated is None else os.fspath(generated), max_steps)
        kernel = self._kernels.get(key)
        if kernel is None:
            kernel = self._kernels[key] = load_kernel(controller, generated, max_steps)
        return kernel


def _kernel_of(kernel, generated=None, max_steps=None, compensator_states=None) -> Kernel:
    if isinstance(kernel, Kernel):
        wanted = (compensator_states is not None, compensator_states or 0)
        if (kernel.compensated, kernel.nc) == wanted:
            return kernel
        generated, max_steps = kernel.source.parent, kernel.max_steps
        kernel = kernel.controller
    return load_kernel(kernel, generated, max_steps, compensator_states)


def _coefficients_path(source: Path) -> Path:
    """``NAME.coefficients.json`` beside ``NAME_closed_loop.c``: the design parameters."""
    return source.with_name(source.name[: -len("_closed_loop.c")] + ".coefficients.json")


def _load_kernel(source: Path, max_steps: int | None, compensator_states=None) -> Kernel:
    header = source.with_suffix(".h")
    if not header.is_file():
        raise CompiledError(f"{header} is missing")
    verify_files(source.parent, [source.name, header.name, _coefficients_path(source).name])
    flags = list(CFLAGS)
    if max_steps is not None:
        if int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps!r}")
        flags.append(f"-D{source.stem.upper()}_MAX_STEPS_DEFAULT={int(max_steps)}L")
    if compensator_states is not None:
        upper = source.stem.upper()
        flags += [f"-D{upper}_COMPENSATED=1", f"-D{upper}_NC={int(compensator_states)}"]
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


def _friction_arrays(friction, friction_params):
    """``(name, parameter values)`` of one friction model given by name (+ overrides) or as an
    instance: checks that the kernel runs it (ValueError naming why not)."""
    from sim.friction import resolve

    model = resolve(friction, friction_params)
    return _model_name(model), tuple(float(v) for v in vars(model).values() if v is not None)


def _pulse(disturbance):
    """``(start, end, amplitude)`` or None from None, ``"pulse:S:E:A"``, a
    :class:`sim.plant.Disturbance` (at most one pulse: the kernel takes one) or a triple;
    parsed and checked by :meth:`sim.plant.Disturbance.parse` and :class:`sim.plant.Pulse`."""
    if disturbance is None:
        return None
    from sim.plant import Disturbance, Pulse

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


def auto_method(kernel: Kernel, codes, blocks) -> str:
    """The integrator ``method="auto"`` runs: ``"rodas4"`` if a contact's internal state is
    stiffer than :data:`STIFF_BRISTLE_RATE` (``sigma0 * 0.5 / Fc``, the bound of the LuGre and
    Dahl relaxation rates at 0.5 m/s), else ``"dopri5"``."""
    names = kernel.friction_parameter_names
    fc, sigma0 = names.index("Fc"), names.index("sigma0")
    by_code = {m.code: m for m in kernel.friction_models.values()}
    for code, fp in zip(codes, blocks, strict=True):
        if by_code[code].n_states and fp[sigma0] * 0.5 / fp[fc] > STIFF_BRISTLE_RATE:
            return "rodas4"
    return "dopri5"


# -------------------------------------------------------------------------- compensators


@functools.cache
def _compensator_encoders() -> dict:
    """Python compensator class -> the function writing its C block (compensators.h): the
    block after its code, ``[input, measured state, parameters ...]`` (the object's ``input``
    and ``measure`` indices), and its name."""
    from sim.compensators import anc, baselines

    def anc_signal(c):
        est, ref = c.estimator, c.reference
        head = [c.input, c.measure, est.gamma, len(est.frequencies), ref.t.size]
        return "anc-signal", [*head, float(c.feed_controller), *est.frequencies,
                              *ref.t, *ref.x]  # fmt: skip

    def anc_force(c):
        est, ref = c.estimator, c.reference
        head = [c.input, c.measure, est.gamma, len(est.frequencies), ref.t.size]
        return "anc-force", [*head, *est.frequencies, *c._gain, *c._phase, *ref.t, *ref.x]

    def coulomb_ff(c):
        return "coulomb-ff", [c.input, c.measure, c.Fc, c.Fv, c.width]

    def lugre_observer(c):
        names = ("Fc", "Fs", "vs", "Fv", "sigma0", "sigma1", "dv")  # the kernel's block order
        block = [float(getattr(c.model, k, 0.0)) for k in names]
        return "lugre-observer", [c.input, c.measure, *block, 1.0 / c.model.vs]

    def dob(c):
        params = c.nominal.parameters
        params = params.as_dict() if hasattr(params, "as_dict") else dict(params)
        return "dob", [c.input, c.measure, c.gain, params]  # by name: in the kernel's order

    return {
        anc.SignalCanceller: anc_signal,
        anc.ForceCanceller: anc_force,
        baselines.CoulombViscousFeedforward: coulomb_ff,
        baselines.LuGreObserver: lugre_observer,
        baselines.DisturbanceObserver: dob,
    }


def compensator_unsupported(compensator) -> str | None:
    """Why the kernel cannot run ``compensator``, or None."""
    if type(compensator) not in _compensator_encoders():
        return f"the compiled engine has no {type(compensator).__name__} compensator"
    return None


def _compensator_block(compensator):
    """``((name, block after the code), initial states)`` of a :mod:`sim.compensators` object."""
    reason = compensator_unsupported(compensator)
    if reason is not None:
        raise ValueError(reason)
    name, rest = _compensator_encoders()[type(compensator)](compensator)
    w0 = np.asarray(compensator.initial_state(), dtype=float).reshape(-1)
    if w0.size != compensator.n_states:
        raise ValueError(
            f"compensator: {w0.size} initial states, n_states = {compensator.n_states}"
        )
    return (name, rest), w0


def _coded(kernel: Kernel, block) -> np.ndarray:
    """The block with its code, a mapping of plant parameters in the kernel's order."""
    name, rest = block
    values = [float(kernel.compensators[name])]
    for item in rest:
        if isinstance(item, Mapping):
            values += [float(item[k]) for k in kernel.parameter_names]
        else:
            values.append(float(item))
    return np.ascontiguousarray(values)


#: The one call form of :func:`run_compiled`, for the message of a call in another form.
_GENERIC_FORM = (
    "run_compiled(kernel, x0, t_final=..., parameters={name: value}, "
    "friction={contact: (model, {parameter: value})}, z0=..., output_step=..., ...)"
)


def run_compiled(kernel, x0, *extra, t_final=None, parameters=None, parameter_scales=None,
                 friction=None, z0=None, disturbance=None, disturbance_input=None,
                 saturation=None, method="auto", rtol=1e-8, atol=1e-10, h=None,
                 output_step=1e-3, bound=1e6, generated=None, max_steps=None, compensator=None,
                 **unknown) -> CompiledRun:  # fmt: skip
    """One closed-loop run in the compiled kernel.

    Parameters
    ----------
    kernel : :class:`Kernel` or a controller name (``"sipc_noc3"`` or ``"noc3"``, a kernel in
        ``generated``).
    x0 : the plant's n initial states. t_final : s, > 0 (a keyword).
    parameters : plant parameters by name (others: the controller's design values), or all
        of them in order. parameter_scales : factors by name (``{"M1": 1.2}``).
    friction : see :meth:`Kernel.friction_arrays`: per contact a model name, a
        :mod:`sim.friction` model or ``(name, {parameter: value})``.
    z0 : the contacts' initial internal states (a sequence of k, or a mapping by contact).
    disturbance : None, ``(start, end, amplitude)``, ``"pulse:S:E:A"`` or an object with one
        pulse in ``pulses``; on input ``disturbance_input`` (a name or index, default the first).
    saturation : actuator limit on every input, or None.
    method : ``"auto"`` (:func:`auto_method`), ``"dopri5"``, ``"dop853"``, ``"rodas4"``
        (adaptive, ``rtol``, ``atol``; ``h`` the largest step, default none) or ``"rk4"``
        (fixed step ``h``, default 1e-3 s).
    output_step : output grid (s); ``<= 0`` for every step.
    max_steps : step budget of the run (:func:`load_kernel`); default 1e8.
    bound : status ``"diverged"`` when ``max |y_i|`` exceeds it, at t = 0 too, or a state is
        not finite; ``inf`` for no bound but the latter.
    compensator : a :mod:`sim.compensators` object the kernel runs, or None.

    Raises
    ------
    TypeError
        A call in another form (that of before issue 13, ``run_compiled(controller, friction,
        x0, t_final, plant_params=..., friction_params=..., out_step=...)``, or t_final left
        out): one message naming the form above.
    ValueError
        Bad input (the kernel's validation or this function's).
    CompiledError
        No kernel or no compiler.
    """
    if extra or unknown or t_final is None or isinstance(x0, str) or hasattr(x0, "is_dynamic"):
        raise TypeError(_not_generic(x0, extra, unknown, t_final))
    return _run(kernel, x0, t_final, parameters, parameter_scales, friction, z0, disturbance,
                disturbance_input, saturation, method, rtol, atol, h, output_step, bound,
                generated, max_steps, compensator)  # fmt: skip


def _compiled_run(**fields) -> CompiledRun:
    """A :class:`CompiledRun` of all its fields, set at once (its frozen ``__init__`` sets
    each of the 20 through ``object.__setattr__``: a tenth of a short run's cost)."""
    run = object.__new__(CompiledRun)
    run.__dict__.update(fields)
    return run


def _not_generic(x0, extra, unknown, t_final) -> str:
    """The message of a call to :func:`run_compiled` not in its one form."""
    got = []
    if extra:
        got.append(f"{2 + len(extra)} positional arguments")
    if isinstance(x0, str) or hasattr(x0, "is_dynamic"):
        got.append("a friction model as x0")
    if unknown:
        got.append(f"the keyword{'s' * (len(unknown) > 1)} {', '.join(sorted(unknown))}")
    if t_final is None and not extra:
        got.append("no t_final")
    return f"run_compiled takes {_GENERIC_FORM}; got {', '.join(got)}"


def _initial_states(kernel: Kernel, z0) -> list[float]:
    if z0 is None:
        return [0.0] * kernel.nk
    if isinstance(z0, Mapping):
        kernel._check_names(z0, kernel.contact_names, "contact")
        return [float(z0.get(c, 0.0)) for c in kernel.contact_names]
    values = [float(v) for v in z0]
    if len(values) != kernel.nk:
        raise ValueError(f"z0 must have {kernel.nk} entries (one per contact), got {len(values)}")
    return values


def _input_index(kernel: Kernel, name) -> int:
    if name is None:
        return 0
    if isinstance(name, int) and 0 <= name < kernel.nu:
        return name
    if name in kernel.input_names:
        return kernel.input_names.index(name)
    raise ValueError(f"unknown input {name!r}; expected {', '.join(kernel.input_names)}")


def _run(kernel, x0, t_final, parameters, parameter_scales, friction, z0, disturbance,
         disturbance_input, saturation, method, rtol, atol, h, output_step, bound, generated,
         max_steps, compensator) -> CompiledRun:  # fmt: skip
    if method != "auto" and method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected auto, {', '.join(METHODS)}")
    rtol, atol = float(rtol), float(atol)
    if method != "rk4":
        check_tolerances(rtol, atol)
    bound = float(bound)
    if not bound > 0.0:
        raise ValueError(f"bound must be > 0, got {bound!r}")
    t_final = float(t_final)
    if not (math.isfinite(t_final) and t_final > 0.0):
        raise ValueError(f"t_final must be finite and > 0, got {t_final!r}")
    if compensator is None:
        block, w0 = None, ()
        if not isinstance(kernel, Kernel) or kernel.compensated:
            kernel = _kernel_of(kernel, generated, max_steps)
    else:
        block, w0 = _compensator_block(compensator)
        kernel = _kernel_of(kernel, generated, max_steps, w0.size)
        block = _coded(kernel, block)
    codes, blocks, flat, auto, dynamic = kernel._setting(friction)
    if method == "auto":
        method = auto
    code = kernel.methods.get(method)
    if code is None:
        raise CompiledError(f"the kernel {kernel.source} has no {method} (regenerate it)")
    plant_p = kernel.parameter_vector(parameters, parameter_scales)
    x0 = [float(v) for v in x0]
    if len(x0) != kernel.nx:
        raise ValueError(
            f"x0 must have {kernel.nx} entries ({', '.join(kernel.state_names)}), got {len(x0)}"
        )
    out_step = float(output_step)
    if not math.isfinite(out_step):
        raise ValueError(f"out_step must be finite, got {out_step!r}")
    h = (1e-3 if method == "rk4" else 0.0) if h is None else float(h)
    sat = 0.0 if saturation is None else float(saturation)
    if saturation is not None and not sat > 0.0:
        raise ValueError(f"saturation must be > 0, got {saturation!r}")
    if out_step > 0:
        check_output_rows(t_final, out_step, "out_step")
        max_out = int(math.floor(t_final / out_step + 1e-9)) + 3
    else:
        max_out = 1 << 16
    pulse = _pulse(disturbance)
    d_input = _input_index(kernel, disturbance_input)
    y0 = [*x0, *_initial_states(kernel, z0), *map(float, w0), *[0.0] * kernel.compensated]
    while True:
        status, t, y, u, F, mode, n_out, t_end, y_end, counts = kernel.simulate(
            y0, plant_p, codes, flat, pulse, d_input, sat, t_final, code, rtol, atol, h,
            out_step, max_out, bound, block,
        )  # fmt: skip
        if status == _BAD_INPUT:
            raise ValueError(
                f"compiled engine rejected the input (x0={x0}, plant={plant_p}, "
                f"friction={blocks}, disturbance={pulse}, t_final={t_final}, method={method}, "
                f"rtol={rtol}, atol={atol}, h={h}, out_step={out_step})"
            )
        if n_out <= max_out:
            break
        max_out = n_out + 1
    nx = kernel.nx
    z = y[:, nx : nx + kernel.nk].copy() if dynamic else None
    signals = None
    if block is not None:
        force, measured, command = kernel.compensator_signals(block, y)
        states = y[:, nx + kernel.nk : nx + kernel.nk + kernel.nc].copy()
        signals = {"states": states, "force": force, "measured": measured, "command": command}
    return _compiled_run(
        t=t.copy(),
        x=y[:, :nx].copy(),
        z=z,
        u=u.copy(),
        F=F.copy(),
        mode=mode.copy(),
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
        state_names=kernel.state_names,
        input_names=kernel.input_names,
        contact_names=kernel.contact_names,
        compensator=signals,
    )
