"""balancing_node: zero-current unbalance identification on the running graph (or from a bag).

``ros2 run amb_balancing balancing_node --ros-args --params-file <profile.yaml> -p method:=zorc [-p attach:=true]``

On request (service ``amb/start_balancing``, amb_interfaces/StartBalancing, answered when the run has
finished; or once automatically at the simulated time ``auto_start_s``) it

1. refuses unless rotor angles arrive, the rotor spins, has not touched down and the speed is not near a
   resonance (``balancing.check_speed``);
2. switches the controller (``<controller_node>/set_parameters``) to zero-current control,
   ``suppression.method`` = ``method`` (zorc | notch), with ``suppression.design_speeds_hz`` = [speed];
3. waits ``settle_s`` of simulated time (counted in ``amb/displacement`` steps), captures a whole number of
   revolutions of ``amb/displacement``, ``amb/coil_currents`` and ``amb/rotor_angle``: ``revolutions``, or
   with ``revolutions`` 0 (the default) as many as amb_balancing.capture_rule asks for (a pilot, then one
   capture long enough for the declared 1× standard error), as in-process;
4. identifies the unbalance and the correction masses with the shared procedure
   ``procedure.balance_without_trial_weights`` (the same code as the in-process path; this node is just
   another *rig*: :class:`GraphRig`, a ``procedure.BalancingRig``), publishes ``amb/balancing_result``
   (amb_interfaces/BalancingResult), logs a summary, writes it to ``result_file`` (JSON) and answers the
   service request with it;
5. with ``attach: true`` attaches the correction of each plane through ``amb/attach_mass``;
6. switches the controller back to its previous ``suppression.*`` values.

A refusal is logged with its reason, written to ``result_file`` (``ok: false``, ``code``, ``reason``),
answered (``ok`` false) and nothing is published.  The checks before anything is switched are
:func:`check_graph_ready` (no rotor angle, touchdown, no speed, resonance — ROS-free, unit-tested); during
a capture a touchdown, a speed change, or a graph that stops before the capture is complete (``too few
revolutions``: the revolutions actually recorded are fitted and counted) refuse as well.  A request while
a run is in progress is refused at once (code ``busy``).

Runout compensation (``compensation``): ``none`` (thesis eq 4.38, runout neglected) or ``slow_roll``: the
node commands the plant's motor (its ``speed.command_hz`` parameter) down to ``slow_roll_hz`` for a PID
capture, then back (the same procedure as in-process ``balance_scenario``).

Identification model (``calibration``, amb_balancing.self_calibration): ``nominal``, ``stiffness``,
``response`` or ``measured``, the same procedure as in-process; the default ``auto`` is ``measured`` on the
graph and ``nominal`` on a bag (a recording cannot inject).  ``measured`` with ``compensation: slow_roll``
also injects under the PID at the slow-roll speed (``excitation.mode: forward_circle`` with
``suppression.method: none``).  For ``stiffness`` the node first commands the plant's motor
to ``slow_roll_hz`` (``speed.command_hz``, as for the slow roll), sets the static offsets one after the other
on the controller (``setpoint_m``, ramped over ``setpoint_ramp_s`` = rigs.RAMP_S), averages the measured
displacement and coil current of each over whole revolutions (the sensor runout averages out:
self_calibration.calibrate_stiffness), puts the controller's setpoint back and brings the rotor back to
speed; the ZORC gain of the calibrated loop is set as ``suppression.zorc.gain``.  ``response`` adds two
captures with a forward circle injected on plane A, then B (``excitation.mode: forward_circle`` at the
running speed, behind the zero-current plug-in).  Every controller parameter a run changes is put back at
its end.  A bag cannot do either: refused with the reason (code ``calibration``).

Bag mode: ``-p bag:=<dir>`` reads a recording (``rigs.BagRig``) made under zero-current control,
takes the last ``revolutions`` (0: capture_rule.PILOT_REVOLUTIONS; a recording cannot be extended) whole
revolutions of ``bag_window_s`` ('t0:t1', default the whole bag), identifies, publishes / prints / writes the
result and exits (exit code 0; 2 on a refusal or a bad bag).

The rig geometry comes from the profile parameters (``--params-file <profile.yaml>``, read with
``ros_common.profile_from_node``) or, if those are not given, from the parameter ``profile`` (a profile
name or YAML path).  Every parameter of the node is declared with its description and range
(``ros2 param describe /balancing_node <name>``).
"""
from __future__ import annotations

import json
import math
import time

import numpy as np

from amb_common import ros_common
from amb_common.angle_sensing import AngleReader, angle_sensor_of
from amb_common.channels import CURRENT_FIELDS, DISPLACEMENT_FIELDS
from amb_common.profiles import ProfileError, load_profile
from amb_common.reporting import jsonable, write_json
from amb_common.ros_common import EVENT_QOS, INT64_MAX, STEP_QOS, DeferredService, ParameterSpec, fail, stamp
from amb_controller.core import SetpointRamp

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import UInt64

from amb_interfaces.msg import BalancingResult, CoilCurrents, Displacement, PlantEvent, RotorAngle
from amb_interfaces.srv import AttachMass, StartBalancing

from amb_balancing import balancing as bal
from amb_balancing import procedure
from amb_balancing.rigs import RAMP_S, SWITCH_LEAD_STEPS, BagRig, capture_steps, static_mean, static_mean_steps

