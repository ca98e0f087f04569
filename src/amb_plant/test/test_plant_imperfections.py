"""The imperfections and the plant truth inside the simulator, against closed forms; determinism."""
import math

import numpy as np
import pytest
import scipy.signal
import scipy.special

from amb_common.angle_sensing import with_angle_sensor
from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule
from amb_common.profiles import ProfileError, load_profile
from amb_common.rotor_model import RotorModel
from amb_plant.imperfections import SensorFilter
from amb_plant.kernels import imperfection_kernel
from amb_plant.plant_model import PlantModel
from amb_plant.simulator import PlantSimulator
from amb_plant.truth import plant_overrides, plant_truth

TWO_PI = 2 * math.pi


@pytest.fixture(scope='module')
def ideal():
    """Thesis compressor with an ADC too fine to matter, no gravity and the ideal angle sensor (the plant's own
    angle and speed)."""
    return with_angle_sensor(load_profile('thesis_compressor')).replace(
        displacement_counts_per_m=1e12, current_counts_per_a=1e8, adc_bits=32, gravity_m_s2=0.0)


def imp(**values):
    return {f'imperfections.{k}': v for k, v in values.items()}


def run_open(plant, n, command=None):
    command = np.zeros(5) if command is None else command
    out = []
    for _ in range(n):
        out.append(plant.measure())
        plant.advance(command)
    return out


def phasor(signal, t, f):
    return 2 * np.mean(np.asarray(signal) * np.exp(-1j * TWO_PI * f * t))


def test_sensor_filter_gain_and_offset_act_on_the_reading(ideal):
    """Centred rotor at rest in space; a 1x runout of 2 µm at 500 Hz: the reading is
    offset + gain·H(e^{jωT})·(−runout), H the anti-alias filter (closed form magnitude, scipy phase)."""
    f, amp = 500.0, 2e-6
    dist = Disturbances(runout=[RunoutHarmonic('A', 1, amp, 0.0)], speed=SpeedSchedule.constant(f))
    params = {**imp(**{'sensor.lowpass_order': 2, 'sensor.lowpass_corner_hz': 1500.0}),
              'truth.sensor_gain': [1.05, 1.0, 1.0, 1.0, 1.0], 'truth.sensor_offset_m': [3e-6, 0, 0, 0, 0]}
    plant = PlantSimulator(ideal, dist, initial_state='centred', plant_parameters=params)
    meas = run_open(plant, 2500)
    t = np.array([m.time_s for m in meas])[1250:]
    x = np.array([m.displacement_m[0] for m in meas])[1250:]
    assert np.all(np.array([m.true_displacement_m for m in meas]) == 0.0)
    filt = SensorFilter(2, 1500.0, ideal.control_rate_hz)
    b, a = scipy.signal.butter(2, 1500.0, fs=ideal.control_rate_hz)
    h = scipy.signal.freqz(b, a, worN=[f], fs=ideal.control_rate_hz)[1][0]
    assert abs(abs(h) - filt.magnitude(f)) < 1e-12
    got = phasor(x, t, f)   # 500 Hz: 25 samples per period, 50 whole periods
    # the 1 pm ADC step (fixture) is 5e-7 of the amplitude per sample
    np.testing.assert_allclose(got, 1.05 * h * (-amp), rtol=1e-6)
    assert np.mean(x) == pytest.approx(3e-6, rel=1e-9)


def test_sensor_noise_rms_in_the_plant(ideal):
    params = imp(**{'sensor.noise_rms_m': [1e-6, 0.5e-6, 0.0, 2e-6, 0.0]})
    plant = PlantSimulator(ideal, initial_state='centred', plant_parameters=params)
    x = np.array([m.displacement_m for m in run_open(plant, 20000)])
    np.testing.assert_allclose(x.std(axis=0)[[0, 1, 3]], [1e-6, 0.5e-6, 2e-6], rtol=0.02)
    assert np.all(x[:, 2] == 0.0)


