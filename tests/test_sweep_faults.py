"""A sweep under faults (issue 11, defects 3 and 9): SIGKILL then resume loses and duplicates
nothing and leaves no worker behind; a second writer on the same results folder is refused;
Ctrl-C is one line and exit code 130; a stale lock is taken over."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hjb_paper.cli import main
from sim.lock import LOCK, LockedError, folder_lock
from sim.sweep import load_results, parse_config, run_sweep

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
ROOT = Path(__file__).resolve().parents[1]
RUNS = 40
CONFIG = f"""[sweep]
runs = {RUNS}
seed = 3
t_final = 12.0
chunk = 2
[parameters]
controller = {{choice = ["lqr", "noc3"]}}
friction = {{choice = ["lugre", "classic", "none"]}}
x0.theta = {{uniform = [-0.6, 0.6]}}
"""


@pytest.fixture
def config(tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(CONFIG)
    return path


def _start(config, out, workers=2):
    """``sim sweep`` in a process of its own (a session of its own: signals reach it alone);
    its stderr goes to ``stderr.txt`` beside ``out`` (a pipe would stay open in a worker that
    outlives it)."""
    cmd = [sys.executable, "-m", "sim", "sweep", str(config), "--out", str(out)]
    cmd += ["--workers", str(workers), "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with open(out.parent / "stderr.txt", "w") as err:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err,
                                start_new_session=True, preexec_fn=_default_sigint)  # fmt: skip


def _default_sigint():
    """In the child before exec: SIGINT to its default, whatever this process inherited (a
    suite started in the background by a non-interactive shell ignores SIGINT, and an ignored
    SIGINT survives exec, so the sweep would never see the Ctrl-C the tests press)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_for(predicate, timeout=60.0, what="a state"):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)  # polling a subprocess's state


def _rows(out) -> int:
    try:
        return max(0, len((out / "results.csv").read_text().splitlines()) - 1)
    except OSError:
        return 0


def _children(pid) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids += [int(k) for k in (task / "children").read_text().split()]
        except OSError:
            pass
    return kids


