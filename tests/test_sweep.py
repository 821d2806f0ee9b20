"""Monte Carlo sweeps: seeds per index, replay, resumption, dask equals local, bad input."""

import hashlib
import json
import shutil
import time

import numpy as np
import pytest

from hjb_paper.cli import main
from sim.artifacts import generated_dir
from sim.sweep import (
    SweepError,
    parse_config,
    replay,
    run_sweep,
    sample,
)

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
GENERATED = generated_dir()

CONFIG = {
    "sweep": {"runs": 24, "seed": 11, "t_final": 12.0, "chunk": 5},
    "parameters": {
        "controller": {"choice": ["lqr", "noc3"]},
        "friction": {"choice": ["lugre", "classic", "none"]},
        "scale": {"M1": {"uniform": [0.8, 1.2]}},  # TOML: scale.M1 = {uniform = [0.8, 1.2]}
        "x0": {"theta": {"uniform": [-1.2, 1.2]}, "thetadot": {"normal": [0.0, 0.3]}},
        "Fc": {"uniform": [0.3, 0.5]},
        "sigma0": {"loguniform": [60.0, 240.0]},
    },
}


def toml(config) -> str:
    def value(v):
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"
        return json.dumps(v)

    lines = [f"{k} = {value(v)}" for k, v in config.items() if not isinstance(v, dict)]
    for section, body in config.items():
        if isinstance(body, dict):
            lines.append(f"[{section}]")
            lines += [f"{k} = {value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The reference result: the sweep run in this process."""
    out = tmp_path_factory.mktemp("local") / "out"
    return run_sweep(parse_config(CONFIG), out, workers=1, progress=False), out


def test_each_run_draws_from_its_own_child_seed():
    sweep = parse_config(CONFIG)
    rng = np.random.default_rng(np.random.SeedSequence(11).spawn(8)[7])
    assert sample(sweep, 7)["controller"] == ["lqr", "noc3"][int(rng.integers(2))]
    assert sample(sweep, 7) == sample(sweep, 7)
    assert sample(sweep, 7) != sample(sweep, 8)
    more = parse_config({**CONFIG, "sweep": {**CONFIG["sweep"], "runs": 1000}})
    assert sample(more, 7) == sample(sweep, 7)  # independent of the sweep's size


def test_failures_are_rows_and_any_run_replays_exactly(local):
    rows, out = local
    assert [r["index"] for r in rows] == list(range(24))
    statuses = {r["status"] for r in rows}
    assert "fell" in statuses and "ok" in statuses
    for index in (0, 13, 23):
        again, run = replay(parse_config(CONFIG), index)
        recorded = rows[index]
        for key, value in again.items():
            if key == "q":
                continue
            assert recorded[key] == value or (value is None and recorded[key] is None), key
        assert run.t_end == recorded["t_end"]
    meta = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert sorted(m["index"] for m in meta) == list(range(24))
    assert all(m["seed"] == 11 and m["spawn_key"] == [m["index"]] for m in meta)
    recorded = json.loads((out / "sweep.json").read_text())
    assert recorded["resolved"]["seed"] == 11 and recorded["kernels"]


def test_solver_method_is_the_kernel_integrator_a_replay_uses(local):
    rows, _ = local
    stiff = parse_config({**CONFIG, "solver": {"method": "rodas4", "rtol": 1e-10, "atol": 1e-12}})
    assert stiff.solver["method"] == "rodas4" and stiff.digest != parse_config(CONFIG).digest
    for index in (0, 13):
        again, run = replay(stiff, index)
        assert run.method == again["method"] == "rodas4"
        assert rows[index]["method"] in ("dopri5", None)  # auto, Table 2 bristles (None: rejected)
        assert again["status"] == rows[index]["status"]
        assert again["t_end"] == pytest.approx(rows[index]["t_end"], rel=1e-6)


def test_local_processes_are_joblib_workers_and_equal_the_in_process_run(
    local, tmp_path, monkeypatch
):
    import joblib

    calls = []

    class Recording(joblib.Parallel):
        def __init__(self, *args, **kwargs):
            calls.append(kwargs.get("n_jobs"))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(joblib, "Parallel", Recording)
    rows = run_sweep(parse_config(CONFIG), tmp_path / "p", workers=2, progress=False)
    assert rows == local[0]
    assert calls == [2]


def test_dask_local_cluster_equals_local_run_seed_for_seed(local, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        rows = run_sweep(parse_config(CONFIG), tmp_path / "d", scheduler=cluster, progress=False)
    assert rows == local[0]


def test_interrupted_sweep_resumes_and_skips_done_indices(local, tmp_path):
    sweep, out = parse_config(CONFIG), tmp_path / "r"
    first = run_sweep(sweep, out, workers=1, max_chunks=2, progress=False)
    assert len(first) == 10
    with open(out / "results.csv", "a") as fh:
        fh.write("10,lqr,lug")  # a row cut by a crash
    with open(out / "runs.jsonl", "a") as fh:  # metadata appended, its rows lost: they rerun
        fh.write(json.dumps({"index": 11, "seed": 11}) + "\n")
    rows = run_sweep(sweep, out, workers=1, progress=False)
    assert rows == local[0]
    lines = (out / "results.csv").read_text().splitlines()
    assert len(lines) == 25  # header + each index once
    indices = [json.loads(line)["index"] for line in (out / "runs.jsonl").read_text().splitlines()]
    assert sorted(indices) == list(range(24))  # each index's metadata once


def test_resuming_with_a_changed_kernel_is_refused(tmp_path, capsys):
    """A regenerated controller would mix two laws in one table: the folder records the
    sha256 of each kernel, and a resume that finds another is refused."""
    generated = tmp_path / "generated"
    shutil.copytree(GENERATED, generated)
    sweep, out = parse_config(CONFIG), tmp_path / "r"
    run_sweep(sweep, out, workers=1, max_chunks=1, progress=False, generated=generated)
    source = generated / "sipc_noc3_closed_loop.c"
    source.write_text(source.read_text() + "/* regenerated */\n")
    manifest = json.loads((generated / "manifest.json").read_text())  # as regenerating does
    manifest["files"][source.name] = hashlib.sha256(source.read_bytes()).hexdigest()
    (generated / "manifest.json").write_text(json.dumps(manifest))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(SweepError, match="other kernels .*noc3"):
        run_sweep(sweep, out, workers=1, progress=False, generated=generated)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_sim_sweep_cli_runs_replays_and_is_quiet_off_a_terminal(tmp_path, capsys):
    config = tmp_path / "sweep.toml"
    small = {**CONFIG, "sweep": {**CONFIG["sweep"], "runs": 6}}
    config.write_text(toml(small))
    out = tmp_path / "out"
    assert main(["sweep", str(config), "--out", str(out), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "6 runs" in captured.out
    assert main(["sweep", str(config), "--replay", "4", "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["matches_recorded"] is True
    # the results folder alone: its sweep.json holds the config
    assert main(["sweep", str(out), "--replay", "4"]) == 0
    replayed = json.loads(capsys.readouterr().out)
    assert replayed["matches_recorded"] is True and replayed["row"]["index"] == 4


@pytest.mark.parametrize(
    "argv, message",
    [
        (["sweep"], "config"),  # the Monte Carlo sweep needs its CONFIG
        (["sweep", "s.toml", "--q", "I"], "unrecognized arguments: --q"),
        (["sweep", "s.toml", "--t-final", "12"], "unrecognized arguments: --t-final"),
        (["sweep", "s.toml", "--r", "1"], "unrecognized arguments: --r"),
        (["weight-sweep", "s.toml"], "unrecognized arguments: s.toml"),
        (["weight-sweep", "--scheduler", "tcp://h:1"], "unrecognized arguments: --scheduler"),
        (["weight-sweep", "--replay", "3"], "unrecognized arguments: --replay"),
        (["sweep", "s.toml"], "needs --out DIR"),
        (["sweep", ".", "--out", "x"], "a results folder is taken only with --replay"),
    ],
)
def test_weight_sweep_and_monte_carlo_sweep_take_only_their_own_options(
    tmp_path, monkeypatch, capsys, argv, message
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(toml(CONFIG))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sim: error: ") and message in err, err
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]


@pytest.mark.parametrize(
    "change, message",
    [
        ({"parameters": {"x0": {"theta": {"uniform": [0.3, 0.1]}}}}, "inverted range"),
        ({"parameters": {"x0": {"theta": {"uniform": [0.2, 0.2]}}}}, "empty range"),
        ({"parameters": {"controller": {"choice": []}}}, "non-empty"),
        ({"sweep": {"runs": 0}}, "sample count must be >= 1"),
        ({"parameters": {"mass": 1.0}}, "unknown mass"),
        ({"solver": {"method": "euler"}}, "solver.method: expected one of"),
        ({"solver": {"out_step": 1e-320}}, "rows over t_final"),
        ({"sweep": 5}, "[sweep] must be a table"),
        ({"parameters": 5}, "[parameters] must be a table"),
        ({"solver": 5}, "[solver] must be a table"),
    ],
)
def test_bad_config_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, change, message):
    config = {k: dict(v) for k, v in CONFIG.items()}
    for section, body in change.items():
        if isinstance(body, dict):
            config.setdefault(section, {}).update(body)
        else:
            config[section] = body
    path = tmp_path / "bad.toml"
    path.write_text(toml(config))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "out").exists()


def test_results_folder_of_another_config_is_refused_untouched(local, tmp_path, capsys):
    _, out = local
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    other = {**CONFIG, "sweep": {**CONFIG["sweep"], "seed": 12}}
    path = tmp_path / "other.toml"
    path.write_text(toml(other))
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert "different sweep config" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_unreachable_scheduler_is_a_clear_error_within_seconds(tmp_path, capsys):
    pytest.importorskip("distributed")
    path = tmp_path / "s.toml"
    path.write_text(toml(CONFIG))
    start = time.perf_counter()
    argv = ["sweep", str(path), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"]
    assert main([*argv, "--connect-timeout", "2"]) == 2
    assert time.perf_counter() - start < 10
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot reach the dask scheduler" in err
    assert not (tmp_path / "o").exists()


def test_rejected_parameters_are_a_status_not_an_exception():
    sweep = parse_config(
        {"sweep": {"runs": 2, "t_final": 1.0}, "parameters": {"scale": {"M1": -1.0}}}
    )
    rows = [replay(sweep, i)[0] for i in range(2)]
    assert {r["status"] for r in rows} == {"rejected"}
    with pytest.raises(SweepError, match="outside"):
        sample(sweep, 2)


# ------------------------------------------------------------------ the plant's own names


def test_parameters_by_the_plants_names_are_toml_dotted_keys():
    """x0.theta and scale.M1 written as TOML dotted keys are the tables x0 and scale: the
    same sweep (digest) and the same draws."""
    import tomllib

    text = toml({"sweep": CONFIG["sweep"]}) + (
        "[parameters]\n"
        'controller = {choice = ["lqr", "noc3"]}\n'
        'friction = {choice = ["lugre", "classic", "none"]}\n'
        "scale.M1 = {uniform = [0.8, 1.2]}\n"
        "x0.theta = {uniform = [-1.2, 1.2]}\n"
        "x0.thetadot = {normal = [0.0, 0.3]}\n"
        "Fc = {uniform = [0.3, 0.5]}\n"
        "sigma0 = {loguniform = [60.0, 240.0]}\n"
    )
    named, tables = parse_config(tomllib.loads(text)), parse_config(CONFIG)
    assert named.digest == tables.digest
    assert all(sample(named, i) == sample(tables, i) for i in range(24))
    assert {"x0.theta", "scale.M1"} <= set(sample(named, 3))


@pytest.mark.parametrize(
    "old, new",
    [
        ("theta0", "x0.theta"),
        ("X0", "x0.X"),
        ("thetadot0", "x0.thetadot"),
        ("cart_mass_scale", "scale.M1"),
        ("pendulum_mass_scale", "scale.M2"),
    ],
)
def test_a_removed_sipc_name_is_one_line_naming_its_replacement(tmp_path, capsys, old, new):
    """The older SIPC names are refused, never read as the new ones: parse_config says which
    name to write, and sim sweep prints that line, exit 2, nothing written."""
    parameters = {"controller": "lqr", old: {"uniform": [0.9, 1.1]}}
    with pytest.raises(SweepError, match=f"^parameters: {old} was removed: write {new}$"):
        parse_config({"sweep": {"runs": 2}, "parameters": parameters})
    config = tmp_path / "s.toml"
    config.write_text(toml({"sweep": {"runs": 2}, "parameters": parameters}))
    out = tmp_path / "out"
    assert main(["sweep", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"sim: error: parameters: {old} was removed: write {new}\n"
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]


def test_a_row_is_the_kernel_run_of_its_named_parameters(local):
    """The row's x0.* and scale.* reach the kernel as the state and the plant parameters in
    the manifest's order: an independent call of the kernel with x0 = [X, theta, Xdot,
    thetadot] and M1 scaled by hand ends where the row says."""
    from sim.compiled import load_kernel, run_compiled

    rows, _ = local
    row = next(r for r in rows if r["status"] == "ok" and r["friction"] == "none")
    name = f"sipc_{row['controller']}"
    m1, m2, length, g = load_kernel(name).design_parameters
    run = run_compiled(
        name, [0.0, row["x0.theta"], 0.0, row["x0.thetadot"]], t_final=12.0, friction="none",
        parameters=(m1 * row["scale.M1"], m2, length, g), rtol=1e-8, atol=1e-10,
        output_step=0.01, max_steps=50_000,
    )  # fmt: skip
    assert run.status == "ok"
    assert run.x_end[1] == pytest.approx(row["final.theta"], abs=1e-9)
    assert run.x_end[0] == pytest.approx(row["final.X"], abs=1e-9)


@pytest.mark.parametrize(
    "parameters, message",
    [
        ({"x0": {"phi": 0.1}}, "unknown x0.phi"),
        ({"scale": {"mass": 1.1}}, "unknown scale.mass"),
        ({"q": [1, 1, 1]}, "4 diagonal entries of Q"),
        ({"Fc": 0.4, "cart": {"Fc": 0.3}}, "Fc is given twice"),
    ],
)
def test_unknown_plant_names_are_one_line(parameters, message):
    with pytest.raises(SweepError, match=message):
        parse_config({"sweep": {"runs": 2}, "parameters": parameters})


def test_a_furuta_sweep_draws_by_the_furutas_names(tmp_path):
    """Another plant's manifest (synth design --plant furuta): its states and parameters are
    the sweep's names, drawn in the manifest's order, and the SIPC's are unknown."""
    from synth.cli import main as synth

    folder = tmp_path / "furuta"
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(folder)]) == 0
    manifest = json.loads((folder / "manifest.json").read_text())["plants"]["furuta"]
    config = {
        "sweep": {"runs": 3, "seed": 1},
        "parameters": {
            "controller": "furuta_lqr", "q": [1, 2, 1, 1],
            "x0": {"alphadot": {"uniform": [-1, 1]}, "alpha": {"uniform": [-0.2, 0.2]}},
            "scale": {"mp": {"uniform": [0.9, 1.1]}},
        },
    }  # fmt: skip
    sweep = parse_config(config, folder)
    states = [s["name"] for s in manifest["states"]]
    drawn = [k for k in sample(sweep, 0) if k.startswith("x0.")]
    assert drawn == [f"x0.{s}" for s in states]  # every state, in the manifest's order
    assert sweep.parameters["x0.theta"] == 0.0  # not sampled: the equilibrium (no initial)
    rng = np.random.default_rng(np.random.SeedSequence(1, spawn_key=(2,)))
    first = float(rng.uniform(0.9, 1.1))  # scale.mp is the first continuous draw
    assert sample(sweep, 2)["scale.mp"] == first
    with pytest.raises(SweepError, match="unknown x0.X"):
        parse_config({**config, "parameters": {"x0": {"X": 0.1}}}, folder)


def test_a_furuta_sweep_runs_compiled_by_its_names_as_the_reference_engine(tmp_path):
    """The Furuta by its own names: since issue 13 synth writes its closed-loop kernel, so the
    sweep's runs are the kernel's, and a row's final state is that of an independent run of
    the reference engine with the drawn x0.alpha and scale.mp."""
    from sim.simulate import simulate
    from synth.cli import main as synth

    folder = tmp_path / "furuta"
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(folder)]) == 0
    config = {
        "sweep": {"runs": 2, "seed": 4, "t_final": 2.0},
        "solver": {"out_step": 0.01},
        "parameters": {
            "controller": "furuta_lqr", "friction": "none",
            "x0": {"alpha": {"uniform": [-0.2, 0.2]}},
            "scale": {"mp": {"uniform": [0.9, 1.1]}},
        },
    }  # fmt: skip
    sweep = parse_config(config, folder)
    rows = run_sweep(sweep, tmp_path / "out", workers=1, progress=False, generated=folder)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    row = rows[1]
    again = simulate(
        "furuta_lqr", {"arm": "none", "pendulum": "none"}, [0.0, row["x0.alpha"], 0.0, 0.0],
        2.0, parameter_scales={"mp": row["scale.mp"]}, generated=folder, engine="reference",
        output_step=0.01,
    )  # fmt: skip
    assert row["final.alpha"] == pytest.approx(float(again.x[-1, 1]), abs=1e-9)
    assert row["final.theta"] == pytest.approx(float(again.x[-1, 0]), abs=1e-9)
    kernels = json.loads((tmp_path / "out" / "sweep.json").read_text())["kernels"]
    assert [k["engine"] for k in kernels.values()] == ["compiled"]


def test_a_furuta_sweep_gives_each_joint_its_own_friction(tmp_path):
    """``friction = {contact: model}`` and ``<contact>.<name>`` draws (issue 13): each row is
    the kernel's run of its drawn per-joint setting, checked against an independent run of
    the reference engine with that setting; the SIPC's one-contact forms are the same sweep
    as the plain ones."""
    from sim.simulate import simulate
    from synth.cli import main as synth

    folder = tmp_path / "furuta"
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(folder)]) == 0
    config = {
        "sweep": {"runs": 2, "seed": 5, "t_final": 2.0},
        "solver": {"out_step": 0.01},
        "parameters": {
            "controller": "furuta_lqr",
            "friction": {"arm": {"choice": ["classic", "lugre"]}, "pendulum": "classic"},
            "arm": {"Fc": {"uniform": [0.002, 0.004]}, "Fs": 0.005, "vs": 0.1, "Fv": 0.0,
                    "sigma0": 5.0, "sigma1": 0.01},
            "pendulum": {"Fc": 0.0, "Fv": 2e-4},
            "x0": {"alpha": {"uniform": [-0.2, 0.2]}},
        },
    }  # fmt: skip
    sweep = parse_config(config, folder)
    rows = run_sweep(sweep, tmp_path / "out", workers=1, progress=False, generated=folder)
    assert {"friction.arm", "friction.pendulum", "arm.Fc", "pendulum.Fv"} <= set(rows[0])
    assert {row["friction.arm"] for row in rows} == {"classic", "lugre"}  # seed 5 draws both
    arm_fields = {"classic": ("Fc", "Fv"), "lugre": ("Fc", "Fs", "vs", "Fv", "sigma0", "sigma1")}
    for row in rows:
        assert row["friction.pendulum"] == "classic" and row["pendulum.Fc"] == 0.0
        again = simulate(
            "furuta_lqr",
            {"arm": row["friction.arm"], "pendulum": "classic"},
            [0.0, row["x0.alpha"], 0.0, 0.0],
            2.0,
            friction_params={
                "arm": {k: row[f"arm.{k}"] for k in arm_fields[row["friction.arm"]]},
                "pendulum": {"Fc": 0.0, "Fv": 2e-4},
            },
            generated=folder,
            engine="reference",
            output_step=0.01,
            max_step=1e-3,
        )
        assert row["status"] == again.status == "ok"
        for k, state in enumerate(again.state_names):
            assert row[f"final.{state}"] == pytest.approx(float(again.x[-1, k]), abs=1e-6)
    kernels = json.loads((tmp_path / "out" / "sweep.json").read_text())["kernels"]
    assert [k["engine"] for k in kernels.values()] == ["compiled"]
    plain = {"sweep": {"runs": 2}, "parameters": {"friction": "classic", "Fc": 0.3}}
    by_contact = {"sweep": {"runs": 2},
                  "parameters": {"friction": {"cart": "classic"}, "cart": {"Fc": 0.3}}}  # fmt: skip
    assert parse_config(by_contact).digest == parse_config(plain).digest