METHODS = ('zorc', 'notch')
COMPENSATIONS = ('none', 'slow_roll', 'two_speed')
BALANCING_PARAMETERS = {
    'method': ParameterSpec('zorc', 'zero-current control plug-in of the controller: zorc | notch'),
    'ident': ParameterSpec('zero_current', f'identification formula: {" | ".join(bal.IDENT_METHODS)}'),
    'revolutions': ParameterSpec(0, 'whole revolutions per capture; 0: each capture as long as its 1× standard '
                                    'error needs (amb_balancing.capture_rule, as in-process)', (0, 1_000_000)),
    'settle_s': ParameterSpec(0.15, 'simulated time between switching to zero current and the capture [s]',
                              (0.0, 3600.0)),
    'attach': ParameterSpec(False, 'attach the computed correction through amb/attach_mass'),
    'attach_rounded': ParameterSpec(False, 'attach the disc-rounded correction instead of the exact one'),
    'auto_start_s': ParameterSpec(-1.0, '>= 0: start once when the simulated time reaches this [s]; -1: never',
                                  (-1.0, 1e6)),
    'exit_after_run': ParameterSpec(False, 'exit after the first run (graph mode)'),
    'end_graph_after_run': ParameterSpec(False, "with exit_after_run: end the graph too (the plant's end_at_step, "
                                                'scheduled like every change), for a duration_s that only bounds '
                                                'the adaptive capture lengths'),
    'margin': ParameterSpec(0.2, 'resonance margin of balancing.check_speed (fraction of the mode)', (0.0, 10.0)),
    'speed_tolerance': ParameterSpec(0.01, 'relative speed change allowed during a capture', (0.0, 1.0)),
    'controller_node': ParameterSpec('controller_node', 'whose suppression.method is switched', read_only=True),
    'plant_node': ParameterSpec('plant_node', "whose speed.command_hz brings the rig to a capture's speed",
                                read_only=True),
    'speed_rate_hz_s': ParameterSpec(500.0, 'ramp rate of those speed commands [Hz/s]', (0.0, 1e6)),
    # scheduled ahead (switch_at_step / speed.command_at_step) so that the changes land on a known step
    # whatever the service latency: the lock-step run is deterministic
    'switch_lead_steps': ParameterSpec(SWITCH_LEAD_STEPS, 'controller switches and speed commands are scheduled '
                                                          'this many steps after the previous milestone',
                                       (0, INT64_MAX)),
    'compensation': ParameterSpec('none', f'runout compensation: {" | ".join(COMPENSATIONS)} (slow_roll: a PID '
                                          'capture at slow_roll_hz)'),
    'slow_roll_hz': ParameterSpec(0.0, 'speed of the slow-roll capture [Hz]; 0: 30 Hz if clear of the loop\'s modes '
                                       'and S0 peaks, else 0.75 of the lowest (procedure.auto_slow_roll_hz)',
                                  (0.0, 1e6)),
    'calibration': ParameterSpec('auto', f'identification model: auto | {" | ".join(procedure.CALIBRATIONS)} '
                                         '(amb_balancing.self_calibration: static offsets on the slowly turning '
                                         'rotor, then injections at speed; not from a bag; auto: measured on the '
                                         'graph, nominal on a bag)'),
    'rotor_angle_topic': ParameterSpec('amb/rotor_angle', 'where the rotor angle arrives', read_only=True),
    'timeout_s': ParameterSpec(20.0, 'wall time without graph progress (or a service answer) before refusing [s]',
                               (0.0, 1e6)),
    'result_file': ParameterSpec('', 'JSON summary of the last run (result or refusal)'),
    'bag': ParameterSpec('', 'identify from this bag instead of the graph, then exit', read_only=True),
    'bag_window_s': ParameterSpec('', "'t0:t1' window of the bag [s] ('' = the whole bag)", read_only=True),
    'profile': ParameterSpec('', 'profile name or path when the profile parameters are not given', read_only=True),
    'holes': ParameterSpec(36, 'holes of the disc for the rounded correction', (1, 1_000_000)),
    'mass_step_kg': ParameterSpec(10.0e-6, 'mass step of the rounded correction [kg]', (0.0, 1.0)),
    'master_timeout_s': ros_common.MASTER_TIMEOUT_PARAMETER,
    'run_id': ros_common.RUN_ID_PARAMETER,
}

PROGRESS_TOPIC = 'amb/balancing_progress'     # this node's acknowledgements (ros_common.PROGRESS_READY)
# what a zero-current switch may change besides suppression.method, saved at the first and put back after
SAVED_SWITCH_PARAMETERS = ('suppression.zorc.gain', 'excitation.channel', 'excitation.mode', 'excitation.amplitude_m',
                           'excitation.frequency_hz', 'excitation.start_s')

def check_graph_ready(profile, *, last_step: int, last_angle_step: int, in_contact: bool,
                      speed_hz: float | None, margin: float = 0.2, max_angle_lag_steps: int = 2500,
                      angle_topic: str = 'amb/rotor_angle') -> float:
    """The node's refusals before a run, without ROS; returns the running speed [Hz].

    Raises :class:`balancing.BalancingRefused` (codes no_displacement, no_angle, touchdown, no_speed,
    resonance) with the reason.  The angle counts as arriving while it lags the displacement by at most
    ``max_angle_lag_steps``: on a loaded machine the executor serves one topic's callbacks behind another's
    (~100 steps seen), so only a much longer silence means the encoder has stopped.
    """
    if last_step < 0:
        raise bal.BalancingRefused('no amb/displacement has arrived: the graph is not running', 'no_displacement')
    if last_angle_step < 0 or last_angle_step < last_step - max_angle_lag_steps or speed_hz is None:
        raise bal.BalancingRefused(f'no rotor angle: {angle_topic} is not arriving (last angle step '
                                   f'{last_angle_step}, last displacement step {last_step}); synchronous '
                                   'identification needs the once-per-revolution reference', 'no_angle')
    if in_contact:
        raise bal.BalancingRefused('the rotor is on its backup bearings (touchdown after lift-off); a rubbing '
                                   'rotor does not obey the free-rotor model', 'touchdown')
    bal.check_speed(profile, float(speed_hz), margin)
    return float(speed_hz)


