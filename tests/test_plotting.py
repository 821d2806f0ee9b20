"""sim.plotting: figures drawn from rounded data, under matplotlib's defaults, without the
matplotlib version in the file (issue 10: the same PNG bytes on any CPU)."""

import io

import matplotlib
import numpy as np

from sim.plotting import DIGITS, figure, plotted


def _png(x, y, **rc) -> bytes:
    buf = io.BytesIO()
    with matplotlib.rc_context(rc), figure(buf, dpi=100, format="png", figsize=(8, 4)) as fig:
        ax = fig.subplots()
        ax.plot(x, y)
        fig.tight_layout()
    return buf.getvalue()


def _raw_png(x, y) -> bytes:
    """The same figure drawn by plain matplotlib, no rounding."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    ax.plot(x, y)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=100, format="png", metadata={"Software": None})
    return buf.getvalue()


def _signal():
    t = np.arange(12001) * 0.01
    return t, 0.28 * np.sin(2 * np.pi * 0.29 * t) + 0.05 * np.sin(2 * np.pi * 1.44 * t)


def test_linear_series_are_rounded_to_digits_of_their_extent():
    y = np.array([0.123456789, -0.2, 0.3, np.nan])
    # extent 0.5: a quantum of 10**(floor(log10 0.5) - DIGITS + 1) = 1e-5 for 5 digits
    quantum = 10.0 ** (np.floor(np.log10(0.5)) - DIGITS + 1)
    out = plotted(y)
    assert np.isnan(out[-1])
    np.testing.assert_allclose(out[:3], np.round(y[:3] / quantum) * quantum, rtol=0, atol=0)
    assert abs(out[0] - y[0]) <= quantum / 2
    # a constant series by its magnitude, an all-zero one unchanged
    assert np.isclose(plotted([2.718281828] * 2)[0], round(2.718281828, DIGITS - 1), 1e-15, 0)
    assert list(plotted([0.0, 0.0])) == [0.0, 0.0]
    assert plotted(["a", "b"]) == ["a", "b"]


def test_log_axes_keep_digits_of_each_value():
    y = np.array([3.14159265e-12, 2.71828183e-3, 0.0])
    out = plotted(y, log=True)
    assert out[2] == 0.0
    for a, b in zip(out[:2], y[:2], strict=True):
        assert np.isclose(a, float(f"{b:.{DIGITS - 1}e}"), rtol=1e-15, atol=0)
    assert out[0] != 0.0  # not swallowed by the quantum of the largest value


def test_data_that_differ_below_the_quantum_give_identical_bytes():
    t, y = _signal()
    base = plotted(y)
    quantum = 10.0 ** (np.floor(np.log10(np.ptp(y))) - DIGITS + 1)
    # another machine's last bits: every point moved, by less than half a quantum
    moved = base + np.random.default_rng(1).uniform(-0.4, 0.4, base.size) * quantum
    assert np.array_equal(plotted(moved), base)
    assert _raw_png(t, base) != _raw_png(t, moved)  # drawn as they are, the pixels move
    assert _png(t, base) == _png(t, moved)


def test_pngs_do_not_depend_on_the_users_rc_or_carry_the_matplotlib_version():
    t, y = _signal()
    plain = _png(t, y)
    assert _png(t, y, **{"lines.linewidth": 4.0, "axes.grid": True}) == plain
    assert b"Software" not in plain and b"atplotlib" not in plain
