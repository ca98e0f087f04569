"""plant_node: the simulated rig and the graph's time master.

``ros2 run amb_plant plant_node --ros-args --params-file <profile.yaml> [--params-file <scenario params>]``

Lock-step (default): for each control step k the node publishes ``amb/rotor_angle``, ``amb/displacement``,
``amb/coil_currents`` and ``amb/true_displacement`` for k, then waits until a ``amb/current_command``
with ``step == k`` arrives, applies it over [k, k+1) and goes on.  Results are therefore independent of
machine speed.  With ``realtime: true`` it instead paces steps by the wall clock and holds the latest
command (hardware-like; Python cannot keep a 12.5 kHz deadline, overruns are counted and reported) for at most
``trip_after_periods`` periods without a new command (a command with ``fault`` set, the controller's zero, is
applied but does not count as one): then the plant trips like a commercial AMB drive (coil
currents to zero, the rotor lands on the backup bearings, a ``trip`` event, exit code TRIPPED_EXIT_CODE, outcome
``tripped``; amb_plant.command_watchdog) and runs on to its end, commands ignored.

Transport: the step topics go out as CDR bytes (amb_common.step_cdr; the same bytes rclpy would write, so
every reader sees the same messages), ``amb/rotor_angle`` and ``amb/displacement`` first (what the controller
waits for), then ``amb/coil_currents`` / ``amb/true_displacement`` while the controller computes; the command
is taken as bytes too.  ``AMB_GRAPH_VARIANT`` (environment; bench/bench_lockstep.py ``--variants``) switches
the measured alternatives: ``''`` rclpy message objects and the rcl wait set, ``raw`` (bytes), ``events``
(rclpy's EventsExecutor instead of the wait set), the default ``raw,events``; ``overlap`` (a step's statistics
and events recorded while the next is computed) and ``wake`` (the controller sleeps on amb/displacement only)
measured no better (bench/bench_lockstep.py ``--variants``).

Flow control: with ``recorder_window_steps: W > 0`` the node does not publish step k until every reader
on ``progress_topics`` (default the recorder's ``amb/recorder_progress``; the harness adds balancing_node's
``amb/balancing_progress``) has acknowledged step k − W (std_msgs/UInt64, the recorder_node protocol), so a
slow reader slows the graph down instead of losing data (a reliable KEEP_LAST writer overwrites what a
reader has not taken once its history is full).

Parameters: every rig-profile parameter (amb_common.profiles), the disturbances as flat arrays
(amb_common.scenario.disturbances_to_parameters), and those in ``amb_common.node_parameters.PLANT_PARAMETERS``
(each with its description and range: ``ros2 param describe``).
The numerical work is amb_plant.simulator.PlantSimulator; this module only wires it.
"""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from amb_common import ros_common
from amb_common.reporting import write_json
from amb_common.run_claim import ClaimTaken, DomainClaim
from amb_common.channels import CURRENT_FIELDS, DISPLACEMENT_FIELDS, message_values, set_message_values
from amb_common.ros_common import EVENT_QOS, STEP_QOS, LockStepSpinner, fail, stamp, step_stamp_ns
from amb_common.step_cdr import layout_of

from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock
from std_msgs.msg import UInt64

from amb_interfaces.msg import CoilCurrents, CurrentCommand, Displacement, PlantEvent, RotorAngle
from amb_interfaces.srv import AttachMass

from amb_common.profiles import ProfileError
from amb_common.scenario import disturbances_from_parameters
from amb_common.disturbances import UnbalanceMass
from amb_common.node_parameters import PLANT_PARAMETERS
from amb_plant.command_watchdog import CommandWatchdog
from amb_plant.run_summary import RunStatistics
from amb_plant.simulator import PlantDiverged, PlantSimulator

# run_subscribers (['topic:count', ...], from the harness): the start gate waits for exactly this run's
# subscriptions on every step topic; without it, for displacement_subscribers (and the recorder)

RECORDER_READY = ros_common.PROGRESS_READY     # a flow-controlled reader's "subscribed, nothing taken yet"
DIVERGED_EXIT_CODE = 5          # the divergence guard ended the run (simulator docstring); summary 'diverged'
TRIPPED_EXIT_CODE = 6           # real-time mode: the controller was silent too long, the plant tripped; 'tripped'

