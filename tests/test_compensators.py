"""Friction compensation (issue 5): ANC estimator and frequency picker against closed-form
answers; the two readings of the ANC on the LuGre limit cycle; the LuGre observer and the
disturbance observer; CLI errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hjb_paper.cli import main
from sim.compensators import METHODS
from sim.compensators.anc import (
    NormalizedGradientEstimator,
    amplitudes_phases,
    pick_frequencies,
)
from sim.provenance import REPOSITORY

# Q = diag(100, 1, 1, 1), R = 1: LQR and NOC3 show a LuGre limit cycle (0.163 m, 3.47 s)
WEIGHTS = dict(q=(100.0, 1.0, 1.0, 1.0), r=1.0, output_step=0.01)
X0 = (0.0, 0.3488, 0.0, 0.0)


def test_gradient_estimator_recovers_amplitudes_and_phases_of_a_multisine():
    freqs, amps, phases = (0.5, 1.3), (0.3, 0.1), (0.4, -1.0)
    t = np.arange(0.0, 80.0, 0.005)
    z = sum(a * np.sin(2 * np.pi * f * t + p) for f, a, p in zip(freqs, amps, phases, strict=True))
    theta = NormalizedGradientEstimator(freqs, gamma=20.0).run(t, z)
    a_hat, p_hat = amplitudes_phases(theta[-1])
    # closed form: theta* = [A cos(phi), A sin(phi)] per frequency (eq. 20 with eq. 24)
    np.testing.assert_allclose(a_hat, amps, atol=2e-3)
    np.testing.assert_allclose(p_hat, phases, atol=2e-2)


def test_frequency_picker_finds_harmonics_of_a_multisine_within_one_bin():
    t = np.arange(0.0, 90.0, 0.005)
    f0 = 0.2885
    freqs = (f0, 3 * f0, 5 * f0, 7 * f0)
    y = sum(
        a * np.sin(2 * np.pi * f * t + 0.3 * k)
        for k, (f, a) in enumerate(zip(freqs, (0.18, 0.02, 0.004, 0.002), strict=True))
    )
    pick = pick_frequencies(t, y, 4, start=30.0)
    assert pick.resolution == pytest.approx(1 / 60.0, rel=1e-3)
    assert len(pick.frequencies) == 4
    for found, true in zip(pick.frequencies, freqs, strict=True):
        assert abs(found - true) < pick.resolution


def test_frequency_picker_rejects_a_window_too_short_to_resolve_the_spectrum():
    t = np.arange(0.0, 4.0, 0.005)
    with pytest.raises(ValueError, match="too short"):
        pick_frequencies(t, np.sin(2 * np.pi * 0.29 * t), 4, start=2.0)


@pytest.fixture(scope="module")
def identification():
    from sim.compensators.experiment import identify

    return identify("lqr", "lugre", X0, 60.0, count=4, transient=30.0, **WEIGHTS)


def test_anc_signal_cancels_the_noise_signal_but_leaves_the_cart_oscillating(identification):
    from sim.compensators.experiment import compensate, half_peak_to_peak

    run = compensate(
        "anc-signal",
        "lqr",
        "lugre",
        X0,
        60.0,
        transient=30.0,
        feed_controller=False,
        identification=identification,
        **WEIGHTS,
    )
    noise_amp = half_peak_to_peak(identification.t, identification.noise, 30.0)
    residual = run.metrics()["cancellation_residual"]
    assert noise_amp > 0.1  # the LuGre limit cycle is there
    assert residual < 0.02 * noise_amp
    assert run.signal_amplitude < 0.02 * noise_amp
    # physical amplitude unchanged: nothing physical acted
    assert run.physical_amplitude == pytest.approx(identification.uncompensated_amplitude, rel=1e-6)


def test_anc_signal_fed_to_the_controller_does_not_reduce_the_physical_oscillation(
    identification,
):
    from sim.compensators.experiment import compensate

    run = compensate(
        "anc-signal",
        "lqr",
        "lugre",
        X0,
        60.0,
        transient=30.0,
        identification=identification,
        **WEIGHTS,
    )
    assert run.physical_amplitude > 0.5 * identification.uncompensated_amplitude


def test_lugre_observer_with_true_parameters_removes_the_limit_cycle(identification):
    from sim.compensators.experiment import compensate

    assert identification.with_friction.metrics["limit_cycle"]["present"]
    observer = compensate("lugre-observer", "lqr", "lugre", X0, 60.0, transient=30.0, **WEIGHTS)
    dob = compensate("dob", "lqr", "lugre", X0, 60.0, transient=30.0, **WEIGHTS)
    print(
        f"LQR alone {identification.uncompensated_amplitude:.3g} m, LuGre observer "
        f"{observer.physical_amplitude:.3g} m, dob {dob.physical_amplitude:.3g} m"
    )
    assert observer.physical_amplitude < 1e-4
    assert not observer.result.metrics["limit_cycle"]["present"]
    assert dob.physical_amplitude < 0.1 * identification.uncompensated_amplitude


@pytest.mark.parametrize(
    "args, message",
    [
        (["--method", "bogus"], "unknown method"),
        (["--method", "anc-signal", "--count", "0"], "--count: must be >= 1"),
        (["--method", "anc-signal", "--count", "2.5"], "--count: expected 1 integer"),
        (["--method", "anc-signal", "--gamma", "0"], "--gamma: must be > 0"),
        (["--method", "anc-force", "--gamma", "-2"], "--gamma: must be > 0"),
        (["--method", "dob", "--parameter-error", "nan"], "--parameter-error: must be finite"),
        (["--method", "dob", "--dob-bandwidth", "inf"], "--dob-bandwidth: must be finite"),
        (["--method", "anc-signal", "--t-final", "4"], "too short"),
        (
            ["--method", "lugre-observer", "--friction", "dahl", "--t-final", "2"],
            "needs the LuGre parameters; friction is Dahl",
        ),
    ],
)
def test_compensate_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    code = main(["compensate", "--controller", "lqr", "--out", str(out), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("sim: error: ") and message in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_compensate_writes_metrics_and_figures(tmp_path):
    import json

    out = tmp_path / "run"
    assert (
        main(
            [
                "compensate",
                "--method",
                "coulomb-ff",
                "--controller",
                "lqr",
                "--t-final",
                "20",
                "--output-step",
                "0.01",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert math.isfinite(metrics["physical_amplitude"])
    assert (out / "fig13_position.png").stat().st_size > 0
    # the artefact folders (inside the repository) are recorded relative to its root; a
    # controller synthesised into the cache by its spec and coefficients digest, no folder
    config = json.loads((out / "config.json").read_text())
    artifacts = config["artifacts"]
    folder = artifacts["dynamics"]["folder"]
    assert not folder.startswith("/") and (REPOSITORY / folder).is_dir()
    if config["controller"]["synthesized"]:
        assert "controllers/" not in json.dumps(config) and "folder" not in artifacts["controller"]
        assert artifacts["controller"]["spec"]["degree"] == 1
        assert list(artifacts["controller"]["sha256"]) == ["sipc_lqr.coefficients.json"]
    else:
        folder = artifacts["controller"]["folder"]
        assert not folder.startswith("/") and (REPOSITORY / folder).is_dir()
    # the trajectory table is the run's npz columns, at full precision (sim.output's writer)
    header = (out / "trajectory.csv").read_text().split("\n", 1)[0].split(",")
    table = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    with np.load(out / "trajectory.npz") as npz:
        for name in ("t", "X", "compensator_force"):
            assert np.array_equal(table[:, header.index(name)], npz[name])


def test_a_cached_controller_is_recorded_by_spec_and_coefficients_digest(tmp_path):
    from sim.provenance import CACHED, portable

    root = tmp_path / "repo"
    folder = str(root / ".cache" / "controllers" / "54facfeef622f288")
    spec = {"plant": "sipc", "name": "sipc_noc3", "degree": 3, "method": "albrekht", "Q": [[100.0]]}
    spec["R"] = [[1.0]]
    digests = {f"sipc_noc3{ext}": "ab" for ext in (".c", ".h", ".casadi", ".coefficients.json")}
    config = {
        "controller": {**spec, "folder": folder, "synthesized": True, "K": [1.0]},
        "artifacts": {
            "controller": {"folder": folder, "sha256": digests},
            "dynamics": {"folder": str(root / "generated"), "sha256": {"d.c": "cd"}},
        },
    }
    out = portable(config, root)
    assert out["controller"] == {**config["controller"], "folder": CACHED}
    assert out["artifacts"]["controller"] == {
        "cache": CACHED,
        "spec": spec,
        "sha256": {"sipc_noc3.coefficients.json": "ab"},
    }
    assert out["artifacts"]["dynamics"]["folder"] == "generated"
    assert config["artifacts"]["controller"]["folder"] == folder  # the input is left alone
    # a controller of the generated folder keeps its folder and every digest
    config["controller"]["synthesized"] = False
    assert portable(config, root)["artifacts"]["controller"]["sha256"] == digests


def test_config_paths_inside_the_root_become_relative_and_outside_stay_absolute(tmp_path):
    from sim.provenance import relative_paths

    root = tmp_path / "repo"
    outside = str(tmp_path / "elsewhere" / "generated")
    config = {
        "artifacts": {"folder": str(root / ".cache" / "controllers" / "ab12")},
        "folders": [str(root), outside, "generated"],
        "t_final": 20.0,
        "message": "x0 = /not/a/path?",
    }
    assert relative_paths(config, root) == {
        "artifacts": {"folder": ".cache/controllers/ab12"},
        "folders": [".", outside, "generated"],
        "t_final": 20.0,
        "message": "x0 = /not/a/path?",
    }


# ----------------------------------------------------------------------------- report verdict


def _rows(controller, base, sig_phys, sig_signal, *, fed=None, force=None, obs=None, dob=None):
    from hjb_paper.compensation_report import Row

    def row(label, method, phys, signal=None, status="ok"):
        return Row(label, method, controller, status, phys, signal, "-", "")

    rows = [
        row("none", "none", base),
        row("anc-signal (signal only)", "anc-signal", sig_phys, sig_signal),
    ]
    if fed is not None:
        rows.append(row("anc-signal (SNS fed to controller)", "anc-signal", fed, fed))
    if force is not None:
        rows.append(row("anc-force (filtered-x, re-identified)", "anc-force", force))
    if obs is not None:
        rows.append(row("lugre-observer", "lugre-observer", obs))
    if dob is not None:
        rows.append(row("dob", "dob", dob))
    return rows


def test_compensation_verdict_signal_only_is_computed_from_the_rows():
    from hjb_paper.compensation_report import assess, comparison_markdown

    rows = _rows("lqr", 0.16, 0.16, 1e-3, fed=0.3, force=0.15, obs=1e-6, dob=2e-5)
    rows += _rows("noc3", 0.16, 0.17, 1.2e-3)
    a = assess(rows)
    assert a.verdict == "signal only"
    assert a.signal_factor["lqr"] == pytest.approx(160)
    assert a.noc == "noc3" and a.noc_lqr_signal == pytest.approx(1.2)
    assert [label for _, label, _, _ in a.removed] == ["lugre-observer", "dob"]
    text = comparison_markdown(rows)
    assert "reproduced only as a signal-level reduction" in text
    assert "ratio 1.2, does not hold" in text
    assert "larger (x 1.9) with lqr" in text  # SNS fed to the controller
    assert "lugre-observer with lqr" in text


def test_compensation_verdict_physical_reduction_and_50_percent_improvement():
    """The physical reading rests on the rows whose SNS acts on the loop (fed, force): the
    signal-only row leaves the cart as it is by construction, whatever the estimator does."""
    from hjb_paper.compensation_report import assess, comparison_markdown

    rows = _rows("lqr", 0.16, 0.16, 1e-3, fed=1e-5, force=2e-3)
    rows += _rows("noc3", 0.16, 0.16, 4e-4, fed=3e-3, force=4e-6)
    a = assess(rows)
    assert a.verdict == "physical"
    assert a.acting_factor["lqr"] == pytest.approx(0.16 / 1e-5)
    assert a.acting_factor["noc3"] == pytest.approx(0.16 / 4e-6)
    assert a.noc_lqr_signal == pytest.approx(0.4) and a.noc_lqr_physical == pytest.approx(1.0)
    text = comparison_markdown(rows)
    assert "ANC reduces the physical limit cycle" in text
    assert "signal-level" not in text
    assert "ratio 0.4, holds" in text


def test_compensation_verdict_is_signal_only_when_the_acting_rows_do_not_reduce_the_cart():
    from hjb_paper.compensation_report import Row, assess, comparison_markdown

    rows = _rows("lqr", 0.16, 0.16, 1e-3, fed=0.15, force=0.02)  # force: a factor 8 only
    a = assess(rows)
    assert a.verdict == "signal only" and a.acting_factor["lqr"] == pytest.approx(8.0)
    fell = Row("anc-signal (SNS fed to controller)", "anc-signal", "lqr", "fell", 9.4, 9.4,
               "-", "")  # fmt: skip
    rows = [r for r in rows if r.label != fell.label] + [fell]
    text = comparison_markdown(rows)
    assert "physical motion fell with lqr" in text  # a fall is said, not given as a ratio
    assert assess(rows).acting_factor["lqr"] == pytest.approx(8.0)  # the fall does not count


def test_compensation_report_survives_missing_rows_zero_and_nan_amplitudes():
    from hjb_paper.compensation_report import Row, assess, comparison_markdown

    rows = [
        Row("anc-signal (signal only)", "anc-signal", "lqr", "ok", 0.1, 0.0, "-", ""),
        Row("dob", "dob", "lqr", "fell", math.nan, None, "-", ""),
        Row("none", "none", "noc3", "ok", 0.1, None, "-", ""),
        Row("anc-signal (signal only)", "anc-signal", "noc3", "ok", 0.1, 0.0, "-", ""),
    ]
    assert assess(rows).verdict == "no data"
    text = comparison_markdown(rows)
    assert "not tested" in text and "No method brings" in text
    assert comparison_markdown([]).startswith("## Friction compensation")


def test_compensation_header_states_the_actual_x0_and_friction():
    from hjb_paper.compensation_report import comparison_markdown

    rows = _rows("lqr", 0.02, 0.02, 1e-4)
    text = comparison_markdown(rows, x0=(0.0, 0.2, 0.0, 0.0), friction="classic", t_final=60)
    assert "Friction `classic`" in text and "x0 = [0, 0.2, 0, 0]" in text and "60 s" in text
    assert "0.3488" not in text and "LuGre friction" not in text


def test_coulomb_feedforward_works_under_static_friction_models():
    from sim.compensators.baselines import CoulombViscousFeedforward
    from sim.compensators.experiment import build
    from sim.simulate import prepare

    for friction in ("classic", "exponential", "lugre"):
        setup = prepare("lqr", friction, X0, 1.0)
        for error in (0.0, 0.2, -0.2):
            comp = build("coulomb-ff", setup, error=error)
            assert isinstance(comp, CoulombViscousFeedforward)
            assert comp.Fc == pytest.approx(setup.friction.Fc * (1 + error))
            assert comp.Fv == pytest.approx(setup.friction.Fv * (1 + error))
    with pytest.raises(ValueError, match="LuGre"):
        build("lugre-observer", prepare("lqr", "classic", X0, 1.0))
    with pytest.raises(ValueError, match="Fc, Fv"):
        build("coulomb-ff", prepare("lqr", "none", X0, 1.0))


def test_comparison_row_of_a_variant_that_cannot_run_says_why_and_is_strict_json():
    import json
    from dataclasses import asdict

    from hjb_paper.compensation_report import VARIANTS, comparison
    from sim.atomic import json_text

    variants = [v for v in VARIANTS if v[0] in ("lugre-observer", "coulomb-ff +20 %")]
    rows = comparison(("lqr",), friction="classic", t_final=4.0, jobs=1, variants=variants,
                      output_step=0.01)  # fmt: skip
    by = {row.label: row for row in rows}
    assert by["lugre-observer"].status == "not run"
    assert "LuGre" in by["lugre-observer"].notes
    assert by["coulomb-ff +20 %"].status == "ok"
    doc = json.loads(json_text([asdict(r) for r in rows]))
    assert doc[[r["label"] for r in doc].index("lugre-observer")]["physical_amplitude"] is None


def test_parameter_figure_survives_fewer_frequencies_than_sinusoids(tmp_path):
    from types import SimpleNamespace

    from sim.compensators.output import _figures

    t = np.linspace(0.0, 1.0, 11)
    result = SimpleNamespace(t=t, x=np.zeros((t.size, 4)), state_names=("X", "theta", "v", "w"),
                             config={"plant": {"units": {"X": "m"}}})  # fmt: skip
    run = SimpleNamespace(
        result=result,
        position=0,
        identification=None,
        signals={"theta": np.ones((t.size, 4))},  # two sinusoids
        options={"frequencies": [0.3]},  # one frequency known
        method="anc-force",
        controller="lqr",
    )
    _figures(tmp_path, run)
    assert (tmp_path / "fig14_15_parameters.png").exists()


def test_a_written_config_leaves_out_the_solvers_step_counts():
    """The kernel's step counts follow libm's last bits (test_generated_on_any_cpu): they stay
    in result.config but not in the committed config.json."""
    from sim.provenance import portable

    config = {"solver": {"method": "dopri5", "counts": {"steps": 25200, "rejected": 562}}}
    out = portable(config)
    assert out["solver"] == {"method": "dopri5"}
    assert config["solver"]["counts"] == {"steps": 25200, "rejected": 562}  # input unchanged


def test_compensate_on_a_furuta_goes_by_its_manifest_not_the_sipcs_defaults(tmp_path, capsys):
    """``sim compensate`` on another plant (synth design --plant furuta): without ``--x0`` it
    starts from the manifest's initial_state, and the Furuta declares none: one line, nothing
    written (the SIPC's x0 was the default before); without ``--q``/``--r`` it takes the
    folder's own controller (no SIPC weights are synthesised); the trajectory's columns are
    the Furuta's states, inputs and contacts."""
    import json

    from sim.cli import main as sim_main
    from sim.facts import plant_facts
    from synth.cli import main as synth

    folder = tmp_path / "furuta"
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(folder)]) == 0
    facts = plant_facts(folder, "furuta")
    out = tmp_path / "run"
    argv = ["compensate", "--generated", str(folder), "--controller", "furuta_lqr",
            "--method", "coulomb-ff", "--friction", "arm=classic", "--friction-param",
            "arm.Fc=0.003", "--friction-param", "arm.Fv=0.0001", "--t-final", "2",
            "--output-step", "0.01", "--out", str(out)]  # fmt: skip
    capsys.readouterr()
    assert sim_main(argv) == 2 and not out.exists()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "furuta declares no initial_state: give x0" in err
    x0 = (0.0, 0.2, 0.0, 0.0)
    assert sim_main([*argv, "--x0", ",".join(map(str, x0))]) == 0
    header = (out / "trajectory.csv").read_text().split("\n", 1)[0].split(",")
    contacts = [f"friction_{c}" for c in facts.contact_names]
    assert header[: 1 + facts.n + facts.m + facts.k] == [
        "t",
        *facts.state_names,
        *facts.input_names,
        *contacts,
    ]
    assert "X" not in header
    with np.load(out / "trajectory.npz") as npz:
        assert [float(npz[name][0]) for name in facts.state_names] == list(x0)
    config = json.loads((out / "config.json").read_text())
    assert not config["controller"]["synthesized"]


