"""The views an AMB engineer reads off a run: the steady window, waterfall and Campbell diagram, orbits.

ROS-free; ``analyze`` draws these from a bag. Conventions:

* Time t = step / control rate [s]; speeds in Hz (rotor_angle.speed_hz), frequencies in Hz.
* A *waterfall* is a stack of amplitude spectra (Hann, amplitude-correct: :func:`harmonics.spectrum`) of
  consecutive frames of ``frame_s`` seconds, each placed at the frame's mean rotor speed. A run-up read
  this way shows the synchronous orders as ridges along f = k·Ω and the modes as ridges at their own
  frequency.
* The *Campbell diagram* overlays the order lines f = k·Ω and the model's closed-loop modes: the
  eigenvalues z of the nominal discrete closed loop (ZOH rotor model + PID, :class:`loop_model.
  LoopModel`), taken to s = ln(z)/T, drawn at f = Im(s)/2π. A mode is *forward* when its sensor-plane
  motion whirls with the rotation (x → y): with eigenvector components a = x, b = y of a plane, the
  motion x + jy holds (a + jb)/2·e^{jωt} (forward) and (a − jb)*/2·e^{−jωt} (backward), so forward means
  Σ|a + jb| > Σ|a − jb| over the two sensor planes.
* A channel whose samples are all equal (identically zero, or a constant) has *no signal*: it is reported
  as such, never as a level in dB of a zero amplitude.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from amb_balancing import harmonics as hm

#: relative spread below which a channel counts as carrying no signal (numerical zero of a constant)
NO_SIGNAL_RELATIVE = 1e-12


def has_signal(y: np.ndarray) -> bool:
    """True if the samples vary (a constant, e.g. an unused axial channel at 0, has no signal)."""
    y = np.asarray(y, dtype=float)
    finite = y[np.isfinite(y)]
    if finite.size < 2:
        return False
    spread = float(np.max(finite) - np.min(finite))
    return spread > NO_SIGNAL_RELATIVE * max(float(np.max(np.abs(finite))), 1e-300) and spread > 0.0


def steady_window(t: np.ndarray, speed_hz: np.ndarray, event_times_s: Sequence[float] = (),
                  settle_s: float = 0.1, speed_tolerance_hz: float = 1e-6,
                  resolution_hz: float = 0.0) -> tuple[float, float] | None:
    """The steady part of a run: the final constant-speed stretch, after the last event plus ``settle_s``.

    Constant: within ``speed_tolerance_hz``·max(1, f) of the final speed, or within ``resolution_hz`` (a sensed
    speed's own quantisation: an encoder's count over its window, a keyphasor's whole steps per revolution).

    Returns (t0, t1) with t1 one sample past the end, or None when the speed is never steady for longer
    than ``settle_s`` (a run-up: read it as a waterfall). Events (touchdown, lift-off, mass change) are
    transients the steady window must not contain.
    """
    t = np.asarray(t, dtype=float)
    speed = np.asarray(speed_hz, dtype=float)
    if t.size < 2:
        return None
    tolerance = max(speed_tolerance_hz * max(1.0, abs(speed[-1])), resolution_hz)
    moving = np.nonzero(np.abs(speed - speed[-1]) > tolerance)[0]
    start = t[moving[-1] + 1] if moving.size else t[0]
    late_events = [e for e in event_times_s if e <= t[-1]]
    if late_events:
        start = max(start, max(late_events))
    start += settle_s
    dt = float(np.median(np.diff(t)))
    end = float(t[-1] + dt)
    if end - start <= settle_s:
        return None
    return float(start), end


@dataclass
class Waterfall:
    """Amplitude spectra of consecutive frames: ``amplitude[frame, bin, channel]`` in the signal's unit."""

    frequency_hz: np.ndarray      # (n_bins,)
    speed_hz: np.ndarray          # (n_frames,) mean rotor speed of each frame
    time_s: np.ndarray            # (n_frames,) centre time of each frame
    amplitude: np.ndarray         # (n_frames, n_bins, n_channels)

    @property
    def bin_hz(self) -> float:
        return float(self.frequency_hz[1] - self.frequency_hz[0])


def waterfall(y: np.ndarray, t: np.ndarray, speed_hz: np.ndarray, fs: float, frame_s: float = 0.1,
              overlap: float = 0.5) -> Waterfall:
    """Short-time amplitude spectra of ``y`` (N × channels) in frames of ``frame_s`` s, ``overlap`` shared."""
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    n = int(round(frame_s * fs))
    if n < 8 or n > y.shape[0]:
        raise ValueError(f'frame of {frame_s} s = {n} samples does not fit {y.shape[0]} samples')
    hop = max(1, int(round(n * (1.0 - overlap))))
    starts = range(0, y.shape[0] - n + 1, hop)
    spectra, speeds, times = [], [], []
    freqs = None
    for s in starts:
        freqs, amp = hm.spectrum(y[s:s + n], fs)
        spectra.append(amp)
        speeds.append(float(np.mean(speed_hz[s:s + n])))
        times.append(float(np.mean(t[s:s + n])))
    return Waterfall(freqs, np.array(speeds), np.array(times), np.array(spectra))


@dataclass
class CampbellModes:
    """Closed-loop modes of the nominal model against speed: ``frequency_hz[speed, mode]`` (NaN = none)."""

    speed_hz: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    forward: np.ndarray           # bool, same shape: whirls with the rotation


def campbell_modes(profile, speeds_hz: Sequence[float], max_damping: float = 0.5,
                   max_frequency_hz: float | None = None) -> CampbellModes:
    """The nominal loop's modes (f = Im(ln z)/(2πT) > 0, ζ ≤ ``max_damping``) at each speed (see module doc)."""
    from amb_controller.loop_model import LoopModel

    f_cap = max_frequency_hz if max_frequency_hz is not None else 0.45 * profile.control_rate_hz
    rows_f, rows_d, rows_fw = [], [], []
    for speed in speeds_hz:
        loop = LoopModel(profile, float(speed))
        a = loop.closed_loop_matrix(None)
        z, vec = np.linalg.eig(a)
        s = np.log(z.astype(complex)) / loop.period_s
        f = s.imag / (2 * math.pi)
        zeta = -s.real / np.maximum(np.abs(s), 1e-300)
        keep = (f > 0) & (f < f_cap) & (zeta <= max_damping)
        sensor = loop.c_sensor @ vec[:12, :]                 # [xa, xb, ya, yb] per eigenvector
        fw = (np.abs(sensor[0] + 1j * sensor[2]) + np.abs(sensor[1] + 1j * sensor[3])
              > np.abs(sensor[0] - 1j * sensor[2]) + np.abs(sensor[1] - 1j * sensor[3]))
        order = np.argsort(f[keep])
        rows_f.append(f[keep][order])
        rows_d.append(zeta[keep][order])
        rows_fw.append(fw[keep][order])
    width = max((len(r) for r in rows_f), default=0)

    def pad(rows, fill):
        out = np.full((len(rows), width), fill, dtype=np.asarray(rows[0]).dtype if rows else float)
        for i, r in enumerate(rows):
            out[i, :len(r)] = r
        return out

    return CampbellModes(np.asarray(speeds_hz, dtype=float), pad(rows_f, np.nan), pad(rows_d, np.nan),
                         pad(rows_fw, False))


def event_window(event_times_s: Sequence[float], t_start: float, t_end: float,
                 before_s: float = 0.01, after_s: float = 0.05) -> tuple[float, float] | None:
    """Window around the first event (lift-off or drop) for the transient orbit panel."""
    inside = [e for e in event_times_s if t_start <= e <= t_end]
    if not inside:
        return None
    first = min(inside)
    return max(t_start, first - before_s), min(t_end, first + after_s)
