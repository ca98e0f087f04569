"""The compiled whole loop: plant and controller stepped N steps per call in one numba kernel.

:func:`loop_kernel` is an njit loop over the very kernels the per-step path calls one at a time
(amb_balancing.closed_loop): the plant's ``measure_kernel``, ``drive_motion``, ``imperfection_kernel``,
``advance_kernel``, ``contact_kernel``, ``guard_kernel``, ``wander_advance`` (amb_plant.kernels), the PID's
``pid_kernel`` and the error plug-ins' kernels (``amb_controller.plugins.error_plugin_kernel``: CRC, ZORC, notch,
LMS, excitation, each optionally behind a DelayedStart), the cross-feedback's ``cross_feedback_step``
(amb_controller.cross_feedback, the one command plug-in compiled) and, for a sensorless controller
(amb_balancing.speed_ramp.SensorlessController), SpeedHold's ``hold_kernel`` and the speed estimator's
``estimator_kernel`` (amb_controller.speed_estimation: FLL or the seed's notch), the angle sensor's ``sensor_kernel``
(amb_plant.angle_sensor) and the controller's reader of it (``decode_kernel``, amb_common.angle_sensing), on the
plant's and controller's own
state arrays, in the order ``plant.measure() → controller.step() → plant.advance()`` (the sensorless step: the speed
SpeedHold makes of the estimate of step k − 1, the core with it, then the estimator on sample k).  There is one
implementation of each piece's arithmetic, ``fastmath`` is off, so the compiled path is bit-identical to the
per-step path (and so to the graph).

Whatever needs Python stops the kernel and is handled by the same Python code the per-step path runs, then the
kernel continues:

* before a step: a discretisation the step needs is not loaded (a new speed, a ramp's next grid cell), or a
  random block (sensor noise, jitter, broadband force, the angle sensor's jitter) is used up;
* after a step: an ADC, contact or saturation transition (the plant records the events), a controller fault
  (a non-finite sample: the core latches the reason), the divergence guard (PlantDiverged, as ``advance``).

Not compiled (the run falls back to the per-step path and says so once on stderr): command plug-ins other than one
FilteredCrossFeedback, error plug-ins other than those above, a plant that has already failed.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from amb_common.angle_sensing import decode_kernel
from amb_common.jit import njit
from amb_controller.cross_feedback import FilteredCrossFeedback, cross_feedback_step
from amb_controller.pid import pid_kernel
from amb_controller.plugins import COMPILED_ERROR_PLUGINS, DelayedStart, empty_pack, error_plugin_kernel
from amb_controller.speed_estimation import METHOD_FLL, estimator_kernel, hold_kernel
from amb_plant import kernels as pk
from amb_plant.angle_sensor import ST_LAST_PULSE, ST_PULSES, sensor_kernel

TWO_PI = 2.0 * math.pi
N_SLOTS = 4                 # error plug-in slots (a suppression method + a forward x/y excitation = 3); empty
                            # slots are never called, so padding costs nothing per step (notes/calib.md)
GRID_BELOW, GRID_CELLS = 1, 4   # ramp grid cells loaded at a time: one below the current, two above
MAX_CHUNK = 1 << 16         # steps per kernel call at most: Python sees a signal (Ctrl-C) between calls

# loop_kernel's status: why it returned (counters tell how far it got)
DONE, NEED_DISCRETISATION, NEED_NOISE, NEED_JITTER, NEED_BROADBAND, EVENT, GUARD, NEED_ANGLE_JITTER = range(8)
# fault codes (out_int[FAULT])
FAULT_NONE, FAULT_DISPLACEMENT, FAULT_MOTION = 0, 1, 2
# out_int layout
STATUS, FLAGS, CLIPPED, GUARD_CODE, FAULT, TRACE_COUNT = range(6)
# counters layout (PlantSimulator.loop_pack)
C_STEP, C_NOISE, C_JITTER, C_BROADBAND, C_FLAGS, C_CLIPPED, C_ANGLE = range(7)
# the speed estimator's part (speed_ramp.SensorlessController): none; it runs, the plug-ins get the encoder's speed;
# it runs, the plug-ins get SpeedHold's speed from the estimate of the previous sample
NO_ESTIMATOR, ESTIMATOR_ENCODER_FED, ESTIMATOR_FED = range(3)
# SensorlessController.published layout
P_ESTIMATE, P_ACCEL, P_LOCKED, P_FED = range(4)
# estimator state slots the record reads (the same in both kernels' state vectors: speed_estimation)
E_OMEGA, E_LOCKED, E_BANDWIDTH = 2, 7, 11

_announced: set[str] = set()


@njit
def _slot_step(slot, delay, error, angle, speed, correction, trace, out_int):
    """One error plug-in slot: its correction (zero while its DelayedStart waits) added to ``error``; an
    excitation's (kind 5) trace row when ``trace`` is not empty."""
    if delay[0] < delay[1]:
        delay[0] += 1
        for ch in range(5):
            correction[ch] = 0.0
    else:
        kind, fp, ip, st, v1, v2, v3, v4, m1, m2 = slot
        error_plugin_kernel(kind, fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, correction)
        if kind == 5 and trace.shape[0] > 0:
            channel_x = int(fp[1])
            row_t = out_int[TRACE_COUNT]
            trace[row_t, 0] = correction[channel_x]
            trace[row_t, 1] = error[channel_x] + correction[channel_x]
            out_int[TRACE_COUNT] = row_t + 1
    for ch in range(5):
        error[ch] = error[ch] + correction[ch]


