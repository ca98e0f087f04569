"""Bad input never crashes silently: bad parameters stop a node naming the parameter; a NaN or a stale
sensor makes the controller command zero current and say why."""
import math
import subprocess
import time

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


@pytest.fixture
def controller(tmp_path, ros_env, ros_proc, ros_exe):
    params = write_params(tmp_path / 'c.yaml', profile_params(stale_timeout_s=0.3))
    proc = ros_proc([ros_exe('amb_controller', 'controller_node'), '--ros-args', '--params-file', str(params)])
    plant = FakePlant()
    plant.wait_for_controller()
    yield plant, proc
    plant.close()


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
