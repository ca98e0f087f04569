"""The analysis views (amb_balancing.views, analyze): waterfall, Campbell modes, steady window, dead channels."""
import math

import numpy as np
import pytest

from amb_balancing import analyze, views
from amb_common import bag_io
from amb_common.profiles import load_profile

FS = 12_500.0


def test_a_chirps_waterfall_ridge_follows_its_speed_within_one_bin():
    """y = cos θ with θ' = 2π·Ω(t), Ω ramping 20 → 220 Hz: every frame's peak sits at its mean speed."""
    t = np.arange(int(2.0 * FS)) / FS
    speed = 20.0 + 100.0 * t
    theta = 2 * np.pi * (20.0 * t + 50.0 * t * t)
    y = np.column_stack([1e-5 * np.cos(theta), np.zeros_like(t)])
    wf = views.waterfall(y, t, speed, FS, frame_s=0.1)
    assert len(wf.speed_hz) > 30
    ridge = wf.frequency_hz[np.argmax(wf.amplitude[:, :, 0], axis=1)]
    assert np.max(np.abs(ridge - wf.speed_hz)) <= wf.bin_hz
    # amplitude-correct: the ridge holds the tone's amplitude within the Hann scalloping and the sweep
    assert np.all(np.max(wf.amplitude[:, :, 0], axis=1) > 0.7e-5)


def _loop_mode_frequencies(profile, speed_hz, max_damping=0.5, f_cap=None):
    """The oscillatory eigenvalues of the nominal closed loop, straight from its state matrix."""
    from amb_controller.loop_model import LoopModel

    loop = LoopModel(profile, speed_hz)
    z = np.linalg.eigvals(loop.closed_loop_matrix(None)).astype(complex)
    s = np.log(z) / profile.control_period_s
    f = s.imag / (2 * math.pi)
    zeta = -s.real / np.abs(s)
    f_cap = f_cap or 0.45 * profile.control_rate_hz
    return np.sort(f[(f > 0) & (f < f_cap) & (zeta <= max_damping)])


@pytest.mark.parametrize('profile_name', ['thesis_compressor', 'molecular_pump'])
def test_campbell_mode_curves_are_the_models_eigenvalues(profile_name):
    profile = load_profile(profile_name)
    speeds = [0.0, 150.0, 300.0]
    modes = views.campbell_modes(profile, speeds)
    for i, speed in enumerate(speeds):
        drawn = np.sort(modes.frequency_hz[i][np.isfinite(modes.frequency_hz[i])])
        np.testing.assert_allclose(drawn, _loop_mode_frequencies(profile, speed), rtol=1e-9)


@pytest.mark.parametrize('speed_hz', [200.0, 300.0])
def test_campbell_conical_pair_splits_by_the_gyroscopic_closed_form(speed_hz):
    """Gyroscopics (I_r·ω² − I_z·Ω·ω − k_θ = 0 for the conical mode): the forward (nutation) and
    backward (precession) roots differ by (I_z/I_r)·Ω whatever the tilt stiffness k_θ. The PID's
    frequency-dependent stiffness and damping bend this by a few per cent (5 % allowed); at standstill
    the two branches meet (isotropic bearings: every mode is a forward/backward pair)."""
    pump = load_profile('molecular_pump')
    modes = views.campbell_modes(pump, [0.0, speed_hz])
    f0 = np.sort(modes.frequency_hz[0][np.isfinite(modes.frequency_hz[0])])
    assert len(f0) % 2 == 0
    np.testing.assert_allclose(f0[0::2], f0[1::2], rtol=1e-6)
    f, fw = modes.frequency_hz[1], modes.forward[1]
    nutation = np.nanmax(np.where(fw, f, np.nan))
    precession = np.nanmin(np.where(~fw & np.isfinite(f), f, np.nan))
    gyro = pump.inertia_polar_kgm2 / pump.inertia_radial_kgm2 * speed_hz
    assert nutation - precession == pytest.approx(gyro, rel=0.05)
    assert precession < 0.05 * gyro


def test_a_constant_channel_has_no_signal():
    assert not views.has_signal(np.zeros(100))
    assert not views.has_signal(np.full(100, 3.0))
    assert views.has_signal(np.r_[np.zeros(99), 1e-9])


