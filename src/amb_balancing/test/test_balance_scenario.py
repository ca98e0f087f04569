"""Whole-procedure tests of field balancing on the simulated rig (in-process, thesis chapter 4, Table 4.2)."""
import json
import math

import numpy as np
import pytest

from amb_balancing import balancing as bal
from amb_balancing import balance_scenario as bs
from amb_balancing import procedure, rigs
from amb_common.profiles import load_profile
from amb_common.disturbances import RunoutHarmonic, UnbalanceMass

PROFILE = load_profile('thesis_compressor')
R = PROFILE.correction_radius_m
MODES_HZ = [f for f, _ in bal.rigid_body_modes(PROFILE)]
SWEEP_HZ = (20.0, 40.0, 150.0, 200.0, 250.0, 300.0)
ABOVE = 1.25 * max(MODES_HZ)


def _runout(rng, one_x_um, harmonics_um=3.0):
    out = []
    for plane in 'AB':
        out.append(RunoutHarmonic(plane, 1, one_x_um * 1e-6, float(rng.uniform(-np.pi, np.pi))))
        for k, f in ((3, 1.0), (5, 0.6), (7, 0.3)):
            out.append(RunoutHarmonic(plane, k, f * harmonics_um * 1e-6, float(rng.uniform(-np.pi, np.pi))))
    return out


def _check_ident(err, mag=0.02, deg=2.0):
    for p in 'AB':
        assert abs(err[p]['mag_err']) <= mag, err
        assert abs(err[p]['deg_err']) <= deg, err


def _balance_and_sweep(masses, runout, method='zorc', compensation='slow_roll', seed=0, sweep=SWEEP_HZ):
    truth = bal.Unbalance.from_masses(masses)
    rig = rigs.InProcessRig(PROFILE, masses, runout, seed=seed)
    res = procedure.balance_without_trial_weights(rig, PROFILE, 250.0, method, compensation)
    before = procedure.speed_sweep(rig, sweep)
    for plane, m, a in res.correction.masses:
        rig.attach(plane, m, a)
    after = procedure.speed_sweep(rig, sweep)
    return truth, res, procedure.sweep_reduction(before, after), before, after


@pytest.fixture(scope='module')
def thesis_case():
    masses = [UnbalanceMass('A', 596e-6, math.radians(-140), R), UnbalanceMass('B', 559e-6, math.radians(-125), R)]
    runout = _runout(np.random.default_rng(42), 0.5)
    return masses, runout, _balance_and_sweep(masses, runout)


def test_thesis_table_4_2_zorc_identification_with_runout(thesis_case):
    masses, runout, (truth, res, red, before, after) = thesis_case
    # ZORC zero-current control also removes the odd runout harmonics from the current (§4.3.1)
    h = res.capture.harmonic_current_amplitude()
    assert h[1] < 1e-3 and h[3] < 2e-3 and h[5] < 2e-3
    err_raw = bal.compare(res.identified_raw, truth)
    err = bal.compare(res.identified, truth)
    print('ZORC, no runout compensation:', err_raw)
    print('ZORC, slow-roll compensation:', err)
    _check_ident(err)
    # the uncompensated (thesis eq 4.38) result is visibly biased by 0.5 µm of 1× runout
    assert max(err_raw[p]['vec_err'] for p in 'AB') > 2 * max(err[p]['vec_err'] for p in 'AB')


def test_thesis_case_notch_reported_beside_zorc(thesis_case):
    masses, runout, (truth, res_zorc, *_rest) = thesis_case
    rig = rigs.InProcessRig(PROFILE, masses, runout)
    res = procedure.balance_without_trial_weights(rig, PROFILE, 250.0, 'notch', 'slow_roll')
    h = res.capture.harmonic_current_amplitude()
    assert h[1] < 1e-3
    assert h[3] > 10 * res_zorc.capture.harmonic_current_amplitude()[3]   # the notch leaves the 3× current
    err = bal.compare(res.identified, truth)
    print('notch:', bal.compare(res.identified_raw, truth), err)
    _check_ident(err)


def test_thesis_case_two_speed_runout_compensation():
    masses = [UnbalanceMass('A', 596e-6, math.radians(-140), R), UnbalanceMass('B', 559e-6, math.radians(-125), R)]
    runout = _runout(np.random.default_rng(43), 2.0)
    rig = rigs.InProcessRig(PROFILE, masses, runout)
    res = procedure.balance_without_trial_weights(rig, PROFILE, 250.0, 'zorc', 'two_speed', second_speed_hz=40.0)
    truth = bal.Unbalance.from_masses(masses)
    err_raw, err = bal.compare(res.identified_raw, truth), bal.compare(res.identified, truth)
    print('two-speed zero-current, 2 µm runout:', err_raw, err)
    _check_ident(err)
    assert max(abs(err_raw[p]['mag_err']) for p in 'AB') > 0.05


