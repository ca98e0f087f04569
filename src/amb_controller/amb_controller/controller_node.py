"""controller_node: the real-time AMB controller (decentralised PID plus plug-ins).

``ros2 run amb_controller controller_node --ros-args --params-file <profile.yaml>``

For each step k it waits for ``amb/displacement`` and ``amb/rotor_angle`` of step k (and, in sensorless
mode, ``amb/speed_estimate`` of step k − 1, so that lock-step results stay deterministic), runs
amb_controller.core.ControllerCore and publishes ``amb/current_command`` for step k.  In sensorless mode the
plug-ins get ``speed_estimation.SpeedHold``'s speed: the estimate while locked, the last locked one
extrapolated at its acceleration (clamped) while not, 0 Hz before the first lock.

Transport: the step topics are taken and the command published as CDR bytes (amb_common.step_cdr), the
same bytes as rclpy's message objects; ``AMB_GRAPH_VARIANT`` (see amb_plant.plant_node) switches the
measured alternatives.

Safety: a non-finite displacement, or no new displacement for ``stale_timeout_s`` of wall time once
samples have been flowing, makes the controller command zero current, latch the fault, log why and
publish it on ``amb/controller_status``.  ``reset_fault: true`` (a parameter set) clears the latch.
Once its plant has gone (no publisher of ``amb/displacement`` for ``master_timeout_s``) the node stops
(exit 0); a second plant in its namespace is a run clash (exit 4).

Plug-ins are chosen by parameters (``suppression.method``, ``cross_feedback.enabled``) and may be switched
while running; the change takes effect at the next step boundary, or — set ``switch_at_step`` in the same
request — exactly at that step, so a lock-step run stays deterministic whenever the request arrives early
enough (a late one is applied at once and logged).  ``setpoint_m`` set while running moves the same way,
ramping over ``setpoint_ramp_s`` in the stages of ``core.SetpointRamp`` (the static offsets of the
self-calibration, amb_balancing.self_calibration).
"""
from __future__ import annotations

import math
import os
import time

import numpy as np

from amb_common import ros_common
from amb_common.channels import CURRENT_FIELDS, DISPLACEMENT_FIELDS, message_values, set_message_values
from amb_common.profiles import ProfileError
from amb_common.node_parameters import CONTROLLER_PARAMETERS
from amb_common.ros_common import (EVENT_QOS, STEP_QOS, LockStepSpinner, MatchedPublisher, fail, stamp,
                                   step_stamp_ns)
from amb_common.step_cdr import layout_of

from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult

from amb_interfaces.msg import ControllerStatus, CurrentCommand, Displacement, RotorAngle, SpeedEstimate

from amb_controller.core import ControllerCore, SetpointRamp
from amb_controller.registry import own_parameters as _own_parameters, plugin_registry as _plugin_registry
from amb_controller.speed_estimation import SpeedHold

GRAPH_VARIANT = set(os.environ.get('AMB_GRAPH_VARIANT', 'raw,events').split(','))   # experiment toggle
ANGLE_CDR, DISPLACEMENT_CDR, COMMAND_CDR = layout_of(RotorAngle), layout_of(Displacement), layout_of(CurrentCommand)
SETPOINT_CLEARANCE_FRACTION = 0.5    # setpoint_m: at most this fraction of the backup clearance off centre


