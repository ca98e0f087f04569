"""The validation table (calibrate_rig --validate): its rows come from runs of the calibrated rig, computed as the
thesis computed them; the fitted rows meet the fit's tolerance; a verdict follows the numbers, not a pin."""
import dataclasses
import math

import numpy as np
import pytest

from amb_balancing import calibrate_rig
from amb_balancing import compare_suppression as cs
from amb_balancing import validation
from amb_balancing.rig_calibration import S0Model
from amb_common.channels import CHANNELS
from amb_common.profiles import ProfileError, load_profile
from amb_plant.truth import plant_parameters_of


@pytest.fixture(scope='module')
def rig():
    return load_profile('thesis_rig')


@pytest.fixture(scope='module')
def measurements():
    return validation.load_measurements(validation.default_measurements_path('thesis_rig'))


@pytest.fixture(scope='module')
def rows(rig, measurements):
    chosen = [m for m in measurements if m.group in ('s0_peak', 's0_band', 'pid_ixb', 'zorc_ixb', 'waveform')]
    return {r.measurement.id: r for r in validation.validate(rig, chosen)}


def test_the_fitted_rows_meet_the_fit_tolerance(rows):
    fitted = [r for r in rows.values() if r.measurement.role == 'fitted']
    assert {r.measurement.group for r in fitted} == {'s0_peak', 'pid_ixb'}
    for r in fitted:
        assert r.passed, (r.measurement.id, r.model, r.measurement.value)


def test_the_s0_rows_are_the_calibrated_plants_s0(rig, rows):
    peaks = S0Model(rig, plant_parameters_of(rig)).peaks()
    for ch in CHANNELS:
        assert rows[f's0_peak.{ch}'].model == pytest.approx(peaks[ch][0], abs=1e-9)
        if f's0_band.{ch}' in rows:
            assert rows[f's0_band.{ch}'].model == pytest.approx(peaks[ch][1], abs=1e-9)
    assert sum(f's0_band.{ch}' in rows for ch in CHANNELS) == 4


def test_the_current_rows_are_the_thesis_spectrum_of_the_recorded_current(rig, rows):
    """An independent read of the same runs: numpy's FFT of the last 1000 samples of i_xB, bins 20/60/100/140 at
    12.5 Hz spacing, on the scale 20·log10(2·A) with A = 2|X|/N; the waveform is half the peak-to-peak; the row is
    the range over the experiment's seeds."""
    scenario = cs.load_scenario(cs.profile_scenario('thesis_rig'))
    seeds = [scenario.base.seed + n for n in range(validation.EXPERIMENT_SEEDS)]
    assert len(seeds) > 1
    for method in ('pid', 'zorc'):
        levels, waveforms = {h: [] for h in (1, 3, 5, 7)}, []
        for seed in seeds:
            run = scenario.replace(seed=seed)
            rec = cs.simulate(rig, run, cs.method_parameters(run, method))
            i = rec.currents_a[-1000:, CHANNELS.index('xb')]
            x = np.fft.rfft(i - i.mean()) * 2.0 / 1000.0
            for h in levels:
                levels[h].append(20.0 * math.log10(2.0 * abs(x[20 * h])))
            waveforms.append(0.5 * (i.max() - i.min()))
        for h, values in levels.items():
            assert rows[f'{method}_ixb.{h}x'].model == pytest.approx((min(values), max(values)), abs=1e-9), (method, h)
        assert rows[f'waveform.{method}'].model == pytest.approx((min(waveforms), max(waveforms)), abs=1e-12)


def test_a_verdict_follows_the_numbers(rows):
    row = rows['zorc_ixb.1x']
    row = validation.Row(row.measurement, row.model[0])
    m = row.measurement
    near = dataclasses.replace(m, value=row.model + 0.9 * m.tolerance)
    far = dataclasses.replace(m, value=row.model + 1.1 * m.tolerance)
    assert validation.Row(near, row.model).passed and not validation.Row(far, row.model).passed
    band = dataclasses.replace(m, value=(row.model + 0.5 * m.tolerance, row.model + 20.0))
    assert validation.Row(band, row.model).passed                     # within tolerance of a band's edge
    v, tol = m.value, m.tolerance
    assert validation.Row(m, (v + tol - 1.0, v + 20.0)).passed        # a model range within tolerance of the rig
    assert not validation.Row(m, (v + tol + 1.0, v + 20.0)).passed


def test_the_table_is_written_with_every_row_and_its_role(tmp_path, capsys, measurements):
    path = tmp_path / 'few.yaml'
    path.write_text('rows:\n'
                    '  - {id: s0_peak.xa, unit: dB, value: 8.0, tolerance: 0.1, role: fitted}\n'
                    '  - {id: s0_band.xa, unit: Hz, value: [70.0, 100.0], tolerance: 15.0, role: predicted}\n')
    table = tmp_path / 'table.md'
    assert calibrate_rig.main(['--validate', '--measurements', str(path), '--table', str(table)]) == 0
    text = table.read_text()
    assert text.count('| fitted |') == 1 and text.count('| predicted |') == 1
    assert 'fitted rows within tolerance: 1 of 1' in text


def test_a_bad_measurement_file_is_refused_by_name(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('rows:\n  - {id: bogus.x, unit: dB, value: 1.0, tolerance: 1.0, role: predicted}\n')
    with pytest.raises(ProfileError, match='bogus.x'):
        validation.load_measurements(str(bad))
    bad.write_text('rows:\n  - {id: s0_peak.xa, unit: dB, value: 1.0, tolerance: 1.0, role: guessed}\n')
    with pytest.raises(ProfileError, match='s0_peak.xa.role'):
        validation.load_measurements(str(bad))