class GraphRig:
    """:class:`procedure.SessionRig` on the ROS graph: captures from the topics, masses through amb/attach_mass;
    the self-calibrations' static offsets (``setpoint_m``) and injections (``excitation.*``) through the
    controller's parameters, with the semantics of :class:`rigs.InProcessRig`."""

    can_inject = True     # capture(..., injection=...) and static_means: the self-calibrations run on it

    def __init__(self, node: 'BalancingNode'):
        self.node = node
        self.touched_down = False
        self.captures: list[dict] = []
        self.attached: list[dict] = []
        self.zero_current_gain: float | None = None     # ZORC gain (None: the controller's own)

    def static_means(self, setpoints_m, settle_s: float = 0.15, average_s: float = 0.05,
                     roll_hz: float = 0.0) -> list:
        """(InProcessRig.static_means.)  The plant's motor is commanded to ``roll_hz`` (``speed.command_hz``;
        0: at rest), then each setpoint is set on the controller (``setpoint_m``, ramped over ``rigs.RAMP_S``
        in the stages of amb_controller.core.SetpointRamp), ``settle_s`` waited and the measured displacement
        and coil current averaged by rigs.static_mean (rolling: over whole revolutions of the recorded rotor
        angle); the setpoint goes back to the controller's own at the end (the next capture brings the rotor
        back to speed)."""
        node = self.node
        rate = node.profile.control_rate_hz
        if node.speed_hz is None:
            raise bal.BalancingRefused('no rotor speed known yet (no rotor angle)', 'no_angle')
        if abs(node.speed_hz - roll_hz) > max(1e-6 * max(roll_hz, 1.0),
                                              1.01 * node.angle_reader.sensor.speed_resolution_hz(roll_hz)):
            node.bring_to_speed(roll_hz)
        start = node.schedule_base
        n_settle, n_avg = static_mean_steps(node.profile, settle_s, average_s, roll_hz)
        out = []
        for point in setpoints_m:
            at, ramp = node.set_setpoint(point)
            first = at + ramp.steps + n_settle
            last = first + n_avg - 1
            disp, curr, theta = node.record_steps(first, last, f'the static offset {np.asarray(point)[:4] * 1e6} µm',
                                                  angle=roll_hz > 0.0)
            out.append(static_mean(disp, curr, theta, roll_hz, average_s))
            node.schedule_base = max(node.schedule_base, last)
        node.set_setpoint(None)          # back to the controller's own setpoint
        if node.touched_between(start, node.schedule_base) or node.in_contact:
            self.touched_down = True
            raise bal.BalancingRefused('the rotor touched down during the static offsets', 'touchdown')
        self.captures.append({'label': 'static offsets (stiffness calibration)', 'first_step': int(start),
                              'last_step': int(node.schedule_base),
                              'window_s': [start / rate, (node.schedule_base + 1) / rate]})
        return out

    def ready(self, margin: float = 0.2) -> float:
        """Wait for the graph's samples, then :func:`check_graph_ready`; the running speed [Hz]."""
        node = self.node
        if node.last_step < 0:
            node.spin_until(lambda: node.last_step >= 0, 'amb/displacement')
        # a rotor angle for the latest steps (the plant publishes it first)
        wait_from = node.last_step
        try:
            node.spin_until(lambda: node.last_angle_step >= wait_from or node.last_step > wait_from + 2500,
                            'amb/rotor_angle')
        except bal.BalancingRefused:
            pass
        return check_graph_ready(node.profile, last_step=node.last_step, last_angle_step=node.last_angle_step,
                                 in_contact=node.in_contact, speed_hz=node.speed_hz, margin=margin,
                                 angle_topic=str(node.params['rotor_angle_topic']))

    def finish(self, speed_hz: float | None = None) -> None:
        """Back to ``speed_hz`` (after a slow roll) and to the controller's previous suppression."""
        node = self.node
        try:
            if node.saved_setpoint is not None:       # refused during the static offsets
                node.set_setpoint(None)
            if speed_hz is not None and node.speed_hz is not None and abs(node.speed_hz - speed_hz) > 1e-6 * speed_hz:
                node.bring_to_speed(speed_hz)
        finally:
            node.restore_controller()

    def attach(self, plane: str, mass_kg: float, angle_rad: float, radius_m: float = 0.0) -> None:
        self.attached.append(self.node.attach_mass(plane, mass_kg, angle_rad, radius_m))

    def capture(self, speed_hz: float, control: str = 'pid', revolutions: int = 20, label: str = '',
                min_revolutions: int | None = None, settle_s: float | None = None,
                injection: dict | None = None) -> bal.SyncCapture:
        """(BalancingRig.capture; ``injection`` as InProcessRig.capture: the controller's
        ``excitation.mode: forward_circle`` on that plane at ``speed_hz``, behind the zero-current plug-in.)"""
        node = self.node
        if injection is not None and control not in ('notch', 'zorc', 'pid'):
            raise bal.BalancingRefused(f'the graph rig injects under zero-current control or the PID, not '
                                       f'{control!r}', 'calibration')
        rate = node.profile.control_rate_hz
        current = node.speed_hz
        tol = node.params['speed_tolerance']
        if current is None:
            raise bal.BalancingRefused('no rotor speed known yet (no rotor angle)', 'no_angle')
        if abs(current - speed_hz) > tol * max(speed_hz, 1e-9):
            node.bring_to_speed(speed_hz)
        zero_current = control in ('notch', 'zorc')
        if zero_current:
            switch_step = node.switch_controller(control, speed_hz, self.zero_current_gain, injection)
        elif injection is not None:                        # the measured calibration's slow roll: PID + injection
            switch_step = node.switch_controller('none', speed_hz, None, injection)
        else:
            switch_step = node.restore_controller()      # a PID capture (slow roll) after a zero-current one
        if switch_step is None:                            # nothing to switch: settle from a scheduled step
            switch_step = node._effective_step(node._scheduled_step())
        settle = float(node.params['settle_s'] if settle_s is None else settle_s)
        n_settle = int(round(settle * rate))
        n_capture = capture_steps(revolutions, speed_hz, rate)
        first = switch_step + n_settle + 1
        last = first + n_capture - 1
        node.get_logger().info(f'{label or control}: settling {settle:g} s, then capturing steps {first}..{last} '
                               f'({revolutions} revolutions at {speed_hz:g} Hz)')
        node.record_window = (first, last)
        # every topic up to `last` (their callbacks may lag each other by hundreds of steps); if one topic
        # never arrives (no rotor angle), stop 500 steps later and let capture_from_arrays refuse
        interrupted = None
        try:
            # give up early only when a topic has not delivered anything of the window (no rotor angle):
            # a topic that merely lags (the executor serves one callback at a time) is waited for
            node.spin_until(lambda: min(node.last_step, node.last_angle_step, node.last_current_step) >= last
                            or (node.last_step >= last + 500
                                and min(node.last_angle_step, node.last_current_step) < first),
                            f'the capture up to step {last}')
        except bal.BalancingRefused as exc:
            if exc.code not in ('timeout', 'stopped'):
                raise
            interrupted = exc      # the graph ended or stalled mid-capture: count what was recorded
        node.record_window = None
        node.schedule_base = max(node.schedule_base, last)
        steps = np.arange(first, last + 1)
        disp = np.array([node.rec_disp.get(k, [np.nan] * 5) for k in steps])
        curr = np.array([node.rec_curr.get(k, [np.nan] * 5) for k in steps])
        have_angle = [k in node.rec_angle for k in steps]
        ok = np.all(np.isfinite(disp[:, :4]), axis=1) & np.array(have_angle)
        missing = {name: sum(k not in rec for k in steps)
                   for name, rec in (('displacement', node.rec_disp), ('rotor angle', node.rec_angle),
                                     ('coil currents', node.rec_curr))}
        if any(missing.values()):     # never sent (the graph stopped) or lost (a reader far behind)
            what = ', '.join(f'{name} {n}' for name, n in missing.items())
            node.get_logger().warning(f'{label or control}: samples missing in steps {first}..{last}: {what}')
            if interrupted is None:
                # the graph ran on without them: a capture with holes is not the rig's response, say so
                lost = sum(k not in node.rec_disp or k not in node.rec_angle or k not in node.rec_curr for k in steps)
                node.clear_recording()
                raise bal.BalancingRefused(f'{lost} of the {steps.size} samples of the capture window {first}..{last} '
                                           f'never arrived ({what}; the node fell behind the graph)', 'samples_lost')
        theta = None
        speeds = np.array([node.rec_angle[k][1] for k in steps if k in node.rec_angle])
        if np.any(ok):
            steps, disp, curr = steps[ok], disp[ok], curr[ok]
            theta = np.array([node.rec_angle[k][0] for k in steps])
            curr = np.where(np.isfinite(curr), curr, 0.0)
        node.clear_recording()
        touched = node.touched_between(switch_step, last) or node.in_contact
        self.touched_down = self.touched_down or touched
        # a sensed speed steps by its resolution either way around the true one (amb_common.angle_sensing)
        resolution = node.angle_reader.sensor.speed_resolution_hz(speed_hz)
        if theta is not None and speeds.size and np.ptp(speeds) > tol * max(abs(np.mean(speeds)), 1e-9) + \
                2.0 * resolution:
            raise bal.BalancingRefused(f'the speed changed during the capture ({speeds.min():.2f}..{speeds.max():.2f} '
                                       'Hz); the identification needs a steady speed', 'speed_not_steady')
        try:
            cap = bal.capture_from_arrays(disp, curr, theta, control='zero_current' if zero_current else 'pid',
                                          min_revolutions=revolutions if min_revolutions is None else min_revolutions,
                                          max_revolutions=revolutions, touched_down=touched,
                                          speed_hz=float(np.mean(speeds)) if speeds.size else speed_hz,
                                          label=label or f'{control}@{speed_hz:g}Hz')
        except bal.BalancingRefused as exc:
            if interrupted is not None and exc.code == 'too_few_revolutions':
                raise bal.BalancingRefused(f'{exc.reason} (the graph stopped at step {node.last_step} before '
                                           f'the capture window {first}..{last} was complete: '
                                           f'{interrupted.reason})', exc.code) from exc
            raise
        if interrupted is not None:
            raise interrupted
        self.captures.append({'label': cap.label, 'first_step': int(first), 'last_step': int(last),
                              'window_s': [first / rate, (last + 1) / rate]})
        return cap


