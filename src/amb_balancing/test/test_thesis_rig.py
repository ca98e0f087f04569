"""thesis_rig and calibrate_rig: the calibration model is the simulated rig's loop, the fit reaches its
declared measurements, a target it cannot reach is refused by name, and every method still works."""
import json

import numpy as np
import pytest

from amb_balancing import calibrate_rig
from amb_balancing import compare_suppression as cs
from amb_balancing import rig_calibration as rc
from amb_balancing import sensitivity as sens
from amb_balancing.thesis_chain import thesis_db
from amb_common.profiles import load_profile


@pytest.fixture(scope='module')
def rig():
    return load_profile('thesis_rig')


def test_true_s0_is_the_loop_models_on_the_ideal_rig():
    p = load_profile('thesis_compressor')
    f = np.geomspace(10.0, 2000.0, 40)
    np.testing.assert_allclose(rc.true_s0(p, {}, f), sens.analytic_s0(p, f), rtol=1e-12)


def test_true_s0_is_what_the_simulated_rig_measures(rig):
    """The in-process stepped-sine sweep on thesis_rig (noise, filter, eddy lag, mode, nonlinear force,
    calibrated k_i) against the calibration's S0 model, around the xb peak."""
    peak_hz = rc.true_s0_peaks(rig, None)['xb'][1]
    freqs = np.array([0.7 * peak_hz, peak_hz, 1.5 * peak_hz])
    measured = sens.measure_in_process(rig, 'xb', freqs).measured
    model = rc.true_s0(rig, None, freqs)[:, 1]
    np.testing.assert_allclose(20 * np.log10(np.abs(measured)), 20 * np.log10(np.abs(model)), atol=0.3)


def test_the_shipped_calibration_meets_the_thesis_s0_peaks(rig):
    peaks = rc.true_s0_peaks(rig, None)
    for ch, target in rc.THESIS_S0_PEAKS_DB.items():
        assert peaks[ch][0] == pytest.approx(target, abs=0.1), ch
    # and the nominal profile the controller holds is untouched: Table 2.2's k_i
    assert rig.current_stiffness_n_per_a == 67.0


def test_calibrate_rig_refuses_a_target_it_cannot_reach(capsys):
    assert calibrate_rig.main(['--free', 'bias_current', '--s0-target', 'xa=30']) == 2
    err = capsys.readouterr().err
    assert "s0_peak.xa" in err and 'cannot be reached' in err and len(err.strip().splitlines()) == 1
    assert calibrate_rig.main(['--free', 'bogus']) == 2
    assert "--free" in capsys.readouterr().err


def test_calibrate_rig_fits_measured_s0_curves_of_a_sweep_json(tmp_path, capsys):
    """A user's own rig: peaks read from a sensitivity_sweep --json, fitted, residuals printed (dry run)."""
    sweep = {'channels': [{'channel': ch, 'measured_peak_db': v}
                          for ch, v in {'xa': 9.0, 'xb': 9.5, 'ya': 10.0, 'yb': 10.5, 'z': 12.0}.items()]}
    path = tmp_path / 'sweep.json'
    path.write_text(json.dumps(sweep))
    out = tmp_path / 'fit.json'
    assert calibrate_rig.main(['--free', 'command_delay', '--s0-json', str(path), '--json', str(out)]) == 0
    doc = json.loads(out.read_text())
    fit = doc['measurements']['s0_peak']
    assert all(abs(fit[ch]['residual_db']) < 0.01 for ch in fit)
    # each value with its 1σ and range, and the correlation matrix
    parameters = doc['s0_fit']['parameters']
    assert set(parameters) == {f'command_delay.{ch}' for ch in ('xa', 'xb', 'ya', 'yb', 'z')}
    assert all(0.0 < p['sigma'] < 1e-5 and p['range'] == [0.0, 1e-3] for p in parameters.values())
    corr = np.array(doc['s0_fit']['correlation'])
    np.testing.assert_allclose(np.diag(corr), 1.0)
    assert 'rms residual' in capsys.readouterr().out


def test_every_method_still_works_on_thesis_rig(rig):
    """PID levitates, CRC and ZORC stay stable with their gains and attenuate, on the calibrated rig."""
    scenario = cs.load_scenario(cs.profile_scenario('thesis_rig'))
    results = cs.compare(rig, scenario, ['pid', 'crc', 'zorc'])
    for method, r in results.items():
        assert r['finite'] and r['max_abs_current_a'] < rig.current_limit_a, method
        assert max(r['orbit_a_m'], r['orbit_b_m']) < rig.backup_clearance_m, method
    # calibrated (Fig 3.10a, on the thesis' scale 20·log10(2·A); amplitude_db is re 1 A amplitude)
    assert thesis_db(10.0 ** (results['pid']['amplitude_db'][0] / 20.0)) == pytest.approx(2.8, abs=0.5)
    assert all(a > 1.0 for a in results['crc']['attenuation_db'][:2])
    assert all(a > 20.0 for a in results['zorc']['attenuation_db'])


