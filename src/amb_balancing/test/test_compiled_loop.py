"""The compiled whole loop (amb_balancing.compiled_loop) is bit-identical to the per-step path, on thesis_rig with
every imperfection on (noise, anti-alias filter, voltage-limited amplifier, eddy lag, nonlinear force, drive ripple
and jitter, bending mode, calibrated truth) plus broadband and tonal bearing forces, from rest on the backup
bearings (touchdown/lift-off events, contact sub-steps) through a spin-up (ramp discretisations) to speed, for
PID alone and for every compiled plug-in, the cross-feedback (a command plug-in) and the sensorless controller
(speed estimator + SpeedHold feeding the plug-ins, speed_ramp.SensorlessController) on a ramp and a speed jump.
The graph side of the identity is test/test_fidelity_graph.py and
test/test_graph_foundation.py."""
import numpy as np
import pytest

from amb_balancing import compiled_loop
from amb_balancing.closed_loop import run_closed_loop
from amb_balancing.rigs import forward_injection
from amb_common.angle_sensing import with_angle_sensor
from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
from amb_common.profiles import load_profile
from amb_controller.core import ControllerCore
from amb_controller.cross_feedback import build_cross_feedback
from amb_controller.excitation import build_excitation
from amb_controller.plugins import build_plugins
from amb_plant.simulator import PlantDiverged, PlantSimulator

FIELDS = ('step', 'displacement_m', 'true_displacement_m', 'currents_a', 'command_a', 'angle_rad', 'revolutions',
          'speed_hz', 'pulse_count', 'last_pulse_step')
FORCES = {'imperfections.forces.frequencies_hz': [123.0], 'imperfections.forces.amplitudes_n': [1.0],
          'imperfections.forces.phases_deg': [0.0], 'imperfections.forces.channels': ['ya'],
          'imperfections.forces.broadband_rms_n': 0.2}
AMPLIFIER = {'imperfections.amplifier.command_delay_s': [1.3e-4, 8e-5, 2.2e-4, 0.0, 1e-4],
             'imperfections.amplifier.back_emf': True, 'imperfections.amplifier.hysteresis_band_a': 0.15,
             'imperfections.current_sensor.shunt_ohm': 0.031, 'imperfections.current_sensor.gain': [8.2, 10.0],
             'imperfections.current_sensor.adc_range_v': 10.0,
             'imperfections.current_sensor.noise_rms_a': [2.4e-3, 2.4e-3, 1e-3, 2.4e-3, 2e-3],
             'imperfections.current_sensor.lowpass_corner_hz': 3000.0}
CASES = {
    'pid': {},
    'zorc': {'suppression.method': 'zorc', 'suppression.enable_after_s': 0.02},
    'crc': {'suppression.method': 'crc', 'suppression.crc.gain': 0.1},
    'notch': {'suppression.method': 'notch'},
    'lms': {'suppression.method': 'lms', 'suppression.lms.variant': 'eq17'},
    'zorc+excitation': {'suppression.method': 'zorc', 'excitation.channel': 'xb', 'excitation.amplitude_m': 1e-6,
                        'excitation.frequency_hz': [77.0, 301.0], 'excitation.start_s': 0.05},
    # the response calibration's captures (amb_balancing.self_calibration): ZORC + a forward x/y injection, 3 plug-ins
    'zorc+forward_injection': {'suppression.method': 'zorc', 'forward_injection': 1},
    'cross_feedback': {'cross_feedback': True},
    'zorc+cross_feedback': {'suppression.method': 'zorc', 'cross_feedback': True},
    # the amplifier's own dynamics on top of thesis_rig's voltage limit: a command latency, whole and fractional
    # periods per channel (a FIFO of commands in the plant), the back-EMF of the moving rotor, the hysteresis ripple;
    # the current sensor's chain, noise (its own stream, in the noise block) and low-pass
    'zorc+amplifier': {'suppression.method': 'zorc', 'plant': AMPLIFIER},
    # the declared angle sensors with their jitter (amb_common.angle_sensing), the drive's steady speed error, the
    # set-speed timing
    'encoder+crc': {'suppression.method': 'crc', 'suppression.crc.gain': 0.1,
                    'angle_sensor': {'kind': 'encoder', 'counts_per_rev': 256, 'speed_window_s': 0.003,
                                     'edge_jitter_s': 3e-6}},
    'keyphasor+zorc@set_speed+steady_error': {
        'suppression.method': 'zorc', 'suppression.timing': 'set_speed', 'suppression.set_speed_hz': 240.0,
        'steady_error': 3e-4,
        'angle_sensor': {'kind': 'keyphasor', 'pulse_angle_deg': 15.0, 'pulse_jitter_s': 4e-6,
                         'average_revolutions': 3, 'min_speed_hz': 10.0}},
    'keyphasor+lms': {'suppression.method': 'lms', 'suppression.lms.variant': 'eq17',
                      'angle_sensor': {'kind': 'keyphasor', 'pulse_jitter_s': 4e-6, 'min_speed_hz': 10.0}},
}


