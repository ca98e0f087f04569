"""Output sensitivity S0 (amb_balancing.sensitivity, amb_controller.excitation): measured vs analytic, zones."""
import json

import numpy as np
import pytest

from amb_common.profiles import load_profile
from amb_balancing import sensitivity as sens
from amb_balancing import sensitivity_sweep
from amb_controller.excitation import EXCITATION_PARAMETER_DEFAULTS, build_excitation


@pytest.fixture(scope='module')
def thesis():
    return load_profile('thesis_compressor')


@pytest.fixture(scope='module')
def freqs(thesis):
    return sens.sweep_frequencies(thesis, n_points=14, f_min_hz=10.0)


@pytest.mark.parametrize('channel', ['xa', 'xb', 'ya', 'yb'])
def test_in_process_measurement_matches_analytic(thesis, freqs, channel):
    sweep = sens.measure_in_process(thesis, channel, freqs)
    err_db, err_deg = sweep.errors()
    assert err_db < 0.5 and err_deg < 3.0, (channel, err_db, err_deg)
    assert not sweep.notes                          # no touchdown, no saturation
    # the sweep contains the analytic peak frequency, so the measured peak is the analytic one
    assert abs(sweep.measured_peak_db - sens.analytic_peaks(thesis)[channel]['peak_db']) < 0.2


def test_axial_channel_is_measured_and_reported(thesis, freqs):
    sweep = sens.measure_in_process(thesis, 'z', freqs)
    err_db, err_deg = sweep.errors()
    assert err_db < 0.5 and err_deg < 3.0
    peaks = sens.analytic_peaks(thesis)
    assert 'z' in peaks and peaks['z']['zone'] in 'ABCD'


def test_zone_boundaries():
    assert sens.zone(-3.0) == 'A'
    assert sens.zone(9.5) == 'A'
    assert sens.zone(9.5001) == 'B'
    assert sens.zone(12.0) == 'B'
    assert sens.zone(12.01) == 'C'
    assert sens.zone(14.0) == 'C'
    assert sens.zone(14.01) == 'D'


def test_every_radial_channel_of_the_thesis_compressor_is_in_zone_a(thesis):
    for speed in (0.0, thesis.rated_speed_hz):
        peaks = sens.analytic_peaks(thesis, speed)
        for ch in ('xa', 'xb', 'ya', 'yb'):
            assert peaks[ch]['zone'] == 'A', (speed, ch, peaks[ch])
            assert peaks[ch]['peak_db'] <= 9.5


def test_sweep_band_and_amplitude_bound(thesis, freqs):
    assert sens.sweep_limit_hz(thesis) == 2000.0          # 3 x 833 Hz > 2 kHz
    assert freqs.max() == pytest.approx(2000.0)
    amp = sens.safe_amplitude(thesis, 'xa', freqs)
    r = sens.analytic_responses(thesis, freqs)
    assert amp * r['T_worst'][:, 0].max() <= 0.05 * thesis.backup_clearance_m + 1e-12
    assert amp * r['KS_worst'][:, 0].max() <= 0.10 * thesis.current_limit_a + 1e-12


@pytest.mark.parametrize('name', ['thesis_compressor', 'molecular_pump', 'flywheel', 'axial_bearing'])
def test_analytic_s0_matches_the_hand_built_loop(hand_model, name):
    """All five S0_ii against the independent closed form of test/hand_model.py (own plant matrices, own
    ZOH, documented PID), at standstill and at 0.8 x rated speed, where the gyroscopic coupling makes the
    radial S0 speed-dependent. Measured agreement <= 5e-12 (round-off)."""
    profile = load_profile(name)
    f = np.array([5.0, 50.0, 98.0, 400.0, 1500.0, 0.45 * profile.control_rate_hz])
    for speed in (0.0, 0.8 * profile.rated_speed_hz):
        got = sens.analytic_s0(profile, f, speed)
        np.testing.assert_allclose(got[:, :4], hand_model.radial_output_sensitivity(profile, f, speed), rtol=1e-9)
        np.testing.assert_allclose(got[:, 4], hand_model.axial_output_sensitivity(profile, f), rtol=1e-9)


