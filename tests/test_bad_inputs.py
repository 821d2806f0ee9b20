"""A corpus of bad inputs (issue 11): every one is refused the same way, before any work.

Command lines: exit code 2, exactly one line ``synth: error: ...`` / ``sim: error: ...`` on
stderr naming the problem (and, for a size, its limit), nothing written. The Python API: the
named exception, with the same message. Inputs are the ones a probe found handled badly
(a traceback, a hang, a false status or files written) and their neighbours.
"""

import json
import warnings

import numpy as np
import pytest
import sympy as sp

import synth
from hjb_paper.cli import main as sim_main
from synth.cli import main as synth_main

DEEP_TOML = "a = " + "[" * 5000 + "]" * 5000 + '\nout = "x"\n'
DEEP_INLINE_TOML = "a = " + "{b = " * 3000 + "1" + "}" * 3000 + '\nout = "x"\n'
DEEP_JSON = "[" * 5000 + "]" * 5000

#: Input files each case may name as IN/<file>.
FILES = {
    "deep.toml": DEEP_TOML,
    "deep_inline.toml": DEEP_INLINE_TOML,
    "deep.json": DEEP_JSON,
    "deep_object.json": '{"a": ' * 3000 + "1" + "}" * 3000,
    "deep_generated/manifest.json": DEEP_JSON,
    "degree50.toml": 'out = "x"\ndegree = 50\n',
    "degree_text.toml": 'out = "x"\ndegree = "3"\n',
    "negative_mass.toml": 'out = "x"\n[parameters]\nM2 = -0.21\n',
    "unknown_key.toml": 'out = "x"\nweights = 1\n',
    "runs_huge.toml": "[sweep]\nruns = 1000000000000\n",
    "runs_zero.toml": "[sweep]\nruns = 0\n",
    "sweep_atol.toml": "[sweep]\nruns = 2\n[solver]\natol = 1e300\n",
    "sweep_rtol.toml": "[sweep]\nruns = 2\n[solver]\nrtol = 1e-30\n",
    "sweep_steps.toml": "[sweep]\nruns = 2\n[solver]\nmax_steps = 1e300\n",
    "sweep_contact.toml": '[sweep]\nruns = 2\n[parameters]\nfriction = {wheel = "lugre"}\n',
    "sweep_contact_model.toml": '[sweep]\nruns = 2\n[parameters]\nfriction = {cart = "glue"}\n',
    "sweep_contact_param.toml": "[sweep]\nruns = 2\n[parameters]\ncart = {sigma9 = 1.0}\n",
    "no_manifest/notes.txt": "a folder synth did not write\n",
    # a folder of another plant, with one controller (its files are never reached)
    "other_plant/manifest.json": json.dumps(
        {
            "plants": {
                "vdp": {
                    "name": "vdp",
                    "states": [{"name": "x1"}, {"name": "x2"}],
                    "inputs": [{"name": "u"}],
                    "parameters": [],
                    "contacts": [],
                    "failure": None,
                    "initial_state": None,
                }
            },
            "specs": [
                {
                    "kind": "controller",
                    "name": "vdp_lqr",
                    "plant": "vdp",
                    "degree": 1,
                    "Q": [[1.0, 0.0], [0.0, 1.0]],
                    "R": [[1.0]],
                    "parameters": {},
                }
            ],
            "files": {},
        }
    ),
}


def _coefficients(**changes) -> str:
    """A small valid coefficients document with ``changes`` to its feedback terms."""
    doc = {
        "name": "c",
        "plant": "sipc",
        "degree": 1,
        "method": "albrekht",
        "state_names": ["X", "theta", "Xdot", "thetadot"],
        "feedback": {"u": {"1,0,0,0": 1.0, **changes}},
    }
    return json.dumps(doc)


FILES["exponent_overflow.coefficients.json"] = _coefficients(**{"60,60,60,60": 1.0})
FILES["negative_exponent.coefficients.json"] = _coefficients(**{"-1,0,0,2": 1.0})
FILES["text_coefficient.coefficients.json"] = _coefficients(**{"0,1,0,0": "1.0"})

