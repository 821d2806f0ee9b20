"""``synth design`` and ``synth verify --plant`` for any plant: a library name or a plant file.

Bad input (issue 12, point 7): one line on stderr, exit 2, the --out folder not created.
"""

import hashlib
import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from synth import cli

README = Path(__file__).resolve().parents[1] / "README.md"

VDP = """
import sympy as sp
from synth import Plant


def vdp():
    \"\"\"Van der Pol oscillator with a force input: x1' = x2, x2' = -x1 + mu (1 - x1^2) x2 + u.\"\"\"
    x1, x2, u, mu = sp.symbols("x1 x2 u mu", real=True)
    rhs = [x2, -x1 + mu * (1 - x1**2) * x2 + u]
    units = {x1: "m", x2: "m/s", u: "N", mu: "1/(m^2 s)"}
    return Plant([x1, x2], [u], rhs, parameters={mu: 1.0}, name="vdp", units=units)
"""

# The library SIPC under another name, as a user's own file: the kernel emitter reads its
# declared contact and failure angle, not its name.
RENAMED_SIPC = """
from synth import Plant
from synth.plants import sipc


def mine():
    p = sipc()
    return Plant(p.states, p.inputs, p.full_rhs, p.parameters, name="mine", units=p.units,
                 contacts=p.contacts, failure=p.failure, initial_state=p.initial_state)
"""


@pytest.fixture
def vdp_file(tmp_path):
    path = tmp_path / "plants" / "vdp.py"
    path.parent.mkdir()
    path.write_text(VDP)
    return path


def _vdp_lqr(mu, q, r):
    """LQR of the linearisation x1' = x2, x2' = -x1 + mu x2 + u, from scipy (u = -R^-1 B'P x)."""
    A = np.array([[0.0, 1.0], [-1.0, mu]])
    B = np.array([[0.0], [1.0]])
    P = scipy.linalg.solve_continuous_are(A, B, np.diag(q), np.atleast_2d(r))
    return -(B.T @ P) / r