class ControllerNode(Node):
    def __init__(self, stop):
        super().__init__('controller_node', automatically_declare_parameters_from_overrides=True)
        self.stop = stop
        self.registries = _plugin_registry()
        for defaults, _, _ in self.registries:
            ros_common.declare_defaults(self, defaults)
        try:
            ros_common.declare_parameters(self, CONTROLLER_PARAMETERS)
            self.profile = ros_common.profile_from_node(self)
            params = ros_common.all_parameters(self)
            self._validate(params)
            self.core = ControllerCore(self.profile, setpoint_m=params['setpoint_m'])
            self.setpoint_target = self.core.setpoint_m.copy()
            self.setpoint_ramp = None          # (SetpointRamp, its first step) while a setpoint change ramps
            self._install_plugins(params)
            self.speed_hold = SpeedHold(self.profile)     # the profile's speed_estimator.* limits
            ControllerCore(self.profile).step(np.zeros(5))   # compile the kernels before timing matters
        except (ProfileError, ValueError) as error:
            fail(self, str(error))
        self.params = params
        self.period_ns = ros_common.exact_period_ns(self.profile.control_rate_hz)
        try:
            subscribers = ros_common.run_subscribers(params, 'amb/current_command')
        except ProfileError as error:
            fail(self, str(error))
        self.pub_cmd = MatchedPublisher(self.create_publisher(CurrentCommand, 'amb/current_command', STEP_QOS),
                                        subscribers=subscribers)
        self.pub_status = self.create_publisher(ControllerStatus, 'amb/controller_status', EVENT_QOS)
        self.raw = 'raw' in GRAPH_VARIANT
        if self.raw:
            self.hot_subscriptions = [
                self.create_subscription(Displacement, 'amb/displacement', self._on_displacement_cdr, STEP_QOS,
                                         raw=True),
                self.create_subscription(RotorAngle, 'amb/rotor_angle', self._on_angle_cdr, STEP_QOS, raw=True)]
        else:
            self.hot_subscriptions = [
                self.create_subscription(Displacement, 'amb/displacement', self._on_displacement, STEP_QOS),
                self.create_subscription(RotorAngle, 'amb/rotor_angle', self._on_angle, STEP_QOS)]
        self.sensorless = params['speed_source'] == 'estimator'
        if self.sensorless:
            self.hot_subscriptions.append(
                self.create_subscription(SpeedEstimate, 'amb/speed_estimate', self._on_estimate, STEP_QOS))
        self.pending_displacement: dict[int, np.ndarray] = {}
        self.pending_angle: dict[int, tuple[float, float, tuple]] = {}
        self.estimates: dict[int, tuple[float, float, bool]] = {}
        self.last_step = -1
        self.last_sample_wall = None
        self.pending_plugin_params = None
        self.reported_fault = ''
        self._command_msg = CurrentCommand()    # refilled every step
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        watchdog = max(0.01, float(params['stale_timeout_s']) / 5.0)
        self.create_timer(watchdog, self._watchdog)
        self._publish_status()

    # -------------------------------------------------------------------------- configuration
    def _validate(self, params) -> None:
        """What the descriptors cannot say; no side effect (the on-set callback calls it before any change)."""
        if params['speed_source'] not in ('encoder', 'estimator'):
            raise ProfileError('speed_source', f"must be 'encoder' or 'estimator', got {params['speed_source']!r}")
        setpoint = params['setpoint_m']
        if len(setpoint) != 5 or not all(math.isfinite(v) for v in setpoint):
            raise ProfileError('setpoint_m', f'must be 5 finite values (xa, xb, ya, yb, z), got {list(setpoint)!r}')
        limits = [self.profile.backup_clearance_m] * 4 + [self.profile.axial_backup_clearance_m]
        if any(abs(v) > SETPOINT_CLEARANCE_FRACTION * c for v, c in zip(setpoint, limits)):
            raise ProfileError('setpoint_m', f'{list(setpoint)!r} m: each must be within '
                                             f'{SETPOINT_CLEARANCE_FRACTION:g} x its backup clearance')

    def _install_plugins(self, params) -> None:
        error_plugins, command_plugins = [], []
        for defaults, build, enabled in self.registries:
            if not enabled(params):
                continue
            built = build(self.profile, _own_parameters(defaults, params))
            if isinstance(built, tuple):          # (error plug-ins, command plug-ins)
                error_plugins += list(built[0])
                command_plugins += list(built[1])
            elif built is not None:               # a single command plug-in (cross-feedback)
                command_plugins.append(built)
        self.core.error_plugins = error_plugins
        self.core.command_plugins = command_plugins

    def _on_set_parameters(self, changes) -> SetParametersResult:
        """Validate a request as a whole, with no side effect: a refused one leaves the core as it was."""
        params = ros_common.with_changes(self.params, changes)
        try:
            self._validate(params)
            for defaults, build, enabled in self.registries:
                if enabled(params):    # built here only to be checked; installed at a step boundary
                    build(self.profile, _own_parameters(defaults, params))
        except (ProfileError, ValueError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, changes) -> None:
        """Act on an accepted request: clear a latched fault now, change the plug-ins at a step boundary."""
        params = ros_common.with_changes(self.params, changes)
        if params.get('reset_fault'):
            self.core.reset()
            self.reported_fault = ''
            params['reset_fault'] = False
        self.params = params
        self.pending_plugin_params = params

    def _move_setpoint(self, k: int, late: str) -> None:
        """A new ``setpoint_m`` of the applied request: ramp there from step k (SetpointRamp)."""
        target = np.asarray(self.pending_plugin_params['setpoint_m'], dtype=float)
        if np.array_equal(target, self.setpoint_target):
            return
        ramp = SetpointRamp(self.core.setpoint_m, target, float(self.pending_plugin_params['setpoint_ramp_s']),
                            self.profile.control_rate_hz)
        self.setpoint_ramp, self.setpoint_target = (ramp, k), target
        self.get_logger().info(f'step {k}: setpoint {target.tolist()} m over steps {k}..{k + ramp.steps - 1}{late}')

    # ------------------------------------------------------------------------------ callbacks
    def _on_displacement(self, msg: Displacement) -> None:
        self.last_sample_wall = time.monotonic()
        self.pending_displacement[msg.step] = message_values(msg, DISPLACEMENT_FIELDS)
        self._try_steps()

    def _on_angle(self, msg: RotorAngle) -> None:
        self.pending_angle[msg.step] = (msg.angle_rad, msg.speed_hz, (msg.step, msg.revolutions, msg.pulse_count,
                                                                      msg.last_pulse_step))
        self._try_steps()

    def _decoded(self, layout, raw: bytes, topic: str):
        try:
            return layout.decode(raw)
        except ValueError as error:
            self.get_logger().error(f'{topic}: dropped a message of another layout: {error}')
            return None

    def _on_displacement_cdr(self, raw: bytes) -> None:
        values = self._decoded(DISPLACEMENT_CDR, raw, 'amb/displacement')
        if values is not None:
            self.last_sample_wall = time.monotonic()
            self.pending_displacement[values[0]] = np.array(values[1:])
            self._try_steps()

    def _on_angle_cdr(self, raw: bytes) -> None:
        values = self._decoded(ANGLE_CDR, raw, 'amb/rotor_angle')
        if values is not None:
            step, angle, revolutions, speed, _kind, pulses, last_pulse = values
            self.pending_angle[step] = (angle, speed, (step, revolutions, pulses, last_pulse))
            self._try_steps()

    def _awaited(self):
        """The hot subscriptions to sleep on for the next step: amb/displacement, which the plant publishes
        after the step's angle (so one wake-up finds both), else whichever of the step's messages is missing."""
        k = self.last_step + 1 if self.last_step >= 0 else min(self.pending_displacement, default=0)
        displacement, angle = self.hot_subscriptions[:2]
        awaited = ([displacement] if k not in self.pending_displacement else
                   [angle] if k not in self.pending_angle else [])
        if self.sensorless and k > 0 and (k - 1) not in self.estimates:
            awaited.append(self.hot_subscriptions[2])
        return awaited or None

    def _on_estimate(self, msg: SpeedEstimate) -> None:
        self.estimates[msg.step] = (msg.speed_hz, msg.accel_hz_s, msg.locked)
        self._try_steps()

    def _try_steps(self) -> None:
        while True:
            k = self.last_step + 1 if self.last_step >= 0 else min(self.pending_displacement, default=None)
            if k is None or k not in self.pending_displacement or k not in self.pending_angle:
                return
            if self.sensorless and k > 0 and (k - 1) not in self.estimates:
                return
            self._step(k)

    def _step(self, k: int) -> None:
        if self.pending_plugin_params is not None:
            at = int(self.pending_plugin_params.get('switch_at_step', -1))
            if k >= at:
                self._install_plugins(self.pending_plugin_params)
                late = f' ({k - at} steps after the requested step {at})' if 0 <= at < k else ''
                self._move_setpoint(k, late)
                self.pending_plugin_params = None
                self.get_logger().info(f'step {k}: mode now {self.core.mode}{late}')
        if self.setpoint_ramp is not None:
            ramp, began = self.setpoint_ramp
            self.core.setpoint_m = ramp.at(k - began)
            if k - began + 1 >= ramp.steps:
                self.setpoint_ramp = None
        displacement = self.pending_displacement.pop(k)
        angle, speed, reading = self.pending_angle.pop(k)
        angle, speed = self.core.sense(angle, speed, reading)      # the angle sensor's reader
        if self.sensorless:
            speed = self.speed_hold.update(*self.estimates.pop(k - 1, (math.nan, 0.0, False)))
        command = self.core.step_sensed(displacement, angle, speed)
        if self.raw:
            self.pub_cmd.publish(COMMAND_CDR.encode(step_stamp_ns(k, self.period_ns, self.profile.control_rate_hz),
                                                    (k, *command.tolist(), self.core.faulted)))
        else:
            msg = self._command_msg
            stamp(msg.header, k, self.period_ns, self.profile.control_rate_hz)
            msg.step = k
            set_message_values(msg, CURRENT_FIELDS, command.tolist())
            msg.fault = self.core.faulted
            self.pub_cmd.publish(msg)
        if self.last_step < 0:
            self.first_step_cpu_s = time.process_time()
        self.last_step = k
        self.last_step_cpu_s = time.process_time()
        if self.core.fault_reason != self.reported_fault or k % int(self.params['status_period_steps']) == 0:
            self._publish_status()

    def _watchdog(self) -> None:
        if self.last_sample_wall is None or self.core.faulted:
            return
        silent = time.monotonic() - self.last_sample_wall
        if silent > float(self.params['stale_timeout_s']):
            self.core.declare_fault(f'displacement stale for {silent:.3f} s (> stale_timeout_s '
                                    f'{self.params["stale_timeout_s"]} s)')
            msg = CurrentCommand()
            msg.step = self.last_step + 1
            msg.fault = True
            self.pub_cmd.publish(msg)       # zero current
            self._publish_status()

    def _publish_status(self) -> None:
        msg = ControllerStatus()
        step = max(self.last_step, 0)
        stamp(msg.header, step, self.period_ns, self.profile.control_rate_hz)
        msg.step = step
        msg.fault = self.core.faulted
        msg.reason = self.core.fault_reason
        msg.mode = self.core.mode
        self.pub_status.publish(msg)
        if self.core.fault_reason and self.core.fault_reason != self.reported_fault:
            self.get_logger().error(f'commanding zero current: {self.core.fault_reason}')
        self.reported_fault = self.core.fault_reason

    def run(self) -> int:
        spinner = LockStepSpinner(self, self.hot_subscriptions, events='events' in GRAPH_VARIANT)
        master = ros_common.TimeMasterWatch(self, float(self.params['master_timeout_s']))
        wake_once = 'wake' in GRAPH_VARIANT
        gone = ''
        try:
            while not self.stop and not gone:
                spinner.spin_once(0.05, self._awaited() if wake_once else None)
                gone = master.poll()
        except ProfileError as clash:
            fail(self, str(clash), code=4)
        finally:
            spinner.shutdown()
        cpu = (f', {1e6 * (self.last_step_cpu_s - self.first_step_cpu_s) / self.last_step:.1f} us of CPU per step'
               if self.last_step > 0 else '')
        self.get_logger().info(f'stopping on {gone or self.stop.signal_name} after step {self.last_step}{cpu}')
        return 0


def main(args=None) -> int:
    return ros_common.run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
