"""Bad input never crashes silently: bad parameters stop a node naming the parameter; a NaN or a stale
sensor makes the controller command zero current and say why; a controller that stops trips the real-time
plant after exactly the declared periods."""
import json
import math
import subprocess
import threading
import time

import numpy as np

import pytest

from amb_common.harness import write_params
from amb_fixtures import profile_params

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('executable, package, changes, named', [
    ('plant_node', 'amb_plant', {'mass_kg': None}, 'mass_kg'),
    ('plant_node', 'amb_plant', {'backup_clearance_m': -1e-4}, 'backup_clearance_m'),
    ('plant_node', 'amb_plant', {'duration_s': 0.0}, 'duration_s'),
    ('plant_node', 'amb_plant', {'seed': 'abc'}, 'seed'),
    ('plant_node', 'amb_plant', {'initial_state': 'floating'}, 'initial_state'),
    ('plant_node', 'amb_plant', {'trip_after_periods': 0}, 'trip_after_periods'),
    ('plant_node', 'amb_plant', {'realtime': True, 'control_rate_hz': 2.0e6}, 'control_rate_hz'),
    ('plant_node', 'amb_plant', {'realtime': True, 'realtime_cpu': 4000}, 'realtime_cpu'),
    ('controller_node', 'amb_controller', {'current_stiffness_n_per_a': float('nan')}, 'current_stiffness_n_per_a'),
    ('controller_node', 'amb_controller', {'pid.kp': None}, 'pid.kp'),
    ('controller_node', 'amb_controller', {'stale_timeout_s': -1.0}, 'stale_timeout_s'),
    ('controller_node', 'amb_controller', {'speed_source': 'tachometer'}, 'speed_source'),
    ('controller_node', 'amb_controller', {'suppression.method': 'magic'}, 'suppression.method'),
])
def test_bad_parameter_stops_the_node_naming_it(tmp_path, ros_env, ros_exe, executable, package, changes, named):
    params = write_params(tmp_path / 'p.yaml', profile_params(**changes))
    proc = subprocess.run([ros_exe(package, executable), '--ros-args', '--params-file', str(params)],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f"'{named}'" in proc.stderr


class FakePlant:
    """Publishes angle + displacement steps like plant_node and collects the controller's answers."""

    def __init__(self):
        import rclpy
        from amb_interfaces.msg import ControllerStatus, CurrentCommand, Displacement, RotorAngle
        from amb_common.ros_common import EVENT_QOS, STEP_QOS
        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node('fake_plant')
        self.Displacement, self.RotorAngle = Displacement, RotorAngle
        self.pub_angle = self.node.create_publisher(RotorAngle, 'amb/rotor_angle', STEP_QOS)
        self.pub_disp = self.node.create_publisher(Displacement, 'amb/displacement', STEP_QOS)
        self.commands = {}
        self.statuses = []
        self.node.create_subscription(CurrentCommand, 'amb/current_command',
                                      lambda m: self.commands.__setitem__(m.step, m), STEP_QOS)
        self.node.create_subscription(ControllerStatus, 'amb/controller_status', self.statuses.append, EVENT_QOS)

    def spin_until(self, condition, timeout_s=20.0):
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            self.rclpy.spin_once(self.node, timeout_sec=0.02)
        return condition()

    def wait_for_controller(self):
        assert self.spin_until(lambda: self.pub_disp.get_subscription_count() > 0
                               and self.node.count_publishers('amb/current_command') > 0)
        time.sleep(0.3)

    def send(self, step, x_sa):
        angle = self.RotorAngle(step=step, angle_rad=0.0, speed_hz=0.0)
        self.pub_angle.publish(angle)
        self.pub_disp.publish(self.Displacement(step=step, x_sa_m=x_sa, x_sb_m=0.0, y_sa_m=0.0, y_sb_m=0.0, z_m=0.0))
        assert self.spin_until(lambda: step in self.commands), f'no command for step {step}'
        return self.commands[step]

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown()


def _controller_and_fake_plant(tmp_path, ros_proc, ros_exe, stale_timeout_s):
    """A controller_node with ``stale_timeout_s`` and a FakePlant it has found; yields (plant, process)."""
    params = write_params(tmp_path / 'c.yaml', profile_params(stale_timeout_s=stale_timeout_s))
    proc = ros_proc([ros_exe('amb_controller', 'controller_node'), '--ros-args', '--params-file', str(params)])
    plant = FakePlant()
    plant.wait_for_controller()
    yield plant, proc
    plant.close()


@pytest.fixture
def controller(tmp_path, ros_env, ros_proc, ros_exe):
    yield from _controller_and_fake_plant(tmp_path, ros_proc, ros_exe, 0.3)


def test_nan_displacement_gives_zero_current_and_a_reason(controller):
    plant, _ = controller
    for k in range(5):
        plant.send(k, 10e-6)
    assert any(abs(v) > 0 for v in (plant.commands[4].i_xa_a,))   # healthy controller pushes back
    bad = plant.send(5, math.nan)
    later = plant.send(6, 10e-6)
    for msg in (bad, later):
        assert msg.fault
        assert (msg.i_xa_a, msg.i_xb_a, msg.i_ya_a, msg.i_yb_a, msg.i_z_a) == (0.0,) * 5
    assert plant.spin_until(lambda: any(s.fault and 'non-finite displacement on xa' in s.reason
                                        for s in plant.statuses))


def test_stale_displacement_gives_zero_current_and_a_reason(controller):
    plant, proc = controller
    for k in range(3):
        assert not plant.send(k, 5e-6).fault
    # the sensor goes silent: within stale_timeout_s (0.3 s) the controller commands zero current
    assert plant.spin_until(lambda: 3 in plant.commands, timeout_s=5.0)
    stale = plant.commands[3]
    assert stale.fault and (stale.i_xa_a, stale.i_ya_a) == (0.0, 0.0)
    assert plant.spin_until(lambda: any(s.fault and 'stale' in s.reason for s in plant.statuses))
    assert proc.poll() is None     # it keeps running, safe, and says why


def test_reset_fault_parameter_clears_the_latch(controller):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    plant, _ = controller
    plant.send(0, 1e-5)
    assert plant.send(1, math.nan).fault
    assert plant.send(2, 1e-5).fault                 # latched
    client = AsyncParameterClient(plant.node, 'controller_node')
    assert plant.spin_until(client.services_are_ready)
    future = client.set_parameters([Parameter('reset_fault', value=True)])
    assert plant.spin_until(future.done) and future.result().results[0].successful
    healthy = plant.send(3, 1e-5)
    assert not healthy.fault


class StoppingController:
    """Answers amb/displacement step k with the command [1 mA·k, 0, 0, 0, 0] for k = 0 … ``last``, then is silent
    (the node stays up: its publisher still matched, nothing arrives), or with ``faulting`` goes on answering with
    ``fault`` set (the same 1 mA·k, so the trace shows which answers the plant took)."""

    def __init__(self, last: int, faulting: bool = False):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from amb_interfaces.msg import CurrentCommand, Displacement
        from amb_common.ros_common import STEP_QOS
        rclpy.init()
        self.rclpy, self.last, self.faulting, self.CurrentCommand = rclpy, last, faulting, CurrentCommand
        self.node = rclpy.create_node('stopping_controller')
        self.pub = self.node.create_publisher(CurrentCommand, 'amb/current_command', STEP_QOS)
        self.node.create_subscription(Displacement, 'amb/displacement', self._on_displacement, STEP_QOS)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.02)

    def _on_displacement(self, msg):
        if msg.step <= self.last or self.faulting:
            self.pub.publish(self.CurrentCommand(step=msg.step, i_xa_a=1e-3 * msg.step, fault=msg.step > self.last))

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.rclpy.shutdown()


