"""Speed estimator: the seed's adaptive notch (seed 002 eq 11-15, ``method: notch``) and the type-2 FLL after
it (``method: fll``, the default) on synthetic tilt signals; the controller's hold (SpeedHold); parameters."""
import math

import numpy as np
import pytest

from amb_common.profiles import ProfileError, load_profile
from amb_controller.speed_estimation import SpeedEstimator, SpeedHold, estimator_parameters

SEED_NOISE_VAR = 3e-12      # §5.2: uniform white noise of power 3 pW on the tilt outputs
METHODS = ('fll', 'notch')


@pytest.fixture(scope='module')
def pump():
    return load_profile('molecular_pump')


def _uniform_noise(rng, n):
    half = math.sqrt(3.0 * SEED_NOISE_VAR)
    return rng.uniform(-half, half, n) + 1j * rng.uniform(-half, half, n)


def _run(est, phi, bandwidth=False):
    up = est.update_tilt
    out = np.empty(phi.size)
    locked = np.empty(phi.size, dtype=bool)
    bw = np.empty(phi.size)
    for i, (a, b) in enumerate(zip(phi.real.tolist(), phi.imag.tolist())):
        out[i] = up(a, b)
        locked[i] = est.locked
        if bandwidth:
            bw[i] = est.bandwidth_hz
    return (out, locked, bw) if bandwidth else (out, locked)


def _tone(speed_hz, period_s, amplitude=2e-5):
    """Forward-whirling tilt at the instantaneous speed ``speed_hz`` (array), the seed's phase π/3."""
    return amplitude * np.exp(1j * (2 * np.pi * np.cumsum(speed_hz) * period_s + math.pi / 3))


def _ramp(t, f0, rate, f1, t0=0.0):
    return np.clip(f0 + rate * (t - t0), min(f0, f1), max(f0, f1))


@pytest.mark.parametrize('method', METHODS)
def test_constant_tone_converges_and_locks(pump, method):
    T = pump.control_period_s
    n = int(6.0 / T)
    t = np.arange(n) * T
    phi = 1e-5 * np.exp(1j * 2 * np.pi * 123.4 * t)
    est = SpeedEstimator(pump, {'method': method})
    speed, locked = _run(est, phi)
    assert locked[-1]
    assert abs(speed[-1] - 123.4) < 1e-3


@pytest.mark.parametrize('method', METHODS)
def test_seed_ramp_error_below_half_hz_above_50hz(pump, method, record_testsuite_property):
    """§5.2: 20 -> 350 Hz at 1 Hz/s, tilt 2e-5 at pi/3 plus 3 pW uniform noise (seed: 1.48 Hz max)."""
    T = pump.control_period_s
    n = int((330.0 + 4.0) / T)
    t = np.arange(n) * T
    f = np.minimum(20.0 + t, 350.0)
    rng = np.random.default_rng(2)
    phi = _tone(f, T) + _uniform_noise(rng, n)
    speed, locked = _run(SpeedEstimator(pump, {'method': method}), phi)
    above = f > 50.0
    assert np.all(locked[above])
    err = np.abs(speed[above] - f[above])
    print(f'{method}: max |estimate - true| above 50 Hz: {err.max():.3f} Hz (seed 1.48 Hz sim, 2.04 Hz rig); '
          f'locked after {t[np.argmax(locked)]:.2f} s')
    record_testsuite_property(f'open_loop_seed_ramp.{method}.max_error_above_50hz', float(err.max()))
    assert err.max() <= 0.5


