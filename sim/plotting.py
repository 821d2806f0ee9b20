"""The one place sim draws figures from data: same PNG bytes on any CPU.

A figure of a simulated signal is a picture of its last bits: Agg places each vertex to 1/256
of a pixel and antialiases the pixels a line crosses, so a trajectory that differs by 1e-12
(another libm path for sin or exp, another OpenBLAS kernel) moves vertices and gives other pixel
values. Every figure of sim is therefore drawn inside :func:`figure`, whose axes

1. **round their autoscaled limits** outward to :data:`LIMIT_DIGITS` digits of their span
   (:func:`view_limits`; a limit that sits on a sticky edge, e.g. of a ``pcolormesh``, is kept):
   the data-to-pixel transform, the ticks and their labels then depend on the data's extremes
   only through that coarse grid;
2. **draw every line in quantised device pixels** (:func:`pixel_path`, at draw time, once the
   layout and the limits are final): each vertex is moved to the centre of its cell of
   :data:`PIXEL_QUANTUM` (a quarter pixel) in x and y, and then a line without markers keeps
   of each run of consecutive vertices in one pixel column the first, the lowest, the highest
   and the last (the "M4" reduction, Jugel et al., VLDB 2014: a rasterised polyline keeps its
   pixels; antialiased, they change by less than one grey level of 255 on average). Both steps are functions of the quantised positions, with ties
   resolved by index, so identical quantised vertices give identical paths; scatter points
   (collection offsets) are quantised the same way without reduction, and a legend at
   ``loc="best"`` is placed from every quantised vertex before the cut (where matplotlib would
   put it). Agg's antialiased
   coverage and its path simplification are functions of the vertices alone, so identical
   vertices give identical pixels, and matplotlib's snapping (``floor``/``round`` to pixel
   centres) never meets a cell centre (k/4 + 1/8 px) at a tie;
3. are drawn under matplotlib's own defaults (``style.context("default")``: no user
   ``matplotlibrc``) by the Agg backend, and the PNG carries no ``Software`` entry (the
   matplotlib version), so the bytes are a function of the quantised vertices, the text and
   matplotlib alone.

**What can still flip, and how often.** Any map from reals to a grid has boundaries, and a
value closer to one than the machine difference falls on either side; two stages of rounding
do not help (a flip of the first stage crosses a boundary of the second with probability
q1/q2, so the total stays d/q2). What can be had is a small, stated probability. A coordinate
that differs by ``d`` pixels between two machines flips its cell with probability
``d / PIXEL_QUANTUM`` (a grid offset uniform against the data; tested), so a figure's expected
number of flips is the sum of that over the vertices it keeps on its canvas, plus
``d / quantum`` over its autoscaled limits. Measured by bench/plot_flip_bench.py between this
machine's default paths and ``OPENBLAS_CORETYPE=Sandybridge`` + glibc's non-FMA libm +
numpy's baseline SIMD (docs/benchmarks.md, "The same bytes on any CPU"):

- the 120 s compensation run (docs/compensation_run, 12 001 samples a line): drawn
  coordinates differ by up to 5.5e-5 px (2e-7 of a 250-px panel), the closest a differing
  one came to a boundary was 8.8e-6 px, and no vertex or limit flipped; expected flips per
  figure 6e-6 (fig11), 0.0045 (fig12), 0.0072 (fig13), 0.0089 (fig14_15), about 0.02 for the
  four (without the column cut: 0.05 to 0.13 each). Limits: below 1e-4;
- ``sim figures`` (8 PNGs): differences up to 2e-11 px, expected flips below 1e-7 a figure;
  ``sim roa``: the cells and lines are grid values, identical.

So about one such machine in fifty would draw one compensation figure with one vertex a
quarter pixel away: accepted, as the data themselves differ there by up to 1.7e-6 of their
extent (the ``N + SNS`` residual), and only a coarser picture would hide that.
The text a figure carries is not rounded here: tick labels follow the rounded limits; titles
and legends print data to the digits that carry meaning (``:.3g``; a flip there has a chance
of about d / 1e-3 of the value).

tests/test_plotting.py checks each step, and that data as drawn, moved by up to 1e-6 of each
value, draw the same bytes (and with matplotlib alone do not); tests/test_generated_on_any_cpu.py reruns the figure-writing commands under
another machine's paths and compares bytes.
"""

from __future__ import annotations

import functools
import math
from contextlib import contextmanager

import numpy as np

__all__ = [
    "LIMIT_DIGITS",
    "PIXEL_QUANTUM",
    "column_extremes",
    "figure",
    "pixel_path",
    "view_limits",
]

