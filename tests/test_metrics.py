"""Trajectory metrics of sim.metrics against closed-form integrals and synthetic waveforms."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import metrics as mt

NAMES = ("X", "theta", "Xdot", "thetadot")


def states(t, X, theta):
    """Rows [X, theta, Xdot, thetadot]; the rates do not enter any metric under test."""
    return np.column_stack([X, theta, np.zeros_like(t), np.zeros_like(t)])


# --------------------------------------------------------------------------- energies


def test_error_energy_of_decaying_exponentials_is_one_over_two_a():
    a, b, T = 2.0, 0.5, 40.0
    t = np.linspace(0.0, T, 200_001)
    x = states(t, np.exp(-a * t), 0.3 * np.exp(-b * t))
    cart = (1 - math.exp(-2 * a * T)) / (2 * a)  # -> 1 / (2a)
    pend = 0.09 * (1 - math.exp(-2 * b * T)) / (2 * b)
    # trapezoid error (h^2 / 12) |f'(0)| = 1.3e-8 for f = exp(-4t), h = 2e-4
    assert mt.error_energy(t, x, 0) == pytest.approx(cart, abs=2e-8)
    assert mt.error_energy(t, x, ("theta",), names=NAMES) == pytest.approx(pend, abs=2e-8)
    assert mt.error_energy(t, x) == pytest.approx(cart + pend, abs=4e-8)
    assert mt.error_energy(t, x, ["X", "theta"], names=NAMES) == mt.error_energy(t, x)
    assert mt.error_energy(t, x, "X", names=NAMES) == pytest.approx(1 / (2 * a), abs=2e-8)


def test_cumulative_error_energy_of_a_sine_follows_the_running_integral_on_a_nonuniform_grid():
    w, T = 2 * math.pi * 0.7, 10.0
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.sort(rng.uniform(0, T, 40_000)), [T]])
    x = states(t, np.sin(w * t), np.zeros_like(t))
    running = t / 2 - np.sin(2 * w * t) / (4 * w)  # int_0^t sin^2
    np.testing.assert_allclose(mt.cumulative_error_energy(t, x, (0,)), running, atol=1e-6)
    np.testing.assert_allclose(mt.cumulative_error_energy(t, x), running, atol=1e-6)
    assert mt.cumulative_error_energy(t, x, "theta", names=NAMES)[-1] == 0.0
    assert mt.error_energy(t, x) == pytest.approx(running[-1], abs=1e-6)


def test_repeated_event_instants_add_no_energy():
    t = np.array([0.0, 1.0, 1.0, 2.0])
    u = np.array([1.0, 1.0, 3.0, 3.0])  # a jump at t = 1, written as left and right limit
    assert mt.control_energy(t, u) == pytest.approx(1.0 + 9.0)


def test_control_energy_of_two_inputs_is_the_integral_of_their_summed_squares():
    """u = (a sin t, b cos t) over [0, 2 pi]: int (a^2 sin^2 + b^2 cos^2) dt = pi (a^2 + b^2);
    one column alone is its own input's energy, and summary's total is the same function's."""
    a, b = 1.5, -0.4
    t = np.linspace(0.0, 2 * math.pi, 20_001)
    u = np.column_stack([a * np.sin(t), b * np.cos(t)])
    assert mt.control_energy(t, u) == pytest.approx(math.pi * (a * a + b * b), rel=1e-9)
    assert mt.control_energy(t, u[:, :1]) == pytest.approx(math.pi * a * a, rel=1e-9)
    assert mt.control_energy(t, u[:, 1]) == pytest.approx(math.pi * b * b, rel=1e-9)
    x = states(t, np.zeros_like(t), np.zeros_like(t))
    s = mt.summary(t, x, u, input_names=("F", "tau"))
    assert s["control_energy"] == mt.control_energy(t, u)
    assert s["control_energy_tau"] == mt.control_energy(t, u[:, 1])
    with pytest.raises(ValueError, match="u must have shape"):
        mt.control_energy(t, u[:-1])


def test_control_energy_and_peak_of_a_sine_input():
    t = np.linspace(0.0, 4.0, 40_001)  # four whole periods of a 1 Hz sine
    u = -2.5 * np.sin(2 * math.pi * t)
    assert mt.control_energy(t, u) == pytest.approx(2.5**2 * 4.0 / 2, rel=1e-9)
    assert mt.max_abs_u(u) == pytest.approx(2.5, rel=1e-12)
    assert mt.max_abs_u([0.1, -7.0, 3.0]) == 7.0