@pytest.mark.parametrize('rate', [1.0, 2.0, 10.0])
def test_ramp_tracked_without_lag_at_any_rate(pump, rate):
    """Noise-free ramp 100 -> 100 + 10·rate Hz: the FLL's error in the ramp (after 2 s) is below 5 mHz at
    every rate; the seed's notch lags by exactly its type-1 figure Ω̇/k_e (0.25 Hz per Hz/s at k_e = 4), and
    at 10 Hz/s (beyond its phase detector's slew limit k_e·ε = 1.27 Hz/s) it does not lock at all."""
    T = pump.control_period_s
    n = int(10.0 / T)
    t = np.arange(n) * T
    f = 100.0 + rate * t
    phi = _tone(f, T)
    ramp = t > 2.0
    fll, _ = _run(SpeedEstimator(pump, {'initial_speed_hz': 100.0}), phi)
    notch, _ = _run(SpeedEstimator(pump, {'method': 'notch', 'initial_speed_hz': 100.0}), phi)
    fll_err = np.abs(fll[ramp] - f[ramp])
    notch_lag = f[ramp][-10000:] - notch[ramp][-10000:]
    print(f'{rate} Hz/s: fll max error {fll_err.max() * 1e3:.3f} mHz; notch lag {notch_lag.mean():.4f} Hz '
          f'(rate/k_e = {rate / 4.0:.4f})')
    assert np.all(np.isfinite(fll[ramp])) and fll_err.max() < 5e-3
    if rate <= 2.0:
        assert notch_lag.mean() == pytest.approx(rate / 4.0, rel=0.02)
    else:
        assert np.all(np.isnan(notch[ramp]))


def test_acceleration_step_error_matches_closed_form(pump):
    """Fixed bandwidth p (min = max), noise-free: at the end of a 5 Hz/s ramp the error peaks at
    0.840·Δa/p, 1.618/p after the corner (module docstring, e(t) = Δa·(t + p t²)·e^{−pt})."""
    T = pump.control_period_s
    bw_hz, rate = 3.0, 5.0
    n = int(9.0 / T)
    t = np.arange(n) * T
    f = _ramp(t, 150.0, rate, 170.0)          # corner at 4 s
    speed, locked = _run(SpeedEstimator(pump, {'initial_speed_hz': 150.0, 'fll.bandwidth_min_hz': bw_hz,
                                               'fll.bandwidth_max_hz': bw_hz}), _tone(f, T))
    after = t >= 4.0
    err = speed[after] - f[after]
    p = 2 * math.pi * bw_hz
    i = int(np.argmax(np.abs(err)))
    print(f'peak {err[i]:+.4f} Hz at {t[after][i] - 4.0:.4f} s; closed form {0.840 * rate / p:.4f} Hz at '
          f'{1.618 / p:.4f} s')
    assert np.all(locked[after])
    assert abs(err[i]) == pytest.approx(0.840 * rate / p, rel=0.03)
    assert t[after][i] - 4.0 == pytest.approx(1.618 / p, rel=0.05)


def test_estimate_noise_matches_closed_form(pump):
    """Fixed bandwidth, constant tone plus white Gaussian noise of variance s² per component: the estimate's
    standard deviation is 1.32·√S_n·p^{3/2} with S_n = T·s²/A² (module docstring)."""
    T = pump.control_period_s
    bw_hz, amplitude, sigma = 2.0, 2e-5, 2e-6
    n = int(40.0 / T)
    rng = np.random.default_rng(11)
    phi = _tone(np.full(n, 200.0), T, amplitude) + sigma * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    speed, locked = _run(SpeedEstimator(pump, {'initial_speed_hz': 200.0, 'fll.bandwidth_min_hz': bw_hz,
                                               'fll.bandwidth_max_hz': bw_hz}), phi)
    settled = np.arange(n) * T > 5.0
    assert np.all(locked[settled])
    measured = np.std(speed[settled])
    predicted = 1.32 * math.sqrt(T * sigma ** 2 / amplitude ** 2) * (2 * math.pi * bw_hz) ** 1.5 / (2 * math.pi)
    print(f'std of the estimate {measured:.5f} Hz, closed form {predicted:.5f} Hz')
    assert measured == pytest.approx(predicted, rel=0.15)


def test_bandwidth_follows_the_acceleration(pump):
    """Same noise, ramps at 1 and 10 Hz/s: the loop's bandwidth in the ramp grows as |â|^{2/5} (the
    minimiser of corner error + m·noise), so by 10^{0.4} = 2.51."""
    T = pump.control_period_s
    rng = np.random.default_rng(3)
    medians = {}
    for rate in (1.0, 10.0):
        n = int(12.0 / T)
        t = np.arange(n) * T
        f = 100.0 + rate * t
        _, locked, bw = _run(SpeedEstimator(pump, {'initial_speed_hz': 100.0}),
                             _tone(f, T) + _uniform_noise(rng, n), bandwidth=True)
        ramp = t > 4.0
        assert np.all(locked[ramp])
        medians[rate] = float(np.median(bw[ramp]))
    print(f'bandwidth at 1 Hz/s {medians[1.0]:.3f} Hz, at 10 Hz/s {medians[10.0]:.3f} Hz')
    assert medians[10.0] / medians[1.0] == pytest.approx(10 ** 0.4, rel=0.1)


