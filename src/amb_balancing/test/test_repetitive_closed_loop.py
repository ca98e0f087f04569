"""CRC and ZORC in the closed loop (thesis ch. 3): the 250 Hz experiment, 200 Hz (fractional N/2), a ramp."""
import functools

import numpy as np
import pytest

from amb_common.angle_sensing import with_angle_sensor
from amb_common.profiles import load_profile
from amb_balancing import compare_suppression as cs

FS = 12500.0
MASK = [True, True, True, True, False]


@functools.lru_cache(maxsize=None)
def scenario_250():
    return cs.load_scenario()


@functools.lru_cache(maxsize=None)
def results(speed_hz=250.0, methods=('pid', 'crc', 'zorc')):
    sc = scenario_250() if speed_hz == 250.0 else scenario_250().with_speed(speed_hz)
    return cs.compare(profile(), sc, list(methods))


@functools.lru_cache(maxsize=None)
def profile():
    """thesis_compressor with the ideal angle sensor: these floors are the ADCs' and the algorithm's, against an exact
    angle.  With the profile's 1024-count encoder (quantisation uniform on one count) the ZORC floor at 250 Hz is
    97.1 / 72.2 / 67.2 / 68.5 dB, on ideal ADCs -101.6 / -93.2 / -90.0 / -88.6 dB, at 200 Hz 97.7 / 80.4 / 65.2 /
    58.1 dB, along the ramp 80.8 dB at least (notes of the angle task)."""
    return with_angle_sensor(load_profile('thesis_compressor'))


def ideal(p):
    """The same rig with ideal ADCs (1 pm and 10 nA counts over 32 bits): what is left is the algorithm's."""
    return p.replace(displacement_counts_per_m=1e12, current_counts_per_a=1e8, adc_bits=32)


@functools.lru_cache(maxsize=None)
def ideal_results():
    return cs.compare(ideal(profile()), scenario_250(), ['pid', 'crc', 'zorc'])








def test_pid_scenario_is_calibrated_to_fig_3_10a():
    pid = results()['pid']['amplitude_db']
    for ours, thesis in zip(pid, cs.THESIS_FIG_3_10['pid']):
        assert abs(ours - thesis) <= 2.0


def test_pid_and_crc_harmonic_currents_match_the_hand_built_loop(hand_model):
    """i_xB at 1x/3x/5x/7x on the ideal-ADC rig against the independent closed form (test/hand_model.py: own
    plant, PID, runout whirl directions, and the CRC's R(z) written from eq 3.3-3.5), PID and CRC alike.
    Measured agreement <= 1e-7 relative (the 10 nA current count); bound 1e-5."""
    p = ideal(profile())
    sc = scenario_250()
    d = sc.disturbances(p)
    crc = cs.method_parameters(sc, 'crc')
    crc_r = functools.partial(hand_model.crc_response, gain=crc['suppression.crc.gain'], speed_hz=250.0,
                              control_rate_hz=p.control_rate_hz, cutoff_hz=crc['suppression.crc.cutoff_hz'])
    for method, plugin in (('pid', None), ('crc', crc_r)):
        measured = np.array([complex(*ph) for ph in ideal_results()[method]['phasor_a']])
        expected = np.array([hand_model.harmonic_current(p, 250.0, d.masses, d.runout, k, 1, plugin)
                             for k in sc.compare.harmonics])
        np.testing.assert_allclose(measured, expected, rtol=1e-5, err_msg=method)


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
    # measured 85.4 to 107.3 dB along the ramp; guard 3 dB below the smallest
    assert gap.min() >= 82.4, gap


def test_zorc_takes_every_odd_harmonic_down_to_the_adc_floor():
    """The residual is the 16-bit ADCs' quantisation (no sensor noise), a deterministic floor -- but which
    quantisation pattern the loop settles into depends on the last bit of the delay line's interpolation, so the
    floor moves with the summation order: measured 109.4 / 97.2 / 84.8 / 90.1 dB (numpy/OpenBLAS gemv, whose
    order depends on the CPU), 108.6 / 93.0 / 80.8 / 82.5 dB (the kernel's j = 0, 1, ... order, now used),
    112.6 / 90.3 / 79.4 / 80.2 dB (reversed order).  Each guard is 3 dB below the lowest of the three; the
    algorithm's own floor is the ideal-ADC test below (> 150 dB)."""
    att = results()['zorc']['attenuation_db']
    for got, guard in zip(att, (105.6, 87.3, 76.4, 77.2)):
        assert got >= guard, att


def test_zorc_on_the_ideal_plant_leaves_less_than_the_current_count():
    """With ideal ADCs the odd-harmonic internal model removes 1x..7x completely: measured residuals
    -168.5 to -166.8 dB (below the 10 nA = -160 dB count), attenuation 171.3 / 155.8 / 151.7 / 152.1 dB;
    guards 3 dB below each. An internal model off by one sample (z^-(N/2 +- 1)) leaves tens of dB."""
    zorc = ideal_results()['zorc']
    assert max(zorc['amplitude_db']) <= -160.0, zorc['amplitude_db']
    for got, guard in zip(zorc['attenuation_db'], (168.3, 152.8, 148.7, 149.1)):
        assert got >= guard, zorc['attenuation_db']


def test_crc_falls_with_order_and_zorc_beats_it():
    """CRC (ε = 0.2, Q inside the loop) is a linear filter: measured 14.16 / 4.92 / 2.80 / 2.29 dB, held to
    ±0.3 dB (the quantisation moves them by <= 0.12 dB from the ideal-plant values the hand-built loop
    gives); it falls with the order while ZORC does not."""
    crc = results()['crc']['attenuation_db']
    zorc = results()['zorc']['attenuation_db']
    assert all(a > b for a, b in zip(crc, crc[1:])), crc
    np.testing.assert_allclose(crc, [14.16, 4.92, 2.80, 2.29], atol=0.3)
    for k in (1, 2, 3):
        assert zorc[k] > crc[k]


def test_zorc_cuts_peak_current_and_coil_loss():
    """Measured: AC peak of i_xB -99.18 %, coil-loss proxy -99.9995 %, 5 % convergence in 19.9 ms;
    guards: 99 %, 99.99 %, 25 ms."""
    zorc = results()['zorc']
    assert zorc['peak_reduction'] >= 0.99
    assert zorc['loss_reduction'] >= 0.9999
    assert zorc['finite'] and zorc['convergence_s'] is not None and zorc['convergence_s'] <= 0.025


def test_zorc_at_200_hz_fractional_half_period():
    """N/2 = 31.25 samples: the delay is Lagrange-interpolated (6 taps), whose error grows with the order.  At
    the ADC floor the level moves with the interpolation's summation order (see the test above): measured
    103.9 / 81.4 / 69.5 / 57.1 dB (numpy/OpenBLAS), 98.8 / 85.8 / 72.0 / 56.7 dB (the kernel's order, now used),
    92.4 / 78.4 / 71.7 / 57.0 dB (reversed); guards 3 dB below the lowest of the three."""
    assert (FS / 200.0 / 2) % 1 != 0          # N/2 = 31.25 samples
    att = results(200.0, ('pid', 'zorc'))['zorc']['attenuation_db']
    for got, guard in zip(att, (89.4, 75.4, 66.5, 53.7)):
        assert got >= guard, att
