"""The claims table (hjb_paper.report) on synthetic inputs, and sim figures / sim report end to end."""

from __future__ import annotations

import json

import pytest

from hjb_paper import cli
from hjb_paper import report as rp
from hjb_paper import weight_sweep as ws

VERIFY_TEXT = """# Verification summary (SIPC)

| controller | s range | expected | slopes along the rays |
|---|---|---|---|
| albrekht d=3 | 0.1–0.2 | 6 | 6.007, 6.002, 6.002 |
| paper-eq19 d=3 | 0.01–0.02 | 4 | 3.987, 3.998, 3.995 |
"""


def _run(controller, friction, kind, *, energy=1.0, settling=5.0, amplitude=0.1):
    outcome = {
        "kind": kind,
        "amplitude": amplitude if kind == "limit cycle" else None,
        "period": 4.0 if kind == "limit cycle" else None,
        "fall_time": 9.0 if kind == "falls" else None,
        "final_x": 0.0,
    }
    metrics = {"error_energy": energy, "settling_time": settling, "max_abs_u": 3.0}
    return {"controller": controller, "friction": friction, "outcome": outcome, "metrics": metrics}


def _record(runs, q=(1.0, 1.0, 1.0, 1.0), r=0.1):
    return {
        "title": "t",
        "description": "d",
        "q": list(q),
        "r": r,
        "figures": [],
        "runs": {f"{run['controller']}/{run['friction']}": run for run in runs},
    }


def _sweep_run(q_label, r, controller, friction, kind, theta0=0.2325, energy=None):
    outcome = ws.Outcome(
        kind,
        amplitude=0.1 if kind == "limit cycle" else None,
        period=3.0 if kind == "limit cycle" else None,
        fall_time=5.0 if kind == "falls" else None,
        final_x=0.0,
    )
    return ws.SweepRun(
        q_label, ws.Q_GRID[q_label], r, controller, friction, "frictionless", theta0, outcome,
        error_energy=energy,
    )  # fmt: skip


def _by_claim(table, fragment):
    (row,) = [c for c in table if fragment in c.claim]
    return row


def test_verdict_from_scenario_and_sweep_counts():
    assert rp.verdict(True, None) == "reproduced"
    assert rp.verdict(False, None) == "not reproduced"
    assert rp.verdict(True, (5, 5)) == "reproduced"
    assert rp.verdict(True, (2, 5)) == "depends on weights"
    assert rp.verdict(False, (2, 5)) == "depends on weights"
    assert rp.verdict(False, (0, 5)) == "not reproduced"


def test_lqr_limit_cycle_claim_follows_the_measured_outcomes():
    lc = [_run("lqr", "none", "settles")] + [
        _run("lqr", f, "limit cycle") for f in ("classic", "exponential", "lugre")
    ]
    table = rp.claims({"fig3_4_lqr_friction": _record(lc)})
    assert _by_claim(table, "LQR (designed").verdict == "reproduced"
    falls = lc[:3] + [_run("lqr", "lugre", "falls")]
    table = rp.claims({"fig3_4_lqr_friction": _record(falls)})
    assert _by_claim(table, "LQR (designed").verdict == "not reproduced"
    # with a sweep in which the premise holds at one of two stabilising weights
    sweep = [_sweep_run("I", 0.1, "lqr", "none", "settles")] + [
        _sweep_run("I", 0.1, "lqr", f, "limit cycle") for f in ("classic", "exponential", "lugre")
    ]
    sweep += [_sweep_run("I", 1.0, "lqr", "none", "settles")] + [
        _sweep_run("I", 1.0, "lqr", f, "falls") for f in ("classic", "exponential", "lugre")
    ]
    table = rp.claims({"fig3_4_lqr_friction": _record(lc)}, sweep)
    row = _by_claim(table, "LQR (designed")
    assert row.verdict == "depends on weights" and "1 of 2" in row.reason


