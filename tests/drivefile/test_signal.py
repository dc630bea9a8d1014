"""Signal building blocks: running mean (edge modes), integration, filters."""

from __future__ import annotations

import numpy as np
import pytest

from vmast.drivefile import signal as sg
from vmast.errors import ConfigError


def _brute_running_mean(x: np.ndarray, window: int, mode: str) -> np.ndarray:
    h = window // 2
    n = len(x)
    out = np.empty(n)
    for k in range(n):
        vals = []
        for j in range(k - h, k + h + 1):
            if 0 <= j < n:
                vals.append(x[j])
            elif mode == "edge":
                vals.append(x[0] if j < 0 else x[-1])
            elif mode == "zero":
                vals.append(0.0)
            elif mode == "window":
                vals.append(x[j + h] if j < 0 else x[j - h])   # copy of x[:h] / x[-h:]
        out[k] = np.mean(vals)
    return out


@pytest.mark.parametrize("mode", ["edge", "zero", "mean", "window"])
def test_running_mean_matches_brute_force(mode: str) -> None:
    rng = np.random.default_rng(1)
    x = rng.standard_normal(40)
    got = sg.running_mean(x, 7, mode=mode)
    np.testing.assert_allclose(got, _brute_running_mean(x, 7, mode), rtol=0, atol=1e-12)


def test_running_mean_2d_columns_independent() -> None:
    rng = np.random.default_rng(2)
    x = rng.standard_normal((50, 3))
    got = sg.running_mean(x, 9, mode="edge")
    for j in range(3):
        np.testing.assert_allclose(got[:, j], sg.running_mean(x[:, j], 9, mode="edge"))


def test_running_mean_removal_of_constant_and_line() -> None:
    x = np.full(100, 3.5)
    np.testing.assert_allclose(sg.running_mean_removal(x, 11, mode="edge"), 0.0, atol=1e-12)
    line = np.arange(100.0)
    # interior: the centred mean of a straight line is the line itself
    np.testing.assert_allclose(sg.running_mean_removal(line, 11, mode="edge")[5:-5], 0.0,
                               atol=1e-9)


def test_running_mean_gain_matches_theory() -> None:
    # the gain of running-mean removal at f: 1 - sin(pi f m / fs) / (m sin(pi f / fs))
    fs, m = 512.0, 513
    t = np.arange(20 * 512) / fs
    for f in (1.5, 2.5):
        x = np.sin(2 * np.pi * f * t)
        y = sg.running_mean_removal(x, m, mode="edge")[2000:-2000]
        tt = t[2000:-2000]
        basis = np.column_stack([np.sin(2 * np.pi * f * tt), np.cos(2 * np.pi * f * tt)])
        coef = np.linalg.lstsq(basis, y, rcond=None)[0]
        gain = float(np.hypot(*coef))
        theory = abs(1 - np.sin(np.pi * f * m / fs) / (m * np.sin(np.pi * f / fs)))
        assert gain == pytest.approx(theory, rel=1e-6)
    # the figures: gain about 1.2 at 1.5 Hz and 0.87 at 2.5 Hz
    g15 = abs(1 - np.sin(np.pi * 1.5 * m / fs) / (m * np.sin(np.pi * 1.5 / fs)))
    g25 = abs(1 - np.sin(np.pi * 2.5 * m / fs) / (m * np.sin(np.pi * 2.5 / fs)))
    assert g15 == pytest.approx(1.2, abs=0.02) and g25 == pytest.approx(0.87, abs=0.02)


@pytest.mark.parametrize("window", [4, 1, 0])
def test_even_or_small_window_rejected(window: int) -> None:
    with pytest.raises(ConfigError, match="odd"):
        sg.running_mean(np.zeros(20), window)


def test_too_long_window_rejected() -> None:
    with pytest.raises(ConfigError, match="longer than the record"):
        sg.check_window(513, 100, "velocity_window")