def test_true_loop_is_the_nominal_loop_on_the_ideal_rig():
    from amb_controller.loop_model import FilterSpec, LoopModel
    p = load_profile('thesis_compressor')
    spec = FilterSpec('zorc', 0.3, 250.0, p.control_rate_hz, 0)
    assert rc.true_loop(p, {}, 250.0).spectral_radius(spec) == pytest.approx(
        LoopModel(p, 250.0).spectral_radius(spec), rel=1e-12)


def test_crc_and_zorc_gains_keep_their_stated_margin_on_the_rig(rig):
    """The thesis_rig scenario's gains are at most half the nominal model's exact bound (the controller's
    own check), and that margin covers the calibrated rig: its exact bound is above the gain."""
    scenario = cs.load_scenario(cs.profile_scenario('thesis_rig'))
    gains = {m: scenario.compare.methods[m][f'suppression.{m}.gain'] for m in ('crc', 'zorc')}
    bounds = rc.stability_bounds(rig, None, 250.0, gains)
    for method, b in bounds.items():
        assert b['gain'] <= 0.5 * b['nominal_bound'] + 1e-9, method
        assert b['rig_bound'] > b['gain'] and b['rig_spectral_radius'] < 1.0, method
    # the design margin is needed: a ZORC gain within the nominal model's bound is not stable on the rig (its latency)
    nominal_ok = 0.9 * bounds['zorc']['nominal_bound']
    assert rc.stability_bounds(rig, None, 250.0, {'zorc': nominal_ok})['zorc']['rig_spectral_radius'] > 1.0


def test_the_delay_register_is_the_delay_response():
    """The command delay as a register of past commands (true_loop's state space) has the frequency response
    z^−d·((1 − α) + α·z⁻¹) (S0Model's factor) on a first-order plant, at integer and fractional delays."""
    a, b = np.array([[0.9]]), np.array([[0.5]])
    for d, alpha in ((0, 0.0), (0, 0.3), (2, 0.7), (4, 0.05)):
        big_a, big_b, extra = rc.delayed_inputs(a, b, [(d, alpha)])
        c = np.zeros((1, 1 + extra))
        c[0, 0] = 1.0
        for f in (0.01, 0.13, 0.37):
            z = np.exp(2j * np.pi * f)
            state_space = (c @ np.linalg.solve(z * np.eye(big_a.shape[0]) - big_a, big_b))[0, 0]
            plain = 0.5 / (z - 0.9)
            assert state_space == pytest.approx(plain * rc.delay_response(z, d, alpha), rel=1e-12)


def test_the_fit_recovers_known_latencies_with_its_stated_sigma(rig):
    """Peaks made by the forward model at known per-channel latencies: the least squares finds them, and its 1σ
    (from the Jacobian and the 0.1 dB print resolution) is the size by which a small change of one peak moves it
    (linearised: a change of Δ moves it by σ·Δ/σ_meas when the parameters are uncorrelated)."""
    from amb_plant.truth import plant_parameters_of
    base = plant_parameters_of(rig, {'truth_file': ''})
    free = rc.declared_parameters(rig, ['command_delay.xa', 'command_delay.yb'])
    truth = np.array([180e-6, 330e-6])
    peaks = rc.S0Model(rig, rc.parameters_with(base, free, truth)).peaks()
    fit = rc.fit_s0_peaks(rig, {'xa': peaks['xa'][0], 'yb': peaks['yb'][0]}, free, base)
    np.testing.assert_allclose(fit.values, truth, atol=1e-8)
    assert abs(fit.correlation[0, 1]) < 0.3
    bumped = rc.fit_s0_peaks(rig, {'xa': peaks['xa'][0] + 0.02, 'yb': peaks['yb'][0]}, free, base)
    shift = abs(bumped.values[0] - fit.values[0])
    assert shift == pytest.approx(fit.sigma[0] * 0.02 / rc.S0_RESOLUTION_DB, rel=0.05)


def test_what_the_declared_data_cannot_identify_is_refused(capsys):
    cases = [
        (['--free', 'command_delay,sensor_gain'], 'cannot be identified from 5 measurements'),
        (['--free', 'truth.mass_kg'], "'truth.mass_kg' has no declared range"),
        (['--free', 'truth.sensor_offset_m[0]', '--range', 'truth.sensor_offset_m[0]=-1e-5:1e-5'],
         'truth.sensor_offset_m[0] cannot be identified: the declared measurements do not depend on it'),
        (['--free', 'command_delay', '--range', 'bias_current.xa=1:2'], "'bias_current.xa' is not a declared free"),
    ]
    for argv, message in cases:
        assert calibrate_rig.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err


def test_a_validation_row_whose_measurement_file_is_missing_is_refused(tmp_path, capsys):
    assert calibrate_rig.main(['--validate', '--measurements', str(tmp_path / 'none.yaml')]) == 2
    err = capsys.readouterr().err
    assert 'no such measurement file' in err and len(err.strip().splitlines()) == 1
