"""Sensitivity-measurement excitation: a sine (or multi-sine) injected at the sensor summing point.

ISO 14839-3 / thesis §5.3 (Fig 5.7, eq 5.3): the output sensitivity of one channel is S0 = V2/V1 where
V1 is a signal injected at the summing point between the sensor and the controller and V2 the signal the
controller sees behind that point.  In this toolkit's sign convention (amb_controller.core):

    e   = r − y_meas                    the error the core computes
    V1  = d_k                           the injected signal (this plug-in's output, added to the error)
    V2  = e'_k = e_k + d_k = r − y_meas + d_k     (what the PID sees)

so with the other channels closed, S0_ii = V2/V1 = [(I + P·G_c)⁻¹]_ii, the same S0 as
``amb_controller.loop_model`` (d enters exactly like sensor runout, "−d on the measurement").
The plug-in must be the *last* error plug-in for V2 to be the PID input (the registry appends it last).

Reconstruction without the error topic (graph mode): V2 = r − y_meas + d, where y_meas is the recorded
``amb/displacement`` and d is known from the parameters and the step index (see ``phase reference``), so
S0 = 1 − Y/D for r constant (Y, D the complex amplitudes of y_meas and d at the excitation frequency).

The signal (n = steps since the excitation started, T = control period):

    d_n = A · Σ_i sin(2π f_i n T + φ_i),     φ_i = −π·i·(i−1)/N  (Schroeder phases, low crest factor)

for n ≥ 0, d = 0 before.  Phase reference: the plug-in counts its own update() calls; the excitation
starts at call number round(start_s · f_s).  In the lock-step graph the controller's first core step is
plant step 0, so n = step − round(start_s · f_s).  Re-installing the plug-ins (a parameter change at run
time) restarts the count, so a measurement must not change parameters while it runs.

Parameters (``EXCITATION_PARAMETER_DEFAULTS``):

| name | default | meaning |
| --- | --- | --- |
| excitation.channel | none | xa, xb, ya, yb, z or none (no plug-in) |
| excitation.amplitude_m | 2.0e-6 | A: peak amplitude of each tone [m] |
| excitation.frequency_hz | [100.0] | one frequency or a list (multi-sine) [Hz], each 0 < f < f_s/2 |
| excitation.start_s | 0.0 | the sine starts this long after the plug-in's first step [s] |
| excitation.mode | channel | channel: that channel alone; forward_circle: plane xa/xb's x and y, y 90° late |

``forward_circle`` injects the forward circle of the self-calibration's response measurement
(amb_balancing.self_calibration): the y phasor is −j times the x phasor (φ_y = φ_x − π/2), so the
measured orbit at that plane turns with the rotor; both channels count the same steps.

The injected amplitude is limited to 0.2 × the backup clearance of the channel (sum of the tones) so a
bad parameter cannot throw the rotor onto its backup bearing; ``sensitivity_sweep`` picks a much smaller
amplitude from the analytic T = I − S0 (see amb_balancing.sensitivity.safe_amplitude).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from amb_common.jit import njit
from amb_common.channels import CHANNELS
from amb_common.profiles import RigProfile
from amb_common.node_parameters import EXCITATION_PARAMETER_DEFAULTS

MAX_FRACTION_OF_CLEARANCE = 0.2
EXCITATION_MODES = ('channel', 'forward_circle')


@njit
def excitation_value(n, amplitude, omega_t, phases):
    """d_n = A·Σ_i sin(ω_i T·n + φ_i) (module docstring) at excitation sample n ≥ 0."""
    acc = 0.0
    for i in range(omega_t.shape[0]):
        acc += math.sin(n * omega_t[i] + phases[i])
    return amplitude * acc


@njit
def excitation_kernel(fp, ip, st, v1, v2, v3, v4, m1, m2, error, angle, speed, out):
    """One excitation step; fp = [A, channel], st = [calls so far, start_steps], v1 = ω_i·T, v2 = φ_i.
    out ← d on the channel (zero elsewhere)."""
    n = st[0] - st[1]
    st[0] += 1
    for ch in range(5):
        out[ch] = 0.0
    out[int(fp[1])] = excitation_value(float(n), fp[0], v1, v2) if n >= 0 else 0.0


def schroeder_phases(n_tones: int) -> np.ndarray:
    i = np.arange(1, n_tones + 1)
    return -math.pi * i * (i - 1) / n_tones


class SineExcitation:
    """ErrorPlugin adding d_n on one channel's error; records V1 = d and V2 = e + d (module docstring)."""

    name = 'excitation'
    kind = 5

    def __init__(self, control_rate_hz: float, channel: int, amplitude_m: float, frequencies_hz,
                 start_steps: int = 0, record: bool = False):
        self.channel = int(channel)
        self.amplitude_m = float(amplitude_m)
        self.frequencies_hz = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
        self.phases_rad = schroeder_phases(self.frequencies_hz.size)
        self.omega_t = 2.0 * math.pi * self.frequencies_hz / float(control_rate_hz)
        self.start_steps = int(start_steps)
        self.record = record
        self._fp = np.array([self.amplitude_m, float(self.channel)])
        self._st = np.array([0, self.start_steps], dtype=np.int64)
        self.phases_rad = np.ascontiguousarray(self.phases_rad, dtype=float)
        self.omega_t = np.ascontiguousarray(self.omega_t, dtype=float)
        self.reset()

    def value(self, n) -> np.ndarray:
        """d at excitation sample(s) n (n < 0 → 0)."""
        n = np.asarray(n, dtype=float)
        flat = [excitation_value(float(k), self.amplitude_m, self.omega_t, self.phases_rad) if k >= 0 else 0.0
                for k in n.ravel()]
        return np.asarray(flat, dtype=float).reshape(n.shape)

    def reset(self) -> None:
        self._st[0] = 0
        self.v1: list[float] = []
        self.v2: list[float] = []

    def compiled_pack(self):
        """(kind, fp, ip, st, v1, v2, v3, v4, m1, m2) for :func:`excitation_kernel`."""
        return (self.kind, self._fp, np.zeros(0, dtype=np.int64), self._st, self.omega_t, self.phases_rad,
                np.zeros(0), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)))

    def update(self, error_m: np.ndarray, angle_rad: float, speed_hz: float) -> np.ndarray:
        kind, *pack = self.compiled_pack()
        out = np.zeros(5)
        excitation_kernel(*pack, np.asarray(error_m, dtype=float), float(angle_rad), float(speed_hz), out)
        if self.record:
            d = float(out[self.channel])
            self.v1.append(d)
            self.v2.append(float(error_m[self.channel]) + d)
        return out

    def recorded(self) -> tuple[np.ndarray, np.ndarray]:
        """(V1, V2) per update since reset, as arrays (record=True)."""
        return np.asarray(self.v1), np.asarray(self.v2)


