"""Sensorless speed ramp (seed 002 §5.2) in the ROS graph: plant_node, controller_node
(``speed_source: estimator``, ``cross_feedback.enabled: true``) and speed_estimator_node as processes.

A short ramp, since the graph runs only a few hundred lock-step steps per second: the seed's tilt runout
and sensor noise on molecular_pump, 100 Hz held for 1.3 s, then 1 Hz/s for 0.7 s (2.0 s, 20000 steps).
The estimator starts at 90 Hz (``speed_estimator.initial_speed_hz``; the profile's estimator otherwise:
the FLL, ``speed_estimator.method: fll``) so that it pulls in and locks during the hold (the seed's notch,
``method: notch``, needed ≈0.5 s from 90 Hz and ≈1.4 s from 0 Hz).

The rotor starts centred (levitated) at 100 Hz as in ``speed_ramp --in-process``: there is no lift-off,
so "no touchdown" is checked on the plant's touchdown events and on the true radial displacement.

Determinism: the estimate sequence of the graph equals, bit for bit, an in-process run of the same
scenario through ``speed_ramp.SensorlessController`` (the controller uses the estimate of step k−1 at
step k in both, through the same ``speed_estimation.SpeedHold``).
"""
import numpy as np
import pytest

pytestmark = pytest.mark.ros

FROM_HZ, TO_HZ, RATE_HZ_S, LEAD_S = 100.0, 100.7, 1.0, 1.3
ESTIMATOR = {'initial_speed_hz': 90.0}
RATE = 10000.0
STEPS = 20000


@pytest.fixture(scope='module')
def graph_ramp(tmp_path_factory, install_dir):
    from amb_balancing.speed_ramp import speed_ramp_graph
    from amb_common.run_claim import claim_free_domain
    with claim_free_domain('test_speed_ramp_graph') as lock, pytest.MonkeyPatch.context() as mp:
        mp.setenv('ROS_DOMAIN_ID', str(lock.domain))
        mp.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        mp.delenv('ROS_STATIC_PEERS', raising=False)
        mp.setenv('PYTHONUNBUFFERED', '1')
        result = speed_ramp_graph('molecular_pump', FROM_HZ, TO_HZ, RATE_HZ_S, hold_s=0.0, window_s=1.0,
                                  speed_source='estimator', cross_feedback=True, seed=0, lead_s=LEAD_S,
                                  estimator_params=ESTIMATOR, run_dir=tmp_path_factory.mktemp('ramp') / 'run',
                                  timeout_s=400, log=None)
    return result


@pytest.fixture(scope='module')
def reference(graph_ramp):
    from amb_balancing.speed_ramp import in_process_reference
    return in_process_reference(graph_ramp['_scenario'], ESTIMATOR)


def test_graph_runs_the_whole_ramp(graph_ramp):
    assert graph_ramp['ok'], graph_ramp
    assert graph_ramp['exit_codes'] == {'plant_node': 0, 'controller_node': 0, 'speed_estimator_node': 0}
    assert graph_ramp['steps'] == STEPS and graph_ramp['plant_summary']['steps'] == STEPS
    assert graph_ramp['estimates_missing'] == 0          # one estimate per sample, every step
    rec = graph_ramp['_record']
    assert rec['true_hz'][0] == pytest.approx(FROM_HZ) and rec['true_hz'][-1] == pytest.approx(TO_HZ, abs=1e-3)


def test_estimate_within_half_a_hertz_once_locked(graph_ramp):
    rec = graph_ramp['_record']
    locked = np.flatnonzero(rec['locked'])
    assert locked.size, 'the estimator never locked'
    first = locked[0]
    assert first < LEAD_S * RATE, f'locked only at step {first}, after the ramp began'
    assert np.all(rec['locked'][first:]), 'lost lock during the ramp'
    sel = np.zeros(rec['true_hz'].size, dtype=bool)
    sel[first:] = True
    sel &= rec['true_hz'] > 50.0
    err = np.abs(rec['estimate_hz'][sel] - rec['true_hz'][sel])
    assert np.all(np.isfinite(err))
    assert np.max(err) <= 0.5, f'max |estimate - true| {np.max(err):.3f} Hz'


def test_no_touchdown(graph_ramp):
    assert graph_ramp['touchdowns'] == []
    assert graph_ramp['max_true_radial_m'] < 0.2 * graph_ramp['backup_clearance_m']


def test_graph_estimates_equal_in_process(graph_ramp, reference):
    rec = graph_ramp['_record']
    assert rec['estimate_hz'].shape == reference['estimate_hz'].shape == (STEPS,)
    assert np.array_equal(rec['locked'], reference['locked'])
    assert np.array_equal(rec['estimate_hz'], reference['estimate_hz'], equal_nan=True), (
        'max difference %g Hz' % np.nanmax(np.abs(rec['estimate_hz'] - reference['estimate_hz'])))
    # and the loop itself: the plant's measured displacement is the in-process one
    assert np.array_equal(rec['tail_displacement_m'], reference['tail_displacement_m'])


# ------------------------------------------------------------------ speed_estimator_node as a node
def _params_file(path, params):
    from amb_common.harness import write_params
    return write_params(path, params)


def _profile_params(**changes):
    from amb_fixtures import profile_params
    return profile_params('molecular_pump', **changes)


@pytest.mark.parametrize('params, named', [
    ({'profile': 'no_such_rig'}, 'profile'),
    (_profile_params(mass_kg=None), 'mass_kg'),
    (_profile_params(**{'speed_estimator.k_e': -4.0}), 'speed_estimator.k_e'),
    ({'speed_estimator.epsilon': float('nan')}, 'speed_estimator.epsilon'),
    ({'speed_estimator.epsilom': 2.0}, 'speed_estimator.epsilom'),
    ({'speed_estimator.snr_unlock': 0.5}, 'speed_estimator.snr_unlock'),
])
def test_bad_parameter_stops_the_estimator_naming_it(tmp_path, ros_env, ros_exe, params, named):
    import subprocess
    path = _params_file(tmp_path / 'p.yaml', params)
    proc = subprocess.run([ros_exe('amb_controller', 'speed_estimator_node'), '--ros-args', '--params-file',
                           str(path)], env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f"'{named}'" in proc.stderr


def test_estimator_takes_the_profile_file_and_exits_cleanly_on_sigint(tmp_path, ros_proc, ros_exe, proc_log):
    import signal
    from amb_common.harness import GraphWatcher
    trace = tmp_path / 'est.npz'
    path = _params_file(tmp_path / 'p.yaml', dict(_profile_params(), trace_file=str(trace)))
    proc = ros_proc([ros_exe('amb_controller', 'speed_estimator_node'), '--ros-args', '--params-file', path])
    graph = GraphWatcher()
    try:     # up = in the ROS graph with its subscription (never from its log)
        assert graph.wait_for(['speed_estimator'], publishers={'/amb/speed_estimate': 1},
                              subscribers={'/amb/displacement': 1}, timeout_s=60) == [], proc_log(proc)
    finally:
        graph.close()
    assert proc.poll() is None, proc_log(proc)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=20) == 0, proc_log(proc)
    assert 'speed estimator on profile molecular_pump' in proc_log(proc)
    assert 'stopping on SIGINT' in proc_log(proc)
    assert set(np.load(trace).files) >= {'step', 'speed_hz', 'locked'}
