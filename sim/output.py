"""Files of one simulation run: trajectory (CSV, NPZ), metrics, configuration and a plot.

Trajectory columns, named after the plant (:mod:`sim.facts`): ``t``; each state by its name
(``X``, ``theta``, ...); each input by its name (``u``; the actuator output ``sat(u(x))``);
``disturbance`` (the signal on the disturbed input); per contact ``friction_<contact>`` (its
force) and ``mode_<contact>`` (:mod:`sim.stick_slip` modes); per internal friction state
``z_<contact>`` (LuGre/Dahl bristles). A plant with one contact has ``friction``, ``mode`` and
``z`` without the suffix (the SIPC's files as before). The NPZ also holds the matrices ``x``
(N, n), ``u_matrix`` (N, m), ``friction_matrix`` (N, k) and the raw integrator rows.

:func:`write_outputs` builds everything in a temporary folder beside the destination and
renames it into place, so the destination is either the previous content or the complete new
one, never half-written. Every file carries or sits beside ``config.json`` (versions, artefact
digests, the resolved options).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.atomic import json_text, replace_folder
from sim.provenance import portable

__all__ = [
    "FILES",
    "column_names",
    "contact_columns",
    "label",
    "write_columns_csv",
    "write_outputs",
]

FILES = ("trajectory.csv", "trajectory.npz", "metrics.json", "config.json", "trajectory.png")


def column_names(result) -> dict[str, str]:
    """``{"friction": ..., "mode": ..., "z": ...}`` column-name prefixes per contact: the bare
    name for a plant with one contact, ``NAME_<contact>`` otherwise."""
    single = len(result.contact_names) == 1
    return {
        kind: {c: kind if single else f"{kind}_{c}" for c in result.contact_names}
        for kind in ("friction", "mode", "z")
    }


def _columns(result) -> dict[str, np.ndarray]:
    columns = {"t": result.t}
    columns.update({name: result.x[:, i] for i, name in enumerate(result.state_names)})
    columns.update({name: result.u[:, j] for j, name in enumerate(result.input_names)})
    columns["disturbance"] = result.disturbance
    columns.update(contact_columns(result))
    return columns


def contact_columns(result, kinds=("friction", "mode", "z")) -> dict[str, np.ndarray]:
    """The per-contact columns of ``kinds`` by their :func:`column_names`, kind by kind in
    contact order: each contact's force (``friction``) and mode, and the internal state
    (``z``) of each contact whose model has one."""
    names = column_names(result)
    columns = {}
    for kind in kinds:
        if kind == "z":
            if result.z is not None:
                internal = [c for c in result.contact_names if _has_state(result.config, c)]
                columns.update({names["z"][c]: result.z[:, j] for j, c in enumerate(internal)})
            continue
        rows = getattr(result, kind)
        columns.update({names[kind][c]: rows[:, i] for i, c in enumerate(result.contact_names)})
    return columns


def _has_state(config: dict, contact: str) -> bool:
    """Whether the contact's model carries an internal state (LuGre, Dahl)."""
    return config["friction"]["contacts"][contact]["class"] in _DYNAMIC


#: Friction model classes with an internal state (:attr:`sim.friction.LuGre.n_states`).
_DYNAMIC = ("LuGre", "Dahl")


def write_columns_csv(path: Path, columns: dict, integer_columns=("mode",)) -> None:
    """``columns`` (name -> 1-D array, equal lengths) as CSV with a header row: floats at
    ``%.17g`` (they read back bit for bit), ``integer_columns`` (and ``mode_*``) at ``%d``."""
    data = np.column_stack([np.asarray(c, dtype=float) for c in columns.values()])
    integer = set(integer_columns)
    fmt = ["%d" if name in integer or name.startswith("mode_") else "%.17g" for name in columns]
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt=fmt)


def _write_npz(path: Path, result, config: dict) -> None:
    arrays = _columns(result)
    arrays["x"] = result.x
    arrays["u_matrix"] = result.u
    arrays["friction_matrix"] = result.friction
    arrays["event_times"] = result.event_times
    if result.solution is not None:
        arrays["raw_t"] = result.solution.t
        arrays["raw_x"] = result.solution.x
        arrays["raw_mode"] = result.solution.mode
        arrays["raw_friction"] = result.solution.friction
        if result.solution.z is not None:
            arrays["raw_z"] = result.solution.z
    arrays["config_json"] = np.array(json_text(config, sort_keys=True))
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def label(name: str, unit) -> str:
    """``name (unit)``, or ``name`` for a quantity without a unit."""
    return f"{name} ({unit})" if unit else name


def _plot(path: Path, result) -> None:
    """The coordinates (or the first two states), the inputs and the contact forces, drawn
    by :func:`sim.plotting.figure` (rounded data: the same bytes on any CPU)."""
    from sim.plotting import figure

    c = result.config
    plant = c.get("plant", {})
    coordinates = plant.get("coordinates") or list(result.state_names[:2])
    units = plant.get("units", {})
    rows = len(coordinates) + 1 + (1 if result.contact_names else 0)
    with figure(path, dpi=100, figsize=(8, 2 * rows), layout="constrained") as fig:
        axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
        _draw(axes, result, c, coordinates, units)


def _draw(axes, result, c, coordinates, units) -> None:
    friction = ", ".join(f"{k}: {v['model']}" for k, v in c["friction"]["contacts"].items())
    title = (
        f"{c['controller']['name']}, friction {friction or 'none'}, x0 = {c['x0']}: {result.status}"
    )
    axes[0].set_title(title, fontsize=9)
    for ax, name in zip(axes, coordinates, strict=False):
        ax.plot(result.t, result.state(name))
        ax.set_ylabel(label(name, units.get(name)))
    ax = axes[len(coordinates)]
    for j, name in enumerate(result.input_names):
        ax.plot(result.t, result.u[:, j], label=name)
    if np.any(result.disturbance):
        ax.plot(result.t, result.disturbance, label="disturbance")
    if len(result.input_names) > 1 or np.any(result.disturbance):
        ax.legend(fontsize=8)
    ax.set_ylabel("inputs")
    if result.contact_names:
        ax = axes[-1]
        for i, name in enumerate(result.contact_names):
            ax.plot(result.t, result.friction[:, i], label=name)
        if len(result.contact_names) > 1:
            ax.legend(fontsize=8)
        ax.set_ylabel("friction F")
    axes[-1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)


def write_outputs(out, result) -> Path:
    """Write the files of :data:`FILES` for ``result`` to the folder ``out``: replaced as a
    whole if hjb-synth wrote it, else refused (:func:`sim.atomic.check_folder`)."""
    out = Path(out)
    with replace_folder(out, "sim run") as tmp:
        config = portable(result.config)  # no machine or checkout paths
        write_columns_csv(tmp / "trajectory.csv", _columns(result))
        _write_npz(tmp / "trajectory.npz", result, config)
        metrics = {**result.metrics, "status": result.status, "message": result.message}
        (tmp / "metrics.json").write_text(json_text(metrics, indent=2, sort_keys=True) + "\n")
        (tmp / "config.json").write_text(json_text(config, indent=2, sort_keys=True) + "\n")
        _plot(tmp / "trajectory.png", result)
    return out
