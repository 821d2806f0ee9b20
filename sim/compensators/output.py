"""Files of one compensated run: trajectory, metrics, configuration, figures 11-15.

:func:`write_run` builds everything in a temporary folder beside the destination and renames
it into place (as :func:`sim.output.write_outputs`), so the destination is never half-written.

Figures (drawn by :func:`sim.plotting.figure`: rounded data, the same bytes on any CPU):

- ``fig11_noise.png``: noise signal ``N`` and its Hann-windowed spectrum, picked frequencies.
- ``fig12_sns.png``: SNS against ``N`` and their sum (``anc-signal``).
- ``fig13_position.png``: the reported state (the measured position; the SIPC's cart
  position ``X``), for ``anc-signal`` also the modified position, and the cumulative error
  energy ``int X^2 dt`` of each.
- ``fig14_15_parameters.png``: estimated amplitude and phase of the first two sinusoids.

Each figure names the reported state and its unit as the plant's manifest does.

``config.json`` is written by :func:`sim.provenance.portable`: artefact folders inside the
repository relative to it (``generated``), a controller synthesised into the cache by its
specification and coefficients digest (not the cache folder, whose name moves with synth's
sources), so a committed run folder carries neither one machine's paths nor one checkout's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.atomic import SIMULATION, json_text, replace_folder
from sim.compensators import FIGURES
from sim.compensators.anc import amplitudes_phases
from sim.output import contact_columns, label, write_columns_csv
from sim.plotting import figure
from sim.provenance import portable

__all__ = ["reported_state", "write_run"]


def _columns(run) -> dict:
    """The trajectory's columns by the plant's names (as :mod:`sim.output` names them: the
    SIPC's ``X, theta, Xdot, thetadot, u, friction, z``; ``friction_<contact>`` and
    ``z_<contact>`` for several contacts), then the compensator's signals."""
    res = run.result
    cols = {"t": res.t}
    cols.update({name: res.x[:, i] for i, name in enumerate(res.state_names)})
    cols.update({name: res.u[:, j] for j, name in enumerate(res.input_names)})
    cols.update(contact_columns(res, ("friction", "z")))
    for key in ("compensator_force", "noise", "sns", "residual", "modified_position"):
        if key in run.signals:
            cols[key] = run.signals[key]
    return cols


def reported_state(run) -> tuple[str, str]:
    """Name and unit (the manifest's; "" if it gives none) of the state whose amplitude the
    run reports (the SIPC's ``X``, ``m``; the Furuta's ``theta``, ``rad``)."""
    name = run.result.state_names[run.position]
    return name, run.result.config.get("plant", {}).get("units", {}).get(name) or ""


def _figures(folder: Path, run) -> None:
    name, unit = reported_state(run)
    drawings = [
        (0, _noise_figure, (8, 6), run.identification is not None),
        (1, _sns_figure, (8, 4), "sns" in run.signals),
        (2, _position_figure, (8, 6), True),
        (3, _parameter_figure, (8, 6), "theta" in run.signals),
    ]
    for index, draw, size, wanted in drawings:
        if wanted:
            with figure(folder / FIGURES[index][0], dpi=100, figsize=size) as fig:
                draw(fig, run, name, unit)
                fig.tight_layout()


def _noise_figure(fig, run, name: str, unit: str) -> None:
    ident = run.identification
    a, b = fig.subplots(2, 1)
    a.plot(ident.t, ident.noise)
    a.set(
        xlabel="t (s)",
        ylabel=label("N", unit),
        title=f"Noise signal N = {name}(friction) - {name}(no friction)",
    )
    keep = ident.t >= ident.pick.window[0]
    y = ident.noise[keep] - ident.noise[keep].mean()
    w = np.hanning(y.size)
    mag = np.abs(np.fft.rfft(y * w)) * 2 / w.sum()
    f = np.fft.rfftfreq(y.size, ident.t[1] - ident.t[0])
    b.semilogy(f, np.maximum(mag, 1e-12))
    for fr in ident.pick.frequencies:
        b.axvline(fr, color="r", lw=0.8, ls="--")
    b.set(
        xlim=(0, 3),
        xlabel="f (Hz)",
        ylabel=label("|N|", unit),
        title=f"Hann spectrum after {ident.pick.window[0]:g} s, resolution "
        f"{ident.pick.resolution:.3g} Hz",
    )


def _sns_figure(fig, run, name: str, unit: str) -> None:
    t = run.result.t
    ax = fig.subplots()
    ax.plot(t, run.signals["noise"], label="N")
    ax.plot(t, run.signals["sns"], label="SNS", ls="--")
    ax.plot(t, run.signals["residual"], label="N + SNS")
    ax.set(xlabel="t (s)", ylabel=unit, title="SNS against the noise signal")
    ax.legend()


def _position_figure(fig, run, name: str, unit: str) -> None:
    from sim.metrics import cumulative_signal_energy

    t, x = run.result.t, run.result.x[:, run.position]
    a, b = fig.subplots(2, 1)
    a.plot(t, x, label=f"physical {name}")
    b.plot(t, cumulative_signal_energy(t, x), label=f"physical {name}")
    if "modified_position" in run.signals:
        xm = run.signals["modified_position"]
        a.plot(t, xm, label=f"modified position {name} + SNS")
        b.plot(t, cumulative_signal_energy(t, xm), label="modified position")
    a.set(xlabel="t (s)", ylabel=unit or name, title=f"{name}, {run.method}, {run.controller}")
    b.set(xlabel="t (s)", ylabel=f"{unit}^2 s" if unit else "s", title="Error energy")
    a.legend()
    b.legend()


def _parameter_figure(fig, run, name: str, unit: str) -> None:
    t = run.result.t
    amp, phase = amplitudes_phases(run.signals["theta"])
    k = min(2, amp.shape[1])
    axes = fig.subplots(2, k, squeeze=False)
    freqs = list(run.options.get("frequencies") or [])
    for i in range(k):
        hz = f" ({freqs[i]:.3g} Hz)" if i < len(freqs) and freqs[i] is not None else ""
        axes[0, i].plot(t, amp[:, i])
        axes[0, i].set(title=f"A{i + 1}{hz}", xlabel="t (s)", ylabel=unit)
        axes[1, i].plot(t, phase[:, i])
        axes[1, i].set(title=f"phi{i + 1}", xlabel="t (s)", ylabel="rad")


def write_run(out, run) -> None:
    """Write ``run`` (:class:`sim.compensators.experiment.CompensationRun`) into ``out``."""
    with replace_folder(out, "sim compensate") as tmp:
        cols = _columns(run)
        write_columns_csv(tmp / "trajectory.csv", cols)
        arrays = dict(cols)
        if "theta" in run.signals:
            arrays["theta_hat"] = run.signals["theta"]
        if run.identification is not None:
            arrays["identification_t"] = run.identification.t
            arrays["identification_noise"] = run.identification.noise
        with open(tmp / "trajectory.npz", "wb") as fh:
            np.savez_compressed(fh, **arrays)
        config = portable(dict(run.result.config, compensator=run.options, method=run.method))
        (tmp / "config.json").write_text(json_text(config, indent=2, sort_keys=True) + "\n")
        metrics = json_text(run.metrics(), SIMULATION, indent=2, sort_keys=True)
        (tmp / "metrics.json").write_text(metrics + "\n")
        _figures(tmp, run)