def test_amplifier_slew_limit_in_the_plant(ideal):
    """A 5 A step on xa: the coil current rises as V/R·(1 − e^{−Rt/L}) while the bridge is saturated."""
    L, V = 4e-3, 48.0
    R = ideal.coil_resistance_ohm
    params = imp(**{'amplifier.inductance_h': L, 'amplifier.supply_voltage_v': V})
    free = ideal.replace(position_stiffness_n_per_m=1e-6)    # keep the rotor still enough to watch the coil
    plant = PlantSimulator(free, initial_state='centred', plant_parameters=params)
    meas = run_open(plant, 12, np.array([5.0, 0, 0, 0, 0]))
    i = np.array([m.currents_a[0] for m in meas])
    t = np.array([m.time_s for m in meas])
    slewing = (i < 2.0) & (t > 0)
    assert slewing.sum() >= 2
    np.testing.assert_allclose(i[slewing], V / R * (1 - np.exp(-R * t[slewing] / L)), rtol=1e-8)
    assert np.max(np.diff(i)) / free.control_period_s <= V / L * (1 + 1e-9)
    # without the imperfection the same step follows the first-order amplifier (much faster)
    ideal_plant = PlantSimulator(free, initial_state='centred')
    i_ideal = np.array([m.currents_a[0] for m in run_open(ideal_plant, 12, np.array([5.0, 0, 0, 0, 0]))])
    assert i_ideal[2] > 1.5 * i[2]


def test_nonlinear_residual_kernel_gives_the_full_force(ideal):
    """kernels.imperfection_kernel's bearing-plane force plus the linear model's k_x·x + k_i·i is the
    nonlinear F of the matched magnet pair."""
    params = imp(**{'bearing_force.nonlinear': True})
    plant = PlantSimulator(ideal, initial_state='centred', plant_parameters=params)
    plant.state[0] = 1e-4          # x: every radial bearing sees 100 µm
    plant.state[8] = 1.5           # i_xa
    out = np.zeros(5)
    imperfection_kernel(plant.state, np.zeros(5), plant._amp, plant._delay, plant._fifo, plant._fifo_pos,
                        plant._bearing_velocity, plant._ripple,
                        plant._channel, plant._tones, 0.0, np.zeros(5),
                        plant.model.bearing_output, plant._force_current, plant._unbalance_planes,
                        plant._correction_shapes, np.zeros(3), plant._inputs, out, plant._work)
    bf = plant.imperfections.radial_force
    kx, ki = ideal.position_stiffness_n_per_m, ideal.current_stiffness_n_per_a
    residual = plant._work[plant.model.force_input]
    assert residual + kx * 1e-4 + ki * 1.5 == pytest.approx(bf.force(1e-4, 1.5), rel=1e-12)
    assert plant._work[plant.model.force_input + 1] + kx * 1e-4 == pytest.approx(bf.force(1e-4, 0.0), rel=1e-12)


def test_speed_ripple_spectrum(ideal):
    """Ω = Ω_s·(1 + a·sin(2πf_r t)): the encoder speed has a line a·Ω_s at f_r, and cos θ has side lines
    at f ± f_r of relative amplitude J₁(β)/J₀(β), β = a·f/f_r."""
    f, a, f_r = 100.0, 0.02, 10.0
    params = imp(**{'speed.ripple_fraction': a, 'speed.ripple_hz': f_r})
    plant = PlantSimulator(ideal, Disturbances(speed=SpeedSchedule.constant(f)), initial_state='centred',
                           plant_parameters=params)
    meas = run_open(plant, 12500)          # 1 s: whole periods of f, f_r and f ± f_r
    t = np.array([m.time_s for m in meas])
    speed = np.array([m.speed_hz for m in meas])
    theta = np.array([m.angle_rad + TWO_PI * m.revolutions for m in meas])
    assert abs(phasor(speed, t, f_r)) == pytest.approx(a * f, rel=1e-9)
    assert abs(np.mean(speed) - f) < 1e-9
    c = np.cos(theta)
    beta = a * f / f_r
    ratio = abs(phasor(c, t, f + f_r)) / abs(phasor(c, t, f))
    assert ratio == pytest.approx(scipy.special.j1(beta) / scipy.special.j0(beta), rel=1e-3)
    assert abs(phasor(c, t, f - f_r)) / abs(phasor(c, t, f)) == pytest.approx(ratio, rel=1e-3)