@pytest.mark.parametrize('faulting', [False, True], ids=['silent', 'faulted'])
def test_a_controller_that_stops_trips_the_realtime_plant_after_exactly_the_declared_periods(tmp_path, ros_env,
                                                                                           ros_exe, faulting):
    """Real-time mode, 250 Hz: the controller answers steps 0 … 40 and then stops (or answers with its fault flag
    set).  The command the plant applies at each step tells which answer it had (1 mA·k), so the trace gives the
    period p in which the last healthy answer arrived (40 when it kept its deadline, later on a loaded machine:
    counted, not timed).  Steps p+1 … p+5 hold the last command (a faulted controller's own), step p+6 trips: zero
    command from it on, zero coil current from the next sample on, a trip event, exit code 6
    (plant_node.TRIPPED_EXIT_CODE)."""
    last, limit = 40, 5
    summary_file, trace_file = tmp_path / 'summary.json', tmp_path / 'trace.npz'
    params = write_params(tmp_path / 'p.yaml', profile_params(
        realtime=True, control_rate_hz=250.0, rated_speed_hz=100.0, duration_s=0.4, initial_state='centred',
        gravity_m_s2=0.0, trip_after_periods=limit, summary_file=str(summary_file), trace_file=str(trace_file)))
    controller = StoppingController(last, faulting)
    try:
        proc = subprocess.run([ros_exe('amb_plant', 'plant_node'), '--ros-args', '--params-file', str(params)],
                              env=ros_env, capture_output=True, text=True, timeout=120)
    finally:
        controller.close()
    assert proc.returncode == 6, proc.stdout + proc.stderr
    summary = json.loads(summary_file.read_text())
    trace = np.load(trace_file)
    assert summary['steps'] == 100 and np.array_equal(trace['step'], np.arange(100))
    command = trace['command_a']
    assert np.all(command[:, 1:] == 0.0)
    arrived = int(np.flatnonzero(command[:, 0] >= 1e-3 * last)[0])     # the period of the last healthy answer
    trip = arrived + limit + 1
    assert last <= arrived < 100 - limit - 2
    assert (summary['tripped'], summary['trip_step']) == (True, trip)
    if faulting:                                                        # the faulted answers, taken as they come
        assert np.all(command[arrived:trip, 0] >= 1e-3 * last)
    else:                                                               # held for `limit` periods after it
        assert np.all(command[arrived:trip, 0] == 1e-3 * last)
    assert np.all(command[trip:] == 0.0)                                # tripped
    assert np.all(trace['currents_a'][trip + 1:] == 0.0) and np.any(trace['currents_a'][trip] != 0.0)
    assert summary['held_periods'] >= limit
    if not faulting:        # no answer in those periods: each a missed deadline (faulted answers may arrive on time)
        assert summary['deadline_misses'] >= limit + 1
    assert f'step {trip}: tripped: no new command in {limit + 1} periods' in proc.stdout + proc.stderr