EVENT_KINDS = {'touchdown': PlantEvent.TOUCHDOWN, 'liftoff': PlantEvent.LIFTOFF,
               'saturation': PlantEvent.SATURATION, 'saturation_end': PlantEvent.SATURATION_END,
               'mass_changed': PlantEvent.MASS_CHANGED, 'diverged': PlantEvent.DIVERGED,
               'adc_clip': PlantEvent.ADC_CLIP, 'adc_clip_end': PlantEvent.ADC_CLIP_END, 'trip': PlantEvent.TRIP}
WARNING_EVENTS = ('touchdown', 'saturation', 'adc_clip', 'diverged', 'trip')
GRAPH_VARIANT = set(os.environ.get('AMB_GRAPH_VARIANT', 'raw,events').split(','))   # experiment toggle
ANGLE_CDR, DISPLACEMENT_CDR = layout_of(RotorAngle), layout_of(Displacement)
CURRENTS_CDR, COMMAND_CDR = layout_of(CoilCurrents), layout_of(CurrentCommand)


class PlantNode(Node):
    def __init__(self, stop):
        super().__init__('plant_node', automatically_declare_parameters_from_overrides=True)
        self.stop = stop
        try:
            ros_common.declare_parameters(self, PLANT_PARAMETERS)
            self.claim = self._claim_namespace(str(self.get_parameter('run_id').value))
            self.profile = ros_common.profile_from_node(self)
            params = ros_common.all_parameters(self)
            disturbances = disturbances_from_parameters(params, self.profile)
            self.duration_s = float(params['duration_s'])
            if not math.isfinite(self.duration_s) or self.duration_s <= 0.0:
                raise ProfileError('duration_s', f'must be > 0, got {self.duration_s}')
            # the plant's truth.* / imperfections.* / modes.* come with its parameters (amb_plant.truth)
            self.plant = PlantSimulator(self.profile, disturbances, seed=int(params['seed']),
                                        initial_state=str(params['initial_state']), plant_parameters=params)
            PlantSimulator.warm_up(self.profile, params)
        except ProfileError as error:
            fail(self, str(error))
        self.params = params
        p = self.profile
        self.n_steps = int(round(self.duration_s * p.control_rate_hz))
        self.period_ns = ros_common.exact_period_ns(p.control_rate_hz)
        self.pub_angle = self.create_publisher(RotorAngle, 'amb/rotor_angle', STEP_QOS)
        self.pub_disp = self.create_publisher(Displacement, 'amb/displacement', STEP_QOS)
        self.pub_curr = self.create_publisher(CoilCurrents, 'amb/coil_currents', STEP_QOS)
        self.pub_true = (self.create_publisher(Displacement, 'amb/true_displacement', STEP_QOS)
                         if params['publish_truth'] else None)
        self.pub_events = self.create_publisher(PlantEvent, 'amb/plant_events', EVENT_QOS)
        self.pub_clock = self.create_publisher(Clock, '/clock', 10)
        self.raw = 'raw' in GRAPH_VARIANT
        command_sub = (self.create_subscription(CurrentCommand, 'amb/current_command', self._on_command_cdr, STEP_QOS,
                                                raw=True) if self.raw else
                       self.create_subscription(CurrentCommand, 'amb/current_command', self._on_command, STEP_QOS))
        self.command_sub = command_sub
        self.step_publishers = {'amb/rotor_angle': self.pub_angle, 'amb/displacement': self.pub_disp,
                                'amb/coil_currents': self.pub_curr}
        if self.pub_true is not None:
            self.step_publishers['amb/true_displacement'] = self.pub_true
        try:
            self.run_subscribers = ros_common.run_subscribers(params)
        except ProfileError as error:
            fail(self, str(error))
        self.realtime_step = -1         # real-time mode: the step being paced (late commands are older)
        self.late_commands = 0
        self.commands_received = 0      # command messages without a fault (the real-time watchdog's "arrived")
        try:
            self.watchdog = CommandWatchdog(params['trip_after_periods'])
        except ProfileError as error:
            fail(self, str(error))
        self.recorder_window = int(params['recorder_window_steps'])
        self.acks: dict[str, int | None] = {str(t): None for t in params['progress_topics']}   # None: not heard
        progress_subs = [self.create_subscription(UInt64, t, lambda msg, t=t: self._on_progress(t, msg), EVENT_QOS)
                         for t in self.acks]
        self.create_service(AttachMass, 'amb/attach_mass', self._on_attach_mass)
        self.command_step = -1
        self.awaited_step = -2          # lock-step: the step whose command the loop waits for
        self.command = np.zeros(5)
        self.stats = RunStatistics(p.control_period_s, float(params['settle_tolerance_m']), p.backup_clearance_m,
                                   p.current_limit_a, self.plant.current_adc_full_scale_a,
                                   str(params['initial_state']))
        self.trace = ({'step': [], 'displacement_m': [], 'true_displacement_m': [], 'currents_a': [],
                      'command_a': [], 'angle_rad': [], 'revolutions': [], 'speed_hz': [], 'pulse_count': [],
                      'last_pulse_step': [], 'true_speed_hz': []}
                      if params['trace_file'] else None)
        self.pending_speed_command = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.spinner = LockStepSpinner(self, [command_sub, *progress_subs], events='events' in GRAPH_VARIANT)
        self._messages = (RotorAngle(), Displacement(), Displacement(), CoilCurrents())
        self.clock_decimation = int(params['clock_decimation'])
        self._unrecorded = None         # overlap: (measurement, command) of the step advanced, not yet recorded

    # ----------------------------------------------------------------------------- callbacks
    def _on_command(self, msg: CurrentCommand) -> None:
        self._command(msg.step, message_values(msg, CURRENT_FIELDS), bool(msg.fault))

    def _on_command_cdr(self, raw: bytes) -> None:
        try:
            values = COMMAND_CDR.decode(raw)
        except ValueError as error:
            self.get_logger().error(f'amb/current_command: dropped a message that is not a CurrentCommand: {error}')
            return
        self._command(values[0], np.array(values[1:6]), bool(values[6]))

    def _command(self, step: int, currents: np.ndarray, fault: bool = False) -> None:
        if not fault:
            self.commands_received += 1     # a faulted controller's (zero) command does not re-arm the watchdog
        if self.watchdog.tripped:
            return                      # real-time mode, tripped: the drive is off, commands change nothing
        if step < self.realtime_step:
            self.late_commands += 1     # arrived after its step's deadline (real-time mode)
        if self.command_step == self.awaited_step != step:
            # lock-step: the awaited step's command is in and must not be overwritten by a later one taken in
            # the same spin (a controller's stale fault for the next step, when the plant was slow): the
            # controller answers that step again once it has been published
            return
        self.command_step = step
        self.command = currents

    def _on_progress(self, topic: str, msg: UInt64) -> None:
        value = -1 if msg.data == RECORDER_READY else int(msg.data)    # READY: "nothing taken yet"
        self.acks[topic] = value if self.acks[topic] is None else max(self.acks[topic], value)

    @property
    def recorder_ready(self) -> bool:
        """Every flow-controlled reader has said it is up."""
        return all(value is not None for value in self.acks.values())

    @property
    def recorder_progress(self) -> int:
        """The last step every flow-controlled reader has acknowledged (-1: none yet)."""
        if not self.acks:          # every reader has gone: nothing to wait for
            return self.n_steps
        return min((-1 if value is None else value) for value in self.acks.values())

    def _readers_acked(self, step: int) -> bool:
        """Whether every flow-controlled reader still in the graph has acknowledged ``step`` (one that has
        gone -- balancing_node after its run -- no longer holds the plant back)."""
        if self.recorder_progress >= step:
            return True
        for topic, value in list(self.acks.items()):
            if value is not None and value < step and self.count_publishers(topic) == 0:
                self.get_logger().warning(f'{topic}: its reader has gone at step {value}; not waiting for it')
                del self.acks[topic]
        return self.recorder_progress >= step

    def _speed_command(self, changes) -> tuple[float, float] | None:
        """(target [Hz], rate [Hz/s]) that a request sets, None if it sets neither."""
        values = {p.name: p.value for p in changes}
        if 'speed.command_hz' not in values and 'speed.command_rate_hz_s' not in values:
            return None
        return (values.get('speed.command_hz', self.params['speed.command_hz']),
                values.get('speed.command_rate_hz_s', self.params['speed.command_rate_hz_s']))

    def _on_set_parameters(self, changes) -> SetParametersResult:
        """Validate a speed command (``speed.command_hz``) with no side effect."""
        command = self._speed_command(changes)
        if command is None or command[0] < 0.0:
            return SetParametersResult(successful=True)
        target, rate = command
        try:
            self.plant.disturbances.speed.ramp_from(self.plant.time_s, float(target), float(rate))  # validate
            if target >= 0.5 * self.profile.control_rate_hz:
                raise ProfileError('speed.command_hz', f'{target} Hz is above the Nyquist rate')
        except (ProfileError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, changes) -> None:
        """An accepted speed command takes effect at the next step boundary (or at speed.command_at_step)."""
        for p in changes:
            if p.name == 'speed.command_at_step':
                self.params['speed.command_at_step'] = p.value
            elif p.name == 'end_at_step' and p.value >= 0:      # a reader's run is done: end early
                self.params['end_at_step'] = p.value
                self.n_steps = min(self.n_steps, max(int(p.value), self.plant.step_index) + 1)
                self.get_logger().info(f'end_at_step {p.value}: the run ends after step {self.n_steps - 1}')
        command = self._speed_command(changes)
        if command is None:
            return
        target, rate = command
        self.params.update({'speed.command_hz': target, 'speed.command_rate_hz_s': rate})
        if target >= 0.0:
            self.pending_speed_command = (float(target), float(rate), int(self.params['speed.command_at_step']))

    def _on_attach_mass(self, request, response):
        radius = request.radius_m if request.radius_m > 0.0 else self.profile.correction_radius_m
        try:
            self.plant.attach_mass(UnbalanceMass(request.plane, request.mass_kg, request.angle_rad, radius))
        except ProfileError as error:
            response.success = False
            response.message = str(error)
            return response
        response.success = True
        response.message = (f'attached {request.mass_kg * 1e6:.1f} mg at {math.degrees(request.angle_rad):.1f} deg '
                            f'on plane {request.plane} from step {self.plant.step_index}')
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------------------ publishing
    def _publish(self, meas) -> None:
        if self.raw:
            self._publish_cdr(meas)
            return
        # one message object per topic, refilled every step: construction costs more than the fields
        angle, disp, true, curr = self._messages
        stamp(angle.header, meas.step, self.period_ns, self.profile.control_rate_hz)
        angle.step = meas.step
        angle.angle_rad = meas.angle_rad
        angle.revolutions = meas.revolutions
        angle.speed_hz = meas.speed_hz
        angle.sensor_kind = meas.sensor_kind
        angle.pulse_count = meas.pulse_count
        angle.last_pulse_step = meas.last_pulse_step
        self.pub_angle.publish(angle)
        for publisher, msg, values in ((self.pub_disp, disp, meas.displacement_m),
                                       (self.pub_true, true, meas.true_displacement_m)):
            if publisher is None:
                continue
            msg.header.stamp = angle.header.stamp
            msg.step = meas.step
            set_message_values(msg, DISPLACEMENT_FIELDS, values.tolist())
            publisher.publish(msg)
        curr.header.stamp = angle.header.stamp
        curr.step = meas.step
        set_message_values(curr, CURRENT_FIELDS, meas.currents_a.tolist())
        self.pub_curr.publish(curr)
        if self.clock_decimation > 0 and meas.step % self.clock_decimation == 0:
            clock = Clock()
            clock.clock = angle.header.stamp
            self.pub_clock.publish(clock)

    def _publish_cdr(self, meas) -> None:
        """The step's messages as CDR bytes (amb_common.step_cdr): rclpy's message conversion is the dearer part
        of a publish.  amb/displacement goes last: the controller sleeps on it alone and finds the angle in."""
        k = meas.step
        ns = step_stamp_ns(k, self.period_ns, self.profile.control_rate_hz)
        self.pub_angle.publish(ANGLE_CDR.encode(ns, (k, meas.angle_rad, meas.revolutions, meas.speed_hz,
                                                     meas.sensor_kind, meas.pulse_count, meas.last_pulse_step)))
        if 'wake' in GRAPH_VARIANT:
            self.pub_curr.publish(CURRENTS_CDR.encode(ns, (k, *meas.currents_a.tolist())))
            if self.pub_true is not None:
                self.pub_true.publish(DISPLACEMENT_CDR.encode(ns, (k, *meas.true_displacement_m.tolist())))
            self.pub_disp.publish(DISPLACEMENT_CDR.encode(ns, (k, *meas.displacement_m.tolist())))
        else:
            self.pub_disp.publish(DISPLACEMENT_CDR.encode(ns, (k, *meas.displacement_m.tolist())))
            self.pub_curr.publish(CURRENTS_CDR.encode(ns, (k, *meas.currents_a.tolist())))
            if self.pub_true is not None:
                self.pub_true.publish(DISPLACEMENT_CDR.encode(ns, (k, *meas.true_displacement_m.tolist())))
        if self.clock_decimation > 0 and k % self.clock_decimation == 0:
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(ns, 1_000_000_000)
            self.pub_clock.publish(clock)

    def _publish_events(self) -> None:
        for event in self.plant.take_events():
            msg = PlantEvent()
            stamp(msg.header, event.step, self.period_ns, self.profile.control_rate_hz)
            msg.step = event.step
            msg.kind = EVENT_KINDS[event.kind]
            msg.channel = event.channel
            msg.value = float(event.value)
            msg.description = event.description
            self.pub_events.publish(msg)
            self.stats.event(event.kind, event.step, event.channel, event.description)
            if event.kind in WARNING_EVENTS:
                self.get_logger().warning(f'step {event.step}: {event.description}')
            else:
                self.get_logger().info(f'step {event.step}: {event.description}')

    # ------------------------------------------------------------------------------------ loop
    def _spin_until(self, condition, timeout_s: float, what: str) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if self.stop:
                return False
            if time.monotonic() > deadline:
                fail(self, f'timed out after {timeout_s:.1f} s waiting for {what}', code=3)
            self.spinner.spin_once(0.05)
        return True

    def _claim_namespace(self, run_id: str) -> DomainClaim:
        """One time master per namespace and ROS domain: the claim is taken before any endpoint exists, so
        a second plant is refused at once, whether or not discovery has shown it the first (under load that
        can take longer than any start-up timeout).  A plant on another host is caught by the graph check
        (:meth:`_check_clash`)."""
        namespace = self.get_namespace()
        holder = f'plant_node of run {run_id}' if run_id else 'plant_node started by hand'
        try:
            return DomainClaim(f'plant{namespace}', holder)
        except ClaimTaken as taken:
            fail(self, f'run clash: namespace {namespace} on ROS_DOMAIN_ID {taken.domain} already has a time master '
                       f'({taken.holder}); another run uses it, this plant does not start', code=4)

    def _check_clash(self) -> None:
        """One time master, one controller, one recorder per run: more publishers are another run's."""
        for topic in ('amb/displacement', 'amb/current_command', *self.acks):
            count = self.count_publishers(topic)
            if count > 1:
                name = self.resolve_topic_name(topic)
                who = ', '.join(f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                                for i in self.get_publishers_info_by_topic(name))
                fail(self, f'run clash: {count} publishers of {name} ({who}); another run uses namespace '
                           f'{self.get_namespace()} (run_id {self.params["run_id"]!r})', code=4)

    def _wait_for_graph(self) -> bool:
        timeout = float(self.params['startup_timeout_s'])
        if self.run_subscribers:
            # the harness' run: exactly its subscriptions matched on every step topic, its controller's
            # command publisher matched, and the recorder's READY (if it records)
            needed = {t: self.run_subscribers.get(t, 0) for t in self.step_publishers}

            def ready():
                self._check_clash()
                return (all(self.step_publishers[t].get_subscription_count() >= n for t, n in needed.items())
                        and self.command_sub.get_publisher_count() >= 1
                        and (self.recorder_window <= 0 or self.recorder_ready))

            what = ("this run's subscriptions (" + ', '.join(f'{t} {n}' for t, n in needed.items())
                    + '), its controller' + (' and its recorder' if self.recorder_window > 0 else ''))
            return self._spin_until(ready, timeout, what)
        needed = max(1, int(self.params['displacement_subscribers']))

        def controller():
            self._check_clash()
            return (self.pub_disp.get_subscription_count() >= needed
                    and self.count_publishers('amb/current_command') > 0)

        def recorder():
            self._check_clash()
            return (self.recorder_ready and all(pub.get_subscription_count() >= 1 for pub in step_publishers)
                    and self.pub_disp.get_subscription_count() >= 2 and self.pub_angle.get_subscription_count() >= 2)

        step_publishers = list(self.step_publishers.values())
        ok = self._spin_until(controller, timeout, 'a controller (subscriber of amb/displacement, publisher of '
                                                   'amb/current_command)')
        if ok and self.recorder_window > 0:
            ok = self._spin_until(recorder, timeout, 'the recorder')
        return ok

    def run(self) -> int:
        p = self.profile
        if not self._wait_for_graph():
            return self._finish(interrupted=True)
        self.get_logger().info(f'{p.name}: {self.n_steps} steps of {p.control_period_s * 1e6:.1f} us '
                               f'({self.duration_s} s simulated), lock-step={not self.params["realtime"]}')
        if self.params['realtime']:
            return self._run_realtime()
        timeout = float(self.params['command_timeout_s'])
        start, cpu_start = time.monotonic(), time.process_time()
        overlap = 'overlap' in GRAPH_VARIANT
        for k in range(self.n_steps):
            if k >= self.n_steps:             # end_at_step set while running
                break
            if self.recorder_window > 0 and k - self.recorder_window > self.recorder_progress:
                if not self._spin_until(lambda k=k: self._readers_acked(k - self.recorder_window), timeout,
                                        f'{", ".join(self.acks)} to acknowledge step {k - self.recorder_window}'):
                    return self._finish(interrupted=True)
            meas = self.plant.measure()
            self.awaited_step = k
            self._publish(meas)
            if overlap:
                self._record_previous()
            if not self._spin_until(lambda k=k: self.command_step == k, timeout, f'the current command of step {k}'):
                return self._finish(interrupted=True)
            if overlap:
                self._unrecorded = (meas, self.command)
            else:
                self._record(meas, self.command)
            if not self._advance(self.command, publish_events=not overlap):
                return self._finish(interrupted=False)
            if self.pending_speed_command is not None and self.plant.step_index >= self.pending_speed_command[2]:
                target, rate, at = self.pending_speed_command
                self.pending_speed_command = None
                self.plant.command_speed(target, rate)
                late = f' ({self.plant.step_index - at} steps late)' if 0 <= at < self.plant.step_index else ''
                self.get_logger().info(f'step {self.plant.step_index}: speed command {target:g} Hz '
                                       f'at {rate:g} Hz/s{late}')
        self.wall_time_s = time.monotonic() - start
        self.cpu_time_s = time.process_time() - cpu_start
        if self.recorder_window > 0:
            self._spin_until(lambda: self._readers_acked(self.n_steps - 1), timeout, 'the flow-controlled readers to '
                                                                                     'finish')
        return self._finish(interrupted=False)

    def _run_realtime(self) -> int:
        """Steps paced by the wall clock; the latest command is held, for at most ``trip_after_periods``
        periods without a new one, then the plant trips (module docstring).  Counted until the trip: deadline
        misses (no command for step k by the end of its period: the plant applies an older one), late commands
        (arrived after their step's deadline); over the run: overruns (the loop itself a whole period behind)."""
        period = self.profile.control_period_s
        overruns = misses = 0
        start = None
        received = 0
        zero = np.zeros(5)
        for k in range(self.n_steps):
            if k >= self.n_steps:             # end_at_step set while running
                break
            if self.stop:
                self.overruns, self.deadline_misses = overruns, misses
                return self._finish(interrupted=True)
            self.realtime_step = k
            meas = self.plant.measure()
            self._publish(meas)
            if start is None:
                # the clock starts once the loop is closed: step 0 waits for its command (the first
                # message of a freshly matched pair is slow; that is start-up, not a missed deadline)
                if not self._spin_until(lambda: self.command_step == 0, float(self.params['command_timeout_s']),
                                        'the current command of step 0'):
                    return self._finish(interrupted=True)
                start = time.monotonic() - period
            deadline = start + (k + 1) * period
            while True:
                self.spinner.spin_once(max(0.0, deadline - time.monotonic()))
                if time.monotonic() >= deadline:
                    break
            if not self.watchdog.tripped:
                if self.command_step != k:
                    misses += 1
                arrived, received = self.commands_received != received, self.commands_received
                if self.watchdog.period(k, arrived):
                    limit = self.watchdog.limit_periods
                    self.plant.trip(f'no new command in {limit + 1} periods (the last one held {limit}, '
                                    f'{limit * period * 1e3:.4g} ms: trip_after_periods)')
            if time.monotonic() > deadline + period:
                overruns += 1
            command = zero if self.watchdog.tripped else self.command
            self._record(meas, command)
            if not self._advance(command):
                self.overruns = overruns
                return self._finish(interrupted=False)
        self.wall_time_s = time.monotonic() - start
        self.overruns, self.deadline_misses = overruns, misses
        return self._finish(interrupted=False)

    def close(self) -> None:
        self.spinner.shutdown()
        self.claim.release()

    def _record_previous(self) -> None:
        """The statistics, trace and events of the step last advanced (overlap: done while the controller
        computes the next step, since they are not on the lock-step path)."""
        if self._unrecorded is not None:
            self._record(*self._unrecorded)
            self._unrecorded = None
        self._publish_events()

    def _advance(self, command, publish_events: bool = True) -> bool:
        """Step the plant and publish its events; False when the divergence guard ended the run."""
        try:
            self.plant.advance(command)
        except PlantDiverged as diverged:
            self.get_logger().error(f'step {diverged.event.step}: the plant diverged, the run ends: '
                                    f'{diverged.event.description}')
            self._publish_events()
            return False
        finally:
            self.stats.contact(self.plant.in_contact, self.plant.max_penetration_m)
        if publish_events:
            self._publish_events()
        return True

    def _record(self, meas, command) -> None:
        self.stats.sample(meas, command)
        if self.trace is not None:
            for key in ('displacement_m', 'true_displacement_m', 'currents_a'):
                self.trace[key].append(getattr(meas, key))
            self.trace['command_a'].append(command.copy())
            self.trace['step'].append(meas.step)
            self.trace['angle_rad'].append(meas.angle_rad)
            self.trace['revolutions'].append(meas.revolutions)
            self.trace['speed_hz'].append(meas.speed_hz)
            self.trace['pulse_count'].append(meas.pulse_count)
            self.trace['last_pulse_step'].append(meas.last_pulse_step)
            self.trace['true_speed_hz'].append(meas.true_speed_hz)       # ground truth, for analysis

    def _finish(self, interrupted: bool) -> int:
        self._record_previous()
        summary = self.stats.as_dict()
        summary.update({'profile': self.profile.name, 'interrupted': interrupted,
                        'stop_signal': self.stop.signal_name,
                        'wall_time_s': getattr(self, 'wall_time_s', None),
                        'cpu_time_s': getattr(self, 'cpu_time_s', None),    # of this process, while stepping
                        'steps_per_s': (summary['steps'] / self.wall_time_s
                                        if getattr(self, 'wall_time_s', None) else None),
                        'realtime': bool(self.params['realtime']),
                        'realtime_overruns': getattr(self, 'overruns', None),
                        'run_id': self.params['run_id'], 'namespace': self.get_namespace()})
        if self.params['realtime']:
            misses = getattr(self, 'deadline_misses', 0)
            trip = self.watchdog.trip_step
            watched = summary['steps'] if trip is None else min(summary['steps'], trip + 1)  # deadlines to the trip
            summary.update({'deadline_misses': misses, 'late_commands': self.late_commands,
                            'deadline_miss_rate': misses / watched if watched else None,
                            'trip_after_periods': self.watchdog.limit_periods, 'tripped': trip is not None,
                            'trip_step': trip, 'held_periods': self.watchdog.held_periods})
        if self.params['summary_file']:
            write_json(self.params['summary_file'], summary)
        if self.trace is not None:
            np.savez(self.params['trace_file'], **{k: np.asarray(v) for k, v in self.trace.items()})
        outcome = ('interrupted' if interrupted else 'diverged' if summary['diverged'] else
                   'tripped' if summary.get('tripped') else 'complete')
        self.get_logger().info(f'run {outcome}: ' + json.dumps(summary))
        return DIVERGED_EXIT_CODE if summary['diverged'] else TRIPPED_EXIT_CODE if summary.get('tripped') else 0


def main(args=None) -> int:
    return ros_common.run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
