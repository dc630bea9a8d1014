"""The synthetic event generator is itself verified: exact derivatives, exact readings."""

from __future__ import annotations

import numpy as np
import pytest

from vmast.config import load_vehicle
from vmast.errors import InputError
from vmast.synthetic import (
    DEFAULT_VEHICLE,
    GRAVITY,
    make_event,
    rotation_matrix,
)
from vmast.synthetic.signals import smooth_window

H = 1e-4  # finite-difference step [s], far off the sample grid's 1/512 s


def d1(f, t):
    """4th-order central first derivative of f at times t."""
    return (-f(t + 2 * H) + 8 * f(t + H) - 8 * f(t - H) + f(t - 2 * H)) / (12 * H)


def d2(f, t):
    """4th-order central second derivative of f at times t."""
    return (-f(t + 2 * H) + 16 * f(t + H) - 30 * f(t) + 16 * f(t - H) - f(t - 2 * H)) / (12 * H * H)


def rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.fixture(scope="module")
def ev():
    return make_event(duration_s=8.0, rotation_deg=3.0, flex_mm=0.2, seed=7, ramp_s=1.0,
                      dc_coupled=True)


@pytest.fixture(scope="module")
def times():
    # random times, including inside the ramps, away from the record ends
    rng = np.random.default_rng(0)
    return np.sort(np.concatenate([rng.uniform(0.01, 7.99, 400), [0.3, 0.999, 1.001, 7.5]]))


def test_default_vehicle_is_the_pf24_example(pf24_dir):
    assert load_vehicle(pf24_dir / "vehicle.toml") == load_vehicle(DEFAULT_VEHICLE)


def test_smooth_window_derivatives():
    t = np.linspace(0.001, 9.999, 2001)
    f = lambda x: smooth_window(x, 10.0, 1.5)[0]  # noqa: E731
    w, dw, ddw = smooth_window(t, 10.0, 1.5)
    np.testing.assert_allclose(dw, d1(f, t), atol=1e-9)
    np.testing.assert_allclose(ddw, d2(f, t), atol=2e-6)
    # at rest at both ends, 1 in between
    w0, dw0, ddw0 = smooth_window(np.array([0.0, 10.0, 5.0]), 10.0, 1.5)
    np.testing.assert_array_equal(w0, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(dw0, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(ddw0, [0.0, 0.0, 0.0])


def test_signal_derivatives_are_exact(ev, times):
    m = ev.motion
    for sig in (m.translation, m.euler, m.flex):
        y, dy, ddy = sig.evaluate(times)
        f = lambda x, s=sig: s.evaluate(x)[0]  # noqa: E731
        assert rel(d1(f, times), dy) < 1e-8
        assert rel(d2(f, times), ddy) < 1e-6


def test_grid_fast_path_equals_direct_evaluation(ev):
    """The sample-grid path (block phasors, one matrix product) = sin/cos term by term."""
    t = ev.event.t0 + ev.event.dt * np.arange(ev.event.n)
    for sig in (ev.motion.translation, ev.motion.euler, ev.motion.flex):
        fast = sig._sums_grid(t.shape[0], t[0], ev.event.dt, derivatives=True)
        direct = sig._sums_direct(t, derivatives=True)
        for f, d in zip(fast, direct, strict=True):
            assert rel(f, d) < 1e-12
        # and evaluate() takes the fast path on a grid, the direct one off it
        y = sig.evaluate(t)[0]
        y_off = sig.evaluate(t + np.where(np.arange(t.shape[0]) % 2, 1e-9, 0.0))[0]
        assert rel(y, y_off) < 1e-6


def test_omega_from_rotation_matrix(ev, times):
    """[ω]× = Rᵀ Ṙ with Ṙ by finite differences: checks the Euler-rate formula independently."""
    st = ev.motion.state(times)
    Rdot = d1(lambda x: ev.motion.state(x).R, times)
    W = np.einsum("nji,njk->nik", st.R, Rdot)
    np.testing.assert_allclose(W + np.swapaxes(W, 1, 2), 0.0, atol=1e-8)
    omega_fd = np.column_stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]])
    assert rel(omega_fd, st.omega) < 1e-8


def test_alpha_is_derivative_of_omega(ev, times):
    st = ev.motion.state(times)
    alpha_fd = d1(lambda x: ev.motion.state(x).omega, times)
    assert rel(alpha_fd, st.alpha) < 1e-7


