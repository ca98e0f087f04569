"""Self-calibrating trial-weight-free identification (issue #13 item 1): the fits against closed forms, then
the calibrations on simulated rigs whose truth differs from the nominal profile."""
import math
import time

import numpy as np
import pytest

from amb_balancing import balancing as bal
from amb_balancing import procedure, rigs
from amb_balancing import self_calibration as sc
from amb_common.disturbances import RunoutHarmonic, UnbalanceMass
from amb_common.profiles import load_profile
from amb_controller.loop_model import FilterSpec, LoopModel
from amb_controller.suppression_analysis import exact_gain_bound

PROFILE = load_profile('thesis_compressor')
R = PROFILE.correction_radius_m


# ------------------------------------------------------------------------------------- closed forms
def _static_data(profile, k_i, k_x_over_g, offsets):
    """Mean currents of seed 001 eq 10 with f_0 = 0: 0 = (k_x/g)·x + k_i·i + W_b·cos θ per channel."""
    w = sc.bearing_weights_n(profile)
    cos_t = [profile.gravity_direction[a] / np.linalg.norm(profile.gravity_direction) for a in sc.CHANNEL_AXIS]
    x = np.array([[o] * 4 for o in offsets])
    i = np.array([[-(k_x_over_g[sc.CHANNEL_BEARING[c]] * o + w[sc.CHANNEL_BEARING[c]] * cos_t[c]) / k_i[c]
                   for c in range(4)] for o in offsets])
    return x, i


def test_stiffness_fit_recovers_per_channel_k_i_and_sensor_referred_k_x():
    k_i = np.array([61.0, 72.0, 58.0, 70.0])       # x and y magnets of a bearing differ (thesis_rig-like)
    k_xg = np.array([2.6e5, 2.2e5])
    offsets = sc.static_offsets(PROFILE)
    x, i = _static_data(PROFILE, k_i, k_xg, offsets)
    cal = sc.fit_stiffness(PROFILE, offsets, x, i)
    np.testing.assert_allclose(cal.current_stiffness_n_per_a, k_i, rtol=1e-9)
    np.testing.assert_allclose(cal.position_stiffness_n_per_m, k_xg, rtol=1e-9)
    assert np.nanmax(cal.residual_rms_n) < 1e-9 and np.nanmax(cal.residual_rms_a) < 1e-12
    assert math.isnan(cal.residual_rms_n[0]) and math.isfinite(cal.residual_rms_n[2])   # x unloaded, y loaded
    np.testing.assert_allclose(sc.bearing_weights_n(PROFILE).sum(), PROFILE.mass_kg * PROFILE.gravity_m_s2)


def test_stiffness_fit_refuses_without_a_gravity_load():
    vertical = PROFILE.replace(gravity_direction=[0.0, 0.0, -1.0])
    offsets = sc.static_offsets(vertical)
    x = np.array([[o] * 4 for o in offsets])
    with pytest.raises(ValueError, match='no channel carries the rotor weight'):
        sc.fit_stiffness(vertical, offsets, x, -x * 3000.0)


def test_measured_rows_equal_the_model_rows_over_the_sensor_gain():
    """a = T_b·K_i·M⁻¹ with M = g·T_s·A⁻¹·T_b·K_i is A·T_s⁻¹/g: the sensor gain is what M adds."""
    g = bal.Geometry.from_profile(PROFILE)
    for speed in (150.0, 250.0):
        m = 1.04 * sc.zero_current_current_response(PROFILE, speed)
        a, ki = bal.measured_zero_current_rows(PROFILE, m, [g.k_i, g.k_i])
        np.testing.assert_allclose(a, bal.zero_current_matrix(g, speed) @ np.linalg.inv(g.t_sensor) / 1.04,
                                   rtol=1e-9)
        np.testing.assert_allclose(ki, g.k_i * np.eye(2))


def test_zorc_gain_rule_keeps_half_the_exact_bound():
    spec = FilterSpec('zorc', 0.3, 250.0, PROFILE.control_rate_hz, 0)
    rule = sc.zorc_gain(PROFILE, 250.0)
    assert rule['bound'] == pytest.approx(exact_gain_bound(LoopModel(PROFILE, 250.0), spec))
    assert rule['gain'] == pytest.approx(min(0.3, rule['bound'] / sc.GAIN_MARGIN))
    assert rule['margin'] >= sc.GAIN_MARGIN
    hot = sc.zorc_gain(PROFILE, 250.0, sensor_gain=[3.0, 3.0])      # a loop far hotter than the nominal one
    assert hot['bound'] < rule['bound']
    if hot['bound'] / sc.GAIN_MARGIN < 0.3:
        assert hot['margin'] == pytest.approx(sc.GAIN_MARGIN)


