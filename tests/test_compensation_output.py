"""The files of ``sim compensate`` on a plant with several contacts (the Furuta: arm and
pendulum joints) go by the plant's own names, as ``sim run``'s (:mod:`sim.output`)."""

from __future__ import annotations

import re

import numpy as np
import pytest

X0 = "0,0.2,0,0"
#: LuGre at both joints (the README's arm parameters; the Furuta's manifest declares none)
LUGRE = {"Fc": 0.002, "Fs": 0.003, "vs": 0.1, "sigma0": 5, "sigma1": 0.01, "Fv": 0}
FRICTION = [
    "--friction", "arm=lugre,pendulum=lugre",
    *(f"--friction-param={c}.{k}={v}" for c in ("arm", "pendulum") for k, v in LUGRE.items()),
]  # fmt: skip


@pytest.fixture(scope="module")
def furuta(tmp_path_factory):
    """A Furuta folder with its LQR (``synth design --plant furuta --degree 1``)."""
    from synth.cli import main as synth

    folder = tmp_path_factory.mktemp("furuta")
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(folder)]) == 0
    return folder


def _header(folder) -> list[str]:
    return (folder / "trajectory.csv").read_text().split("\n", 1)[0].split(",")


def test_compensate_names_each_contacts_bristle_column_as_sim_run_does(furuta, tmp_path, capsys):
    """LuGre at both joints: ``sim run`` writes ``z_arm, z_pendulum``; ``sim compensate`` of
    the same loop the same columns (not ``z0, z1``), with friction and z as ``sim run``'s and
    the compensator's force after them."""
    from sim.cli import main as sim_main

    loop = ["--generated", str(furuta), "--controller", "furuta_lqr", *FRICTION, "--x0", X0,
            "--t-final", "0.5", "--output-step", "0.01"]  # fmt: skip
    assert sim_main(["run", *loop, "--out", str(tmp_path / "run")]) == 0
    out = tmp_path / "compensate"
    capsys.readouterr()
    assert sim_main(["compensate", "--method", "coulomb-ff", *loop, "--out", str(out)]) == 0
    said = capsys.readouterr().out  # the amplitude of the arm angle, in its unit
    assert re.search(r"physical amplitude of theta [0-9.e+-]+ rad;", said), said
    plain, compensated = _header(tmp_path / "run"), _header(out)
    assert {"z_arm", "z_pendulum"} <= set(plain)
    expected = [c for c in plain if c != "disturbance" and not c.startswith("mode")]
    assert compensated == [*expected, "compensator_force"]


def _drawn(monkeypatch, run, folder) -> dict:
    """``{file name: Figure}`` of :func:`sim.compensators.output._figures` on ``run``, read
    as matplotlib objects (the figures are drawn, not saved)."""
    from contextlib import contextmanager

    from matplotlib.figure import Figure

    import sim.compensators.output as output

    figures = {}

    @contextmanager
    def kept(path, **kwargs):
        kwargs.pop("dpi")
        figures[path.name] = Figure(**kwargs)
        yield figures[path.name]

    monkeypatch.setattr(output, "figure", kept)
    output._figures(folder, run)
    return figures


def _labels(fig) -> list[tuple[str, str]]:
    return [(ax.get_title(), ax.get_ylabel()) for ax in fig.axes]


def test_a_furuta_compensation_figure_names_the_arm_angle_and_its_unit(
    furuta, tmp_path, monkeypatch
):
    """The position figure of a Furuta run (coulomb-ff at the arm joint) names the reported
    state, the arm angle theta (the first contact's position), in the manifest's unit rad;
    nothing of the SIPC's cart or metres."""
    from sim.compensators.experiment import compensate
    from sim.facts import plant_facts

    run = compensate(
        "coulomb-ff", "furuta_lqr", {"arm": "classic"}, (0.0, 0.2, 0.0, 0.0), 1.0,
        friction_params={"arm": {"Fc": 0.003, "Fv": 1e-4}}, generated=furuta,
        output_step=0.01,
    )  # fmt: skip
    facts = plant_facts(furuta, "furuta")
    position = "theta"  # the arm angle: the arm joint's velocity is its rate
    assert facts.contacts[0].velocity == "thetadot"
    unit = {q.name: q.unit for q in facts.states}[position]
    figures = _drawn(monkeypatch, run, tmp_path)
    assert set(figures) == {"fig13_position.png"}
    (title, ylabel), (energy_title, energy_unit) = _labels(figures["fig13_position.png"])
    assert title == f"{position}, coulomb-ff, furuta_lqr" and ylabel == unit
    assert energy_title == "Error energy" and energy_unit == f"{unit}^2 s"
    legend = [t.get_text() for t in figures["fig13_position.png"].axes[0].get_legend().texts]
    assert legend == [f"physical {position}"]


def test_the_anc_figures_go_by_the_reported_states_unit(tmp_path, monkeypatch):
    """Figures 11, 12 and 14-15 of an ANC run label the noise signal, its spectrum and the
    estimated amplitudes in the reported state's unit (here an angle, rad), the phases in rad."""
    from types import SimpleNamespace

    t = np.linspace(0.0, 10.0, 1001)
    wave = 0.01 * np.sin(2 * np.pi * 0.5 * t)
    result = SimpleNamespace(
        t=t, x=np.column_stack([wave, 0 * t]), state_names=("phi", "phidot"),
        config={"plant": {"units": {"phi": "rad", "phidot": "rad/s"}}},
    )  # fmt: skip
    pick = SimpleNamespace(window=(5.0, 10.0), frequencies=(0.5,), resolution=0.2)
    run = SimpleNamespace(
        result=result, position=0, method="anc-signal", controller="lqr",
        identification=SimpleNamespace(t=t, noise=wave, pick=pick),
        signals={"noise": wave, "sns": -wave, "residual": 0 * t, "modified_position": 0 * t,
                 "theta": np.ones((t.size, 2))},
        options={"frequencies": [0.5]},
    )  # fmt: skip
    figures = _drawn(monkeypatch, run, tmp_path)
    assert _labels(figures["fig11_noise.png"]) == [
        ("Noise signal N = phi(friction) - phi(no friction)", "N (rad)"),
        ("Hann spectrum after 5 s, resolution 0.2 Hz", "|N| (rad)"),
    ]
    assert _labels(figures["fig12_sns.png"]) == [("SNS against the noise signal", "rad")]
    assert _labels(figures["fig13_position.png"]) == [
        ("phi, anc-signal, lqr", "rad"),
        ("Error energy", "rad^2 s"),
    ]
    assert _labels(figures["fig14_15_parameters.png"]) == [
        ("A1 (0.5 Hz)", "rad"),
        ("phi1", "rad"),
    ]
