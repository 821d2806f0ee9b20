"""Metrics of a sampled closed-loop trajectory: error and control energy, settling, limit cycles.

Every function is pure and takes the samples as given: times ``t`` (non-decreasing; uniform or
not; a repeated instant, as :mod:`sim.stick_slip` writes at mode switches, is allowed) and
states ``x`` of shape ``(N, n)``, one row per time, in the plant's state order. The reference is
the origin, so the error signal is the state itself (for the SIPC, the upright pendulum of the
paper).

Integrals use the trapezoid rule on the given samples. Spectra and autocorrelations need a
uniform grid: a non-uniform ``t`` (relative spread of the steps above ``1e-6``) is first
resampled by linear interpolation onto ``N`` equally spaced instants spanning the same interval
(a repeated instant keeps its last sample). The frequency resolution is then ``1 / (N dt)``.

Definitions (constants below are the defaults):

- Error energy ("energy of error signal", the paper's section 3C): ``int sum_i x_i^2 dt`` over
  the chosen states, by default the configuration coordinates (the first half of a mechanical
  state ``[q, qdot]``: the SIPC's ``int (X^2 + theta^2) dt``).
- Settling time: the time after which the piecewise-linear interpolant of the samples stays
  inside the band ``|y| <= max(tolerance, relative * max|y|)`` up to the end of the record;
  ``t[0]`` if it never leaves the band, ``inf`` if the last sample is outside it (or any sample
  is not finite at the end).
- Limit cycle (:func:`limit_cycle`): see that function.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "AMPLITUDE_FLOOR",
    "PEAK_FLOOR",
    "SETTLING_TOLERANCE",
    "SUSTAIN_RTOL",
    "LimitCycle",
    "SpectralPeaks",
    "configuration",
    "control_energy",
    "cumulative_error_energy",
    "cumulative_signal_energy",
    "dominant_frequencies",
    "error_energy",
    "limit_cycle",
    "max_abs_u",
    "settling_time",
    "signal_energy",
    "spectral_peaks",
    "summary",
]

#: Absolute settling band (in the signal's units: m, rad, ...).
SETTLING_TOLERANCE = 1e-3
#: Smallest half peak-to-peak (in the signal's units) counted as an oscillation.
AMPLITUDE_FLOOR = 1e-6
#: Largest relative change of peak-to-peak (and of the mean, relative to peak-to-peak)
#: between the last two windows for an oscillation to count as sustained.
SUSTAIN_RTOL = 0.02
#: Spectral peaks below this fraction of the largest one are not reported.
PEAK_FLOOR = 1e-3
#: Defaults of :func:`spectral_peaks`: bins between distinct peaks, and how far a peak must
#: stand above the leakage of the stronger ones.
_MIN_SEPARATION, _LEAKAGE_MARGIN = 3.0, 2.0

_UNIFORM_RTOL = 1e-6


# ----------------------------------------------------------------------------- input checks


def _times(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be a 1-D array of at least 2 times, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite")
    if np.any(np.diff(t) < 0):
        raise ValueError("t must be non-decreasing")
    if t[-1] <= t[0]:
        raise ValueError("t must span a positive interval")
    return t


def _signal(t: np.ndarray, y, name: str = "y") -> np.ndarray:
    y = np.asarray(y, dtype=float)
    if y.ndim == 2 and y.shape[1] == 1:
        y = y[:, 0]
    if y.ndim != 1 or y.size != t.size:
        raise ValueError(f"{name} must have shape ({t.size},), got {y.shape}")
    return y


def _inputs(t: np.ndarray, u) -> np.ndarray:
    """``u`` as (N, m): one input (N,) is one column; no inputs (size 0) none."""
    u = np.asarray(u, dtype=float)
    if u.size == 0:
        return np.zeros((t.size, 0))
    if u.ndim > 2 or u.shape[0] != t.size:
        raise ValueError(f"u must have shape ({t.size},) or ({t.size}, m), got {u.shape}")
    return u.reshape(t.size, -1)


def _states(t: np.ndarray, x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[0] != t.size or x.shape[1] < 1:
        raise ValueError(f"x must have shape ({t.size}, n), one row per time, got {x.shape}")
    return x


def configuration(n: int) -> list[int]:
    """Default error signal of an ``n``-state plant: the first half of the states (at least
    one), the positions ``q`` of a mechanical state ``[q, qdot]`` (the SIPC's ``X, theta``).
    A caller that knows the plant's coordinates (:func:`sim.simulate.kinematic_rows`) passes
    them instead."""
    return list(range(max(1, n // 2)))


def _columns(x: np.ndarray, states, names) -> list[int]:
    """Column indices of ``states`` (indices, or names of ``names``); default
    :func:`configuration`."""
    n = x.shape[1]
    if states is None:
        return configuration(n)
    if isinstance(states, str | int):
        states = (states,)
    names = None if names is None else tuple(names)
    if names is not None and len(names) != n:
        raise ValueError(f"{len(names)} state names for x with {n} columns")
    out = []
    for s in states:
        if isinstance(s, str):
            if names is None or s not in names:
                known = ", ".join(names) if names else "none: pass names="
                raise ValueError(f"unknown state {s!r} (states: {known})")
            out.append(names.index(s))
        elif isinstance(s, int | np.integer) and not isinstance(s, bool) and 0 <= s < n:
            out.append(int(s))
        else:
            raise ValueError(f"state index {s!r} outside 0..{n - 1}")
    if not out:
        raise ValueError("states must name at least one state")
    return out


# ----------------------------------------------------------------------------- energies


def _cumtrapz(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Cumulative trapezoid ``E_k = sum_{i<k} (t_{i+1} - t_i)(f_i + f_{i+1}) / 2``, ``E_0 = 0``;
    of each column of ``f`` (N, k) at once (summed in order, each as its own 1-D signal)."""
    out = np.zeros_like(f)
    step = 0.5 * np.diff(t)
    np.cumsum((step if f.ndim == 1 else step[:, None]) * (f[1:] + f[:-1]), axis=0, out=out[1:])
    return out


def signal_energy(t, y) -> float:
    """Energy ``int y^2 dt`` of one sampled signal (trapezoid rule)."""
    t = _times(t)
    y = _signal(t, y)
    return float(np.trapezoid(y * y, t))


def cumulative_signal_energy(t, y) -> np.ndarray:
    """Running energy ``E(t_k) = int_{t_0}^{t_k} y^2 dt`` (trapezoid rule), ``E(t_0) = 0``."""
    t = _times(t)
    y = _signal(t, y)
    return _cumtrapz(t, y * y)


def cumulative_error_energy(t, x, states=None, *, names=None) -> np.ndarray:
    """Running error energy ``int_{t_0}^{t_k} sum_i x_i^2 dt`` at every sample (trapezoid rule).

    ``states``: the states ``i`` of the error signal, as column indices or, with ``names``
    (the plant's state names, one per column), by name; one index or name, or several. Default
    :func:`configuration`. The paper's figs. 5b/6b are ``states=("X",)`` and
    ``states=("theta",)`` of the SIPC, its section 3C ``("X", "theta")``.
    """
    t = _times(t)
    x = _states(t, x)
    cols = x[:, _columns(x, states, names)]
    return _cumtrapz(t, np.sum(cols * cols, axis=1))


def error_energy(t, x, states=None, *, names=None) -> float:
    """Energy of the error signal ``int sum_i x_i^2 dt`` (trapezoid rule); ``states`` and
    ``names`` as in :func:`cumulative_error_energy`."""
    return float(cumulative_error_energy(t, x, states, names=names)[-1])


def control_energy(t, u) -> float:
    """Control energy ``int sum_j u_j^2 dt`` (trapezoid rule on the summed squares) of one
    input, ``u`` of shape (N,), or of every input, (N, m): the one definition of
    :func:`summary` and the sweeps."""
    t = _times(t)
    u = _inputs(t, u)
    return float(np.trapezoid(np.sum(u * u, axis=1), t))


def max_abs_u(u) -> float:
    """Peak control effort ``max_k |u_k|``."""
    u = np.asarray(u, dtype=float).ravel()
    if u.size == 0:
        raise ValueError("u is empty")
    return float(np.max(np.abs(u)))


# ----------------------------------------------------------------------------- settling


def _settling_columns(t: np.ndarray, y: np.ndarray, bands) -> list[float]:
    """Settling time of each column of ``y`` (N, k) in its band (a number, or one per
    column)."""
    outside = ~(np.abs(y) <= bands)  # NaN counts as outside
    last = t.size - 1 - np.argmax(outside[::-1], axis=0)  # the last sample outside
    ever = outside.any(axis=0).tolist()
    out = []
    for j, (k, any_outside) in enumerate(zip(last.tolist(), ever, strict=True)):
        if not any_outside:
            out.append(float(t[0]))
            continue
        if k == t.size - 1:
            out.append(math.inf)
            continue
        yk, yn = y[k, j], y[k + 1, j]
        if not math.isfinite(yk):
            out.append(float(t[k + 1]))
            continue
        # the interpolant enters the convex band once, at y = sign(yk) * band
        band = bands if np.ndim(bands) == 0 else bands[j]
        s = (yk - math.copysign(band, yk)) / (yk - yn)
        out.append(float(t[k] + s * (t[k + 1] - t[k])))
    return out


def settling_time(t, y, tolerance: float = SETTLING_TOLERANCE, *, relative: float = 0.0) -> float:
    """Time after which ``|y|`` stays within ``max(tolerance, relative * max|y|)`` to the end.

    Parameters
    ----------
    t : (N,) non-decreasing times.
    y : (N,) signal, or (N, k) signals: then every column must be inside its own band and the
        result is the latest of the columns' settling times.
    tolerance : absolute half-width of the band (units of ``y``), ``>= 0``.
    relative : half-width as a fraction of the peak ``max_k |y_k|`` of the record, ``>= 0``;
        the band is the wider of the two.

    Returns
    -------
    The instant, linearly interpolated between samples, at which the piecewise-linear
    interpolant last enters the band; ``t[0]`` if it never leaves; ``inf`` if the last sample is
    outside (never settles within the record). Non-finite samples count as outside.
    """
    if not (tolerance >= 0 and relative >= 0):
        raise ValueError("tolerance and relative must be >= 0")
    t = _times(t)
    y = np.asarray(y, dtype=float)
    columns = y.reshape(y.shape[0], -1) if y.ndim == 2 else _signal(t, y)[:, None]
    if columns.shape[0] != t.size:
        raise ValueError(f"y must have {t.size} rows, got {y.shape}")
    bands = []
    for col in columns.T:
        finite = col[np.isfinite(col)]
        peak = float(np.max(np.abs(finite))) if finite.size else 0.0
        bands.append(max(tolerance, relative * peak))
    return max(float(t[0]), *_settling_columns(t, columns, np.array(bands)))


# ----------------------------------------------------------------------------- spectra


class _Sampling:
    """The uniform grid of ``N`` points over ``[t0, tN]`` of the times ``t`` (N,), and how a
    signal on ``t`` is put on it (module docstring): worked out once for every signal of a
    record."""

    def __init__(self, t: np.ndarray):
        dt = np.diff(t)
        mean = (t[-1] - t[0]) / (t.size - 1)
        self.t, self.size = t, t.size
        if np.max(np.abs(dt - mean)) <= _UNIFORM_RTOL * mean:
            self.dt, self.grid = float(mean), None
        else:
            self.grid = np.linspace(t[0], t[-1], t.size)
            self.dt = float(self.grid[1] - self.grid[0])
            # keep the last sample of a repeated instant (the right limit at an event)
            self.keep = np.append(dt > 0, True)
            self.kept_t = t[self.keep]

    @property
    def resampled(self) -> bool:
        """Whether ``t`` is not uniform (signals are interpolated onto the grid)."""
        return self.grid is not None

    @property
    def resolution(self) -> float:
        """Frequency resolution ``1 / (N dt)`` of a spectrum on the grid (Hz)."""
        return float(1.0 / (self.size * self.dt))

    def on_grid(self, y: np.ndarray) -> np.ndarray:
        """``y`` on the grid (itself if ``t`` is uniform)."""
        if self.grid is None:
            return y
        return np.interp(self.grid, self.kept_t, y[self.keep])


def _detrended(y: np.ndarray, detrend: str) -> np.ndarray:
    if detrend == "mean":
        return y - y.mean()
    if detrend == "linear":
        s = np.arange(y.size, dtype=float)
        return y - np.polyval(np.polyfit(s, y, 1), s)
    if detrend == "none":
        return y
    raise ValueError(f"detrend must be 'mean', 'linear' or 'none', got {detrend!r}")


def _hann_leakage(d: np.ndarray) -> np.ndarray:
    """Envelope of the Hann window's transform ``|sinc(d) / (1 - d^2)|`` at ``d`` bins off.

    ``1 / (pi |d| |d^2 - 1|)`` for ``|d| > 1`` (Harris 1978, table I: sidelobes -31 dB,
    falling 18 dB/octave); 1 inside the main lobe.
    """
    d = np.abs(d)
    out = np.ones_like(d)
    far = d > 1.5
    out[far] = np.minimum(1.0 / (np.pi * d[far] * np.abs(d[far] * d[far] - 1.0)), 1.0)
    return out


@dataclass(frozen=True)
class SpectralPeaks:
    """Distinct peaks of a Hann-windowed amplitude spectrum, strongest first.

    Attributes
    ----------
    frequencies : peak frequencies (Hz), refined between bins by a parabola through the
        log-magnitudes of the three bins around each maximum.
    amplitudes : sinusoid amplitude estimated at each peak (``2 |Y_k| / sum(w)``, refined).
    resolution : bin spacing ``1 / (N dt)`` (Hz).
    resampled : whether ``t`` was non-uniform and the signal was resampled first.
    """

    frequencies: tuple[float, ...]
    amplitudes: tuple[float, ...]
    resolution: float
    resampled: bool


def spectral_peaks(
    t,
    y,
    count: int = 4,
    *,
    min_separation: float = _MIN_SEPARATION,
    floor: float = PEAK_FLOOR,
    leakage_margin: float = _LEAKAGE_MARGIN,
    detrend: str = "mean",
) -> SpectralPeaks:
    """Up to ``count`` distinct peaks of the Hann-windowed spectrum of ``y``, strongest first.

    A peak is a local maximum of ``|Y_k|`` (``k >= 1``) of at least ``floor`` times the largest
    one. Candidates are taken strongest first and accepted unless they lie within
    ``min_separation`` bins of an accepted peak (or within the main lobe, 1.5 bins, of 0 Hz),
    or are no larger than
    ``leakage_margin`` times the leakage the accepted peaks (and their negative-frequency
    images, and the residual 0 Hz bin) put there, bounded by the Hann sidelobe envelope
    :func:`_hann_leakage`. So a sidelobe of a strong peak is not reported as a frequency.
    """
    if count < 1:
        raise ValueError("count must be >= 1")
    t = _times(t)
    y = _signal(t, y)
    if not np.all(np.isfinite(y)):
        raise ValueError("y must be finite")
    sampling = _Sampling(t)
    return _peaks(sampling, sampling.on_grid(y), count, min_separation, floor, leakage_margin,
                  detrend)  # fmt: skip


@functools.lru_cache(maxsize=8)
def _hann(n: int) -> tuple[np.ndarray, np.float64]:
    """The periodic Hann window of ``n`` points (read-only) and its sum."""
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    w.flags.writeable = False
    return w, w.sum()


def _peaks(sampling: _Sampling, yu, count, min_separation, floor, leakage_margin, detrend):
    """:func:`spectral_peaks` of the signal ``yu`` on ``sampling``'s grid."""
    w, w_sum = _hann(yu.size)
    mag = np.abs(np.fft.rfft(_detrended(yu, detrend) * w)) * (2.0 / w_sum)
    df = 1.0 / (yu.size * sampling.dt)
    empty = SpectralPeaks((), (), df, sampling.resampled)
    if mag.size < 3 or not np.any(mag[1:] > 0):
        return empty
    inner = (mag[1:-1] > mag[:-2]) & (mag[1:-1] >= mag[2:])
    cand = np.flatnonzero(inner) + 1
    if mag[-1] > mag[-2]:
        cand = np.append(cand, mag.size - 1)
    cand = cand[mag[cand] >= floor * mag[1:].max()]
    cand = cand[np.argsort(-mag[cand], kind="stable")]

    pos, amp = [0.0], [mag[0]]  # the 0 Hz bin leaks too
    for k in cand:
        p, a = _refine(mag, int(k))
        d = p - np.asarray(pos)
        if p <= 1.5 or (d.size > 1 and np.min(np.abs(d[1:])) < min_separation):
            continue
        images = p + np.asarray(pos)
        leak = np.sum(np.asarray(amp) * (_hann_leakage(d) + _hann_leakage(images)))
        if mag[k] <= leakage_margin * leak:
            continue
        pos.append(p)
        amp.append(a)
        if len(pos) > count:
            break
    return SpectralPeaks(
        tuple(float(p * df) for p in pos[1:]),
        tuple(float(a) for a in amp[1:]),
        float(df),
        sampling.resampled,
    )


def _refine(mag: np.ndarray, k: int) -> tuple[float, float]:
    """Bin position and height of the parabola through ``log|Y|`` at ``k-1, k, k+1``."""
    if k + 1 >= mag.size or min(mag[k - 1], mag[k], mag[k + 1]) <= 0:
        return float(k), float(mag[k])
    a, b, c = np.log(mag[k - 1 : k + 2])
    den = a - 2 * b + c
    if den >= 0:
        return float(k), float(mag[k])
    p = 0.5 * (a - c) / den
    return float(k + p), float(np.exp(b - 0.25 * (a - c) * p))


def dominant_frequencies(t, y, count: int = 4, **options) -> tuple[float, ...]:
    """Frequencies (Hz) of the ``count`` strongest distinct spectral peaks of ``y``.

    Section 4: "four frequencies are selected as dominant". Same options as
    :func:`spectral_peaks`; fewer than ``count`` are returned if the spectrum has fewer.
    """
    return spectral_peaks(t, y, count, **options).frequencies


# ----------------------------------------------------------------------------- limit cycles


@dataclass(frozen=True)
class LimitCycle:
    """Verdict of :func:`limit_cycle` on one coordinate (the SIPC's cart position X) after the
    transient.

    Attributes
    ----------
    present : a sustained periodic oscillation above the amplitude floor.
    amplitude : half peak-to-peak of the signal over the analysed part, whatever the verdict.
    period : period (s) of the oscillation if one was measured (also for a decaying one),
        else nan.
    frequencies : dominant spectral peaks (Hz), strongest first; () if below the floor.
    resolution : frequency resolution ``1 / T_window`` of the spectrum (Hz).
    start : time at which the analysed part begins (end of the transient).
    notes : how the verdict was reached.
    """

    present: bool
    amplitude: float
    period: float
    frequencies: tuple[float, ...]
    resolution: float
    start: float
    notes: str

    def to_dict(self) -> dict:
        """JSON-ready dict: plain floats, ``None`` for nan/inf."""
        return {
            "present": bool(self.present),
            "amplitude": _json_float(self.amplitude),
            "period": _json_float(self.period),
            "frequencies": [float(f) for f in self.frequencies],
            "resolution": _json_float(self.resolution),
            "start": _json_float(self.start),
            "notes": self.notes,
        }


def _upward_crossings(t: np.ndarray, y: np.ndarray, hysteresis: float) -> np.ndarray:
    """Times where ``y`` rises through 0, after having been below ``-hysteresis``.

    Each time is the last linearly interpolated zero crossing between a sample below
    ``-hysteresis`` and the next sample above ``+hysteresis``.
    """
    state = np.where(y > hysteresis, 1, np.where(y < -hysteresis, -1, 0))
    idx = np.flatnonzero(state)
    if idx.size < 2:
        return np.empty(0)
    s = state[idx]
    rise = np.flatnonzero((s[:-1] < 0) & (s[1:] > 0))
    raw = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    if raw.size == 0:
        return np.empty(0)
    lo, hi = idx[rise], idx[rise + 1]
    j = np.searchsorted(raw, hi, side="left") - 1  # the last raw crossing before each hi
    i = raw[j[(j >= 0) & (raw[np.maximum(j, 0)] >= lo)]]
    dt = t[i + 1] - t[i]
    return np.where(dt > 0, t[i] + dt * (-y[i]) / (y[i + 1] - y[i]), t[i + 1])


def _acf_period(y: np.ndarray, dt: float, threshold: float = 0.9) -> float:
    """Shortest lag at which the unbiased autocorrelation has a peak of at least
    ``threshold`` times its highest peak (lags up to N/2); nan if no peak reaches 0.5.

    Only peaks beyond the autocorrelation's first zero count: that of a zero-mean periodic
    signal averages zero over a period, so its period peak lies past a zero, while a record
    shorter than two periods shows only ripples of the falling flank before it (a 25 s sine in
    30 s once read as a 0.11 s period)."""
    n = y.size
    m = _fast_length(2 * n)  # any length >= 2n - 1 gives the linear correlation
    f = np.fft.rfft(y, m)
    r = np.fft.irfft(f * np.conj(f), m)[: n // 2 + 1]
    if r[0] <= 0:
        return math.nan
    r = r / (n - np.arange(r.size)) / (r[0] / n)
    zeros = np.flatnonzero(r <= 0.0)
    if zeros.size == 0:
        return math.nan
    peaks = np.flatnonzero((r[1:-1] > r[:-2]) & (r[1:-1] >= r[2:])) + 1
    peaks = peaks[peaks > zeros[0]]
    if peaks.size == 0 or r[peaks].max() < 0.5:
        return math.nan
    k = int(peaks[np.argmax(r[peaks] >= threshold * r[peaks].max())])
    a, b, c = r[k - 1 : k + 2]
    den = a - 2 * b + c
    p = 0.5 * (a - c) / den if den < 0 else 0.0
    return (k + p) * dt


@functools.lru_cache(maxsize=16)
def _fast_length(n: int) -> int:
    """:func:`scipy.fft.next_fast_len` of ``n`` (real transforms)."""
    from scipy.fft import next_fast_len

    return next_fast_len(n, real=True)


def _period(t: np.ndarray, y: np.ndarray, p_acf: float, hysteresis: float):
    """Period from mean crossings grouped by the autocorrelation period; ``(P, note)``."""
    c = _upward_crossings(t, y, hysteresis)
    if c.size >= 2:
        spacing = float(np.median(np.diff(c)))
        m = max(1, round(p_acf / spacing)) if math.isfinite(p_acf) else 1
        if c.size > m:
            d = c[m:] - c[:-m]
            period = float(d.mean())
            if np.max(np.abs(d - period)) <= 0.05 * period:
                return period, f"period from {d.size} mean-crossing intervals ({m} per period)"
    if math.isfinite(p_acf):
        return p_acf, "period from the autocorrelation (mean crossings irregular)"
    return math.nan, "no period: no regular mean crossings or autocorrelation peak"


def limit_cycle(
    t,
    y,
    transient: float | None = None,
    *,
    amplitude_floor: float = AMPLITUDE_FLOOR,
    rtol: float = SUSTAIN_RTOL,
    unit: str | None = None,
) -> LimitCycle:
    """Detect a sustained periodic oscillation of a coordinate ``y`` after transients.

    Parameters
    ----------
    t : (N,) non-decreasing times (uniform or not).
    y : (N,) the coordinate (the SIPC's cart position X, m).
    transient : duration (s) from ``t[0]`` that is discarded; default half the record.
    amplitude_floor : smallest half peak-to-peak (units of ``y``) counted as an oscillation.
    rtol : tolerance of the "sustained" test.
    unit : the unit of ``y`` (``"m"``, ``"rad"``), named in the notes; None: none named.

    Notes
    -----
    On the part after the transient (mean ``m``):

    1. ``amplitude = (max y - min y) / 2`` of the samples (a sine sampled at ``dt`` reads low
       by at most ``A (1 - cos(pi f dt))``).
    2. Period ``P``: the autocorrelation's first peak (within 0.9 of its highest) gives a
       coarse ``P`` and the number of upward crossings of ``m`` per period (with hysteresis of
       5 % of the amplitude); ``P`` is the mean interval between crossings one period apart,
       if these agree within 5 %; else the autocorrelation's ``P``.
    3. ``present`` if and only if: amplitude > ``amplitude_floor``; ``P`` was found; the last
       two adjacent windows of ``k >= 1`` whole periods each (largest ``k`` that fits) have
       peak-to-peak values within ``rtol`` of each other and means within ``rtol`` times the
       peak-to-peak (so a decaying, growing or drifting oscillation, or a coordinate at rest at
       any ``y``, is not a limit cycle); and the strongest spectral peak is within one resolution
       bin of a harmonic ``n / P``.

    A decay slower than ``rtol`` per ``k`` periods cannot be told from a limit cycle on this
    record; lengthen the run.
    """
    t = _times(t)
    y = _signal(t, y, "y")
    return _limit_cycle(_Analysed(t, transient), y, amplitude_floor, rtol, unit)


class _Analysed:
    """The part of a record :func:`limit_cycle` analyses: the samples from ``t[0] +
    transient`` (default half the record) and their :class:`_Sampling` (None when fewer than
    8 samples or no interval)."""

    def __init__(self, t: np.ndarray, transient: float | None):
        duration = t[-1] - t[0]
        transient = 0.5 * duration if transient is None else float(transient)
        if not 0 <= transient < duration:
            raise ValueError(f"transient must be in [0, {duration}) s, got {transient}")
        self.start = t[0] + transient
        self.keep = t >= self.start
        self.t = ts = t[self.keep]
        self.sampling = None if ts.size < 8 or ts[-1] <= ts[0] else _Sampling(ts)


def _limit_cycle(part: _Analysed, y: np.ndarray, amplitude_floor: float, rtol: float,
                 unit: str | None = None):  # fmt: skip
    """:func:`limit_cycle` of ``y`` (on the times of ``part``) on the part after the
    transient."""
    start, ts, xs, sampling = part.start, part.t, y[part.keep], part.sampling

    def verdict(present, amplitude, period, freqs, df, notes):
        return LimitCycle(bool(present), amplitude, period, freqs, df, float(start), notes)

    if sampling is None:
        return verdict(False, math.nan, math.nan, (), math.nan, "fewer than 8 samples analysed")
    if not np.all(np.isfinite(xs)):
        return verdict(False, math.nan, math.nan, (), math.nan, "y is not finite (diverged)")
    amplitude = float(0.5 * (xs.max() - xs.min()))
    if not amplitude > amplitude_floor:
        u = f" {unit}" if unit else ""
        note = f"at rest: half peak-to-peak {amplitude:.3g}{u} <= floor {amplitude_floor:g}{u}"
        return verdict(False, amplitude, math.nan, (), sampling.resolution, note)
    peaks = _peaks(sampling, sampling.on_grid(xs), 4, _MIN_SEPARATION, PEAK_FLOOR,
                   _LEAKAGE_MARGIN, "mean")  # fmt: skip

    centred = xs - xs.mean()
    yu = sampling.on_grid(centred)
    period, how = _period(ts, centred, _acf_period(yu - yu.mean(), sampling.dt),
                          0.05 * amplitude)  # fmt: skip
    freqs = peaks.frequencies

    def fail(why):
        return verdict(False, amplitude, period, freqs, peaks.resolution, f"{how}; {why}")

    if not math.isfinite(period):
        return fail("not periodic")

    k = math.floor((ts[-1] - ts[0]) / (2 * period))
    if k < 1:
        return fail("fewer than two periods after the transient")
    edges = ts[-1] - np.array([2, 1, 0]) * k * period
    w1 = xs[(ts >= edges[0]) & (ts < edges[1])]
    w2 = xs[(ts >= edges[1]) & (ts <= edges[2])]
    pp1, pp2 = np.ptp(w1), np.ptp(w2)
    change = abs(pp2 - pp1) / max(pp1, pp2)
    drift = abs(w2.mean() - w1.mean()) / max(pp1, pp2)
    if change > rtol:
        trend = "decaying" if pp2 < pp1 else "growing"
        return fail(f"{trend}: peak-to-peak changes by {change:.1%} over {k} period(s)")
    if drift > rtol:
        return fail(f"drifting: mean moves by {drift:.1%} of peak-to-peak over {k} period(s)")
    if freqs:
        n = max(1, round(freqs[0] * period))
        if abs(freqs[0] - n / period) > peaks.resolution:
            return fail(f"strongest spectral peak {freqs[0]:.4g} Hz is no harmonic of 1/P")
    notes = (
        f"{how}; sustained: peak-to-peak within {change:.2%} and mean within {drift:.2%} "
        f"over the last two windows of {k} period(s)"
    )
    return verdict(True, amplitude, period, freqs, peaks.resolution, notes)


# ----------------------------------------------------------------------------- summary


def _json_float(v) -> float | None:
    """A float for JSON, None for undefined or non-finite (as :func:`sim.atomic.json_safe`
    writes a float)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def summary(
    t,
    x,
    u,
    *,
    fell: bool = False,
    time_of_fall: float | None = None,
    transient: float | None = None,
    settling_tolerance: float = SETTLING_TOLERANCE,
    state_names=None,
    input_names=None,
    coordinates=None,
    units=None,
) -> dict:
    """All metrics of one run as a JSON-serialisable dict (plain types, ``None`` for undefined).

    Parameters
    ----------
    t : (N,) times. x : (N, n) states. u : (N,) or (N, m) inputs.
    fell, time_of_fall : whether (and when) the plant's failure predicate fired.
    transient : see :func:`limit_cycle`. settling_tolerance : absolute settling band.
    state_names, input_names : names of the columns (default ``x0, x1, ...``, ``u0, ...``).
    coordinates : indices of the states that make up the error signal (the configuration
        ``q`` of ``q' = qdot`` rows, e.g. the SIPC's X and theta); default
        :func:`configuration`, the first half of the states.
    units : ``{state name: unit}`` (the manifest's, ``sim.facts``), named in the limit
        cycles' notes; a state without one has none named.

    Returns
    -------
    dict with, per state ``S`` and input ``U`` (by name):

    - ``error_energy``: ``int sum_q q^2 dt`` over the coordinates (section 3C for the SIPC:
      ``int (X^2 + theta^2) dt``); ``error_energy_total``: over every state;
      ``error_energy_S``: ``int S^2 dt``;
    - ``control_energy``: ``int |u|^2 dt`` over every input; ``control_energy_U`` each;
      ``max_abs_u``: the largest ``|u_j|``;
    - ``settling_time``: the coordinates together; ``settling_time_S`` each state alone;
    - ``limit_cycle``: :meth:`LimitCycle.to_dict` of :func:`limit_cycle` on the first
      coordinate, ``limit_cycle_S`` on each coordinate (``present = False`` for a run that
      fell);
    - ``fell``, ``time_of_fall``, ``t_final``, ``settling_tolerance``.

    Every key is generic or named after the plant's states and inputs; a study that has names
    of its own for them maps them on these (the paper's ``cart_error_energy`` is
    ``error_energy_X``: :func:`hjb_paper.names.paper_metrics`).
    """
    t = _times(t)
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[0] != t.size or x.shape[1] < 1:
        raise ValueError(f"x must have shape ({t.size}, n), one row per time, got {x.shape}")
    u = _inputs(t, u)
    n, m = x.shape[1], u.shape[1]
    states = tuple(state_names) if state_names is not None else tuple(f"x{i}" for i in range(n))
    inputs = tuple(input_names) if input_names is not None else tuple(f"u{j}" for j in range(m))
    if len(states) != n or len(inputs) != m:
        raise ValueError(
            f"{len(states)} state and {len(inputs)} input names for x {x.shape}, u {u.shape}"
        )
    coords = configuration(n) if coordinates is None else [int(i) for i in coordinates]
    if not coords:
        coords = list(range(n))
    if not settling_tolerance >= 0:
        raise ValueError("tolerance and relative must be >= 0")
    # every state's energy and settling time at once (each column as its own 1-D signal)
    energies = dict(zip(states, _cumtrapz(t, x * x)[-1].tolist(), strict=True))
    settled = _settling_columns(t, x, settling_tolerance)
    controls = {v: control_energy(t, u[:, j]) for j, v in enumerate(inputs)}
    squares = x[:, coords] * x[:, coords]
    out = {
        "error_energy": _json_float(float(_cumtrapz(t, np.sum(squares, axis=1))[-1])),
        "error_energy_total": _json_float(sum(energies.values())),
        **{f"error_energy_{s}": _json_float(v) for s, v in energies.items()},
        "settling_time": _json_float(max(float(t[0]), *(settled[i] for i in coords))),
        **{
            f"settling_time_{s}": _json_float(max(float(t[0]), v))
            for s, v in zip(states, settled, strict=True)
        },
        "settling_tolerance": float(settling_tolerance),
        "control_energy": _json_float(control_energy(t, u)),
        **{f"control_energy_{v}": _json_float(e) for v, e in controls.items()},
        "max_abs_u": _json_float(max_abs_u(u) if m else 0.0),
        "fell": bool(fell),
        "time_of_fall": _json_float(time_of_fall),
        "t_final": float(t[-1]),
    }
    part = _Analysed(t, transient)
    for rank, i in enumerate(coords):
        unit = (units or {}).get(states[i])
        cycle = _limit_cycle(part, x[:, i], AMPLITUDE_FLOOR, SUSTAIN_RTOL, unit).to_dict()
        if fell:
            cycle["present"] = False
            cycle["notes"] = "run fell; " + cycle["notes"]
        out[f"limit_cycle_{states[i]}"] = cycle
        if rank == 0:
            out["limit_cycle"] = cycle
    return out