@pytest.mark.parametrize(
    "chosen, names, match",
    [
        ("velocity", NAMES, "unknown state 'velocity'"),
        ("X", None, "unknown state 'X'"),  # a name needs the names
        (4, None, "outside 0..3"),
        ((-1,), None, "outside 0..3"),
        ((), None, "at least one"),
        ("X", ("X", "theta"), "2 state names"),
    ],
)
def test_cumulative_error_energy_rejects_unknown_states(chosen, names, match):
    t = np.linspace(0, 1, 5)
    with pytest.raises(ValueError, match=match):
        mt.cumulative_error_energy(t, states(t, t, t), chosen, names=names)


def test_default_error_signal_is_the_first_half_of_the_states():
    """The configuration q of a state [q, qdot]: X and theta of the SIPC, x of Van der Pol's
    (x, xdot), three positions of a 6-state plant."""
    t = np.linspace(0.0, 1.0, 11)
    assert mt.configuration(4) == [0, 1] and mt.configuration(2) == [0]
    assert mt.configuration(6) == [0, 1, 2] and mt.configuration(1) == [0]
    x = np.column_stack([np.full_like(t, k + 1.0) for k in range(6)])  # constant columns 1..6
    assert mt.error_energy(t, x) == pytest.approx(1 + 4 + 9)  # over t in [0, 1]
    assert mt.error_energy(t, x[:, :2]) == pytest.approx(1.0)


@pytest.mark.parametrize(
    "t, x",
    [
        (np.array([0.0, 2.0, 1.0]), np.zeros((3, 4))),  # time goes backwards
        (np.array([0.0, 1.0, 2.0]), np.zeros((4, 3))),  # states not one row per time
        (np.array([0.0, np.nan, 2.0]), np.zeros((3, 4))),
        (np.array([1.0]), np.zeros((1, 4))),
    ],
)
def test_malformed_samples_are_rejected(t, x):
    with pytest.raises(ValueError):
        mt.error_energy(t, x)


# --------------------------------------------------------------------------- settling


def test_settling_time_of_an_exponential_in_an_absolute_band():
    tau, y0, tol = 0.8, 0.5, 1e-3
    t = np.linspace(0.0, 20.0, 20_001)
    y = y0 * np.exp(-t / tau)
    assert mt.settling_time(t, y, tol) == pytest.approx(tau * math.log(y0 / tol), abs=1e-6)
    assert mt.settling_time(t, -y, tol) == pytest.approx(tau * math.log(y0 / tol), abs=1e-6)


def test_settling_time_relative_band_is_a_fraction_of_the_peak_and_the_wider_band_wins():
    tau = 1.5
    t = np.linspace(0.0, 30.0, 30_001)
    y = 2.0 * np.exp(-t / tau)
    two_percent = tau * math.log(1 / 0.02)
    assert mt.settling_time(t, y, 0.0, relative=0.02) == pytest.approx(two_percent, abs=1e-6)
    # absolute 0.1 (= 5 % of the peak) is wider than 2 %: it decides
    assert mt.settling_time(t, y, 0.1, relative=0.02) == pytest.approx(
        tau * math.log(2.0 / 0.1), abs=1e-6
    )


def test_settling_time_is_exact_for_the_linear_interpolant():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([0.0, 2.0, 0.0, 0.0])  # leaves |y| <= 1 at 0.5, re-enters at 1.5
    assert mt.settling_time(t, y, 1.0) == pytest.approx(1.5, abs=1e-15)


def test_settling_time_edge_cases():
    t = np.linspace(0.0, 10.0, 1001)
    assert mt.settling_time(t, 1e-4 * np.cos(t), 1e-3) == 0.0  # never leaves the band
    assert mt.settling_time(t + 5, 1e-4 * np.cos(t), 1e-3) == 5.0
    assert mt.settling_time(t, np.sin(3 * t), 1e-3) == math.inf  # last sample outside
    assert mt.settling_time(t, np.exp(t - 10), 1e-3) == math.inf
    nan_tail = np.where(t > 9.0, np.nan, 0.0)
    assert mt.settling_time(t, nan_tail, 1e-3) == math.inf


