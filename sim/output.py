"""Files of one simulation run: trajectory (CSV, NPZ), metrics, configuration and a plot.

:func:`write_outputs` builds everything in a temporary folder beside the destination and
renames it into place, so the destination is either the previous content or the complete new
one, never half-written. Every file carries or sits beside ``config.json`` (versions, artefact
digests, the resolved options).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.atomic import json_text, replace_folder
from sim.plant import STATE_NAMES
from sim.provenance import relative_paths

__all__ = ["FILES", "write_columns_csv", "write_outputs"]

FILES = ("trajectory.csv", "trajectory.npz", "metrics.json", "config.json", "trajectory.png")


def _columns(result) -> dict[str, np.ndarray]:
    columns = {"t": result.t}
    columns.update({name: result.x[:, i] for i, name in enumerate(STATE_NAMES)})
    columns.update(u=result.u, disturbance=result.disturbance, friction=result.friction)
    columns["mode"] = result.mode
    if result.z is not None:
        columns["z"] = result.z
    return columns


def write_columns_csv(path: Path, columns: dict, integer_columns=("mode",)) -> None:
    """``columns`` (name -> 1-D array, equal lengths) as CSV with a header row: floats at
    ``%.17g`` (they read back bit for bit), ``integer_columns`` at ``%d``."""
    data = np.column_stack([np.asarray(c, dtype=float) for c in columns.values()])
    fmt = ["%d" if name in integer_columns else "%.17g" for name in columns]
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt=fmt)


def _write_npz(path: Path, result, config: dict) -> None:
    arrays = _columns(result)
    arrays["x"] = result.x
    arrays["event_times"] = result.event_times
    if result.solution is not None:
        arrays["raw_t"] = result.solution.t
        arrays["raw_x"] = result.solution.x
        arrays["raw_mode"] = result.solution.mode
        arrays["raw_friction"] = result.solution.friction
    arrays["config_json"] = np.array(json_text(config, sort_keys=True))
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def _plot(path: Path, result) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 8), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    c = result.config
    title = (
        f"{c['controller']['name']}, friction {c['friction']['model']}, "
        f"x0 = {c['x0']}: {result.status}"
    )
    axes[0].set_title(title, fontsize=9)
    axes[0].plot(result.t, result.x[:, 0])
    axes[0].set_ylabel("X (m)")
    axes[1].plot(result.t, result.x[:, 1])
    axes[1].set_ylabel("theta (rad)")
    axes[2].plot(result.t, result.u, label="u")
    if np.any(result.disturbance):
        axes[2].plot(result.t, result.disturbance, label="disturbance")
        axes[2].legend(fontsize=8)
    axes[2].set_ylabel("force (N)")
    axes[3].plot(result.t, result.friction)
    axes[3].set_ylabel("friction F (N)")
    axes[3].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=100)


def write_outputs(out, result) -> Path:
    """Write the files of :data:`FILES` for ``result`` to the folder ``out``: replaced as a
    whole if hjb-synth wrote it, else refused (:func:`sim.atomic.check_folder`)."""
    out = Path(out)
    with replace_folder(out, "sim run") as tmp:
        config = relative_paths(result.config)  # no machine paths inside the repository
        write_columns_csv(tmp / "trajectory.csv", _columns(result))
        _write_npz(tmp / "trajectory.npz", result, config)
        metrics = {**result.metrics, "status": result.status, "message": result.message}
        (tmp / "metrics.json").write_text(json_text(metrics, indent=2, sort_keys=True) + "\n")
        (tmp / "config.json").write_text(json_text(config, indent=2, sort_keys=True) + "\n")
        _plot(tmp / "trajectory.png", result)
    return out
