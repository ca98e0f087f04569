"""Seed 001 §1.3 stiffness identification from mean currents.

Noise assumed: 1 mA (1σ) on every mean control current and 0.5 µm on every mean displacement — the scatter of
a ~1 s average of a suspended rotor with ~0.1 A / ~10 µm of ripple at 10 kHz; the gravity signal is
m g / k_i ≈ 0.16 A and the offset signal k_h·150 µm / k_i ≈ 0.21 A.  7 offsets × 3 tilt angles × 3 repeats
= 63 points give 1σ ≈ 0.1 % on k_i and 0.15 % on k_h, so the 1 % tolerance holds with margin for every seed.
"""
import math

import pytest

from amb_balancing import stiffness_id as sid
from amb_balancing.stiffness_identification import main

T1 = sid.FLYWHEEL_TABLE1


@pytest.mark.parametrize('seed', range(5))
def test_identified_within_one_percent_with_noise(seed):
    meas = sid.generate_measurements(repeats=3, noise_current_a=1e-3, noise_displacement_m=0.5e-6, seed=seed)
    assert meas.displacement_m.size == 63
    est = sid.identify(meas)
    assert est.current_stiffness_n_per_a == pytest.approx(T1['current_stiffness_n_per_a'], rel=0.01)
    assert est.displacement_stiffness_n_per_m == pytest.approx(T1['displacement_stiffness_n_per_m'], rel=0.01)
    assert est.offset_force_n == pytest.approx(0.3, abs=0.1)


def test_exact_data_reproduces_eq13_and_eq7():
    # noise-free: one vertical and one horizontal record at equal offsets → closed forms eq 13 and eq 7
    m = T1['mass_kg']
    meas = sid.generate_measurements(offsets_m=(-1e-4, 1e-4), tilt_angles_rad=(math.pi / 2, 0.0), repeats=1,
                                     noise_current_a=0.0, noise_displacement_m=0.0, offset_force_n=0.0)
    est = sid.identify(meas, estimate_offset_force=False)
    i_h = meas.current_a[meas.tilt_angle_rad > 1.0]
    i_v = meas.current_a[meas.tilt_angle_rad < 1.0]
    k_i_eq13 = -m * sid.G_M_S2 * math.cos(0.0) / (i_v[0] - i_h[0])  # eq 13
    ratio_eq7 = sid.ratio_from_horizontal(meas.displacement_m[meas.tilt_angle_rad > 1.0], i_h)  # eq 7
    assert est.current_stiffness_n_per_a == pytest.approx(k_i_eq13, rel=1e-9)
    assert est.current_stiffness_n_per_a == pytest.approx(T1['current_stiffness_n_per_a'], rel=1e-9)
    assert ratio_eq7 * k_i_eq13 == pytest.approx(T1['displacement_stiffness_n_per_m'], rel=1e-9)
    assert est.displacement_stiffness_n_per_m == pytest.approx(T1['displacement_stiffness_n_per_m'], rel=1e-9)


def test_refuses_without_gravity_load():
    meas = sid.generate_measurements(tilt_angles_rad=(math.pi / 2, math.pi / 2 + 1e-5), seed=1)
    with pytest.raises(ValueError, match='gravity'):
        sid.identify(meas)


def test_refuses_single_offset():
    meas = sid.generate_measurements(offsets_m=(50e-6,), seed=2)
    with pytest.raises(ValueError, match='one displacement offset'):
        sid.identify(meas)


def test_refuses_too_few_points_and_bad_input():
    with pytest.raises(ValueError, match='at least'):
        sid.identify(sid.Measurements([0, 1e-4], [0, 0.1], [0, 0], 1.69))
    with pytest.raises(ValueError, match='same length'):
        sid.Measurements([0, 1e-4], [0.1], [0, 0], 1.69)
    with pytest.raises(ValueError, match='mass_kg'):
        sid.Measurements([0], [0.1], [0], -1.0)


def test_cli_generated_and_csv(tmp_path, capsys):
    csv_path = tmp_path / 'm.csv'
    assert main(['--noise-a', '1e-3', '--seed', '4', '--write-csv', str(csv_path)]) == 0
    out = capsys.readouterr().out
    assert 'k_i [N/A]' in out and 'k_h [N/m]' in out
    assert main(['--csv', str(csv_path)]) == 0
    out = capsys.readouterr().out
    ki = float(out.split('| k_i [N/A] |')[1].split('|')[0])
    assert ki == pytest.approx(T1['current_stiffness_n_per_a'], rel=0.01)
    assert main(['--tilts-deg', '90']) == 2
