"""Repetitive controllers on the position error: CRC (thesis eq 3.3–3.5) and ZORC (thesis §3.2).

Both implement the ErrorPlugin protocol of core.py: ``update(error_m (5,), angle_rad, speed_hz)``
returns the correction c_k added to the error, e'_k = e_k + c_k (what the PID sees; thesis Fig 3.2/3.4).
At constant speed they are the LTI filters c = R(z)·e' of loop_model.rc_filter:

* CRC   R = −εC·z⁻ᴺQ/(1 − z⁻ᴺQ),  Q = (1−α)/(1 − α z⁻¹), α = exp(−2π f_c T)  (Q inside the delay loop)
        realised as  r_k = w(θ_k − 2π),  w_k = α w_{k−1} + (1−α)(e'_k + r_k),  c_k = −ε r_k.
* ZORC  R = +εC·Q·z^(−N/2)/(1 + z^(−N/2)),  Q = a z + b + a z⁻¹ (a = 1/4, b = 1/2, zero phase, outside
        the loop): v_k = e'_k − v(θ_k − π),  c_k = ε[a·v(j*+1) + b·v(j*) + a·v(j*−1)] where j* is the
        (fractional) sample index at which the rotor angle was θ_k − π.  The non-causal tap j*+1 is a
        past sample because N/2 ≥ 2 samples: Q is "realised causally inside the delay line".

N = f_s/f_rot follows the rotor: the delay line is indexed by the rotor angle (unwrapped inside the
plug-in from the wrapped encoder angle), so during a ramp the delay is always exactly half (ZORC) or one
(CRC) revolution, and a non-integer N is handled by Lagrange interpolation (``interp_taps`` points,
default 6) between the stored samples — never by rounding.  C(z) = z^m (``lead_samples`` m, default 0:
C = 1, chosen because lead only lowers the exact bound on the thesis compressor, see analysis).

The thesis' own timing (``suppression.timing: set_speed``, thesis ~line 475: N = ω_s/ω_d from the set speed): the
delay line is indexed by the clock angle θ_n = 2π·f_set·n/f_s of its n-th sample instead of the sensed angle, so it
holds exactly N = f_s/f_set samples per revolution whatever the rotor does (and the band check uses f_set); a rotor
at f_set·(1 + δ) then drifts through the line by 2π·δ per revolution (the detuning the thesis rig has).

Outside [``min_speed_hz``, ``max_speed_hz``] (the band whose stability plugins.build_plugins checked), or
before a delay's worth of history exists, the correction is zero.
Channels are selected by a boolean mask over (xa, xb, ya, yb, z).

The arithmetic of one step is the numba kernels below (:func:`zorc_kernel`, :func:`crc_kernel`); the classes
hold their state in the arrays of :meth:`_RepetitiveBase.compiled_pack`, which amb_balancing's compiled loop
passes to the same kernels, so the per-step and the compiled paths give the same floating-point sequences.
"""
from __future__ import annotations

import math

import numpy as np

from amb_common.jit import njit
from amb_controller.loop_model import ZORC_A, ZORC_B

TWO_PI = 2.0 * math.pi

# the pack of a repetitive plug-in (compiled_pack): fp = [gain, q_a, q_b, q_a, min_speed, max_speed, enabled,
# alpha, set speed (0: the angle timing), control rate], ip = the selected channels, st = [count, cursor, lead,
# taps], v1 = the unwrapper [has previous, previous, angle], v2 = the line's angles, v3 = CRC's w (ZORC: scratch
# v), v4 = Lagrange weights (scratch), m1 = the line's values, m2 = the read-out (scratch, 4 rows)
FP_GAIN, FP_Q, FP_MIN, FP_MAX, FP_ENABLED, FP_ALPHA, FP_SET_SPEED, FP_RATE = 0, 1, 4, 5, 6, 7, 8, 9
ST_COUNT, ST_CURSOR, ST_LEAD, ST_TAPS = 0, 1, 2, 3


@njit
def unwrap_angle(state, angle):
    """Wrapped encoder angle → continuous angle (|Δθ| < π per step); state = [has previous, previous, angle]."""
    if state[0] == 0.0:
        state[2] = angle
    else:
        delta = (angle - state[1] + math.pi) % TWO_PI - math.pi
        state[2] += delta
    state[0] = 1.0
    state[1] = angle
    return state[2]


