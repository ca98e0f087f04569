"""The plant's side of the declared rotor-angle sensor: from the true angle to what the sensor gives (ROS-free).

The sensor and its parameters are those of amb_common.angle_sensing (its docstring has the closed forms); this
module is what the hardware does with the true angle θ(t_k) and speed Ω(t_k) at each control step:

* ideal: θ and Ω/2π themselves (the default, the ideal rig);
* encoder: the count c_k = ⌊N·(θ(t_k) − Ω·j_k − θ_i)/2π⌋ (edge jitter j_k ~ N(0, σ_e²) per step: the latest edge
  shifted in time, to first order in Ω·j), the angle θ_i + 2π·c_k/N, the index pulses ⌊c_k/N⌋ + 1 (the
  revolutions of the published angle), the speed (c_k − c_{k−W})/(N·W·T), the counts before the first step those
  of the speed the run begins with (the encoder counted before the simulation started);
* keyphasor: pulse m (m = 0, 1, …) fires when θ(t − j_m) reaches θ_p + 2π·m (pulse jitter j_m ~ N(0, σ_p²), one
  draw per pulse), and is seen at the first control step t_k at or after it; the reading is the pulse count and the
  step of the last pulse (angle and speed NaN: the reader interpolates, amb_common.angle_sensing.decode_kernel);
* none: no angle, no speed (NaN), no pulses.

The jitter draws come from the plant's own stream ``default_rng([seed, 5])`` in blocks (one seed, one run, on the
per-step path, in the compiled loop and in the graph alike); a step uses at most one draw.  :func:`sensor_kernel` is
the one implementation, called by PlantSimulator.measure and by amb_balancing.compiled_loop.
"""
from __future__ import annotations

import math

import numpy as np

from amb_common.angle_sensing import KIND_ENCODER, KIND_IDEAL, KIND_KEYPHASOR, AngleSensor
from amb_common.jit import njit

TWO_PI = 2.0 * math.pi
# fp: [counts N, index angle, pulse angle, jitter rms [s], period T, window W]
FP_COUNTS, FP_INDEX, FP_PULSE, FP_JITTER, FP_PERIOD, FP_WINDOW = range(6)
# st (int64): [count c, pulses seen, step of the last pulse, samples taken]
ST_COUNT, ST_PULSES, ST_LAST_PULSE, ST_SAMPLES = range(4)
# out: [angle (wrapped), revolutions, speed [Hz], pulses seen, step of the last pulse]
OUT_ANGLE, OUT_REVS, OUT_SPEED, OUT_PULSES, OUT_LAST_PULSE = range(5)