SYNTH_CASES = {
    "degree_negative": (["sipc", "--degree", "-1"], "degree must be an integer from 1 to 12"),
    "degree_zero": (["sipc", "--degree", "0"], "from 1 to 12"),
    "degree_above_limit": (["sipc", "--degree", "13"], "from 1 to 12"),
    "degree_not_integer": (["sipc", "--degree", "2.5"], "invalid int value"),
    "mass_negative": (["sipc", "--param", "M2=-0.21"], "M2 is declared positive"),
    "mass_zero": (["sipc", "--param", "M1=0"], "M1 is declared positive"),
    "gravity_negative": (["sipc", "--param", "g=-9.81"], "g is declared positive"),
    "length_negative": (["sipc", "--param", "l=-0.3"], "l is declared positive"),
    "viscous_negative": (
        ["sipc", "--plant", "sipc_viscous", "--param", "Fv=-3"],
        "Fv is declared nonnegative",
    ),
    "param_not_number": (["sipc", "--param", "M2=abc"], "M2 takes one number"),
    "param_unknown": (["sipc", "--param", "Z=1"], "unknown parameter"),
    "param_nan": (["sipc", "--param", "M2=nan"], "must be finite"),
    "q_overflow": (["sipc", "--q", "1e300,1,1,1"], "Riccati"),
    "q_count": (["sipc", "--q", "1,1,1"], "Q needs 4 diagonal entries"),
    "q_negative": (["sipc", "--q", "-1,1,1,1"], "positive semidefinite"),
    "r_zero": (["sipc", "--r", "0"], "positive definite"),
    "name_keyword": (["sipc", "--name", "double"], "reserved in C"),
    "name_not_identifier": (["sipc", "--name", "1x"], "C identifier"),
    "method_unknown": (["sipc", "--method", "eq20"], "unknown method"),
    "config_deep_array": (["--config", "IN/deep.toml"], "nested deeper than 32 levels"),
    "config_deep_table": (["--config", "IN/deep_inline.toml"], "nested deeper than 32 levels"),
    "config_degree_50": (["--config", "IN/degree50.toml"], "from 1 to 12"),
    "config_degree_text": (["--config", "IN/degree_text.toml"], "'degree' must be a int"),
    "config_negative_mass": (["--config", "IN/negative_mass.toml"], "declared positive"),
    "config_unknown_key": (["--config", "IN/unknown_key.toml"], "unknown key(s) weights"),
    "show_deep_json": (["show", "IN/deep.json"], "nested deeper than 32 levels"),
    "show_deep_object": (["show", "IN/deep_object.json"], "nested deeper than 32 levels"),
    "show_exponent_overflow": (
        ["show", "IN/exponent_overflow.coefficients.json"],
        "degree 240 exceeds 12",
    ),
    "show_negative_exponent": (
        ["show", "IN/negative_exponent.coefficients.json"],
        "exponents >= 0",
    ),
    "show_text_coefficient": (["show", "IN/text_coefficient.coefficients.json"], "not a number"),
    "show_missing": (["show", "IN/absent"], "cannot read"),
}

