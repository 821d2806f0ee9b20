"""An output folder is the tool's or nobody's: every command that writes a folder marks it,
replaces only a folder its marker claims, and refuses any other non-empty one untouched
(issue 11, defect 1)."""

import json
import shutil

import pytest

from hjb_paper import cli as paper_cli
from sim import cli as sim_cli
from synth import cli as synth_cli
from synth.files import MARKER, FolderError, check_folder, replace_folder

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

SWEEP = """[sweep]
runs = 2
seed = 1
t_final = 1.0
[parameters]
controller = "lqr"
friction = "none"
"""


def _commands(tmp_path, out):
    """Every command that writes a folder, writing ``out`` (cheap settings)."""
    (tmp_path / "sweep.toml").write_text(SWEEP)
    (tmp_path / "ctl.toml").write_text(f'degree = 1\nout = "{out}"\n')
    quick = ["--controller", "lqr", "--friction", "none", "--t-final", "0.5", "--out", str(out)]
    return {
        "sim run": (sim_cli.main, ["run", *quick]),
        "sim compensate": (sim_cli.main, ["compensate", "--method", "dob", *quick]),
        "sim roa": (
            sim_cli.main,
            [
                "roa",
                "--controller",
                "lqr",
                "--friction",
                "none",
                "--grid",
                "2,2",
                "--t-final",
                "0.5",
                "--workers",
                "1",
                "--out",
                str(out),
            ],
        ),  # fmt: skip
        "sim figures": (
            paper_cli.main,
            ["figures", "--scenario", "eq19_controller", "--out", str(out)],
        ),  # fmt: skip
        "sim sweep": (
            sim_cli.main,
            [
                "sweep",
                str(tmp_path / "sweep.toml"),
                "--workers",
                "1",
                "--no-progress",
                "--out",
                str(out),
            ],
        ),  # fmt: skip
        "synth sipc": (synth_cli.main, ["sipc", "--degree", "1", "--out", str(out)]),
        "synth generate": (synth_cli.main, ["generate", "--out", str(out)]),
        "synth --config": (synth_cli.main, ["--config", str(tmp_path / "ctl.toml")]),
    }


WRITERS = ["sim run", "sim compensate", "sim roa", "sim figures", "sim sweep", "synth sipc",
           "synth generate", "synth --config"]  # fmt: skip


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")
            if p.is_file()}  # fmt: skip


@pytest.mark.parametrize("writer", WRITERS)
def test_a_folder_the_tool_did_not_write_is_refused_untouched(tmp_path, capsys, writer):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "thesis.tex").write_text("\\chapter{Years of work}\n")
    (out / ".git").mkdir()
    (out / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    before = _snapshot(out)
    main, argv = _commands(tmp_path, out)[writer]
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "hjb-synth did not write it" in err[0], err
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ctl.toml", "sweep.toml", "thesis"]


@pytest.mark.parametrize("writer", ["sim run", "sim roa", "synth sipc", "sim figures"])
def test_a_foreign_file_in_a_folder_the_tool_wrote_is_refused_too(tmp_path, capsys, writer):
    out = tmp_path / "out"
    with replace_folder(out, "test") as tmp:
        (tmp / "roa.json").write_text("{}")
    (out / "notes.md").write_text("my notes")
    before = _snapshot(out)
    main, argv = _commands(tmp_path, out)[writer]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "holds files hjb-synth did not write (notes.md)" in err and err.count("\n") == 1
    assert _snapshot(out) == before


@needs_cc
@pytest.mark.parametrize("writer", ["sim run", "synth sipc"])
def test_a_folder_the_tool_wrote_is_replaced_and_marked(tmp_path, capsys, writer):
    out = tmp_path / "out"
    main, argv = _commands(tmp_path, out)[writer]
    assert main(argv) == 0
    first = json.loads((out / MARKER).read_text())
    assert first["tool"] == "hjb-synth" and first["command"] == writer.removesuffix(" sipc")
    assert first["files"] == sorted(p.name for p in out.iterdir())
    (out / first["files"][-1]).write_bytes(b"stale")
    assert main(argv) == 0
    assert (out / first["files"][-1]).read_bytes() != b"stale"
    assert json.loads((out / MARKER).read_text()) == first
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no .new-/.old-


@needs_cc
def test_run_out_dot_writes_the_working_folder_and_leaves_no_residue(tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    argv = ["run", "--controller", "lqr", "--friction", "none", "--t-final", "0.5", "--out", "."]
    assert sim_cli.main(argv) == 0
    assert sim_cli.main(argv) == 0  # a folder it wrote: replaced
    assert [p.name for p in tmp_path.iterdir()] == ["work"]  # no ..old-* or ..new-* beside
    assert {MARKER, "metrics.json", "trajectory.csv"} <= {p.name for p in work.iterdir()}


def test_run_out_dot_in_a_users_folder_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "thesis.tex").write_text("keep")
    argv = ["run", "--controller", "lqr", "--friction", "none", "--t-final", "0.5", "--out", "."]
    assert sim_cli.main(argv) == 2
    assert "hjb-synth did not write it" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["thesis.tex"]
    assert [p.name for p in tmp_path.parent.iterdir() if p.name.startswith("..")] == []


def test_roa_and_verify_check_out_before_computing(tmp_path, monkeypatch, capsys):
    import synth.verify
    from sim import roa

    def computing(*args, **kwargs):
        raise AssertionError("computed before checking --out")

    monkeypatch.setattr(roa, "estimate", computing)
    monkeypatch.setattr(synth.verify, "summary", computing)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("keep")
    assert sim_cli.main(["roa", "--controller", "lqr", "--out", str(out)]) == 2
    assert "hjb-synth did not write it" in capsys.readouterr().err
    assert synth_cli.main(["verify", "--no-reference", "--out", str(out)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]


@pytest.mark.parametrize(
    "marker",
    ['{"tool": "other", "files": ["a"]}', "not json", '{"tool": "hjb-synth", "files": "a"}'],
)
def test_a_marker_that_does_not_say_hjb_synth_does_not_count(tmp_path, marker):
    (tmp_path / MARKER).write_text(marker)
    (tmp_path / "a").write_text("mine")
    with pytest.raises(FolderError, match="did not write it"):
        check_folder(tmp_path)


def test_a_file_where_a_folder_goes_is_refused(tmp_path):
    (tmp_path / "out").write_text("a file")
    with pytest.raises(FolderError, match="is not a folder"):
        check_folder(tmp_path / "out")