def _alive(pid) -> bool:
    """Running (a zombie waiting for a reaper is dead)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def _reference(tmp_path):
    return run_sweep(parse_config_text(CONFIG), tmp_path / "reference", workers=1, progress=False)


def parse_config_text(text):
    import tomllib

    return parse_config(tomllib.loads(text))


needs_proc = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")


def _signal_mid_sweep(config, out, signum, group=False):
    """Start a sweep on 2 workers, send ``signum`` to its main process (``group``: to its
    process group, workers included, as Ctrl-C in a terminal does) once a chunk is written,
    wait for it and for its workers to end; its exit code and stderr."""
    proc, workers = _start(config, out), []
    try:
        _wait_for(lambda: _rows(out) >= 2 and _children(proc.pid), what="a chunk and workers")
        workers = _children(proc.pid)
        assert _rows(out) < RUNS, "the sweep ended before the signal: make it longer"
        (os.killpg if group else os.kill)(proc.pid, signum)
        proc.wait(timeout=60)
        _wait_for(lambda: not any(map(_alive, workers)), timeout=15, what="the workers to end")
    finally:
        _stop(proc)
        for pid in filter(_alive, workers):  # a failed test leaves no process behind either
            os.kill(pid, signal.SIGKILL)
    return proc.returncode, (out.parent / "stderr.txt").read_text()


@needs_proc
def test_sigkill_mid_sweep_then_resume_loses_and_duplicates_nothing(config, tmp_path):
    out = tmp_path / "out"
    assert _signal_mid_sweep(config, out, signal.SIGKILL)[0] == -signal.SIGKILL
    assert (out / LOCK).is_file()  # left by the killed sweep: stale, taken over below
    assert main(["sweep", str(config), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    lines = (out / "results.csv").read_text().splitlines()
    assert len(lines) == RUNS + 1  # header + each index once
    metadata = [json.loads(line)["index"] for line in (out / "runs.jsonl").read_text().split("\n")
                if line]  # fmt: skip
    assert sorted(metadata) == list(range(RUNS))
    assert load_results(out) == _reference(tmp_path)
    assert not (out / LOCK).exists()


def test_a_second_sweep_on_a_folder_being_written_is_refused(config, tmp_path, capsys):
    out = tmp_path / "out"
    proc = _start(config, out, workers=1)
    try:
        _wait_for(lambda: _rows(out) >= 1, what="the first chunk")
        assert main(["sweep", str(config), "--out", str(out), "--workers", "1"]) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1, err
        assert f"pid {proc.pid} on {socket.gethostname()}" in err[0] and LOCK in err[0]
        proc.wait(timeout=120)
    finally:
        _stop(proc)
    assert proc.returncode == 0, (tmp_path / "stderr.txt").read_text()
    assert len((out / "results.csv").read_text().splitlines()) == RUNS + 1  # written once
    assert load_results(out) == _reference(tmp_path)


@needs_proc
def test_ctrl_c_is_one_line_exit_130_and_stops_the_workers(config, tmp_path):
    out = tmp_path / "out"
    assert _signal_mid_sweep(config, out, signal.SIGINT, group=True) == (130, "sim: interrupted\n")
    assert not (out / LOCK).exists()
    rows = load_results(out)
    assert len({r["index"] for r in rows}) == len(rows) < RUNS  # kept, none twice


def _cmdline(pid) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _sigint(pid) -> str:
    """What SIGINT does to ``pid``: "ignored", "caught" (a handler) or "default"."""
    masks = {}
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            key, _, value = line.partition(":")
            masks[key] = int(value, 16) if key in ("SigIgn", "SigCgt") else 0
    except OSError:
        return "default"
    bit = 1 << (signal.SIGINT - 1)
    return "ignored" if masks["SigIgn"] & bit else "caught" if masks["SigCgt"] & bit else "default"


@needs_proc
def test_ctrl_c_while_the_workers_start_is_one_line_too(tmp_path):
    """Ctrl-C reaches the workers while they import (Python has set up its signals): none
    may print a traceback.

    On a loaded machine the poll below can see the workers only after they have imported
    and written rows; that attempt has lost its premise and is made again (up to 3 times).
    A Ctrl-C in the moment a worker is spawned is ignored by design, so the test presses
    again, as a user would, while nothing was printed (a second press during the exit would
    kill it by the default handler); the sweep is long enough not to end meanwhile."""
    config = tmp_path / "long.toml"
    config.write_text(CONFIG.replace(f"runs = {RUNS}", "runs = 4000").replace("12.0", "60.0"))
    for attempt in range(3):
        out = tmp_path / f"out{attempt}"
        proc = _start(config, out)
        try:

            def started(proc=proc):
                workers = [pid for pid in _children(proc.pid) if b"popen_loky" in _cmdline(pid)]
                ready = [_sigint(pid) != "default" for pid in workers]
                return len(workers) == 2 and all(ready) and _sigint(proc.pid) == "caught"

            _wait_for(started, what="the workers started")
            if _rows(out) > 0:  # the workers had already imported: not the case under test
                continue
            stderr = tmp_path / "stderr.txt"
            for _ in range(100):  # pressed again only while the last press went unheard
                os.killpg(proc.pid, signal.SIGINT)
                try:
                    proc.wait(timeout=0.2)
                    break
                except subprocess.TimeoutExpired:
                    if stderr.read_text():
                        break
            proc.wait(timeout=60)
            break
        finally:
            _stop(proc)
    else:
        pytest.fail("the workers were never caught while starting in 3 attempts")
    assert (proc.returncode, (tmp_path / "stderr.txt").read_text()) == (130, "sim: interrupted\n")


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_lock_held_by_a_live_process_is_refused_naming_it(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from sim.lock import folder_lock\n"
         "with folder_lock(sys.argv[1]):\n    print('held', flush=True); sys.stdin.read()",
         str(tmp_path)],
        env={**os.environ, "PYTHONPATH": str(ROOT)}, stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(LockedError, match=f"pid {holder.pid} on "):
            with folder_lock(tmp_path):
                pass
    finally:
        holder.communicate("")
    with folder_lock(tmp_path):  # released with its owner
        pass


@pytest.mark.parametrize("flock", [True, False])
def test_a_stale_lock_of_a_dead_process_on_this_host_is_taken_over(tmp_path, monkeypatch, flock):
    import sim.lock

    if not flock:  # a file system without flock: the pid and host in the file decide
        monkeypatch.setattr(sim.lock, "_flock", lambda fd: None)
    stale = {"pid": _dead_pid(), "host": socket.gethostname()}
    (tmp_path / LOCK).write_text(json.dumps(stale))
    with folder_lock(tmp_path) as path:
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK).exists()
    if not flock:
        live = {"pid": os.getppid(), "host": socket.gethostname()}
        (tmp_path / LOCK).write_text(json.dumps(live))
        with pytest.raises(LockedError, match=f"pid {os.getppid()}"):
            with folder_lock(tmp_path):
                pass


STUDY = """
import time
from sim.study import Listed, Study, run_study

def nap(point):
    time.sleep(300)

run_study(Study(Listed((1, 2, 3, 4)), nap, lambda i, p, r: r), workers=2, chunk=1)
"""


@needs_proc
def test_the_workers_of_a_killed_batch_command_exit_with_it(tmp_path):
    """Every batch command (sweep, ROA, weight sweep, compensation table) runs on the study
    runner's local workers (sim.study): SIGKILL its process and they end too."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", STUDY], env=env, start_new_session=True)
    workers = []
    try:
        _wait_for(lambda: len(_children(proc.pid)) >= 2, what="the workers to start")
        workers = _children(proc.pid)
        assert any(map(_alive, workers))
        proc.kill()
        proc.wait(timeout=30)
        _wait_for(lambda: not any(map(_alive, workers)), timeout=15, what="the workers to end")
    finally:
        _stop(proc)
        for pid in filter(_alive, workers):
            os.kill(pid, signal.SIGKILL)