SIM_CASES = {
    "atol_huge": (["run", "--atol", "1e300"], "atol must be in [1e-16, 0.01]"),
    "atol_tiny": (["run", "--atol", "1e-300"], "atol must be in [1e-16, 0.01]"),
    "rtol_one": (["run", "--rtol", "1"], "rtol must be in [1e-14, 0.01]"),
    "rtol_tiny": (["run", "--rtol", "1e-20"], "rtol must be in [1e-14, 0.01]"),
    "output_step_tiny": (["run", "--output-step", "1e-300"], "output rows"),
    "friction_unknown": (["run", "--friction", "teflon"], "teflon"),
    "x0_nan": (["run", "--x0", "nan,0,0,0"], "must be finite"),
    "x0_length": (["run", "--x0", "0,0.1,0"], "x0 must have 4 entries (X, theta, Xdot, thetadot)"),
    "friction_unknown_contact": (["run", "--friction", "wheel=lugre"], "no contact 'wheel'"),
    "friction_unknown_model_at_contact": (["run", "--friction", "cart=teflon"], "'teflon'"),
    "friction_contact_twice": (["run", "--friction", "cart=none,cart=lugre"], "given twice"),
    "friction_param_other_contact": (
        ["run", "--friction-param", "wheel.Fc=0.1"],
        "friction_params: plant sipc has no contact 'wheel' (contacts: cart)",
    ),
    "friction_param_not_of_the_model": (
        ["run", "--friction", "cart=classic", "--friction-param", "cart.sigma0=3"],
        "has no parameter sigma0",
    ),
    "friction_param_mixed_forms": (
        ["run", "--friction-param", "cart.Fc=0.1", "--friction-param", "Fv=1"],
        "name every contact",
    ),
    "parameter_scale_unknown": (
        ["run", "--parameter-scale", "mass=1.2"],
        "unknown parameter scale 'mass' for plant sipc (parameters: M1, M2, l, g)",
    ),
    "parameter_unknown": (["run", "--param", "L=0.3"], "unknown parameter 'L'"),
    "generated_without_manifest": (
        ["run", "--generated", "IN/no_manifest"],
        "manifest.json is missing",
    ),
    "controller_the_folder_does_not_hold": (
        ["run", "--generated", "IN/other_plant", "--controller", "noc3", "--friction", "none"],
        "no controller 'noc3' (plant vdp, degree 3, these weights) in ",
    ),
    "controller_of_another_plant": (
        ["run", "--generated", "IN/other_plant", "--controller", "sipc_noc3"],
        "unknown controller 'sipc_noc3'",
    ),
    "generated_deep_manifest": (
        ["run", "--generated", "IN/deep_generated", "--t-final", "1"],
        "nested deeper than 32 levels",
    ),
    "sweep_deep_config": (["sweep", "IN/deep.toml"], "nested deeper than 32 levels"),
    "sweep_runs_huge": (["sweep", "IN/runs_huge.toml"], "at most 1000000 (MAX_RUNS)"),
    "sweep_runs_zero": (["sweep", "IN/runs_zero.toml"], "must be >= 1"),
    "sweep_atol": (["sweep", "IN/sweep_atol.toml"], "solver.atol must be in"),
    "sweep_rtol": (["sweep", "IN/sweep_rtol.toml"], "solver.rtol must be in"),
    "sweep_max_steps": (["sweep", "IN/sweep_steps.toml"], "solver.max_steps: at most 1e+08"),
    "figures_deep_scenario": (["figures", "--scenario", "IN/deep.toml"], "nested deeper"),
    "sweep_unknown_contact": (["sweep", "IN/sweep_contact.toml"], "unknown friction.wheel"),
    "sweep_contact_model": (
        ["sweep", "IN/sweep_contact_model.toml"],
        "friction 'glue' is not one the compiled engine runs",
    ),
    "sweep_contact_param": (["sweep", "IN/sweep_contact_param.toml"], "unknown cart.sigma9"),
    "roa_unknown_contact": (
        ["roa", "--friction", "wheel=lugre"],
        "friction: plant sipc has no contact 'wheel' (contacts: cart)",
    ),
    "roa_unknown_model": (["roa", "--friction", "cart=glue"], "got 'glue'"),
    "roa_unknown_param": (
        ["roa", "--friction", "cart=classic", "--friction-param", "cart.sigma0=1"],
        "friction at contact cart: friction model 'classic' has no parameter sigma0",
    ),
    "roa_param_of_another_contact": (
        ["roa", "--friction-param", "arm.Fc=1"],
        "friction_params: plant sipc has no contact 'arm'",
    ),
    "roa_grid_huge": (["roa", "--grid", "100000,100000"], "(MAX_GRID_POINTS)"),
    "roa_grid_one": (["roa", "--grid", "1,5"], "must be >= 2"),
    "roa_workers_huge": (["roa", "--workers", "100000"], "--workers: must be <= 256"),
    "anc_count_huge": (
        ["compensate", "--method", "anc-signal", "--count", "1000000000", "--t-final", "1"],
        "--count: must be <= 64",
    ),
    "compensator_unknown_state": (
        ["compensate", "--method", "coulomb-ff", "--measure", "Q", "--t-final", "1"],
        "plant sipc has no state 'Q'",
    ),
    "compensator_unknown_input": (
        ["compensate", "--method", "dob", "--input", "Vm", "--t-final", "1"],
        "plant sipc has no input 'Vm'",
    ),
    "compensator_measures_no_contact_velocity": (
        ["compensate", "--method", "coulomb-ff", "--measure", "thetadot", "--t-final", "1"],
        "the measured state thetadot is no contact's velocity",
    ),
    "dob_bandwidth_huge": (
        ["compensate", "--method", "dob", "--dob-bandwidth", "1e300", "--t-final", "1"],
        "DOB bandwidth must be in (0, 100000] rad/s (MAX_BANDWIDTH)",
    ),
    "dob_bandwidth_negative": (
        ["compensate", "--method", "dob", "--dob-bandwidth", "-1"],
        "must be > 0",
    ),
    "report_jobs_huge": (["compensate-report", "--jobs", "100000"], "--jobs: must be <= 256"),
}