def test_speed_jitter_is_a_wandering_speed_with_the_stated_rms(ideal):
    params = imp(**{'speed.jitter_fraction_rms': 0.005, 'speed.jitter_correlation_s': 0.01})
    plant = PlantSimulator(ideal, Disturbances(speed=SpeedSchedule.constant(200.0)), initial_state='centred',
                           plant_parameters=params)
    speed = np.array([m.speed_hz for m in run_open(plant, 60000)])
    assert np.std(speed / 200.0 - 1.0) == pytest.approx(0.005, rel=0.2)
    lag = int(0.01 * ideal.control_rate_hz)
    e = speed / 200.0 - 1.0
    corr = np.corrcoef(e[:-lag], e[lag:])[0, 1]
    assert corr == pytest.approx(math.exp(-1.0), abs=0.15)


def test_tonal_disturbance_force_on_a_free_rotor(ideal):
    """A force F·sin(ωt) at bearing A (x) on a free rigid rotor: x at sensor A is
    −F/ω²·(1/m + z_bA·z_sA/I_r)·sin(ωt) (steady state of a free body, no bearing stiffness)."""
    free = ideal.replace(position_stiffness_n_per_m=1e-9)
    f, force = 625.0, 2.0
    params = imp(**{'forces.frequencies_hz': [f], 'forces.amplitudes_n': [force], 'forces.channels': ['xa']})
    plant = PlantSimulator(free, initial_state='centred', plant_parameters=params)
    meas = run_open(plant, 2000)
    t = np.array([m.time_s for m in meas])
    x = np.array([m.true_displacement_m[0] for m in meas])
    z_b, z_s = -free.bearing_a_m, -free.sensor_a_m
    expected = -force / (TWO_PI * f) ** 2 * (1 / free.mass_kg + z_b * z_s / free.inertia_radial_kgm2)
    # the free body also drifts (the start-up impulse): remove the linear trend before the phasor
    detrended = x - np.polyval(np.polyfit(t, x, 1), t)
    got = phasor(detrended, t, f)
    assert abs(got) == pytest.approx(abs(expected), rel=0.01)
    assert np.real(got / (-1j * expected)) > 0.99 * abs(expected)     # in phase with sin(ωt)·expected


def test_flexible_modes_and_eddy_lag_are_poles_of_the_plant_model(ideal):
    modes = {'modes.frequencies_hz': [2000.0, 5000.0], 'modes.damping_ratios': [0.01, 0.02],
             **{f'modes.{p}': [0.3, -0.4] for p in ('bearing_a', 'bearing_b', 'sensor_a', 'sensor_b',
                                                    'correction_a', 'correction_b')}}
    free = ideal.replace(position_stiffness_n_per_m=1e-9)
    plant = PlantSimulator(free, initial_state='centred',
                           plant_parameters={**modes, **imp(**{'amplifier.eddy_time_constant_s': 1e-4})})
    a, _ = plant.model.continuous_matrices(0.0)
    poles = np.linalg.eigvals(a)
    for fn, zeta in ((2000.0, 0.01), (5000.0, 0.02)):
        w = TWO_PI * fn
        expected = -zeta * w + 1j * w * math.sqrt(1 - zeta ** 2)
        assert np.min(np.abs(poles - expected)) < 1e-6 * w
    assert np.min(np.abs(poles + 1e4)) < 1e-6
    # the sensor sees the mode (non-collocated values): a 2 kHz force at bearing A rings at sensor A
    assert np.any(plant.model.sensor_output[0, plant.model.modal_index:] != 0.0)


