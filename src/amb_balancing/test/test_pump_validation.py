"""The molecular pump as seed 002's rig: its lag budget, the run to 350 Hz with its lags, and the validation rows.

The nutation margin of the paper's design (eq 19, Table 1) against the lags the pump's twin carries
(amb_controller.cross_feedback.lag_budget), checked in the time domain: the twin (config/pump_imperfections.yaml)
reaches 350 Hz without touchdown, sensorless, with cross-feedback; with the 0.1 ms eddy lag it carried before (which
takes more than the margin) it touches down, and without cross-feedback it touches down.  The validation rows
(amb_balancing.validation, group pump_*) come from the runs: one level recomputed here from the record with numpy.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amb_common.profiles import ProfileError, load_profile

CONFIG = Path(__file__).resolve().parents[1] / 'config'
TRUTH = CONFIG / 'pump_imperfections.yaml'
MEASUREMENTS = CONFIG / 'molecular_pump_measurements.yaml'
OLD_EDDY_S = 1.0e-4          # the eddy lag the twin carried before ("as thesis_rig")


@pytest.fixture(scope='module')
def pump():
    return load_profile('molecular_pump')


def _twin(pump, eddy_s=0.0):
    from amb_plant.truth import checked_plant_parameters, plant_overrides
    params = plant_overrides(str(TRUTH))
    if eddy_s:
        params['imperfections.amplifier.eddy_time_constant_s'] = eddy_s
    return checked_plant_parameters(pump, params)


def _twin_lags(pump, params):
    """(delay, eddy, low-pass order, corner) of the twin's loop: 1.5 samples (one-sample computation + ZOH)."""
    return (1.5 * pump.control_period_s, float(params.get('imperfections.amplifier.eddy_time_constant_s', 0.0)),
            int(params['imperfections.sensor.lowpass_order']), float(params['imperfections.sensor.lowpass_corner_hz']))


def test_lag_phases_are_the_closed_forms():
    from amb_controller.cross_feedback import lag_phase_deg
    f, tau, r = 250.0, 1.5e-4, 250.0 / 4000.0
    assert lag_phase_deg(f, delay_s=tau) == pytest.approx(360.0 * f * tau, rel=1e-12)
    assert lag_phase_deg(f, eddy_time_constant_s=1e-4) == pytest.approx(math.degrees(math.atan(2 * math.pi * f * 1e-4)))
    # 2nd-order Butterworth: 1/(1 - r² + j√2 r)
    assert lag_phase_deg(f, lowpass_order=2, lowpass_corner_hz=4000.0) == pytest.approx(
        math.degrees(math.atan2(math.sqrt(2.0) * r, 1.0 - r * r)), rel=1e-9)
    # 1st order: atan r
    assert lag_phase_deg(f, lowpass_order=1, lowpass_corner_hz=4000.0) == pytest.approx(math.degrees(math.atan(r)))


def test_design_margin_is_the_papers_and_the_twin_fits_in_it(pump):
    """Table 1 was designed for a 20° nutation margin (§4.2, γ_n2): at 350 Hz the crossover is the paper's
    f_n1 ≈ 249 Hz and the margin within Table 1's piecewise-linear fit of the design (2°) of 20°.  The twin's lags take
    less than the margin, the 0.1 ms eddy lag's more."""
    from amb_controller.cross_feedback import lag_budget
    params = _twin(pump)
    b = lag_budget(pump, 350.0, *_twin_lags(pump, params))
    assert b['crossover_hz'] == pytest.approx(249.0, abs=3.0)
    assert abs(b['margin_deg'] - 20.0) < 2.0
    assert b['remaining_deg'] > 0.0
    old = lag_budget(pump, 350.0, *_twin_lags(pump, _twin(pump, OLD_EDDY_S)))
    assert old['remaining_deg'] < 0.0
    # where the old lags ran out of margin: between 300 and 350 Hz (the run-up touched down above 300 Hz)
    assert lag_budget(pump, 300.0, *_twin_lags(pump, _twin(pump, OLD_EDDY_S)))['remaining_deg'] > 0.0


@pytest.fixture(scope='module')
def rig_runs(pump):
    """§5.3's run-up on the twin, as ``calibrate_rig --validate`` runs it: 20 -> 350 Hz at 1 Hz/s and 4 s at
    350 Hz, the paper's estimator feeding Table 1's cross-feedback, then 4 s with it off (3.4 M steps, ~30 s)."""
    from amb_balancing import validation
    runs = validation.PumpRuns(pump, truth_file=validation.plant_truth_path(str(MEASUREMENTS)))
    assert runs.ramp == (20.0, 350.0, 1.0) and runs.hold_s == 4.0
    return runs


def test_the_twin_reaches_350_hz_sensorless_and_touches_down_without_cross_feedback(pump, rig_runs):
    """The paper's method on the twin with its lags (the profile's default speed source: the estimator, it has no
    speed sensor): no touchdown on the whole run-up, the estimate locked at every sample above 50 Hz.  From the end
    state with the cross-feedback off the rotor touches down (the method is what holds it)."""
    from amb_balancing import validation
    res = validation.validate(pump, [m for m in validation.load_measurements(str(MEASUREMENTS))
                                     if m.id == 'pump_touchdowns.rig'], runs={validation.PumpRuns: rig_runs})
    assert res[0].passed
    result = rig_runs.cache['pump.rig']['_result.rig']
    assert result['speed_source'] == 'estimator' and result['estimator']['method'] == 'notch'
    assert result['touchdowns'] == []
    assert result['full_rate_above_50hz']['not_locked'] == 0
    assert result['touchdowns_without'], 'without cross-feedback the twin should touch down at 350 Hz'


