"""The files of ``sim compensate`` on a plant with several contacts (the Furuta: arm and
pendulum joints) go by the plant's own names, as ``sim run``'s (:mod:`sim.output`)."""

from __future__ import annotations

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


def test_compensate_names_each_contacts_bristle_column_as_sim_run_does(furuta, tmp_path):
    """LuGre at both joints: ``sim run`` writes ``z_arm, z_pendulum``; ``sim compensate`` of
    the same loop the same columns (not ``z0, z1``), with friction and z as ``sim run``'s and
    the compensator's force after them."""
    from sim.cli import main as sim_main

    loop = ["--generated", str(furuta), "--controller", "furuta_lqr", *FRICTION, "--x0", X0,
            "--t-final", "0.5", "--output-step", "0.01"]  # fmt: skip
    assert sim_main(["run", *loop, "--out", str(tmp_path / "run")]) == 0
    out = tmp_path / "compensate"
    assert sim_main(["compensate", "--method", "coulomb-ff", *loop, "--out", str(out)]) == 0
    plain, compensated = _header(tmp_path / "run"), _header(out)
    assert {"z_arm", "z_pendulum"} <= set(plain)
    expected = [c for c in plain if c != "disturbance" and not c.startswith("mode")]
    assert compensated == [*expected, "compensator_force"]
