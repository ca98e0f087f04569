"""The declared rotor-angle sensors against their closed forms (amb_common.angle_sensing, amb_plant.angle_sensor
docstrings): the encoder's quantisation, speed and index, its edge jitter; the keyphasor's pulse steps on the control
clock and the reader's interpolation during a run-up; none; the drive's steady speed error."""
import math

import numpy as np
import pytest

from amb_common.angle_sensing import AngleReader, AngleSensor, angle_sensor_of, with_angle_sensor
from amb_common.disturbances import Disturbances, SpeedSchedule
from amb_common.profiles import ProfileError, load_profile
from amb_plant.angle_sensor import OUT_LAST_PULSE, OUT_PULSES, PlantAngleSensor
from amb_plant.simulator import PlantSimulator

TWO_PI = 2.0 * math.pi
FS = 12500.0
T = 1.0 / FS


@pytest.fixture(scope='module')
def thesis():
    return load_profile('thesis_compressor')


def readings(sensor: AngleSensor, theta, omega, seed=0):
    """(angle, revolutions, speed, pulses, last pulse step) of every step of the plant's sensor."""
    plant_sensor = PlantAngleSensor(sensor, np.random.default_rng(seed))
    rows = np.array([plant_sensor.read(k, th, om).copy() for k, (th, om) in enumerate(zip(theta, omega))])
    return rows


def encoder(counts=512, window_s=0.004, jitter_s=0.0, index_deg=0.0):
    return AngleSensor('encoder', counts, math.radians(index_deg), window_s, jitter_s, control_period_s=T)


def test_encoder_quantisation_error_is_uniform_on_zero_to_one_count():
    """θ − θ̂ uniform on [0, 2π/N): mean π/N, rms 2π/(√3·N); the revolutions are the index's, ⌊θ/2π⌋."""
    n_counts = 512
    speed_hz = 247.31234               # not a rational fraction of f_s/N: the error covers the count uniformly
    k = np.arange(200_000)
    theta = TWO_PI * speed_hz * k * T
    rows = readings(encoder(n_counts), theta, np.full(k.size, TWO_PI * speed_hz))
    sensed = rows[:, 0] + TWO_PI * rows[:, 1]
    error = theta - sensed
    step = TWO_PI / n_counts
    assert error.min() >= 0.0 and error.max() < step
    sigma = step / math.sqrt(12.0) / math.sqrt(k.size)          # the mean's standard error
    assert abs(error.mean() - math.pi / n_counts) < 4.0 * sigma
    assert abs(math.sqrt(np.mean(error ** 2)) / (step / math.sqrt(3.0)) - 1.0) < 0.01
    np.testing.assert_array_equal(rows[:, 1], np.floor(theta / TWO_PI))
    # the index: a pulse per revolution, seen at the step the count passed a multiple of N
    pulses = rows[:, OUT_PULSES]
    np.testing.assert_array_equal(pulses, np.floor(theta / TWO_PI) + 1)
    first_of_each = np.flatnonzero(np.diff(pulses)) + 1
    np.testing.assert_array_equal(np.unique(rows[first_of_each, OUT_LAST_PULSE]), first_of_each)


def test_encoder_speed_is_the_count_difference_over_its_window():
    """f̂ = (c_k − c_{k−W})/(N·W·T): within one count of the window, 1/(N·W·T), of the true speed from the first
    step on (the encoder counted before the run, at the speed it begins with); its mean converges to the true
    speed."""
    n_counts, window_s = 1024, 0.004
    w = int(round(window_s / T))
    speed_hz = 151.7371
    k = np.arange(20_000)
    rows = readings(encoder(n_counts, window_s), TWO_PI * speed_hz * k * T, np.full(k.size, TWO_PI * speed_hz))
    speed = rows[:, 2]
    resolution = 1.0 / (n_counts * w * T)
    assert encoder(n_counts, window_s).speed_resolution_hz(speed_hz) == pytest.approx(resolution, rel=1e-12)
    assert np.all(np.abs(speed - speed_hz) < resolution + 1e-9)
    assert np.any(np.abs(speed - speed_hz) > 0.1 * resolution)        # the count's quantisation is there
    assert abs(speed.mean() - speed_hz) < 0.01 * resolution


def test_encoder_edge_jitter_adds_its_variance():
    """A jittered edge reads θ(t − j): var(θ − θ̂) = (Ω·σ_j)² + (2π/N)²/12."""
    n_counts, jitter_s, speed_hz = 2048, 4e-6, 250.0
    k = np.arange(100_000)
    theta = TWO_PI * speed_hz * k * T + 0.1234
    rows = readings(encoder(n_counts, jitter_s=jitter_s), theta, np.full(k.size, TWO_PI * speed_hz), seed=5)
    error = theta - (rows[:, 0] + TWO_PI * rows[:, 1])
    expected = (TWO_PI * speed_hz * jitter_s) ** 2 + (TWO_PI / n_counts) ** 2 / 12.0
    assert abs(error.var() / expected - 1.0) < 0.03
    again = readings(encoder(n_counts, jitter_s=jitter_s), theta, np.full(k.size, TWO_PI * speed_hz), seed=5)
    np.testing.assert_array_equal(rows, again)                         # one seed, one run


