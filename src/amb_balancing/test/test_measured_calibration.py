"""The measured calibration (issue #24 item 1): identification on a measured map.

Oracles, none of them the code path under test:
* the simulated plant's exact linear loop (amb_balancing.rig_calibration.true_loop: the plant's own
  discretisation with eddy lag, bending mode, true stiffness per channel, anti-alias filter, true gains):
  its coil-current-to-sensor channel map C = P·P_i⁻¹ at the capture's speed, what an injection must measure;
* the plant's continuous model (amb_plant.plant_model.PlantModel) for the bending-mode correction;
* the plant truth (k_i per channel) for the axis ratio; rig_calibration.S0Model's peaks for the S0 peaks.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from amb_balancing import balancing as bal
from amb_balancing import capture_rule as cr
from amb_balancing import procedure, rigs
from amb_balancing import self_calibration as sc
from amb_balancing.rig_calibration import S0Model, true_loop
from amb_common.disturbances import RunoutHarmonic, UnbalanceMass
from amb_common.profiles import load_profile
from amb_plant.truth import checked_plant_parameters

MASSES = (('A', 596e-6, -140.0), ('B', 559e-6, -125.0))
# thesis_rig with its own calibrated truth; thesis_compressor with a rig 20 % off its nominal model
RIGS = {
    'thesis_rig': ('thesis_rig', {}),
    # thesis_rig with its x magnets ±15 % off the y ones (its own truth has one magnet, Table 2.2's, everywhere)
    'thesis_rig_xy': ('thesis_rig', {'truth.current_stiffness_n_per_a': [77.0, 57.0, 67.0, 67.0]}),
    'off_by_20': ('thesis_compressor', {'truth.current_stiffness_n_per_a': [53.6, 80.4, 56.0, 78.0],
                                        'truth.position_stiffness_n_per_m': [2.86e5, 1.90e5],
                                        'truth.sensor_gain': [1.04, 0.97, 0.99, 1.03, 1.0]}),
}


def _rig(name, noise_m=0.3e-6, runout=True, seed=4, linear_force=False, ideal_angle=False):
    """``linear_force``: thesis_rig's magnets with the linearised force law.  The exact linear loop is the
    plant linearised at zero control current; the rig's loaded (y) magnets carry the weight's current i_w, which
    stiffens them by (i_w/i_0)² (F ∝ (i_0 + i)²/(g_0 − x)² − (i_0 − i)²/(g_0 + x)²: ∂F/∂x = 4k(i_0² + i²)/g_0³),
    a real effect the injections measure and that oracle does not have.  ``ideal_angle``: the exact rotor angle
    instead of the profile's sensor (thesis_rig's keyphasor on the control clock gives each capture of a few
    hundred revolutions its own 1× reference, up to Ω·T = 7.2° at 250 Hz, so a difference of two captures
    carries the unbalance response's rotation: not the loop, which the oracle is about)."""
    from amb_common.angle_sensing import with_angle_sensor
    profile_name, extra = RIGS[name]
    profile = load_profile(profile_name)
    if ideal_angle:
        profile = with_angle_sensor(profile)
    extra = dict(extra, **({'imperfections.bearing_force.nonlinear': False} if linear_force else {}))
    pp = checked_plant_parameters(profile, {**extra, 'imperfections.sensor.noise_rms_m': [noise_m] * 5})
    r = profile.correction_radius_m
    masses = [UnbalanceMass(p, m, math.radians(a), r) for p, m, a in MASSES]
    harmonics = [RunoutHarmonic('A', 1, 0.5e-6, 0.7), RunoutHarmonic('B', 1, 0.5e-6, -2.0),
                 RunoutHarmonic('A', 3, 2e-6, 0.3), RunoutHarmonic('B', 3, 2e-6, 1.1)] if runout else []
    return profile, pp, masses, rigs.InProcessRig(profile, masses, harmonics, seed=seed, settle_s=0.3,
                                                  plant_parameters=pp)