@pytest.fixture(scope='module')
def profile():
    return load_profile('thesis_rig')


def build(profile, params, seed=5):
    speed = SpeedSchedule([0.0, 0.05, 0.15], [0.0, 0.0, 240.0])
    dist = Disturbances(masses=[UnbalanceMass('A', 3e-4, 0.5, profile.correction_radius_m),
                                UnbalanceMass('B', 2e-4, 3.5, profile.correction_radius_m)],
                        runout=[RunoutHarmonic('A', 1, 2e-6, 0.7), RunoutHarmonic('B', 3, 1e-6, 1.7)], speed=speed)
    if 'angle_sensor' in params:
        profile = with_angle_sensor(profile, **params['angle_sensor'])
    plant_parameters = {**FORCES, **params.get('plant', {})}
    if 'steady_error' in params:
        plant_parameters['imperfections.speed.steady_error_fraction'] = params['steady_error']
    plant = PlantSimulator(profile, dist, seed=seed, initial_state='resting', plant_parameters=plant_parameters)
    core = ControllerCore(profile)
    suppression = {k: v for k, v in params.items() if k.startswith('suppression.')}
    if suppression:
        suppression.setdefault('suppression.design_speeds_hz', [240.0])
        core.error_plugins.extend(build_plugins(profile, suppression)[0])
    excitation = {k: v for k, v in params.items() if k.startswith('excitation.')}
    if excitation:
        core.error_plugins.extend(build_excitation(profile, excitation, record=True)[0])
    if params.get('forward_injection'):
        core.error_plugins.extend(forward_injection(profile, 240.0, params['forward_injection'], 1e-6))
    if params.get('cross_feedback'):
        core.command_plugins.append(build_cross_feedback(profile))
    return plant, core


def run_both(profile, params, decimate=1, chunks=(3000,)):
    out = []
    for compiled in (False, True):
        plant, core = build(profile, params)
        records = [run_closed_loop(plant, core, n, decimate=decimate, compiled=compiled) for n in chunks]
        out.append((plant, core, records))
    return out


