"""Generalised notch filter on the position error (Herzog et al.; thesis §4.3.1, eq 4.23–4.27).

Continuous law (eq 4.23):  c(t) = sin(Ω_f t + θ_f)∫sin(Ω_f t)e' + cos(Ω_f t + θ_f)∫cos(Ω_f t)e',
N_f(s) = (s cos θ_f − Ω_f sin θ_f)/(s² + Ω_f²) (eq 4.26), inserted as feedback so e' = e − k_f·c,
i.e. N(s) = 1/(1 + k_f N_f(s)) (eq 4.27).

Discrete realisation used here (T = 1/f_s; θ_k = rotor angle from the encoder, so Ω_f t → θ_k and the
notch tracks the speed; unwrapping is not needed since only sin/cos of θ enter):

    c_k  = sin(θ_k + θ_f)·I_s + cos(θ_k + θ_f)·I_c          (integrals up to step k−1)
    e'_k = e_k − k_f·c_k                                     correction returned = −k_f·c_k
    I_s += T·sin θ_k·e'_k,   I_c += T·cos θ_k·e'_k

At constant speed this is R(z) of loop_model.rc_filter('notch').  θ_f = −arg S0_ii(e^{jΩT})
per radial channel (thesis: "θ_f = −arg S0(jΩ)"), from the MIMO loop with the other channels closed,
tabulated over speed at construction and interpolated, so θ_f follows the rotor speed.  The slow pole
then sits at radius 1 − ½·k_f·T·|S0|: time constant 2/(k_f·|S0(jΩ)|).  k_f in 1/s.

One step's arithmetic is :func:`notch_kernel` (numba), on the arrays of :meth:`GeneralisedNotch.compiled_pack`;
amb_balancing's compiled loop calls the same kernel (the pack layout of amb_controller.repetitive).
"""
from __future__ import annotations

import math

import numpy as np

from amb_common.jit import njit
from amb_common.profiles import RigProfile
from amb_controller.suppression_analysis import sensitivity_phase_table




@njit
def schedule_phase(speeds, phases, channel, speed_hz):
    """θ of ``channel`` at ``speed_hz``: linear interpolation over the table, clamped at its ends."""
    n = speeds.shape[0]
    if n == 1 or speed_hz <= speeds[0]:
        return phases[0, channel]
    if speed_hz >= speeds[n - 1]:
        return phases[n - 1, channel]
    j = 0
    while speeds[j + 1] <= speed_hz:
        j += 1
    slope = (phases[j + 1, channel] - phases[j, channel]) / (speeds[j + 1] - speeds[j])
    return slope * (speed_hz - speeds[j]) + phases[j, channel]


@njit
def notch_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out):
    """One step of the notch (module docstring); fp = [k_f, T, min_speed, max_speed, harmonic], ip = the radial
    channels, v1/v2 = I_s/I_c (4), v3 = the phase table's speeds, m1 = its phases (n_speeds, 4)."""
    for ch in range(5):
        out[ch] = 0.0
    if not fp[2] <= speed <= fp[3]:
        return
    h_angle = fp[4] * angle
    s_h = math.sin(h_angle)
    c_h = math.cos(h_angle)
    for c in range(ip.shape[0]):
        ch = ip[c]
        theta_f = schedule_phase(v3, m1, ch, speed)
        value = math.sin(h_angle + theta_f) * v1[ch] + math.cos(h_angle + theta_f) * v2[ch]
        out[ch] = -fp[0] * value
        e_prime = error[ch] + out[ch]
        v1[ch] += fp[1] * s_h * e_prime
        v2[ch] += fp[1] * c_h * e_prime


class PhaseSchedule:
    """θ(speed) per channel, linear interpolation over a table of speeds (clamped at the ends)."""

    def __init__(self, speeds_hz, phases_rad):
        self.speeds_hz = np.asarray(speeds_hz, dtype=float)
        self.phases = np.asarray(phases_rad, dtype=float)   # (n_speeds, n_channels)

    @classmethod
    def from_profile(cls, profile: RigProfile, speeds_hz, harmonic: int = 1, sign: float = -1.0):
        return cls(speeds_hz, sign * sensitivity_phase_table(profile, speeds_hz, harmonic))

    def __call__(self, speed_hz: float) -> np.ndarray:
        if self.speeds_hz.size == 1:
            return self.phases[0]
        return np.array([schedule_phase(self.speeds_hz, self.phases, c, float(speed_hz))
                         for c in range(self.phases.shape[1])])

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """(speeds, phases (n_speeds, 4)) for the kernels, C-contiguous float."""
        return (np.ascontiguousarray(self.speeds_hz, dtype=float),
                np.ascontiguousarray(np.atleast_2d(self.phases), dtype=float))


def default_speed_grid(profile: RigProfile, min_speed_hz: float, n: int = 48,
                       max_speed_hz: float | None = None) -> np.ndarray:
    top = max_speed_hz if max_speed_hz is not None else max(profile.rated_speed_hz * 1.1, min_speed_hz * 2.0)
    return np.linspace(min_speed_hz, max(top, min_speed_hz * 1.001), n)


class GeneralisedNotch:
    """Synchronous (1×) generalised notch on the radial channels (see module docstring)."""

    name = 'notch'
    kind = 3

    def __init__(self, control_rate_hz: float, gain_per_s: float, channels_mask, phase: PhaseSchedule,
                 min_speed_hz: float = 5.0, harmonic: int = 1):
        self.period_s = 1.0 / control_rate_hz
        self.gain = float(gain_per_s)
        self.mask = np.asarray(channels_mask, dtype=bool)
        self.radial = np.flatnonzero(self.mask[:4])
        if self.mask[4]:
            raise ValueError('the notch acts on radial channels only (xa, xb, ya, yb)')
        self.phase = phase
        self.min_speed_hz = float(min_speed_hz)
        self.harmonic = int(harmonic)
        self._fp = np.array([self.gain, self.period_s, self.min_speed_hz, math.inf, float(self.harmonic)])
        self._speeds, self._phases = phase.table()
        self.i_s = np.zeros(4)
        self.i_c = np.zeros(4)

    @property
    def max_speed_hz(self) -> float:
        return float(self._fp[3])

    @max_speed_hz.setter
    def max_speed_hz(self, value: float) -> None:
        self._fp[3] = value

    def reset(self) -> None:
        self.i_s[:] = 0.0
        self.i_c[:] = 0.0

    def compiled_pack(self):
        """(kind, fp, ip, st, v1, v2, v3, v4, m1, m2) for :func:`notch_kernel`."""
        return (self.kind, self._fp, self.radial.astype(np.int64), np.zeros(0, dtype=np.int64), self.i_s, self.i_c,
                self._speeds, np.zeros(0), self._phases, np.zeros((0, 0)))

    def update(self, error_m: np.ndarray, angle_rad: float, speed_hz: float) -> np.ndarray:
        kind, *pack = self.compiled_pack()
        out = np.zeros(5)
        notch_kernel(*pack, np.asarray(error_m, dtype=float), float(angle_rad), float(speed_hz), out)
        return out