def keyphasor(pulse_deg=0.0, jitter_s=0.0, average=1, min_speed_hz=5.0, period_s=T):
    return AngleSensor('keyphasor', pulse_angle_rad=math.radians(pulse_deg), pulse_jitter_s=jitter_s,
                       average_revolutions=average, min_speed_hz=min_speed_hz, control_period_s=period_s)


def test_keyphasor_pulses_are_seen_at_the_first_step_after_them():
    """Pulse m fires at t_m = (θ_p + 2π·m)/Ω and is seen at step ⌈t_m/T⌉; the reading has no angle of its own."""
    speed_hz, pulse_deg = 243.1171, 40.0
    k = np.arange(5000)
    theta = TWO_PI * speed_hz * k * T
    rows = readings(keyphasor(pulse_deg), theta, np.full(k.size, TWO_PI * speed_hz))
    assert np.all(np.isnan(rows[:, 0])) and np.all(np.isnan(rows[:, 2]))
    m = np.arange(int(rows[-1, OUT_PULSES]))
    t_m = (math.radians(pulse_deg) + TWO_PI * m) / (TWO_PI * speed_hz)
    seen = np.flatnonzero(np.diff(np.concatenate([[0.0], rows[:, OUT_PULSES]])))
    np.testing.assert_array_equal(seen, np.ceil(t_m / T).astype(int))


def test_keyphasor_interpolation_error_during_a_run_up():
    """At Ω̇ = α, 2π/T̂ (one interval) is the last revolution's mean speed Ω(t_n) − α·T_1/2, so the reader's angle
    lags the true one by ½·α·T_1·τ + ½·α·τ² at τ after the pulse (T_1 the last interval): the closed form.  The
    pulses are put on a clock of 1 µs (their quantisation, at most Ω·T_c, is the tolerance)."""
    clock_s = 1e-6
    f0, alpha_hz_s = 200.0, 2000.0
    alpha = TWO_PI * alpha_hz_s
    sensor = keyphasor(period_s=clock_s)
    t_end = 0.05
    # pulse m at θ(t_m) = 2π·m: ω0·t + ½·α·t² = 2π·m
    m = np.arange(int((TWO_PI * f0 * t_end + 0.5 * alpha * t_end ** 2) / TWO_PI) + 1)
    t_m = (-TWO_PI * f0 + np.sqrt((TWO_PI * f0) ** 2 + 2.0 * alpha * TWO_PI * m)) / alpha
    p_m = np.ceil(t_m / clock_s).astype(np.int64)
    steps = np.arange(0, int(t_end / clock_s), 7, dtype=np.int64)
    pulses = np.searchsorted(p_m, steps, side='right')               # pulses seen by each step
    last = p_m[np.maximum(pulses - 1, 0)]
    reader = AngleReader(sensor)
    out = np.array([reader(math.nan, 0, math.nan, int(s), int(n), int(p)) for s, n, p in zip(steps, pulses, last)])
    ok = pulses >= 3
    t = steps[ok] * clock_s
    theta = TWO_PI * f0 * t + 0.5 * alpha * t ** 2
    sensed = out[ok, 0] + TWO_PI * out[ok, 1]
    n = pulses[ok] - 1                                                # index of the last pulse
    t_n, t_prev = t_m[n], t_m[n - 1]
    tau, t_1 = t - t_n, t_n - t_prev
    closed = 0.5 * alpha * t_1 * tau + 0.5 * alpha * tau ** 2
    omega_max = TWO_PI * (f0 + alpha_hz_s * t_end)
    assert np.max(np.abs((theta - sensed) - closed)) < 3.0 * omega_max * clock_s
    assert closed.max() > 30.0 * omega_max * clock_s                  # the closed form is not the clock's rounding
    # the speed is the last interval's mean, 1/T_1
    np.testing.assert_allclose(out[ok, 2], 1.0 / t_1, rtol=3.0 * clock_s / t_1.min())


