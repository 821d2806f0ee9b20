"""Files of one simulation run (:mod:`sim.output`): the configuration copied into
``trajectory.npz`` is the same strict JSON as ``config.json``."""

import dataclasses
import json

import numpy as np

from sim.output import write_outputs
from sim.simulate import simulate


def test_npz_config_copy_writes_nan_as_null_like_config_json(tmp_path):
    result = simulate("lqr", "none", x0=(0.0, 0.1, 0.0, 0.0), t_final=0.5)
    config = {**result.config, "extra": float("nan"), "scale": np.float64(2.5)}
    out = write_outputs(tmp_path / "run", dataclasses.replace(result, config=config))
    with np.load(out / "trajectory.npz", allow_pickle=False) as npz:
        text = str(npz["config_json"])
    assert "NaN" not in text
    stored = json.loads(text)
    assert stored["extra"] is None and stored["scale"] == 2.5
    assert stored == json.loads((out / "config.json").read_text())


def test_trajectory_csv_reads_back_bit_for_bit_with_mode_as_integer(tmp_path):
    result = simulate("noc3", "classic", x0=(0.0, 0.2, 0.0, 0.0), t_final=1.0)
    out = write_outputs(tmp_path / "run", result)
    lines = (out / "trajectory.csv").read_text().splitlines()
    header = lines[0].split(",")
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert np.array_equal(data[:, header.index("X")], result.x[:, 0])
    assert np.array_equal(data[:, header.index("friction")], result.friction[:, 0])
    modes = {row.split(",")[header.index("mode")] for row in lines[1:]}
    assert modes <= {"-1", "0", "1"}  # written as integers, not as 1.0