@njit
def loop_kernel(n_steps, n_first, measure, drive, advance, blocks, counters, discs, controller, slots, delays,
                n_plugins, command_plugin, sensorless, trace, record, decimate, rec_step, rec_disp, rec_true, rec_curr,
                rec_cmd, rec_angle, rec_revs, rec_speed, rec_estimator, buffers, out_int, out_float, angle_sensor,
                reader, rec_pulses):
    """Run up to ``n_steps`` steps (module docstring); returns the number of steps completed.

    ``n_first`` is the index of the first step within the caller's run (for the decimated record);
    ``slots``/``delays`` always hold N_SLOTS entries (one compiled signature); the first ``n_plugins`` are the
    controller's error plug-ins in its order, the rest empty and never called;
    ``command_plugin`` = (on, state, parameters, coefficients, pending) of the cross-feedback;
    ``sensorless`` = (mode, method, estimator state, parameters, sensor span, acceleration slot, SpeedHold state,
    parameters, published) of a SensorlessController; ``rec_estimator`` = (fed speed, estimate, raw estimate,
    bandwidth, locked) records of it; ``buffers`` = (displacement, true displacement, currents, true currents,
    command) of the last step; ``angle_sensor`` = the plant's amb_plant.angle_sensor.sensor_kernel arrays,
    ``reader`` = (parameters, state, sensed) of the controller's reader (amb_common.angle_sensing.decode_kernel),
    ``rec_pulses`` = (pulse count, step of the last pulse, true speed: analysis ground truth) records.
    """
    (state, sensor_output, runout_amp, runout_phase, runout_orders, displacement_scale, current_scale, adc_min,
     adc_max, shaped, sensor, filt_a, filt_bcd, filt_state, filt_scratch, noisy, current_shaped, current_noisy,
     current_pole, current_state, rippled, ripple) = measure
    (times, angles, omegas, slopes, segment, wander_params, wander_state, wandering, jittered, jitter_decay,
     jitter_drive) = drive
    (imperfect, amp, amp_delay, fifo, fifo_pos, bearing_velocity, amp_ripple, channel, tones, broadband_on,
     bearing_output, force_current, unbalance_planes, correction_shapes, motion, inputs, command_eff, work,
     current_limit, gravity_q, unbalance_force, unbalance_moment, backup_z, clearance, axial_clearance, period, free,
     n_sub, hertz, damping, friction, depth, max_penetration, air_gap, axial_air_gap, grid_rad_s) = advance
    noise, jitter_block, broadband_block, angle_block = blocks
    a_kind, a_fp, a_st, a_ring, a_pending, a_out, a_jittered = angle_sensor
    reader_params, reader_state, sensed = reader
    rec_pulse_count, rec_last_pulse, rec_true_speed = rec_pulses
    constant, grid = discs
    const_omega, cad, cbd, sub_omega, csad, csbd = constant
    first_cell, grid_ad, grid_bd, grid_sad, grid_sbd = grid
    n_cells = grid_ad.shape[0]
    (faulted, setpoint, integral, derivative, previous_error, pending, kp, ki_t, kd_gain, pole, limit,
     pid_first) = controller
    displacement, true, currents, true_currents, command = buffers
    cf_on, cf_state, cf_params, cf_coef, cf_pending = command_plugin
    (mode, method, est_state, est_params, span, accel_slot, hold_state, hold_params, published) = sensorless
    rec_fed, rec_estimate, rec_raw, rec_bandwidth, rec_locked = rec_estimator
    cf_out = np.empty(5)
    error = np.empty(5)
    correction = np.empty(5)
    zero_noise = np.zeros(5)
    zero_force = np.zeros(5)
    mid = np.empty(3)
    now = np.empty(3)
    out_int[STATUS] = DONE
    out_int[FAULT] = FAULT_NONE
    done = 0
    while done < n_steps:
        k = counters[C_STEP]
        # ---- what this step needs from Python, before anything of it is done
        if noisy and counters[C_NOISE] >= noise.shape[0]:
            out_int[STATUS] = NEED_NOISE
            return done
        if imperfect and broadband_on and counters[C_BROADBAND] >= broadband_block.shape[0]:
            out_int[STATUS] = NEED_BROADBAND
            return done
        if wandering and jittered and counters[C_JITTER] >= jitter_block.shape[0]:
            out_int[STATUS] = NEED_JITTER
            return done
        if a_jittered and counters[C_ANGLE] >= angle_block.shape[0]:
            out_int[STATUS] = NEED_ANGLE_JITTER
            return done
        t_mid = (k + 0.5) * period
        pk.drive_motion(times, angles, omegas, slopes, segment, t_mid, 0.5 * period, wander_params, wander_state,
                        mid)
        angle_mid = mid[0]
        omega_mid = mid[1]
        alpha_mid = mid[2]
        ramping = alpha_mid != 0.0
        if not ramping:
            if omega_mid != const_omega or omega_mid != sub_omega:
                out_int[STATUS] = NEED_DISCRETISATION
                out_float[0] = omega_mid
                out_float[1] = 0.0
                return done
            ad0, bd0, ad1, bd1, blend = cad, cbd, cad, cbd, 0.0
            sad0, sbd0, sad1, sbd1 = csad, csbd, csad, csbd
        else:
            cell = omega_mid / grid_rad_s
            low = math.floor(cell)
            if not (first_cell <= low and low + 1 < first_cell + n_cells):
                out_int[STATUS] = NEED_DISCRETISATION
                out_float[0] = omega_mid
                out_float[1] = 1.0
                return done
            c = low - first_cell
            ad0, bd0, ad1, bd1, blend = grid_ad[c], grid_bd[c], grid_ad[c + 1], grid_bd[c + 1], cell - low
            sad0, sbd0, sad1, sbd1 = grid_sad[c], grid_sbd[c], grid_sad[c + 1], grid_sbd[c + 1]
        # ---- plant.measure()
        t = k * period
        pk.drive_motion(times, angles, omegas, slopes, segment, t, 0.0, wander_params, wander_state, now)
        if noisy:
            row = noise[counters[C_NOISE]]
            counters[C_NOISE] += 1
        else:
            row = zero_noise
        clipped = pk.measure_kernel(state, sensor_output, runout_amp, runout_phase, runout_orders, now[0], row,
                                    displacement_scale, current_scale, adc_min, adc_max, displacement, true,
                                    currents, true_currents, shaped, sensor, filt_a, filt_bcd, filt_state,
                                    filt_scratch, current_shaped, current_noisy, current_pole, current_state, rippled,
                                    ripple)
        # the angle sensor (the plant's) and the controller's reader of it
        counters[C_ANGLE] += sensor_kernel(a_kind, a_fp, a_st, a_ring, a_pending, k, now[0], now[1], angle_block,
                                           min(counters[C_ANGLE], angle_block.shape[0] - 1), a_out)
        decode_kernel(reader_params, reader_state, a_out[0], a_out[1], a_out[2], k, a_st[ST_PULSES],
                      a_st[ST_LAST_PULSE], sensed)
        angle = sensed[0]
        revolutions = sensed[1]
        speed_hz = sensed[2]
        # ---- controller.step() (SensorlessController.step: the speed from SpeedHold, the core, the estimator)
        if mode == ESTIMATOR_FED:
            fed = hold_kernel(hold_state, hold_params, published[P_ESTIMATE], published[P_ACCEL],
                              published[P_LOCKED] != 0.0)
        else:
            fed = speed_hz
        published[P_FED] = fed
        fault = FAULT_NONE
        if faulted[0] == 0:
            for ch in range(5):
                if not math.isfinite(displacement[ch]):
                    fault = FAULT_DISPLACEMENT
            if fault == FAULT_NONE and not (math.isfinite(angle) and math.isfinite(fed)):
                fault = FAULT_MOTION
            if fault != FAULT_NONE:
                faulted[0] = 1
        if faulted[0] != 0:
            for ch in range(5):
                command[ch] = 0.0
        else:
            for ch in range(5):
                error[ch] = setpoint[ch] - displacement[ch]
            for s in range(n_plugins):
                # each slot by a constant index (a tuple indexed by a variable is copied whole first), through one
                # call site (one inlined copy of the plug-in kernels, not N_SLOTS)
                if s == 0:
                    slot, delay = slots[0], delays[0]
                elif s == 1:
                    slot, delay = slots[1], delays[1]
                elif s == 2:
                    slot, delay = slots[2], delays[2]
                else:
                    slot, delay = slots[3], delays[3]
                _slot_step(slot, delay, error, angle, fed, correction, trace, out_int)
            if pid_first[0] != 0:
                for ch in range(5):
                    previous_error[ch] = error[ch]
                pid_first[0] = 0
            pid_kernel(error, integral, derivative, previous_error, pending, kp, ki_t, kd_gain, pole, limit,
                       command)
            if cf_on:
                cross_feedback_step(cf_state, cf_params, cf_coef, cf_pending, displacement, fed, cf_out)
                for ch in range(5):
                    command[ch] = command[ch] + cf_out[ch]
        if mode != NO_ESTIMATOR:
            published[P_ESTIMATE] = estimator_kernel(method, est_state, est_params, span, displacement)
            published[P_ACCEL] = est_state[accel_slot] / TWO_PI
            published[P_LOCKED] = est_state[E_LOCKED]
        n = n_first + done
        if record and n % decimate == 0:
            r = n // decimate
            rec_step[r] = k
            for ch in range(5):
                rec_disp[r, ch] = displacement[ch]
                rec_true[r, ch] = true[ch]
                rec_curr[r, ch] = currents[ch]
                rec_cmd[r, ch] = command[ch]
            rec_angle[r] = angle
            rec_revs[r] = np.int64(revolutions)
            rec_speed[r] = speed_hz
            rec_pulse_count[r] = a_st[ST_PULSES]
            rec_last_pulse[r] = a_st[ST_LAST_PULSE]
            rec_true_speed[r] = now[1] / TWO_PI            # analysis ground truth (ClosedLoopRecord.true_speed_hz)
            if mode != NO_ESTIMATOR:
                rec_fed[r] = fed
                rec_estimate[r] = published[P_ESTIMATE]
                rec_raw[r] = est_state[E_OMEGA] / TWO_PI
                rec_locked[r] = est_state[E_LOCKED] != 0.0
                rec_bandwidth[r] = est_state[E_BANDWIDTH] / TWO_PI if method == METHOD_FLL else math.nan
        # ---- plant.advance(command)
        applied = command
        command_flags = 0
        if imperfect:
            motion[0] = angle_mid
            motion[1] = omega_mid
            motion[2] = alpha_mid
            if broadband_on:
                force_row = broadband_block[counters[C_BROADBAND]]
                counters[C_BROADBAND] += 1
            else:
                force_row = zero_force
            command_flags = pk.imperfection_kernel(state, command, amp, amp_delay, fifo, fifo_pos, bearing_velocity,
                                                   amp_ripple, channel, tones, t_mid, force_row, bearing_output,
                                                   force_current, unbalance_planes, correction_shapes, motion, inputs,
                                                   command_eff, work)
            applied = command_eff
        flags = pk.advance_kernel(state, ad0, bd0, ad1, bd1, blend, applied, current_limit, gravity_q,
                                  unbalance_force, unbalance_moment, angle_mid, omega_mid, alpha_mid, backup_z,
                                  clearance, axial_clearance, period, work, free)
        flags |= command_flags
        if flags & pk.CONTACT_PENDING:
            flags &= ~pk.CONTACT_PENDING
            flags |= pk.contact_kernel(state, sad0, sbd0, sad1, sbd1, blend, n_sub, work, backup_z, clearance,
                                       axial_clearance, period, hertz, damping, friction, depth)
            for i in range(3):      # np.maximum: a NaN depth sticks
                if depth[i] > max_penetration[i] or depth[i] != depth[i]:
                    max_penetration[i] = depth[i]
        guard = pk.guard_kernel(state, backup_z, air_gap, axial_air_gap)
        if wandering:
            draw = 0.0
            if jittered:
                draw = jitter_block[counters[C_JITTER]]
                counters[C_JITTER] += 1
            pk.wander_advance(wander_state, period, jitter_decay, jitter_drive, draw, jittered)
        counters[C_STEP] = k + 1
        done += 1
        if flags != counters[C_FLAGS] or clipped != counters[C_CLIPPED] or fault != FAULT_NONE:
            out_int[STATUS] = EVENT
            out_int[FLAGS] = flags
            out_int[CLIPPED] = clipped
            out_int[FAULT] = fault
            out_int[GUARD_CODE] = guard
            out_float[2] = angle
            out_float[3] = fed
            return done
        if guard != pk.GUARD_OK:
            out_int[STATUS] = GUARD
            out_int[GUARD_CODE] = guard
            return done
    return done


