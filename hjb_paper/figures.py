"""Run the scenarios of :mod:`hjb_paper.scenarios` and render their figures (``sim figures``).

For every scenario: every run (controller x friction model) is simulated with
:func:`sim.simulate.simulate`, each ``[[figure]]`` is drawn with matplotlib (Agg backend) as
one PNG whose panels share the time axis, and the runs' metrics are collected into
``results.json`` (the input of ``sim report``): the resolved configuration of each run, its
status, :func:`sim.metrics.summary` and its class (:func:`hjb_paper.weight_sweep.classify`).

Everything is drawn in memory first; only then is each file written with
:func:`sim.atomic.write_bytes` (a temporary file renamed over the destination), ``results.json``
last, so no PNG or JSON is ever seen half-written and nothing (not even the output folder)
appears if a run or a drawing fails.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from sim.progress import Progress

__all__ = ["RESULTS", "render_figure", "run_scenario", "write_figures"]

#: Name of the metrics file written beside the PNGs.
RESULTS = "results.json"

_YLABELS = {
    "X": "X (m)",
    "theta": "θ (rad)",
    "Xdot": "Ẋ (m/s)",
    "thetadot": "θ̇ (rad/s)",
    "u": "u (N)",
    "friction": "F (N)",
    "cart_error_energy": "∫X² dt (m² s)",
    "pendulum_error_energy": "∫θ² dt (rad² s)",
    "error_energy": "∫(X²+θ²) dt",
}


def _signal(result, panel: str) -> np.ndarray:
    """The samples of a panel (:data:`hjb_paper.scenarios.PANELS`): a state by its name, the
    input ``u``, the friction force, or a running error energy of the paper's
    (:data:`hjb_paper.names.ENERGY_PANELS`, over the states it names)."""
    from hjb_paper.names import ENERGY_PANELS
    from sim import metrics

    if panel in result.state_names:
        return result.state(panel)
    if panel == "u":
        return result.u[:, 0]
    if panel == "friction":
        return result.friction[:, 0]
    if result.t.size < 2:
        return np.zeros(result.t.size)
    return metrics.cumulative_error_energy(
        result.t, result.x, ENERGY_PANELS[panel], names=result.state_names
    )


def _labels(runs) -> list[str]:
    """Legend labels: only the parts (controller, friction) that vary between runs."""
    controllers = {r.controller for r in runs}
    frictions = {r.friction for r in runs}
    out = []
    for r in runs:
        parts = []
        if len(controllers) > 1:
            parts.append(r.controller.upper() if r.controller == "lqr" else r.controller)
        if len(frictions) > 1 or not parts:
            parts.append(f"{r.friction} friction" if r.friction != "none" else "no friction")
        out.append(", ".join(parts))
    return out


def render_figure(scenario, figure, runs, results, path, *, format: str | None = None) -> None:
    """Draw one ``[[figure]]`` of ``scenario`` from ``results`` (label -> result) into ``path``
    (a file name, or a binary file object with ``format``, e.g. ``"png"``), by
    :func:`sim.plotting.figure` (quantised pixels: the same bytes on any CPU)."""
    from sim.plotting import figure as plotted_figure

    n = len(figure.panels)
    with plotted_figure(path, dpi=110, format=format, figsize=(7.5, 2.4 * n + 0.8)) as fig:
        axes = fig.subplots(n, 1, sharex=True, squeeze=False)
        _draw(fig, axes, scenario, figure, runs, results)


def _draw(fig, axes, scenario, figure, runs, results) -> None:
    import matplotlib

    styles = ["-", "--", ":", "-."]
    controllers = list(dict.fromkeys(r.controller for r in runs))
    frictions = list(dict.fromkeys(r.friction for r in runs))
    colours = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, panel in zip(axes[:, 0], figure.panels, strict=True):
        for run, label in zip(runs, _labels(runs), strict=True):
            result = results[run.label]
            # colour: friction model; line style: controller
            style = styles[controllers.index(run.controller) % len(styles)]
            if len(frictions) > 1:
                colour = colours[frictions.index(run.friction) % len(colours)]
            else:
                colour = colours[controllers.index(run.controller) % len(colours)]
            tail = " (fell)" if result.status == "fell" else ""
            ax.plot(
                result.t, _signal(result, panel), style, color=colour, lw=1.2, label=label + tail
            )
        ax.set_ylabel(_YLABELS[panel])
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8, loc="best")
    q = ", ".join(f"{v:g}" for v in scenario.q)
    subtitle = (
        f"x0 = {list(scenario.x0)}, Q = diag({q}), R = {scenario.r:g}, design {scenario.design}"
    )
    if scenario.scaled:
        subtitle += "\n" + scenario.scales_text()
    if scenario.disturbance:
        subtitle += f", disturbance {scenario.disturbance}"
    head = f"{figure.paper}: {scenario.title}" if figure.paper else scenario.title
    fig.suptitle(f"{head}\n{subtitle}", fontsize=9)
    fig.tight_layout()


def run_scenario(scenario, progress: Progress | None = None) -> dict:
    """``{run label: SimulationResult}`` of every run of ``scenario``."""
    from sim.simulate import simulate

    results = {}
    for run in scenario.runs():
        results[run.label] = simulate(**run.kwargs)
        if progress:
            progress.update(what=f"{scenario.name} {run.label}")
    return results


def _record(scenario, runs, results) -> dict:
    from hjb_paper.names import paper_metrics
    from hjb_paper.scenarios import FOLDER
    from hjb_paper.weight_sweep import classify

    out = {
        "title": scenario.title,
        # shipped scenarios by name (no machine path in a committed file), others by path
        "path": scenario.name if scenario.path.parent == FOLDER else str(scenario.path),
        "paper_figures": list(scenario.paper_figures),
        "description": scenario.describe(),
        "design": scenario.design,
        "q": list(scenario.q),
        "r": scenario.r,
        "x0": list(scenario.x0),
        "t_final": scenario.t_final,
        "figures": [{"file": f.file, "paper": f.paper} for f in scenario.figures],
        "runs": {},
    }
    for run in runs:
        res = results[run.label]
        final = res.x[-1] if len(res.x) else scenario.x0
        outcome = classify(res.status, res.metrics, final)
        out["runs"][run.label] = {
            "controller": run.controller,
            "friction": run.friction,
            "status": res.status,
            "fall_time": res.fall_time,
            "outcome": outcome.__dict__,
            "metrics": paper_metrics(res.metrics),
            "engine": res.config.get("solver", {}).get("engine"),
            "solver": res.config.get("solver"),
            "controller_config": {
                k: res.config["controller"].get(k) for k in ("name", "degree", "method", "K")
            },
        }
    return out


def write_figures(scenarios, out_dir, *, progress: Progress | None = None) -> list[Path]:
    """Run ``scenarios``, write their PNGs and ``results.json`` into ``out_dir``; return paths.

    Controllers are synthesised on demand (cache) before anything is drawn; ``out_dir`` is
    replaced as a whole once all are drawn (in memory), and only if hjb-synth wrote it
    (:func:`sim.atomic.replace_folder`).
    """
    from sim.atomic import SIMULATION, check_folder, json_text, replace_folder
    from sim.provenance import versions

    out = Path(out_dir)
    check_folder(out)
    all_results = {}
    for scenario in scenarios:
        all_results[scenario.name] = run_scenario(scenario, progress)
    files: dict[str, bytes] = {}
    record = {"scenarios": {}, "versions": versions()}
    for scenario in scenarios:
        runs = scenario.runs()
        results = all_results[scenario.name]
        for figure in scenario.figures:
            buf = io.BytesIO()
            kind = Path(figure.file).suffix.lstrip(".").lower() or "png"
            render_figure(scenario, figure, runs, results, buf, format=kind)
            files[figure.file] = buf.getvalue()
            if progress:
                progress.update(what=f"draw {figure.file}")
        record["scenarios"][scenario.name] = _record(scenario, runs, results)
    text = json_text(record, SIMULATION, indent=1, sort_keys=True)  # simulation results
    files[RESULTS] = (text + "\n").encode("utf-8")
    with replace_folder(out, "sim figures") as tmp:
        for name, data in files.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_bytes(data)
    return [out / name for name in files]