@pytest.fixture
def inputs(tmp_path):
    """The input files in ``tmp_path/in``; returns a function that resolves ``IN/...``."""
    folder = tmp_path / "in"
    folder.mkdir()
    for name, text in FILES.items():
        (folder / name).parent.mkdir(exist_ok=True)
        (folder / name).write_text(text)

    def resolve(argv):
        return [a.replace("IN/", f"{folder}/") for a in argv]

    return resolve


def _listing(root):
    return sorted((p.relative_to(root), p.stat().st_size) for p in root.rglob("*"))


def _one_line(capsys, prefix: str, needle: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err[:2000]
    assert lines[0].startswith(prefix) and needle in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("argv, needle", SYNTH_CASES.values(), ids=SYNTH_CASES)
def test_synth_refuses_with_one_line_and_writes_nothing(tmp_path, capsys, inputs, argv, needle):
    argv = inputs(argv)
    if argv[0] == "sipc":
        argv += ["--out", str(tmp_path / "out")]
    before = _listing(tmp_path)
    assert synth_main(argv) == 2
    _one_line(capsys, "synth: error: ", needle)
    assert _listing(tmp_path) == before


@pytest.mark.parametrize("argv, needle", SIM_CASES.values(), ids=SIM_CASES)
def test_sim_refuses_with_one_line_and_writes_nothing(tmp_path, capsys, inputs, argv, needle):
    argv = inputs(argv)
    out = "--out" if argv[0] != "compensate-report" else "--out"
    argv += [out, str(tmp_path / ("out.md" if argv[0] == "compensate-report" else "out"))]
    before = _listing(tmp_path)
    assert sim_main(argv) == 2
    _one_line(capsys, "sim: error: ", needle)
    assert _listing(tmp_path) == before


def test_weights_near_overflow_give_the_error_and_no_warning(tmp_path, capsys):
    """``--q 1e300`` made scipy print RuntimeWarnings before the error line."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning would escape main as an exception
        assert synth_main(["sipc", "--q", "1e300,1,1,1", "--out", str(tmp_path / "o")]) == 2
    _one_line(capsys, "synth: error: ", "Riccati")


# ------------------------------------------------------------------------------ the API

X, U = sp.symbols("x u")
M = sp.Symbol("m", positive=True)
C = sp.Symbol("c", nonnegative=True)
N = sp.Symbol("n", nonzero=True)
PAYLOAD = "__import__('os').system('touch PWNED') or x + u"


def _sipc():
    return synth.plants.sipc()


def _chain(n: int):
    """``x_i' = x_{i+1}``, ``x_n' = u``: n states, cheap to build."""
    xs = sp.symbols(f"x0:{n}")
    return synth.Plant(xs, [U], [*xs[1:], U])


API_CASES = {
    "rhs_string_payload": (lambda: synth.Plant([X], [U], [PAYLOAD]), "PlantError", "strings"),
    "rhs_string": (lambda: synth.Plant([X], [U], "x + u"), "PlantError", "strings"),
    "rhs_nested_string": (lambda: synth.Plant([X], [U], [["x + u"]]), "PlantError", "strings"),
    "rhs_bytes": (lambda: synth.Plant([X], [U], [b"x + u"]), "PlantError", "strings"),
    "rhs_object": (lambda: synth.Plant([X], [U], [object()]), "PlantError", "sympy expressions"),
    "state_string": (lambda: synth.Plant(["x"], [U], [X + U]), "PlantError", "Symbols"),
    "default_negative": (
        lambda: synth.Plant([X], [U], [M * X + U], {M: -1.0}),
        "PlantError",
        "m is declared positive",
    ),
    "default_negative_nonnegative": (
        lambda: synth.Plant([X], [U], [C * X + U], {C: -1.0}),
        "PlantError",
        "c is declared nonnegative",
    ),
    "default_zero_nonzero": (
        lambda: synth.Plant([X], [U], [N * X + U], {N: 0.0}),
        "PlantError",
        "n is declared nonzero",
    ),
    "default_bool": (
        lambda: synth.Plant([X], [U], [M * X + U], {M: True}),
        "PlantError",
        "must be numbers",
    ),
    "typical_not_a_state": (
        lambda: synth.Plant([X], [U], [X + U], typical={U: 1.0}),
        "PlantError",
        "typical",
    ),
    "typical_zero": (
        lambda: synth.Plant([X], [U], [X + U], typical={X: 0.0}),
        "PlantError",
        "typical",
    ),
    "taylor_string": (
        lambda: synth.taylor.taylor_terms([PAYLOAD], [X, U], 2),
        "PlantError",
        "strings",
    ),
    "degree_50": (
        lambda: synth.synthesize(_sipc(), np.eye(4), [[1.0]], 50),
        "SynthesisError",
        "from 1 to 12",
    ),
    "degree_zero": (
        lambda: synth.synthesize(_sipc(), np.eye(4), [[1.0]], 0),
        "SynthesisError",
        "from 1 to 12",
    ),
    "degree_negative": (
        lambda: synth.synthesize(_sipc(), np.eye(4), [[1.0]], -1),
        "SynthesisError",
        "from 1 to 12",
    ),
    "degree_float": (
        lambda: synth.synthesize(_sipc(), np.eye(4), [[1.0]], 2.5),
        "SynthesisError",
        "must be an integer",
    ),
    "degree_bool": (
        lambda: synth.synthesize(_sipc(), np.eye(4), [[1.0]], True),
        "SynthesisError",
        "must be an integer",
    ),
    "degree_too_many_terms": (
        lambda: synth.synthesize(_chain(12), np.eye(12), [[1.0]], 10),
        "SynthesisError",
        "(MAX_TERMS)",
    ),
    "plant_name": (
        lambda: synth.synthesize("sipc", np.eye(4), [[1.0]], 3),
        "SynthesisError",
        "synth.Plant",
    ),
    "parameter_negative": (
        lambda: synth.synthesize(_sipc(), np.eye(4), [[1.0]], 3, parameters={"M2": -0.21}),
        "PlantError",
        "M2 is declared positive",
    ),
    "parameter_string": (
        lambda: synth.synthesize(_sipc(), np.eye(4), [[1.0]], 3, parameters={"M2": "0.2"}),
        "PlantError",
        "must be a number",
    ),
    "parameter_nan": (
        lambda: synth.synthesize(_sipc(), np.eye(4), [[1.0]], 3, parameters={"M2": np.nan}),
        "PlantError",
        "must be finite",
    ),
}


def _sim_cases():
    import sim
    from sim import roa, sweep
    from sim.compensators.baselines import DisturbanceObserver
    from sim.compiled import linearize, run_compiled
    from synth import datafile

    x0 = (0.0, 0.3, 0.0, 0.0)
    return {
        "friction_none": (lambda: sim.simulate("lqr", None, x0, 1.0), "ValueError", "got None"),
        "friction_number": (lambda: sim.simulate("lqr", 0.4, x0, 1.0), "ValueError", "got 0.4"),
        "simulate_atol": (
            lambda: sim.simulate("lqr", "none", x0, 1.0, atol=1e300),
            "ValueError",
            "atol must be in [1e-16, 0.01]",
        ),
        "simulate_rtol": (
            lambda: sim.simulate("lqr", "none", x0, 1.0, rtol=0.5),
            "ValueError",
            "rtol must be in [1e-14, 0.01]",
        ),
        "simulate_bound_zero": (
            lambda: sim.simulate("lqr", "none", x0, 1.0, bound=0.0),
            "ValueError",
            "bound must be > 0",
        ),
        "simulate_bound_nan": (
            lambda: sim.simulate("lqr", "none", x0, 1.0, bound=np.nan),
            "ValueError",
            "bound must be > 0",
        ),
        "compiled_atol": (
            lambda: run_compiled("lqr", x0, t_final=1.0, friction="none", atol=1e300),
            "ValueError",
            "atol must be in",
        ),
        "compiled_bound": (
            lambda: run_compiled("lqr", x0, t_final=1.0, friction="none", bound=-1.0),
            "ValueError",
            "bound must be > 0",
        ),
        "linearize_overflow": (
            lambda: linearize("sipc_noc3", "lugre", [1e300, 0.0, 0.0, 0.0, 0.0]),
            "ValueError",
            "not finite",
        ),
        "sweep_runs": (
            lambda: sweep.parse_config({"sweep": {"runs": 10**12}}),
            "SweepError",
            "(MAX_RUNS)",
        ),
        "roa_grid": (
            lambda: roa.estimate(("lqr",), "none", counts=[100_000, 100_000]),
            "ValueError",
            "(MAX_GRID_POINTS)",
        ),
        "dob_bandwidth": (
            lambda: DisturbanceObserver(None, 1e300, measure=2, input=0),
            "ValueError",
            "(MAX_BANDWIDTH)",
        ),
        "toml_deep": (
            lambda: datafile.toml_loads(DEEP_TOML, "f.toml"),
            "NestingError",
            "f.toml: nested deeper than 32 levels",
        ),
        "json_deep": (
            lambda: datafile.json_loads(DEEP_JSON, "f.json"),
            "NestingError",
            "f.json: nested deeper than 32 levels",
        ),
        "json_just_too_deep": (
            lambda: datafile.json_loads("[" * 33 + "]" * 33, "f.json"),
            "NestingError",
            "nested deeper",
        ),
    }


def _all_api_cases():
    return {**API_CASES, **_sim_cases()}


@pytest.mark.parametrize("case", sorted(_all_api_cases()))
def test_api_refuses_with_the_named_exception(tmp_path, monkeypatch, case):
    monkeypatch.chdir(tmp_path)  # the string payload would touch PWNED here
    call, exception, needle = _all_api_cases()[case]
    with pytest.raises(Exception) as info:
        call()
    assert type(info.value).__name__ == exception, repr(info.value)
    message = str(info.value)
    assert needle in message and "\n" not in message, message
    assert list(tmp_path.iterdir()) == []


def test_the_corpus_has_at_least_60_inputs():
    assert len(SYNTH_CASES) + len(SIM_CASES) + len(_all_api_cases()) >= 60


def test_a_data_file_at_the_nesting_limit_is_read():
    from synth import datafile

    assert datafile.nesting_depth(datafile.json_loads("[" * 32 + "]" * 32, "f")) == 32