@pytest.mark.parametrize('eddy_s', [0.0, OLD_EDDY_S])
def test_the_old_eddy_lag_touches_down(pump, eddy_s):
    """20 -> 350 Hz at 10 Hz/s and 3 s at 350 Hz with the FLL estimator (the profile's; the seed's notch does not
    follow 10 Hz/s): the twin stays levitated; with the 0.1 ms eddy lag (beyond the margin, test above) it touches
    down, above 300 Hz (where the lag budget runs out)."""
    from amb_balancing.speed_ramp import speed_ramp
    res = speed_ramp('molecular_pump', 20.0, 350.0, 10.0, hold_s=3.0, window_s=1.0, cross_feedback=True,
                     compare_off=False, log=None, plant_parameters=_twin(pump, eddy_s))
    if eddy_s:
        assert res['touchdowns']
        first_hz = min(350.0, 20.0 + 10.0 * res['touchdowns'][0][0] * pump.control_period_s)
        assert first_hz > 300.0
    else:
        assert res['touchdowns'] == []


def _welch_level_db(alpha, period, lo, hi, seg_s=1.0):
    n = int(round(seg_s / period))
    w = np.hanning(n)
    segs = np.stack([alpha[i:i + n] for i in range(0, alpha.size - n + 1, n // 2)])
    psd = (np.abs(np.fft.rfft((segs - 0.0) * w, axis=1)) ** 2).mean(axis=0)
    f = np.arange(psd.size) / (n * period)
    band = (f >= lo) & (f <= hi)
    return 10.0 * np.log10(psd[band].max() / np.median(psd[band]))


def test_validation_rows_come_from_the_runs(pump, rig_runs):
    """The rig rows of the measurement file from the twin's run-up: each value is the run's (the touchdowns, the
    estimator's full-rate error), the nutation level recomputed here from the recorded sensor readings with numpy,
    the change rows not computed with the growing modes named."""
    from amb_balancing import validation
    measurements = [m for m in validation.load_measurements(str(MEASUREMENTS)) if m.role != 'paper_sim']
    assert [m.id for m in measurements if m.role == 'fitted'] == ['pump_touchdowns.rig']
    assert {m.group for m in measurements} == {'pump_estimator', 'pump_touchdowns', 'pump_level', 'pump_change'}
    runs = rig_runs
    rows = {r.measurement.id: r for r in validation.validate(pump, measurements, runs={validation.PumpRuns: runs})}
    result = runs.cache['pump.rig']['_result.rig']
    assert rows['pump_touchdowns.rig'].model == float(len(result['touchdowns'])) == 0.0
    assert rows['pump_touchdowns.rig'].passed
    assert rows['pump_estimator.rig'].model == result['full_rate_above_50hz']['max_error_hz'] > 0.0
    # independent recomputation of the nutation level from the record
    d = result['_record']['tail_displacement_m']
    assert d.shape[0] == int(round(4.0 / pump.control_period_s))
    alpha = (d[:, 2] - d[:, 3]) / (pump.sensor_a_m + pump.sensor_b_m)
    ratio = pump.inertia_polar_kgm2 / pump.inertia_radial_kgm2
    level = _welch_level_db(alpha - alpha.mean(), pump.control_period_s, 0.5 * ratio * 350.0,
                            min(0.97 * 350.0, 1.3 * ratio * 350.0))
    assert rows['pump_level.nutation.rig'].model == pytest.approx(level, abs=1e-9)
    for mode in ('nutation', 'precession'):
        row = rows[f'pump_change.{mode}.rig']
        assert row.model is None and not row.passed
        assert 'growing' in row.note and '1/s' in row.note
    table = validation.markdown(list(rows.values()), 'pump', 'the note')
    assert table.count('| ') >= len(rows) and table.endswith('the note')


def test_a_missing_truth_file_is_named(pump):
    from amb_balancing import validation
    with pytest.raises(ProfileError, match='plant_truth'):
        validation.PumpRuns(pump, truth_file='/nonexistent/truth.yaml')


def test_the_pump_declares_no_speed_sensor(pump):
    """Seed 002 has no speed sensor: angle_sensor.kind none, the cross-feedback on the estimator."""
    from amb_common.angle_sensing import angle_sensor_of
    from amb_controller.cross_feedback import build_cross_feedback, profile_speed_source
    assert angle_sensor_of(pump).kind == 'none'
    assert profile_speed_source(pump) == 'estimator'
    with pytest.raises(ValueError, match='speed_source'):
        build_cross_feedback(pump, {'speed_source': 'encoder'})


def test_an_encoder_speed_source_on_the_pump_is_refused(capsys):
    from amb_balancing import speed_ramp_cli
    code = speed_ramp_cli.main(['--in-process', '--speed-source', 'encoder', '--from-hz', '100', '--to-hz', '100',
                                '--hold-s', '0.1', '--window-s', '0.05'])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and '--speed-source' in err[0] and 'Traceback' not in err[0]
