"""sim.plotting: autoscaled limits rounded outward, lines drawn at quantised device pixels and
cut to their pixel columns' extremes, matplotlib's defaults, no matplotlib version in the
file (issue 10: the same PNG bytes on any CPU)."""

import io

import matplotlib
import numpy as np
import pytest

from sim.plotting import (
    LIMIT_DIGITS,
    PIXEL_QUANTUM,
    column_extremes,
    figure,
    pixel_path,
    view_limits,
)


def test_autoscaled_limits_are_rounded_outward_to_digits_of_their_span():
    assert LIMIT_DIGITS == 3  # the hand-worked cases below are for 3 digits
    # span 0.8642: a quantum of 10**(-1 - 3 + 1) = 1e-3
    assert view_limits(0.12345, 0.98765) == (0.123, 0.988)
    assert view_limits(-0.98765, -0.12345) == (-0.988, -0.123)
    # span 1234.5: a quantum of 10
    assert view_limits(-3.5, 1231.0) == (-10.0, 1240.0)
    # an inverted axis keeps its direction; a limit on a grid point stays
    assert view_limits(0.98765, 0.12345) == (0.988, 0.123)
    assert view_limits(0.5, 0.98765) == (0.5, 0.988)
    # sticky edges (a pcolormesh's cells) are kept; degenerate and infinite limits unchanged
    assert view_limits(0.12345, 0.98765, keep={0.12345}) == (0.12345, 0.988)
    assert view_limits(1.0, 1.0) == (1.0, 1.0)
    assert view_limits(-np.inf, 1.0) == (-np.inf, 1.0)
    # a log axis in decades of log10: 10**-12.3456 .. 10**-2.5 span 9.8456 -> 0.01 decade
    lo, hi = view_limits(10**-12.3456, 10**-2.5, log=True)
    assert np.isclose(np.log10(lo), -12.35, rtol=0, atol=1e-12)
    assert np.isclose(np.log10(hi), -2.5, rtol=0, atol=1e-12)
    assert view_limits(0.0, 1.0, log=True) == (0.0, 1.0)


def test_vertices_move_to_the_centre_of_their_quarter_pixel_cell():
    x = np.array([0.0, 0.1, 0.2499, 0.25, 3.99, -0.01, np.nan])
    y = np.array([10.0, 10.13, 10.37, 10.5, 10.6, 10.74, 11.0])
    xq, yq = pixel_path(x, y, reduce=False)
    assert PIXEL_QUANTUM == 0.25
    np.testing.assert_array_equal(xq[:-1], [0.125, 0.125, 0.125, 0.375, 3.875, -0.125])
    np.testing.assert_array_equal(yq, [10.125, 10.125, 10.375, 10.625, 10.625, 10.625, 11.125])
    assert np.isnan(xq[-1])
    # off any tie of Agg's 1/256-px rounding and of matplotlib's snapping to pixel centres
    finite = xq[np.isfinite(xq)]
    assert np.all(np.abs(finite * 256 - np.round(finite * 256)) == 0)
    fraction = finite - np.floor(finite)
    ties = np.min(np.abs(fraction[:, None] - np.array([0.0, 0.5, 1.0])), axis=1)
    assert np.all(ties == PIXEL_QUANTUM / 2)


def _extremes_by_hand(x, y):
    """column_extremes written as a loop: per run of one column, first, min, max, last."""
    keep = np.zeros(x.size, dtype=bool)
    i = 0
    while i < x.size:
        j = i
        finite = np.isfinite(x[i]) and np.isfinite(y[i])
        while (
            finite
            and j + 1 < x.size
            and np.isfinite(x[j + 1])
            and np.isfinite(y[j + 1])
            and np.floor(x[j + 1]) == np.floor(x[i])
        ):
            j += 1
        run = y[i : j + 1]
        for k in (i, j, i + int(np.argmin(run)), i + int(np.argmax(run))):
            keep[k] = True
        i = j + 1
    return keep