def test_design_writes_a_plant_files_controller(tmp_path, capsys, vdp_file):
    out = tmp_path / "ctl"
    argv = ["design", "--plant", f"{vdp_file}:vdp", "--degree", "3", "--q", "1,2", "--r", "0.5"]
    assert cli.main([*argv, "--param", "mu=0.5", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        ".hjb-synth-output.json",
        "README.md",
        "manifest.json",
        "vdp_dynamics.c",
        "vdp_dynamics.casadi",
        "vdp_dynamics.h",
        "vdp_dynamics_contacts.c",
        "vdp_dynamics_contacts.casadi",
        "vdp_dynamics_contacts.h",
        "vdp_noc3.c",
        "vdp_noc3.casadi",
        "vdp_noc3.coefficients.json",
        "vdp_noc3.h",
        "vdp_noc3_closed_loop.c",
        "vdp_noc3_closed_loop.h",
        "vdp_noc3_value.casadi",
    ]  # the plant for sim, and a closed-loop kernel for any plant the kernel accepts (issue 13)
    readme = (out / "README.md").read_text()
    assert "no closed-loop kernel" not in readme
    doc = json.loads((out / "vdp_noc3.coefficients.json").read_text())
    np.testing.assert_allclose(doc["K"], _vdp_lqr(0.5, [1, 2], 0.5), rtol=1e-10)
    assert doc["parameters"] == {"mu": 0.5} and doc["degree"] == 3
    controllers, dynamics = json.loads((out / "manifest.json").read_text())["specs"]
    assert dynamics == {**dynamics, "kind": "dynamics", "name": "vdp_dynamics"}
    record = controllers
    assert record["plant"] == f"{vdp_file}:vdp"
    assert record["plant_sha256"] == hashlib.sha256(vdp_file.read_bytes()).hexdigest()
    facts = json.loads((out / "manifest.json").read_text())["plants"][f"{vdp_file}:vdp"]
    assert facts["name"] == "vdp" and facts["contacts"] == [] and facts["failure"] is None
    assert facts["states"] == [{"name": "x1", "unit": "m"}, {"name": "x2", "unit": "m/s"}]
    assert facts["inputs"] == [{"name": "u", "unit": "N"}]
    assert facts["parameters"] == [{"name": "mu", "default": 1.0, "unit": "1/(m^2 s)"}]
    capsys.readouterr()
    assert cli.main(["show", str(out / "vdp_noc3")]) == 0
    shown = capsys.readouterr().out
    assert shown.startswith("vdp_noc3: plant vdp, degree 3, method albrekht, x = [x1, x2]")
    assert "x1^2*x2" in shown  # the cubic term of the law


def test_design_of_a_library_plant_defaults_to_identity_weights_and_the_plant_name(tmp_path):
    out = tmp_path / "ctl"
    assert cli.main(["design", "--plant", "two_input", "--degree", "2", "--out", str(out)]) == 0
    doc = json.loads((out / "two_input_noc2.coefficients.json").read_text())
    assert doc["Q"] == np.eye(2).tolist() and doc["R"] == np.eye(2).tolist()
    assert doc["input_names"] == ["u1", "u2"] and len(doc["feedback"]) == 2


def test_design_writes_the_kernel_for_a_plant_file_with_a_supported_contact(tmp_path):
    path = tmp_path / "mine.py"
    path.write_text(RENAMED_SIPC)
    out = tmp_path / "ctl"
    assert cli.main(["design", "--plant", f"{path}:mine", "--degree", "1", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert "mine_lqr_closed_loop.c" in names and "mine_lqr_closed_loop.h" in names
    assert "no closed-loop kernel" not in (out / "README.md").read_text()
    facts = json.loads((out / "manifest.json").read_text())["plants"][f"{path}:mine"]
    assert [c["name"] for c in facts["contacts"]] == ["cart"]
    assert facts["contacts"][0]["velocity"] == "Xdot" and facts["initial_state"][1] == 0.3488


def test_design_on_the_sipc_writes_what_synth_sipc_writes(tmp_path):
    a, b = tmp_path / "design", tmp_path / "sipc"
    assert cli.main(["design", "--plant", "sipc", "--degree", "1", "--out", str(a)]) == 0
    assert cli.main(["sipc", "--degree", "1", "--out", str(b)]) == 0
    files = sorted(p.name for p in a.iterdir())
    assert "sipc_lqr_closed_loop.c" in files and files == sorted(p.name for p in b.iterdir())
    for name in files:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


# ------------------------------------------------------------------------------- bad input

PLANT_FILES = {
    "syntax_error": "def vdp(:\n    pass\n",
    "import_error": "import no_such_module_for_synth_tests\n\ndef vdp():\n    pass\n",
    "raises_at_import": "raise RuntimeError('cannot build')\n",
    "returns_no_plant": "def vdp():\n    return 42\n",
    "function_raises": "def vdp():\n    raise ValueError('mass must be > 0')\n",
    "not_a_function": "vdp = 3\n",
    "exits": "import sys\nsys.exit(3)\n",
    "equilibrium_not_at_zero": textwrap.dedent("""
        import sympy as sp
        from synth import Plant

        def vdp():
            x1, x2, u = sp.symbols("x1 x2 u")
            return Plant([x1, x2], [u], [x2 + 1, -x1 + u], name="shifted")
        """),
    "contact_velocity_not_a_state": textwrap.dedent("""
        import sympy as sp
        from synth import Contact, Plant

        def vdp():
            x1, x2, u, F, w = sp.symbols("x1 x2 u F w")
            cart = Contact("cart", velocity=w, force=F)
            return Plant([x1, x2], [u], [x2, -x1 + u - F], contacts=[cart], name="bad")
        """),
    # x1' = x1 is unstable and no input reaches it: no stabilising design exists
    "unstabilisable": textwrap.dedent("""
        import sympy as sp
        from synth import Plant

        def vdp():
            x1, x2, u = sp.symbols("x1 x2 u")
            return Plant([x1, x2], [u], [x1 + x2**2, u], name="unstab")
        """),
}

BAD_DESIGNS = {
    # (plant file key or None for the good VdP file, spec suffix, extra args, message)
    "file_missing": (None, "missing.py:vdp", [], "plant file .*missing.py does not exist"),
    "function_missing": (None, "vdp.py:pendulum", [], "has no function 'pendulum'"),
    "syntax_error": ("syntax_error", "", [], "fails to import: SyntaxError: .* \\(line 1\\)"),
    "import_error": ("import_error", "", [], "fails to import: ModuleNotFoundError"),
    "raises_at_import": ("raises_at_import", "", [], "fails to import: RuntimeError"),
    "returns_no_plant": ("returns_no_plant", "", [], "returned int, not a synth.Plant"),
    "function_raises": ("function_raises", "", [], "vdp\\(\\) raised ValueError: mass must"),
    "not_a_function": ("not_a_function", "", [], "vdp is not a function"),
    "exits": ("exits", "", [], "fails to import: SystemExit"),
    "q_wrong_count": (None, "", ["--q", "1,1,1,1"], "Q needs 2 diagonal entries, got 4"),
    "r_wrong_count": (None, "", ["--r", "1,1"], "R needs 1 diagonal entry, got 2"),
    "unknown_param": (None, "", ["--param", "M1=2"], "unknown parameter 'M1' .*\\(mu\\)"),
    "unstabilisable": ("unstabilisable", "", [], "not stabili[sz]able"),
    "equilibrium_not_at_zero": ("equilibrium_not_at_zero", "", [], "not an equilibrium"),
    "contact_velocity_not_a_state": (
        "contact_velocity_not_a_state",
        "",
        [],
        "raised PlantError: contact cart: velocity w is not a state",
    ),
    "unknown_library_plant": (None, "@furutaa", [], "unknown plant 'furutaa'"),
}


@pytest.mark.parametrize("case", BAD_DESIGNS.values(), ids=BAD_DESIGNS.keys())
def test_bad_design_is_one_line_exit_2_and_no_out_folder(tmp_path, capsys, vdp_file, case):
    key, suffix, extra, message = case
    if key is not None:
        vdp_file.write_text(PLANT_FILES[key])
    if suffix.startswith("@"):
        spec = suffix[1:]
    else:
        spec = f"{vdp_file.parent / suffix}" if suffix else f"{vdp_file}:vdp"
    out = tmp_path / "out"
    assert cli.main(["design", "--plant", spec, *extra, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert captured.out == "" and len(lines) == 1, captured.err
    assert lines[0].startswith("synth: error: ") and re.search(message, lines[0]), lines[0]
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plants"]


def test_a_plant_file_that_fails_gives_no_traceback_from_the_console(tmp_path, vdp_file):
    vdp_file.write_text(PLANT_FILES["syntax_error"])
    out = tmp_path / "out"
    argv = ["design", "--plant", f"{vdp_file}:vdp", "--out", str(out)]
    proc = subprocess.run([sys.executable, "-m", "synth", *argv], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == "" and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and "SyntaxError" in proc.stderr
    assert not out.exists()


def test_design_requires_plant_and_out(capsys):
    assert cli.main(["design", "--out", "x"]) == 2
    assert cli.main(["design", "--plant", "sipc"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2 and "--plant" in lines[0] and "--out" in lines[1]


# ------------------------------------------------------------------------------- verify


def _slopes(text: str) -> dict[str, tuple[int, list[float]]]:
    rows = re.findall(r"^\| (albrekht d=\d+) \| [^|]+ \| (\d+) \| ([^|]+) \|$", text, re.M)
    return {label: (int(order), [float(v) for v in vals.split(",")]) for label, order, vals in rows}


def test_verify_a_plant_file_measures_the_expected_residual_orders(tmp_path, capsys, vdp_file):
    out = tmp_path / "verification.md"
    argv = ["verify", "--plant", f"{vdp_file}:vdp", "--degrees", "1,3", "--q", "1,2"]
    argv += ["--param", "mu=0.5", "--horizon", "12", "--intervals", "20", "--out", str(out)]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert text == out.read_text() and text.startswith(f"# Verification summary (plant {vdp_file}")
    assert "R = diag(1); parameters mu = 0.5; cost" in text
    slopes = _slopes(text)
    # VdP is odd (f(-x, -u) = -f(x, u)): d + 3 at odd d
    assert {k: v[0] for k, v in slopes.items()} == {"albrekht d=1": 4, "albrekht d=3": 6}
    for order, values in slopes.values():
        assert all(abs(v - order) < 0.1 for v in values), (order, values)
    errors = re.findall(r"^\| 0\.\d·dir1 \| [\d.]+ \| ([\d.e+-]+) \| ([\d.e+-]+) \|$", text, re.M)
    assert len(errors) == 3
    # the series beats the LQR: the reference solves the same plant (mu = 0.5, not the default)
    assert all(float(d3) < 1e-2 * float(d1) for d1, d3 in errors)


def test_verify_of_a_non_odd_plant_expects_d_plus_2(tmp_path, capsys, vdp_file):
    vdp_file.write_text(VDP.replace("mu * (1 - x1**2) * x2", "mu * (1 - x1) * x2"))
    argv = ["verify", "--plant", f"{vdp_file}:vdp", "--degrees", "2", "--no-reference"]
    assert cli.main([*argv, "--scale", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "| albrekht d=2 | 0.05–0.1 | 4 |" in text  # --scale 0.5 halves the rays' scales
    ((order, values),) = _slopes(text).values()
    assert order == 4 and all(abs(v - 4) < 0.15 for v in values), values


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--q", "1,1,1"], "--q needs 2 values"),
        (["--r", "1,1"], "--r needs 1 value for"),
        (["--horizon", "0"], "--horizon"),
        (["--intervals", "1"], "--intervals"),
        (["--scale", "-1"], "--scale: expected one number > 0"),
        (["--param", "k=1"], "unknown parameter 'k' for plant vdp"),
        (["--param", "mu"], "--param: expected NAME=VALUE"),
    ],
)
def test_verify_bad_input_for_a_plant_file_is_one_line(tmp_path, capsys, vdp_file, extra, message):
    out = tmp_path / "v.md"
    argv = ["verify", "--plant", f"{vdp_file}:vdp", "--no-reference", *extra, "--out", str(out)]
    assert cli.main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not out.exists()


def test_verify_of_a_missing_plant_file_is_one_line(tmp_path, capsys):
    assert cli.main(["verify", "--plant", f"{tmp_path}/none.py:f"]) == 2
    assert (
        capsys.readouterr().err == f"synth: error: plant file {tmp_path}/none.py does not exist\n"
    )


def test_show_notes_a_plant_file_changed_or_gone_since_the_folder_was_written(
    tmp_path, capsys, vdp_file
):
    out = tmp_path / "ctl"
    argv = ["design", "--plant", f"{vdp_file}:vdp", "--degree", "1", "--out", str(out)]
    assert cli.main(argv) == 0
    capsys.readouterr()
    assert cli.main(["show", str(out / "vdp_lqr")]) == 0
    assert capsys.readouterr().err == ""
    vdp_file.write_text(VDP.replace("mu: 1.0", "mu: 2.0"))
    assert cli.main(["show", str(out / "vdp_lqr")]) == 0
    assert (
        capsys.readouterr().err
        == f"synth: note: vdp_lqr: plant {vdp_file}:vdp changed since it was written\n"
    )
    vdp_file.unlink()
    assert cli.main(["show", str(out / "vdp_lqr")]) == 0
    assert "does not exist" in capsys.readouterr().err


def test_the_readme_plant_file_goes_through_synth_design_and_show(tmp_path, monkeypatch, capsys):
    text = README.read_text()
    code = re.search(r"```python\n# plants/vdp.py[^\n]*\n(.*?)```", text, re.S).group(1)
    (tmp_path / "plants").mkdir()
    (tmp_path / "plants" / "vdp.py").write_text(code)
    monkeypatch.chdir(tmp_path)
    design = re.search(r"^synth (design --plant plants/vdp.py:vdp .*)$", text, re.M).group(1)
    assert cli.main(design.split()) == 0
    show = re.search(r"^synth (show build/vdp/vdp_noc3) +# (u = .*) \+ \.\.\.$", text, re.M)
    capsys.readouterr()
    assert cli.main(show.group(1).split()) == 0
    assert show.group(2) in capsys.readouterr().out


# ------------------------------------------------------------------------------- library plants

README_DESIGNS = re.findall(
    r"^synth (design --plant (\w+) .*--out build/\w+)", README.read_text(), re.M
)
README_VERIFIES = re.findall(r"^synth (verify --plant (\w+)[^#\n]*)", README.read_text(), re.M)


def test_the_readme_runs_the_sipc_the_furuta_and_the_dipc_through_design_and_verify():
    assert {p for _, p in README_DESIGNS} >= {"sipc", "furuta", "dipc"}
    assert {p for _, p in README_VERIFIES} >= {"sipc", "furuta", "dipc"}


@pytest.mark.parametrize("line, plant", [d for d in README_DESIGNS if d[1] in ("furuta", "dipc")])
def test_readme_design_of_a_library_plant_writes_its_folder_and_facts(
    tmp_path, monkeypatch, capsys, line, plant
):
    monkeypatch.chdir(tmp_path)
    assert cli.main(line.split()) == 0
    out = tmp_path / "build" / plant
    doc = json.loads((out / f"{plant}_noc3.coefficients.json").read_text())
    facts = json.loads((out / "manifest.json").read_text())["plants"][plant]
    assert [s["name"] for s in facts["states"]] == doc["state_names"]
    assert facts["name"] == plant and facts["contacts"] and facts["failure"]
    kernel = (out / f"{plant}_noc3_closed_loop.c").exists()
    assert kernel != ("no closed-loop kernel" in (out / "README.md").read_text())
    capsys.readouterr()
    assert cli.main(["show", str(out / f"{plant}_noc3")]) == 0
    assert capsys.readouterr().out.startswith(f"{plant}_noc3: plant {plant}, degree 3")


@pytest.mark.parametrize("line, plant", [v for v in README_VERIFIES if v[1] in ("furuta", "dipc")])
def test_readme_verify_of_a_library_plant_measures_the_expected_orders(capsys, line, plant):
    # the README's options, on a shorter mesh and two degrees (a fast test)
    argv = [*line.split(), "--degrees", "1,3", "--horizon", "10", "--intervals", "20"]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    slopes = _slopes(text)
    assert sorted(slopes) == ["albrekht d=1", "albrekht d=3"]
    for order, values in slopes.values():
        assert all(abs(v - order) < 0.1 for v in values), (plant, order, values)
    errors = re.findall(r"^\| [\d.]+·dir1 \| [\d.]+ \| ([\d.e+-]+) \| ([\d.e+-]+) \|$", text, re.M)
    assert len(errors) == 3 and all(float(d3) < 0.1 * float(d1) for d1, d3 in errors), errors