@pytest.mark.parametrize('case', list(CASES))
def test_compiled_loop_is_bit_identical_to_the_per_step_path(profile, case):
    (p_plant, p_core, p_recs), (c_plant, c_core, c_recs) = run_both(profile, CASES[case], chunks=(1700, 1300))
    assert compiled_loop.unsupported(c_core) == ''
    if 'forward_injection' in CASES[case]:
        assert len(c_core.error_plugins) == 3
    for p_rec, c_rec in zip(p_recs, c_recs):
        for field in FIELDS:
            assert np.array_equal(getattr(p_rec, field), getattr(c_rec, field)), field
    # and the state both leave behind: plant, events, controller, plug-ins
    assert np.array_equal(p_plant.state, c_plant.state) and p_plant.step_index == c_plant.step_index == 3000
    assert np.array_equal(p_plant.max_penetration_m, c_plant.max_penetration_m)
    p_events, c_events = p_plant.take_events(), c_plant.take_events()
    assert [(e.kind, e.step, e.channel, e.value) for e in p_events] == [(e.kind, e.step, e.channel, e.value)
                                                                        for e in c_events]
    assert {e.kind for e in c_events} >= {'liftoff'}      # the run starts on the backup bearings
    for name in ('integral', 'derivative', 'previous_error', 'pending_output'):
        assert np.array_equal(getattr(p_core.pid, name), getattr(c_core.pid, name)), name
    # the angle sensor's and its reader's state
    assert np.array_equal(p_core.angle_reader.state, c_core.angle_reader.state)
    for name in ('st', 'ring', 'pending', 'pos'):
        assert np.array_equal(getattr(p_plant.angle_sensor, name), getattr(c_plant.angle_sensor, name)), name
    if 'angle_sensor' in CASES[case]:
        assert c_recs[-1].pulse_count[-1] > 20
    for p_plugin, c_plugin in zip(p_core.error_plugins, c_core.error_plugins):
        inner_p = getattr(p_plugin, 'plugin', p_plugin)
        inner_c = getattr(c_plugin, 'plugin', c_plugin)
        for a, b in zip(inner_p.compiled_pack()[1:], inner_c.compiled_pack()[1:]):
            assert np.array_equal(a, b)
        if hasattr(inner_p, 'recorded') and inner_p.record:
            for a, b in zip(inner_p.recorded(), inner_c.recorded()):
                assert len(a) > 0 and np.array_equal(a, b)
    assert len(p_core.command_plugins) == len(c_core.command_plugins) == int('cross_feedback' in case)
    for p_plugin, c_plugin in zip(p_core.command_plugins, c_core.command_plugins):
        for a, b in zip(p_plugin.compiled_pack(), c_plugin.compiled_pack()):
            assert np.array_equal(a, b)
    # the plug-in really acted (its correction reached the command)
    if case != 'pid':
        bare_params = {k: v for k, v in CASES[case].items() if k in ('angle_sensor', 'steady_error')}
        _, bare = build(profile, bare_params)
        plant, _ = build(profile, bare_params)
        ref = run_closed_loop(plant, bare, 3000)
        assert not np.array_equal(ref.command_a, np.concatenate([r.command_a for r in c_recs]))


def test_decimated_and_unrecorded_runs_match(profile):
    (_, _, (p_rec,)), (_, _, (c_rec,)) = run_both(profile, CASES['zorc'], decimate=7)
    for field in FIELDS:
        assert np.array_equal(getattr(p_rec, field), getattr(c_rec, field)), field
    plant, core = build(profile, CASES['zorc'])
    assert run_closed_loop(plant, core, 3000, record=False) is None
    reference, _ = run_both(profile, CASES['zorc'])
    assert np.array_equal(plant.state, reference[0].state)


def test_a_fault_and_a_divergence_are_handled_as_per_step(profile):
    """A non-finite state: the sensors read NaN (the controller latches the fault and commands zero) and the guard
    ends the run: the same fault reason, PlantDiverged and events in both paths."""
    results = []
    for compiled in (False, True):
        plant, core = build(profile, {})
        plant.state[0] = np.nan                 # the sensors read NaN from the first step on
        try:
            run_closed_loop(plant, core, 50, compiled=compiled)
            outcome = 'ran'
        except PlantDiverged as exc:
            outcome = (exc.event.step, exc.event.description)
        results.append((outcome, core.fault_reason, plant.step_index, [e.kind for e in plant.take_events()]))
    assert results[0] == results[1]
    assert 'non-finite displacement' in results[1][1] and results[1][0] != 'ran'


def test_a_command_plugin_falls_back_to_the_per_step_path_and_says_so(profile, capsys):
    plant, core = build(profile, {})

    class Passive:
        name = 'passive'

        def update(self, displacement_m, angle_rad, speed_hz):
            return np.zeros(5)

        def reset(self):
            pass

    core.command_plugins.append(Passive())
    assert 'passive' in compiled_loop.unsupported(core)
    compiled_loop._announced.clear()
    run_closed_loop(plant, core, 20)
    assert 'not compiled: command plug-ins (passive)' in capsys.readouterr().err


# ------------------------------------------------------------------ the sensorless controller (speed_ramp)
SENSORLESS_FIELDS = FIELDS + ('fed_speed_hz', 'estimate_hz', 'raw_estimate_hz', 'estimate_locked',
                              'estimate_bandwidth_hz')