def test_each_pixel_column_keeps_its_first_lowest_highest_and_last_vertex():
    rng = np.random.default_rng(7)
    x = np.sort(rng.uniform(0, 40, 2000))
    y = np.round(rng.normal(0, 3, 2000) * 4) / 4  # many ties, resolved by the first
    y[[5, 900]] = np.nan
    x[1500] = np.inf
    np.testing.assert_array_equal(column_extremes(x, y), _extremes_by_hand(x, y))
    # a path that revisits columns (a phase portrait) is cut run by run
    s = np.linspace(0, 6 * np.pi, 3000)
    x, y = 20 * np.cos(s) + 50, 20 * np.sin(s) + 50
    keep = column_extremes(x, y)
    np.testing.assert_array_equal(keep, _extremes_by_hand(x, y))
    assert keep.sum() < 3000 / 2
    # each column spans the same pixels after the cut
    xk, yk = pixel_path(x, y)
    xq, yq = pixel_path(x, y, reduce=False)
    for c in np.unique(np.floor(xq)):
        assert yk[np.floor(xk) == c].min() == yq[np.floor(xq) == c].min()
        assert yk[np.floor(xk) == c].max() == yq[np.floor(xq) == c].max()


def test_a_coordinate_flips_its_cell_with_probability_distance_over_quantum():
    # the docstring's estimate of a figure's flips: d / PIXEL_QUANTUM per coordinate
    rng = np.random.default_rng(3)
    y = rng.uniform(0, 500, 400_000)
    for d in (0.01, 0.002):
        moved = pixel_path(y, y + d, reduce=False)[0] != pixel_path(y + d, y, reduce=False)[0]
        rate, expected = moved.mean(), d / PIXEL_QUANTUM
        assert abs(rate - expected) < 5 * np.sqrt(expected / y.size), (d, rate)


T = np.arange(6001) * 0.01


def _series():
    """Three dense lines, a legend placed by matplotlib's "best", and a log-scaled spectrum."""
    y1 = 0.28 * np.sin(2 * np.pi * 0.29 * T) + 0.05 * np.sin(2 * np.pi * 1.44 * T)
    y2 = 0.2 * np.exp(-T / 20) * np.cos(2 * np.pi * 0.87 * T)
    y3 = y1 + y2 + 0.01 * np.sin(2 * np.pi * 7.3 * T)
    f = np.arange(1, 3001) * 0.01
    spectrum = 1e-3 / (1 + ((f - 0.29) / 0.02) ** 2) + 1e-8 * (1 + np.sin(f) ** 2)
    return [(T, y1), (T, y2), (T, y3), (f, spectrum)]


def _draw(series, quantised: bool = True):
    """``(png bytes, figure)`` of ``series`` by sim.plotting (or by plain matplotlib)."""
    from matplotlib.figure import Figure

    buf = io.BytesIO()
    if quantised:
        context = figure(buf, dpi=100, format="png", figsize=(8, 6))
    else:
        context = matplotlib.style.context("default")
    with context as fig:
        fig = fig if quantised else Figure(figsize=(8, 6))
        top, bottom = fig.subplots(2, 1)
        for (x, y), label in zip(series[:3], ("a", "b", "a + b"), strict=True):
            top.plot(x, y, label=label)
        top.legend(loc="best")
        top.set(title="three lines", xlabel="t (s)")
        bottom.semilogy(*series[3])
        fig.tight_layout()
        if not quantised:
            fig.savefig(buf, dpi=100, format="png", metadata={"Software": None})
    return buf.getvalue(), fig


def _as_drawn(fig):
    """Each line's data moved to the vertices it was drawn at (in data coordinates)."""
    out = []
    for ax in fig.axes:
        for line in ax.lines:
            transform = line.get_transform()
            device = transform.transform(line.get_xydata())
            vertices = np.column_stack(pixel_path(device[:, 0], device[:, 1]))
            out.append(tuple(transform.inverted().transform(vertices).T))
    return out