def test_accelerometer_readings_equal_second_derivative_of_positions(ev, times):
    """Rᵀ p̈ from double differentiation of the global accelerometer positions."""
    st = ev.motion.state(times)
    p_dd = d2(lambda x: ev.motion.state(x).accel_pos, times)
    a_fd = np.einsum("nji,nkj->nki", st.R, p_dd)
    assert rel(a_fd, st.accel_body) < 1e-6
    # the centripetal and Coriolis terms matter at this level: leaving them out fails
    no_cc = np.einsum("nji,nj->ni", st.R, st.a)[:, None, :] + np.cross(
        st.alpha[:, None, :], ev.motion.accel_r[None, :, :] + st.flex) + st.flex_acc
    assert rel(no_cc, st.accel_body) > 1e-3


def test_event_channels_match_the_kinematics_on_the_grid(ev):
    """Noise-free part of the event = exact readings; sample-grid double differences agree."""
    st = ev.state()
    n = ev.event.n
    exact = ev.exact_accel.to_array()
    expect = (st.accel_body.reshape(n, -1) + np.tile(st.gravity_body, (1, 3))) / GRAVITY
    np.testing.assert_allclose(exact, expect, rtol=0, atol=1e-12)
    # numerical double differentiation on the 512 Hz grid (2nd order): agrees to the
    # truncation error h²/12 · p'''' of the 40 Hz content
    p = st.accel_pos
    dt = ev.event.dt
    p_dd = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt ** 2
    a_fd = np.einsum("nji,nkj->nki", st.R[1:-1], p_dd).reshape(n - 2, -1) / GRAVITY
    a_no_g = (exact - np.tile(st.gravity_body, (1, 3)) / GRAVITY)[1:-1]
    assert rel(a_fd, a_no_g) < 0.03


def test_gravity_sign_still_vehicle_reads_plus_one_g_on_z():
    ev = make_event(duration_s=4.0, rotation_deg=0.0, translation_mm=0.0, flex_mm=0.0,
                    noise=False, dc_coupled=True, ramp_s=0.5)
    a = ev.event.to_array()
    np.testing.assert_allclose(a[:, [2, 5, 8]], 1.0, atol=1e-12)
    np.testing.assert_allclose(a[:, [0, 1, 3, 4, 6, 7]], 0.0, atol=1e-12)
    assert ev.vehicle.input.dc_coupled is True
    # and without DC coupling it reads zero
    ev0 = make_event(duration_s=4.0, rotation_deg=0.0, translation_mm=0.0, flex_mm=0.0,
                     noise=False, dc_coupled=False, ramp_s=0.5)
    np.testing.assert_allclose(ev0.event.to_array(), 0.0, atol=1e-12)
    assert ev0.vehicle.input.dc_coupled is False


def test_gravity_rotates_with_the_chassis(ev):
    st = ev.state()
    # a pitched-up chassis (θ > 0 rotates x toward −z) sees gravity on +x: −Rᵀ g = g0 R[2, :]
    np.testing.assert_allclose(st.gravity_body[:, 0], -GRAVITY * np.sin(st.euler[:, 1]),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(st.gravity_body, axis=1), GRAVITY, rtol=1e-14)


def test_start_at_rest_in_initial_pose(ev):
    st = ev.state()
    np.testing.assert_allclose(st.R[0], np.eye(3), atol=1e-15)
    for cs in (ev.truth_drive, ev.truth_euler, ev.truth_flex, ev.truth_omega):
        np.testing.assert_allclose(cs.to_array()[0], 0.0, atol=1e-12)


def test_truth_drive_is_the_mount_kinematics(ev):
    """p_m = x_G + R (r_m + f_i), minus its initial position, recomputed independently."""
    st = ev.state()
    veh = ev.vehicle
    ref = np.array(veh.reference_point_mm) / 1000.0
    R = rotation_matrix(np.deg2rad(ev.truth_euler.to_array()))
    x = ref + ev.truth_ref_disp.to_array() / 1000.0
    for m_name, m in veh.mounts.items():
        r_m = np.array(m.location_mm) / 1000.0 - ref
        f = ev.truth_flex.to_array([f"{m.accelerometer}_{a}" for a in "xyz"]) / 1000.0
        p = x + np.einsum("nij,nj->ni", R, r_m + f)
        d = (p - (ref + r_m)) * 1000.0
        got = ev.truth_drive.to_array([f"{m_name}_{a}" for a in "xyz"])
        np.testing.assert_allclose(got, d, rtol=0, atol=1e-9)
    # accelerometer displacements likewise
    for i, (a_name, acc) in enumerate(veh.accelerometers.items()):
        r_i = np.array(acc.location_mm) / 1000.0 - ref
        f = ev.truth_flex.to_array([f"{a_name}_{a}" for a in "xyz"]) / 1000.0
        p = x + np.einsum("nij,nj->ni", R, r_i + f)
        np.testing.assert_allclose(p, st.accel_pos[:, i], atol=1e-12)