def test_thesis_case_correction_residual_and_sweep(thesis_case):
    masses, runout, (truth, res, red, before, after) = thesis_case
    resid = bal.residual_unbalance(truth, res.correction)
    rounded = bal.residual_unbalance(truth, res.rounded)
    print('residual exact', resid['ratio'], 'rounded (split, 36 holes, 10 mg)', rounded['ratio'])
    for r in red:
        print(r)
    assert max(resid['ratio'].values()) <= 0.05
    checked = [r for r in red if r['speed_hz'] > ABOVE]
    assert len(checked) >= 3
    for r in checked:
        assert r['current_fall'] >= 0.85, r
        assert r['disp_fall'] >= 0.70, r


def test_influence_coefficients_match_zero_current_correction(thesis_case):
    masses, _, (truth, res, *_rest) = thesis_case
    rig = rigs.InProcessRig(PROFILE, masses, [])
    ta, tb = bal.TrialMass('A', 500e-6, 0.0), bal.TrialMass('B', 500e-6, math.radians(90))
    ic = procedure.balance_influence(rig, PROFILE, 250.0, ta, tb)
    c_ic, c_zc = ic.correction.plane_kgm(), res.correction.plane_kgm()
    for j in range(2):
        assert abs(c_ic[j] - c_zc[j]) / abs(c_zc[j]) <= 0.05
    assert max(bal.residual_unbalance(truth, ic.correction)['ratio'].values()) <= 0.05


def _two_speed_case(seed, control, runout_model='loop'):
    masses = [UnbalanceMass('A', 596e-6, math.radians(-140), R), UnbalanceMass('B', 559e-6, math.radians(-125), R)]
    runout = _runout(np.random.default_rng(seed), 5.0, harmonics_um=0.0)
    truth = bal.Unbalance.from_masses(masses)
    ta, tb = bal.TrialMass('A', 500e-6, 0.0), bal.TrialMass('B', 500e-6, math.radians(90))
    one = procedure.balance_influence(rigs.InProcessRig(PROFILE, masses, runout), PROFILE, 250.0, ta, tb,
                                      control=control)
    two = procedure.balance_influence(rigs.InProcessRig(PROFILE, masses, runout), PROFILE, 250.0, ta, tb,
                                      two_speed=True, second_speed_hz=40.0, control=control,
                                      runout_model=runout_model)
    r1 = bal.residual_unbalance(truth, one.correction)['ratio']
    r2 = bal.residual_unbalance(truth, two.correction)['ratio']
    fwd = np.array([h.amplitude_m * np.exp(1j * h.phase_rad) for h in runout if h.order == 1])
    print(seed, control, runout_model, 'one-speed residual', r1, 'two-speed residual', r2, two.controls)
    return r1, r2, two, fwd


@pytest.mark.parametrize('seed', [7, 1, 3])
def test_two_speed_influence_removes_a_large_runout(seed):
    """§4.1.2 under zero-current control: 5 µm of 1× runout biases the one-speed result, two speeds remove it.

    (The earlier xfail: the 40 Hz captures ran under PID — ``second_control`` None meant PID — where the
    sensor shows (T − I)·R, not the −R of the 250 Hz zero-current captures, so the difference kept the
    runout.  The 40 Hz captures now run under the notch and the runout is solved with each capture's map.)
    """
    r1, r2, two, fwd = _two_speed_case(seed, 'zorc')
    assert two.controls == {250.0: 'zorc', 40.0: 'notch'}
    assert min(r1.values()) > 0.3          # the one-speed correction is badly biased by 5 µm runout
    assert max(r2.values()) <= 0.05
    assert np.allclose(two.runout_estimate, fwd, atol=0.05 * abs(fwd).max())


def test_two_speed_influence_under_pid_needs_the_loop_runout_model():
    """Under PID the runout's appearance (T(Ω) − I)·R is speed dependent: the thesis' plain difference keeps
    most of the runout bias; solving for R with the loop model's T − I removes it."""
    r1, r2_diff, _, _ = _two_speed_case(7, 'pid', 'difference')
    _, r2, two, fwd = _two_speed_case(7, 'pid', 'loop')
    assert min(r1.values()) > 0.3
    assert min(r2_diff.values()) > 0.3
    assert max(r2.values()) <= 0.05
    assert np.allclose(two.runout_estimate, fwd, atol=0.05 * abs(fwd).max())


@pytest.mark.parametrize('seed', [101, 202])
def test_seeded_random_unbalance(seed):
    rng = np.random.default_rng(seed)
    masses = [UnbalanceMass(p, float(rng.uniform(150e-6, 1200e-6)), float(rng.uniform(-np.pi, np.pi)), R)
              for p in 'AB']
    runout = _runout(rng, float(rng.uniform(0.2, 0.5)))
    truth, res, red, *_ = _balance_and_sweep(masses, runout, seed=seed, sweep=(150.0, 300.0))
    err = bal.compare(res.identified, truth)
    print(seed, [(m.mass_kg * 1e6, math.degrees(m.angle_rad)) for m in masses], err, red)
    _check_ident(err)
    assert max(bal.residual_unbalance(truth, res.correction)['ratio'].values()) <= 0.05
    for r in red:
        assert r['current_fall'] >= 0.85 and r['disp_fall'] >= 0.70, r