@njit
def lagrange_weights(mu, n_taps, out):
    """Lagrange weights at j0 + mu for the offsets −(n_taps/2 − 1) … n_taps/2 (loop_model.lagrange_taps)."""
    first = -(n_taps // 2 - 1)
    for i in range(n_taps):
        t = first + i
        w = 1.0
        for q in range(n_taps):
            s = first + q
            if s != t:
                w *= (mu - s) / (t - s)
        out[i] = w


@njit
def line_push(angles, values, st, angle, v):
    slot = st[ST_COUNT] % angles.shape[0]
    angles[slot] = angle
    for c in range(v.shape[0]):
        values[slot, c] = v[c]
    st[ST_COUNT] += 1


@njit
def line_read(angles, values, st, target_angle, offsets, n_offsets, newest_allowed, taps, weights, out):
    """out[r] ← the values at fractional index j* + offsets[r] (j*: where the angle equalled target); False when
    the line holds no such history or the taps would pass ``newest_allowed`` (a causality guard)."""
    capacity = angles.shape[0]
    count = st[ST_COUNT]
    oldest = max(0, count - capacity)
    if count < 2 or angles[oldest % capacity] > target_angle:
        return False
    cursor = max(st[ST_CURSOR], oldest)
    while cursor + 1 < count and angles[(cursor + 1) % capacity] <= target_angle:
        cursor += 1
    st[ST_CURSOR] = cursor
    if cursor + 1 >= count:
        return False
    a0 = angles[cursor % capacity]
    a1 = angles[(cursor + 1) % capacity]
    mu = 0.0 if a1 <= a0 else (target_angle - a0) / (a1 - a0)
    lagrange_weights(mu, taps, weights)
    first_tap = -(taps // 2 - 1)
    for r in range(n_offsets):
        first = cursor + offsets[r] + first_tap
        if first < oldest or first + taps - 1 > newest_allowed:
            return False
        # the taps' slots: one modulo per read, not one per tap and channel (an integer division costs more than
        # the whole sum); the sums are unchanged
        start = first % capacity
        wrap = capacity - start       # taps i >= wrap lie at the start of the ring
        for c in range(values.shape[1]):
            acc = 0.0
            for i in range(taps):
                acc += weights[i] * values[start + i if i < wrap else start + i - capacity, c]
            out[r, c] = acc
    return True


@njit
def line_angle(fp, st, v1, angle, speed):
    """(θ, f) that index the delay line: the unwrapped sensed angle and speed, or in the set-speed timing the clock
    angle 2π·f_set·n/f_s of the n-th sample and f_set (module docstring)."""
    if fp[FP_SET_SPEED] > 0.0:
        return TWO_PI * fp[FP_SET_SPEED] * st[ST_COUNT] / fp[FP_RATE], fp[FP_SET_SPEED]
    return unwrap_angle(v1, angle), speed


@njit
def zorc_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out):
    """One ZORC step (module docstring): out ← the correction (5 channels)."""
    theta, speed = line_angle(fp, st, v1, angle, speed)
    for ch in range(5):
        out[ch] = 0.0
    have = False
    if fp[FP_ENABLED] != 0.0 and fp[FP_MIN] <= speed <= fp[FP_MAX]:
        m = st[ST_LEAD]
        offsets = (m + 1, m, m - 1, 0)
        have = line_read(v2, m1, st, theta - math.pi, offsets, 4, st[ST_COUNT] - 1, st[ST_TAPS], v4, m2)
    gain = fp[FP_GAIN]
    for c in range(ip.shape[0]):
        x = error[ip[c]]
        if have:
            correction = gain * (fp[FP_Q] * m2[0, c] + fp[FP_Q + 1] * m2[1, c] + fp[FP_Q + 2] * m2[2, c])
            out[ip[c]] = correction
            v3[c] = x + correction - m2[3, c]          # v_k = e'_k − v(θ_k − π)
        else:
            v3[c] = x
    line_push(v2, m1, st, theta, v3)


@njit
def crc_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out):
    """One CRC step (module docstring): out ← the correction (5 channels)."""
    theta, speed = line_angle(fp, st, v1, angle, speed)
    for ch in range(5):
        out[ch] = 0.0
    have = False
    if fp[FP_ENABLED] != 0.0 and fp[FP_MIN] <= speed <= fp[FP_MAX]:
        offsets = (st[ST_LEAD], 0, 0, 0)
        have = line_read(v2, m1, st, theta - TWO_PI, offsets, 2, st[ST_COUNT] - 1, st[ST_TAPS], v4, m2)
    alpha = fp[FP_ALPHA]
    for c in range(ip.shape[0]):
        ch = ip[c]
        r = 0.0
        if have:
            out[ch] = -fp[FP_GAIN] * m2[0, c]
            r = m2[1, c]
        x_prime = error[ch] + out[ch]
        # w_k = α w_{k−1} + (1−α)(e'_k + r_k)   with r_k = w(θ_k − 2π)
        v3[c] = alpha * v3[c] + (1.0 - alpha) * (x_prime + r)
    line_push(v2, m1, st, theta, v3)