#: Cell of a drawn vertex, in device pixels (module docstring).
PIXEL_QUANTUM = 0.25
#: Digits of its span an autoscaled axis limit is rounded to (outward).
LIMIT_DIGITS = 3


def view_limits(lo: float, hi: float, log: bool = False, keep=()) -> tuple[float, float]:
    """``(lo, hi)`` rounded outward to a multiple of ``10**(floor(log10(hi - lo)) -
    LIMIT_DIGITS + 1)`` (on a logarithmic axis: of ``log10`` of the limits, in decades); a
    limit in ``keep`` (sticky edges) and non-finite or degenerate limits are returned as they
    are. The multiples are formed as integer / power of ten, so the same integers give the same
    doubles on any machine."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
        return lo, hi
    if log:
        if lo <= 0.0 or hi <= 0.0:
            return lo, hi
        a, b = view_limits(math.log10(lo), math.log10(hi))
        return (lo if lo in keep else 10.0**a), (hi if hi in keep else 10.0**b)
    flip = lo > hi  # an inverted axis keeps its direction
    low, high = (hi, lo) if flip else (lo, hi)
    exponent = math.floor(math.log10(high - low)) - LIMIT_DIGITS + 1
    scale = 10.0 ** abs(exponent)

    def on_grid(value: float, n: int) -> float:
        return value if value in keep else (n / scale if exponent < 0 else n * scale)

    if exponent < 0:
        low, high = on_grid(low, math.floor(low * scale)), on_grid(high, math.ceil(high * scale))
    else:
        low, high = on_grid(low, math.floor(low / scale)), on_grid(high, math.ceil(high / scale))
    return (high, low) if flip else (low, high)


def _quantised(values: np.ndarray) -> np.ndarray:
    """Each value at the centre of its cell of :data:`PIXEL_QUANTUM` (k/4 + 1/8 px)."""
    with np.errstate(invalid="ignore"):
        return (np.floor(values / PIXEL_QUANTUM) + 0.5) * PIXEL_QUANTUM


def pixel_path(x, y, reduce: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Device coordinates ``x, y`` (pixels) as drawn: each quantised to the centre of its
    :data:`PIXEL_QUANTUM` cell and, with ``reduce``, only the vertices :func:`column_extremes`
    keeps."""
    xq, yq, keep = _cells(x, y, reduce)
    return (xq[keep], yq[keep]) if reduce else (xq, yq)


