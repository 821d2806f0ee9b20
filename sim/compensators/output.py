"""Files of one compensated run: trajectory, metrics, configuration, figures 11-15.

:func:`write_run` builds everything in a temporary folder beside the destination and renames
it into place (as :func:`sim.output.write_outputs`), so the destination is never half-written.

Figures (drawn by :func:`sim.plotting.figure`: rounded data, the same bytes on any CPU):

- ``fig11_noise.png``: noise signal ``N`` and its Hann-windowed spectrum, picked frequencies.
- ``fig12_sns.png``: SNS against ``N`` and their sum (``anc-signal``).
- ``fig13_position.png``: physical cart position (and, for ``anc-signal``, the modified
  position) and the cumulative error energy ``int X^2 dt`` of each.
- ``fig14_15_parameters.png``: estimated amplitude and phase of the first two sinusoids.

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
from sim.output import contact_columns, write_columns_csv
from sim.plotting import figure
from sim.provenance import portable

__all__ = ["write_run"]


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


def _figures(folder: Path, run) -> None:
    from sim.metrics import cumulative_signal_energy

    t, x = run.result.t, run.result.x[:, run.position]
    name = run.result.state_names[run.position]  # the SIPC's X
    ident = run.identification
    if ident is not None:
        with figure(folder / FIGURES[0][0], dpi=100, figsize=(8, 6)) as fig:
            a, b = fig.subplots(2, 1)
            a.plot(ident.t, ident.noise)
            a.set(
                xlabel="t (s)",
                ylabel="N (m)",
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
                ylabel="|N| (m)",
                title=f"Hann spectrum after {ident.pick.window[0]:g} s, resolution "
                f"{ident.pick.resolution:.3g} Hz",
            )
            fig.tight_layout()
    if "sns" in run.signals:
        with figure(folder / FIGURES[1][0], dpi=100, figsize=(8, 4)) as fig:
            ax = fig.subplots()
            ax.plot(t, run.signals["noise"], label="N")
            ax.plot(t, run.signals["sns"], label="SNS", ls="--")
            ax.plot(t, run.signals["residual"], label="N + SNS")
            ax.set(xlabel="t (s)", ylabel="m", title="SNS against the noise signal")
            ax.legend()
            fig.tight_layout()
    with figure(folder / FIGURES[2][0], dpi=100, figsize=(8, 6)) as fig:
        a, b = fig.subplots(2, 1)
        a.plot(t, x, label=f"physical {name}")
        b.plot(t, cumulative_signal_energy(t, x), label=f"physical {name}")
        if "modified_position" in run.signals:
            xm = run.signals["modified_position"]
            a.plot(t, xm, label=f"modified position {name} + SNS")
            b.plot(t, cumulative_signal_energy(t, xm), label="modified position")
        a.set(xlabel="t (s)", ylabel="m", title=f"Cart position, {run.method}, {run.controller}")
        b.set(xlabel="t (s)", ylabel="m^2 s", title="Error energy")
        a.legend()
        b.legend()
        fig.tight_layout()
    if "theta" in run.signals:
        amp, phase = amplitudes_phases(run.signals["theta"])
        k = min(2, amp.shape[1])
        with figure(folder / FIGURES[3][0], dpi=100, figsize=(8, 6)) as fig:
            axes = fig.subplots(2, k, squeeze=False)
            freqs = list(run.options.get("frequencies") or [])
            for i in range(k):
                hz = f" ({freqs[i]:.3g} Hz)" if i < len(freqs) and freqs[i] is not None else ""
                axes[0, i].plot(t, amp[:, i])
                axes[0, i].set(title=f"A{i + 1}{hz}", xlabel="t (s)", ylabel="m")
                axes[1, i].plot(t, phase[:, i])
                axes[1, i].set(title=f"phi{i + 1}", xlabel="t (s)", ylabel="rad")
            fig.tight_layout()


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