@njit
def sensor_kernel(kind, fp, st, ring, pending, step, theta, omega, draws, draw_at, out):
    """One reading at step ``step`` from the true (θ, Ω) (module docstring); returns the jitter draws used (0, 1).

    ``draws[draw_at]`` is the next jitter draw (standard normal); ``pending[0]`` the keyphasor's jitter of the next
    pulse [s]; ``ring`` the last W + 1 counts of an encoder."""
    used = 0
    if kind == KIND_IDEAL:
        turns = math.floor(theta / TWO_PI)
        out[OUT_ANGLE] = theta - turns * TWO_PI
        out[OUT_REVS] = turns
        out[OUT_SPEED] = omega / TWO_PI
        out[OUT_PULSES] = 0.0
        out[OUT_LAST_PULSE] = 0.0
        return used
    if kind == KIND_ENCODER:
        n_counts = fp[FP_COUNTS]
        angle = theta
        if fp[FP_JITTER] > 0.0:
            angle = theta - omega * fp[FP_JITTER] * draws[draw_at]
            used = 1
        count = math.floor(n_counts * (angle - fp[FP_INDEX]) / TWO_PI)
        c = np.int64(count)
        st[ST_COUNT] = c
        pulses = c // np.int64(n_counts) + 1
        if pulses < 0:
            pulses = 0
        if pulses != st[ST_PULSES]:
            st[ST_PULSES] = pulses
            st[ST_LAST_PULSE] = step
        window = np.int64(fp[FP_WINDOW])
        size = ring.shape[0]
        n = st[ST_SAMPLES]
        if n == 0:
            # the encoder counted before the run began, at the speed it begins with: the counts of the W steps
            # before (a rotor at rest: the same count), so the first speed is already a whole window's
            for j in range(1, window + 1):
                ring[(n - j) % size] = np.int64(math.floor(
                    n_counts * (theta - omega * j * fp[FP_PERIOD] - fp[FP_INDEX]) / TWO_PI))
        ring[n % size] = c
        speed = (c - ring[(n - window) % size]) / (n_counts * window * fp[FP_PERIOD])
        st[ST_SAMPLES] = n + 1
        # the angle θ_i + 2π·c/N as whole turns (from the count itself, not a rounded quotient) and the rest
        per_rev = np.int64(n_counts)
        turns = c // per_rev
        wrapped = fp[FP_INDEX] + TWO_PI * (c - turns * per_rev) / n_counts
        if wrapped >= TWO_PI:
            wrapped -= TWO_PI
            turns += 1
        out[OUT_ANGLE] = wrapped
        out[OUT_REVS] = turns
        out[OUT_SPEED] = speed
    elif kind == KIND_KEYPHASOR:
        m = st[ST_PULSES]
        if theta - omega * pending[0] >= fp[FP_PULSE] + TWO_PI * m:
            st[ST_PULSES] = m + 1
            st[ST_LAST_PULSE] = step
            if fp[FP_JITTER] > 0.0:
                pending[0] = fp[FP_JITTER] * draws[draw_at]
                used = 1
        out[OUT_ANGLE] = math.nan
        out[OUT_REVS] = st[ST_PULSES]
        out[OUT_SPEED] = math.nan
    else:
        out[OUT_ANGLE] = math.nan
        out[OUT_REVS] = 0.0
        out[OUT_SPEED] = math.nan
    out[OUT_PULSES] = st[ST_PULSES]
    out[OUT_LAST_PULSE] = st[ST_LAST_PULSE]
    return used


class PlantAngleSensor:
    """The arrays of :func:`sensor_kernel` for one plant, and its jitter stream."""

    BLOCK = 4096

    def __init__(self, sensor: AngleSensor, rng: np.random.Generator):
        self.sensor = sensor
        self.kind = sensor.code
        self.rng = rng
        self.fp = np.array([float(sensor.counts_per_rev), sensor.index_angle_rad, sensor.pulse_angle_rad,
                            sensor.jitter_s, sensor.control_period_s, float(sensor.window_steps)])
        self.st = np.zeros(4, dtype=np.int64)
        self.ring = np.zeros(sensor.window_steps + 1, dtype=np.int64)
        self.pending = np.zeros(1)
        self.out = np.zeros(5)
        self.jittered = sensor.jitter_s > 0.0
        self.block = np.zeros(1)      # a jitter-free sensor never reads it
        self.pos = 0
        if self.jittered:
            self.block = np.zeros(0)
            if sensor.kind == 'keyphasor':      # the first pulse's jitter
                self.pending[0] = sensor.pulse_jitter_s * float(rng.standard_normal())

    def refill(self) -> None:
        self.block = self.rng.standard_normal(self.BLOCK)
        self.pos = 0

    @property
    def needs_refill(self) -> bool:
        return self.jittered and self.pos >= self.block.shape[0]

    def read(self, step: int, theta: float, omega: float) -> np.ndarray:
        """The reading at ``step`` (``out``: OUT_* slots)."""
        if self.needs_refill:
            self.refill()
        self.pos += sensor_kernel(self.kind, self.fp, self.st, self.ring, self.pending, step, theta, omega,
                                  self.block, min(self.pos, self.block.shape[0] - 1), self.out)
        return self.out
