"""Plant core against closed forms: open-loop poles, free-rotor unbalance response, closed-loop
unbalance response under a known linear controller, runout, ADC, saturation, touchdown."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from amb_common.angle_sensing import with_angle_sensor
from amb_common.profiles import load_profile
from amb_common.rotor_model import RotorModel
from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
from amb_plant.simulator import PlantSimulator, unbalance_to_eccentricity

TWO_PI = 2 * math.pi


@pytest.fixture(scope='module')
def thesis():
    return load_profile('thesis_compressor')


def ideal_sensors(profile):
    """No quantisation to speak of (1 pm counts over a 32-bit range), no gravity, the ideal angle sensor."""
    return with_angle_sensor(profile).replace(displacement_counts_per_m=1e12, current_counts_per_a=1e9, adc_bits=32,
                                              gravity_m_s2=0.0)


def test_open_loop_poles_are_plus_minus_sqrt_k_over_m_per_mode(thesis):
    p = thesis
    poles = np.sort_complex(RotorModel(p).open_loop_poles(0.0))
    k, m, l_b, i_r = p.position_stiffness_n_per_m, p.mass_kg, p.bearing_a_m, p.inertia_radial_kgm2
    translation = math.sqrt(2 * k / m)             # two bearings act on the mass
    tilt = math.sqrt(2 * k * l_b ** 2 / i_r)        # and on the radial inertia through l_b
    axial = math.sqrt(p.axial_position_stiffness_n_per_m / m)
    expected = np.sort(np.array([translation, translation, tilt, tilt, axial]))
    positive = np.sort(poles.real[poles.real > 0])
    np.testing.assert_allclose(positive, expected, rtol=1e-10)
    np.testing.assert_allclose(np.abs(poles.imag), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.sort(-poles.real[poles.real < 0]), expected, rtol=1e-10)


def test_gyroscopic_coupling_splits_the_tilt_poles(thesis):
    """Free rotor (tiny k_x): tilt eigenvalues 0 and ±j·(I_z/I_r)·Ω (nutation)."""
    p = thesis.replace(position_stiffness_n_per_m=1e-9)
    omega = TWO_PI * 300.0
    poles = RotorModel(p).open_loop_poles(omega)
    nutation = p.inertia_polar_kgm2 / p.inertia_radial_kgm2 * omega
    assert np.min(np.abs(np.abs(poles.imag) - nutation)) < 1e-6 * nutation


def run_open(plant, n):
    out = []
    for _ in range(n):
        out.append(plant.measure())
        plant.advance(np.zeros(5))
    return out


@pytest.mark.parametrize('static', [True, False])
def test_free_rotor_spins_about_its_inertia_axis(thesis, static):
    """With no bearing stiffness and no current the geometric centre orbits the mass centre (eq 2.5, 2.6):
    static unbalance -> x_s = −ξ·cos(θ + θ_s); couple -> tilt −σ."""
    p = ideal_sensors(thesis.replace(position_stiffness_n_per_m=1e-9))
    speed_hz = 50.0
    masses = ([UnbalanceMass('A', 2e-3, 0.4, 0.025), UnbalanceMass('B', 2e-3, 0.4, 0.025)] if static else
              [UnbalanceMass('A', 2e-3, 0.4, 0.025), UnbalanceMass('B', 2e-3, 0.4 + math.pi, 0.025)])
    ecc = unbalance_to_eccentricity(p, masses)
    plant = PlantSimulator(p, Disturbances(masses=masses, speed=SpeedSchedule.constant(speed_hz)),
                           initial_state='centred')
    omega = TWO_PI * speed_hz
    # initial conditions on the periodic orbit (the free rotor has no damping to forget others)
    xi, sigma = ecc['static_m'], ecc['couple_rad']
    plant.state[0], plant.state[1] = -xi.real, -xi.imag
    plant.state[4], plant.state[5] = (omega * xi * 1j).real * -1, (omega * xi * 1j).imag * -1
    if not static:
        # tilt phasor of the inertia axis: β + j(−α) ... x(z) = x + β z, y(z) = y − α z
        # geometric axis tilt b = −σ·e^{jΩt} gives β = Re(b), −α = Im(b)
        b0 = -sigma
        plant.state[3], plant.state[2] = b0.real, -b0.imag
        db = 1j * omega * b0
        plant.state[7], plant.state[6] = db.real, -db.imag
    samples = run_open(plant, int(p.control_rate_hz / speed_hz) * 2)
    t = np.array([s.time_s for s in samples])
    y = np.array([s.true_displacement_m for s in samples])
    phasor = np.exp(1j * omega * t)
    expected_tilt = 0.0 if static else -sigma
    # The held (midpoint) force differs from the continuous one by O((ΩT)²) = 2.6e-5 here; on this
    # undamped free rotor that shows as a slow drift, so fit orbit + drift and compare the orbit.
    basis = np.column_stack([np.cos(omega * t), np.sin(omega * t), np.ones_like(t), t])
    scale = abs(xi) + abs(sigma) * p.sensor_a_m
    for channel, z in ((0, -p.sensor_a_m), (1, p.sensor_b_m), (2, -p.sensor_a_m), (3, p.sensor_b_m)):
        orbit = -xi + expected_tilt * z      # complex phasor of x + j·y at this sensor
        expected = orbit * phasor
        wanted = expected.real if channel < 2 else expected.imag
        fit = np.linalg.lstsq(basis, y[:, channel], rcond=None)[0]
        want = np.linalg.lstsq(basis, wanted, rcond=None)[0]
        np.testing.assert_allclose(fit[:2], want[:2], atol=1e-4 * scale)
        assert np.max(np.abs(y[:, channel] - wanted)) < 1e-3 * scale






def test_runout_is_subtracted_from_the_measurement_with_the_y_sensor_90_degrees_on(thesis):
    p = ideal_sensors(thesis)
    runout = [RunoutHarmonic('A', 1, 3e-6, 0.5), RunoutHarmonic('B', 3, 1e-6, -0.3)]
    plant = PlantSimulator(p, Disturbances(runout=runout, speed=SpeedSchedule.constant(100.0)), initial_state='centred')
    for _ in range(17):
        plant.advance(np.zeros(5))
    m = plant.measure()
    theta = TWO_PI * 100.0 * m.time_s
    expected = np.array([3e-6 * math.cos(theta + 0.5), 1e-6 * math.cos(3 * theta - 0.3),
                         3e-6 * math.cos(theta + 0.5 - math.pi / 2), 1e-6 * math.cos(3 * theta - 0.3 - 1.5 * math.pi)])
    np.testing.assert_allclose(m.true_displacement_m[:4] - m.displacement_m[:4], expected, atol=2e-12)


def test_adc_quantisation_and_range_follow_thesis_eq_5_1_and_5_2(thesis):
    plant = PlantSimulator(thesis, initial_state='centred')
    plant.state[0] = 1.234567e-6
    plant.state[8] = 0.4321
    m = plant.measure()
    lsb = 1 / 6.5534e6
    assert m.displacement_m[0] == pytest.approx(round(1.234567e-6 / lsb) * lsb, abs=1e-15)
    assert abs(m.displacement_m[0] - 1.234567e-6) <= lsb / 2
    assert m.currents_a[0] == pytest.approx(round(0.4321 * 8329.4) / 8329.4, abs=1e-12)
    plant.state[0] = 1.0    # far beyond the ±10 V / 20 V/mm range: clipped to full scale
    plant.state[8] = 5.0    # beyond the current ADC's ±3.93 A
    m = plant.measure()
    assert m.displacement_m[0] == pytest.approx(32767 / 6.5534e6)
    assert m.currents_a[0] == pytest.approx(32767 / 8329.4)


def test_current_limit_clips_and_reports_saturation(thesis):
    plant = PlantSimulator(thesis.replace(gravity_m_s2=0.0), initial_state='centred')
    plant.advance(np.array([9.0, 0, 0, 0, 0]))
    events = plant.take_events()
    assert [e.kind for e in events] == ['saturation'] and events[0].channel == 'xa'
    plant.advance(np.zeros(5))
    assert [e.kind for e in plant.take_events()] == ['saturation_end']


def test_dropped_rotor_touches_down_and_rests_on_the_backup_bearing(thesis):
    plant = PlantSimulator(thesis, initial_state='centred')
    run_open(plant, 2000)
    events = plant.take_events()
    assert {'A', 'B'} <= {e.channel for e in events if e.kind == 'touchdown'}
    # static equilibrium: weight + k_x pull against the Hertz contact, K·δ^1.5 = m·g/2 + k_x·(c + δ)
    p = thesis
    depth = brentq(lambda d: p.backup_hertz_constant_n_per_m1_5 * d ** 1.5 - 0.5 * p.mass_kg * p.gravity_m_s2
                   - p.position_stiffness_n_per_m * (p.backup_clearance_m + d), 0.0, 1e-4, xtol=1e-16)
    assert plant.state[1] == pytest.approx(-(p.backup_clearance_m + depth), rel=2e-2)
    resting = PlantSimulator(p)
    run_open(resting, 500)
    assert resting.state[1] == pytest.approx(-(p.backup_clearance_m + depth), rel=1e-3)


def test_speed_ramp_angle_is_the_exact_integral():
    schedule = SpeedSchedule([0.0, 1.0, 3.0], [0.0, 10.0, 10.0])
    angle, omega, alpha = schedule.evaluate(0.5)
    assert angle == pytest.approx(0.5 * TWO_PI * 10.0 * 0.25)
    assert omega == pytest.approx(TWO_PI * 5.0) and alpha == pytest.approx(TWO_PI * 10.0)
    angle, omega, alpha = schedule.evaluate(4.0)
    assert angle == pytest.approx(TWO_PI * (5.0 + 10.0 * 3.0)) and alpha == 0.0


def test_attached_mass_adds_its_unbalance_force(thesis):
    p = ideal_sensors(thesis)
    plant = PlantSimulator(p, Disturbances(speed=SpeedSchedule.constant(100.0)), initial_state='centred')
    plant.attach_mass(UnbalanceMass('B', 1e-3, 0.3, 0.025))
    assert plant.take_events()[0].kind == 'mass_changed'
    u = plant._unbalance_force
    assert complex(*u) == pytest.approx(1e-3 * 0.025 * complex(math.cos(0.3), math.sin(0.3)))
    plant.attach_mass(UnbalanceMass('B', -1e-3, 0.3, 0.025))
    assert np.allclose(plant._unbalance_force, 0.0, atol=1e-18)


def test_speed_command_ramps_from_the_current_state_with_a_continuous_angle():
    schedule = SpeedSchedule([0.0, 1.0], [0.0, 100.0])
    angle_before, omega_before, _ = schedule.evaluate(2.0)
    new = schedule.ramp_from(2.0, 30.0, 35.0)          # 100 -> 30 Hz in 2 s
    angle_after, omega_after, alpha = new.evaluate(2.0)
    assert angle_after == pytest.approx(angle_before, rel=1e-12)
    assert omega_after == pytest.approx(omega_before)
    angle, omega, alpha = new.evaluate(3.0)
    assert omega == pytest.approx(TWO_PI * 65.0) and alpha == pytest.approx(-TWO_PI * 35.0)
    assert angle == pytest.approx(angle_before + TWO_PI * (100.0 + 65.0) / 2.0)
    assert new.evaluate(10.0)[1] == pytest.approx(TWO_PI * 30.0)
    with pytest.raises(Exception, match='speed.command_rate_hz_s'):
        schedule.ramp_from(2.0, 30.0, 0.0)


def test_plant_speed_command_applies_at_the_current_step(thesis):
    plant = PlantSimulator(ideal_sensors(thesis), Disturbances(speed=SpeedSchedule.constant(250.0)),
                           initial_state='centred')
    for _ in range(100):
        plant.advance(np.zeros(5))
    plant.command_speed(30.0, 1000.0)
    assert plant.measure().speed_hz == pytest.approx(250.0)
    for _ in range(int(0.25 * thesis.control_rate_hz)):
        plant.advance(np.zeros(5))
    assert plant.measure().speed_hz == pytest.approx(30.0)
