"""CRC and ZORC (thesis ch. 3): filter identities, the 250 Hz experiment, 200 Hz (fractional N/2), a ramp."""
import functools
import math

import numpy as np
import pytest
import scipy.signal

from amb_plant.profiles import load_profile
from amb_controller import compare_suppression as cs
from amb_controller.plugins import StabilityBoundError, build_plugins
from amb_controller.repetitive import (AngleDelayLine, AngleUnwrapper, ConventionalRepetitive,
                                       ZeroPhaseOddRepetitive)
from amb_controller.suppression_analysis import FilterSpec, rc_filter

FS = 12500.0
MASK = [True, True, True, True, False]


@functools.lru_cache(maxsize=None)
def profile():
    return load_profile('thesis_compressor')


@functools.lru_cache(maxsize=None)
def scenario_250():
    return cs.load_scenario()


@functools.lru_cache(maxsize=None)
def results(speed_hz=250.0, methods=('pid', 'crc', 'zorc')):
    sc = scenario_250() if speed_hz == 250.0 else scenario_250().with_speed(speed_hz)
    return cs.compare(profile(), sc, list(methods))


def _plugin_response(plugin, speed_hz, n, x):
    """Feed the plug-in an error sequence at constant speed; return the corrections."""
    out = np.zeros(n)
    for k in range(n):
        angle = (2 * math.pi * speed_hz * k / FS) % (2 * math.pi)
        e = np.zeros(5)
        e[1] = x[k]
        out[k] = plugin.update(e, angle, speed_hz)[1]
    return out


@pytest.mark.parametrize('speed_hz', [250.0, 200.0])
@pytest.mark.parametrize('method', ['zorc', 'crc'])
def test_plugin_is_the_analysed_filter(method, speed_hz):
    """Time-domain plug-in == R(z) of the analysis: c = R/(1 − R)·e (e' = e + c) at constant speed."""
    gain = 0.3
    plugin = (ZeroPhaseOddRepetitive(FS, gain, MASK) if method == 'zorc'
              else ConventionalRepetitive(FS, gain, MASK))
    num, den = rc_filter(FilterSpec(method, gain, speed_hz, FS))
    rng = np.random.default_rng(1)
    n = 600
    x = rng.standard_normal(n)
    # the plug-in starts once a full delay of history exists (zero history before): feed zeros until then
    start = int(FS / speed_hz) + 8
    x[:start] = 0.0
    got = _plugin_response(plugin, speed_hz, n, x)
    expected = scipy.signal.lfilter(num, den - num, x)
    assert np.abs(expected[start:]).max() > 0.1
    np.testing.assert_allclose(got[start:], expected[start:], atol=1e-9 * np.abs(expected).max())


def test_angle_delay_line_interpolates_a_smooth_signal_by_angle():
    line = AngleDelayLine(1, 400, 6)
    speed = 200.0
    for k in range(300):
        theta = 2 * math.pi * speed * k / FS
        line.push(theta, np.array([math.sin(7 * theta)]))
    theta_now = 2 * math.pi * speed * 300 / FS
    got = line.read(theta_now - math.pi, (0,), newest_allowed=299)[0, 0]
    assert got == pytest.approx(math.sin(7 * (theta_now - math.pi)), abs=2e-3)


def test_unwrapper_follows_the_encoder_angle():
    u = AngleUnwrapper()
    angles = np.arange(0, 50, 0.3)
    got = [u(a % (2 * math.pi)) for a in angles]
    np.testing.assert_allclose(got, angles, atol=1e-12)


def test_pid_scenario_is_calibrated_to_fig_3_10a():
    pid = results()['pid']['amplitude_db']
    for ours, thesis in zip(pid, cs.THESIS_FIG_3_10['pid']):
        assert abs(ours - thesis) <= 2.0


def test_zorc_attenuates_every_odd_harmonic_by_40_db():
    att = results()['zorc']['attenuation_db']
    assert min(att) >= 40.0, att


def test_crc_falls_with_order_and_zorc_beats_it():
    crc = results()['crc']['attenuation_db']
    zorc = results()['zorc']['attenuation_db']
    assert all(a > b for a, b in zip(crc, crc[1:])), crc
    assert crc[0] > 0.0
    for k in (1, 2, 3):
        assert zorc[k] > crc[k]