def test_unknown_edge_mode() -> None:
    with pytest.raises(ConfigError, match="edge_mode"):
        sg.running_mean(np.zeros(20), 3, mode="mirror")


def test_initial_processing_modes() -> None:
    t = np.arange(100.0)
    x = (5.0 + 0.1 * t + np.sin(t))[:, None]
    np.testing.assert_array_equal(sg.initial_processing(x, "none"), x)
    assert sg.initial_processing(x, "offset")[0, 0] == 0.0
    d = sg.initial_processing(x, "detrend")[:, 0]
    # no straight-line component left
    assert abs(np.polyfit(t, d, 1)[0]) < 1e-12 and abs(d.mean()) < 1e-12
    od = sg.initial_processing(x, "offset+detrend")
    np.testing.assert_allclose(od, sg.initial_processing(sg.initial_processing(x, "offset"),
                                                         "detrend"))
    with pytest.raises(ConfigError, match="initial_processing"):
        sg.initial_processing(x, "bogus")


def test_cumulative_integral_trapezoid() -> None:
    dt = 0.01
    t = np.arange(101) * dt
    np.testing.assert_allclose(sg.cumulative_integral(2 * t, dt), t ** 2, atol=1e-12)


def _windowed_sine(fs: float, dur: float, f: float):
    """x = w(t) sin(2π f t) with a smooth window; analytic second derivative."""
    t = np.arange(int(dur * fs)) / fs
    T = dur
    w = np.sin(np.pi * t / T) ** 4
    dw = 4 * np.sin(np.pi * t / T) ** 3 * np.cos(np.pi * t / T) * np.pi / T
    ddw = (np.pi / T) ** 2 * (12 * np.sin(np.pi * t / T) ** 2 * np.cos(np.pi * t / T) ** 2
                              - 4 * np.sin(np.pi * t / T) ** 4)
    om = 2 * np.pi * f
    s, c = np.sin(om * t), np.cos(om * t)
    x = w * s
    a = ddw * s + 2 * dw * om * c - w * om ** 2 * s
    return t, x, a


@pytest.mark.parametrize("f", [3.0, 20.0, 45.0])
def test_fd_integrate_twice_is_exact_in_band(f: float) -> None:
    fs = 512.0
    _, x, a = _windowed_sine(fs, 20.0, f)
    got = sg.fd_integrate(a[:, None], 1 / fs, times=2, highpass_hz=0.5)[:, 0]
    err = np.sqrt(np.mean((got - x) ** 2)) / np.sqrt(np.mean(x ** 2))
    assert err < 2e-3


def test_fd_highpass_gain() -> None:
    fs = 512.0
    t = np.arange(40 * 512) / fs
    for f in (0.5, 2.0):
        x = np.sin(2 * np.pi * f * t)
        y = sg.fd_highpass(x[:, None], 1 / fs, highpass_hz=0.5, order=4)[5000:-5000, 0]
        gain = np.sqrt(2 * np.mean(y ** 2))
        assert gain == pytest.approx(1 / (1 + (0.5 / f) ** 8), rel=0.02)


def test_lowpass_cutoff_above_nyquist_rejected() -> None:
    with pytest.raises(ConfigError, match="Nyquist"):
        sg.lowpass(np.zeros((100, 1)), 300.0, 512.0)


def test_derivatives_of_polynomial_and_sine() -> None:
    dt = 1 / 512
    t = np.arange(2000) * dt
    x = np.sin(2 * np.pi * 10 * t)
    d2 = sg.second_derivative(x, dt)[2:-2]
    np.testing.assert_allclose(d2, -(2 * np.pi * 10) ** 2 * x[2:-2], rtol=0,
                               atol=1e-3 * (2 * np.pi * 10) ** 2)
    d1 = sg.derivative(x, dt)[2:-2]
    np.testing.assert_allclose(d1, 2 * np.pi * 10 * np.cos(2 * np.pi * 10 * t[2:-2]), rtol=0,
                               atol=1e-3 * 2 * np.pi * 10)