def test_a_rig_that_cannot_hold_offsets_refuses_the_calibration_before_any_capture():
    bag = rigs.BagRig([], [], [], np.zeros((0, 5)), np.zeros((0, 5)), [], PROFILE.control_rate_hz)
    with pytest.raises(procedure.CalibrationUnavailable, match='static offsets'):
        procedure.balance_without_trial_weights(bag, PROFILE, 250.0, 'zorc', compensation='none',
                                                calibration='stiffness')
    assert bag.captures == []


@pytest.mark.parametrize('runout_seed', [0, 1, 2])
def test_static_means_over_whole_revolutions_at_the_slow_roll_remove_the_runout_bias_of_a_rotor_at_rest(
        runout_seed):
    """The rig's sensor runout (balance_scenario's default: 0.5 µm 1×, 3 µm 3×/5×/7×, phases drawn): held at
    rest the rotor reads r(θ_0) as an offset and k_i moves by > 2 % on some channel (the old method, the
    failing case); turning at the slow-roll speed with the means over whole revolutions, every channel's k_i
    is within 1 % of the truth, the old method's accuracy without runout (checked here too)."""
    pp = {'truth.current_stiffness_n_per_a': '-10%', 'truth.position_stiffness_n_per_m': '+10%',
          'truth.sensor_gain': 1.05, 'imperfections.sensor.noise_rms_m': 1e-6}
    truth = 0.9 * PROFILE.current_stiffness_n_per_a
    masses, runout = procedure.procedure_disturbances('596mg@-140', '559mg@-125', 0.5, 3.0, R, runout_seed)

    def k_i_error(runout_, roll_hz):
        rig = rigs.InProcessRig(PROFILE, masses, runout_, seed=runout_seed, plant_parameters=pp)
        cal = sc.calibrate_stiffness(rig, PROFILE, roll_hz)
        return np.abs(cal.current_stiffness_n_per_a / truth - 1.0)

    at_rest, rolling, no_runout = k_i_error(runout, 0.0), k_i_error(runout, 30.0), k_i_error([], 0.0)
    print(f'runout seed {runout_seed}: |k_i error| at rest {at_rest}, rolling at 30 Hz {rolling}, '
          f'at rest without runout {no_runout}')
    assert np.max(no_runout) <= 0.01
    assert np.max(at_rest) > 0.02            # the runout at the stop angle biases the old method
    assert np.max(rolling) <= 0.01