def exact_current_to_sensor(profile, pp, speed_hz) -> np.ndarray:
    """C (4×4 channel phasors): the simulated plant's measured sensor per sampled coil current at speed_hz,
    P·P_i⁻¹ of its exact linear loop (P, P_i: command to sensor reading / to coil current)."""
    loop = true_loop(profile, pp, speed_hz)
    z = np.exp(2j * math.pi * speed_hz * profile.control_period_s)
    x = np.linalg.solve(z * np.eye(loop.ad.shape[0]) - loop.ad, loop.bd)
    current = np.zeros((4, loop.ad.shape[0]))
    current[:, 8:12] = np.eye(4)          # the coil-current states keep rotor_model's places (true_loop)
    return (loop.c_sensor @ x) @ np.linalg.inv(current @ x)


# thesis_rig's own magnets are Table 2.2's (its S0 peaks come from the fitted latency), so at the PID slow roll its
# nominal map is within the current reading's noise of the exact one: there the x/y-magnet variant tells them apart
MAP_CASES = [('thesis_rig', 250.0, 'zorc'), ('thesis_rig_xy', 20.0, 'pid'), ('off_by_20', 250.0, 'zorc'),
             ('off_by_20', 20.0, 'pid')]


@pytest.mark.parametrize('name, speed_hz, control', MAP_CASES, ids=[f'{n}-{f:g}-{c}' for n, f, c in MAP_CASES])
def test_the_measured_map_is_the_exact_loop_response_within_its_noise(name, speed_hz, control):
    """Two forward-circle injections (zero-current at the balancing speed, the PID at a slow roll): the
    measured sensor changes equal the exact plant's C·ΔI for the measured current changes, to within the
    capture's own standard error, where the nominal model misses by far more."""
    profile, pp, _, rig = _rig(name, linear_force=True, ideal_angle=True)
    length = cr.CaptureLength(60)
    base = rig.capture(speed_hz, control, 60, label='base')
    amp = sc.injection_amplitude_m(profile, speed_hz, 'pid' if control == 'pid' else 'zero_current')
    inj = sc.measure_current_response(rig, speed_hz, control, base, amp, length)
    speed = float(np.mean([c.speed_hz for c in inj.captures]))
    exact = exact_current_to_sensor(profile, pp, speed) @ inj.di_channels
    nominal_loop = bal.LoopModel(profile, speed)
    z = nominal_loop.z_of([speed])[0]
    xn = np.linalg.solve(z * np.eye(12) - nominal_loop.ad, nominal_loop.bd)
    nominal = (nominal_loop.c_sensor @ xn) @ np.linalg.inv(nominal_loop.c_current @ xn) @ inj.di_channels
    c_exact = exact_current_to_sensor(profile, pp, speed)
    err = np.abs(inj.ds_channels - exact)
    # the standard error of each difference: the injection capture's and the base capture's (harmonic fit) of the
    # displacement, and of the current through C (the current reading's ripple and noise: capture_rule's σ_c of
    # the current overstates its 1× error, so this bound is conservative there)
    se_s = np.array([np.hypot(c.displacement_stderr[0, :4], base.displacement_stderr[0, :4]) for c in inj.captures]).T
    se_i = np.array([np.hypot(c.current_stderr[0, :4], base.current_stderr[0, :4]) for c in inj.captures]).T
    se = np.sqrt(se_s ** 2 + (np.abs(c_exact) @ se_i) ** 2)
    scale = float(np.sqrt(np.mean(np.abs(inj.ds_channels) ** 2)))
    rel = float(np.sqrt(np.mean(err ** 2))) / scale
    rel_nominal = float(np.sqrt(np.mean(np.abs(inj.ds_channels - nominal) ** 2))) / scale
    print(f'{name} {speed_hz:g} Hz {control}: measured vs exact {100 * rel:.3f} %, nominal {100 * rel_nominal:.1f} %, '
          f'max |error|/σ {np.max(err / (math.sqrt(2) * se)):.2f}')
    # each component within 5σ (Re and Im each σ: |error| ≤ 5·√2·σ), plus 0.3 % of the signal for what the
    # linear model leaves out (the force law's curvature over 5 % of the clearance, the speed wander)
    bound = 5.0 * math.sqrt(2.0) * se + 3e-3 * scale
    assert np.all(err <= bound), (err, se)
    # the nominal model's map would fail the same test (the test can tell a wrong map)
    assert not np.all(np.abs(inj.ds_channels - nominal) <= bound), (rel, rel_nominal)


