"""Frequency-domain analysis of the harmonic-suppression plug-ins (thesis §3.1.2, §3.2.2, §3.3 Fig 3.6).

The loop, its sign convention and the plug-ins' filters R(z) are those of :mod:`amb_controller.loop_model`
(S0 = (I + P·G_c)⁻¹, L0 = P_i·G_c·S0, L1/L2 with the CRC/ZORC on every radial channel); this module adds
the thesis' analyses on top of it.

C = z^m (an m-sample phase lead realised inside the delay line, m = 0: C = 1).  Why not eq 3.25: for
this MIMO, non-collocated, open-loop unstable rig the diagonal S0_ii has some seven zeros on or outside
the unit circle, all near z = 1 (``eq_3_25_design``).  They must go into B⁻, and with b = B⁻(−1)² the
zero-phase gain B⁻B⁻(z⁻¹)/b at the 1st–7th harmonics of 250 Hz is 1e−16…6e−6, so even ε at the
eq 3.27 bound (≈ 41) would take ~10⁴ (7th) to ~10¹⁵ (1st) revolutions to converge. C = 1 (lead only lowers the
exact bound: S0's phase at the odd harmonics is already +19° … −2°) is what works, and its stability is proved
by the closed-loop eigenvalues instead of the (only sufficient) eq 3.17.

Stability.  The thesis' sufficient condition ‖1 − εQC·S0‖ < 1 (eq 3.17) gives the bound
ε < min_ω 2·Re(QCS0)/|QCS0|² (eq 3.27 with the compensator folded in; ``sufficient_gain_bound``).  With
a PID-stabilised *unstable* plant Re S0 < 0 at low frequency (S0 → 1/L with L's phase near 180°), so
that condition cannot hold for any ε > 0 there although the loop is stable — it is only sufficient.
The bound this module enforces is therefore the exact one: the largest gain for which every eigenvalue
of the complete discrete closed loop (12 radial plant states, 4 PID channels, 4 plug-in filters) lies
inside the unit circle (``exact_gain_bound``, bisection).  Both are reported.
"""
from __future__ import annotations

import numpy as np

from amb_common.profiles import RigProfile
from amb_controller.loop_model import ZORC_A, ZORC_B, FilterSpec, LoopModel


def exact_gain_bound(loop: LoopModel, spec: FilterSpec, channels=(0, 1, 2, 3), upper: float = None,
                     tol: float = 5e-3) -> float:
    """Largest gain with every closed-loop eigenvalue inside the unit circle (bisection from 0)."""
    from dataclasses import replace

    def stable(g):
        return loop.spectral_radius(replace(spec, gain=g), channels) < 1.0 - 1e-9

    lo = 0.0
    hi = upper if upper is not None else (4.0 if spec.method in ('crc', 'zorc') else 1.0)
    if spec.method == 'notch' and upper is None:
        hi = 4.0 * loop.profile.control_rate_hz
    while stable(hi) and hi < 1e9:
        lo, hi = hi, hi * 2.0
    small = hi * 1e-4
    if not stable(small):
        return 0.0
    lo = max(lo, small)
    while (hi - lo) > tol * hi:
        mid = 0.5 * (lo + hi)
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return lo


def sufficient_gain_bound(s0_diag: np.ndarray, q: np.ndarray, c: np.ndarray) -> tuple[float, float]:
    """Thesis eq 3.17/3.27: ε < min 2Re(QCS0)/|QCS0|²; returns (bound, lowest frequency index with Re ≤ 0 or −1)."""
    x = q * c * s0_diag
    bad = np.flatnonzero((np.real(x) <= 0.0) & (np.abs(q) > 1e-6))
    good = np.real(x) > 0.0
    with np.errstate(divide='ignore', invalid='ignore'):
        bounds = 2.0 * np.real(x[good]) / np.abs(x[good]) ** 2
    if bad.size:
        return 0.0, int(bad[0])
    return float(np.min(bounds)), -1


def zorc_q_response(z: np.ndarray, a: float = ZORC_A, b: float = ZORC_B) -> np.ndarray:
    return a * z + b + a / z          # real: 2a cos ωT + b (eq 3.21)


def reconstruction_spectrum(s0_diag, q, c, gain) -> np.ndarray:
    """R(z) = εQ·C·S0 − 1 (eq 3.28, compensator included); |R| < 1 everywhere is eq 3.17."""
    return gain * q * c * s0_diag - 1.0