def test_a_sweep_rows_control_energy_is_summarys_for_two_inputs():
    """The sweep's row and :func:`sim.metrics.summary` (``sim run``'s metrics) take the
    control energy of several inputs by one definition: equal to the last bit on a
    non-uniform grid (the sum of per-input trapezoids differs there by an ulp)."""
    from types import SimpleNamespace

    from sim.metrics import summary
    from sim.sweep import _row

    sweep = parse_config({"sweep": {"runs": 1, "t_final": 3.0}, "parameters": {}})
    for seed in range(8):  # ulps differ for about half of such draws
        rng = np.random.default_rng(seed)
        t = np.concatenate([[0.0], np.sort(rng.uniform(0.0, 3.0, 198)), [3.0]])
        u = rng.normal(size=(t.size, 2))
        x = rng.normal(size=(t.size, 4))
        run = SimpleNamespace(t=t, x=x, u=u, status="fell", time_of_fall=3.0, t_end=3.0,
                              x_end=x[-1], n_steps=1, n_rhs=1, method="dopri5")  # fmt: skip
        row = _row(sweep, 0, sample(sweep, 0), run)
        assert row["control_energy"] == summary(t, x, u)["control_energy"], seed


def test_a_folder_without_kernels_sweeps_and_maps_the_roa_on_the_reference_engine(tmp_path):
    """A Furuta folder whose closed-loop kernel was removed: a sweep's rows and an ROA's cells
    are runs of the reference engine with each joint's own friction parameters (the arm's
    Coulomb level drawn), as :func:`sim.simulate.simulate` takes them; the ROA's verdicts are
    those of the folder with its kernel."""
    import sim.roa
    from sim.simulate import simulate
    from synth.cli import main as synth

    full, bare = tmp_path / "furuta", tmp_path / "bare"
    assert synth(["design", "--plant", "furuta", "--degree", "1", "--out", str(full)]) == 0
    shutil.copytree(full, bare)
    for path in bare.glob("furuta_lqr_closed_loop.*"):
        path.unlink()
    config = {
        "sweep": {"runs": 2, "seed": 3, "t_final": 1.0},
        "solver": {"out_step": 0.01},
        "parameters": {
            "controller": "furuta_lqr", "friction": {"arm": "classic", "pendulum": "classic"},
            "arm": {"Fc": {"uniform": [0.01, 0.05]}, "Fv": 0.0},
            "pendulum": {"Fc": 0.0, "Fv": 2e-4},
            "x0": {"alpha": {"uniform": [-0.2, 0.2]}},
        },
    }  # fmt: skip
    rows = run_sweep(parse_config(config, bare), tmp_path / "out", workers=1, progress=False,
                     generated=bare)  # fmt: skip
    kernels = json.loads((tmp_path / "out" / "sweep.json").read_text())["kernels"]
    assert [k["engine"] for k in kernels.values()] == ["reference"]
    assert len({row["arm.Fc"] for row in rows}) == 2
    for row in rows:
        again = simulate(
            "furuta_lqr", {"arm": "classic", "pendulum": "classic"},
            [0.0, row["x0.alpha"], 0.0, 0.0], 1.0,
            friction_params={"arm": {"Fc": row["arm.Fc"], "Fv": 0.0},
                             "pendulum": {"Fc": 0.0, "Fv": 2e-4}},
            generated=bare, engine="reference", output_step=0.01,
        )  # fmt: skip
        for k, state in enumerate(again.state_names):
            assert row[f"final.{state}"] == pytest.approx(float(again.x[-1, k]), abs=1e-12)
    options = dict(
        friction={"arm": "classic"}, friction_params={"arm": {"Fc": 0.003, "Fv": 1e-4}},
        axes=("alpha",), ranges=[(-1.5, 1.5)], counts=[5], t_final=3.0, scan_end=1.5,
        scan_step=0.1, bisection_tol=0.05, workers=1,
    )  # fmt: skip
    reference = sim.roa.estimate(["furuta_lqr"], generated=bare, **options)
    compiled = sim.roa.estimate(["furuta_lqr"], generated=full, **options)
    ref, comp = reference.controllers["furuta_lqr"], compiled.controllers["furuta_lqr"]
    assert (ref.engine, comp.engine) == ("reference", "compiled")
    assert ref.stable == comp.stable and {True, False} == set(ref.stable[0])  # both kinds
    assert ref.edge == pytest.approx(comp.edge, abs=0.05) and 0.3 < ref.edge < 1.5