class AngleUnwrapper:
    """Wrapped encoder angle → continuous angle, assuming |Δθ| < π per step."""

    def __init__(self):
        self.state = np.zeros(3)

    def reset(self) -> None:
        self.state[:] = 0.0

    @property
    def angle(self) -> float:
        return float(self.state[2])

    def __call__(self, angle_rad: float) -> float:
        return unwrap_angle(self.state, float(angle_rad))


class AngleDelayLine:
    """Ring buffer of (unwrapped angle, values) with interpolated read-out at a past rotor angle."""

    def __init__(self, n_channels: int, capacity: int, interp_taps: int = 6):
        self.capacity = int(capacity)
        self.n_channels = n_channels
        self.interp_taps = interp_taps
        self.angles = np.zeros(self.capacity)
        self.values = np.zeros((self.capacity, self.n_channels))
        self.st = np.zeros(4, dtype=np.int64)     # [count, cursor, lead, taps] (ST_*)
        self.st[ST_TAPS] = interp_taps
        self.weights = np.zeros(interp_taps)
        self.reset()

    def reset(self) -> None:
        self.angles[:] = 0.0
        self.values[:] = 0.0
        self.st[ST_COUNT] = 0   # total samples pushed; sample i lives at i % capacity
        self.st[ST_CURSOR] = 0  # absolute index with angles[cursor] <= last target

    @property
    def count(self) -> int:
        return int(self.st[ST_COUNT])

    def push(self, angle: float, values: np.ndarray) -> None:
        line_push(self.angles, self.values, self.st, float(angle), np.asarray(values, dtype=float))

    def read(self, target_angle: float, offsets, newest_allowed: int) -> np.ndarray | None:
        """Values at fractional index j* + offset (j*: where the angle equalled target), or None.

        ``newest_allowed``: largest absolute index the interpolation may touch (a causality guard).
        """
        offs = np.asarray(offsets, dtype=np.int64)
        out = np.zeros((len(offs), self.n_channels))
        ok = line_read(self.angles, self.values, self.st, float(target_angle), offs, len(offs), int(newest_allowed),
                       self.interp_taps, self.weights, out)
        return out if ok else None