def test_truth_per_bearing_stiffness_gives_the_coupled_rigid_poles(ideal):
    """k_xA ≠ k_xB couples translation and tilt: ω² are the eigenvalues of
    [[(kA+kB)/m, (kB·l − kA·l)/m], [(kB·l − kA·l)/I, (kA+kB)·l²/I]] (symmetric bearings at ±l)."""
    ka, kb = 2.0e5, 2.8e5
    truth = plant_truth(ideal, {'truth.position_stiffness_n_per_m': [ka, kb]})
    model = PlantModel(truth)
    a, _ = model.continuous_matrices(0.0)
    mech = [0, 2, 3, 1, 4, 5, 6, 7]
    poles = np.linalg.eigvals(a[np.ix_(mech, mech)])
    m, i_r, lb = ideal.mass_kg, ideal.inertia_radial_kgm2, ideal.bearing_a_m
    k = np.array([[(ka + kb) / m, (kb - ka) * lb / m], [(kb - ka) * lb / i_r, (ka + kb) * lb ** 2 / i_r]])
    expected = np.sort(np.sqrt(np.linalg.eigvals(k)))
    np.testing.assert_allclose(np.sort(poles.real[poles.real > 1.0])[::2], expected, rtol=1e-9)
    # equal values: exactly the nominal rotor model
    same = PlantModel(plant_truth(ideal, {}))
    np.testing.assert_array_equal(same.discretise(100.0).ad, RotorModel(ideal).discretise(100.0).ad)


def test_truth_relative_values_and_bad_keys(ideal):
    truth = plant_truth(ideal, plant_overrides(None, ['k_i=-10%', 'k_x_b=+10%', 'mass=4.0']))
    assert truth.current_stiffness_n_per_a == pytest.approx((0.9 * 67.0,) * 4)
    per_channel = plant_truth(ideal, {'truth.current_stiffness_n_per_a': [60.0, 61.0, 62.0, 63.0]})
    assert per_channel.current_stiffness_n_per_a == (60.0, 61.0, 62.0, 63.0)
    assert PlantModel(per_channel).continuous_matrices(0.0)[0][5, 10] == pytest.approx(62.0 / ideal.mass_kg)
    assert truth.position_stiffness_n_per_m == pytest.approx((2.38e5, 1.1 * 2.38e5, 2.38e5, 1.1 * 2.38e5))
    assert truth.profile.mass_kg == 4.0
    for bad, name in (({'truth.mass_kg': -1.0}, 'truth.mass_kg'), ({'truth.k_x': 1.0}, 'truth.k_x'),
                      ({'truth.sensor_gain': [1.0, 1.0]}, 'truth.sensor_gain'),
                      ({'truth.current_stiffness_n_per_a': 'ten'}, 'truth.current_stiffness_n_per_a')):
        with pytest.raises(ProfileError, match=name):
            plant_truth(ideal, bad)
    with pytest.raises(ProfileError, match='--mismatch'):
        plant_overrides(None, ['bogus=1'])


def test_broadband_force_is_white_with_the_stated_rms(ideal):
    plant = PlantSimulator(ideal, initial_state='centred',
                           plant_parameters=imp(**{'forces.broadband_rms_n': 0.5}))
    rows = np.array([plant._broadband_forces().copy() for _ in range(20000)])
    np.testing.assert_allclose(rows[:, :4].std(axis=0), 0.5, rtol=0.03)
    assert np.all(rows[:, 4] == 0.0)
    lag1 = [np.corrcoef(rows[:-1, c], rows[1:, c])[0, 1] for c in range(4)]
    assert max(abs(r) for r in lag1) < 0.03