def _sensorless(controller):
    """The speed_ramp.SensorlessController ``controller`` is, or None (a ControllerCore)."""
    from amb_balancing.speed_ramp import SensorlessController

    return controller if isinstance(controller, SensorlessController) else None


def unsupported(controller) -> str:
    """Why ``controller`` (a ControllerCore or a speed_ramp.SensorlessController) cannot run in the compiled loop
    ('' when it can)."""
    sensorless = _sensorless(controller)
    if sensorless is not None:
        controller = sensorless.core
    commands = controller.command_plugins
    if len(commands) > 1 or (commands and type(commands[0]) is not FilteredCrossFeedback):
        return 'command plug-ins (' + ', '.join(p.name for p in commands) + ')'
    if len(controller.error_plugins) > N_SLOTS:
        return f'more than {N_SLOTS} error plug-ins'
    for plugin in controller.error_plugins:
        inner = plugin.plugin if isinstance(plugin, DelayedStart) else plugin
        if not isinstance(inner, COMPILED_ERROR_PLUGINS):
            return f'the error plug-in {plugin.name!r}'
    return ''


def announce_fallback(reason: str) -> None:
    """Say once per process and reason that a run takes the per-step path."""
    if reason not in _announced:
        _announced.add(reason)
        print(f'[closed_loop] not compiled: {reason}; this run steps in Python (the per-step path)',
              file=sys.stderr)


