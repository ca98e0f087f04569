"""In-process closed loop: the same core classes the nodes wrap, stepped in the same order.

One step k: the plant measures (step k), the controller computes the command for step k, the plant
advances with it.  ``plant_node`` + ``controller_node`` perform exactly these calls in this order, so an
in-process run and a graph run give the same floating-point sequences.

:func:`run_closed_loop` runs the compiled whole loop (amb_balancing.compiled_loop: the same kernels, N steps per
call, bit-identical) whenever the controller's plug-ins are compiled, else this module's per-step loop
(:func:`run_per_step`, the reference), saying so once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amb_plant.simulator import PlantSimulator
from amb_controller.core import ControllerCore

TWO_PI = 2.0 * math.pi


@dataclass
class ClosedLoopRecord:
    """Per-step arrays (n_steps rows; channel order xa, xb, ya, yb, z)."""

    step: np.ndarray
    displacement_m: np.ndarray
    true_displacement_m: np.ndarray
    currents_a: np.ndarray
    command_a: np.ndarray
    angle_rad: np.ndarray           # the angle, revolutions and speed the controller's reader took from the
    revolutions: np.ndarray         # angle sensor (amb_common.angle_sensing; the ideal sensor: the plant's own)
    speed_hz: np.ndarray
    # a sensorless controller (speed_ramp.SensorlessController), after its step: the speed its plug-ins got, the
    # estimate it published (NaN while not locked), the estimator's raw Ω̃/2π, its lock and bandwidth (fll; NaN
    # for the notch); None for a ControllerCore
    fed_speed_hz: np.ndarray | None = None
    estimate_hz: np.ndarray | None = None
    raw_estimate_hz: np.ndarray | None = None
    estimate_locked: np.ndarray | None = None
    estimate_bandwidth_hz: np.ndarray | None = None
    # the sensor's pulses as published (index or keyphasor): the count seen and the step of the last
    pulse_count: np.ndarray | None = None
    last_pulse_step: np.ndarray | None = None
    # the rotor's own speed, analysis ground truth (like true_displacement_m): what a sensor's or an estimator's
    # speed is judged against; no controller reads it
    true_speed_hz: np.ndarray | None = None

    @property
    def unwrapped_angle_rad(self) -> np.ndarray:
        return self.angle_rad + 2.0 * np.pi * self.revolutions


# the path run_closed_loop takes when not told (bench/bench_inprocess.py sets it False for its same-run baseline)
COMPILED = True


def run_closed_loop(plant: PlantSimulator, controller: ControllerCore, n_steps: int,
                    record: bool = True, decimate: int = 1, compiled: bool | None = None) -> ClosedLoopRecord | None:
    """Step plant and controller ``n_steps`` times; record every ``decimate``-th step.

    ``controller``: a ControllerCore, or a speed_ramp.SensorlessController (core + speed estimator; the record then
    has the estimator's fields too).  ``compiled`` False: the per-step reference path even when the compiled loop
    could run (None: ``COMPILED``)."""
    from amb_balancing import compiled_loop

    if COMPILED if compiled is None else compiled:
        reason = compiled_loop.unsupported(controller) or ('the plant has failed' if plant.failure else '')
        if not reason:
            return compiled_loop.run_compiled(plant, controller, n_steps, record, decimate)
        compiled_loop.announce_fallback(reason)
    return run_per_step(plant, controller, n_steps, record, decimate)


SENSORLESS_FIELDS = ('fed_speed_hz', 'estimate_hz', 'raw_estimate_hz', 'estimate_locked', 'estimate_bandwidth_hz')


def run_per_step(plant: PlantSimulator, controller: ControllerCore, n_steps: int,
                 record: bool = True, decimate: int = 1) -> ClosedLoopRecord | None:
    """The reference: plant.measure(), controller.step(), plant.advance() from Python, one step at a time."""
    rows = (n_steps + decimate - 1) // decimate if record else 0
    out = {name: np.zeros((rows, 5)) for name in ('displacement_m', 'true_displacement_m', 'currents_a',
                                                   'command_a')}
    step = np.zeros(rows, dtype=np.int64)
    angle = np.zeros(rows)
    revs = np.zeros(rows, dtype=np.int64)
    speed = np.zeros(rows)
    pulses = np.zeros(rows, dtype=np.int64)
    last_pulse = np.zeros(rows, dtype=np.int64)
    true_speed = np.zeros(rows)
    estimator = getattr(controller, 'estimator', None)
    core = controller.core if estimator is not None else controller
    if estimator is not None:
        extra = {name: np.zeros(rows, dtype=bool if name == 'estimate_locked' else float)
                 for name in SENSORLESS_FIELDS}
    for n in range(n_steps):
        meas = plant.measure()
        command = controller.step(meas.displacement_m, meas.angle_rad, meas.speed_hz, meas.reading)
        if record and n % decimate == 0:
            r = n // decimate
            step[r] = meas.step
            out['displacement_m'][r] = meas.displacement_m
            out['true_displacement_m'][r] = meas.true_displacement_m
            out['currents_a'][r] = meas.currents_a
            out['command_a'][r] = command
            sensed = core.sensed
            angle[r] = sensed[0]
            revs[r] = sensed[1]
            speed[r] = sensed[2]
            pulses[r] = meas.pulse_count
            last_pulse[r] = meas.last_pulse_step
            true_speed[r] = meas.true_speed_hz
            if estimator is not None:
                extra['fed_speed_hz'][r] = controller.speed_fed_hz
                extra['estimate_hz'][r] = controller.previous_estimate_hz
                extra['raw_estimate_hz'][r] = estimator.omega / TWO_PI
                extra['estimate_locked'][r] = estimator.locked
                extra['estimate_bandwidth_hz'][r] = estimator.bandwidth_hz
        plant.advance(command)
    if not record:
        return None
    if estimator is not None:
        out.update(extra)
    return ClosedLoopRecord(step=step, angle_rad=angle, revolutions=revs, speed_hz=speed, pulse_count=pulses,
                            last_pulse_step=last_pulse, true_speed_hz=true_speed, **out)
