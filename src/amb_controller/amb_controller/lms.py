"""Variable-step LMS adaptive notch at a harmonic of the rotor frequency (seed 001, eq 14–18).

Seed 001 eq 14 (d = the position error entering the filter, X = [sin hθ, cos hθ]ᵀ the reference at
the chosen harmonic h of the rotor angle θ, W the two weights):

    Y_k = X_kᵀ·W_k,   e'_k = d_k − Y_k   (what the PID sees: correction returned = −Y_k),
    W_{k+1} = W_k + μ_k·e'_k·X_k.

Open loop (d → e') this is eq 15, H(z) = (z² − 2z cos ω0 + 1)/(z² − 2(1−μ)z cos ω0 + 1 − 2μ) with ω0 = hΩT —

provided eq 15's μ is read as half the μ of eq 14 as printed (Widrow's W += 2μ·e·X convention); this module

keeps eq 14's form and test_notch_lms checks the closed form with μ/2. Variable step (eq 18): μ_k =

f_r·μ1'/(1 − |e'_k|/e_ref), f_r the rotor frequency in Hz from the encoder; the paper leaves e's unit open

(|e| < 1 must hold), so the error is normalised by e_ref (default: the backup clearance) and |e'|/e_ref is

clamped at 0.9. Eq 17's two-parameter form (μ = f_r μ1/(1 + γ f_r μ1 |e|)) is available with

``variant='eq17'``.

Inside the AMB loop the LMS sees e' = S0·(d + correction); it converges only if the phase of S0 at hΩ
is within ±90°.  Seed 001 notes the low-speed instability and switches the filter off there; here the
reference used to form Y may be advanced by φ = −arg S0_ii(e^{jhΩT}) (``phase_compensation``, default
on, the same rule as the generalised notch), which makes it converge at every speed; with it off the
filter is the plain eq 14.  At constant speed and step the filter is R(z) of rc_filter('lms').

One step's arithmetic is :func:`lms_kernel` (numba) on the arrays of :meth:`VariableStepLms.compiled_pack`, which
amb_balancing's compiled loop passes to the same kernel.
"""
from __future__ import annotations

import math

import numpy as np

from amb_common.jit import njit
from amb_controller.notch import PhaseSchedule, schedule_phase

VARIANTS = ('eq18', 'eq17', 'fixed')


@njit
def lms_step_size(fp, speed_hz, error):
    """μ_k of eq 18 / eq 17 / fixed (fp as lms_kernel's)."""
    variant = int(fp[6])
    if variant == 2:
        return fp[0]
    rel = min(abs(error) / fp[1], 0.9)
    if variant == 0:
        return speed_hz * fp[0] / (1.0 - rel)
    return speed_hz * fp[0] / (1.0 + fp[2] * speed_hz * fp[0] * rel)


@njit
def lms_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out):
    """One LMS step (module docstring); fp = [μ1, e_ref, γ, min_speed, max_speed, h, variant, phase on],
    ip = the radial channels, v1/v2 = W_sin/W_cos (4), v3 = the phase table's speeds, v4 = the last μ (4),
    m1 = the phase table (n_speeds, 4)."""
    for ch in range(5):
        out[ch] = 0.0
    if not fp[3] <= speed <= fp[4]:
        return
    h_theta = fp[5] * angle
    s_h = math.sin(h_theta)
    c_h = math.cos(h_theta)
    for c in range(ip.shape[0]):
        ch = ip[c]
        phi = schedule_phase(v3, m1, ch, speed) if fp[7] != 0.0 else 0.0
        y = math.sin(h_theta + phi) * v1[ch] + math.cos(h_theta + phi) * v2[ch]
        out[ch] = -y
        e_prime = error[ch] - y
        mu = lms_step_size(fp, speed, e_prime)
        v4[ch] = mu
        v1[ch] += mu * e_prime * s_h
        v2[ch] += mu * e_prime * c_h


class VariableStepLms:
    """Two-weight LMS adaptive notch per radial channel at harmonic h of the rotor speed."""

    name = 'lms'
    kind = 4

    def __init__(self, control_rate_hz: float, harmonic: int, mu1: float, channels_mask,
                 phase: PhaseSchedule | None = None, error_ref_m: float = 2.5e-4, variant: str = 'eq18',
                 gamma: float = 25.0, min_speed_hz: float = 5.0):
        if harmonic < 1:
            raise ValueError(f'harmonic must be >= 1, got {harmonic}')
        if variant not in VARIANTS:
            raise ValueError(f"variant must be 'eq18', 'eq17' or 'fixed', got {variant!r}")
        self.harmonic = int(harmonic)
        self.mu1 = float(mu1)
        self.mask = np.asarray(channels_mask, dtype=bool)
        if self.mask[4]:
            raise ValueError('the LMS notch acts on radial channels only (xa, xb, ya, yb)')
        self.radial = np.flatnonzero(self.mask[:4])
        self.phase = phase
        self.error_ref_m = float(error_ref_m)
        self.variant = variant
        self.gamma = float(gamma)
        self.min_speed_hz = float(min_speed_hz)
        self._fp = np.array([self.mu1, self.error_ref_m, self.gamma, self.min_speed_hz, math.inf,
                             float(self.harmonic), float(VARIANTS.index(variant)), float(phase is not None)])
        self._speeds, self._phases = phase.table() if phase is not None else (np.zeros(1), np.zeros((1, 4)))
        self.w_sin = np.zeros(4)
        self.w_cos = np.zeros(4)
        self.last_step = np.zeros(4)

    @property
    def max_speed_hz(self) -> float:
        return float(self._fp[4])

    @max_speed_hz.setter
    def max_speed_hz(self, value: float) -> None:
        self._fp[4] = value

    def reset(self) -> None:
        self.w_sin[:] = 0.0
        self.w_cos[:] = 0.0
        self.last_step[:] = 0.0

    def step_size(self, speed_hz: float, error: np.ndarray) -> np.ndarray:
        return np.array([lms_step_size(self._fp, float(speed_hz), float(e)) for e in np.atleast_1d(error)])

    def compiled_pack(self):
        """(kind, fp, ip, st, v1, v2, v3, v4, m1, m2) for :func:`lms_kernel`."""
        return (self.kind, self._fp, self.radial.astype(np.int64), np.zeros(0, dtype=np.int64), self.w_sin,
                self.w_cos, self._speeds, self.last_step, self._phases, np.zeros((0, 0)))

    def update(self, error_m: np.ndarray, angle_rad: float, speed_hz: float) -> np.ndarray:
        kind, *pack = self.compiled_pack()
        out = np.zeros(5)
        lms_kernel(*pack, np.asarray(error_m, dtype=float), float(angle_rad), float(speed_hz), out)
        return out
