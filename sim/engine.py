"""Which engine runs a closed loop: the compiled C kernel or the reference Python path.

:func:`sim.simulate.simulate` takes ``engine=``:

- ``"compiled"``: the generated closed-loop kernel (:mod:`sim.compiled`, DOPRI5 with step-level
  stick-slip); a configuration it cannot run is a ``ValueError`` naming why;
- ``"reference"`` (or ``"c"`` / ``"casadi"``, which also choose how the reference path
  evaluates the generated functions): :func:`sim.stick_slip.simulate` with scipy;
- ``"auto"`` (the default): compiled when :func:`compiled_unsupported` finds nothing against it,
  else reference. The choice, and the reason for a fallback, are in
  ``result.config["solver"]``.

The kernel runs any plant ``synth`` wrote one for (``NAME_closed_loop.c``: contact forces that
enter the dynamics affinely, any number of inputs, up to 8 contacts), each contact with its own
friction model of :mod:`sim.friction` (not smoothed) and true stick-slip, continuous-time
feedback, at most one disturbance pulse and one actuator limit on every input; it does not
run sampled-data (zero-order hold) control, smoothed (tanh) friction, several pulses, or
different limits per input. A folder without a kernel, or a kernel that does not build (no
compiler, a failing ``$CC``), is one more reason: ``"auto"`` falls back to the reference
engine and says why in ``result.config["solver"]["engine_fallback"]``, ``"compiled"`` is a
``ValueError``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ENGINES",
    "compensator_unsupported",
    "compiled_fields",
    "compiled_unsupported",
    "reference_backend",
    "resolve",
]

#: Values of ``engine=``.
ENGINES = ("auto", "compiled", "reference", "c", "casadi")
#: Kernel statuses with no counterpart in the reference engine.
_FAILED = {"max_steps", "step_too_small"}


def reference_backend(engine: str) -> str:
    """How the reference path evaluates generated functions: ``"auto"``, ``"c"``, ``"casadi"``.

    Raises
    ------
    ValueError
        ``engine`` is not one of :data:`ENGINES`.
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; expected {', '.join(ENGINES)}")
    return engine if engine in ("c", "casadi") else "auto"


def compiled_unsupported(
    artifact, models, disturbance, sample_time, method, compensator=None, plant=None
) -> str | None:
    """Why the compiled kernel cannot run this configuration, or None if it can.

    Parameters
    ----------
    artifact : :class:`sim.artifacts.ControllerArtifact`. models : the friction model of each
        contact, in the plant's contact order (or one model). disturbance :
        :class:`sim.plant.Disturbance`. sample_time : ZOH period or None. method : the
        reference solver's method name, or None. compensator : a friction compensator
        (issue 5), None or one of the kernel's (:func:`compensator_unsupported`). plant : the
        :class:`sim.plant.Plant` (its actuator limits).
    """
    from sim.compiled import CompiledError, _friction_arrays, kernel_source, load_kernel

    models = list(models) if isinstance(models, list | tuple) else [models]
    if sample_time is not None:
        return "sampled-data (zero-order hold) control"
    if compensator is not None:
        reason = compensator_unsupported(compensator)
        if reason is not None:
            return reason
    if method is not None:
        return f"solver method {method!r} was requested"
    if len(disturbance.pulses) > 1:
        return "more than one disturbance pulse"
    if plant is not None and _one_limit(plant.saturation) is _PER_INPUT:
        return "different actuator limits per input (the kernel takes one)"
    for model in models:
        try:
            _friction_arrays(model, None)
        except ValueError as exc:
            return str(exc)
    try:
        kernel_source(artifact.name, artifact.folder)
    except CompiledError:
        return f"no closed-loop kernel {artifact.name}_closed_loop.c in {artifact.folder}"
    from sim.artifacts import find_compiler

    if not find_compiler():
        return "no C compiler"
    try:  # built once per source and compiler (cached); a broken $CC must not break "auto"
        load_kernel(artifact.name, artifact.folder)
    except CompiledError as exc:
        return f"the closed-loop kernel does not build ({exc})"
    return None


def compensator_unsupported(compensator) -> str | None:
    """Why the compiled kernel cannot run ``compensator`` (its C table has the compensators of
    :mod:`sim.compensators`), or None."""
    from sim.compiled import compensator_unsupported as unsupported

    return unsupported(compensator)


