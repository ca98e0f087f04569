"""The graph harness (amb_common.harness): readiness from the ROS graph, failures named, signals, isolation of
concurrent runs, nodes that outlive their plant, honest bags and the outcome / exit code of a run."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
import yaml

from amb_common import harness
from amb_common.profiles import ProfileError
from amb_common.scenario import scenario_from_mapping

BASE = {'name': 'harness_test', 'profile': 'thesis_compressor', 'duration_s': 0.2, 'seed': 3,
        'initial_state': 'resting'}


def _scenario(**changes):
    return scenario_from_mapping({'scenario': {**BASE, **changes}}, source='test_harness')


def _write(tmp_path: Path, name: str, **changes) -> Path:
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump({'scenario': {**BASE, **changes}}))
    return path


def _run_id() -> str:
    return 'amb_test_' + uuid.uuid4().hex[:8]


# ------------------------------------------------------------------------------------- no ROS graph
def test_outcome_follows_the_summary_and_the_scenarios_expectations():
    expect = {}
    lev = {'steps': 100, 'sim_time_s': 0.01, 'liftoff_time_s': 0.002, 'touchdowns': 0, 'interrupted': False}
    assert harness.classify(lev, expect) == ('levitated', 'lifted off at 2.0 ms, no touchdown after', True)
    touched = dict(lev, touchdowns=2, touchdown_events=[[50, 'A'], [51, 'B']])
    outcome, reason, ok = harness.classify(touched, expect)
    assert (outcome, ok) == ('touched down', False) and '2 touchdown(s) after levitating, first at 0.0050 s' in reason
    # a drop test expects the touchdown, and then levitating throughout is the failure
    assert harness.classify(touched, {'touchdown': True})[::2] == ('touched down', True)
    assert harness.classify(lev, {'touchdown': True})[::2] == ('levitated', False)
    never = dict(lev, liftoff_time_s=None)
    assert harness.classify(never, expect)[:2] == ('touched down', 'the rotor never lifted off the backup bearings')
    assert harness.classify(never, expect, initial_state='centred')[::2] == ('levitated', True)
    diverged = dict(lev, diverged=True, divergence_reason='|x| beyond 4 clearances')
    assert harness.classify(diverged, expect) == ('diverged', '|x| beyond 4 clearances', False)
    assert harness.classify(diverged, {'divergence': True})[::2] == ('diverged', True)
    rt = dict(lev, realtime=True, deadline_misses=3, deadline_miss_rate=0.03, touchdowns=1)
    outcome, reason, ok = harness.classify(rt, expect)
    assert (outcome, ok) == ('deadline missed', False) and '3 of 100 steps' in reason and '1 touchdown' in reason
    assert harness.classify(dict(rt, touchdowns=0), {'max_deadline_miss_rate': 0.05})[::2] == ('levitated', True)
    # a trip (the controller silent for trip_after_periods) comes before the miss rate it causes
    tripped = dict(rt, tripped=True, trip_step=57, trip_after_periods=5)
    outcome, reason, ok = harness.classify(tripped, {'max_deadline_miss_rate': 1.0})
    assert (outcome, ok) == ('tripped', False) and 'held 5 periods' in reason and 'step 57' in reason
    assert harness.classify(tripped, expect)[0] == 'tripped' and 'tripped' in harness.OUTCOMES
    assert harness.classify(lev, expect, failed='controller_node exited with code 2')[::2] == ('node failed', False)
    assert harness.classify({}, expect)[:2] == ('node failed', 'plant_node wrote no summary')
    assert harness.classify(dict(lev, interrupted=True), expect)[0] == 'node failed'
    assert harness.classify(lev, expect, interrupted='SIGTERM')[:2] == ('interrupted', 'stopped by SIGTERM')
    assert harness.interrupted_exit_code('SIGTERM') == 143 and harness.interrupted_exit_code('SIGINT') == 130


@pytest.mark.parametrize('expect, key', [({'touchdowm': True}, 'scenario.expect.touchdowm'),
                                         ({'touchdown': 'yes'}, 'scenario.expect.touchdown'),
                                         ({'max_deadline_miss_rate': 2.0}, 'scenario.expect.max_deadline_miss_rate'),
                                         ([1, 2], 'scenario.expect')])
def test_a_bad_expectation_is_refused_naming_the_key(tmp_path, expect, key):
    with pytest.raises(ProfileError) as error:
        _scenario(expect=expect)
    assert error.value.parameter == key
    proc = subprocess.run(['run_scenario', str(_write(tmp_path, 'bad', expect=expect))], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ''
    assert len(proc.stderr.strip().splitlines()) == 1 and key in proc.stderr and 'Traceback' not in proc.stderr


def test_a_bad_run_id_is_refused_naming_it(tmp_path):
    with pytest.raises(ProfileError) as error:
        harness.GraphHarness(_scenario(), tmp_path, run_id='9 lives')
    assert error.value.parameter == 'run_id'
    proc = subprocess.run(['run_scenario', str(_write(tmp_path, 'ok')), '--run-id', 'a/b'], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "'run_id'" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_every_publisher_waits_for_exactly_its_runs_subscriptions(tmp_path):
    """A sensorless run with a recorder: the counts the start gate and the first answers wait for."""
    sc = _scenario(controller={'speed_source': 'estimator'},
                   extra_nodes=[{'package': 'amb_controller', 'executable': 'speed_estimator_node',
                                 'parameters': {'profile': 'thesis_compressor'}}])
    g = harness.GraphHarness(sc, tmp_path, bag=str(tmp_path / 'bag'))

    def counts(executable):
        return dict(e.rsplit(':', 1) for e in g.node_parameters(executable)['run_subscribers'])

    # controller, estimator, recorder read the displacement; controller and recorder the angle
    assert counts('plant_node') == {'amb/rotor_angle': '2', 'amb/displacement': '3', 'amb/coil_currents': '1',
                                    'amb/true_displacement': '1', 'amb/plant_events': '1'}
    assert counts('controller_node') == {'amb/current_command': '2', 'amb/controller_status': '1'}   # plant, recorder
    assert counts('speed_estimator_node') == {'amb/speed_estimate': '2'}                            # controller, rec.
    assert {g.node_parameters(n)['run_id'] for n in ('plant_node', 'controller_node', 'recorder_node',
                                                      'speed_estimator_node')} == {g.run_id}
    # the plant never runs further ahead of its flow-controlled readers than its window
    assert g.node_parameters('plant_node')['progress_topics'] == ['amb/recorder_progress']
    assert g.node_parameters('plant_node')['recorder_window_steps'] == 800
    names, pubs, subs = g.expected_endpoints()
    assert names == {'plant_node', 'controller_node', 'speed_estimator', 'recorder'}
    assert subs[f'{g.namespace}/amb/displacement'] == 3 and subs[f'{g.namespace}/clock'] == 1
    with pytest.raises(ProfileError) as error:
        harness.GraphHarness(sc, tmp_path, overrides={'balancing_node': {'x': 1}})
    assert error.value.parameter == 'overrides'
    # balancing_node reads the step topics too: the plant waits for its acknowledgements as well
    balancing = _scenario(extra_nodes=[{'package': 'amb_balancing', 'executable': 'balancing_node',
                                        'parameters': {'profile': 'thesis_compressor'}}])
    g = harness.GraphHarness(balancing, tmp_path, bag=str(tmp_path / 'bag2'))
    assert g.node_parameters('plant_node')['progress_topics'] == ['amb/recorder_progress', 'amb/balancing_progress']
    assert 'amb/balancing_progress:1' in g.node_parameters('balancing_node')['run_subscribers']
    without_bag = harness.GraphHarness(balancing, tmp_path)
    assert without_bag.node_parameters('plant_node')['progress_topics'] == ['amb/balancing_progress']


def test_the_node_registry_is_what_each_package_declares():
    """known_nodes() comes from the ament index (resource amb_graph_nodes), one graph_nodes module per package;
    the plant is the one time master, the recorder the recorder.  Without the declarations there are no nodes."""
    from amb_balancing import graph_nodes as balancing
    from amb_controller import graph_nodes as controller
    from amb_plant import graph_nodes as plant

    declared = {spec.executable: spec for module in (plant, controller, balancing) for spec in module.GRAPH_NODES}
    assert harness.known_nodes() == declared
    assert sorted(declared) == ['balancing_node', 'controller_node', 'plant_node', 'recorder_node',
                                'speed_estimator_node']
    assert all(spec.package == module.__name__.split('.')[0] for module in (plant, controller, balancing)
               for spec in module.GRAPH_NODES)
    assert harness.node_with_role(harness.TIME_MASTER).executable == 'plant_node'
    assert harness.node_with_role(harness.RECORDER).executable == 'recorder_node'


def test_an_incomplete_bag_is_a_failed_run():
    whole = {'gaps': [], 'last_step': {t: 99 for t in harness.STEP_TOPICS}}
    assert harness._bag_problem(whole, 100) is None
    assert 'ends at step 98' in harness._bag_problem({'gaps': [], 'last_step': {'amb/displacement': 98}}, 100)
    gap = {'gaps': [{'topic': 'amb/displacement', 'description': 'starts at step 3 (missing 0..2)'}]}
    assert 'starts at step 3' in harness._bag_problem(gap, 100)
    assert 'no summary' in harness._bag_problem({}, 100)


# --------------------------------------------------------------------------------------- ROS graph

class _Silent(harness.NodeProcess):
    """A node whose output goes nowhere: readiness must not need it."""

    def __init__(self, name, argv, log_path, env):
        super().__init__(name, argv, Path(os.devnull), env)


@pytest.mark.ros
def test_readiness_comes_from_the_ros_graph_not_from_logs(tmp_path, ros_env, monkeypatch):
    monkeypatch.setattr(harness, 'NodeProcess', _Silent)
    g = harness.GraphHarness(_scenario(duration_s=1.5), tmp_path / 'run')
    g.start()
    try:
        assert g.wait_until_ready(), g.failed
        assert g.ready_after_s is not None and not g.is_done()
        watcher = harness.GraphWatcher()
        try:    # an independent look at the graph: the run's nodes, in the run's namespace only
            assert watcher.wait_for(['controller_node', 'plant_node'], g.namespace,
                                    publishers={f'{g.namespace}/amb/current_command': 1}) == []
            assert watcher.nodes_in(g.namespace) == ['controller_node', 'plant_node']
            assert watcher.publishers('/amb/displacement') == 0
        finally:
            watcher.close()
        assert g.wait_until_done(240)
    finally:
        g.stop()
    result = g.result()
    assert list((tmp_path / 'run').glob('*.log')) == []          # nothing was logged anywhere
    assert result.outcome == 'levitated' and result.exit_code == 0, result
    assert result.summary['steps'] == round(1.5 * 12500) and result.summary['run_id'] == result.run_id
    assert result.summary['namespace'] == result.namespace


@pytest.mark.ros
def test_a_node_that_fails_at_start_is_reported_with_its_name(tmp_path, ros_env):
    result = harness.run(_scenario(controller={'speed_source': 'tachometer'}), tmp_path / 'run', timeout_s=120)
    assert result.outcome == 'node failed' and result.failed_node == 'controller_node', result
    assert result.reason.startswith('controller_node exited with code 2 during start-up') and \
        "'speed_source'" in result.reason, result.reason
    assert result.exit_code == harness.EXIT_NODE_FAILED and result.exit_codes['controller_node'] == 2
    # the plant was stopped (a SIGINT during its imports ends it by the signal); nothing is left running
    assert 'plant_node' in result.exit_codes and harness.processes_of_run(result.run_id) == []
    # the CLI says the same in its last line, and exits 3
    proc = subprocess.run(['run_scenario', str(_write(tmp_path, 'bad', controller={'speed_source': 'tachometer'})),
                           '--run-dir', str(tmp_path / 'cli')], env=ros_env, capture_output=True, text=True,
                          timeout=180)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    last = proc.stdout.rstrip().splitlines()[-1]
    assert last.startswith('outcome: node failed (controller_node exited with code 2 during start-up'), last


@pytest.mark.ros
@pytest.mark.parametrize('sig, code', [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=['SIGTERM', 'SIGINT'])
def test_a_signal_to_run_scenario_stops_every_node_and_closes_the_bag(tmp_path, ros_env, ros_proc, sig, code):
    from amb_common import bag_io
    run_id = _run_id()
    bag = tmp_path / 'bag'
    cli = ros_proc(['run_scenario', _write(tmp_path, 'long', duration_s=30.0), '--bag', bag, '--run-id', run_id,
                    '--run-dir', tmp_path / 'run'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    watcher = harness.GraphWatcher()
    try:
        missing = watcher.wait_for(['plant_node', 'controller_node', 'recorder'], f'/{run_id}', timeout_s=120)
        assert missing == [], missing
    finally:
        watcher.close()
    assert len(harness.processes_of_run(run_id)) == 3          # the /proc scan sees the run's nodes
    deadline = time.monotonic() + 60
    mcap = bag / 'bag.mcap'
    while not (mcap.exists() and mcap.stat().st_size > 100_000):     # stepping, and being recorded
        assert time.monotonic() < deadline and cli.poll() is None
        time.sleep(0.1)
    os.kill(cli.pid, sig)
    out, err = cli.communicate(timeout=90)
    assert cli.returncode == code, out + err
    assert out == '' and len(err.strip().splitlines()) == 1 and 'Traceback' not in err, err
    assert err.startswith(f'run_scenario: interrupted by {signal.Signals(sig).name}: stopped 3 nodes, bag'), err
    assert harness.processes_of_run(run_id) == []               # no orphan
    assert (bag / 'metadata.yaml').exists()
    steps = bag_io.read_by_step(bag, ['amb/displacement', 'amb/current_command']).steps
    assert steps.size > 100 and np.array_equal(steps, np.arange(steps.size))   # from step 0, gap-free
    summary = json.loads((tmp_path / 'run' / 'plant_summary.json').read_text())
    assert summary['interrupted'] and summary['steps'] < 30 * 12500
    recorder = json.loads((tmp_path / 'run' / 'recorder_summary.json').read_text())
    assert recorder['complete'] and recorder['run_id'] == run_id
    # the Foxglove layout (docs/foxglove/amb.json) finds every topic and field it reads in the bag (a lift-off,
    # so plant events too), read as Foxglove reads it
    import foxglove_layout as fx
    layout = fx.load()
    assert fx.missing_in_bag(layout, bag) == []
    layout['configById']['Plot!speed']['paths'][0]['value'] = 'amb/rotor_angle.speed'        # a planted typo
    assert fx.missing_in_bag(layout, bag) == ["amb/rotor_angle.speed: amb_interfaces/msg/RotorAngle has no field "
                                              "'speed'"]


@pytest.mark.ros
def test_a_killed_run_scenario_leaves_no_orphan_and_a_closed_bag(tmp_path, ros_env, ros_proc):
    """SIGKILL cannot be handled: the nodes get SIGTERM when their parent dies (setpriv --pdeathsig)."""
    run_id = _run_id()
    bag = tmp_path / 'bag'
    cli = ros_proc(['run_scenario', _write(tmp_path, 'long', duration_s=30.0), '--bag', bag, '--run-id', run_id,
                    '--run-dir', tmp_path / 'run'])
    watcher = harness.GraphWatcher()
    try:
        assert watcher.wait_for(['plant_node', 'controller_node', 'recorder'], f'/{run_id}', timeout_s=120) == []
    finally:
        watcher.close()
    os.kill(cli.pid, signal.SIGKILL)
    assert cli.wait(timeout=30) == -signal.SIGKILL
    deadline = time.monotonic() + 60
    while harness.processes_of_run(run_id) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert harness.processes_of_run(run_id) == []
    assert (bag / 'metadata.yaml').exists()


def _concurrent(tmp_path, env, ros_proc, run_ids):
    procs = []
    for n, run_id in enumerate(run_ids):
        path = _write(tmp_path, f'run{n}', duration_s=0.6, initial_state='centred',
                      disturbances={'masses': [{'plane': 'A', 'mass_kg': 300e-6, 'angle_deg': 30.0}],
                                    'speed': {'times_s': [0.0], 'speeds_hz': [200.0]}},
                      plant={'trace_file': str(tmp_path / f'trace{n}.npz')})
        argv = ['run_scenario', path, '--bag', tmp_path / f'bag{n}', '--run-dir', tmp_path / f'run{n}',
                '--json', tmp_path / f'result{n}.json', '--no-analysis', '--timeout-s', '300']
        procs.append(ros_proc(argv + (['--run-id', run_id] if run_id else []), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True))
    return [(p, *p.communicate(timeout=400)) for p in procs]


@pytest.mark.ros
def test_two_runs_at_once_on_one_domain_both_finish_with_complete_bags(tmp_path, ros_env, ros_proc):
    from amb_common import bag_io
    runs = _concurrent(tmp_path, ros_env, ros_proc, [None, None])
    results = []
    for n, (proc, out, err) in enumerate(runs):
        assert proc.returncode == 0, out + err
        result = json.loads((tmp_path / f'result{n}.json').read_text())
        assert result['outcome'] == 'levitated' and result['recorder']['complete'], result
        assert bag_io.read_by_step(tmp_path / f'bag{n}', harness.STEP_TOPICS).steps.tolist() == list(range(7500))
        results.append(result)
    assert results[0]['run_id'] != results[1]['run_id']
    # neither saw the other: each graph equals the other bit for bit (and the bag its own trace)
    first, second = (dict(np.load(tmp_path / f'trace{n}.npz')) for n in range(2))
    for key in first:
        assert np.array_equal(first[key], second[key]), key
    bag = bag_io.read_by_step(tmp_path / 'bag1', ['amb/displacement'])['amb/displacement']
    assert np.array_equal(bag.columns(('x_sa_m', 'x_sb_m', 'y_sa_m', 'y_sb_m', 'z_m')), first['displacement_m'])


@pytest.mark.ros
def test_a_second_run_with_the_same_run_id_refuses_naming_the_clash(tmp_path, ros_env, ros_proc):
    run_id = _run_id()
    runs = _concurrent(tmp_path, ros_env, ros_proc, [run_id, run_id])
    codes = sorted(proc.returncode for proc, _, _ in runs)
    assert codes == [0, 2], [(p.returncode, out[-500:], err) for p, out, err in runs]
    refused = next((out, err) for p, out, err in runs if p.returncode == 2)
    assert refused[0] == '' and len(refused[1].strip().splitlines()) == 1, refused
    assert f"run id {run_id!r} is in use on ROS_DOMAIN_ID {ros_env['ROS_DOMAIN_ID']}" in refused[1], refused


@pytest.mark.ros
def test_a_second_plant_in_a_namespace_is_refused_as_a_clash(tmp_path, ros_env, ros_proc, ros_exe, proc_log):
    """The second plant is refused at once by the namespace's claim, not by what discovery has shown it so
    far (in the loaded full suite it once did not see the first within its 60 s start-up), and the first
    run goes on unharmed: with a controller it levitates its 0.1 s and exits 0."""
    from amb_fixtures import profile_params

    def argv(executable, name, **params):
        package = 'amb_plant' if executable == 'plant_node' else 'amb_controller'
        path = harness.write_params(tmp_path / f'{name}.yaml', profile_params(**params))
        return [ros_exe(package, executable), '--ros-args', '-r', '__ns:=/clash_test', '--params-file', path]
    first = ros_proc(argv('plant_node', 'first', duration_s=0.1, startup_timeout_s=120.0,
                          initial_state='centred'))
    claim = Path(tempfile.gettempdir()) / 'amb-runs' / f"domain{ros_env['ROS_DOMAIN_ID']}_plant_clash_test.lock"
    deadline = time.monotonic() + 60.0
    while f'pid {first.pid},' not in (claim.read_text() if claim.exists() else '') and first.poll() is None:
        assert time.monotonic() < deadline, proc_log(first)
        time.sleep(0.05)
    started = time.monotonic()
    second = ros_proc(argv('plant_node', 'second', duration_s=0.1, startup_timeout_s=120.0))
    assert second.wait(timeout=60) == 4, proc_log(second)
    assert time.monotonic() - started < 30.0        # refused at start-up, not after a start-up timeout
    log = proc_log(second)
    assert (f"run clash: namespace /clash_test on ROS_DOMAIN_ID {ros_env['ROS_DOMAIN_ID']} already has a time "
            f"master (pid {first.pid}, plant_node started by hand); another run uses it" in log), log
    assert 'steps of' not in log and 'Traceback' not in log
    assert first.poll() is None, proc_log(first)
    # lock-step by hand: the harness' stale timeout for lock-step (60 s), not the 0.5 s of a paced loop (under
    # load the plant may not be scheduled for 0.5 s; the controller's stale fault then ends the lock-step)
    ros_proc(argv('controller_node', 'controller', master_timeout_s=5.0, stale_timeout_s=60.0))
    assert first.wait(timeout=120) == 0, proc_log(first)
    assert 'steps of' in proc_log(first)
    assert not claim.exists()           # released at the end of the run, so the namespace is free again


@pytest.mark.ros
def test_the_plant_keeps_the_awaited_command_when_a_later_one_follows_in_the_same_spin(tmp_path, ros_env):
    """Lock-step by hand under load: the plant was not scheduled for 0.5 s after publishing step k, so the
    controller's stale watchdog sent a zero-current fault for step k + 1 right after its command for k; the
    plant took both in one spin, kept k + 1, and waited for k until its command timeout (exit 3, one of 10
    repeats of the clash test).  The awaited command now stays; the later one is answered again in its turn."""
    import rclpy
    from amb_common.ros_common import StopFlag
    from amb_interfaces.msg import CurrentCommand
    from amb_plant.plant_node import PlantNode
    from amb_fixtures import profile_params

    path = harness.write_params(tmp_path / 'p.yaml', profile_params())
    rclpy.init(args=['--ros-args', '--params-file', str(path)])
    node = PlantNode(StopFlag())
    try:
        node.awaited_step = 7
        for step, current in ((7, 1.5), (8, 0.0)):      # the command of step 7, then the fault for step 8
            msg = CurrentCommand()
            msg.step = step
            msg.i_xa_a = current
            msg.fault = step == 8
            node._on_command(msg)
        assert node.command_step == 7 and node.command[0] == 1.5
        node.awaited_step = 8                             # the loop has moved on: step 8's command is taken
        node._on_command(msg)
        assert node.command_step == 8 and node.command[0] == 0.0
    finally:
        node.spinner.shutdown()
        node.destroy_node()
        rclpy.shutdown()


ENDS_BY_ITSELF = """
import sys
from amb_common import ros_common
from rclpy.node import Node
from std_msgs.msg import UInt64