@pytest.mark.parametrize('method', METHODS)
def test_noise_only_never_locks(pump, method):
    rng = np.random.default_rng(5)
    n = int(5.0 / pump.control_period_s)
    speed, locked = _run(SpeedEstimator(pump, {'initial_speed_hz': 200.0, 'method': method}),
                         _uniform_noise(rng, n))
    assert not locked.any() and np.all(np.isnan(speed))


# --------------------------------------------------------------------------------------------- SpeedHold
def test_hold_passes_locked_estimates_and_gives_zero_before_the_first_lock(pump):
    hold = SpeedHold(pump)
    assert hold.update(math.nan, 5.0, False) == 0.0
    assert hold.update(123.4, 2.0, True) == 123.4
    assert hold.update(124.0, 2.0, True) == 124.0


def test_hold_extrapolates_at_the_last_acceleration_clamped(pump):
    """Unlocked after a lock: last speed + accel·t, accel clamped to max_accel_hz_s, t to
    hold_extrapolation_s (1 s), the speed to [0, 1.5 x rated]."""
    T = pump.control_period_s
    max_accel = estimator_parameters(pump)['speed_estimator.max_accel_hz_s']
    hold = SpeedHold(pump)
    hold.update(200.0, 5.0, True)
    held = [hold.update(math.nan, 0.0, False) for _ in range(int(2.0 / T))]
    assert held[0] == pytest.approx(200.0 + 5.0 * T)
    assert held[int(0.5 / T) - 1] == pytest.approx(202.5)
    assert held[-1] == pytest.approx(205.0)                 # extrapolated for 1 s only
    hold.update(300.0, 10.0 * max_accel, True)               # implausible acceleration: clamped
    assert [hold.update(math.nan, 0.0, False) for _ in range(int(1.5 / T))][-1] == pytest.approx(300.0 + max_accel)
    hold.update(2.0, -20.0, True)                             # never below 0 Hz
    assert [hold.update(math.nan, 0.0, False) for _ in range(int(0.5 / T))][-1] == 0.0
    hold.update(520.0, 20.0, True)                            # never above the estimator's range
    held = [hold.update(math.nan, 0.0, False) for _ in range(int(1.0 / T))]
    assert held[-1] == pytest.approx(1.5 * pump.rated_speed_hz)


def test_hold_resumes_the_estimate_on_relock(pump):
    hold = SpeedHold(pump)
    hold.update(200.0, 0.0, True)
    assert hold.update(math.nan, 0.0, False) == 200.0
    assert hold.update(219.7, 0.3, True) == 219.7


# -------------------------------------------------------------------------------------------- parameters
@pytest.mark.parametrize('overrides, named', [
    ({'method': 'kalman'}, 'speed_estimator.method'),
    ({'method': 3.0}, 'speed_estimator.method'),
    ({'fll.bandwidth_min_hz': 20.0}, 'speed_estimator.fll.bandwidth_min_hz'),
    ({'fll.noise_margin': 0.0}, 'speed_estimator.fll.noise_margin'),
    ({'fll.phase_error_max_rad': 1.5}, 'speed_estimator.fll.phase_error_max_rad'),
    ({'fll.bandwith_max_hz': 5.0}, 'speed_estimator.fll.bandwith_max_hz'),
    ({'hold_extrapolation_s': -1.0}, 'speed_estimator.hold_extrapolation_s'),
    ({'k_e': float('nan')}, 'speed_estimator.k_e'),
])
def test_bad_estimator_parameter_is_named(pump, overrides, named):
    with pytest.raises(ProfileError) as info:
        SpeedEstimator(pump, overrides)
    assert f"'{named}'" in str(info.value)


def test_method_defaults_to_fll_and_keeps_the_seed_values(pump):
    p = estimator_parameters(pump)
    assert p['speed_estimator.method'] == 'fll'
    assert (p['speed_estimator.epsilon'], p['speed_estimator.k_e'], p['speed_estimator.theta_rad']) == (2.0, 4.0, 0.0)
    assert SpeedEstimator(pump, {'method': ' Notch '}).method == 'notch'