def _setup(contacts, rhs):
    """A loop of two states ``q, v`` and one input ``F`` with the contacts at ``v``."""
    from types import SimpleNamespace

    names = ("q", "v")
    facts = SimpleNamespace(
        name="toy", n=2, m=1, k=len(contacts), state_names=names,
        contacts=[SimpleNamespace(velocity_index=1, velocity="v") for _ in contacts],
        state_index=names.index, input_index=("F",).index,
    )  # fmt: skip
    return SimpleNamespace(facts=facts, plant=SimpleNamespace(facts=facts, rhs=rhs))


def test_a_run_reports_the_contacts_position_else_the_measured_state():
    """Every method reports the amplitude of the first contact's position (q, whose rate is
    its velocity v); where there is none (no kinematic row, no contact) the measured state."""
    from sim.compensators.experiment import _position

    mechanical = _setup(["joint"], lambda t, x, u, f: np.array([x[1], -x[0]]))
    assert {_position(mechanical, m, None, None) for m in METHODS if m != "none"} == {0}
    assert _position(mechanical, "dob", "v", "F") == 0
    assert _position(mechanical, "anc-signal", "v", None) == 1  # the ANC's measured state
    first_order = _setup(["joint"], lambda t, x, u, f: -x)  # no q' = v row
    assert _position(first_order, "dob", None, None) == 1  # the contact's velocity
    assert _position(_setup([], lambda t, x, u, f: -x), "dob", "q", None) == 0
    with pytest.raises(ValueError, match="has no contact; name the measured state"):
        _position(_setup([], lambda t, x, u, f: -x), "dob", None, None)
    with pytest.raises(ValueError, match="no state of plant toy has the rate v"):
        _position(first_order, "anc-force", None, None)
