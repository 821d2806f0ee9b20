"""Diverged means diverged (issue 11, defect 5), on both engines.

A state beyond the bound at t = 0, or a non-finite one, is status ``"diverged"``, never
``"failed"`` / ``step_too_small`` with NaN rows; the API's ``bound`` is the one both engines
stop at; the reference engine's work is bounded by an evaluation budget.
"""

import shutil

import numpy as np
import pytest

import sim
from sim import stick_slip
from sim.compiled import run_compiled
from sim.friction import from_name

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
ENGINES = [pytest.param("compiled", marks=needs_cc), "reference"]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("x0", [(1e300, 0.0, 0.0, 0.0), (0.0, 0.1, 2e6, 0.0)])
def test_a_start_beyond_the_bound_is_diverged_at_t0(engine, x0):
    result = sim.simulate("noc3", "lugre", x0, 1.0, engine=engine)
    assert result.status == "diverged" and result.t_end == 0.0, result.message
    assert result.config["solver"]["engine"] == engine


@pytest.mark.parametrize("engine", ENGINES)
def test_the_api_bound_is_where_both_engines_stop(engine):
    result = sim.simulate("noc3", "lugre", (0.0, 0.3, 0.0, 0.0), 30.0, engine=engine, bound=0.5)
    assert result.status == "diverged", result.message
    assert 0.09 < result.t_end < 0.12  # |X| passes 0.5 m near 0.106 s (the default: falls)
    assert np.all(np.isfinite(result.x)) and np.abs(result.x).max() <= 0.5 + 1e-6


@needs_cc
def test_the_kernel_reports_diverged_at_t0_under_its_default_bound():
    run = run_compiled("lqr", (1e300, 0.0, 0.0, 0.0), t_final=1.0, friction="none")
    assert run.status == "diverged" and run.t_end == 0.0 and run.t.size == 1


@needs_cc
def test_an_infinite_bound_still_runs_and_a_larger_one_accepts_a_far_start():
    assert (
        run_compiled("lqr", (0.0, 0.1, 0.0, 0.0), t_final=1.0, friction="none", bound=np.inf).status
        == "ok"
    )
    run = run_compiled("lqr", (2e6, 0.0, 0.0, 0.0), t_final=1e-3, friction="none", bound=1e7)
    assert run.status != "diverged" and run.t_end > 0.0  # beyond 1e6, inside the bound


def _free_cart(t, x, applied):
    return np.array([x[1], applied])


def test_the_reference_path_stops_at_its_evaluation_budget():
    sol = stick_slip.simulate(
        _free_cart, [0.0, 1.0], (0.0, 1e6), from_name("none"), u=0.0, position_index=0,
        velocity_index=1, max_step=1e-3, max_evaluations=500,
    )  # fmt: skip
    assert sol.status == "failed" and "(max_evaluations)" in sol.message
    assert sol.t[-1] < 1.0  # stopped early, not after 1e6 s of 1 ms steps


def test_the_reference_path_reports_a_non_finite_start_as_diverged():
    sol = stick_slip.simulate(
        _free_cart, [np.nan, 1.0], (0.0, 1.0), from_name("lugre"), u=0.0, position_index=0,
        velocity_index=1,
    )  # fmt: skip
    assert sol.status == "diverged" and sol.z is not None


def test_a_budget_spent_on_the_full_harness_is_a_failed_run_with_its_start_row(monkeypatch):
    monkeypatch.setattr(stick_slip, "MAX_EVALUATIONS", 50)
    result = sim.simulate("lqr", "lugre", (0.0, 0.3, 0.0, 0.0), 5.0, engine="reference")
    assert result.status == "failed" and "(max_evaluations)" in result.message
    assert result.t.size >= 1 and np.all(np.isfinite(result.x))