def test_a_sweep_row_takes_the_error_signal_over_the_plants_coordinates_as_summary_does():
    """The row's error energy, settling time and limit cycle are over the plant's
    configuration coordinates (the sweep's ``plant.coordinates``), as
    :func:`sim.metrics.summary` takes them for ``sim run``: here the states 0 and 2 of
    ``[q1, q1dot, q2, q2dot]``, not the first half of the state."""
    from dataclasses import replace
    from types import SimpleNamespace

    from sim.metrics import summary
    from sim.sweep import _row

    sweep = parse_config({"sweep": {"runs": 1, "t_final": 20.0}, "parameters": {}})
    assert sweep.plant.coordinates == (0, 1)  # the SIPC's X, theta: q' = qdot rows
    sweep = replace(sweep, plant=replace(sweep.plant, coordinates=(0, 2)))
    t = np.linspace(0.0, 20.0, 20001)  # trapezoid error about 1.7e-7 of the closed form
    decay = np.exp(-t)
    x = np.column_stack([decay, -decay, 0.02 * np.sin(6.0 * t), 0.12 * np.cos(6.0 * t)])
    u = np.zeros((t.size, 1))
    run = SimpleNamespace(t=t, x=x, u=u, status="ok", time_of_fall=None, t_end=20.0,
                          x_end=x[-1], n_steps=1, n_rhs=1, method="dopri5")  # fmt: skip
    row = _row(sweep, 0, sample(sweep, 0), run)
    expected = summary(t, x, u, coordinates=[0, 2])
    assert row["error_energy"] == pytest.approx(expected["error_energy"], rel=1e-12)
    # closed form over q1 = e^-t, q2 = 0.02 sin 6t: (1 - e^-40) / 2 + 0.0002 (20 - sin(240) / 12)
    closed = (1 - np.exp(-40.0)) / 2 + 0.0004 * (10.0 - np.sin(240.0) / 24.0)
    assert row["error_energy"] == pytest.approx(closed, rel=1e-6)  # over [0, 1]: 1.0
    # q2 keeps oscillating beyond the band: it never settles (the row writes inf, summary None;
    # over the first half, q1 and q1dot, it would settle)
    assert row["settling_time"] == np.inf and expected["settling_time"] is None
    assert row["limit_cycle"] is expected["limit_cycle"]["present"] is False  # q1 decays
    assert row["limit_cycle_amplitude"] is None


def test_the_coordinates_of_a_plant_without_kinematic_rows_are_all_its_states(tmp_path):
    from sim.simulate import plant_coordinates
    from synth.cli import main as synth

    assert plant_coordinates() == (0, 1)  # the SIPC: X, theta
    out = tmp_path / "two"
    assert synth(["design", "--plant", "two_input", "--degree", "1", "--out", str(out)]) == 0
    assert plant_coordinates(out) == (0, 1)  # x1' = x2 + a x1^2 - x1 u2: not a kinematic row