def _get(params: Mapping[str, Any], name: str):
    return params[name] if name in params else EXCITATION_PARAMETER_DEFAULTS[name]


def parse_frequencies(raw, fs: float, name: str = 'excitation.frequency_hz') -> list[float]:
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        raw = [raw]
    if (not isinstance(raw, (list, tuple)) or not raw
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                   or not 0.0 < v < 0.5 * fs for v in raw)):
        raise ValueError(f"parameter '{name}': must be one or more frequencies with 0 < f < {0.5 * fs:g} Hz, "
                         f"got {raw!r}")
    return [float(v) for v in raw]


def build_excitation(profile: RigProfile, params: Mapping[str, Any], record: bool = False):
    """(error_plugins, command_plugins): ([SineExcitation], []) or ([], []) for channel none."""
    unknown = [k for k in params if k.startswith('excitation.') and k not in EXCITATION_PARAMETER_DEFAULTS]
    if unknown:
        raise ValueError(f"parameter '{unknown[0]}': unknown excitation parameter")
    raw = _get(params, 'excitation.channel')
    if not isinstance(raw, str) or raw.strip().lower() not in CHANNELS + ('none',):
        raise ValueError(f"parameter 'excitation.channel': must be one of {', '.join(CHANNELS)}, none; got {raw!r}")
    channel = raw.strip().lower()
    if channel == 'none':
        return [], []
    fs = profile.control_rate_hz
    freqs = parse_frequencies(_get(params, 'excitation.frequency_hz'), fs)
    amp = _get(params, 'excitation.amplitude_m')
    if isinstance(amp, bool) or not isinstance(amp, (int, float)) or not math.isfinite(amp) or amp <= 0.0:
        raise ValueError(f"parameter 'excitation.amplitude_m': must be a number > 0, got {amp!r}")
    index = CHANNELS.index(channel)
    clearance = profile.axial_backup_clearance_m if index == 4 else profile.backup_clearance_m
    limit = MAX_FRACTION_OF_CLEARANCE * clearance
    if amp * len(freqs) > limit:
        raise ValueError(f"parameter 'excitation.amplitude_m': {len(freqs)} x {amp:g} m exceeds "
                         f"{MAX_FRACTION_OF_CLEARANCE:g} x the backup clearance ({limit:g} m)")
    start = _get(params, 'excitation.start_s')
    if isinstance(start, bool) or not isinstance(start, (int, float)) or not math.isfinite(start) or start < 0:
        raise ValueError(f"parameter 'excitation.start_s': must be a number >= 0, got {start!r}")
    mode = _get(params, 'excitation.mode')
    if mode not in EXCITATION_MODES:
        raise ValueError(f"parameter 'excitation.mode': must be one of {', '.join(EXCITATION_MODES)}, got {mode!r}")
    if mode == 'forward_circle':
        if index not in (0, 1):
            raise ValueError("parameter 'excitation.channel': excitation.mode forward_circle needs the plane's x "
                             f"channel (xa or xb), got {channel!r}")
        return forward_circle(fs, index, float(amp), freqs, int(round(start * fs)), record=record), []
    plugin = SineExcitation(fs, index, float(amp), freqs, int(round(start * fs)), record=record)
    return [plugin], []


def forward_circle(control_rate_hz: float, plane: int, amplitude_m: float, frequencies_hz, start_steps: int = 0,
                   record: bool = False) -> list:
    """Two excitations on plane ``plane`` (0 A, 1 B): its x channel, and its y channel (``plane`` + 2) with
    every phase 90° later, φ_y = φ_x − π/2 — the y phasor −j times the x one, a forward circle."""
    x = SineExcitation(control_rate_hz, plane, amplitude_m, frequencies_hz, start_steps, record=record)
    y = SineExcitation(control_rate_hz, plane + 2, amplitude_m, frequencies_hz, start_steps, record=record)
    y.phases_rad = np.ascontiguousarray(x.phases_rad - 0.5 * math.pi)
    return [x, y]