def test_settling_time_of_several_signals_is_the_latest():
    t = np.linspace(0.0, 20.0, 20_001)
    y = np.column_stack([np.exp(-t), np.exp(-t / 2)])
    assert mt.settling_time(t, y, 1e-2) == pytest.approx(2 * math.log(100), abs=1e-6)


def test_settling_time_rejects_negative_band():
    with pytest.raises(ValueError, match="tolerance"):
        mt.settling_time([0.0, 1.0], [1.0, 0.0], -1.0)


# --------------------------------------------------------------------------- spectra


def test_dominant_frequencies_of_a_multisine_are_its_frequencies_without_leakage_neighbours():
    T, dt = 23.7, 1e-3  # no component falls on a bin
    t = np.arange(0.0, T, dt)
    df = 1 / (t.size * dt)
    freqs = [1.234, 0.41, 3.77, 7.05]  # strongest first
    amps = [1.0, 0.5, 0.08, 0.02]
    y = 0.3 + sum(
        a * np.sin(2 * np.pi * f * t + i) for i, (a, f) in enumerate(zip(amps, freqs, strict=True))
    )
    peaks = mt.spectral_peaks(t, y, count=10)
    assert peaks.resolution == pytest.approx(1 / T, rel=1e-4)
    assert len(peaks.frequencies) == 4  # Hann sidelobes (-31 dB > floor) are not peaks
    for got, f in zip(peaks.frequencies, freqs, strict=True):
        assert abs(got - f) <= df
    np.testing.assert_allclose(peaks.amplitudes, amps, rtol=0.05)
    assert mt.dominant_frequencies(t, y, count=2) == peaks.frequencies[:2]


def test_a_sine_between_two_bins_has_one_dominant_frequency():
    n, dt = 10_000, 2e-3
    t = np.arange(n) * dt
    f = 50.5 / (n * dt)  # half a bin off: the worst leakage of a Hann window
    found = mt.dominant_frequencies(t, np.cos(2 * np.pi * f * t), count=4)
    assert len(found) == 1 and abs(found[0] - f) <= 1 / (n * dt)


def test_dominant_frequencies_keep_the_strongest_of_many():
    t = np.arange(0.0, 20.0, 1e-3)
    freqs = [0.5, 1.5, 2.5, 3.5, 4.5]
    amps = [0.2, 1.0, 0.05, 0.6, 0.4]
    y = sum(a * np.sin(2 * np.pi * f * t) for a, f in zip(amps, freqs, strict=True))
    assert mt.dominant_frequencies(t, y) == pytest.approx((1.5, 3.5, 4.5, 0.5), abs=0.05)


def test_constant_signal_has_no_dominant_frequency():
    t = np.linspace(0.0, 5.0, 501)
    assert mt.dominant_frequencies(t, np.full_like(t, 0.013)) == ()


# --------------------------------------------------------------------------- limit cycles

P = 1.25  # period (s) of the synthetic waveforms
DT = 1e-3
M = round(P / DT)  # samples per period
T_RUN = 30.0


def _grid():
    return np.arange(round(T_RUN / DT) + 1) * DT


def _sine_with_harmonics(t):
    th = 2 * np.pi * t / P
    # sin th + 0.2 cos 2th = s + 0.2 (1 - 2 s^2), s = sin th: increasing on [-1, 1], so the
    # extremes are at s = +-1: max 0.8, min -1.2, half peak-to-peak exactly 1
    return 0.004 * (np.sin(th) + 0.2 * np.cos(2 * th)) + 0.05, 0.004


