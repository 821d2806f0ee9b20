"""One study runner: a sampler of runs, a factory of runs, a metric per run.

After Drake's ``MonteCarloSimulation``: a :class:`Study` is

* a **sampler**, the design of the study: :class:`MonteCarlo` (run ``i`` draws its point from
  its own child seed), :class:`Grid` (the cells of a product of axes) or :class:`Listed` (given
  points); it maps an index to a point (a plain dict or tuple);
* a **factory**, ``factory(point) -> run``: makes the run of a point and runs it;
* a **metric**, ``metric(index, point, run) -> record``: what the study keeps of a run.

A given index always gives the same point, run and record (:meth:`Study.record`), whatever the
order, chunking, process or machine: the sweep's replay, ROA's bisection and a test all call
it. The four batch jobs of the repository are uses of it: the Monte Carlo sweep
(:mod:`sim.sweep`), the region of attraction's grid and axis scan (:mod:`sim.roa`), and the
paper's weight sweep and compensation table.

    from sim.study import Grid, Study, run_study
    study = Study(Grid((("b", (0.0, 1.0)), ("a", (1.0, 2.0, 3.0)))), factory, metric)
    records = run_study(study, workers=2)                 # local processes (joblib, loky)
    records = run_study(study, scheduler="tcp://10.0.0.5:8786")   # a dask.distributed cluster
    study.record(4)                                       # one index again, alone

Execution (:func:`run_study`, :func:`chunk_results`): the indices are cut into chunks
(:func:`evaluate` of a chunk is the unit of work), run in this process (one worker or one
chunk), in local worker processes through joblib's loky backend (each ends with this process,
also when it is SIGKILLed: :func:`serve_parent`), or on a Dask cluster. Records come back in
index order.

Results folder (:func:`run_into`): a study whose records are table rows can be written into a
folder as it runs, one chunk at a time, and resumed: ``results.csv`` (the rows, appended per
chunk), ``runs.jsonl`` (a note per run: its seed, point, message), ``NAME.json`` (the study's
description, digest, inputs and versions, written before the first row) and the marker
:data:`synth.files.MARKER`. The same study started again on the folder skips the indices
already written; another study (digest) or other inputs (kernels resynthesised since) are
refused, and so is a non-empty folder hjb-synth did not write. One writer at a time: the folder
holds :data:`sim.lock.LOCK` while it runs (:func:`sim.lock.folder_lock`).
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.atomic import check_folder, json_text, write_bytes, write_text
from sim.lock import LOCK, folder_lock
from synth.datafile import NestingError, json_loads
from synth.files import MARKER, marker_bytes

__all__ = [
    "Grid",
    "Listed",
    "MonteCarlo",
    "Study",
    "StudyError",
    "Table",
    "chunk_results",
    "default_chunk",
    "evaluate",
    "read_meta",
    "read_rows",
    "run_into",
    "run_study",
    "serve_parent",
]


class StudyError(ValueError):
    """Bad study input (results folder, scheduler address, index): one line for the user."""


# ----------------------------------------------------------------------------- samplers


@dataclass(frozen=True)
class MonteCarlo:
    """``runs`` points, point ``i`` drawn by ``draw(rng)`` from its own child seed.

    ``rng`` is ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(i,)))``, the ``i``-th
    child of ``SeedSequence(seed)``: a point depends on the seed and its index only.
    """

    runs: int
    seed: int
    draw: Callable

    @property
    def size(self) -> int:
        return self.runs

    def rng(self, index: int) -> np.random.Generator:
        """The generator of point ``index``."""
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(int(index),)))

    def point(self, index: int):
        return self.draw(self.rng(index))

    def seed_of(self, index: int) -> dict:
        """What replays point ``index``: ``{"seed", "spawn_key"}``."""
        return {"seed": self.seed, "spawn_key": [int(index)]}


@dataclass(frozen=True)
class Grid:
    """The cells of the product of ``axes`` (``((name, values), ...)``), the last axis
    fastest: a cell is ``{name: value}``."""

    axes: tuple

    @property
    def size(self) -> int:
        return math.prod(len(values) for _, values in self.axes)

    def point(self, index: int) -> dict:
        shape = [len(values) for _, values in self.axes]
        cell = np.unravel_index(int(index), shape)
        return {name: values[k] for (name, values), k in zip(self.axes, cell, strict=True)}


@dataclass(frozen=True)
class Listed:
    """The given ``points``, in order."""

    points: tuple

    @property
    def size(self) -> int:
        return len(self.points)

    def point(self, index: int):
        return self.points[int(index)]


@dataclass(frozen=True)
class Study:
    """A sampler, a factory and a metric (module docstring); plain data that travels to
    worker processes as is (its callables must be picklable by cloudpickle)."""

    sampler: MonteCarlo | Grid | Listed
    factory: Callable
    metric: Callable

    @property
    def size(self) -> int:
        return self.sampler.size

    def point(self, index: int):
        """The point of run ``index`` (:class:`StudyError` outside ``0..size-1``)."""
        if not 0 <= int(index) < self.size:
            raise StudyError(f"run index {index} is outside 0..{self.size - 1}")
        return self.sampler.point(int(index))

    def record(self, index: int, point=None):
        """The record of run ``index``: ``metric(index, point, factory(point))``."""
        point = self.point(index) if point is None else point
        return self.metric(int(index), point, self.factory(point))


# ----------------------------------------------------------------------------- execution


def evaluate(study: Study, indices, parent: int | None = None) -> list[tuple[int, object]]:
    """``[(index, record), ...]`` of ``indices``: the unit of work of a process or worker.

    ``parent``: pid of the study's process, when this runs in one of its local workers
    (:func:`serve_parent`)."""
    if parent is not None:
        serve_parent(parent)
    return [(int(i), study.record(i)) for i in indices]


def serve_parent(parent: int) -> None:
    """In a local worker process of ``parent``: exit as soon as the parent is gone, so a
    SIGKILLed study leaves no worker running (:func:`sim.parallel.exit_with_parent`), and
    leave Ctrl-C to the parent, which stops the workers and reports in one line. Nothing
    happens in the parent."""
    from sim.parallel import exit_with_parent

    if exit_with_parent(parent) and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def default_chunk(size: int, workers: int, most: int = 250) -> int:
    """Runs per chunk: about four chunks per worker, at most ``most``."""
    return max(1, min(most, math.ceil(size / (4 * max(1, workers)))))


def _workers(workers: int | None) -> int:
    return max(1, workers or os.cpu_count() or 1)


def chunk_results(study: Study, chunks: list, *, workers=None, client=None) -> Iterable[list]:
    """:func:`evaluate` of every chunk, in the order they complete: on the Dask ``client``,
    else in local processes through joblib (loky workers), else in this process (one worker
    or one chunk)."""
    if client is not None:
        from distributed import as_completed

        futures = [client.submit(evaluate, study, c, pure=False) for c in chunks]
        for future in as_completed(futures):
            yield future.result()
        return
    workers = _workers(workers)
    if workers <= 1 or len(chunks) <= 1:
        for c in chunks:
            yield evaluate(study, c)
        return
    import warnings

    from joblib import Parallel, delayed, parallel_config

    # an interrupted study says so in one line (sim.cli); joblib's note that it cancelled the
    # chunks in flight would be a second (they run again on resume)
    warnings.filterwarnings("ignore", r"\d+ tasks which were still being processed")
    parent = os.getpid()
    with parallel_config(backend="loky", initializer=serve_parent, initargs=(parent,)):
        parallel = Parallel(n_jobs=min(workers, len(chunks)), return_as="generator_unordered")
    # Ctrl-C in a terminal signals the workers too. This call starts them, with SIGINT ignored:
    # a disposition they keep across exec, so none prints a traceback while it imports (a
    # Ctrl-C during the call itself, a fraction of a second, is ignored: press it again).
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        results = parallel(delayed(evaluate)(study, c, parent) for c in chunks)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    yield from results


def dask_client(scheduler, timeout: float):
    """``(client, owned)`` for ``scheduler``: a ``tcp://HOST:PORT`` address, an object with
    ``scheduler_address`` (a ``distributed.LocalCluster``) or a ``distributed.Client``;
    ``owned``: this call opened it (close it when done)."""
    try:
        import distributed
    except ImportError:
        raise StudyError(
            "--scheduler needs dask.distributed: pip install 'hjb-synth[dask]'"
        ) from None
    if isinstance(scheduler, distributed.Client):
        return scheduler, False
    address = scheduler.scheduler_address if hasattr(scheduler, "scheduler_address") else scheduler
    if isinstance(address, str) and "://" not in address:
        raise StudyError(f"scheduler address {address!r}: expected tcp://HOST:PORT")
    try:
        client = distributed.Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise StudyError(
            f"cannot reach the dask scheduler at {address} within {timeout:g} s "
            f"({type(exc).__name__})"
        ) from None
    return client, True


def run_study(
    study: Study,
    indices=None,
    *,
    workers: int | None = None,
    scheduler=None,
    connect_timeout: float = 5.0,
    chunk: int | None = None,
    progress: Callable | None = None,
) -> list:
    """The records of ``indices`` (default every index), in index order.

    Parameters
    ----------
    workers : local processes (default ``os.cpu_count()``); 1 runs in this process.
    scheduler : None (local), or a Dask scheduler (:func:`dask_client`).
    chunk : runs per unit of work (default :func:`default_chunk`).
    progress : ``progress(n)`` after each chunk of ``n`` runs.
    """
    indices = list(range(study.size)) if indices is None else [int(i) for i in indices]
    n = _workers(workers)
    chunk = chunk or default_chunk(len(indices), n)
    chunks = [indices[k : k + chunk] for k in range(0, len(indices), chunk)]
    client, owned = (None, False)
    if scheduler is not None:
        client, owned = dask_client(scheduler, connect_timeout)
    try:
        out: dict[int, object] = {}
        for results in chunk_results(study, chunks, workers=n, client=client):
            out.update(results)
            if progress is not None:
                progress(len(results))
    finally:
        if owned:
            client.close()
    return [out[i] for i in indices]


# ----------------------------------------------------------------------------- results folder


@dataclass(frozen=True)
class Table:
    """How a study's records are stored in a results folder (:func:`run_into`).

    Attributes
    ----------
    name : the folder's description is ``NAME.json``; also the marker's command
        (``sim NAME``).
    columns : of ``results.csv``; the first is ``index``.
    digest : identifies the study (a resumed study must have the same).
    meta : the description written to ``NAME.json`` (digest, inputs, columns added).
    row : ``row(record) -> {column: value}``. note : ``note(record) -> dict`` for
        ``runs.jsonl``.
    text_columns : columns read back as text (:func:`read_rows`); integer_columns as ints.
    """

    name: str
    columns: tuple
    digest: str
    meta: dict
    row: Callable
    note: Callable
    text_columns: tuple = ()
    integer_columns: tuple = ("index",)
    files: tuple = field(default=())

    @property
    def meta_file(self) -> str:
        return f"{self.name}.json"

    @property
    def all_files(self) -> tuple:
        return ("results.csv", "runs.jsonl", self.meta_file, LOCK, *self.files)


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "nan")
    return str(value)


def _trim_partial_line(path: Path) -> None:
    """Drop a last line left without its newline by an interrupted append."""
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def _done_indices(path: Path) -> set[int]:
    if not path.is_file():
        return set()
    lines = path.read_text().splitlines()
    return {int(line.split(",", 1)[0]) for line in lines[1:] if line}


def read_rows(folder, text_columns=(), integer_columns=("index",)) -> list[dict]:
    """Rows of ``folder/results.csv`` sorted by index, typed (numbers, bools, None; the
    ``text_columns`` as text, the ``integer_columns`` as ints)."""
    import csv

    def typed(key, text):
        if text == "":
            return None
        if key in text_columns:
            return text
        if text in ("true", "false"):
            return text == "true"
        if key in integer_columns:
            return int(text)
        return float(text)

    with open(Path(folder) / "results.csv", newline="") as fh:
        rows = [{k: typed(k, v) for k, v in row.items()} for row in csv.DictReader(fh)]
    return sorted(rows, key=lambda row: row["index"])


def read_meta(folder: Path, name: str) -> dict | None:
    """The description ``folder/NAME.json``, or None if there is none."""
    path = Path(folder) / f"{name}.json"
    if not path.is_file():
        return None
    try:
        return json_loads(path.read_text(), str(path))
    except NestingError:
        raise StudyError(f"{path} is nested too deep: not overwriting it") from None
    except ValueError:
        raise StudyError(f"{path} is not valid JSON: not overwriting it") from None


def _check_digest(folder: Path, table: Table, meta: dict) -> None:
    if meta.get("digest") != table.digest:
        raise StudyError(
            f"results folder {folder} holds a different {table.name} config "
            f"(digest {str(meta.get('digest'))[:12]} != {table.digest[:12]}); "
            "use another --out"
        )


def _open_results(folder: Path, table: Table, inputs: dict) -> set[int]:
    """Create or check ``folder``; the indices already done."""
    if folder.exists() and not folder.is_dir():
        raise StudyError(f"results path {folder} exists and is not a folder")
    meta = read_meta(folder, table.name) if folder.is_dir() else None
    ours = {LOCK, MARKER}
    if meta is None and folder.is_dir() and any(p.name not in ours for p in folder.iterdir()):
        raise StudyError(f"results folder {folder} is not empty and holds no {table.meta_file}")
    if meta is not None:
        _check_digest(folder, table, meta)
        recorded = meta.get("kernels", {})
        changed = sorted(
            key
            for key in set(inputs) | set(recorded)
            if inputs.get(key, {}).get("sha256") != recorded.get(key, {}).get("sha256")
        )
        if changed:
            raise StudyError(
                f"results folder {folder} was run with other kernels ({', '.join(changed)} "
                "changed since: regenerated or resynthesised); resuming would mix them: "
                "use another --out"
            )
        for name in ("results.csv", "runs.jsonl"):
            _trim_partial_line(folder / name)
        done = _done_indices(folder / "results.csv")
        _keep_notes_of(folder / "runs.jsonl", done)
        return done
    folder.mkdir(parents=True, exist_ok=True)
    from sim.provenance import versions

    meta = {
        "digest": table.digest,
        **table.meta,
        "kernels": inputs,
        "columns": list(table.columns),
        "versions": versions(),
    }
    (folder / "results.csv").write_text(",".join(table.columns) + "\n")
    (folder / "runs.jsonl").write_text("")
    write_text(folder / table.meta_file, json_text(meta, indent=2, sort_keys=True) + "\n")  # last
    return set()


def _keep_notes_of(path: Path, done: set[int]) -> None:
    """Rewrite ``runs.jsonl`` with one line per index of ``done`` (the first), dropping the
    notes of runs whose table row an interruption lost (they run again on resume)."""
    if not path.is_file():
        return
    lines = path.read_text().splitlines()
    kept, seen = [], set()
    for line in lines:
        try:
            index = json.loads(line)["index"]
        except (ValueError, KeyError, TypeError):
            continue
        if index in done and index not in seen:
            seen.add(index)
            kept.append(line + "\n")
    if len(kept) < len(lines):  # an interruption left lines to drop
        write_text(path, "".join(kept))


def _append(folder: Path, table: Table, results: list[tuple[int, object]]) -> None:
    results = sorted(results, key=lambda item: item[0])
    with open(folder / "runs.jsonl", "a") as fh:
        fh.writelines(json.dumps(table.note(rec), sort_keys=True) + "\n" for _, rec in results)
    with open(folder / "results.csv", "a") as fh:  # last: a row in the table means done
        rows = (table.row(rec) for _, rec in results)
        fh.writelines(",".join(_cell(row[c]) for c in table.columns) + "\n" for row in rows)
        fh.flush()
        os.fsync(fh.fileno())


def run_into(
    folder,
    table: Table,
    make: Callable,
    *,
    workers: int | None = None,
    scheduler=None,
    connect_timeout: float = 5.0,
    chunk: int = 100,
    progress=None,
    max_chunks: int | None = None,
) -> list[dict]:
    """Run (or resume) a study into the results ``folder``; the rows of the whole table.

    ``make()`` returns ``(study, inputs)``: called once the folder is locked and its digest
    checked (so a refused folder costs no synthesis), ``inputs`` being ``{key: {"sha256",
    ...}}`` of what the runs depend on (checked on resume). ``progress``: a
    :class:`sim.progress.Progress`-like object (``update(n)``, ``close()``) made by
    ``progress(done)``, or None. ``max_chunks``: stop after that many chunks (to test
    resumption).

    Raises
    ------
    StudyError
        The folder holds another study or is not a results folder, an unreachable scheduler.
    sim.atomic.FolderError
        A non-empty folder hjb-synth did not write.
    sim.lock.LockedError
        Another process writes the folder now.
    """
    folder = Path(folder)
    check_folder(folder)  # a folder hjb-synth did not write is refused, untouched
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    marked = not (folder / MARKER).exists()
    if marked:  # before the lock: a second writer sees a folder of ours, held by the first
        write_bytes(folder / MARKER, marker_bytes(f"sim {table.name}", table.all_files))
    try:
        with folder_lock(folder):
            if (meta := read_meta(folder, table.name)) is not None:
                _check_digest(folder, table, meta)  # before any synthesis or connection
            client, owned = (None, False)
            if scheduler is not None:
                client, owned = dask_client(scheduler, connect_timeout)
            try:
                study, inputs = make()
                done = _open_results(folder, table, inputs)
                todo = [i for i in range(study.size) if i not in done]
                chunks = [todo[k : k + chunk] for k in range(0, len(todo), chunk)]
                if max_chunks is not None:
                    chunks = chunks[:max_chunks]
                bar = progress(len(done)) if progress is not None else None
                try:
                    for results in chunk_results(study, chunks, workers=workers, client=client):
                        _append(folder, table, results)  # each chunk as it completes
                        if bar is not None:
                            bar.update(len(results))
                finally:
                    if bar is not None:
                        bar.close()
            finally:
                if owned:
                    client.close()
            return read_rows(folder, table.text_columns, table.integer_columns)
    finally:  # a study refused before its first file leaves the folder as it found it
        if marked and {p.name for p in folder.iterdir()} == {MARKER}:
            (folder / MARKER).unlink()
            if created:
                folder.rmdir()