def write_liftoff_bag(path, n=int(0.5 * FS), liftoff_step=400, clearance_m=250e-6, orbit_m=10e-6,
                      speed_hz=100.0):
    """Resting at −clearance in y until a lift-off event, then a 1× orbit; the axial channel stays 0."""
    ts = bag_io.amb_typestore()
    T = ts.types
    Hdr, Time = T['std_msgs/msg/Header'], T['builtin_interfaces/msg/Time']
    k = np.arange(n)
    th = 2 * np.pi * speed_hz * k / FS
    lifted = k >= liftoff_step
    x = np.where(lifted, orbit_m * np.cos(th), 0.0)
    y = np.where(lifted, orbit_m * np.sin(th), -clearance_m)
    with bag_io.BagWriter(path) as w:
        for i in range(n):
            ns = int(round(i * 1e9 / FS))
            h = Hdr(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='')
            w.write('amb/rotor_angle', T['amb_interfaces/msg/RotorAngle'](
                header=h, step=i, angle_rad=float(th[i] % (2 * np.pi)), revolutions=int(th[i] // (2 * np.pi)),
                speed_hz=speed_hz, sensor_kind=0, pulse_count=0, last_pulse_step=0))
            w.write('amb/displacement', T['amb_interfaces/msg/Displacement'](
                header=h, step=i, x_sa_m=x[i], x_sb_m=x[i], y_sa_m=y[i], y_sb_m=y[i], z_m=0.0))
            w.write('amb/coil_currents', T['amb_interfaces/msg/CoilCurrents'](
                header=h, step=i, i_xa_a=0.1 * x[i] / orbit_m, i_xb_a=0.1 * x[i] / orbit_m,
                i_ya_a=0.1 * y[i] / orbit_m, i_yb_a=0.1 * y[i] / orbit_m, i_z_a=0.0))
            if i == liftoff_step:
                w.write('amb/plant_events', T['amb_interfaces/msg/PlantEvent'](
                    header=h, step=i, kind=2, channel='A', value=0.0, description='lift-off'))


def test_the_default_window_excludes_the_lift_off(tmp_path):
    write_liftoff_bag(tmp_path / 'b')
    data = analyze.load(tmp_path / 'b', progress=False)
    window, kind = analyze.default_window(data)
    assert 'steady' in kind
    assert window[0] >= 400 / FS + 0.1 - 1e-12
    res = analyze.analyze_bag(tmp_path / 'b', window, (1,), data=data)
    orbit = res['orbit']['displacement']['A']['max_radius_m']
    assert orbit == pytest.approx(10e-6, rel=1e-3)        # the 250 µm rest is not in it
    whole = analyze.analyze_bag(tmp_path / 'b', None, (1,), data=data)
    assert whole['orbit']['displacement']['A']['max_radius_m'] > 100e-6


def test_a_zero_channel_prints_no_signal_and_the_report_links_its_plots(tmp_path, capsys):
    write_liftoff_bag(tmp_path / 'b')
    report = tmp_path / 'share' / 'report.md'
    assert analyze.main([str(tmp_path / 'b'), '--profile', 'thesis_compressor', '--report', str(report),
                         '--waterfall']) == 0
    out = capsys.readouterr().out
    z_rows = [line for line in out.splitlines() if line.startswith('| z |')]
    assert z_rows and all('no signal' in line for line in z_rows)
    assert '-6000' not in out and 'None' not in out
    text = report.read_text()
    links = [line[line.index('(') + 1:-1] for line in text.splitlines() if line.startswith('![')]
    names = {p.split('/')[-1] for p in links}
    assert {'orbits.png', 'spectrum_displacement.png', 'waterfall_displacement.png',
            'campbell_displacement.png'} <= names
    assert all((report.parent / p).is_file() for p in links)


def test_unstable_modes_print_as_plain_numbers():
    from amb_balancing.speed_ramp_cli import _modes_text
    from amb_controller.cross_feedback import discrete_stability

    pump = load_profile('molecular_pump')
    modes = discrete_stability(pump, 350.0, False)['unstable_modes']
    assert modes and all(type(v) is float for mode in modes for v in mode)
    text = _modes_text(modes)
    assert 'np.' not in text and 'Hz growing at' in text
    assert _modes_text([]) == 'none'
