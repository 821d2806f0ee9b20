"""Atomic output: a failed write leaves the previous folder or file untouched."""

import pytest

from sim.atomic import replace_folder, write_text
from synth.files import MARKER


def test_replace_folder_swaps_in_the_new_content(tmp_path):
    out = tmp_path / "out"
    with replace_folder(out, "test") as tmp:
        (tmp / "old.txt").write_text("old")
    with replace_folder(out, "test") as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "new.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_replace_folder_keeps_the_old_folder_when_building_fails(tmp_path):
    out = tmp_path / "out"
    with replace_folder(out, "test") as tmp:
        (tmp / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), replace_folder(out, "test") as tmp:
        (tmp / "half.txt").write_text("half")
        raise RuntimeError("boom")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "old.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_write_text_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "report.md"
    write_text(path, "one")
    write_text(path, "two")
    assert path.read_text() == "two"
    assert [p.name for p in path.parent.iterdir()] == ["report.md"]


def test_json_text_writes_strict_json_without_nan():
    import json
    import math
    from pathlib import Path

    import numpy as np

    from sim.atomic import json_safe, json_text

    doc = {
        "nan": math.nan,
        "inf": (1.0, -math.inf),
        "np": [np.float64(np.nan), np.int64(3), np.bool_(True), np.float32(0.5)],
        "array": np.array([1.0, np.inf]),
        "path": Path("a/b"),
        "nested": {"x": [{"y": float("nan")}]},
    }
    text = json_text(doc, sort_keys=True)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {
        "nan": None,
        "inf": [1.0, None],
        "np": [None, 3, True, 0.5],
        "array": [1.0, None],
        "path": "a/b",
        "nested": {"x": [{"y": None}]},
    }
    assert json_safe((1, 2)) == [1, 2]
    with pytest.raises(TypeError):
        json_text({"bad": object()})


def test_write_bytes_is_atomic_and_leaves_no_temporary(tmp_path):
    from sim.atomic import write_bytes

    path = tmp_path / "new" / "fig.png"
    write_bytes(path, b"\x89PNG")
    assert path.read_bytes() == b"\x89PNG"
    assert [p.name for p in path.parent.iterdir()] == ["fig.png"]


def test_one_versions_helper_for_every_output():
    import sim
    from sim import simulate, sweep
    from sim.provenance import versions

    v = sim.versions()
    assert {"python", "numpy", "scipy", "casadi", "hjb-synth"} <= set(v)
    assert v == versions()
    assert not hasattr(sweep, "_versions") and not hasattr(simulate, "_versions")


def test_json_text_writes_figures_from_simulation_to_the_digits_that_carry_meaning():
    import json

    import numpy as np

    from sim.atomic import SIMULATION, Digits, json_text

    doc = {"e": 2.082436532884241, "tiny": 3.1641815500675906e-44, "n": 7, "ok": True,
           "grid": np.array([-0.8999999999999999, 0.0, 1e-4]), "nan": float("nan"), "s": "x",
           "runs": [{"final_x": 0.005243524168667682}, {"final_x": 1.5e-323}]}  # fmt: skip
    assert json.loads(json_text(doc, SIMULATION)) == {
        "e": 2.08244, "tiny": 3.16418e-44, "n": 7, "ok": True, "grid": [-0.9, 0.0, 0.0001],
        "nan": None, "s": "x", "runs": [{"final_x": 0.0052}, {"final_x": 0.0}],
    }  # fmt: skip
    assert json.loads(json_text(doc))["e"] == 2.082436532884241  # no digits: every bit
    assert json.loads(json_text(doc))["runs"][1]["final_x"] == 1.5e-323
    # The two machines' final_x of one LuGre run (2e-4 apart) and error energies 1e-7 apart
    # write the same; -0.0 and large values keep their meaning.
    assert json_text({"final_x": 0.005243524168667682}, SIMULATION) == json_text(
        {"final_x": 0.00524443187500586}, SIMULATION
    )
    assert SIMULATION(48.63256312039606) == SIMULATION(48.63256312039606 * (1 + 1e-7))
    assert SIMULATION(-0.0) == 0.0 and Digits(6)(123456789.0) == 123457000.0