class BalancingNode(Node):
    def __init__(self, stop):
        super().__init__('balancing_node', automatically_declare_parameters_from_overrides=True)
        self.stop = stop
        try:
            params = ros_common.declare_parameters(self, BALANCING_PARAMETERS)
            self._validate(params)
            if params['profile']:
                self.profile = load_profile(params['profile'])
            else:
                self.profile = ros_common.profile_from_node(self)
        except ProfileError as error:
            fail(self, f'{error} (give the profile parameters with --params-file <profile.yaml>, or -p profile:=NAME)')
        self.params = params
        self.period_ns = ros_common.exact_period_ns(self.profile.control_rate_hz)
        self.pub_result = self.create_publisher(BalancingResult, 'amb/balancing_result', EVENT_QOS)
        self.spinner = None                       # graph mode: a LockStepSpinner on the step topics
        self.last_step = -1
        self.last_angle_step = -1
        self.last_current_step = -1
        self.speed_hz = None
        self.last_progress_wall = time.monotonic()
        self.record_window = None
        self.clear_recording()
        self.events: list[tuple[int, int]] = []   # (step, kind) of TOUCHDOWN / LIFTOFF
        self.in_contact = False
        self.busy = False
        self.requested = None                     # the method of a requested run, None: no request
        self.request_header = None                # the service request to answer when that run ends
        self.start_service = None
        self.auto_trigger_step = None
        self.schedule_base = 0
        self.saved_controller = None              # the controller's parameters a run changed (restore_controller)
        self.saved_setpoint = None                # its setpoint_m while static offsets are set (set_setpoint)
        self.auto_done = False
        self.runs = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        if params['bag']:
            self.executor_ = SingleThreadedExecutor()
            self.executor_.add_node(self)
            return
        # the step topics (and the plant's events, which must not wait behind them) through a wait set: the
        # executor alone falls more than the QoS depth behind a plant stepping at full speed on a loaded
        # machine, and the capture then loses samples
        self.spinner = ros_common.LockStepSpinner(self, [
            self.create_subscription(Displacement, 'amb/displacement', self._on_displacement, STEP_QOS),
            self.create_subscription(RotorAngle, str(params['rotor_angle_topic']), self._on_angle, STEP_QOS),
            self.create_subscription(CoilCurrents, 'amb/coil_currents', self._on_currents, STEP_QOS),
            self.create_subscription(PlantEvent, 'amb/plant_events', self._on_event, EVENT_QOS)])
        self.executor_ = self.spinner.executor
        # flow control (plant_node's progress_topics): and the plant never runs more than its window ahead
        # of the steps this node has taken, so no sample of a capture is overwritten before it is read
        self.pub_progress = self.create_publisher(UInt64, PROGRESS_TOPIC, ros_common.PROGRESS_QOS)
        self.acked = -1
        self.pub_progress.publish(UInt64(data=ros_common.PROGRESS_READY))
        self.create_timer(0.02, lambda: self._acknowledge(1))
        self.attach_client = self.create_client(AttachMass, 'amb/attach_mass')
        self.param_client = AsyncParameterClient(self, str(params['controller_node']))
        self.plant_client = AsyncParameterClient(self, str(params['plant_node']))
        self.start_service = DeferredService(self, StartBalancing, 'amb/start_balancing')

    # --------------------------------------------------------------------------- configuration
    @staticmethod
    def _validate(params) -> None:
        """What the descriptors cannot say; no side effect."""
        if params['method'] not in METHODS:
            raise ProfileError('method', f"must be 'zorc' or 'notch', got {params['method']!r}")
        if params['ident'] not in bal.IDENT_METHODS:
            raise ProfileError('ident', f'must be one of {bal.IDENT_METHODS}, got {params["ident"]!r}')
        if params['calibration'] not in ('auto',) + procedure.CALIBRATIONS:
            raise ProfileError('calibration', f"must be auto or one of {', '.join(procedure.CALIBRATIONS)}, "
                                              f"got {params['calibration']!r}")
        if params['compensation'] not in COMPENSATIONS:
            raise ProfileError('compensation',
                               f"must be 'none', 'slow_roll' or 'two_speed', got {params['compensation']!r}")

    def _on_set_parameters(self, changes) -> SetParametersResult:
        try:
            self._validate(ros_common.with_changes(self.params, changes))
        except ProfileError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, changes) -> None:
        self.params = ros_common.with_changes(self.params, changes)

    def take_requests(self) -> None:
        """amb/start_balancing: queue a run for the main loop (answered when it ends), or refuse at once."""
        if self.start_service is None:
            return
        for request, header in self.start_service.take():
            method = request.method or str(self.params['method'])
            if self.busy or self.requested is not None:
                self._refuse(header, 'busy', 'a balancing run is in progress')
            elif method not in METHODS:
                self._refuse(header, 'method', f"method must be 'zorc' or 'notch', got {method!r}")
            else:
                self.requested, self.request_header = method, header

    def _refuse(self, header, code: str, reason: str) -> None:
        self.get_logger().error(f'balancing refused: {reason}')
        self._answer(header, {'ok': False, 'refused': True, 'code': code, 'reason': reason}, None, '')

    def _answer(self, header, out: dict, res, method: str) -> None:
        response = StartBalancing.Response(ok=bool(out['ok']), code=str(out.get('code', '')),
                                           reason=str(out.get('reason', '')))
        if res is not None:
            response.result = self._result_message(res, method)
        response.summary_json = json.dumps(jsonable(out), allow_nan=False)
        self.start_service.answer(header, response)

    # ------------------------------------------------------------------------------- callbacks
    def clear_recording(self) -> None:
        self.rec_disp: dict[int, list] = {}
        self.rec_curr: dict[int, list] = {}
        self.rec_angle: dict[int, tuple[float, float]] = {}
        if not hasattr(self, 'angle_reader'):       # one reader for the run: it keeps the pulses it has seen
            self.angle_reader = AngleReader(angle_sensor_of(self.profile))

    def _recording(self, step: int) -> bool:
        return self.record_window is not None and self.record_window[0] <= step <= self.record_window[1]

    def _on_displacement(self, msg: Displacement) -> None:
        self.last_step = max(self.last_step, msg.step)
        self.last_progress_wall = time.monotonic()
        if self._recording(msg.step):
            self.rec_disp[msg.step] = [getattr(msg, f) for f in DISPLACEMENT_FIELDS]
        auto = float(self.params['auto_start_s'])
        if auto >= 0.0 and not self.auto_done and msg.step / self.profile.control_rate_hz >= auto:
            self.auto_done = True
            if not self.busy and self.requested is None:
                self.requested = str(self.params['method'])
                self.auto_trigger_step = msg.step   # a simulated-time origin for the run's schedule

    def _on_angle(self, msg: RotorAngle) -> None:
        self.last_angle_step = max(self.last_angle_step, msg.step)
        # the angle as the declared sensor's reader takes it (amb_common.angle_sensing), never the plant's
        angle, revolutions, speed = self.angle_reader(msg.angle_rad, msg.revolutions, msg.speed_hz, msg.step,
                                                      msg.pulse_count, msg.last_pulse_step)
        self.speed_hz = speed
        if self._recording(msg.step):
            self.rec_angle[msg.step] = (float(angle + 2.0 * math.pi * revolutions), speed)

    def _on_currents(self, msg: CoilCurrents) -> None:
        self.last_current_step = max(self.last_current_step, msg.step)
        if self._recording(msg.step):
            self.rec_curr[msg.step] = [getattr(msg, f) for f in CURRENT_FIELDS]
        self._acknowledge(50)

    def _acknowledge(self, every: int) -> None:
        """Tell the plant the last step taken on all three step topics, once it moved ``every`` steps."""
        taken = min(self.last_step, self.last_angle_step, self.last_current_step)
        if taken - self.acked >= every:
            self.acked = taken
            self.pub_progress.publish(UInt64(data=taken))

    def _on_event(self, msg: PlantEvent) -> None:
        if msg.kind == PlantEvent.TOUCHDOWN:
            self.events.append((int(msg.step), 'touchdown'))
            self.in_contact = True
        elif msg.kind == PlantEvent.LIFTOFF:
            self.events.append((int(msg.step), 'liftoff'))
            self.in_contact = False

    def touched_between(self, first: int, last: int) -> bool:
        return any(kind == 'touchdown' and first <= step <= last for step, kind in self.events)

    # ------------------------------------------------------------------------------- plumbing
    def spin_once(self, timeout_s: float) -> None:
        if self.spinner is not None:
            self.spinner.spin_once(timeout_s)
        else:
            self.executor_.spin_once(timeout_sec=timeout_s)

    def spin_until(self, condition, what: str, timeout_s: float | None = None) -> None:
        """Spin until condition(); refuse when the graph (or a service) makes no progress for timeout_s."""
        timeout = float(self.params['timeout_s'] if timeout_s is None else timeout_s)
        start_wall = next_poll = time.monotonic()
        while not condition():
            if self.stop:
                raise bal.BalancingRefused(f'stopped ({self.stop.signal_name}) while waiting for {what}', 'stopped')
            now = time.monotonic()
            if now - max(self.last_progress_wall, start_wall) > timeout:
                raise bal.BalancingRefused(f'timed out after {timeout:.1f} s (wall) waiting for {what}', 'timeout')
            self.spin_once(0.02)
            if now >= next_poll:         # not after every callback: the capture must keep up with the graph
                next_poll = now + 0.05
                self.take_requests()

    def _await(self, future, what: str):
        deadline = time.monotonic() + float(self.params['timeout_s'])

        def done():
            if time.monotonic() > deadline:
                raise bal.BalancingRefused(f'no answer from {what} within {self.params["timeout_s"]} s', 'timeout')
            return future.done()
        self.spin_until(done, what)
        return future.result()

    def _controller_ready(self) -> str:
        name = str(self.params['controller_node'])
        if not self.param_client.services_are_ready():
            self.spin_until(self.param_client.services_are_ready, f'the parameter services of {name}', 5.0)
        return name

    def _get_controller(self, names):
        name = self._controller_ready()
        resp = self._await(self.param_client.get_parameters(names), f'{name}/get_parameters')
        return [parameter_value_to_python(v) for v in resp.values]

    def switch_controller(self, method: str, speed_hz: float, zorc_gain: float | None = None,
                          injection: dict | None = None) -> int:
        """Set the controller's suppression.method (with ``zorc_gain``: suppression.zorc.gain; with
        ``injection``: the forward-circle excitation of that plane at ``speed_hz``, else none); only these
        parameters are touched (see the note below) and :meth:`restore_controller` puts them back."""
        name = self._controller_ready()
        if self.saved_controller is None:
            names = ['suppression.method', 'suppression.design_speeds_hz'] + list(SAVED_SWITCH_PARAMETERS)
            values = self._get_controller(names)
            self.saved_controller = [Parameter(names[0], value=values[0])] + [
                Parameter(n, value=v) for n, v in zip(names[2:], values[2:])]
            # Note: suppression.design_speeds_hz is NOT set here: controller_node validates it as a Python
            # list, while a parameter set delivers array('d'), so setting it breaks every later switch.
            design = [float(v) for v in (values[1] or [])]
            if design and not any(abs(speed_hz - f) <= 0.02 * f for f in design):
                self.get_logger().warning(f'{name}: suppression.design_speeds_hz = {design} does not contain the '
                                          f'running speed {speed_hz:.1f} Hz; the {method} gain was checked there only')
        changes = [Parameter('suppression.method', value=method)]
        if zorc_gain is not None and method == 'zorc':
            changes.append(Parameter('suppression.zorc.gain', value=float(zorc_gain)))
        if injection is not None:
            changes += [Parameter('excitation.channel', value=('xa', 'xb')[int(injection['plane'])]),
                        Parameter('excitation.mode', value='forward_circle'),
                        Parameter('excitation.amplitude_m', value=float(injection['amplitude_m'])),
                        Parameter('excitation.frequency_hz', value=[float(speed_hz)]),
                        Parameter('excitation.start_s', value=0.0)]
        else:
            changes.append(Parameter('excitation.channel', value='none'))
        at = self._set_controller(changes)
        self.get_logger().info(f'{name}: ' + ', '.join(f'{p.name} = {p.value}' for p in changes)
                               + f' from step {at} (zero-current control at {speed_hz:g} Hz)')
        return at

    def set_setpoint(self, setpoint_m) -> tuple[int, SetpointRamp]:
        """Set the controller's ``setpoint_m`` (None: back to its own, saved at the first call), ramped over
        rigs.RAMP_S; returns (the step the ramp begins at, the ramp)."""
        if self.saved_setpoint is None:
            self.saved_setpoint = [float(v) for v in self._get_controller(['setpoint_m'])[0]]
            self.current_setpoint = list(self.saved_setpoint)
        target = self.saved_setpoint if setpoint_m is None else [float(v) for v in setpoint_m]
        at = self._set_controller([Parameter('setpoint_ramp_s', value=float(RAMP_S)),
                                   Parameter('setpoint_m', value=target)])
        ramp = SetpointRamp(self.current_setpoint, target, RAMP_S, self.profile.control_rate_hz)
        self.current_setpoint = target
        self.schedule_base = max(self.schedule_base, at + ramp.steps)     # a milestone: the ramp's end
        if setpoint_m is None:
            self.saved_setpoint = None
        self.get_logger().info(f'{self.params["controller_node"]}: setpoint_m = {target} m from step {at} '
                               f'(ramped over {ramp.steps} steps)')
        return at, ramp

    def record_steps(self, first: int, last: int, what: str, angle: bool = False) -> tuple:
        """The measured displacement [m], coil currents [A] and (``angle``: else None) unwrapped rotor angle
        [rad] of steps first..last (rows); refuses (samples_lost) if any did not arrive."""
        self.record_window = (first, last)
        try:
            self.spin_until(lambda: min(self.last_step, self.last_angle_step, self.last_current_step) >= last,
                            f'{what} up to step {last}')
        finally:
            self.record_window = None
        steps = range(first, last + 1)
        lost = sum(k not in self.rec_disp or k not in self.rec_curr or (angle and k not in self.rec_angle)
                   for k in steps)
        disp = np.array([self.rec_disp.get(k, [np.nan] * 5) for k in steps], dtype=float)
        curr = np.array([self.rec_curr.get(k, [np.nan] * 5) for k in steps], dtype=float)
        theta = np.array([self.rec_angle.get(k, (np.nan, np.nan))[0] for k in steps]) if angle else None
        self.clear_recording()
        if lost:
            raise bal.BalancingRefused(f'{lost} of the {len(steps)} samples of {what} (steps {first}..{last}) never '
                                       'arrived (the node fell behind the graph)', 'samples_lost')
        return disp, curr, theta

    def bring_to_speed(self, speed_hz: float) -> None:
        """Command the plant's motor to ``speed_hz`` (its ``speed.command_hz``) and wait until it runs there."""
        name = str(self.params['plant_node'])
        if not self.plant_client.services_are_ready():
            self.spin_until(self.plant_client.services_are_ready, f'the parameter services of {name}', 5.0)
        rate = float(self.params['speed_rate_hz_s'])
        at = self._scheduled_step()
        parameters = [Parameter('speed.command_at_step', value=at), Parameter('speed.command_rate_hz_s', value=rate),
                      Parameter('speed.command_hz', value=float(speed_hz))]
        resp = self._await(self.plant_client.set_parameters(parameters), f'{name}/set_parameters')
        for p, r in zip(parameters, resp.results):
            if not r.successful:
                raise bal.BalancingRefused(f'{name} refused {p.name} = {p.value!r}: {r.reason}', 'speed_command')
        effective = self._effective_step(at)
        self.get_logger().info(f'{name}: speed command {speed_hz:g} Hz at {rate:g} Hz/s from step {effective}')
        start_hz = self.speed_hz
        # reached: within the sensed speed's own step (an encoder's count over its window, a keyphasor's step per
        # revolution: amb_common.angle_sensing), which a reading never comes closer than
        tolerance_hz = max(1e-6 * max(speed_hz, 1.0), 1.01 * self.angle_reader.sensor.speed_resolution_hz(speed_hz))
        self.spin_until(lambda: self.speed_hz is not None and abs(self.speed_hz - speed_hz) <= tolerance_hz,
                        f'the rotor to reach {speed_hz:g} Hz')
        ramp_steps = int(math.ceil(abs(speed_hz - start_hz) / rate * self.profile.control_rate_hz))
        self.schedule_base = effective + ramp_steps + 1

    def end_graph(self) -> None:
        """Ask the plant to end the run (its ``end_at_step``) at the next scheduled step."""
        name = str(self.params['plant_node'])
        try:
            if not self.plant_client.services_are_ready():
                self.spin_until(self.plant_client.services_are_ready, f'the parameter services of {name}', 5.0)
            at = self._scheduled_step()
            resp = self._await(self.plant_client.set_parameters([Parameter('end_at_step', value=at)]),
                               f'{name}/set_parameters')
            if resp.results[0].successful:
                self.get_logger().info(f'{name}: the run ends after step {self._effective_step(at)}')
            else:
                self.get_logger().error(f'{name} refused end_at_step = {at}: {resp.results[0].reason}')
        except bal.BalancingRefused as exc:
            self.get_logger().error(f'could not end the graph: {exc.reason}')

    def _scheduled_step(self) -> int:
        """The step of the next scheduled change: ``switch_lead_steps`` after the previous milestone.

        Milestones are simulated-time facts (the auto-start step, a capture's last step, the step a speed
        ramp ends), never the step the node happens to have seen, so a lock-step run repeats exactly.
        """
        at = self.schedule_base + int(self.params['switch_lead_steps'])
        self.schedule_base = at
        return at

    def _effective_step(self, at: int) -> int:
        """The step a scheduled change took effect at: ``at`` if the reply came in time, else (late) now."""
        return at if self.last_step < at else self.last_step

    def _set_controller(self, parameters) -> int:
        """Set controller parameters, scheduled ``switch_lead_steps`` ahead; returns the step they apply at."""
        name = str(self.params['controller_node'])
        at = self._scheduled_step()
        parameters = [Parameter('switch_at_step', value=at)] + list(parameters)
        resp = self._await(self.param_client.set_parameters(parameters), f'{name}/set_parameters')
        for p, r in zip(parameters, resp.results):
            if not r.successful:
                raise bal.BalancingRefused(f'{name} refused {p.name} = {p.value!r}: {r.reason}', 'controller')
        return self._effective_step(at)

    def restore_controller(self) -> int | None:
        """Put the controller's saved parameters back; returns the step that takes effect at (None: nothing to do)."""
        if self.saved_controller is None:
            return None
        saved, self.saved_controller = self.saved_controller, None
        try:
            at = self._set_controller(saved)
            self.get_logger().info('controller restored: ' + ', '.join(f'{p.name} = {p.value}' for p in saved)
                                   + f' from step {at}')
            return at
        except bal.BalancingRefused as exc:
            self.get_logger().error(f'could not restore the controller: {exc.reason}')
            return None

    def attach_mass(self, plane: str, mass_kg: float, angle_rad: float, radius_m: float) -> dict:
        if not self.attach_client.service_is_ready():
            self.spin_until(self.attach_client.service_is_ready, 'the amb/attach_mass service', 5.0)
        req = AttachMass.Request()
        req.plane, req.mass_kg, req.angle_rad, req.radius_m = plane, float(mass_kg), float(angle_rad), float(radius_m)
        resp = self._await(self.attach_client.call_async(req), 'amb/attach_mass')
        out = {'plane': plane, 'mass_mg': mass_kg * 1e6, 'angle_deg': math.degrees(angle_rad),
               'success': bool(resp.success), 'message': resp.message}
        (self.get_logger().info if resp.success else self.get_logger().error)(f'attach_mass: {resp.message}')
        if not resp.success:
            raise bal.BalancingRefused(f'the plant refused to attach {plane}: {resp.message}', 'attach')
        return out

    # ------------------------------------------------------------------------------ procedure
    def run_once(self, rig: procedure.SessionRig, method: str) -> tuple[dict, procedure.ZeroCurrentResult | None]:
        """One identification through ``rig``; the JSON-able summary (ok or refused) and the result."""
        p = self.profile
        params = self.params
        self.saved_controller = None
        self.saved_setpoint = None
        started = self.last_step
        # every scheduled change of the run is counted from here (see _scheduled_step)
        self.schedule_base = self.auto_trigger_step if self.auto_trigger_step is not None else max(started, 0)
        self.auto_trigger_step = None
        out: dict = {'ok': False, 'method': method, 'ident': params['ident'],
                     'source': params['bag'] or 'graph', 'start_step': int(started),
                     'start_time_s': started / p.control_rate_hz if started >= 0 else None}
        res = None
        speed = None
        try:
            speed = rig.ready(float(params['margin']))
            res = procedure.balance_without_trial_weights(
                rig, p, speed, method, compensation=str(params['compensation']),
                slow_roll_hz=float(params['slow_roll_hz']) or None, revolutions=self.capture_revolutions(),
                ident=str(params['ident']), holes=int(params['holes']), mass_step_kg=float(params['mass_step_kg']),
                margin=float(params['margin']), calibration=self.calibration())
            out.update(procedure.zero_current_summary(res, rig))
            self.pub_result.publish(self._result_message(res, method))
            self._log_summary(res)
            if params['attach'] and not params['bag']:
                procedure.attach_correction(rig, res, rounded=bool(params['attach_rounded']))
                out['attached'] = rig.attached
            out['ok'] = True
        except bal.BalancingRefused as exc:
            res = None
            out.update({'refused': True, 'code': exc.code, 'reason': exc.reason})
            self.get_logger().error(f'balancing refused: {exc.reason}')
        finally:
            try:
                rig.finish(speed if out['ok'] else None)
            except bal.BalancingRefused as exc:
                self.get_logger().error(f'could not bring the rig back: {exc.reason}')
            out['captures'] = rig.captures
        out['end_step'] = int(self.last_step)
        self._write(out)
        self.runs += 1
        return out, res

    def calibration(self) -> str:
        """The ``calibration`` parameter, ``auto`` resolved: measured on the graph, nominal on a bag."""
        value = str(self.params['calibration'])
        if value == 'auto':
            return 'nominal' if self.params['bag'] else 'measured'
        return value

    def capture_revolutions(self) -> int | None:
        """The procedure's ``revolutions``: the parameter, 0 -> None (capture_rule); a bag, which cannot be
        extended, takes capture_rule.PILOT_REVOLUTIONS then (the former default)."""
        from amb_balancing.capture_rule import PILOT_REVOLUTIONS

        n = int(self.params['revolutions'])
        return n if n > 0 else (PILOT_REVOLUTIONS if self.params['bag'] else None)

    def _result_message(self, res: procedure.ZeroCurrentResult, method: str) -> BalancingResult:
        msg = BalancingResult()
        step = max(self.last_step, 0)
        stamp(msg.header, step, self.period_ns, self.profile.control_rate_hz)
        msg.method = method
        msg.speed_hz = float(res.speed_hz)
        (ua, ub) = res.identified.plane_kgm
        msg.unbalance_a_kgm, msg.unbalance_a_angle_rad = abs(ua), math.atan2(ua.imag, ua.real)
        msg.unbalance_b_kgm, msg.unbalance_b_angle_rad = abs(ub), math.atan2(ub.imag, ub.real)
        (ma, aa), (mb, ab) = res.correction.per_plane()
        msg.correction_a_kg, msg.correction_a_angle_rad = ma, aa
        msg.correction_b_kg, msg.correction_b_angle_rad = mb, ab
        msg.radius_m = float(res.correction.radius_m)
        return msg

    def _log_summary(self, res) -> None:
        r = res.correction.radius_m
        lines = [f'balancing ({res.method} zero-current, {res.capture.revolutions} revolutions at '
                 f'{res.speed_hz:.2f} Hz, runout compensation: {res.compensation}):']
        for plane, (m, a) in zip(bal.PLANES, res.identified.masses_at(r)):
            lines.append(f'  unbalance  {plane}: {m * 1e6:8.1f} mg at {math.degrees(a):7.1f} deg '
                         f'(radius {r * 1e3:.1f} mm)')
        for plane, (m, a) in zip(bal.PLANES, res.correction.per_plane()):
            lines.append(f'  correction {plane}: {m * 1e6:8.1f} mg at {math.degrees(a):7.1f} deg')
        lines.append('  rounded:   ' + ', '.join(f'{pl} {m * 1e6:.0f} mg at {math.degrees(a):.0f} deg'
                                                 for pl, m, a in res.rounded.masses))
        i1 = res.capture.harmonic_current_amplitude().get(1, float('nan'))
        lines.append(f'  residual 1x coil current during the capture: {i1 * 1e3:.3f} mA (zero-current check)')
        for line in lines:
            self.get_logger().info(line)
        print('\n'.join(lines), flush=True)

    def _write(self, out: dict) -> None:
        path = self.params['result_file']
        if path:
            write_json(path, out)

    # ------------------------------------------------------------------------------------ main
    def run(self) -> int:
        if self.params['bag']:
            try:
                rig = BagRig.from_bag(str(self.params['bag']), str(self.params['bag_window_s']), self.profile)
            except Exception as error:
                out = {'ok': False, 'refused': True, 'code': 'bag', 'reason': f'{type(error).__name__}: {error}',
                       'source': self.params['bag']}
                self.get_logger().error(f'balancing refused: {out["reason"]}')
                self._write(out)
                return 2
            out, _ = self.run_once(rig, str(self.params['method']))
            # give a late subscriber of amb/balancing_result (transient local) a moment
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                self.executor_.spin_once(timeout_sec=0.05)
            return 0 if out['ok'] else 2
        self.get_logger().info(f'ready: call amb/start_balancing (or set auto_start_s) to identify the unbalance '
                               f'with {self.params["method"]} zero-current control')
        master = ros_common.TimeMasterWatch(self, self.params['master_timeout_s'])
        while not self.stop:
            try:
                gone = master.poll()
            except ProfileError as clash:
                fail(self, str(clash), code=4)
            if gone:
                self.get_logger().warning(f'{gone}: stopping')
                break
            self.take_requests()
            if self.requested is not None and not self.busy:
                method, self.requested = self.requested, None
                header, self.request_header = self.request_header, None
                self.busy = True
                out, res = {'ok': False, 'refused': True, 'code': 'stopped', 'reason': 'the node stopped'}, None
                try:
                    out, res = self.run_once(GraphRig(self), method)
                finally:
                    self.busy = False
                    if header is not None:
                        self._answer(header, out, res, method)
                if self.params['exit_after_run']:
                    if self.params['end_graph_after_run']:
                        self.end_graph()
                    break
            self.spin_once(0.05)
        if self.request_header is not None:     # a request that came with the stop
            self._refuse(self.request_header, 'stopped', f'stopped ({self.stop.signal_name})')
        return 0

    def close(self) -> None:
        (self.spinner or self.executor_).shutdown()


def main(args=None) -> int:
    return ros_common.run_node(BalancingNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