class EndsByItself(Node):
    def __init__(self, stop):
        super().__init__('ends_by_itself')
        self.create_publisher(UInt64, 'amb/anything', 10)
    def run(self):
        return 0
    def close(self):
        print('closing', flush=True)

sys.exit(ros_common.run_node(EndsByItself))
"""


@pytest.mark.ros
def test_a_stop_signal_while_a_finished_node_exits_does_not_kill_it(ros_env):
    """The harness stops every node it started, also one that has just ended by itself (the recorder closing
    its bag once the plant has gone).  A SIGINT in that node's teardown killed it (exit -2) although its bag
    was complete, and the run was reported "node failed" (2 of 10 concurrent runs on a loaded machine):
    Python resets its signal handlers at exit, before Fast DDS tears down.  Now every stop signal from the
    end of the run on is ignored, and the exit code stays the node's own."""
    import sys
    for _ in range(3):
        proc = subprocess.Popen([sys.executable, '-c', ENDS_BY_ITSELF], env=ros_env, stdout=subprocess.PIPE,
                                text=True)
        assert proc.stdout.readline().strip() == 'closing'
        while proc.poll() is None:          # what harness.stop_processes sends, as often as it could arrive
            try:
                os.kill(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                break
            time.sleep(0.005)
        assert proc.wait(timeout=60) == 0
        proc.stdout.close()


HANGS_IN_TEARDOWN = """
import sys, time
from amb_common import ros_common
from rclpy.node import Node

class HangsInTeardown(Node):
    def __init__(self, stop):
        super().__init__('hangs_in_teardown')
    def run(self):
        return 0
    def close(self):
        print('closed', flush=True)

ros_common.TEARDOWN_TIMEOUT_S = 1.0
ros_common.shutdown = lambda node: time.sleep(600)     # a middleware teardown that never returns
sys.exit(ros_common.run_node(HangsInTeardown))
"""


@pytest.mark.ros
def test_a_node_whose_teardown_hangs_still_exits_after_the_stated_timeout(ros_env):
    """Once a node has closed its results, a hanging middleware teardown (where stop signals are ignored and no
    Python code runs) is ended by SIGALRM after ros_common.TEARDOWN_TIMEOUT_S: no orphan that never exits.
    Without the watchdog this process sleeps its 600 s."""
    import sys
    proc = subprocess.Popen([sys.executable, '-c', HANGS_IN_TEARDOWN], env=ros_env, stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == 'closed'
        started = time.monotonic()
        assert proc.wait(timeout=30) == -signal.SIGALRM
        assert time.monotonic() - started < 30
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()


@pytest.mark.ros
def test_nodes_started_by_hand_exit_once_their_plant_has_gone(tmp_path, ros_proc, ros_exe, proc_log):
    from amb_fixtures import profile_params
    watch = {'master_timeout_s': 1.0}
    controller = ros_proc([ros_exe('amb_controller', 'controller_node'), '--ros-args', '--params-file',
                           harness.write_params(tmp_path / 'c.yaml', profile_params(**watch))])
    estimator = ros_proc([ros_exe('amb_controller', 'speed_estimator_node'), '--ros-args', '--params-file',
                          harness.write_params(tmp_path / 'e.yaml', profile_params(**watch))])
    recorder = ros_proc([ros_exe('amb_balancing', 'recorder_node'), '--ros-args', '-p',
                         f'output_dir:={tmp_path / "bag"}', '-p', 'master_timeout_s:=1.0'])
    plant = ros_proc([ros_exe('amb_plant', 'plant_node'), '--ros-args', '--params-file',
                      harness.write_params(tmp_path / 'p.yaml', profile_params(
                          duration_s=0.05, displacement_subscribers=3, recorder_window_steps=200))])
    assert plant.wait(timeout=120) == 0, proc_log(plant)
    gone = time.monotonic()
    for proc in (controller, estimator, recorder):
        assert proc.wait(timeout=30) == 0, proc_log(proc)
        assert 'time master gone: no publisher of amb/displacement for 1 s' in proc_log(proc), proc_log(proc)
    assert time.monotonic() - gone < 30
    assert (tmp_path / 'bag' / 'metadata.yaml').exists()


@pytest.mark.ros
def test_the_recorder_flags_a_bag_that_does_not_start_at_step_0_or_has_a_gap(tmp_path, ros_proc, ros_exe,
                                                                             proc_log):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import UInt64
    from amb_interfaces.msg import Displacement
    from amb_common.ros_common import EVENT_QOS, STEP_QOS
    bag, summary = tmp_path / 'bag', tmp_path / 'rec.json'
    recorder = ros_proc([ros_exe('amb_balancing', 'recorder_node'), '--ros-args', '-p', f'output_dir:={bag}',
                         '-p', f'summary_file:={summary}', '-p', 'topics:=["amb/displacement"]'])
    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('fake_plant', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        pub = node.create_publisher(Displacement, 'amb/displacement', STEP_QOS)
        acks = []
        node.create_subscription(UInt64, 'amb/recorder_progress', lambda m: acks.append(m.data), EVENT_QOS)
        deadline = time.monotonic() + 60
        while not (acks and pub.get_subscription_count()):
            assert time.monotonic() < deadline, proc_log(recorder)
            executor.spin_once(timeout_sec=0.05)
        for step in list(range(3, 11)) + list(range(12, 20)):        # no steps 0..2, no step 11
            pub.publish(Displacement(step=step))
        end = time.monotonic() + 30
        while (not acks or acks[-1] != 19) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    recorder.send_signal(signal.SIGINT)
    assert recorder.wait(timeout=30) == 0, proc_log(recorder)
    rec = json.loads(summary.read_text())
    assert not rec['complete'] and rec['gap_count'] == {'amb/displacement': 2}, rec
    assert [g['description'] for g in rec['gaps']] == ['starts at step 3 (missing 0..2)',
                                                       'step 12 after 10 (missing 1)']
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['custom_data']
    assert meta['amb.complete'] == 'false' and json.loads(meta['amb.step_gaps']) == {'amb/displacement': 2}
    assert 'STEP GAP on amb/displacement: starts at step 3' in proc_log(recorder)


SIGNAL_STORM = """
import sys, time
from amb_common.ros_common import StopFlag
stop = StopFlag()
stop.install()
print('ready', flush=True)
while not stop:
    time.sleep(0.0001)
deadline = time.monotonic() + 3.0       # keep taking signals, then leave
while time.monotonic() < deadline:
    pass
print('stopped on', stop.signal_name, flush=True)
"""


def test_a_storm_of_stop_signals_never_deadlocks_the_stop_flag():
    """The harness and the kernel (pdeathsig) may send a node several SIGTERMs at once.  StopFlag's handler used
    threading.Event.set(), whose lock a nested handler (a signal arriving inside the first handler) then waited
    for forever: a recorder found alive 80 min after its test.  Ten processes each take a storm of SIGTERMs and
    must all finish."""
    import sys
    procs = [subprocess.Popen([sys.executable, '-c', SIGNAL_STORM], stdout=subprocess.PIPE, text=True)
             for _ in range(10)]
    try:
        for proc in procs:
            assert proc.stdout.readline().strip() == 'ready'
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            for proc in procs:
                if proc.poll() is None:
                    os.kill(proc.pid, signal.SIGTERM)
        for proc in procs:
            assert proc.wait(timeout=30) == 0
            assert proc.stdout.read().strip() == 'stopped on SIGTERM'
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            proc.stdout.close()