def _square(t):
    phase = np.round(t / DT).astype(int) % M  # integer phase: no rounding at the jumps
    return np.where(phase < M // 2, 0.003, -0.003) - 0.02, 0.003


def _sawtooth(t):
    phase = np.round(t / DT).astype(int) % M
    # sampled ramp A (2 j / M - 1), j = 0 .. M-1: half peak-to-peak A (1 - 1/M)
    return 0.002 * (2 * phase / M - 1), 0.002 * (1 - 1 / M)


def _stick_slip(t):
    """Stuck at +a, a half-cosine slip to -a, stuck at -a, slip back: one period P."""
    a, ph = 0.0015, (t % P) / P
    down = a * np.cos(np.pi * (ph - 0.25) / 0.25)
    up = -a * np.cos(np.pi * (ph - 0.75) / 0.25)
    y = np.where(ph < 0.25, a, np.where(ph < 0.5, down, np.where(ph < 0.75, -a, up)))
    return y + 0.11, a


@pytest.mark.parametrize("waveform", [_sine_with_harmonics, _square, _sawtooth, _stick_slip])
def test_sustained_periodic_waveform_is_a_limit_cycle_with_its_period_and_amplitude(waveform):
    t = _grid()
    X, amplitude = waveform(t)
    lc = mt.limit_cycle(t, X)
    assert lc.present, lc.notes
    assert lc.amplitude == pytest.approx(amplitude, abs=1e-6)
    assert abs(1 / lc.period - 1 / P) <= lc.resolution
    assert lc.resolution == pytest.approx(1 / (T_RUN / 2), rel=1e-3)
    assert abs(lc.frequencies[0] - 1 / P) <= lc.resolution
    for f in lc.frequencies:  # fundamental and harmonics only
        assert abs(f - max(1, round(f * P)) / P) <= lc.resolution
    assert len(set(round(f * P) for f in lc.frequencies)) == len(lc.frequencies)


def test_decaying_oscillation_is_not_a_limit_cycle():
    t = _grid()
    for rate in (0.2, 0.005):  # fast, and 3 % over the compared windows
        lc = mt.limit_cycle(t, 0.01 * np.exp(-rate * t) * np.sin(2 * np.pi * t / P))
        assert not lc.present
        assert "decaying" in lc.notes
        assert abs(1 / lc.period - 1 / P) <= lc.resolution  # its period is still measured


@pytest.mark.parametrize("period", [21.0, 25.0])
def test_a_period_longer_than_half_the_analysed_record_is_not_read_as_a_short_one(period):
    """60 s of a steady sine, the last 30 s analysed: fewer than two periods, whatever the
    ripples of its autocorrelation's flank (which once gave P = 0.11 s, "decaying over 135
    periods")."""
    t = np.arange(0.0, 60.0 + 1e-9, 1e-3)
    lc = mt.limit_cycle(t, 0.1 * np.sin(2 * np.pi * t / period))
    assert not lc.present
    assert not lc.period < 10.0, lc.period
    assert "fewer than two periods" in lc.notes or "not periodic" in lc.notes, lc.notes


def test_growing_oscillation_is_not_a_limit_cycle():
    t = _grid()
    lc = mt.limit_cycle(t, 0.01 * np.exp(0.01 * t) * np.sin(2 * np.pi * t / P))
    assert not lc.present and "growing" in lc.notes


def test_cart_settling_at_a_nonzero_position_is_not_a_limit_cycle():
    t = _grid()
    lc = mt.limit_cycle(t, 0.02 + 0.3 * np.exp(-t) * np.cos(3 * t))
    assert not lc.present
    assert lc.amplitude < mt.AMPLITUDE_FLOOR
    assert math.isnan(lc.period) and lc.frequencies == ()


def test_cart_stopping_dead_after_stick_slip_is_not_a_limit_cycle():
    t = _grid()
    moving = 0.1 * np.exp(-t / 3) * np.cos(2 * np.pi * t / 1.3)
    X = np.where(t < 8.0, moving, moving[np.searchsorted(t, 8.0)])  # stuck at X != 0
    lc = mt.limit_cycle(t, X, transient=10.0)
    assert not lc.present and lc.amplitude == 0.0
    assert lc.start == pytest.approx(10.0)


def test_drifting_oscillation_is_not_a_limit_cycle():
    t = _grid()
    lc = mt.limit_cycle(t, 0.01 * np.sin(2 * np.pi * t / P) + 0.002 * t)
    assert not lc.present


def test_limit_cycle_on_a_nonuniform_grid_with_repeated_instants():
    rng = np.random.default_rng(7)
    t = np.sort(np.concatenate([rng.uniform(0, T_RUN, 30_000), [0.0, T_RUN]]))
    t = np.sort(np.concatenate([t, t[::97]]))  # event instants written twice
    lc = mt.limit_cycle(t, 0.01 * np.sin(2 * np.pi * t / P))
    assert lc.present, lc.notes
    assert abs(1 / lc.period - 1 / P) <= lc.resolution
    assert lc.amplitude == pytest.approx(0.01, rel=1e-4)


def test_limit_cycle_rejects_transient_longer_than_the_run():
    t = _grid()
    with pytest.raises(ValueError, match="transient"):
        mt.limit_cycle(t, np.sin(t), transient=T_RUN)


@settings(max_examples=25, deadline=None)
@given(
    A=st.floats(1e-4, 10.0),
    f=st.floats(0.3, 5.0),
    phi=st.floats(0.0, 2 * math.pi),
    c=st.floats(-1.0, 1.0),
)
def test_amplitude_and_period_of_a_shifted_sine_are_recovered(A, f, phi, c):
    dt = 1e-3
    t = np.arange(0.0, 20.0, dt)
    lc = mt.limit_cycle(t, A * np.sin(2 * np.pi * f * t + phi) + c)
    assert lc.present, lc.notes
    # samples at most dt/2 from each extreme: A cos(pi f dt) <= half peak-to-peak <= A
    assert A * math.cos(math.pi * f * dt) - 1e-12 * (A + abs(c)) <= lc.amplitude
    assert lc.amplitude <= A + 1e-12 * (A + abs(c))
    assert abs(1 / lc.period - f) <= lc.resolution
    assert abs(lc.frequencies[0] - f) <= lc.resolution


# --------------------------------------------------------------------------- summary


def _plain(value):
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    if isinstance(value, list):
        return all(_plain(v) for v in value)
    return value is None or type(value) in (bool, int, float, str)


REQUIRED = {
    "error_energy",
    "error_energy_x0",
    "error_energy_x1",
    "settling_time",
    "settling_time_x1",
    "control_energy",
    "max_abs_u",
    "fell",
    "time_of_fall",
    "limit_cycle",
}


def test_summary_of_a_settling_run_is_plain_json_with_closed_form_values():
    a, T = 1.0, 30.0
    t = np.linspace(0.0, T, 30_001)
    x = states(t, 0.1 * np.exp(-a * t), 0.2 * np.exp(-a * t))
    u = np.exp(-a * t)
    s = mt.summary(t, x, u)
    json.dumps(s, allow_nan=False)
    assert _plain(s) and REQUIRED <= s.keys()
    assert s["error_energy"] == pytest.approx(0.05 / (2 * a), rel=1e-6)
    assert s["control_energy"] == pytest.approx(1 / (2 * a), rel=1e-6)
    assert s["max_abs_u"] == 1.0
    assert s["settling_time"] == pytest.approx(math.log(0.2 / 1e-3), abs=1e-5)
    assert s["fell"] is False and s["time_of_fall"] is None
    assert {"present", "amplitude", "period", "frequencies"} <= s["limit_cycle"].keys()
    assert s["limit_cycle"]["present"] is False and s["limit_cycle"]["period"] is None


def test_summary_of_a_limit_cycle_run_reports_it_and_no_settling_time():
    t = _grid()
    X, amplitude = _stick_slip(t)
    x = states(t, X, np.zeros_like(t))
    s = mt.summary(t, x, np.sin(t), transient=5.0)
    json.dumps(s, allow_nan=False)
    assert _plain(s)
    assert s["settling_time"] is None  # never settles: inf -> None
    lc = s["limit_cycle"]
    assert lc["present"] is True
    assert lc["amplitude"] == pytest.approx(amplitude, abs=1e-6)
    assert lc["period"] == pytest.approx(P, rel=1e-3)
    assert lc["start"] == pytest.approx(5.0)


def test_summary_of_a_fallen_run_has_no_limit_cycle_and_keeps_the_time_of_fall():
    t = np.linspace(0.0, 3.0, 3001)
    theta = 0.3 * np.exp(t) / math.exp(3.0) * (math.pi / 2 / 0.3)  # reaches pi/2 at t = 3
    x = states(t, 0.01 * np.sin(2 * np.pi * t), theta)
    s = mt.summary(t, x, np.full_like(t, np.float32(2.0)), fell=True, time_of_fall=np.float64(3.0))
    json.dumps(s, allow_nan=False)
    assert _plain(s)
    assert s["fell"] is True and s["time_of_fall"] == 3.0
    assert s["settling_time"] is None and s["settling_time_x1"] is None
    assert s["limit_cycle"]["present"] is False


def test_metrics_module_does_not_import_sympy():
    code = "import sys, sim.metrics; sys.exit('sympy' in sys.modules)"
    root = Path(__file__).resolve().parents[1]
    assert subprocess.run([sys.executable, "-c", code], cwd=root, check=False).returncode == 0


def test_summary_names_its_entries_after_the_plants_states_and_inputs_only():
    """Per-state keys by the names given (no body names such as the paper's cart): the
    closed-form energies of the two decaying coordinates land under their states' names."""
    a, T = 1.0, 30.0
    t = np.linspace(0.0, T, 30_001)
    x = states(t, 0.1 * np.exp(-a * t), 0.2 * np.exp(-a * t))
    s = mt.summary(t, x, np.exp(-a * t), state_names=NAMES, input_names=("F",))
    assert s["error_energy_X"] == pytest.approx(0.01 / (2 * a), rel=1e-6)
    assert s["error_energy_theta"] == pytest.approx(0.04 / (2 * a), rel=1e-6)
    assert s["settling_time_theta"] == pytest.approx(math.log(0.2 / 1e-3), abs=1e-5)
    assert s["control_energy_F"] == pytest.approx(1 / (2 * a), rel=1e-6)
    assert not [k for k in s if "cart" in k or "pendulum" in k]


@pytest.mark.parametrize("uniform", [True, False])
def test_summary_figures_are_those_of_the_functions_on_each_signal(uniform):
    """summary takes every state at once and the analysed part of the record once; each of
    its figures is exactly the per-signal function's: a sustained oscillation, a decay, a
    state at rest, one that never settles and one whose tail is not finite, on a uniform grid
    and on a non-uniform one with a repeated instant (an event)."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 40.0, 4001)
    if not uniform:
        t = np.sort(np.r_[0.0, rng.uniform(0.0, 40.0, 3998), 40.0])
        t[2000] = t[1999]
    x = np.column_stack([
        0.01 * np.sin(2 * np.pi * t / 3.0),
        0.2 * np.exp(-0.5 * t) * np.cos(2.0 * t),
        1e-9 * np.ones_like(t),
        0.1 + 0.0 * t,
        np.where(t < 39.0, 0.05 * np.sin(t), np.nan),
    ])  # fmt: skip
    names = ("a", "b", "c", "d", "e")
    coordinates = [0, 1, 4, 2]
    s = mt.summary(t, x, np.sin(t), state_names=names, coordinates=coordinates, transient=12.0)

    def plain(v):
        return None if not math.isfinite(v) else float(v)

    for i, name in enumerate(names):
        assert s[f"error_energy_{name}"] == plain(mt.error_energy(t, x, [i]))
        assert s[f"settling_time_{name}"] == plain(mt.settling_time(t, x[:, i]))
    assert s["settling_time"] == plain(mt.settling_time(t, x[:, coordinates]))
    assert s["error_energy"] == plain(mt.error_energy(t, x, coordinates))
    for i in coordinates:
        cycle = mt.limit_cycle(t, x[:, i], 12.0).to_dict()
        assert s[f"limit_cycle_{names[i]}"] == cycle
    assert s["limit_cycle"] == s["limit_cycle_a"] and s["limit_cycle"]["present"]
    assert not s["limit_cycle_b"]["present"] and not s["limit_cycle_c"]["present"]


def test_a_limit_cycle_at_rest_names_the_unit_of_its_coordinate():
    """The notes of a coordinate at rest name its own unit (the manifest's, through
    ``units``): metres for a cart, radians for an arm; none when summary is told none."""
    t = np.linspace(0.0, 20.0, 2001)
    x = np.column_stack([1e-8 * np.exp(-t), 2e-8 * np.exp(-t), 0 * t, 0 * t])
    names = ("X", "alpha", "Xdot", "alphadot")
    units = {"X": "m", "alpha": "rad", "Xdot": "m/s", "alphadot": "rad/s"}
    s = mt.summary(t, x, 0 * t, state_names=names, coordinates=[0, 1], units=units)
    assert s["limit_cycle_X"]["notes"].startswith("at rest: half peak-to-peak ")
    assert s["limit_cycle_X"]["notes"].endswith(" m <= floor 1e-06 m")
    assert s["limit_cycle_alpha"]["notes"].endswith(" rad <= floor 1e-06 rad")
    bare = mt.summary(t, x, 0 * t, state_names=names, coordinates=[0, 1])
    assert bare["limit_cycle_alpha"]["notes"].endswith(
        "e-13 <= floor 1e-06"
    )  # (2e-8 e^-10 - 2e-8 e^-20) / 2
    assert mt.limit_cycle(t, x[:, 1], unit="rad").notes.endswith("floor 1e-06 rad")