def test_amplitudes_are_peaks():
    ev = make_event(duration_s=10.0, rotation_deg=(1.0, 2.0, 0.5), translation_mm=3.0,
                    flex_mm=0.05, noise=False, seed=3)
    np.testing.assert_allclose(np.max(np.abs(ev.truth_euler.to_array()), axis=0),
                               [1.0, 2.0, 0.5], rtol=1e-12)
    np.testing.assert_allclose(np.max(np.abs(ev.truth_ref_disp.to_array()), axis=0), 3.0,
                               rtol=1e-12)
    np.testing.assert_allclose(np.max(np.abs(ev.truth_flex.to_array()), axis=0), 0.05,
                               rtol=1e-12)


def test_rigid_event_has_no_flex():
    ev = make_event(duration_s=4.0, flex_mm=0.0, noise=False, ramp_s=0.5)
    np.testing.assert_array_equal(ev.truth_flex.to_array(), 0.0)
    np.testing.assert_allclose(ev.truth_relative.to_array(), 0.0, atol=1e-9)


def test_seed_reproducibility():
    a = make_event(duration_s=4.0, seed=11, ramp_s=0.5)
    b = make_event(duration_s=4.0, seed=11, ramp_s=0.5)
    c = make_event(duration_s=4.0, seed=12, ramp_s=0.5)
    np.testing.assert_array_equal(a.event.to_array(), b.event.to_array())
    np.testing.assert_array_equal(a.truth_drive.to_array(), b.truth_drive.to_array())
    assert not np.allclose(a.event.to_array(), c.event.to_array())


def test_noise_switches():
    kw = dict(duration_s=8.0, seed=5, ramp_s=0.5, n_components=8)
    clean = make_event(noise=False, **kw)
    noisy = make_event(noise=True, **kw)
    # the switch changes the readings only, never the motion or the truth
    np.testing.assert_array_equal(clean.truth_drive.to_array(), noisy.truth_drive.to_array())
    np.testing.assert_array_equal(clean.exact_accel.to_array(), noisy.exact_accel.to_array())
    np.testing.assert_array_equal(clean.event.to_array(), clean.exact_accel.to_array())
    fs = clean.event.fs

    def dist(**sw):
        ev = make_event(noise=True, **{**kw, "noise_g": 0.0, "bias_g": 0.0, "tone_g": 0.0,
                                       "drift_g": 0.0, **sw})
        return ev.event.to_array() - ev.exact_accel.to_array()

    np.testing.assert_array_equal(dist(), 0.0)
    # white noise: zero mean, the requested RMS
    w = dist(noise_g=0.01)
    assert abs(np.sqrt(np.mean(w ** 2)) - 0.01) < 0.0005
    assert abs(w.mean()) < 0.0005
    # bias: constant per channel, within ±bias_g
    b = dist(bias_g=0.05)
    np.testing.assert_allclose(b, np.broadcast_to(b[:1], b.shape), atol=1e-14)
    assert np.all(np.abs(b[0]) <= 0.05) and np.ptp(b[0]) > 0.0
    # tone: a pure sinusoid at tone_hz with amplitude tone_g
    x = dist(tone_g=0.1, tone_hz=120.0)
    spec = np.abs(np.fft.rfft(x[:, 0])) * 2 / x.shape[0]
    f = np.fft.rfftfreq(x.shape[0], 1 / fs)
    assert abs(f[np.argmax(spec)] - 120.0) < 0.2
    np.testing.assert_allclose(np.max(np.abs(x), axis=0), 0.1, rtol=1e-3)
    # drift: slow, bounded by drift_g
    d = dist(drift_g=0.02, drift_hz=0.05)
    assert np.max(np.abs(d)) <= 0.02 + 1e-15
    assert np.max(np.abs(np.diff(d, axis=0))) < 0.02 * 2 * np.pi * 0.05 / fs * 1.01