@pytest.mark.parametrize('linear_force', [True, False])
def test_the_axis_ratio_is_the_plant_truths(linear_force):
    """k_i,x/k_i,y per bearing from the zero-current injections (Injections.axis_ratio) equals the truth's
    (thesis_rig with x magnets ±15 % off the y ones), without any sensor gain.

    The premise (one rotor map for both axes) holds for the forward part of the force; the backward part,
    b = |k_x − k_y|/(k_x + k_y) of it (7 % on bearing A), sees the tilt inertia I_r + I_z instead of
    I_r − I_z, a relative difference 2·I_z/(I_r − I_z) (7.2 %), so the ratio is good to about 2·b·that
    (1 %) plus its noise; the rig's nonlinear magnets add the loaded axis' stiffening ((i_w/i_0)², _rig),
    ≈ 0.1 % here."""
    profile, pp, _, rig = _rig('thesis_rig_xy', runout=False, linear_force=linear_force)
    from amb_plant.simulator import PlantSimulator
    truth = PlantSimulator(profile, plant_parameters=pp, initial_state='centred').truth.current_stiffness_n_per_a
    base = rig.capture(250.0, 'zorc', 60)
    inj = sc.measure_current_response(rig, 250.0, 'zorc', base, sc.injection_amplitude_m(profile, 250.0),
                                      cr.CaptureLength(60))
    rho = sc.orbit_gain_ratio(base)
    ratio = inj.axis_ratio(rho)
    expected = np.array([truth[0] / truth[2], truth[1] / truth[3]])
    b = np.abs(expected - 1.0) / (expected + 1.0)
    tilt = 2.0 * profile.inertia_polar_kgm2 / (profile.inertia_radial_kgm2 - profile.inertia_polar_kgm2)
    print('axis ratio', ratio, 'truth', expected, 'misfit', inj.axis_ratio_misfit(rho), 'bound', 2 * b * tilt)
    # the two planes are coupled (the maps are 2×2 over both bearings): the larger b bounds both
    np.testing.assert_array_less(np.abs(ratio / expected - 1.0), 2.0 * b.max() * tilt + 2e-3)
    assert abs(expected[0] - 1.0) > 0.1      # the premise of the test: the x and y magnets differ


