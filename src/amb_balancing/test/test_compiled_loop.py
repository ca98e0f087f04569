"""The compiled whole loop (amb_balancing.compiled_loop) is bit-identical to the per-step path, on thesis_rig with
every imperfection on (noise, anti-alias filter, voltage-limited amplifier, eddy lag, nonlinear force, drive ripple
and jitter, bending mode, calibrated truth) plus broadband and tonal bearing forces, from rest on the backup
bearings (touchdown/lift-off events, contact sub-steps) through a spin-up (ramp discretisations) to speed, for
PID alone and for every compiled plug-in.  The graph side of the identity is test/test_fidelity_graph.py and
test/test_graph_foundation.py."""
import numpy as np
import pytest

from amb_balancing import compiled_loop
from amb_balancing.closed_loop import run_closed_loop
from amb_balancing.rigs import forward_injection
from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
from amb_common.profiles import load_profile
from amb_controller.core import ControllerCore
from amb_controller.excitation import build_excitation
from amb_controller.plugins import build_plugins
from amb_plant.simulator import PlantDiverged, PlantSimulator

FIELDS = ('step', 'displacement_m', 'true_displacement_m', 'currents_a', 'command_a', 'angle_rad', 'revolutions',
          'speed_hz')
FORCES = {'imperfections.forces.frequencies_hz': [123.0], 'imperfections.forces.amplitudes_n': [1.0],
          'imperfections.forces.phases_deg': [0.0], 'imperfections.forces.channels': ['ya'],
          'imperfections.forces.broadband_rms_n': 0.2}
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
}


@pytest.fixture(scope='module')
def profile():
    return load_profile('thesis_rig')


def build(profile, params, seed=5):
    speed = SpeedSchedule([0.0, 0.05, 0.15], [0.0, 0.0, 240.0])
    dist = Disturbances(masses=[UnbalanceMass('A', 3e-4, 0.5, profile.correction_radius_m),
                                UnbalanceMass('B', 2e-4, 3.5, profile.correction_radius_m)],
                        runout=[RunoutHarmonic('A', 1, 2e-6, 0.7), RunoutHarmonic('B', 3, 1e-6, 1.7)], speed=speed)
    plant = PlantSimulator(profile, dist, seed=seed, initial_state='resting', plant_parameters=FORCES)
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
    for p_plugin, c_plugin in zip(p_core.error_plugins, c_core.error_plugins):
        inner_p = getattr(p_plugin, 'plugin', p_plugin)
        inner_c = getattr(c_plugin, 'plugin', c_plugin)
        for a, b in zip(inner_p.compiled_pack()[1:], inner_c.compiled_pack()[1:]):
            assert np.array_equal(a, b)
        if hasattr(inner_p, 'recorded') and inner_p.record:
            for a, b in zip(inner_p.recorded(), inner_c.recorded()):
                assert len(a) > 0 and np.array_equal(a, b)
    # the plug-in really acted (its correction reached the command)
    if case != 'pid':
        _, bare = build(profile, {})
        plant, _ = build(profile, {})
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
