"""ROS 2 shell of the sensorless speed estimator (seed 002 eq 11–15; core in ``speed_estimation``).

Subscribes ``amb/displacement`` (amb_interfaces/Displacement), publishes ``amb/speed_estimate``
(amb_interfaces/SpeedEstimate) once per sample, stamped with the sample's ``step`` and header: the estimate
computed *from* sample k carries step k; a controller in sensorless mode uses, at step k, the estimate with
step k−1 (lock-step determinism, as ``speed_ramp.SensorlessController`` does in-process).

Parameters: ``profile`` (name or path; default: the ``profile_name`` parameter of the params file, else
``molecular_pump``) and every ``speed_estimator.*`` of ``SPEED_ESTIMATOR_PARAMETER_DEFAULTS`` (ε, θ, k_e,
lock thresholds), defaulting to the profile's values.  ``speed_hz`` is NaN while not locked.

    speed_estimator_node --ros-args --params-file molecular_pump.yaml
"""
from __future__ import annotations

import math
import sys

import numpy as np


def main(argv=None):
    import rclpy
    from rclpy.node import Node
    from amb_interfaces.msg import Displacement, SpeedEstimate

    from amb_plant.profiles import load_profile
    from amb_controller.speed_estimation import SPEED_ESTIMATOR_PARAMETER_DEFAULTS, SpeedEstimator

    class SpeedEstimatorNode(Node):
        def __init__(self):
            super().__init__('speed_estimator')
            self.declare_parameter('profile', '')
            self.declare_parameter('profile_name', '')
            name = (self.get_parameter('profile').value or self.get_parameter('profile_name').value
                    or 'molecular_pump')
            profile = load_profile(name)
            params = {}
            for key, default in SPEED_ESTIMATOR_PARAMETER_DEFAULTS.items():
                value = profile.extra.get(key, default)
                params[key] = float(self.declare_parameter(key, float(value)).value)
            self.estimator = SpeedEstimator(profile, params)
            self.publisher = self.create_publisher(SpeedEstimate, 'amb/speed_estimate', 10)
            self.create_subscription(Displacement, 'amb/displacement', self.on_displacement, 10)
            self.get_logger().info(f'speed estimator on profile {profile.name}: '
                                   f'eps={self.estimator.epsilon} theta={self.estimator.theta} '
                                   f'k_e={self.estimator.k_e}')
            self._was_locked = False

        def on_displacement(self, msg):
            d = np.array([msg.x_sa_m, msg.x_sb_m, msg.y_sa_m, msg.y_sb_m, msg.z_m])
            if not np.all(np.isfinite(d)):
                speed = math.nan
            else:
                speed = self.estimator.update(d)
            out = SpeedEstimate()
            out.header = msg.header
            out.step = msg.step
            out.speed_hz = float(speed)
            out.locked = bool(self.estimator.locked)
            self.publisher.publish(out)
            if out.locked != self._was_locked:
                self._was_locked = out.locked
                self.get_logger().info(f'step {msg.step}: {"locked" if out.locked else "lost lock"} '
                                       f'at {self.estimator.omega / (2 * math.pi):.2f} Hz')

    rclpy.init(args=argv if argv is not None else sys.argv)
    node = SpeedEstimatorNode()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