def test_a_static_mean_spans_whole_revolutions_of_the_rotor_angle():
    """rigs.static_mean: a synchronous signal of any order averages to its offset over the whole revolutions,
    to within what a revolution of 416.7 samples (12.5 kHz / 30 Hz) cannot close: at most one sample's share,
    Σ|a_k|/N of the N averaged samples; too short a record is refused."""
    rate, f = 12500.0, 30.0
    n_rev = rigs.roll_revolutions(f, 0.05)
    assert n_rev == 2
    _, n = rigs.static_mean_steps(PROFILE, 0.15, 0.05, f)
    n += int(0.5 * rate / f)          # half a revolution more: whole revolutions must be picked by the angle
    theta = 2 * math.pi * f * np.arange(n) / rate + 0.4
    signal = 1e-5 + sum(a * np.cos(k * theta + ph) for k, a, ph in ((1, 2e-6, 0.3), (3, 3e-6, 1.0), (7, 1e-6, -2.0)))
    disp = np.column_stack([signal] * 5)
    mean_d, mean_i = rigs.static_mean(disp, 0.1 * disp, theta, f, 0.05)
    bound = 6e-6 / (n_rev * rate / f)
    np.testing.assert_allclose(mean_d, 1e-5, rtol=0, atol=bound)
    np.testing.assert_allclose(mean_i, 1e-6, rtol=0, atol=0.1 * bound)
    assert abs(disp.mean(axis=0)[0] - 1e-5) > 10 * bound     # the plain mean of these rows is not the offset
    with pytest.raises(bal.BalancingRefused, match='too few revolutions'):
        rigs.static_mean(disp[:n // 3], disp[:n // 3], theta[:n // 3], f, 0.05)


# ------------------------------------------------------------------------------- on simulated rigs
MASSES = (('A', 596e-6, -140.0), ('B', 559e-6, -125.0))
# the corners of k_i ±10 %, k_x ±10 %, sensor gain ±5 % (thesis_compressor, 250 Hz), two uniform draws,
# another speed, the case with runout and slow-roll compensation, and thesis_rig's own truth.
DRAWS = [
    ('thesis_compressor', 250.0, +0.10, -0.10, +0.05, 'none'),
    ('thesis_compressor', 250.0, -0.10, +0.10, -0.05, 'none'),
    ('thesis_compressor', 250.0, +0.10, +0.10, -0.05, 'none'),
    ('thesis_compressor', 250.0, 'uniform', 1, None, 'none'),
    ('thesis_compressor', 250.0, -0.10, +0.10, +0.05, 'slow_roll'),
    ('thesis_compressor', 150.0, +0.10, -0.10, -0.05, 'none'),
    ('thesis_rig', 250.0, None, +0.10, +0.05, 'none'),
]


def worst(err):
    """(worst plane's |magnitude error|, worst plane's |angle error| [deg]) of balancing.compare."""
    return max(abs(v['mag_err']) for v in err.values()), max(abs(v['deg_err']) for v in err.values())


def _truth_of(draw):
    name, speed, d_ki, d_kx, d_g, comp = draw
    if d_ki == 'uniform':
        rng = np.random.default_rng(d_kx)
        d_ki, d_kx, d_g = rng.uniform(-0.10, 0.10), rng.uniform(-0.10, 0.10), rng.uniform(-0.05, 0.05)
    pp = {'truth.position_stiffness_n_per_m': f'{100 * d_kx:+.4f}%', 'truth.sensor_gain': 1.0 + d_g,
          'imperfections.sensor.noise_rms_m': 1e-6}
    if d_ki is not None:                     # thesis_rig keeps its calibrated per-channel k_i (truth file)
        pp['truth.current_stiffness_n_per_a'] = f'{100 * d_ki:+.4f}%'
    return pp, d_g


# thesis_rig's ASSUMED keyphasor is seen on the 12.5 kHz control clock (amb_common.angle_sensing): its phase
# reference is good to one step, Ω·T = 7.2° at 250 Hz, and with the drive's steady error (δ = 1e-4: 49.995 steps
# per revolution) the pulse's lateness drifts through that step every 200 revolutions and T̂ of one interval
# alternates between 49 and 50 steps, so the captures do not share one reference: measured 18.7 % / 8.7° (the
# same draw: keyphasor with δ = 0 0.8 % / 1.2°; the ideal sensor with δ 0.9 % / 1.0°; a 1024-count encoder with δ
# 0.9 % / 0.8°).  Real physics of the declared sensor, not a tolerance to widen: kept as an expected failure
# (strict) for the lead to judge (notes of the angle task).
_KEYPHASOR_MISS = pytest.mark.xfail(strict=True, reason='thesis_rig keyphasor on the control clock with delta '
                                    '1e-4: 18.7 % / 8.7 deg (see the comment above)')


@pytest.mark.parametrize('draw', [pytest.param(d, marks=_KEYPHASOR_MISS) if d[0] == 'thesis_rig' else d
                                  for d in DRAWS], ids=[f'{d[0]}-{d[1]:g}-{d[2]}-{d[3]}-{d[4]}-{d[5]}' for d in DRAWS])
def test_self_calibrated_identification_within_2_percent_and_2_degrees(draw):
    """Each self-calibrated ('response') identification within 2 % / 2° of the truth; the nominal one from
    the same captures misses by several % where the sensor gain is off; the stiffness-only one carries the
    sensor-gain error it cannot see (module docstring of self_calibration)."""
    name, speed, *_, comp = draw
    profile = load_profile(name)
    r = profile.correction_radius_m
    masses = [UnbalanceMass(p, m, math.radians(a), r) for p, m, a in MASSES]
    truth = bal.Unbalance.from_masses(masses)
    pp, d_g = _truth_of(draw)
    runout = ([RunoutHarmonic('A', 1, 0.5e-6, 0.7), RunoutHarmonic('B', 1, 0.5e-6, -2.0),
               RunoutHarmonic('A', 3, 3e-6, 0.3), RunoutHarmonic('B', 3, 3e-6, 1.1)] if comp == 'slow_roll' else [])
    rig = rigs.InProcessRig(profile, masses, runout, seed=3, settle_s=0.15, plant_parameters=pp)
    started = time.perf_counter()
    res = procedure.balance_without_trial_weights(rig, profile, speed, 'zorc', compensation=comp,
                                                  revolutions=20, calibration='response')
    wall = time.perf_counter() - started
    assert res.calibration == 'response'
    err = bal.compare(res.identified, truth)
    nominal = bal.compare(res.variants['nominal'], truth)
    stiff = bal.compare(res.variants['stiffness'], truth)
    print(f'{draw}: response {worst(err)}, stiffness {worst(stiff)}, nominal {worst(nominal)}, '
          f'{len(rig.captures)} captures, {wall:.1f} s')
    assert worst(err)[0] <= 0.02 and worst(err)[1] <= 2.0, err
    ideal = name == 'thesis_compressor'        # thesis_rig adds eddy lag, sensor filter, nonlinear force, ...
    if ideal and (abs(d_g) >= 0.04 or comp == 'slow_roll'):
        assert worst(nominal)[0] >= 0.03, nominal          # several % off without the calibration
    if ideal and comp == 'none':
        # the stiffness calibration cannot see the sensor gain: its error is ≈ (g − 1)·mΩ²/(mΩ² + 2k_x)
        w2 = (2 * math.pi * speed) ** 2
        kx = profile.position_stiffness_n_per_m * (1 + float(pp['truth.position_stiffness_n_per_m'][:-1]) / 100)
        expected = d_g * profile.mass_kg * w2 / (profile.mass_kg * w2 + 2 * kx)
        for v in stiff.values():
            assert v['mag_err'] == pytest.approx(expected, abs=0.015), (stiff, expected)
    rep = res.calibration_report
    truth_ki = profile.current_stiffness_n_per_a * (1 + float(pp.get('truth.current_stiffness_n_per_a', '0%')[:-1])
                                                    / 100)
    if 'truth.current_stiffness_n_per_a' in pp:
        # y (weight-loaded) channels within 1 %; the x channels carry the orbit's x/y gain ratio, measured
        # through the 1 µm noise of one 20-revolution capture (σ 0.5–1.1 % per plane): within 3σ = 3 %
        for name, v in rep['stiffness']['current_stiffness_n_per_a'].items():
            assert v == pytest.approx(truth_ki, rel=0.01 if name[0] == 'y' else 0.03), name
    else:                                     # thesis_rig: its own per-channel k_i (x and y magnets differ)
        from amb_plant.truth import plant_parameters_of
        true_ki = plant_parameters_of(profile)['truth.current_stiffness_n_per_a']
        print('  k_i identified', rep['stiffness']['current_stiffness_n_per_a'], 'truth', true_ki)
        for v, t in zip(rep['stiffness']['current_stiffness_n_per_a'].values(), true_ki):
            assert v == pytest.approx(t, rel=0.03)
    assert rep['zorc']['margin'] >= sc.GAIN_MARGIN
    if ideal:                                 # ĝ: the rigid model explains the measured response
        for plane in 'AB':
            assert rep['response']['sensor_gain'][plane] == pytest.approx(1.0 + d_g, abs=0.015)
        assert rep['response']['residual'] < 0.05


def test_the_measured_response_is_the_rigid_model_with_the_sampled_current_lag():
    """On the exact plant (no noise, no mismatch) the injections give M = E·M_model: E's sampling factor
    (0.59° at 250 Hz) is the whole difference; without it M would be off by it."""
    masses = [UnbalanceMass(p, m, math.radians(a), R) for p, m, a in MASSES]
    rig = rigs.InProcessRig(PROFILE, masses, [], settle_s=0.15)
    base = rig.capture(250.0, 'zorc', 10)
    stiffness = sc.fit_stiffness(PROFILE, sc.static_offsets(PROFILE), *_static_data(
        PROFILE, np.full(4, PROFILE.current_stiffness_n_per_a), np.full(2, PROFILE.position_stiffness_n_per_m),
        sc.static_offsets(PROFILE)))
    resp = sc.calibrate_response(rig, PROFILE, 250.0, 'zorc', stiffness, base, 10)
    lag = sc.force_lag(PROFILE, 250.0)
    assert math.degrees(np.angle(lag)) == pytest.approx(0.593, abs=0.01)
    ratio = np.diag(resp.measured) / np.diag(resp.model)          # model includes E
    assert np.max(np.abs(np.abs(ratio) - 1.0)) < 0.005 and np.max(np.abs(np.degrees(np.angle(ratio)))) < 0.2
    assert resp.residual < 0.02
    np.testing.assert_allclose(resp.sensor_gain, 1.0, atol=0.005)


# ------------------------------------------------------- per-bearing, per-channel truth (issue #13's campaign miss)
def _static_data_with_gains(profile, k_i, k_x, gains, offsets):
    """Static means as measured through per-channel sensor gains: the PID holds the *measured* offset o, so the
    rotor sits at o/g_c at each sensor, the bearings where the rigid rotor through both sensor planes puts them,
    and 0 = k_x·x_b + k_i,c·i + W_b·cos θ per channel."""
    w = sc.bearing_weights_n(profile)
    cos_t = [profile.gravity_direction[a] / np.linalg.norm(profile.gravity_direction) for a in sc.CHANNEL_AXIS]
    geom = bal.Geometry.from_profile(profile)
    z_b, z_s = np.array(geom.z_bearing), np.array(geom.z_sensor)
    x = np.array([[o] * 4 for o in offsets])
    i = np.empty_like(x)
    for row, o in enumerate(offsets):
        for axis in ((0, 1), (2, 3)):
            true = np.array([o / gains[c] for c in axis])
            slope = (true[1] - true[0]) / (z_s[1] - z_s[0])
            for c, zb in zip(axis, z_b):
                x_b = true[0] + slope * (zb - z_s[0])
                i[row, c] = -(k_x[sc.CHANNEL_BEARING[c]] * x_b + w[sc.CHANNEL_BEARING[c]] * cos_t[c]) / k_i[c]
    return x, i


def test_the_x_channels_k_i_needs_the_channel_gains():
    """Eq 7 gives an unloaded channel only (k_x/g_x)/k_i, and unequal plane gains tilt the rotor between the
    sensors: with the channel gains every k_i and k_x is exact; assuming equal gains puts g_x/g_y (and the
    tilt) into the x channels' k_i."""
    k_i, k_x = np.array([73.7, 60.3, 73.7, 60.3]), np.array([2.1e5, 2.6e5])
    gains = np.array([0.96, 1.03, 1.04, 0.98])
    offsets = sc.static_offsets(PROFILE)
    data = _static_data_with_gains(PROFILE, k_i, k_x, gains, offsets)
    cal = sc.fit_stiffness(PROFILE, offsets, *data, sensor_gain=gains)
    np.testing.assert_allclose(cal.current_stiffness_n_per_a, k_i, rtol=1e-9)
    np.testing.assert_allclose(cal.position_stiffness_n_per_m, k_x, rtol=1e-9)
    np.testing.assert_allclose(cal.orbit_gain_ratio, gains[2:] / gains[:2], rtol=1e-12)
    equal = sc.fit_stiffness(PROFILE, offsets, *data)
    assert np.max(np.abs(equal.current_stiffness_n_per_a[:2] / k_i[:2] - 1.0)) > 0.05
    # the absolute gains from ĝ = (g_x + g_y)/2 and ρ; the calibrated loop then carries the per-channel truth
    np.testing.assert_allclose(sc.channel_gains(gains[2:] / gains[:2], 0.5 * (gains[:2] + gains[2:])), gains,
                               rtol=1e-12)
    loop = sc.loop_model(PROFILE, 30.0, stiffness=cal)
    exact = LoopModel(PROFILE, 30.0, position_stiffness_n_per_m=k_x, current_stiffness_n_per_a=k_i, sensor_gain=gains)
    np.testing.assert_allclose(loop.ad, exact.ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(loop.c_sensor, exact.c_sensor, rtol=1e-12)


def test_per_channel_loop_model_defaults_to_the_scalar_one_bit_for_bit():
    """LoopModel/RotorModel with no per-bearing values are the profile's, unchanged; with them the plant is the
    simulator's per-bearing truth (amb_plant.plant_model), so the loop is the simulated rig's own."""
    from amb_balancing.rig_calibration import true_loop

    plain, again = LoopModel(PROFILE, 250.0), LoopModel(PROFILE, 250.0, None, None, None)
    assert np.array_equal(plain.ad, again.ad) and np.array_equal(plain.c_sensor, again.c_sensor)
    k_x, k_i, g = [2.1e5, 2.6e5], [73.7, 60.3, 71.0, 62.0], [0.96, 1.03, 1.04, 0.98]
    ours = LoopModel(PROFILE, 250.0, position_stiffness_n_per_m=k_x, current_stiffness_n_per_a=k_i, sensor_gain=g)
    rig = true_loop(PROFILE, {'truth.position_stiffness_n_per_m': k_x, 'truth.current_stiffness_n_per_a': k_i,
                              'truth.sensor_gain': g + [1.0]}, 250.0)
    f = [30.0, 85.0, 250.0]
    np.testing.assert_allclose(ours.responses(f)['S0'], rig.responses(f)['S0'], rtol=1e-9, atol=1e-12)


def test_orbit_gain_ratio_from_the_zero_current_orbit():
    """The 1× orbit of a zero-current capture is a forward circle: |Y/X| is g_y/g_x of each plane."""
    gains = [0.96, 1.03, 1.04, 0.98, 1.0]
    masses = [UnbalanceMass(p, m, math.radians(a), R) for p, m, a in MASSES]
    runout = [RunoutHarmonic('A', 1, 0.5e-6, 0.7), RunoutHarmonic('B', 1, 0.5e-6, -2.0)]
    rig = rigs.InProcessRig(PROFILE, masses, runout, settle_s=0.15,
                            plant_parameters={'truth.sensor_gain': gains,
                                              'truth.position_stiffness_n_per_m': [2.1e5, 2.6e5]})
    rho = sc.orbit_gain_ratio(rig.capture(250.0, 'zorc', 10))
    # within 0.5 %: the ZORC leaves a small 1× current after 0.15 s of settling, unequal on x and y
    np.testing.assert_allclose(rho, [1.04 / 0.96, 0.98 / 1.03], rtol=5e-3)
    with pytest.raises(ValueError, match='zero-current'):
        sc.orbit_gain_ratio(rig.capture(30.0, 'pid', 3))


def _old_calibrated_loop(profile, speed_hz, sensor_gain=None, stiffness=None):
    """The calibrated loop before issue #13's fix: the stiffness profile's mean k_i and k_x, ĝ per plane."""
    ident = sc.stiffness_profile(profile, stiffness) if stiffness is not None else profile
    loop = LoopModel(ident, speed_hz) if sensor_gain is None else LoopModel(
        ident.replace(position_stiffness_n_per_m=ident.position_stiffness_n_per_m * float(np.mean(sensor_gain))),
        speed_hz)
    if sensor_gain is not None:
        g = np.asarray(sensor_gain, dtype=float)
        loop.c_sensor = np.diag([g[0], g[1], g[0], g[1]]) @ loop.c_sensor
    return loop


def test_unequal_bearings_and_channels_the_old_mean_model_misses_and_the_per_channel_one_meets_2_percent(
        monkeypatch):
    """k_i +10 % on A and −10 % on B, k_x −8 % / +8 %, sensor gains 0.96/1.03/1.04/0.98, runout and slow-roll
    compensation: the means of the old calibrated model (and equal x/y gains in eq 7) leave > 2 %; per
    bearing and per channel, on the very same captures, ≤ 2 % and ≤ 2°."""
    masses = [UnbalanceMass(p, m, math.radians(a), R) for p, m, a in MASSES]
    truth = bal.Unbalance.from_masses(masses)
    pp = {'truth.current_stiffness_n_per_a': ['+10%', '-10%'], 'truth.position_stiffness_n_per_m': ['-8%', '+8%'],
          'truth.sensor_gain': [0.96, 1.03, 1.04, 0.98, 1.0], 'imperfections.sensor.noise_rms_m': 0.2e-6}
    runout = [RunoutHarmonic('A', 1, 0.5e-6, 0.7), RunoutHarmonic('B', 1, 0.5e-6, -2.0),
              RunoutHarmonic('A', 3, 3e-6, 0.3), RunoutHarmonic('B', 3, 3e-6, 1.1)]

    def run():
        rig = rigs.InProcessRig(PROFILE, masses, runout, seed=3, settle_s=0.15, plant_parameters=pp)
        res = procedure.balance_without_trial_weights(rig, PROFILE, 250.0, 'zorc', compensation='slow_roll',
                                                      revolutions=20, calibration='response')
        return worst(bal.compare(res.identified, truth)), res

    new, res = run()
    with monkeypatch.context() as m:
        m.setattr(sc, 'orbit_gain_ratio', lambda capture: np.ones(2))
        m.setattr(sc, 'loop_model', _old_calibrated_loop)
        old, _ = run()
    print(f'old (means, equal x/y gains) {old}, new (per bearing, per channel) {new}')
    assert old[0] > 0.02
    assert new[0] <= 0.02 and new[1] <= 2.0
    k_i = res.calibration_report['stiffness']['current_stiffness_n_per_a']
    np.testing.assert_allclose(list(k_i.values()), PROFILE.current_stiffness_n_per_a * np.array([1.1, 0.9, 1.1, 0.9]),
                               rtol=0.015)
