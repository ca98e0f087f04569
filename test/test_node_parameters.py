"""Node parameters: declared with descriptors and ranges (rclpy refuses what is out of range, with the
range), validated before any side effect (a refused request leaves the node as it was), acted on after."""
import subprocess

import numpy as np
import pytest

from amb_common.harness import write_params
from amb_fixtures import profile_params

pytestmark = pytest.mark.ros


@pytest.fixture
def in_process(tmp_path, ros_env):
    """in_process(node_class, **params): a node shell of this process on a profile params file."""
    import rclpy
    from amb_common.ros_common import StopFlag

    nodes = []

    def make(node_class, **params):
        path = write_params(tmp_path / 'p.yaml', profile_params(**params))
        rclpy.init(args=['--ros-args', '--params-file', str(path)])   # the shells read the global context
        nodes.append(node_class(StopFlag()))
        return nodes[-1]

    yield make
    for node in nodes:
        node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


def _controller(in_process, **params):
    from amb_controller.controller_node import ControllerNode
    return in_process(ControllerNode, **params)


def _pid_state(core):
    pid = core.pid
    return [a.copy() for a in (pid.integral, pid.derivative, pid.previous_error, pid.pending_output)]


def test_a_refused_plugin_request_leaves_the_controller_core_untouched(in_process):
    from rclpy.parameter import Parameter

    node = _controller(in_process)
    for _ in range(20):                                    # some PID state to lose
        node.core.step(np.array([10e-6, -5e-6, 3e-6, 0.0, 1e-6]))
    node.core.step(np.array([np.nan, 0.0, 0.0, 0.0, 0.0]))  # and a latched fault
    before, mode = _pid_state(node.core), node.core.mode
    assert node.core.faulted and mode == 'pid'
    # one request: clear the fault and switch to a plug-in that cannot be built -> refused as a whole
    result = node.set_parameters_atomically([Parameter('reset_fault', value=True),
                                             Parameter('suppression.method', value='magic')])
    assert not result.successful and "'suppression.method'" in result.reason, result.reason
    assert node.core.faulted, 'the refused request reset the core'
    assert node.core.mode == mode and node.pending_plugin_params is None
    for a, b in zip(before, _pid_state(node.core)):
        np.testing.assert_array_equal(a, b)
    assert node.get_parameter('suppression.method').value == 'none'
    # the same reset alone is accepted and acts (after validation): the latch is cleared
    result = node.set_parameters_atomically([Parameter('reset_fault', value=True),
                                             Parameter('suppression.method', value='zorc')])
    assert result.successful, result.reason
    assert not node.core.faulted and not np.any(node.core.pid.integral)
    assert node.pending_plugin_params['suppression.method'] == 'zorc'


def test_a_parameter_outside_its_range_is_refused_by_rclpy_with_the_range(in_process):
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter

    node = _controller(in_process)
    descriptor = node.describe_parameter('stale_timeout_s')
    assert descriptor.type == ParameterType.PARAMETER_DOUBLE and descriptor.description
    assert (descriptor.floating_point_range[0].from_value, descriptor.floating_point_range[0].to_value) == \
        (1e-3, 3600.0)
    (result,) = node.set_parameters([Parameter('stale_timeout_s', value=-1.0)])
    assert not result.successful and 'out of range' in result.reason and 'Min: 0.001' in result.reason, result.reason
    assert node.get_parameter('stale_timeout_s').value == 0.5
    (result,) = node.set_parameters([Parameter('status_period_steps', value=0)])
    assert not result.successful and 'Min: 1' in result.reason, result.reason
    (result,) = node.set_parameters([Parameter('speed_source', value='estimator')])
    assert not result.successful and 'read-only' in result.reason, result.reason
    (result,) = node.set_parameters([Parameter('stale_timeout_s', value=0.25)])
    assert result.successful and node.params['stale_timeout_s'] == 0.25