def resolve(engine: str, reason: str | None) -> str:
    """``"compiled"`` or ``"reference"`` for ``engine`` given :func:`compiled_unsupported`.

    Raises
    ------
    ValueError
        ``engine="compiled"`` for a configuration the kernel cannot run.
    """
    reference_backend(engine)
    if engine == "compiled":
        if reason is not None:
            raise ValueError(f"the compiled engine cannot run this configuration: {reason}")
        return "compiled"
    if engine == "auto" and reason is None:
        return "compiled"
    return "reference"


#: :func:`_one_limit`'s answer for limits that differ per input.
_PER_INPUT = object()


def _one_limit(saturation):
    """The kernel's one actuator limit on every input (a number or None) from the API's number
    or sequence, or :data:`_PER_INPUT` when the sequence's limits differ."""
    if saturation is None or isinstance(saturation, int | float | np.number):
        return saturation
    limits = {float(v) for v in saturation}
    return limits.pop() if len(limits) == 1 else _PER_INPUT


def compiled_fields(setup) -> dict:
    """Run ``setup`` (:class:`sim.simulate.Setup`) in the kernel; the result's fields.

    Per contact its model (parameters included), as the reference engine takes it; the
    output grid is ``k * output_step`` up to the last time reached, as on the reference path
    (the kernel's extra sample at the instant of a fall is dropped from the grid and kept as
    ``t_end``). The kernel's largest step is ``setup.max_step``.
    """
    from sim.compiled import run_compiled

    plant, facts = setup.plant, setup.facts
    name = setup.config["controller"]["name"]
    folder = setup.config["controller"]["folder"]
    h = setup.max_step if math.isfinite(setup.max_step) else 0.0
    dynamic = [model.n_states > 0 for model in setup.frictions]
    run = run_compiled(
        name,
        setup.x0,
        t_final=setup.t_final,
        parameters=dict(plant.parameters),
        friction=dict(zip(facts.contact_names, setup.frictions, strict=True)),
        z0=[setup.z0 if d else 0.0 for d in dynamic],
        disturbance=plant.disturbance,
        disturbance_input=plant.disturbance_input if facts.m else None,
        saturation=_one_limit(plant.saturation),
        method="auto",
        rtol=setup.rtol,
        atol=setup.atol,
        h=h,
        output_step=setup.output_step,
        generated=folder,
        bound=setup.bound,
        compensator=setup.compensator,
    )
    k = np.round(run.t / setup.output_step)
    on_grid = np.abs(run.t - k * setup.output_step) <= 1e-9 * setup.output_step
    on_grid[0] = True
    t = run.t[on_grid]
    status = "failed" if run.status in _FAILED else run.status
    if not (np.all(np.isfinite(run.x)) and np.all(np.isfinite(run.x_end))):
        status = "diverged"  # a non-finite state is never reported under another status
    failure = facts.failure or "the failure predicate"
    messages = {
        "ok": f"reached t_final = {setup.t_final:g} s",
        "fell": f"{failure} at t = {run.t_end:.6g} s",
        "diverged": f"a state left the bound {setup.bound:g} or is not finite at "
        f"t = {run.t_end:.6g} s",
        "chattering": f"stick-slip chattering at t = {run.t_end:.6g} s",
    }
    extra = run.compensator
    if extra is not None:
        extra = {k: v[on_grid] for k, v in extra.items()}
        extra["command"] = extra["command"][:, 0]
    z = None  # the reference engine's z: the dynamic contacts' columns only
    if run.z is not None and any(dynamic):
        z = run.z[on_grid][:, np.flatnonzero(dynamic)]
    return dict(
        compensator=extra,
        t=t,
        x=run.x[on_grid],
        u=run.u[on_grid],
        disturbance=plant.disturbance.values(t),
        friction=run.F[on_grid],
        mode=run.mode[on_grid].astype(int),
        z=z,
        status=status,
        message=messages.get(status, f"compiled kernel stopped: {run.status}"),
        fall_time=run.time_of_fall,
        t_end=float(run.t_end),
        event_times=np.empty(0),
        method=run.method,
        counts={
            "steps": run.n_steps,
            "rejected": run.n_rejected,
            "rhs": run.n_rhs,
            "switches": run.n_switches,
        },
    )