# (speed schedule times [s], speeds [Hz]) of each case; 12.5 kHz, so 0.4 s = 5000 steps
SPEEDS = {'ramp': ([0.0, 0.12, 0.32, 0.4], [150.0, 150.0, 155.0, 155.0]),
          'jump': ([0.0, 0.2, 0.2 + 4e-5, 0.4], [150.0, 150.0, 140.0, 140.0])}
TILT_RAD = 1e-4
CF_SCALE = 0.1
SENSORLESS = {
    # case: (speed profile, estimator method, speed source, error plug-in parameters)
    'fll_ramp': ('ramp', 'fll', 'estimator', {}),
    # ZORC timed by the estimator's speed (thesis_rig's own set-speed timing would hold the delay line at 150 Hz
    # through the jump).  Its gain: the rig's exact bound at 140-150 Hz is 0.12-0.15 with the fitted latency (the
    # nominal model's 0.32-0.38), and above ~0.03 the ZORC, whose delay line follows the estimate, shapes the
    # displacement the FLL locks on until it loses lock (0.04: never relocks after the jump; 0.02 relocks)
    'fll_jump_zorc': ('jump', 'fll', 'estimator', {'suppression.method': 'zorc', 'suppression.zorc.gain': 0.02,
                                                   'suppression.timing': 'angle'}),
    'notch_ramp_encoder': ('ramp', 'notch', 'encoder', {}),
}


def build_sensorless(profile, case, seed=5):
    from amb_balancing.speed_ramp import SensorlessController
    from amb_controller.speed_estimation import SpeedEstimator, tilt_runout
    speeds, method, source, params = SENSORLESS[case]
    times, hz = SPEEDS[speeds]
    dist = Disturbances(masses=[UnbalanceMass('A', 3e-4, 0.5, profile.correction_radius_m)],
                        runout=tilt_runout(profile, TILT_RAD, 1.0) + [RunoutHarmonic('B', 3, 1e-6, 1.7)],
                        speed=SpeedSchedule(times, hz))
    plant = PlantSimulator(profile, dist, seed=seed, initial_state='centred', plant_parameters=FORCES)
    core = ControllerCore(profile)
    if params:
        core.error_plugins.extend(build_plugins(profile, {**params, 'suppression.design_speeds_hz': [150.0]})[0])
    # the paper's gain scale (A/m per controller unit) is the pump's; here the rig's own radial kp, so that the
    # cross-feedback's current is of the PID's order
    core.command_plugins.append(build_cross_feedback(profile, {'gain_scale_a_per_m': CF_SCALE * profile.radial_pid.kp}))
    # short averages and holds, and a wider notch than the seed's, so that the estimator locks within 0.1 s
    estimator = SpeedEstimator(profile, {'method': method, 'initial_speed_hz': 148.0, 'fll.hold_s': 0.02,
                                         'hold_s': 0.05, 'average_s': 0.02, 'epsilon': 20.0, 'k_e': 10.0})
    return plant, SensorlessController(core, estimator, source)