def test_polarity_is_applied_to_the_raw_channels():
    veh = load_vehicle({**DEFAULT_VEHICLE, "accelerometers": {
        **DEFAULT_VEHICLE["accelerometers"],
        "B": {**DEFAULT_VEHICLE["accelerometers"]["B"], "polarity": [1, -1, -1]}}})
    kw = dict(duration_s=4.0, noise=False, seed=2, ramp_s=0.5)
    a = make_event(**kw).event.to_array()
    b = make_event(vehicle=veh, **kw).event.to_array()
    np.testing.assert_array_equal(b[:, [0, 1, 2, 3, 6, 7, 8]], a[:, [0, 1, 2, 3, 6, 7, 8]])
    np.testing.assert_array_equal(b[:, [4, 5]], -a[:, [4, 5]])


def test_channel_ids_and_names():
    ev = make_event(duration_s=2.0, ramp_s=0.2)
    assert ev.event.names == [str(k) for k in range(1, 10)]
    assert all(c.units == "g" for c in ev.event.channels)
    assert ev.truth_drive.names == [f"{m}_{a}" for m in "ABC" for a in "xyz"]
    assert ev.truth_euler.names == ["roll", "pitch", "yaw"]
    assert ev.truth_relative.names == ["AB", "AC", "BC"]
    assert ev.event.fs == 512.0 and ev.event.n == 1024


def test_gyro_channels_are_body_rates():
    ev = make_event(duration_s=4.0, gyro=True, noise=False, ramp_s=0.5)
    assert ev.vehicle.gyro is not None and ev.vehicle.gyro.channels == ("10", "11", "12")
    np.testing.assert_allclose(ev.event.to_array(["10", "11", "12"]),
                               ev.truth_omega.to_array(), atol=1e-12)
    assert make_event(duration_s=2.0, ramp_s=0.2).vehicle.gyro is None


@pytest.mark.parametrize("kw, word", [
    ({"rotation_band_hz": (1.0, 300.0)}, "rotation_band_hz"),
    ({"translation_band_hz": (5.0, 2.0)}, "translation_band_hz"),
    ({"flex_mm": -1.0}, "flex_mm"),
    ({"rotation_deg": 60.0}, "rotation_deg"),
    ({"translation_mm": (1.0, 2.0)}, "translation_mm"),
    ({"duration_s": 0.01}, "duration_s"),
    ({"ramp_s": 40.0, "duration_s": 10.0}, "ramp_s"),
    ({"tone_hz": 400.0}, "tone_hz"),
    ({"noise_g": float("nan")}, "noise_g"),
    ({"seed": -1}, "seed"),
    ({"n_components": 0}, "n_components"),
])
def test_bad_parameters_are_named(kw, word):
    with pytest.raises(InputError, match=word):
        make_event(**kw)


def test_gyro_in_rad_per_s_with_noise():
    veh = load_vehicle({**DEFAULT_VEHICLE, "gyro": {"channels": ["g1", "g2", "g3"],
                                                    "units": "rad/s", "polarity": [1, -1, 1]}})
    ev = make_event(duration_s=8.0, gyro=True, vehicle=veh, ramp_s=0.5, gyro_noise_dps=0.5,
                    gyro_bias_dps=0.0, n_components=8)
    assert ev.vehicle.gyro.channels == ("g1", "g2", "g3") and ev.event["g1"].units == "rad/s"
    err = ev.event.to_array(["g1", "g2", "g3"]) - np.deg2rad(ev.truth_omega.to_array()) * [1, -1, 1]
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(np.deg2rad(0.5), rel=0.05)


def test_rotation_matrix_convention_matches_scipy():
    """R = Rz(ψ) Ry(θ) Rx(φ) = scipy Rotation.from_euler("ZYX", [ψ, θ, φ]) (conventions.md)."""
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(1)
    e = rng.uniform(-0.6, 0.6, (50, 3))
    ref = Rotation.from_euler("ZYX", e[:, ::-1]).as_matrix()
    np.testing.assert_allclose(rotation_matrix(e), ref, atol=1e-15)
    # a positive roll turns the body y axis toward global +z
    R = rotation_matrix(np.array([[0.1, 0.0, 0.0]]))[0]
    assert R[2, 1] > 0


def test_inverse_euler_rates_recover_the_rates(ev):
    """The inverse formulas of method.md applied to ω give back the Euler rates."""
    st = ev.state()
    f, t = st.euler[:, 0], st.euler[:, 1]
    wx, wy, wz = st.omega.T
    q = wy * np.sin(f) + wz * np.cos(f)
    rates = np.column_stack([wx + q * np.tan(t), wy * np.cos(f) - wz * np.sin(f), q / np.cos(t)])
    np.testing.assert_allclose(rates, st.euler_rate, atol=1e-12)
