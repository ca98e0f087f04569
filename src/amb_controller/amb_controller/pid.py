"""Decentralised digital PID for the five bearing channels (thesis §2.3, G_c(s) = k_p + k_i/s + k_d·s).

Per channel, with the position error e_k = r − y_k [m] sampled at T = 1/control_rate_hz:

* proportional  p_k = k_p·e_k
* integral      I_k = I_{k−1} + k_i·T·e_k, clamped to ±current_limit_a and frozen while the output
  is saturated in the direction the error would push it (anti-windup by conditional integration)
* derivative    d_k = a·d_{k−1} + (1 − a)·k_d·(e_k − e_{k−1})/T, a = exp(−2π·f_d·T)
  (backward difference through a first-order low-pass with corner f_d = derivative_filter_hz)
* output        u_k = clip(p_k + I_k + d_k, ±current_limit_a)

The digital controller's computation delay is one sample: the command applied over step k is the u
computed from the sample of step k−1 (the DSP samples at t_k and writes the DAC at t_{k+1}).
Hence the linear transfer function from e to the command is

    C(z) = z⁻¹·[k_p + k_i·T/(1 − z⁻¹) + k_d·(1 − a)/T·(1 − z⁻¹)/(1 − a·z⁻¹)]      (pid_coefficients)

Channel order xa, xb, ya, yb, z (docs/CONVENTIONS.md); radial channels share the profile's ``pid``
gains, the axial channel uses ``axial_pid``.
"""
from __future__ import annotations

import math

import numpy as np

from amb_common.jit import njit
from amb_common.profiles import PidGains, RigProfile


def _gain_vectors(profile: RigProfile):
    gains = [profile.radial_pid] * 4 + [profile.axial_pid]
    return (np.array([g.kp for g in gains]), np.array([g.ki for g in gains]),
            np.array([g.kd for g in gains]), np.array([g.derivative_filter_hz for g in gains]))


@njit
def all_finite(values) -> bool:
    """True when no element is NaN or infinite."""
    for v in values:
        if not math.isfinite(v):
            return False
    return True


@njit
def pid_kernel(error, integral, derivative, previous_error, pending, kp, ki_t, kd_gain, pole, limit,
               out):
    """One PID step for all channels (see amb_controller.pid); out ← pending; pending ← new output."""
    for ch in range(error.shape[0]):
        out[ch] = pending[ch]
        e = error[ch]
        proportional = kp[ch] * e
        d = pole[ch] * derivative[ch] + kd_gain[ch] * (e - previous_error[ch])
        derivative[ch] = d
        previous_error[ch] = e
        candidate = integral[ch] + ki_t[ch] * e
        unsaturated = proportional + candidate + d
        if abs(unsaturated) > limit and (e * ki_t[ch]) * unsaturated > 0.0:
            candidate = integral[ch]
        if candidate > limit:
            candidate = limit
        elif candidate < -limit:
            candidate = -limit
        integral[ch] = candidate
        u = proportional + candidate + d
        if u > limit:
            u = limit
        elif u < -limit:
            u = -limit
        pending[ch] = u


class DecentralisedPid:
    """Five independent PID channels with derivative filter, anti-windup and one-sample delay."""

    def __init__(self, profile: RigProfile):
        self.period_s = profile.control_period_s
        self.limit_a = profile.current_limit_a
        self.kp, self.ki, self.kd, f_d = _gain_vectors(profile)
        self.derivative_pole = np.exp(-2.0 * math.pi * f_d * self.period_s)
        self._ki_t = self.ki * self.period_s
        self._kd_gain = (1.0 - self.derivative_pole) * self.kd / self.period_s
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(5)
        self.derivative = np.zeros(5)
        self.previous_error = np.zeros(5)
        self.pending_output = np.zeros(5)
        self._first = True

    def update(self, error_m: np.ndarray) -> np.ndarray:
        """Take the error of step k; return the command for step k (computed from step k−1)."""
        if self._first:
            self.previous_error[:] = error_m
            self._first = False
        output = np.empty(5)
        pid_kernel(error_m, self.integral, self.derivative, self.previous_error, self.pending_output,
                   self.kp, self._ki_t, self._kd_gain, self.derivative_pole, self.limit_a, output)
        return output


def pid_coefficients(gains: PidGains, control_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of C(z) in ascending powers of z⁻¹, error -> command, one-sample delay included.

    The module docstring's C(z) over the common denominator (1 − z⁻¹)(1 − a·z⁻¹), with
    k_d' = k_d·(1 − a)/T:  C = z⁻¹·[k_p(1 − z⁻¹)(1 − a z⁻¹) + k_i·T(1 − a z⁻¹) + k_d'(1 − z⁻¹)²]
    / [(1 − z⁻¹)(1 − a z⁻¹)] -- the kernel's recursions, unsaturated.
    """
    period = 1.0 / control_rate_hz
    a = math.exp(-2.0 * math.pi * gains.derivative_filter_hz * period)
    ki_t = gains.ki * period
    kd = gains.kd * (1.0 - a) / period
    num = np.array([0.0, gains.kp + ki_t + kd, -gains.kp * (1.0 + a) - ki_t * a - 2.0 * kd, gains.kp * a + kd])
    den = np.array([1.0, -(1.0 + a), a, 0.0])
    return num, den


def pid_transfer_function(gains: PidGains, control_rate_hz: float):
    """:func:`pid_coefficients` as a python-control discrete transfer function (positive powers of z)."""
    import control

    num, den = pid_coefficients(gains, control_rate_hz)
    return control.TransferFunction(num, den, 1.0 / control_rate_hz)