@pytest.mark.parametrize(
    "e_noc, e_lqr, ts_noc, ts_lqr, expected",
    [
        (1.0, 4.0, 3.0, 5.0, "reproduced"),
        (1.0, 4.0, 6.0, 5.0, "not reproduced"),  # less energy but slower
        (1.0, 1.1, 3.0, 5.0, "not reproduced"),  # faster, far from 4x
        (1.0, 9.0, 3.0, 5.0, "not reproduced"),  # much more than "about four"
    ],
)
def test_error_energy_claim_is_computed_from_the_ratio(e_noc, e_lqr, ts_noc, ts_lqr, expected):
    runs = [
        _run("noc3", "none", "settles", energy=e_noc, settling=ts_noc),
        _run("lqr", "none", "settles", energy=e_lqr, settling=ts_lqr),
    ]
    row = _by_claim(rp.claims({"fig5_6_noc_vs_lqr": _record(runs)}), "4x less")
    assert row.verdict == expected
    assert f"{e_lqr / e_noc:.3g}" in row.measured


def test_noc_friction_claim_needs_static_models_removed_and_lugre_kept():
    good = [
        _run("noc3", "classic", "settles"),
        _run("noc3", "exponential", "rests off origin"),
        _run("noc3", "lugre", "limit cycle"),
    ]
    row = _by_claim(rp.claims({"fig7_noc_friction": _record(good)}), "prevents")
    assert row.verdict == "reproduced"
    bad = [_run("noc3", f, "limit cycle") for f in ("classic", "exponential", "lugre")]
    row = _by_claim(rp.claims({"fig7_noc_friction": _record(bad)}), "prevents")
    assert row.verdict == "not reproduced"


def test_robustness_claim_needs_every_run_to_settle():
    ok = [_run("noc3", f, "settles") for f in ("classic", "exponential")]
    row = _by_claim(rp.claims({"fig8_robustness": _record(ok)}), "asymptotically")
    assert row.verdict == "reproduced"
    cyc = [_run("noc3", "classic", "settles"), _run("noc3", "exponential", "limit cycle")]
    row = _by_claim(rp.claims({"fig8_robustness": _record(cyc)}), "asymptotically")
    assert row.verdict == "not reproduced" and "upright" in row.reason


def test_weights_claim_not_reproduced_when_a_weight_removes_the_limit_cycle():
    sweep = []
    for r, kind in ((0.1, "limit cycle"), (0.001, "rests off origin")):
        sweep.append(_sweep_run("I", r, "lqr", "none", "settles"))
        sweep += [_sweep_run("I", r, "lqr", f, kind) for f in ("classic", "exponential", "lugre")]
    row = _by_claim(rp.claims({}, sweep), "Changing")
    assert row.verdict == "not reproduced" and "remove" in row.reason
    only_lc = [s for s in sweep if s.r == 0.1]
    assert _by_claim(rp.claims({}, only_lc), "Changing").verdict == "reproduced"


def test_eq19_row_reads_the_residual_orders():
    slopes = rp.eq19_slopes(VERIFY_TEXT)
    assert slopes == {
        "albrekht d=3": [6.007, 6.002, 6.002],
        "paper-eq19 d=3": [3.987, 3.998, 3.995],
    }
    runs = [_run("eq19", "none", "falls"), _run("noc3", "none", "settles")]
    row = _by_claim(rp.claims({"eq19_controller": _record(runs)}, None, slopes), "eq. (19)")
    assert row.verdict == "not reproduced" and "order 4" in row.reason
    same = {"albrekht d=3": [6.0], "paper-eq19 d=3": [6.0]}
    row = _by_claim(rp.claims({"eq19_controller": _record(runs)}, None, same), "eq. (19)")
    assert row.verdict == "reproduced"


TINY = """
title = "tiny"
paper_figures = ["Fig. 3"]
[model]
x0 = [0.0, 0.1, 0.0, 0.0]
t_final = 2.0
[controller]
names = ["lqr"]
design = "frictionless"
q = [1.0, 1.0, 1.0, 1.0]
r = 1.0
[friction]
models = ["none", "classic"]
[measure]
metrics = ["limit_cycle", "error_energy"]
[[figure]]
file = "tiny_states.png"
paper = "Fig. 3"
panels = ["X", "error_energy"]
"""


