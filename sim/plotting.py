"""The one place sim draws figures from data: same PNG bytes on any CPU.

A figure of a simulated signal is a picture of its last bits: Agg places each vertex to 1/256
of a pixel and antialiases the pixels a line crosses, so a trajectory that differs by 1e-8
(another libm path for sin or exp, another OpenBLAS kernel) gives other pixel values. Every
figure of sim is therefore drawn inside :func:`figure`, where

- every line added to an axes (``plot``, ``semilogy``, ``axvline``, ... all go through
  ``Axes.add_line``) is first rounded by :func:`plotted`, so its autoscaled limits too come
  from the rounded data: on a linear axis to :data:`DIGITS` significant digits of the series'
  extent (its max - min), on a logarithmic axis to :data:`DIGITS` significant digits of each
  value;
- matplotlib's own defaults are in force (``style.context("default")``: no user
  ``matplotlibrc``), the backend is Agg, and the PNG carries no ``Software`` entry (the
  matplotlib version), so the bytes are a function of the rounded data and matplotlib alone.

Why :data:`DIGITS` = 5: the quantum it leaves is 1e-5 to 1e-4 of the series' extent, at most
0.1 pixel on a 1 000-pixel axes (invisible), and 50 times the largest machine difference
measured in a plotted series: the 120 s compensation run (docs/compensation_run) under
``OPENBLAS_CORETYPE=Sandybridge`` with the non-FMA libm and numpy's baseline SIMD differs
from the default run by up to 1.9e-7 of the extent (the ``N + SNS`` residual; 1.6e-8 for the
cart position). Rounded to 5 digits, fig12 and fig13 of that run and every figure of
``sim figures`` and ``sim roa`` were byte-identical; to 7 (1e-7 to 1e-6 of the extent) fig12
was not. A value close to a rounding boundary can still flip: fig14_15's ANC phase estimates
(differences of 1.9e-7 rad) flip 8 of their values and change that PNG (docs/benchmarks.md,
"The same bytes on any CPU"). tests/test_generated_on_any_cpu.py reruns the figure-writing
commands under those environments and compares bytes.
"""

from __future__ import annotations

import functools
import math
from contextlib import contextmanager

import numpy as np

__all__ = ["DIGITS", "figure", "plotted"]

#: Significant digits kept of a plotted series (module docstring: why 5).
DIGITS = 5


def plotted(values, log: bool = False) -> np.ndarray:
    """``values`` as drawn: on a linear axis (``log`` False) rounded to a multiple of
    ``10**(floor(log10(extent)) - DIGITS + 1)``, ``extent`` the series' max - min (its largest
    magnitude if constant); on a logarithmic axis each value to :data:`DIGITS` significant
    digits. Non-finite values are kept (matplotlib leaves gaps there); non-numeric data
    (dates, categories) is returned unchanged."""
    try:
        y = np.array(values, dtype=float)
    except (TypeError, ValueError):
        return values
    finite = y[np.isfinite(y)]
    if finite.size == 0:
        return y
    if log:
        with np.errstate(all="ignore"):
            exponent = np.floor(np.log10(np.abs(y)))
            quantum = np.where(np.isfinite(exponent), 10.0 ** (exponent - DIGITS + 1), 1.0)
            rounded = np.round(y / quantum) * quantum
        return np.where(np.isfinite(y) & (y != 0.0), rounded, y)
    extent = float(finite.max() - finite.min()) or float(np.abs(finite).max())
    if extent == 0.0 or not math.isfinite(extent):
        return y
    quantum = 10.0 ** (math.floor(math.log10(extent)) - DIGITS + 1)
    with np.errstate(all="ignore"):
        return np.where(np.isfinite(y), np.round(y / quantum) * quantum, y)


@functools.cache
def _figure_class():
    """The rounding Axes and the Figure whose subplots use it (matplotlib imported here)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    class RoundedAxes(Axes):
        """Axes whose lines are rounded by :func:`plotted` before they are added."""

        def add_line(self, line):
            x, y = line.get_data(orig=True)
            line.set_data(
                plotted(x, self.get_xscale() == "log"), plotted(y, self.get_yscale() == "log")
            )
            return super().add_line(line)

    class RoundedFigure(Figure):
        """A Figure whose ``add_subplot`` (and so ``subplots``) makes :class:`RoundedAxes`."""

        def add_subplot(self, *args, **kwargs):
            kwargs.setdefault("axes_class", RoundedAxes)
            return super().add_subplot(*args, **kwargs)

    return RoundedFigure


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