def test_a_setpoint_set_while_running_ramps_in_stages_from_its_step(in_process):
    """setpoint_m at run time (the self-calibration's static offsets): from switch_at_step the setpoint holds
    target·s/n on stage s = 1..n of 25 steps, n = setpoint_ramp_s·f_s/25, then the target; one beyond
    half the backup clearance is refused and changes nothing."""
    from rclpy.parameter import Parameter

    node = _controller(in_process)
    clearance = node.profile.backup_clearance_m
    (result,) = node.set_parameters([Parameter('setpoint_m', value=[0.6 * clearance, 0.0, 0.0, 0.0, 0.0])])
    assert not result.successful and 'backup clearance' in result.reason, result.reason
    target = np.array([20e-6, -20e-6, 10e-6, 0.0, 0.0])
    ramp_s = 0.01
    stages = round(ramp_s * node.profile.control_rate_hz / 25)
    results = node.set_parameters([Parameter('switch_at_step', value=10), Parameter('setpoint_ramp_s', value=ramp_s),
                                   Parameter('setpoint_m', value=target.tolist())])
    assert all(r.successful for r in results)
    seen = []
    for k in range(10 + 25 * stages + 30):
        node.pending_displacement[k], node.pending_angle[k] = np.zeros(5), (0.0, 0.0, None)
        node._try_steps()
        seen.append(node.core.setpoint_m.copy())
    for k, value in enumerate(seen):
        stage = 0 if k < 10 else min((k - 10) // 25 + 1, stages)
        np.testing.assert_allclose(value, target * stage / stages, rtol=1e-12, atol=0.0)
    np.testing.assert_array_equal(seen[-1], seen[10 + 25 * stages - 1])


def test_plant_speed_command_is_validated_before_it_is_scheduled(in_process):
    from rclpy.parameter import Parameter
    from amb_plant.plant_node import PlantNode

    node = in_process(PlantNode)
    nyquist_hz = 0.5 * node.profile.control_rate_hz
    (result,) = node.set_parameters([Parameter('speed.command_hz', value=nyquist_hz + 1.0)])
    assert not result.successful and 'Nyquist' in result.reason
    assert node.pending_speed_command is None and node.params['speed.command_hz'] == -1.0
    (result,) = node.set_parameters([Parameter('speed.command_rate_hz_s', value=-5.0)])
    assert not result.successful and 'out of range' in result.reason
    results = node.set_parameters([Parameter('speed.command_at_step', value=40),
                                   Parameter('speed.command_rate_hz_s', value=50.0),
                                   Parameter('speed.command_hz', value=100.0)])
    assert all(r.successful for r in results)
    assert node.pending_speed_command == (100.0, 50.0, 40)
    assert node.describe_parameter('duration_s').read_only


def test_plant_end_at_step_shortens_the_run_never_lengthens_it(in_process):
    """end_at_step (balancing_node's end_graph_after_run): the run ends after that step, or after the next one
    if it has passed; a later step than the duration's last changes nothing; -1 leaves it alone."""
    from rclpy.parameter import Parameter
    from amb_plant.plant_node import PlantNode

    node = in_process(PlantNode)
    full = node.n_steps
    assert full > 100 and node.params['end_at_step'] == -1
    assert node.set_parameters([Parameter('end_at_step', value=-1)])[0].successful and node.n_steps == full
    assert node.set_parameters([Parameter('end_at_step', value=full + 50)])[0].successful and node.n_steps == full
    node.plant.step_index = 80           # already past a requested end: the run ends after the current step
    assert node.set_parameters([Parameter('end_at_step', value=70)])[0].successful and node.n_steps == 81
    assert node.set_parameters([Parameter('end_at_step', value=90)])[0].successful and node.n_steps == 81
    assert node.set_parameters([Parameter('end_at_step', value=-2)])[0].successful is False


@pytest.mark.parametrize('executable, package, changes, named', [
    ('controller_node', 'amb_controller', {'status_period_steps': 0}, 'status_period_steps'),
    ('plant_node', 'amb_plant', {'clock_decimation': -3}, 'clock_decimation'),
    ('plant_node', 'amb_plant', {'realtime': 'yes'}, 'realtime'),
    ('balancing_node', 'amb_balancing', {'revolutions': -1}, 'revolutions'),
    ('balancing_node', 'amb_balancing', {'method': 'magic'}, 'method'),
    ('recorder_node', 'amb_balancing', {'progress_every': 0}, 'progress_every'),
    ('speed_estimator_node', 'amb_controller', {'speed_estimator.k_e': -1.0}, 'speed_estimator.k_e'),
])
def test_out_of_range_at_start_up_stops_the_node_naming_it(tmp_path, ros_env, ros_exe, executable, package,
                                                           changes, named):
    params = write_params(tmp_path / 'p.yaml', profile_params(**changes))
    proc = subprocess.run([ros_exe(package, executable), '--ros-args', '--params-file', str(params)],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and f"'{named}'" in errors[0] and 'Traceback' not in proc.stderr, proc.stderr
