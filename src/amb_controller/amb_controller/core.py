"""The controller's ROS-free core: error computation, plug-ins, PID, fault handling.

Pipeline for one control step k (docs/CONVENTIONS.md for channel order and units):

    e_k = r − y_k                                  position error [m], 5 channels
    e'_k = e_k + Σ error plug-ins (e_k, θ_k, Ω_k)    CRC / ZORC / notch / LMS act on the error (thesis Fig 3.2)
    u_k = PID(e'_k)                                 command [A] (one-sample computation delay inside)
    u'_k = u_k + Σ command plug-ins (y_k, θ_k, Ω_k) e.g. filtered cross-feedback (seed 002 eq 16)

θ_k, Ω_k are what the profile's angle sensor gives, as its reader decodes them (amb_common.angle_sensing: an
encoder's counted angle and speed, a keyphasor's interpolation between pulses, nothing for none); never the truth.

A non-finite displacement makes the core command zero current, latch a fault and say why; the node shell
adds the stale-sensor watchdog (which needs wall-clock time).  A fault latches until :meth:`reset`.
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from amb_common.angle_sensing import AngleReader, angle_sensor_of
from amb_common.channels import CHANNELS
from amb_common.profiles import RigProfile
from amb_controller.pid import DecentralisedPid, all_finite


class ErrorPlugin(Protocol):
    """A plug-in on the position error: returns the correction added to the error (5 channels)."""

    name: str

    def update(self, error_m: np.ndarray, angle_rad: float, speed_hz: float) -> np.ndarray: ...

    def reset(self) -> None: ...


class CommandPlugin(Protocol):
    """A plug-in on the current command: returns the current added to the PID output (5 channels)."""

    name: str

    def update(self, displacement_m: np.ndarray, angle_rad: float, speed_hz: float) -> np.ndarray: ...

    def reset(self) -> None: ...


RAMP_STAGE_STEPS = 25     # SetpointRamp: the setpoint moves in stages of this many control steps


class SetpointRamp:
    """A setpoint change from ``start_m`` to ``target_m`` [m, 5 channels] in equal stages: stage k = 1..n
    (``RAMP_STAGE_STEPS`` steps each, n = round(ramp_s·f_s / RAMP_STAGE_STEPS), at least 1) holds
    start + (target − start)·k/n, so no derivative kick saturates the coils (the self-calibration's
    static offsets: amb_balancing.rigs.InProcessRig.static_means and controller_node's ``setpoint_ramp_s``
    move the setpoint through the same values on the same steps)."""

    def __init__(self, start_m, target_m, ramp_s: float, control_rate_hz: float):
        self.start_m = np.array(start_m, dtype=float)
        self.target_m = np.asarray(target_m, dtype=float)
        self.stages = max(1, int(round(ramp_s * control_rate_hz / RAMP_STAGE_STEPS)))
        self.steps = self.stages * RAMP_STAGE_STEPS      # after these the setpoint holds stage n

    def stage(self, k: int) -> np.ndarray:
        """The setpoint of stage ``k`` (1..stages)."""
        return self.start_m + (self.target_m - self.start_m) * k / self.stages

    def at(self, j: int) -> np.ndarray:
        """The setpoint ``j`` >= 0 steps after the ramp began."""
        return self.stage(min(j // RAMP_STAGE_STEPS + 1, self.stages))


class ControllerCore:
    """PID plus plug-ins with fault handling; one :meth:`step` per control step."""

    def __init__(self, profile: RigProfile, setpoint_m=None):
        self.profile = profile
        self.pid = DecentralisedPid(profile)
        self.setpoint_m = np.zeros(5) if setpoint_m is None else np.asarray(setpoint_m, dtype=float)
        self.error_plugins: list[ErrorPlugin] = []
        self.command_plugins: list[CommandPlugin] = []
        self.fault_reason = ''
        # the reader of the declared angle sensor; ``sensed`` = the (angle, revolutions, speed) of the last step
        self.angle_reader = AngleReader(angle_sensor_of(profile))
        self.sensed = self.angle_reader.out

    @property
    def mode(self) -> str:
        return '+'.join(['pid'] + [p.name for p in self.error_plugins + self.command_plugins])

    @property
    def faulted(self) -> bool:
        return bool(self.fault_reason)

    def declare_fault(self, reason: str) -> None:
        if not self.fault_reason:
            self.fault_reason = reason

    def reset(self) -> None:
        self.fault_reason = ''
        self.pid.reset()
        for plugin in self.error_plugins + self.command_plugins:
            plugin.reset()

    @staticmethod
    def input_fault(displacement_m: np.ndarray, angle_rad: float, speed_hz: float) -> str:
        """Why these inputs make the controller fault ('' when they are fine)."""
        if not all_finite(displacement_m):
            bad = [name for name, v in zip(CHANNELS, displacement_m) if not math.isfinite(v)]
            return f'non-finite displacement on {", ".join(bad)}'
        if not (math.isfinite(angle_rad) and math.isfinite(speed_hz)):
            return 'non-finite rotor angle or speed'
        return ''

    def step(self, displacement_m: np.ndarray, angle_rad: float = 0.0, speed_hz: float = 0.0,
             reading=None) -> np.ndarray:
        """Command [A] for this step from the displacement sample [m] and the angle sensor's reading (angle,
        speed and ``reading`` = (step, revolutions, pulse_count, last_pulse_step): simulator.Measurement.reading);
        zeros while faulted."""
        angle_rad, speed_hz = self.sense(angle_rad, speed_hz, reading)
        return self.step_sensed(displacement_m, angle_rad, speed_hz)

    def sense(self, angle_rad: float, speed_hz: float, reading=None) -> tuple[float, float]:
        """(θ, f) the plug-ins get from one reading of the angle sensor (its reader; ``sensed`` holds them)."""
        step, revolutions, pulses, last_pulse = reading if reading is not None else (0, 0, 0, 0)
        angle, _, speed = self.angle_reader(angle_rad, revolutions, speed_hz, step, pulses, last_pulse)
        return angle, speed

    def step_sensed(self, displacement_m: np.ndarray, angle_rad: float, speed_hz: float) -> np.ndarray:
        """The step on an angle and speed already decoded (:meth:`sense`)."""
        if not self.fault_reason:
            reason = self.input_fault(displacement_m, angle_rad, speed_hz)
            if reason:
                self.declare_fault(reason)
        if self.fault_reason:
            return np.zeros(5)
        error = self.setpoint_m - displacement_m
        for plugin in self.error_plugins:
            error = error + plugin.update(error, angle_rad, speed_hz)
        command = self.pid.update(error)
        for plugin in self.command_plugins:
            command = command + plugin.update(displacement_m, angle_rad, speed_hz)
        return command