def test_modal_correction_is_the_plants_own_difference():
    """balancing.modal_correction against the simulated plant's continuous model (PlantModel with the
    profile's bending mode, the coils held at zero current): sensor response to the unbalance minus that to
    the bearing forces of the same rigid generalised force, per bearing-force-equivalent."""
    from amb_plant.simulator import PlantSimulator

    profile = load_profile('thesis_rig')
    model = PlantSimulator(profile, initial_state='centred').model
    g = bal.Geometry.from_profile(profile)
    for speed in (150.0, 250.0):
        w = 2.0 * math.pi * speed
        a, b = model.continuous_matrices(w)
        keep = [i for i in range(model.n_states) if i not in (8, 9, 10, 11)]    # zero coil current
        a, b = a[np.ix_(keep, keep)], b[keep]
        c = model.sensor_output[:4][:, keep]
        resp = c @ np.linalg.solve(1j * w * np.eye(len(keep)) - a, b)
        d = np.zeros((2, 2), dtype=complex)
        for j in range(2):                  # a bearing-force-equivalent of 1 N (forward) at bearing j
            f_eq = np.eye(2)[j]
            u = np.linalg.solve(g.t_correction, g.t_bearing @ f_eq)        # Ω²·U on the correction planes
            q = np.zeros(b.shape[1], dtype=complex)
            for p, zc in enumerate(g.z_correction):      # the rigid generalised force and the modal one
                q[5:9] += u[p] * np.array([1.0, -1j, 1j * zc, zc])
                shapes = model.correction_shapes()[:, p]
                for k in range(shapes.size):
                    q[model.modal_input + 2 * k] += shapes[k] * u[p]
                    q[model.modal_input + 2 * k + 1] += -1j * shapes[k] * u[p]
            fb = np.zeros(b.shape[1], dtype=complex)
            fb[model.force_input:model.force_input + 4] = bal.channel_phasors(f_eq)
            d[:, j] = bal.forward_phasors(resp @ (q - fb))
        mine = bal.modal_correction(profile, speed)
        print(speed, np.abs(mine), np.abs(d))
        np.testing.assert_allclose(mine, d, rtol=0.03, atol=1e-3 * np.abs(d).max())
        assert np.abs(d).max() > 1e-9       # the mode is there
    assert not np.any(bal.modal_correction(load_profile('thesis_compressor'), 250.0))   # no modes: none


def test_s0_peaks_are_the_s0_models():
    """balancing.loop_resonances' S0 peaks (the MIMO loop's diagonal, at rest) against rig_calibration's
    S0Model peaks of the same nominal plant (its own bounded maximisation)."""
    for name in ('thesis_compressor', 'flywheel'):
        profile = load_profile(name)
        ours = {n.split()[-1]: f for n, f, _ in bal.loop_resonances(bal.LoopModel(profile, 0.0)) if 'S0' in n}
        theirs = S0Model(profile, None).peaks()
        for ch, f in ours.items():
            assert f == pytest.approx(theirs[ch][1], rel=0.01), (name, ch, f, theirs[ch])


def test_a_speed_near_an_s0_peak_or_a_loop_mode_is_refused_naming_it():
    loop = bal.LoopModel(load_profile('thesis_compressor'), 0.0)
    peaks = [(n, f) for n, f, _ in bal.loop_resonances(loop)]
    name, f = next((n, f) for n, f in peaks if 'S0 peak' in n)
    with pytest.raises(bal.BalancingRefused) as exc:
        bal.check_clear_of_loop(loop, f * 1.02, 0.05, 'slow-roll speed')
    assert exc.value.code == 'resonance' and 'S0 peak of channel' in exc.value.reason
    mode = next(f for n, f in peaks if n == 'loop mode')
    with pytest.raises(bal.BalancingRefused, match='loop mode at'):
        bal.check_clear_of_loop(loop, mode, 0.01)
    bal.check_clear_of_loop(loop, 250.0, 0.2)


def test_the_automatic_slow_roll_keeps_clear_of_the_calibrated_loop():
    """procedure.auto_slow_roll_hz: 30 Hz on the nominal thesis loop (S0 peak 98 Hz); on a loop whose k_i is
    that of thesis_rig's truth −10 % (peaks at 33–45 Hz) below every mode and peak by the margin."""
    profile = load_profile('thesis_rig')
    assert procedure.auto_slow_roll_hz(bal.LoopModel(profile, 30.0)) == 30.0
    loop = bal.LoopModel(profile, 30.0, current_stiffness_n_per_a=0.9 * np.array([44.29, 40.62, 38.09, 38.35]))
    f = procedure.auto_slow_roll_hz(loop)
    lowest = min(fn for _, fn, _ in bal.loop_resonances(loop))
    assert f < 30.0 and f <= 0.8 * lowest
    bal.check_clear_of_loop(loop, f, 0.2)