class _RepetitiveBase:
    name = 'rc'
    kind = 0

    def __init__(self, control_rate_hz: float, gain: float, channels_mask, min_speed_hz: float = 20.0,
                 lead_samples: int = 0, interp_taps: int = 6, revolutions_stored: float = 1.0):
        self.control_rate_hz = float(control_rate_hz)
        self.gain = float(gain)
        self.mask = np.asarray(channels_mask, dtype=bool)
        if self.mask.shape != (5,):
            raise ValueError('channels mask must have 5 entries (xa, xb, ya, yb, z)')
        self.min_speed_hz = float(min_speed_hz)
        self.lead_samples = int(lead_samples)
        self.interp_taps = int(interp_taps)
        capacity = int(math.ceil(revolutions_stored * control_rate_hz / min_speed_hz)) + 4 * interp_taps + 8
        self.line = AngleDelayLine(int(self.mask.sum()), capacity, interp_taps)
        self.line.st[ST_LEAD] = self.lead_samples
        self.unwrap = AngleUnwrapper()
        self._fp = np.array([self.gain, 0.0, 0.0, 0.0, self.min_speed_hz, math.inf, 1.0, 0.0, 0.0,
                             self.control_rate_hz])
        self._channels = np.flatnonzero(self.mask).astype(np.int64)
        self._scratch = np.zeros(int(self.mask.sum()))
        self._past = np.zeros((4, int(self.mask.sum())))
        self._correction = np.zeros(5)

    @property
    def max_speed_hz(self) -> float:
        return float(self._fp[FP_MAX])

    @max_speed_hz.setter
    def max_speed_hz(self, value: float) -> None:
        self._fp[FP_MAX] = value

    @property
    def set_speed_hz(self) -> float:
        """The set-speed timing's f_set (0: the delay line follows the sensed angle)."""
        return float(self._fp[FP_SET_SPEED])

    @set_speed_hz.setter
    def set_speed_hz(self, value: float) -> None:
        self._fp[FP_SET_SPEED] = value

    @property
    def enabled(self) -> bool:
        return bool(self._fp[FP_ENABLED])

    @enabled.setter
    def enabled(self, value: bool) -> None:
        self._fp[FP_ENABLED] = 1.0 if value else 0.0

    def reset(self) -> None:
        self.line.reset()
        self.unwrap.reset()
        self._scratch[:] = 0.0

    def compiled_pack(self):
        """(kind, fp, ip, st, v1, v2, v3, v4, m1, m2): the arrays the kernel works on (module docstring)."""
        return (self.kind, self._fp, self._channels, self.line.st, self.unwrap.state, self.line.angles,
                self._scratch, self.line.weights, self.line.values, self._past)

    def update(self, error_m: np.ndarray, angle_rad: float, speed_hz: float) -> np.ndarray:
        kind, *pack = self.compiled_pack()
        out = np.zeros(5)
        self._kernel(*pack, np.asarray(error_m, dtype=float), float(angle_rad), float(speed_hz), out)
        return out


class ZeroPhaseOddRepetitive(_RepetitiveBase):
    """ZORC: odd-harmonic internal model 1/(1 + z^(−N/2)), zero-phase Q outside the loop (§3.2)."""

    name = 'zorc'
    kind = 1
    _kernel = staticmethod(zorc_kernel)

    def __init__(self, control_rate_hz: float, gain: float, channels_mask, min_speed_hz: float = 20.0,
                 lead_samples: int = 0, interp_taps: int = 6, q_a: float = ZORC_A, q_b: float = ZORC_B):
        super().__init__(control_rate_hz, gain, channels_mask, min_speed_hz, lead_samples, interp_taps, 0.5)
        if 2.0 * q_a > q_b + 1e-12 or q_a < 0.0:
            # eq 3.22 prints 2a < b, yet the thesis' own choice a = 1/4, b = 1/2 has 2a = b: allow equality
            raise ValueError(f'Q(z) needs 0 <= 2a <= b (eq 3.22), got a={q_a}, b={q_b}')
        self.q = (q_a, q_b, q_a)
        self._fp[FP_Q:FP_Q + 3] = self.q


class ConventionalRepetitive(_RepetitiveBase):
    """CRC: integer-harmonic internal model with first-order low-pass Q inside the loop (eq 3.3–3.5)."""

    name = 'crc'
    kind = 2
    _kernel = staticmethod(crc_kernel)

    def __init__(self, control_rate_hz: float, gain: float, channels_mask, min_speed_hz: float = 20.0,
                 lead_samples: int = 0, interp_taps: int = 6, cutoff_hz: float = 2250.0):
        super().__init__(control_rate_hz, gain, channels_mask, min_speed_hz, lead_samples, interp_taps, 1.0)
        self.cutoff_hz = float(cutoff_hz)
        self.alpha = math.exp(-TWO_PI * cutoff_hz / control_rate_hz)
        self._fp[FP_ALPHA] = self.alpha

    @property
    def w(self) -> np.ndarray:
        return self._scratch