def _cells(x, y, reduce: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(xq, yq, keep)``: every vertex of :func:`pixel_path` and which of them it keeps
    (all without ``reduce``)."""
    xq = _quantised(np.asarray(x, dtype=float))
    yq = _quantised(np.asarray(y, dtype=float))
    keep = column_extremes(xq, yq) if reduce else np.ones(xq.size, dtype=bool)
    return xq, yq, keep


def column_extremes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Which vertices of the polyline ``x, y`` (device pixels) to keep: of each run of
    consecutive finite vertices in one pixel column (``floor(x)``), the first, the lowest,
    the highest and the last (the first of equal ones); every non-finite vertex (a gap)."""
    finite = np.isfinite(x) & np.isfinite(y)
    column = np.floor(np.where(finite, x, 0.0))
    # a run starts where the column changes or a gap begins or ends
    start = np.ones(x.size, dtype=bool)
    start[1:] = ~((column[1:] == column[:-1]) & finite[1:] & finite[:-1])
    first = np.flatnonzero(start)
    if first.size == x.size:
        return start
    last = np.append(first[1:], x.size) - 1
    run = np.cumsum(start) - 1
    ranked = np.where(finite, y, 0.0)
    index = np.arange(x.size)
    keep = np.zeros(x.size, dtype=bool)
    keep[first] = keep[last] = True
    for extreme in (np.minimum, np.maximum):
        value = extreme.reduceat(ranked, first)
        chosen = np.full(first.size, x.size)
        np.minimum.at(chosen, run, np.where(ranked == value[run], index, x.size))
        keep[chosen] = True
    return keep


def _quantised_data(transform, xy: np.ndarray, reduce: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(data, keep)``: the data points ``xy`` moved to the centres of their
    :data:`PIXEL_QUANTUM` cells under ``transform`` and mapped back (every point: that lands
    within 1e-12 px of the cell centres, far from Agg's 1/256-px rounding), and which of them
    :func:`pixel_path` keeps with ``reduce`` (all without)."""
    device = transform.transform(xy)
    x, y, keep = _cells(device[:, 0], device[:, 1], reduce)
    with np.errstate(all="ignore"):
        return transform.inverted().transform(np.column_stack([x, y])), keep


def _quantised_line(line) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_quantised_data` of ``line``'s data, reduced if it is a plain line (no markers,
    no steps)."""
    plain = line.get_marker() in (None, "", " ", "None", "none")
    plain = plain and line.get_drawstyle() == "default"
    return _quantised_data(line.get_transform(), line.get_xydata(), plain)


def _best_location(legend, renderer) -> int:
    """The location code matplotlib's ``loc="best"`` picks for ``legend`` from its axes' lines
    as they are now (Legend._find_best_position returns the corner of one of them)."""
    from matplotlib.transforms import Bbox

    box = legend._legend_box.get_bbox(renderer)
    best = legend._find_best_position(box.width, box.height, renderer)
    size = Bbox.from_bounds(0, 0, box.width, box.height)
    anchor = legend.get_bbox_to_anchor()
    for code in range(1, len(legend.codes)):
        if tuple(legend._get_anchored_bbox(code, size, anchor, renderer)) == tuple(best):
            return code
    raise AssertionError("loc='best' chose no location code")  # pragma: no cover


@functools.cache
def _figure_class():
    """The quantising Axes and the Figure whose subplots use it (matplotlib imported here)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.axes import Axes
    from matplotlib.collections import PathCollection
    from matplotlib.figure import Figure

    class QuantisedAxes(Axes):
        """Axes whose autoscaled limits are rounded (:func:`view_limits`) and whose lines and
        scatter points are drawn at quantised device positions (:func:`pixel_path`)."""

        def autoscale_view(self, tight=None, scalex=True, scaley=True):
            super().autoscale_view(tight, scalex, scaley)
            for name, wanted in (("x", scalex), ("y", scaley)):
                axis = self._axis_map[name]
                if not (wanted and axis._get_autoscale_on()):
                    continue
                sticky = {
                    v
                    for ax in self._shared_axes[name].get_siblings(self)
                    for artist in ax._get_data_children()
                    for v in getattr(artist.sticky_edges, name)
                }
                lo, hi = axis.get_view_interval()
                rounded = view_limits(lo, hi, axis.get_scale() == "log", sticky)
                if rounded != (lo, hi):
                    getattr(self, f"set_{name}bound")(*rounded)

        def draw(self, renderer):
            # the limits and the position the drawing uses (Axes.draw does both again)
            self._unstale_viewLim()
            locator = self.get_axes_locator()
            self.apply_aspect(locator(self, renderer) if locator else None)
            lines = [(line, line.get_data(orig=True)) for line in self.lines]
            # each line quantised once, from its own data (before any is set)
            drawn = [(line, *_quantised_line(line)) for line, _ in lines if len(line.get_xydata())]
            scattered = [
                (c, c.get_offsets())
                for c in self.collections
                if isinstance(c, PathCollection) and len(c.get_offsets())
            ]
            legend = self.get_legend()
            best = legend is not None and legend._loc == 0
            default = best and legend._loc_used_default
            try:
                for c, offsets in scattered:
                    c.set_offsets(_quantised_data(c.get_offset_transform(), offsets, False)[0])
                # a legend at "best" is placed from every (quantised) vertex, as matplotlib
                # places it from every vertex it is given; only then are the lines cut
                if best:
                    for line, data, _ in drawn:
                        line.set_data(data[:, 0], data[:, 1])
                    legend._loc = _best_location(legend, renderer)
                for line, data, keep in drawn:
                    line.set_data(data[keep, 0], data[keep, 1])
                super().draw(renderer)
            finally:
                for line, data in lines:
                    line.set_data(*data)
                for c, offsets in scattered:
                    c.set_offsets(offsets)
                if best:
                    legend._loc = 0
                    legend._loc_used_default = default

    class QuantisedFigure(Figure):
        """A Figure whose ``add_subplot`` (and so ``subplots``) makes :class:`QuantisedAxes`."""

        def add_subplot(self, *args, **kwargs):
            kwargs.setdefault("axes_class", QuantisedAxes)
            return super().add_subplot(*args, **kwargs)

    return QuantisedFigure


@contextmanager
def figure(path, *, dpi: int, format: str | None = None, **kwargs):
    """A matplotlib Figure (``kwargs``: ``figsize``, ``layout``...) drawn under matplotlib's
    defaults, saved to ``path`` (a file name, or a binary file object with ``format``) at
    ``dpi`` when the block ends without an exception (module docstring)."""
    import matplotlib.style

    with matplotlib.style.context("default"):
        fig = _figure_class()(**kwargs)
        yield fig
        fig.savefig(path, dpi=dpi, format=format, metadata={"Software": None})