def test_measured_rows_belong_to_a_capture_at_the_wandering_speed():
    """A drive's speed wander keeps a capture's mean speed off the commanded one (thesis_rig: 249.98 Hz): the
    rows keyed by the commanded speed are still its (they were dropped silently before, the model used)."""
    rows = {250.0: 'a', 30.0: 'b'}
    assert bal.measured_speed(rows, 249.98) == [250.0] and bal.measured_speed(rows, 30.003) == [30.0]
    assert bal.measured_speed(rows, 240.0) == []


@pytest.mark.parametrize('name, ideal_angle', [('thesis_rig', True), ('thesis_rig', False), ('off_by_20', False)])
def test_measured_identification_within_2_percent_with_slow_roll(name, ideal_angle):
    """The whole procedure, calibration 'measured', slow-roll runout compensation (0.5 µm 1× runout): within
    2 % / 2° of the truth on thesis_rig (with the exact angle) and on the rig 20 % off its model, where the
    nominal model misses.  With thesis_rig's keyphasor on the control clock the 1× reference of a run is
    good to ±Ω·T/2 only (self_calibration.angle_reference centres it): the angle error is bounded by that."""
    profile, pp, masses, rig = _rig(name, noise_m=1e-6, ideal_angle=ideal_angle)   # the campaign's noise
    truth = bal.Unbalance.from_masses(masses)
    res = procedure.balance_without_trial_weights(rig, profile, 250.0, 'zorc', 'slow_roll', None,
                                                  revolutions=None, calibration='measured')
    err = bal.compare(res.identified, truth)
    worst = max(e['vec_err'] for e in err.values()), max(abs(e['deg_err']) for e in err.values())
    others = {k: max(e['vec_err'] for e in bal.compare(v, truth).values()) for k, v in res.variants.items()
              if k in ('nominal', 'response')}
    print(name, ideal_angle, 'measured', worst, others, 'slow roll', res.calibration_report.get('slow_roll_hz'))
    assert 'slow_roll_response' in res.calibration_report
    if name == 'thesis_rig' and not ideal_angle:
        half_step_deg = math.degrees(math.pi * 250.0 * profile.control_period_s)       # Ω·T/2
        assert worst[1] <= half_step_deg + 1.0, err
        return
    assert worst[0] <= 0.02 and worst[1] <= 2.0, err
    if name == 'off_by_20':
        assert others['nominal'] > 2 * worst[0]


def test_a_bad_injection_is_refused_before_the_run():
    """An injection that would saturate the amplifier (current or, with a declared coil, voltage) or move the
    rotor by more than 20 % of the clearance: refused naming it, before any capture."""
    profile, _, _, rig = _rig('thesis_rig', runout=False)
    cases = [(6.0, 'would saturate the amplifier'), (4.0, 'V of the 50 V supply'),
             (0.5, 'would move the rotor by')]      # 0.5 A at the PID slow roll: ~130 µm
    for current, words in cases:
        with pytest.raises(bal.BalancingRefused) as exc:
            procedure.balance_without_trial_weights(rig, profile, 250.0, 'zorc', 'slow_roll', 30.0,
                                                    calibration='measured', injection_current_a=current)
        assert exc.value.code == 'injection' and words in exc.value.reason, exc.value.reason
    assert rig.captures == [] and rig.n_captures == 0
    with pytest.raises(bal.BalancingRefused, match='at least 2 distinct speeds'):
        procedure.balance_without_trial_weights(rig, profile, 250.0, 'zorc', 'multi_speed', 30.0,
                                                calibration='measured', runout_speeds_hz=[250.0])
    assert rig.n_captures == 0
    out = sc.check_injection(profile, 250.0, sc.injection_current_a(profile, 250.0))
    assert out['displacement_m'] <= 0.05 * profile.backup_clearance_m * (1 + 1e-9)