def test_sim_figures_and_sim_report_on_a_tiny_scenario(tmp_path, capsys):
    scenario = tmp_path / "fig3_4_lqr_friction.toml"  # the name the claims table reads
    scenario.write_text(TINY)
    figures = tmp_path / "figs"
    assert cli.main(["figures", "--scenario", str(scenario), "--out", str(figures)]) == 0
    png = figures / "tiny_states.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    results = json.loads((figures / "results.json").read_text())
    runs = results["scenarios"]["fig3_4_lqr_friction"]["runs"]
    assert set(runs) == {"lqr/none", "lqr/classic"}
    assert all(r["outcome"]["kind"] in ws.OUTCOMES for r in runs.values())
    out = tmp_path / "docs" / "report.md"
    args = ["report", "--results", str(figures / "results.json"), "--sweep", ""]
    assert cli.main([*args, "--out", str(out), "--no-verify"]) == 0
    text = out.read_text()
    assert "| claim | paper figure |" in text
    assert "(../figs/tiny_states.png)" in text
    assert "LuGre parameter check" in text and "How sticking was simulated" in text
    assert not list(out.parent.glob(".*tmp*"))  # written atomically, no leftovers


def test_sim_report_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "report.md"
    missing = ["report", "--results", str(tmp_path / "none.json"), "--out", str(out)]
    assert cli.main([*missing, "--no-verify"]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert cli.main(["report", "--results", str(bad), "--out", str(out), "--no-verify"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("sim: error:") for line in err)
    assert not out.exists()


def test_sim_figures_refuses_an_output_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert cli.main(["figures", "--out", str(target)]) == 2
    assert target.read_text() == "x"


def test_report_appendices_include_roa_and_compensation_or_say_they_are_missing(tmp_path):
    from hjb_paper.report import appendix_sections

    roa = tmp_path / "roa" / "none"
    roa.mkdir(parents=True)
    (roa / "roa.md").write_text("Region of attraction table\n")
    (roa / "roa.png").write_bytes(b"png")
    comp = tmp_path / "compensation.md"
    comp.write_text("## Friction compensation (sections 4 and 5)\n\nrows\n")
    out = tmp_path / "docs" / "report.md"
    text = "\n".join(appendix_sections(out, [roa, tmp_path / "absent"], comp))
    assert "Region of attraction table" in text
    assert "![region of attraction](../roa/none/roa.png)" in text
    assert "missing:" in text and "absent" in text
    assert "rows" in text
    missing = "\n".join(appendix_sections(out, (), tmp_path / "nope.md"))
    assert "missing:" in missing and "sim compensate-report" in missing


def test_fmt_marks_unmeasured_values():
    assert rp._fmt(None, ".3g") == "–"
    assert rp._fmt(float("nan"), ".3g") == "–"
    assert rp._fmt(1.23456, ".3g") == "1.23"


def test_report_does_not_crash_on_runs_that_did_not_settle():
    noc = _run("noc3", "none", "still moving", settling=None)
    lqr = _run("lqr", "none", "settles", energy=None, settling=None)
    cycling = _run("lqr", "classic", "limit cycle")
    cycling["outcome"].update(amplitude=None, period=None)
    fell = _run("noc3", "classic", "falls")
    fell["outcome"]["fall_time"] = None
    records = {
        "fig5_6_noc_vs_lqr": _record([noc, lqr]),
        "fig3_4_lqr_friction": _record([_run("lqr", "none", "settles"), cycling]),
        "eq19_controller": _record(
            [
                _run("eq19", "none", "settles", energy=None, settling=None),
                _run("noc3", "none", "settles", energy=None),
            ]
        ),
        "fig7_noc_friction": _record([fell]),
    }
    records["eq19_controller"]["runs"]["eq19/none"]["metrics"]["max_abs_u"] = None
    table = rp.claims(records, None, None)
    energy = _by_claim(table, "4x less")
    assert energy.verdict == "not reproduced"
    assert "settling time NOC3 – s, LQR – s" in energy.measured
    assert "limit cycle – m / – s" in _by_claim(table, "every friction model").measured
    assert "peak |u| – N" in _by_claim(table, "eq. (19)").measured
    text = rp.render_report(records, [], {}, None, "figs")
    assert "falls at – s" in text
    assert "| noc3/none | still moving (|X| = 0 m) | 1 | – |" in text  # settling time None


def test_report_uses_the_sweep_initial_angles():
    assert (rp.THETA0_LQR, rp.THETA0_NOC) == ws.THETA0
    text = rp._claim_energy(None, None).paper
    assert f"theta0 = {ws.THETA0_ENERGY:g}" in text


def test_sim_figures_writes_nothing_when_drawing_fails(tmp_path, monkeypatch):
    from hjb_paper import figures
    from hjb_paper.scenarios import load_scenario

    scenario = tmp_path / "tiny.toml"
    scenario.write_text(TINY)

    def boom(*args, **kwargs):
        raise RuntimeError("drawing failed")

    monkeypatch.setattr(figures, "render_figure", boom)
    out = tmp_path / "figs"
    with pytest.raises(RuntimeError):
        figures.write_figures([load_scenario(scenario)], out)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]


def test_report_appendix_links_the_compensation_figures_and_names_missing_ones(tmp_path):
    from hjb_paper.report import appendix_sections
    from sim.compensators import FIGURES as COMPENSATION_FIGURES

    run = tmp_path / "compensation_run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    (run / COMPENSATION_FIGURES[0][0]).write_bytes(b"png")
    out = tmp_path / "docs" / "report.md"
    text = "\n".join(appendix_sections(out, (), None, run))
    assert f"](../compensation_run/{COMPENSATION_FIGURES[0][0]})" in text
    for name, _ in COMPENSATION_FIGURES[1:]:
        assert f"missing {(run / name).as_posix()}" in text


def test_sweep_section_states_the_grid_that_was_run():
    meta = {"q_grid": {"I": [1, 1, 1, 1]}, "r_grid": [0.25], "t_final": 10.0}
    text = "\n".join(rp._sweep_section([], meta))
    assert "Grid: Q in {I} x R in {0.25}" in text


def test_sweep_section_lists_the_weights_in_the_grid_order_not_the_json_order():
    meta = {"q_grid": {"diag(1,100,1,1)": [1, 100, 1, 1], "I": [1, 1, 1, 1]}, "r_grid": [1.0]}
    text = "\n".join(rp._sweep_section([], meta))
    assert "Grid: Q in {I, diag(1,100,1,1)} x R in {1}" in text


def test_a_claim_whose_run_the_scenario_lacks_is_a_no_data_row_naming_it():
    from pathlib import Path

    records = json.loads(Path("docs/figures/results.json").read_text())["scenarios"]
    records["fig5_6_noc_vs_lqr"]["runs"].pop("noc3/none")  # e.g. names = ["noc5", "lqr"]
    energy = next(c for c in rp.claims(records) if "error energy" in c.claim)
    assert energy.reason == "no data" and "'noc3/none'" in energy.measured


@pytest.mark.parametrize(
    "document, message",
    [({"scenarios": {"x": {}}}, "lacks what the report reads"),
     ({"scenarios": []}, "must map names to scenario records")],
)  # fmt: skip
def test_malformed_results_are_one_line_and_write_nothing(tmp_path, capsys, document, message):
    results = tmp_path / "results.json"
    results.write_text(json.dumps(document))
    out = tmp_path / "report.md"
    argv = ["report", "--results", str(results), "--sweep", "", "--out", str(out), "--no-verify"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("sim: error: ") and err.count("\n") == 1 and message in err
    assert not out.exists()
