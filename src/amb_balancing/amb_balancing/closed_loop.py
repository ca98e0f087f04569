"""In-process closed loop: the same core classes the nodes wrap, stepped in the same order.

One step k: the plant measures (step k), the controller computes the command for step k, the plant
advances with it.  ``plant_node`` + ``controller_node`` perform exactly these calls in this order, so an
in-process run and a graph run give the same floating-point sequences.

:func:`run_closed_loop` runs the compiled whole loop (amb_balancing.compiled_loop: the same kernels, N steps per
call, bit-identical) whenever the controller's plug-ins are compiled, else this module's per-step loop
(:func:`run_per_step`, the reference), saying so once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amb_plant.simulator import PlantSimulator
from amb_controller.core import ControllerCore


@dataclass
class ClosedLoopRecord:
    """Per-step arrays (n_steps rows; channel order xa, xb, ya, yb, z)."""

    step: np.ndarray
    displacement_m: np.ndarray
    true_displacement_m: np.ndarray
    currents_a: np.ndarray
    command_a: np.ndarray
    angle_rad: np.ndarray
    revolutions: np.ndarray
    speed_hz: np.ndarray

    @property
    def unwrapped_angle_rad(self) -> np.ndarray:
        return self.angle_rad + 2.0 * np.pi * self.revolutions


# the path run_closed_loop takes when not told (bench/bench_inprocess.py sets it False for its same-run baseline)
COMPILED = True


def run_closed_loop(plant: PlantSimulator, controller: ControllerCore, n_steps: int,
                    record: bool = True, decimate: int = 1, compiled: bool | None = None) -> ClosedLoopRecord | None:
    """Step plant and controller ``n_steps`` times; record every ``decimate``-th step.

    ``compiled`` False: the per-step reference path even when the compiled loop could run (None: ``COMPILED``)."""
    from amb_balancing import compiled_loop

    if COMPILED if compiled is None else compiled:
        reason = compiled_loop.unsupported(controller) or ('the plant has failed' if plant.failure else '')
        if not reason:
            return compiled_loop.run_compiled(plant, controller, n_steps, record, decimate)
        compiled_loop.announce_fallback(reason)
    return run_per_step(plant, controller, n_steps, record, decimate)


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
    for n in range(n_steps):
        meas = plant.measure()
        command = controller.step(meas.displacement_m, meas.angle_rad, meas.speed_hz)
        if record and n % decimate == 0:
            r = n // decimate
            step[r] = meas.step
            out['displacement_m'][r] = meas.displacement_m
            out['true_displacement_m'][r] = meas.true_displacement_m
            out['currents_a'][r] = meas.currents_a
            out['command_a'][r] = command
            angle[r] = meas.angle_rad
            revs[r] = meas.revolutions
            speed[r] = meas.speed_hz
        plant.advance(command)
    if not record:
        return None
    return ClosedLoopRecord(step=step, angle_rad=angle, revolutions=revs, speed_hz=speed, **out)