def _slots(controller):
    """(slots, delays, n_plugins): the plug-ins' packs padded to N_SLOTS with empty ones (loop_kernel)."""
    slots, delays = [], []
    for plugin in controller.error_plugins:
        if isinstance(plugin, DelayedStart):
            delays.append(plugin.counter)
            plugin = plugin.plugin
        else:
            delays.append(np.zeros(2, dtype=np.int64))
        slots.append(plugin.compiled_pack())
    n_plugins = len(slots)
    while len(slots) < N_SLOTS:
        slots.append(empty_pack())
        delays.append(np.zeros(2, dtype=np.int64))
    return tuple(slots), tuple(delays), n_plugins


def run_compiled(plant, controller, n_steps: int, record: bool = True, decimate: int = 1):
    """``closed_loop.run_closed_loop`` through :func:`loop_kernel`: the same record, the same plant and controller
    state afterwards, bit for bit."""
    from amb_balancing.closed_loop import SENSORLESS_FIELDS, ClosedLoopRecord

    sensorless = _sensorless(controller)
    if sensorless is not None:
        controller = sensorless.core
    rows = (n_steps + decimate - 1) // decimate if record else 0
    rec = {name: np.zeros((rows, 5)) for name in ('displacement_m', 'true_displacement_m', 'currents_a', 'command_a')}
    step = np.zeros(rows, dtype=np.int64)
    angle = np.zeros(rows)
    revs = np.zeros(rows, dtype=np.int64)
    speed = np.zeros(rows)
    rec_pulses = (np.zeros(rows, dtype=np.int64), np.zeros(rows, dtype=np.int64), np.zeros(rows))
    reader = controller.angle_reader
    reader_pack = (reader.params, reader.state, reader.out)
    pid = controller.pid
    slots, delays, n_plugins = _slots(controller)
    if controller.command_plugins:
        command_plugin = (True,) + controller.command_plugins[0].compiled_pack()
    else:
        command_plugin = (False, np.zeros(9), np.zeros(7), np.zeros(10), np.zeros(5))
    est_rows = rows if sensorless is not None else 0
    rec_estimator = tuple(np.zeros(est_rows) for _ in range(4)) + (np.zeros(est_rows, dtype=np.bool_),)
    if sensorless is not None:
        mode = ESTIMATOR_FED if sensorless.speed_source == 'estimator' else ESTIMATOR_ENCODER_FED
        est = ((mode,) + sensorless.estimator.compiled_pack() + sensorless.hold.compiled_pack()
               + (sensorless.published,))
    else:
        est = (NO_ESTIMATOR, METHOD_FLL, np.zeros(13), np.zeros(15), 1.0, 0, np.zeros(3), np.zeros(4), np.zeros(4))
    tracing = [p for p in controller.error_plugins if getattr(p, 'kind', 0) == 5 and getattr(p, 'record', False)]
    trace = np.zeros((n_steps if tracing else 0, 2))
    buffers = tuple(np.zeros(5) for _ in range(5))
    faulted = np.array([1 if controller.faulted else 0], dtype=np.int64)
    pid_first = np.array([1 if pid._first else 0], dtype=np.int64)
    out_int = np.zeros(6, dtype=np.int64)
    out_float = np.zeros(4)      # [Ω_mid, ramping] of a missing discretisation; [θ, speed] of a fault
    done = 0
    grid = plant.loop_no_grid()
    try:
        while done < n_steps:
            measure, drive, advance, blocks, counters, angle_sensor = plant.loop_pack()
            ctrl = (faulted, controller.setpoint_m, pid.integral, pid.derivative, pid.previous_error,
                    pid.pending_output, pid.kp, pid._ki_t, pid._kd_gain, pid.derivative_pole, float(pid.limit_a),
                    pid_first)
            got = loop_kernel(min(n_steps - done, MAX_CHUNK), done, measure, drive, advance, blocks, counters,
                              (plant.loop_discretisations(), grid), ctrl, slots, delays, n_plugins, command_plugin,
                              est, trace, record, decimate, step, rec['displacement_m'], rec['true_displacement_m'],
                              rec['currents_a'], rec['command_a'], angle, revs, speed, rec_estimator, buffers, out_int,
                              out_float, angle_sensor, reader_pack, rec_pulses)
            done += got
            plant.loop_commit(counters)
            status = int(out_int[STATUS])
            if status == NEED_DISCRETISATION:
                if out_float[1]:        # a ramp: the grid cells around this one (a ripple crosses back and forth)
                    grid = plant.loop_grid(plant.grid_cell(float(out_float[0])) - GRID_BELOW, GRID_CELLS)
                else:
                    plant.prepare_discretisations(float(out_float[0]), False)
            elif status in (NEED_NOISE, NEED_JITTER, NEED_BROADBAND):
                plant.loop_refill(status - NEED_NOISE)
            elif status == NEED_ANGLE_JITTER:
                plant.loop_refill(3)
            elif status in (EVENT, GUARD):
                k = int(counters[C_STEP]) - 1
                disp, _, curr, _, command = buffers
                if int(out_int[FAULT]) != FAULT_NONE:
                    controller.declare_fault(controller.input_fault(disp, float(out_float[2]), float(out_float[3])))
                if status == EVENT:
                    plant.loop_events(k, int(out_int[FLAGS]), int(out_int[CLIPPED]), disp.copy(), curr.copy(),
                                      command.copy())
                guard = int(out_int[GUARD_CODE])
                if guard != pk.GUARD_OK:
                    plant.loop_diverge(guard)
    finally:
        pid._first = bool(pid_first[0])
        if tracing:
            count = int(out_int[TRACE_COUNT])
            tracing[0].v1.extend(trace[:count, 0].tolist())
            tracing[0].v2.extend(trace[:count, 1].tolist())
    if not record:
        return None
    if sensorless is not None:
        fed, estimate, raw, bandwidth, locked = rec_estimator
        rec.update(zip(SENSORLESS_FIELDS, (fed, estimate, raw, locked, bandwidth)))
    return ClosedLoopRecord(step=step, angle_rad=angle, revolutions=revs, speed_hz=speed, pulse_count=rec_pulses[0],
                            last_pulse_step=rec_pulses[1], true_speed_hz=rec_pulses[2], **rec)