class StepWatcher:
    """The last step seen on a step topic (its own rclpy context, spun in a thread)."""

    def __init__(self, topic: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from amb_interfaces.msg import Displacement
        from amb_common.ros_common import STEP_QOS
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('step_watcher', context=self.context)
        self.last = -1
        self.node.create_subscription(Displacement, topic, self._on, STEP_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on(self, msg):
        self.last = max(self.last, int(msg.step))

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.02)

    def wait_for_step(self, step: int, timeout_s: float = 120.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while self.last < step and time.monotonic() < deadline:
            time.sleep(0.01)
        return self.last >= step

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.context.try_shutdown()


def test_a_sigkilled_controller_trips_the_realtime_graph_with_a_complete_bag(tmp_path, ros_env):
    """The whole graph in real-time mode (1 kHz, with a recorder): SIGKILL the controller mid-run.  The plant holds
    its last command for trip_after_periods and trips (the trace: that command first applied at period p, held to
    p + N, zero from p + N + 1 on, zero current after), runs to its end, and the harness reports ``tripped`` (exit
    code 1) naming the dead controller, with a complete bag of every step.  No gravity, sensor noise: the PID's
    commands are small (never at the limit) and every one a new number, so the trace shows which one the plant
    applied."""
    import os
    import signal
    from amb_common import harness
    from amb_common.bag_io import read_bag
    from amb_common.scenario import scenario_from_mapping

    limit = 20
    trace_file = tmp_path / 'trace.npz'
    rig = {'control_rate_hz': 1000.0, 'rated_speed_hz': 400.0}
    scenario = scenario_from_mapping({'scenario': {
        'name': 'trip_kill', 'profile': 'thesis_compressor', 'duration_s': 2.0, 'initial_state': 'centred',
        'disturbances': {'speed': {'times_s': [0.0], 'speeds_hz': [0.0]}},
        'plant': {'realtime': True, 'gravity_m_s2': 0.0, 'sensor_noise_m': 2.0e-8, 'trip_after_periods': limit,
                  'trace_file': str(trace_file), **rig},
        'controller': {'gravity_m_s2': 0.0, **rig}}})
    graph = harness.GraphHarness(scenario, tmp_path / 'run', bag=str(tmp_path / 'bag'))
    watcher = StepWatcher(f'{graph.namespace}/amb/displacement')
    try:
        graph.start()
        assert graph.wait_until_ready(), graph.failed
        assert watcher.wait_for_step(300), f'the plant never reached step 300 ({watcher.last})'
        controller = next(p for p in graph.processes if p.name == 'controller_node')
        os.kill(controller.proc.pid, signal.SIGKILL)     # somewhere after step 300: what follows is counted
        assert graph.wait_until_done(timeout_s=120), (graph.failed, graph.exit_codes)
    finally:
        graph.stop()
        watcher.close()
    result = graph.result()
    summary = result.summary
    assert (result.outcome, result.exit_code) == ('tripped', harness.EXIT_OUTCOME), (result.reason, summary)
    assert 'controller_node exited with code -9' in result.reason and summary['steps'] == 2000
    trace = np.load(trace_file)
    command, trip = trace['command_a'], summary['trip_step']
    held = command[trip - 1]
    changed = np.flatnonzero(np.any(command[:trip] != held, axis=1))
    arrived = int(changed[-1]) + 1                      # the period the last command arrived in: it is held since
    assert trip - arrived == limit + 1 and np.all(command[arrived:trip] == held) and np.any(held != 0.0)
    assert np.all(command[trip:] == 0.0) and np.all(trace['currents_a'][trip + 1:] == 0.0)
    assert result.recorder.get('complete') and not result.events.get('bag_gaps')
    bag = read_bag(result.bag, ['amb/displacement', 'amb/current_command'], progress=False)
    assert np.array_equal(np.sort(bag['amb/displacement']['step']), np.arange(2000))     # every step recorded
    assert int(np.max(bag['amb/current_command']['step'])) <= arrived                    # none after the kill


@pytest.mark.parametrize('executable, package, changes', [
    ('plant_node', 'amb_plant', {'realtime': True, 'realtime_priority': 50}),
    ('controller_node', 'amb_controller', {'realtime_priority': 50}),
])
def test_sched_fifo_without_permission_stops_the_node_with_one_line(tmp_path, ros_env, ros_exe, executable, package,
                                                                    changes):
    """Run without CAP_SYS_NICE (and RLIMIT_RTPRIO 0): the SCHED_FIFO request is refused, one line naming
    realtime_priority, exit 2, no traceback."""
    import os
    import shutil
    prefix = []
    if os.geteuid() == 0:
        if not shutil.which('setpriv'):
            pytest.skip('root without setpriv: cannot drop CAP_SYS_NICE for the node')
        prefix = ['setpriv', '--inh-caps=-sys_nice', '--bounding-set=-sys_nice', '--']
    params = write_params(tmp_path / 'p.yaml', profile_params(**changes))
    proc = subprocess.run(prefix + [ros_exe(package, executable), '--ros-args', '--params-file', str(params)],
                          env=ros_env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and "'realtime_priority'" in errors[0] and 'SCHED_FIFO' in errors[0], proc.stderr
    assert 'Traceback' not in proc.stderr


@pytest.fixture
def slow_stale_controller(tmp_path, ros_env, ros_proc, ros_exe):
    yield from _controller_and_fake_plant(tmp_path, ros_proc, ros_exe, 1.5)


def _set(plant, *parameters):
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(plant.node, 'controller_node')
    assert plant.spin_until(client.services_are_ready)
    future = client.set_parameters_atomically(list(parameters))
    assert plant.spin_until(future.done)
    return future.result().result


def test_reset_fault_is_refused_while_the_displacement_is_still_stale(slow_stale_controller):
    from rclpy.parameter import Parameter
    plant, _ = slow_stale_controller
    for k in range(3):
        assert not plant.send(k, 5e-6).fault
    assert plant.spin_until(lambda: any(s.fault and 'stale' in s.reason for s in plant.statuses), timeout_s=10.0)
    refused = _set(plant, Parameter('reset_fault', value=True))
    assert not refused.successful and 'still stale' in refused.reason and 'reset_fault' in refused.reason
    assert plant.send(3, 5e-6).fault                    # still latched: the refused reset changed nothing
    accepted = _set(plant, Parameter('reset_fault', value=True))    # a fresh sample is in (< 1.5 s ago)
    assert accepted.successful, accepted.reason
    assert not plant.send(4, 5e-6).fault


def test_reset_fault_is_refused_while_the_last_sample_is_not_finite(slow_stale_controller):
    from rclpy.parameter import Parameter
    plant, _ = slow_stale_controller
    plant.send(0, 1e-5)
    assert plant.send(1, math.nan).fault
    refused = _set(plant, Parameter('reset_fault', value=True))
    assert not refused.successful and 'not finite' in refused.reason


def test_a_method_switch_outside_the_gain_bound_is_refused_even_with_the_check_switched_off(controller):
    """zorc at gain 2.0 is outside thesis_compressor's closed-loop bound (test_repetitive); while running the
    bound is checked whatever the request says about suppression.check_stability."""
    from rclpy.parameter import Parameter
    plant, _ = controller
    plant.send(0, 1e-6)
    for check in (True, False):
        refused = _set(plant, Parameter('suppression.method', value='zorc'),
                       Parameter('suppression.zorc.gain', value=2.0),
                       Parameter('suppression.check_stability', value=check))
        assert not refused.successful and 'suppression.zorc.gain' in refused.reason, refused.reason
    accepted = _set(plant, Parameter('suppression.method', value='zorc'), Parameter('suppression.zorc.gain', value=0.3))
    assert accepted.successful, accepted.reason


def test_a_speed_command_is_refused_after_a_realtime_trip(tmp_path, ros_env, ros_proc, ros_exe):
    """The controller answers steps 0 … 10 and stops: the real-time plant trips at step p + 3 (limit 2) and
    runs on; a speed command set after the trip event is refused, naming the trip."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from amb_interfaces.msg import PlantEvent
    from amb_common.ros_common import EVENT_QOS
    params = write_params(tmp_path / 'p.yaml', profile_params(
        realtime=True, control_rate_hz=250.0, rated_speed_hz=100.0, duration_s=8.0, initial_state='centred',
        gravity_m_s2=0.0, trip_after_periods=2))
    controller = StoppingController(10)
    try:
        proc = ros_proc([ros_exe('amb_plant', 'plant_node'), '--ros-args', '--params-file', str(params)])
        node = rclpy.create_node('operator')
        trips = []
        node.create_subscription(PlantEvent, 'amb/plant_events',
                                 lambda m: trips.append(m) if m.kind == PlantEvent.TRIP else None, EVENT_QOS)
        deadline = time.monotonic() + 60.0
        while not trips and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert trips, 'no trip event'
        client = AsyncParameterClient(node, 'plant_node')
        while not client.services_are_ready() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        future = client.set_parameters([Parameter('speed.command_hz', value=50.0)])
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        result = future.result().results[0]
        assert not result.successful and f'tripped at step {trips[0].step}' in result.reason, result.reason
        node.destroy_node()
        proc.terminate()
    finally:
        controller.close()