def test_zorc_cuts_peak_current_and_coil_loss():
    zorc = results()['zorc']
    assert zorc['peak_reduction'] >= 0.70
    assert zorc['loss_reduction'] >= 0.59
    assert zorc['finite'] and zorc['convergence_s'] is not None


def test_zorc_at_200_hz_fractional_half_period():
    assert (FS / 200.0 / 2) % 1 != 0          # N/2 = 31.25 samples
    att = results(200.0, ('pid', 'zorc'))['zorc']['attenuation_db']
    assert min(att) >= 35.0, att


@pytest.mark.slow
def test_zorc_follows_a_speed_ramp_200_to_300_hz():
    sc = cs.load_scenario(cs.os.path.join(cs.config_directory(), 'ramp_200_300hz.yaml'))
    tracks = {}
    for method in ('pid', 'zorc'):
        rec = cs.simulate(profile(), sc, cs.method_parameters(sc, method))
        assert np.all(np.isfinite(rec.currents_a))
        assert np.max(np.abs(rec.currents_a[:, :4])) < profile().current_limit_a
        assert np.max(np.abs(rec.true_displacement_m[:, :4])) < profile().backup_clearance_m
        t = rec.step * profile().control_period_s
        tracks[method] = cs.harmonic_track(t, rec.unwrapped_angle_rad, rec.currents_a[:, 1], 1,
                                           window_s=0.1, step_s=0.25, start_s=0.5)
        assert rec.speed_hz[-1] == pytest.approx(300.0, abs=0.01)
    gap = tracks['pid'][1] - tracks['zorc'][1]
    assert gap.min() >= 30.0, gap


def test_gain_outside_the_bound_is_refused_with_the_bound():
    with pytest.raises(StabilityBoundError) as info:
        build_plugins(profile(), {'suppression.method': 'zorc', 'suppression.zorc.gain': 2.0})
    err = info.value
    assert 0.3 < err.bound < 2.0
    assert 'suppression.zorc.gain' in str(err) and f'{err.bound:.4g}' in str(err)
    with pytest.raises(StabilityBoundError) as info:
        build_plugins(profile(), {'suppression.method': 'crc', 'suppression.crc.gain': 1.0})
    assert 0.0 < info.value.bound < 1.0


def test_bad_parameters_name_the_parameter():
    p = profile()
    for params, name in [({'suppression.method': 'rc'}, 'suppression.method'),
                         ({'suppression.method': 'zorc', 'suppression.zorc.gain': -1.0}, 'suppression.zorc.gain'),
                         ({'suppression.method': 'zorc', 'suppression.channels': 'xa,q'}, 'suppression.channels'),
                         ({'suppression.method': 'zorc', 'suppression.zorc.q_a': 0.4}, 'suppression.zorc.q_a'),
                         ({'suppression.method': 'zorc', 'suppression.zorc.interp_taps': 5},
                          'suppression.zorc.interp_taps'),
                         ({'suppression.method': 'zorc', 'suppression.zorc.gian': 0.3}, 'suppression.zorc.gian')]:
        with pytest.raises(ValueError, match=name.replace('.', r'\.')):
            build_plugins(p, params)


def test_speed_band_is_checked_and_enforced():
    """The plug-in acts only in [min, max] speed and both ends are stability-checked: at 100 Hz ε = 0.3
    is unstable on this rig (a closed-loop eigenvalue at |z| ≈ 1.002; Re S0 < 0 below ~86 Hz), so a band
    reaching down to 100 Hz is refused."""
    with pytest.raises(StabilityBoundError) as info:
        build_plugins(profile(), {'suppression.method': 'zorc', 'suppression.min_speed_hz': 100.0})
    assert '100 Hz' in str(info.value) and info.value.bound < 0.3
    (plugin,), _ = build_plugins(profile(), {'suppression.method': 'zorc'})
    assert plugin.min_speed_hz == pytest.approx(225.0) and plugin.max_speed_hz == pytest.approx(275.0)
    for k in range(200):
        out = plugin.update(np.full(5, 1e-5), (0.1 * k) % (2 * math.pi), 150.0)
        assert not out.any()
