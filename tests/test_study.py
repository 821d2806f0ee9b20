"""The study runner: samplers, replay per index, local processes and chunking change nothing."""

import functools
import itertools
import math

import numpy as np
import pytest

from sim.study import Grid, Listed, MonteCarlo, Study, StudyError, run_study


def _draw(rng):
    return {"a": float(rng.uniform(0, 1)), "k": int(rng.integers(10))}


def _factory(point):
    """A stand-in for a simulation: a pure function of the point."""
    return math.sin(7.0 * point["a"]) + point["k"]


def _metric(index, point, run):
    return (index, round(run, 12))


def test_monte_carlo_point_i_is_drawn_from_the_ith_child_seed():
    sampler = MonteCarlo(50, 20261217, _draw)
    children = np.random.SeedSequence(20261217).spawn(50)
    for i in (0, 7, 49):
        assert sampler.point(i) == _draw(np.random.default_rng(children[i]))
    assert MonteCarlo(10_000, 20261217, _draw).point(7) == sampler.point(7)  # not the size


def test_grid_cells_are_the_product_of_the_axes_last_axis_fastest():
    axes = (("b", (0.0, 1.0, 2.0)), ("a", (-1.0, 1.0)))
    grid = Grid(axes)
    product = [
        dict(zip(("b", "a"), cell, strict=True))
        for cell in itertools.product(*(v for _, v in axes))
    ]
    assert grid.size == 6 and [grid.point(i) for i in range(6)] == product


def test_a_point_outside_the_study_is_a_clear_error():
    study = Study(Listed(({"a": 0.1, "k": 1},)), _factory, _metric)
    with pytest.raises(StudyError, match="outside 0..0"):
        study.point(1)


@pytest.mark.parametrize("workers, chunk", [(1, 1), (1, 7), (2, 3)])
def test_records_are_the_same_whatever_the_workers_and_chunks(workers, chunk):
    """Each record is ``metric(factory(point))`` of its own index: serial per-index replay,
    one process or two (joblib, loky) and any chunking give the same list, in index order."""
    study = Study(MonteCarlo(20, 5, _draw), _factory, _metric)
    alone = [study.record(i) for i in range(20)]
    assert alone == [(i, round(_factory(study.point(i)), 12)) for i in range(20)]
    assert run_study(study, workers=workers, chunk=chunk) == alone
    assert run_study(study, [13, 2], workers=workers, chunk=chunk) == [alone[13], alone[2]]


def test_progress_counts_every_run_once():
    seen = []
    study = Study(Listed(tuple({"a": v, "k": 0} for v in np.linspace(0, 1, 9))), _factory, _metric)
    run_study(study, workers=1, chunk=4, progress=seen.append)
    assert seen == [4, 4, 1]


def test_dask_runs_the_same_records():
    distributed = pytest.importorskip("distributed")
    study = Study(MonteCarlo(12, 3, _draw), functools.partial(_factory), _metric)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        records = run_study(study, scheduler=cluster, chunk=5)
    assert records == [study.record(i) for i in range(12)]