@pytest.mark.parametrize('name', ['thesis_compressor', 'molecular_pump'])
def test_loop_model_s0_matrix_matches_the_hand_built_loop_at_speed(hand_model, name):
    """The whole radial 4×4 S0 of the loop model the analytic S0 comes from, at 0.8 x rated speed: the
    cross-axis (x <-> y) terms carry the gyroscopic coupling and its sign, which the diagonal cannot show
    (reversing the spin mirrors y and leaves S0_ii unchanged). Measured agreement ~1e-12 of max |S0|."""
    from amb_controller.loop_model import LoopModel
    profile = load_profile(name)
    f = np.array([5.0, 50.0, 98.0, 400.0, 1500.0])
    speed = 0.8 * profile.rated_speed_hz
    got = LoopModel(profile, speed).responses(f)['S0']
    expected = hand_model.radial_output_sensitivity_matrix(profile, f, speed)
    assert np.max(np.abs(expected[:, 2:, :2])) > 1e-3 * np.max(np.abs(expected))    # coupled: the test bites
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))


def test_excitation_plugin_parameters(thesis):
    assert build_excitation(thesis, {}) == ([], [])
    assert set(EXCITATION_PARAMETER_DEFAULTS) == {'excitation.channel', 'excitation.amplitude_m',
                                                  'excitation.frequency_hz', 'excitation.start_s',
                                                  'excitation.mode'}
    (plugin,), cmd = build_excitation(thesis, {'excitation.channel': 'yb', 'excitation.amplitude_m': 1e-6,
                                               'excitation.frequency_hz': 125.0, 'excitation.start_s': 0.001},
                                      record=True)
    assert cmd == []
    outs = [plugin.update(np.full(5, 1e-7), 0.0, 0.0) for _ in range(40)]
    start = round(0.001 * thesis.control_rate_hz)
    assert all(np.all(o == 0) for o in outs[:start])
    for k, o in enumerate(outs):
        n = k - start
        expect = 1e-6 * np.sin(2 * np.pi * 125.0 * n / thesis.control_rate_hz) if n >= 0 else 0.0
        assert o[3] == pytest.approx(expect, abs=1e-15) and np.all(np.delete(o, 3) == 0)
    v1, v2 = plugin.recorded()
    np.testing.assert_allclose(v2 - v1, 1e-7)
    for bad in ({'excitation.channel': 'q'}, {'excitation.channel': 'xa', 'excitation.amplitude_m': -1.0},
                {'excitation.channel': 'xa', 'excitation.frequency_hz': 7000.0},
                {'excitation.channel': 'xa', 'excitation.amplitude_m': 1e-4},       # > 0.2 x clearance
                {'excitation.channel': 'xa', 'excitation.bogus': 1}):
        with pytest.raises(ValueError, match='excitation'):
            build_excitation(thesis, bad)


def test_forward_circle_excitation_is_the_self_calibrations_injection(thesis):
    """excitation.mode forward_circle: the plane's x channel A·sin(ωnT), its y channel A·sin(ωnT − π/2) (a
    forward circle, y phasor −j times x), and rigs.forward_injection is the same pair of plug-ins."""
    from amb_balancing.rigs import forward_injection

    params = {'excitation.channel': 'xb', 'excitation.mode': 'forward_circle', 'excitation.amplitude_m': 2e-6,
              'excitation.frequency_hz': [250.0]}
    plugins, cmd = build_excitation(thesis, params)
    assert cmd == [] and [p.channel for p in plugins] == [1, 3]
    same = forward_injection(thesis, 250.0, 1, 2e-6)
    w = 2 * np.pi * 250.0 / thesis.control_rate_hz
    for n in range(60):
        outs = [p.update(np.zeros(5), 0.0, 0.0) for p in plugins]
        ref = [p.update(np.zeros(5), 0.0, 0.0) for p in same]
        total = outs[0] + outs[1]
        assert total[1] == pytest.approx(2e-6 * np.sin(w * n), abs=1e-15)
        assert total[3] == pytest.approx(-2e-6 * np.cos(w * n), abs=1e-15)
        assert total[[0, 2, 4]].tolist() == [0.0, 0.0, 0.0]
        for a, b in zip(outs, ref):
            np.testing.assert_array_equal(a, b)
    for bad in ({**params, 'excitation.channel': 'ya'}, {**params, 'excitation.mode': 'circle'}):
        with pytest.raises(ValueError, match='excitation'):
            build_excitation(thesis, bad)


def test_sweep_cli_in_process(tmp_path, capsys):
    out = tmp_path / 's.json'
    code = sensitivity_sweep.main(['--profile', 'thesis_compressor', '--channels', 'xb,z', '--in-process',
                                   '--points', '6', '--json', str(out), '--plots', str(tmp_path)])
    assert code == 0
    data = json.loads(out.read_text())
    assert [c['channel'] for c in data['channels']] == ['xb', 'z']
    assert data['channels'][0]['measured_zone'] == 'A'
    assert (tmp_path / 'sensitivity_thesis_compressor_xb.png').exists()
    assert 'zone' in capsys.readouterr().out