def test_keyphasor_reader_averages_its_period_and_gives_no_speed_below_its_minimum():
    """T̂ over M intervals at constant speed; below min_speed_hz the reader reports speed 0 (the plug-ins idle)."""
    speed_hz = 100.0 * (1 + 1e-7)
    k = np.arange(3000)
    theta = TWO_PI * speed_hz * k * T
    rows = readings(keyphasor(average=4), theta, np.full(k.size, TWO_PI * speed_hz))
    reader = AngleReader(keyphasor(average=4))
    angle, revs, speed = reader.record(rows[:, 0], rows[:, 1], rows[:, 2], k, rows[:, OUT_PULSES].astype(int),
                                       rows[:, OUT_LAST_PULSE].astype(int))
    assert np.all(np.abs(speed[k > 700] - speed_hz) < 0.1)        # 125 steps per rev: ±1 step over 4 of them
    slow = AngleReader(keyphasor(average=4, min_speed_hz=150.0))
    _, _, speed_slow = slow.record(rows[:, 0], rows[:, 1], rows[:, 2], k, rows[:, OUT_PULSES].astype(int),
                                   rows[:, OUT_LAST_PULSE].astype(int))
    assert np.all(speed_slow == 0.0)
    # the angle of the reader never passes the next pulse: within one revolution of the pulses counted
    unwrapped = angle + TWO_PI * revs
    assert np.all(np.diff(unwrapped[k > 700]) >= 0.0)


def test_no_sensor_gives_no_angle(thesis):
    profile = with_angle_sensor(thesis, kind='none')
    plant = PlantSimulator(profile, Disturbances(speed=SpeedSchedule.constant(100.0)), initial_state='centred')
    meas = plant.measure()
    assert math.isnan(meas.angle_rad) and math.isnan(meas.speed_hz) and meas.pulse_count == 0
    reader = AngleReader(angle_sensor_of(profile))
    assert reader(meas.angle_rad, meas.revolutions, meas.speed_hz, *meas.reading[1:]) == (0.0, 0, 0.0)


@pytest.mark.parametrize('params, name, message', [
    ({'angle_sensor.kind': 'resolver'}, 'angle_sensor.kind', "unknown sensor kind 'resolver'"),
    ({'angle_sensor.kind': 'encoder', 'angle_sensor.counts_per_rev': 0, 'angle_sensor.speed_window_s': 0.01},
     'angle_sensor.counts_per_rev', 'must be > 0'),
    ({'angle_sensor.kind': 'encoder', 'angle_sensor.speed_window_s': 0.01}, 'angle_sensor.counts_per_rev',
     'is missing'),
    ({'angle_sensor.kind': 'encoder', 'angle_sensor.counts_per_rev': 64, 'angle_sensor.speed_window_s': 1e-6},
     'angle_sensor.speed_window_s', 'at least one control step'),
    ({'angle_sensor.kind': 'keyphasor', 'angle_sensor.min_speed_hz': 3000.0}, 'angle_sensor.min_speed_hz',
     'slower than its stated minimum'),
    ({'angle_sensor.kind': 'keyphasor', 'angle_sensor.counts_per_rev': 64, 'angle_sensor.min_speed_hz': 5.0},
     'angle_sensor.counts_per_rev', 'is not a parameter of a keyphasor'),
    ({'angle_sensor.kind': 'encoder', 'angle_sensor.count_per_rev': 64}, 'angle_sensor.count_per_rev',
     "did you mean 'angle_sensor.counts_per_rev'?"),
])
def test_a_bad_sensor_is_refused_at_load_naming_it(thesis, params, name, message):
    with pytest.raises(ProfileError) as caught:
        with_angle_sensor(thesis, **{k.split('.', 1)[1]: v for k, v in params.items()})
    assert caught.value.parameter == name and message in str(caught.value)


def test_the_steady_speed_error_scales_the_drive(thesis):
    """imperfections.speed.steady_error_fraction δ: the rotor turns at f_set·(1 + δ), its angle alike."""
    delta, set_hz = 3e-4, 250.0
    thesis = with_angle_sensor(thesis)          # the ideal sensor: the plant's own speed, to compare
    plant = PlantSimulator(thesis, Disturbances(speed=SpeedSchedule.constant(set_hz)), initial_state='centred',
                           plant_parameters={'imperfections.speed.steady_error_fraction': delta})
    ideal = PlantSimulator(thesis, Disturbances(speed=SpeedSchedule.constant(set_hz)), initial_state='centred')
    for _ in range(1000):
        meas, ref = plant.measure(), ideal.measure()
        plant.advance(np.zeros(5))
        ideal.advance(np.zeros(5))
    assert meas.speed_hz == pytest.approx(set_hz * (1 + delta), rel=1e-12)
    assert ref.speed_hz == pytest.approx(set_hz, rel=1e-15)
    theta = meas.angle_rad + TWO_PI * meas.revolutions
    assert theta == pytest.approx(TWO_PI * set_hz * (1 + delta) * meas.time_s, rel=1e-12)
    with pytest.raises(ProfileError, match='steady_error_fraction'):
        PlantSimulator(thesis, plant_parameters={'imperfections.speed.steady_error_fraction': 0.2})
