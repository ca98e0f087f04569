"""Bag analysis (analyze, harmonics) on bags written by amb_common.bag_io."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

try:
    from amb_common import bag_io
except ImportError:  # running from the source tree without the install space
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from amb_common import bag_io

FS = 12_500.0


# ------------------------------------------------------------------------------ analyze end to end
def write_harmonic_bag(path, n=6000, fs=FS, f_rot=247.3, change_at=None):
    """Displacement/currents = known harmonics of θ; after step ``change_at`` the 1X halves."""
    from amb_balancing import harmonics as hm

    ts = bag_io.amb_typestore()
    T = ts.types
    Hdr, Time = T['std_msgs/msg/Header'], T['builtin_interfaces/msg/Time']
    k = np.arange(n)
    th = 2 * np.pi * f_rot * k / fs + 0.2
    a1 = np.where(k >= (change_at if change_at is not None else n), 0.5, 1.0)
    ph = np.array([0.1, 0.7, -1.2, 2.0, 0.0])
    amp = np.array([2e-5, 1e-5, 3e-5, 1.5e-5, 1e-6])
    disp = np.column_stack([a1 * amp[c] * np.cos(th + ph[c]) + hm.synthesize(th, {3: 1e-6j}) for c in range(5)])
    cur = 0.1 * np.cos(th[:, None] + ph[None, :] - 0.3) * a1[:, None] + 0.02
    with bag_io.BagWriter(path) as w:
        for i in range(n):
            ns = int(round(i * 1e9 / fs))
            h = Hdr(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='')
            w.write('amb/rotor_angle', T['amb_interfaces/msg/RotorAngle'](
                header=h, step=i, angle_rad=float(th[i] % (2 * np.pi)),
                revolutions=int(th[i] // (2 * np.pi)), speed_hz=f_rot, sensor_kind=0, pulse_count=0,
                last_pulse_step=0))
            w.write('amb/displacement', T['amb_interfaces/msg/Displacement'](
                header=h, step=i, x_sa_m=disp[i, 0], x_sb_m=disp[i, 1], y_sa_m=disp[i, 2],
                y_sb_m=disp[i, 3], z_m=disp[i, 4]))
            w.write('amb/coil_currents', T['amb_interfaces/msg/CoilCurrents'](
                header=h, step=i, i_xa_a=cur[i, 0], i_xb_a=cur[i, 1], i_ya_a=cur[i, 2],
                i_yb_a=cur[i, 3], i_z_a=cur[i, 4]))
    return amp, ph


def test_analyze_bag_recovers_harmonics(tmp_path):
    from amb_balancing.analyze import analyze_bag

    amp, ph = write_harmonic_bag(tmp_path / 'h')
    res = analyze_bag(tmp_path / 'h', window=(0.05, None), harmonics=(1, 3))
    assert res['control_rate_hz'] == pytest.approx(FS, rel=1e-9)
    assert res['window_s'][0] >= 0.05
    d = res['signals']['displacement']
    for c, ch in enumerate(('xa', 'xb', 'ya', 'yb', 'z')):
        assert d[ch]['harmonics']['1']['amplitude'] == pytest.approx(amp[c], rel=1e-6)
        assert d[ch]['harmonics']['1']['phase_rad'] == pytest.approx(ph[c], abs=1e-6)
        assert d[ch]['harmonics']['3']['amplitude'] == pytest.approx(1e-6, rel=1e-6)
        assert d[ch]['harmonics']['3']['phase_rad'] == pytest.approx(np.pi / 2, abs=1e-6)
    cc = res['signals']['coil_currents']['xa']['harmonics']['1']
    assert cc['db'] == pytest.approx(20 * np.log10(0.1), abs=1e-6)
    assert res['ac_loss_proxy_w']['coil_currents'] == pytest.approx(5 * 0.1 ** 2 / 2, rel=1e-3)
    r_a = res['orbit']['displacement']['A']['max_radius_m']
    assert max(amp[0], amp[2]) * 0.99 < r_a < np.hypot(amp[0], amp[2]) * 1.1
    assert 'true_displacement' not in res['signals']


def test_analyze_cli_compare_window(tmp_path, capsys):
    from amb_balancing import analyze

    write_harmonic_bag(tmp_path / 'c', n=8000, change_at=4000)
    out = tmp_path / 'o.json'
    rc = analyze.main([str(tmp_path / 'c'), '--window', '0:0.3', '--compare-window', '0.34:',
                       '--harmonics', '1,3', '--json', str(out), '--plots', str(tmp_path / 'plots')])
    assert rc == 0
    text = capsys.readouterr().out
    assert '### displacement' in text and 'before/after' in text
    j = json.loads(out.read_text())
    assert j['compare']['signals']['displacement']['xa']['1']['change_db'] == pytest.approx(
        20 * np.log10(0.5), abs=1e-4)
    assert sorted(p.name for p in (tmp_path / 'plots').iterdir()) == [
        'harmonics_coil_currents.png', 'harmonics_displacement.png', 'orbits.png',
        'spectrum_coil_currents.png', 'spectrum_displacement.png']
    # errors are reported cleanly with exit code 2
    assert analyze.main([str(tmp_path / 'missing')]) == 2
    assert 'does not exist' in capsys.readouterr().err


def test_analyze_takes_the_sensed_angle_of_a_keyphasor_bag(tmp_path):
    """A keyphasor's bag has no angle of its own (NaN): the analysis decodes the pulses as the rig's reader does
    (amb_common.angle_sensing).  At constant speed the pulses are seen up to one step late, so the fitted phase
    lags by at most Ω·T (the angle fed between pulses never runs ahead); the amplitude is the harmonic's.  The
    default window finds the steady part although the sensed speed steps between whole steps per revolution."""
    from amb_balancing.analyze import analyze_bag, default_window, load
    n, f_rot, amp_x = 6000, 247.3, 2e-5
    k = np.arange(n)
    th = 2 * np.pi * f_rot * k / FS + 0.2
    pulses = np.floor(th / (2 * np.pi)).astype(np.int64)            # pulse m at θ = 2π·m, seen at the next step
    last = np.zeros(n, dtype=np.int64)
    for i in range(1, n):
        last[i] = i if pulses[i] != pulses[i - 1] else last[i - 1]
    T = bag_io.amb_typestore().types
    with bag_io.BagWriter(tmp_path / 'kp') as w:
        for i in range(n):
            ns = int(round(i * 1e9 / FS))
            h = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
                                         frame_id='')
            w.write('amb/rotor_angle', T['amb_interfaces/msg/RotorAngle'](
                header=h, step=i, angle_rad=float('nan'), revolutions=int(pulses[i]), speed_hz=float('nan'),
                sensor_kind=2, pulse_count=int(pulses[i]), last_pulse_step=int(last[i])))
            x = amp_x * np.cos(th[i])
            w.write('amb/displacement', T['amb_interfaces/msg/Displacement'](
                header=h, step=i, x_sa_m=x, x_sb_m=x, y_sa_m=x, y_sb_m=x, z_m=0.0))
    window, what = default_window(load(tmp_path / 'kp'))
    assert window is not None and window[0] < 0.2, what
    res = analyze_bag(tmp_path / 'kp', window=(0.05, None), harmonics=(1,))
    one = res['signals']['displacement']['xa']['harmonics']['1']
    assert one['amplitude'] == pytest.approx(amp_x, rel=0.01)
    lag = 2 * np.pi * f_rot / FS
    assert 0.0 <= one['phase_rad'] <= lag                               # θ̂ ≤ θ: cos(θ̂ + φ) fits φ ∈ [0, Ω·T]
    assert res['speed_hz_mean'] == pytest.approx(f_rot, rel=0.01)