def test_data_moved_by_a_millionth_draw_the_same_bytes():
    # Data as drawn (each vertex at the centre of its cell, the limits those they give) and
    # the same data moved by up to 1e-6 of each value: every vertex stays in its cell and
    # every limit on its grid, so the PNG is the same; drawn by plain matplotlib, the
    # millionth moves pixels. (Data at random positions in their cells flip one in
    # PIXEL_QUANTUM / (1e-6 * pixels per unit) coordinates: bench/plot_flip_bench.py.)
    drawn = _series()
    for _ in range(4):  # the limits of the drawn data can move a cell: redraw until fixed
        png, fig = _draw(drawn)
        again = _as_drawn(fig)
        fixed = all(
            a.shape == b.shape and np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.ptp(a))
            for u, v in zip(drawn, again, strict=True)
            for a, b in zip(u, v, strict=True)
        )
        if fixed:
            break
        drawn = again
    assert fixed
    assert sum(x.size for x, _ in drawn) < 0.5 * sum(x.size for x, _ in _series())
    rng = np.random.default_rng(11)
    moved = [(x, y * (1 + 1e-6 * rng.uniform(-1, 1, y.size))) for x, y in drawn]
    assert _draw(moved)[0] == png
    assert _draw(moved, quantised=False)[0] != _draw(drawn, quantised=False)[0]


def test_legends_at_best_go_where_matplotlib_puts_them():
    _, fig = _draw(_series())
    _, plain = _draw(_series(), quantised=False)
    for ax, ax_plain in zip(fig.axes, plain.axes, strict=True):
        if ax.get_legend():
            assert ax.get_legend()._loc == 0  # still "best" after drawing
            # the frame as drawn (Legend.draw sets it), in device pixels
            drawn = ax.get_legend().legendPatch.get_bbox().bounds
            assert np.allclose(drawn, ax_plain.get_legend().legendPatch.get_bbox().bounds)


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)


def test_the_quantised_figure_looks_like_matplotlibs_own():
    quantised = _pixels(_draw(_series())[0])
    plain = _pixels(_draw(_series(), quantised=False)[0])
    assert quantised.shape == plain.shape
    # grey levels 0..255: a line moved by at most 1/8 px changes edge pixels by a little
    assert np.mean(np.abs(quantised - plain)) < 1.0
    assert np.mean(np.abs(quantised - plain) > 64) < 0.003


@pytest.mark.parametrize("rc", [{"lines.linewidth": 4.0, "axes.grid": True}])
def test_pngs_do_not_depend_on_the_users_rc_or_carry_the_matplotlib_version(rc):
    plain = _draw(_series())[0]
    with matplotlib.rc_context(rc):
        assert _draw(_series())[0] == plain
    assert b"Software" not in plain and b"atplotlib" not in plain


def test_scatter_points_and_sticky_mesh_edges():
    buf = io.BytesIO()
    with figure(buf, dpi=100, format="png", figsize=(4, 3)) as fig:
        ax = fig.subplots()
        ax.pcolormesh([0.1234, 0.5678, 0.9012], [0.0, 1.0], [[0.0, 1.0]])
        ax.scatter([0.2, 0.31415], [0.5, 0.25])
        fig.tight_layout()
    # the mesh's sticky edges stay the limits; a scatter's points are drawn and restored
    assert ax.get_xlim() == (0.1234, 0.9012)
    assert ax.collections[1].get_offsets().tolist() == [[0.2, 0.5], [0.31415, 0.25]]
    assert buf.getvalue().startswith(b"\x89PNG")


def test_a_legend_at_best_costs_no_second_quantisation(monkeypatch):
    """Each line is quantised once per drawing: the legend at "best" is placed from the
    vertices the line is then cut from (savefig draws the figure once)."""
    import sim.plotting

    calls = []
    quantised = sim.plotting._quantised_data

    def counted(transform, xy, reduce):
        calls.append(len(xy))
        return quantised(transform, xy, reduce)

    monkeypatch.setattr(sim.plotting, "_quantised_data", counted)
    t = np.linspace(0.0, 1.0, 500)
    with figure(io.BytesIO(), dpi=50, format="png", figsize=(3, 2)) as fig:
        ax = fig.subplots()
        ax.plot(t, np.sin(6 * t), label="sin")
        ax.plot(t, np.cos(6 * t), label="cos")
        ax.legend()
    assert ax.get_legend()._loc == 0 and calls == [500, 500]