def s0_rational(loop: LoopModel, channel: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """S0_ii(z) = B(z)/A(z) (descending powers of z) of one radial channel, the other channels closed."""
    import scipy.signal

    acl = loop.closed_loop_matrix(None)
    ac, bc, _ = loop.pid_abc
    nc = ac.shape[0]
    b_in = np.zeros((acl.shape[0], 1))
    b_in[12 + channel * nc:12 + (channel + 1) * nc, :] = bc        # d adds to e' of this channel
    c_out = np.zeros((1, acl.shape[0]))
    c_out[0, :12] = -loop.c_sensor[channel]                         # e' = d − y
    num, den = scipy.signal.ss2tf(acl, b_in, c_out, np.array([[1.0]]))
    return num[0], den


def eq_3_25_design(loop: LoopModel, channel: int = 1, keep_radius: float = 0.98):
    """The thesis' phase compensator C = z^(−n_u)·A·B⁻(z⁻¹)/(B⁺·b) (eq 3.23–3.26) for one channel.

    B⁻ collects the zeros of S0 on or outside |z| = keep_radius (not cancellable); b = B⁻(−1)² (the
    zeros lie in the right half-plane), so C·S0 = B⁻(z)B⁻(z⁻¹)/b, real and ≤ 1.  Returns the B⁻ roots,
    n_u, b and a function giving that zero-phase loop gain |B⁻(e^{jω})|²/b at frequencies [Hz].
    """
    num, _ = s0_rational(loop, channel)
    roots = np.roots(num)
    minus = roots[np.abs(roots) >= keep_radius]
    b = float(np.abs(np.prod(-1.0 - minus)) ** 2)

    def zero_phase_gain(freqs_hz):
        z = loop.z_of(freqs_hz)
        return np.abs(np.prod(z[:, None] - minus[None, :], axis=1)) ** 2 / b

    return {'b_minus_roots': minus, 'n_u': int(minus.size), 'b': b, 'zero_phase_gain': zero_phase_gain}


def sensitivity_phase_table(profile: RigProfile, speeds_hz, harmonic: int = 1) -> np.ndarray:
    """arg S0_ii(e^{j·h·Ω·T}) [rad] per speed (rows) and radial channel (columns), MIMO loop closed."""
    out = np.zeros((len(speeds_hz), 4))
    for r, speed in enumerate(speeds_hz):
        loop = LoopModel(profile, float(speed))
        s0 = loop.responses([harmonic * float(speed)])['S0'][0]
        out[r] = np.angle(np.diagonal(s0))
    return np.unwrap(out, axis=0)


def sensitivity_peak_db(loop: LoopModel, freqs_hz=None) -> np.ndarray:
    freqs_hz = np.linspace(1.0, 0.5 * loop.profile.control_rate_hz, 3000) if freqs_hz is None else freqs_hz
    s0 = loop.responses(freqs_hz)['S0']
    return 20.0 * np.log10(np.max(np.abs(np.diagonal(s0, axis1=1, axis2=2)), axis=0))


# ------------------------------------------------------------------------------- report / plot
def analyse(profile: RigProfile, speed_hz: float, zorc_gain: float = 0.5, crc_gain: float = 0.5,
            lead_samples: int = 0, channel: int = 1, n_points: int = 4000, plot_path: str | None = None,
            exact_bounds: bool = True):
    """Fig 3.6 data and the stability numbers for one profile and speed (channel 1 = xb)."""
    loop = LoopModel(profile, speed_hz)
    fs = profile.control_rate_hz
    f = np.linspace(1.0, min(0.5 * fs - 1.0, 10.0 * speed_hz), n_points)
    f = np.unique(np.concatenate([f, speed_hz * np.arange(1, 10)]))
    f = f[f < 0.5 * fs]
    base = loop.responses(f)
    z = base['z']
    zorc = FilterSpec('zorc', zorc_gain, speed_hz, fs, lead_samples)
    crc = FilterSpec('crc', crc_gain, speed_hz, fs, lead_samples)
    l1 = loop.suppressed_current_response(f, crc, base)
    l2 = loop.suppressed_current_response(f, zorc, base)
    s0d = base['S0'][:, channel, channel]
    q = zorc_q_response(z)
    c = z ** lead_samples
    r = reconstruction_spectrum(s0d, q, c, zorc_gain)
    f_all = np.linspace(1.0, 0.5 * fs - 1.0, 1500)
    s0_all = np.diagonal(loop.responses(f_all)['S0'], axis1=1, axis2=2)
    z_all = loop.z_of(f_all)
    suff = [sufficient_gain_bound(s0_all[:, ch], zorc_q_response(z_all), z_all ** lead_samples)
            for ch in range(4)]
    worst_bad = [f_all[i] for b, i in suff if i >= 0]
    result = {
        'speed_hz': speed_hz, 'freq_hz': f, 'S0': s0d, 'L0': base['L0'][:, channel, channel],
        'L1': l1[:, channel, channel], 'L2': l2[:, channel, channel], 'R': r,
        'R_peak': float(np.max(np.abs(reconstruction_spectrum(s0_all[:, channel], zorc_q_response(z_all),
                                                              z_all ** lead_samples, zorc_gain)))),
        's0_peak_db': [float(v) for v in 20.0 * np.log10(np.max(np.abs(s0_all), axis=0))],
        'sufficient_bound': min(b for b, _ in suff),
        'sufficient_fails_from_hz': (min(worst_bad) if worst_bad else None),
        'zorc_exact_bound': exact_gain_bound(loop, zorc) if exact_bounds else None,
        'crc_exact_bound': exact_gain_bound(loop, crc) if exact_bounds else None,
    }
    if plot_path:
        plot_fig36(result, plot_path)
    return result


def plot_fig36(result: dict, path: str) -> None:
    """|L0|, |L1| (CRC), |L2| (ZORC) in dB like thesis Fig 3.6 (matplotlib, Agg)."""
    from amb_common.cli import pyplot
    plt = pyplot()
    f = result['freq_hz']
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for key, label in (('L0', 'L0 (PID)'), ('L1', 'L1 (PID+CRC)'), ('L2', 'L2 (PID+ZORC)')):
        ax.plot(f, 20.0 * np.log10(np.abs(result[key]) + 1e-12), label=label, lw=1.0)
    for k in range(1, 10):
        ax.axvline(k * result['speed_hz'], color='0.85', lw=0.6, zorder=0)
    floor = float(np.min(20.0 * np.log10(np.abs(result['L0'])))) - 60.0
    ax.set_ylim(bottom=floor)
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('|I/D| [dB re 1 A/m]')
    ax.set_title(f"d → i_xB at {result['speed_hz']:.0f} Hz (cf. thesis Fig 3.6)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