@pytest.mark.parametrize('case', list(SENSORLESS))
def test_the_sensorless_controller_is_bit_identical_to_the_per_step_path(profile, case):
    """Speed estimator (FLL or the seed's notch) + SpeedHold + cross-feedback (+ ZORC) on thesis_rig with every
    imperfection: a ramp, a jump that unlocks the estimator (SpeedHold extrapolates) and relocks, the estimator
    fed by the encoder; two calls; every record field and every kernel's state equal afterwards."""
    runs = []
    for compiled in (False, True):
        plant, ctrl = build_sensorless(profile, case)
        records = [run_closed_loop(plant, ctrl, n, compiled=compiled) for n in (2300, 2700)]
        runs.append((plant, ctrl, records))
    (p_plant, p_ctrl, p_recs), (c_plant, c_ctrl, c_recs) = runs
    assert compiled_loop.unsupported(c_ctrl) == ''
    for p_rec, c_rec in zip(p_recs, c_recs):
        for field in SENSORLESS_FIELDS:
            assert np.array_equal(getattr(p_rec, field), getattr(c_rec, field), equal_nan=True), field
    assert np.array_equal(p_plant.state, c_plant.state) and p_plant.step_index == c_plant.step_index == 5000
    assert [(e.kind, e.step, e.channel) for e in p_plant.take_events()] == [(e.kind, e.step, e.channel)
                                                                            for e in c_plant.take_events()]
    for name in ('integral', 'derivative', 'previous_error', 'pending_output'):
        assert np.array_equal(getattr(p_ctrl.core.pid, name), getattr(c_ctrl.core.pid, name)), name
    for a, b in zip(p_ctrl.core.command_plugins[0].compiled_pack(), c_ctrl.core.command_plugins[0].compiled_pack()):
        assert np.array_equal(a, b)
    for p_plugin, c_plugin in zip(p_ctrl.core.error_plugins, c_ctrl.core.error_plugins):
        for a, b in zip(p_plugin.compiled_pack()[1:], c_plugin.compiled_pack()[1:]):
            assert np.array_equal(a, b)
    for a, b in zip(p_ctrl.estimator.compiled_pack(), c_ctrl.estimator.compiled_pack()):
        assert np.array_equal(a, b)
    assert np.array_equal(p_ctrl.hold.compiled_pack()[0], c_ctrl.hold.compiled_pack()[0], equal_nan=True)
    assert np.array_equal(p_ctrl.published, c_ctrl.published, equal_nan=True)
    # what the case is about happened: the estimator locked (and, at the jump, unlocked and the hold bridged it)
    rec = c_recs[1]
    locked = np.concatenate([r.estimate_locked for r in c_recs])
    fed = np.concatenate([r.fed_speed_hz for r in c_recs])
    assert locked.any()
    if SENSORLESS[case][2] == 'encoder':
        assert np.array_equal(fed, np.concatenate([r.speed_hz for r in c_recs]))
    else:
        estimate = np.concatenate([r.estimate_hz for r in c_recs])
        assert np.array_equal(fed[1:][locked[:-1]], estimate[:-1][locked[:-1]])   # the estimate of step k - 1
    if SENSORLESS[case][0] == 'jump':
        after = rec.step >= 2500
        assert (~rec.estimate_locked[after]).any() and rec.estimate_locked[-1]
        first_lock = int(np.argmax(locked))
        assert np.all(fed[:first_lock + 1] == 0.0) and np.all(fed[first_lock + 1:] > 100.0)   # held, never 0 Hz


def _same(a, b, where=''):
    """Equal to the bit (NaN equal to NaN) through dicts, lists and arrays."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _same(a[key], b[key], f'{where}.{key}')
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f'{where}[{i}]')
    elif isinstance(a, np.ndarray):
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == 'f'), where
    elif isinstance(a, float):
        assert a == b or (a != a and b != b), where
    else:
        assert a == b, where


@pytest.mark.parametrize('jump', [None, (0.4, 102.0)])
def test_speed_ramp_report_is_the_per_step_report(monkeypatch, jump):
    """speed_ramp in-process (molecular_pump with its rig-like imperfections, sensorless, cross-feedback, the
    switch-off experiment; a ramp and a speed jump) on the compiled loop gives the per-step path's report, every
    field and record to the bit; chunks of 3001 steps, so that chunk ends cut the decimated record and the
    full-rate tail."""
    from pathlib import Path
    from amb_balancing import speed_ramp as sr
    from amb_plant.truth import checked_plant_parameters, plant_overrides
    pump = load_profile('molecular_pump')
    truth = Path(__file__).resolve().parents[1] / 'config' / 'pump_imperfections.yaml'
    imperfections = checked_plant_parameters(pump, plant_overrides(str(truth)))
    monkeypatch.setattr(sr, 'RUN_CHUNK', 3001)
    reports = [sr.speed_ramp('molecular_pump', 100.0, 101.0, 2.0, hold_s=0.2, window_s=0.25, lead_s=0.3,
                             speed_source='estimator', estimator_params={'initial_speed_hz': 99.5}, decimate=7,
                             plant_parameters=imperfections, log=None, jump=jump, compiled=compiled)
               for compiled in (False, True)]
    for report in reports:
        del report['wall_s'], report['steps_per_s']
    _same(reports[0], reports[1])
    rec = reports[1]['_record']
    assert rec['locked'].any() and rec['tail_displacement_m'].shape == (2500, 5)
    assert reports[1]['steps'] == (10000 if jump is None else 6000)
    if jump is not None:
        assert reports[1]['reacquisition']['not_locked_s'] > 0.0      # the jump unlocked the estimator