def test_refusals_in_the_procedure():
    masses = [UnbalanceMass('A', 596e-6, 0.0, R)]
    rig = rigs.InProcessRig(PROFILE, masses, [])
    with pytest.raises(bal.BalancingRefused, match='resonance'):
        procedure.balance_without_trial_weights(rig, PROFILE, MODES_HZ[0], 'zorc')
    assert rig.capture(250.0, 'pid', 10, min_revolutions=10, settle_s=0.05).revolutions >= 10   # enough: accepted
    with pytest.raises(bal.BalancingRefused, match='too few revolutions: 5 whole revolutions'):
        rig.capture(250.0, 'pid', 5, min_revolutions=10, settle_s=0.05)
    with pytest.raises(bal.BalancingRefused, match='too few revolutions: 3 whole revolutions'):
        bal.capture_from_record(_short_record(), min_revolutions=10)
    heavy = rigs.InProcessRig(PROFILE, [UnbalanceMass('A', 0.05, 0.0, R)], [])   # 50 g: the rotor rubs
    with pytest.raises(bal.BalancingRefused, match='touched'):
        heavy.capture(250.0, 'pid', 10, settle_s=0.05)


def _short_record():
    from amb_balancing.closed_loop import run_closed_loop
    from amb_controller.core import ControllerCore
    from amb_common.disturbances import Disturbances, SpeedSchedule
    from amb_plant.simulator import PlantSimulator
    plant = PlantSimulator(PROFILE, Disturbances(speed=SpeedSchedule.constant(250.0)), initial_state='centred')
    return run_closed_loop(plant, ControllerCore(PROFILE), 200)   # 4 revolutions


def test_cli_json(tmp_path):
    out = tmp_path / 'out.json'
    rc = bs.main(['--method', 'zorc', '--sweep', '250', '--json', str(out), '--seed', '3'])
    assert rc == 0
    data = json.loads(out.read_text())
    assert set(data['identified']) == {'A', 'B'} and 'sweep' in data
    assert bs.main(['--method', 'zorc', '--speed-hz', str(MODES_HZ[0]), '--sweep', '']) == 2


def test_calibration_option_is_checked_and_reported(tmp_path, capsys):
    rig = rigs.InProcessRig(PROFILE, [UnbalanceMass('A', 596e-6, 0.0, R)], [])
    with pytest.raises(ValueError, match="'bogus'"):
        procedure.balance_without_trial_weights(rig, PROFILE, 250.0, 'zorc', calibration='bogus')
    assert rig.captures == []          # refused before any capture
    assert bs.main(['--method', 'influence', '--calibration', 'response', '--sweep', '']) == 2
    assert 'applies to --method zorc or notch' in capsys.readouterr().err
    assert bs.main(['--graph', '--method', 'influence', '--calibration', 'stiffness']) == 2   # before any node
    assert 'applies to --method zorc or notch' in capsys.readouterr().err
    out = tmp_path / 'default.json'
    assert bs.main(['--method', 'zorc', '--compensation', 'none', '--sweep', '', '--revolutions', '10',
                    '--json', str(out)]) == 0
    assert json.loads(out.read_text())['calibration'] == 'measured'      # the default (issue #24)
    args = bs.build_parser().parse_args(['--method', 'influence'])
    bs.check_calibration_argument(args)
    assert args.calibration == 'nominal'           # the influence method measures its own coefficients


def test_cli_self_calibration_reports_each_fit_with_its_residual(tmp_path, capsys):
    out = tmp_path / 'response.json'
    assert bs.main(['--method', 'zorc', '--compensation', 'none', '--sweep', '', '--calibration', 'response',
                    '--mismatch', 'k_i=-10%', '--mismatch', 'k_x=+10%', '--mismatch', 'sensor_gain=-5%',
                    '--runout-1x-um', '0', '--json', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'calibration stiffness' in text and 'residual rms' in text and 'calibration response' in text
    data = json.loads(out.read_text())
    rep = data['calibration_report']
    assert data['calibration'] == 'response' and rep['zorc']['margin'] >= 2.0
    assert rep['stiffness']['residual_rms_n']['ya'] >= 0.0 and 0.0 <= rep['response']['residual'] < 0.05
    assert rep['response']['sensor_gain']['A'] == pytest.approx(0.95, abs=0.015)
    worst = max(abs(e['mag_err']) for e in data['error'].values())
    worst_nominal = max(abs(e['mag_err']) for e in data['error_variants']['nominal'].values())
    assert worst <= 0.02 < 0.03 <= worst_nominal
