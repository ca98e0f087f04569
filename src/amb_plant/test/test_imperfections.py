"""Each imperfection model against its closed form (amb_plant.imperfections docstring)."""
import math

import numpy as np
import pytest
import scipy.signal

from amb_common.profiles import ProfileError, load_profile, profile_to_parameters
from amb_plant.imperfections import (BearingForce, NoiseGenerator, SensorFilter, SensorNoise, equivalent_command,
                                     imperfections_from_parameters)
from amb_plant.kernels import amplifier_step

FS = 12500.0


@pytest.fixture(scope='module')
def thesis():
    return load_profile('thesis_compressor')


def welch(x, fs=FS, nperseg=4096):
    return scipy.signal.welch(x, fs=fs, nperseg=nperseg, axis=0)


def test_white_noise_rms_and_flat_psd():
    rms = np.array([0.5e-6, 1e-6, 2e-6, 0.1e-6, 0.0])
    gen = NoiseGenerator(SensorNoise(rms, np.zeros(5), (1.0, FS / 2), FS), np.random.default_rng(3),
                         np.random.default_rng(4))
    x = np.vstack([gen.block(4096) for _ in range(40)])
    np.testing.assert_allclose(x.std(axis=0)[:4], rms[:4], rtol=0.01)
    assert np.all(x[:, 4] == 0.0)
    f, p = welch(x)
    band = (f > 10) & (f < 6000)
    # one-sided PSD of white noise: 2σ²/f_s, flat (each bin within the χ² scatter of ~40 averages)
    np.testing.assert_allclose(p[band, :4].mean(axis=0), 2 * rms[:4] ** 2 / FS, rtol=0.02)
    assert np.all(np.abs(p[band, 1] / (2 * rms[1] ** 2 / FS) - 1.0) < 0.6)


def test_ideal_white_stream_is_the_old_one():
    """Scalar sensor_noise_m draws exactly what the ideal plant always drew (existing runs unchanged)."""
    gen = NoiseGenerator(SensorNoise(np.full(5, 1e-6), np.zeros(5), (1.0, FS / 2), FS), np.random.default_rng(7),
                         np.random.default_rng(8))
    np.testing.assert_array_equal(gen.block(4096), np.random.default_rng(7).standard_normal((4096, 5)) * 1e-6)


def test_pink_noise_psd_is_one_over_f_and_the_rms_is_exact():
    band = (20.0, 5000.0)
    noise = SensorNoise(np.zeros(5), np.full(5, 1e-6), band, FS)
    f = np.geomspace(band[0] * 3, band[1] / 3, 50)
    exact = noise.pink_psd(f)
    # the generator's exact PSD is 1/f within ±1 dB inside the band
    ratio_db = 10 * np.log10(exact * f)
    assert np.ptp(ratio_db) < 2.0
    # unit total variance (integral of the exact PSD to Nyquist; Parseval)
    grid = np.linspace(0.0, FS / 2, 400001)
    assert abs(np.trapezoid(noise.pink_psd(grid), grid) - 1.0) < 1e-3
    gen = NoiseGenerator(noise, np.random.default_rng(1), np.random.default_rng(2))
    x = np.vstack([gen.block(4096) for _ in range(60)])
    np.testing.assert_allclose(np.sqrt(np.mean(x ** 2)), 1e-6, rtol=0.03)
    fw, pw = welch(x)
    sel = (fw > 100) & (fw < 1500)
    measured = pw[sel].mean(axis=1)
    np.testing.assert_allclose(measured, 1e-12 * noise.pink_psd(fw[sel]), rtol=0.25)
    slope = np.polyfit(np.log(fw[sel]), np.log(measured), 1)[0]
    assert -1.15 < slope < -0.85


@pytest.mark.parametrize('order,corner', [(1, 3000.0), (2, 4000.0), (4, 2500.0)])
def test_sensor_filter_response(order, corner):
    filt = SensorFilter(order, corner, FS)
    ad, bd, cd, dd = filt.state_space()
    for f in (200.0, 1000.0, corner, 5000.0):
        n = 6000
        t = np.arange(n) / FS
        u = np.cos(2 * math.pi * f * t)
        x = np.zeros(ad.shape[0])
        y = np.empty(n)
        for k in range(n):
            y[k] = cd @ x + dd * u[k]
            x = ad @ x + bd * u[k]
        tail = slice(n // 2, n)
        phasor = 2 * np.mean(y[tail] * np.exp(-2j * math.pi * f * t[tail]))
        # the leakage of a non-integer number of periods is ~1/N
        assert abs(abs(phasor) - filt.magnitude(f)) < 2e-3
    assert abs(filt.magnitude(corner) - 1 / math.sqrt(2)) < 1e-12
    # well below Nyquist the bilinear design is the analogue Butterworth
    assert abs(filt.magnitude(100.0) - 1 / math.sqrt(1 + (100.0 / corner) ** (2 * order))) < 1e-3


def test_amplifier_slews_at_the_voltage_limit():
    """A large step: the current follows V/R·(1 − e^{−Rt/L}) (slew V/L at zero current), then settles."""
    L, R, V, fa = 5e-3, 1.0, 60.0, 2000.0
    wa = 2 * math.pi * fa
    T = 1 / FS
    i, out = 0.0, []
    for _ in range(12):
        i = amplifier_step(i, 5.0, T, wa, L, R, V)
        out.append(i)
    t = T * np.arange(1, 13)
    saturated = np.array(out) < 3.0
    np.testing.assert_allclose(np.array(out)[saturated], V / R * (1 - np.exp(-R * t[saturated] / L)), rtol=1e-12)
    assert (out[0] - 0.0) / T <= V / L * (1 + 1e-12)
    assert abs(out[-1] - 5.0) < 1e-3
    # a small step never saturates: exactly the linear first-order amplifier of the design model
    small = amplifier_step(0.1, 0.12, T, wa, L, R, V)
    assert small == pytest.approx(0.12 + (0.1 - 0.12) * math.exp(-wa * T), rel=1e-15)
    # the equivalent command reproduces the end-of-step current through the linear amplifier
    c = equivalent_command(0.0, out[0], T, wa)
    assert c + (0.0 - c) * math.exp(-wa * T) == pytest.approx(out[0], rel=1e-12)


def test_nonlinear_force_matches_kx_ki_at_the_centre_and_is_exact_off_centre(thesis):
    p = thesis
    g0 = p.air_gap_m
    bf = BearingForce.matched(g0, p.position_stiffness_n_per_m, p.current_stiffness_n_per_a)
    h = 1e-20
    # complex-step derivatives (no cancellation): exact to rounding
    kx = bf.force(1j * h, 0.0).imag / h
    ki = bf.force(0.0, 1j * h).imag / h
    assert abs(kx / p.position_stiffness_n_per_m - 1) < 1e-9
    assert abs(ki / p.current_stiffness_n_per_a - 1) < 1e-9
    assert bf.force(0.0, 0.0) == 0.0
    # off centre: the force is the virtual-work derivative of the co-energy of the two magnets,
    # W' = k·[(i0+i)²/(g0−x) + (i0−i)²/(g0+x)]
    k, i0 = bf.force_constant, bf.bias_current_a
    for x, i in ((0.3 * g0, 1.0), (-0.4 * g0, -2.0), (0.1 * g0, 0.0)):
        def coenergy(xx, i=i):
            return k * ((i0 + i) ** 2 / (g0 - xx) + (i0 - i) ** 2 / (g0 + xx))
        assert bf.force(x, i) == pytest.approx(coenergy(x + 1j * h).imag / h, rel=1e-13)
    # and it departs from the linear model there (what the imperfection is for)
    x = 0.3 * g0
    assert abs(bf.force(x, 1.0) - (kx * x + ki * 1.0)) > 0.05 * abs(bf.force(x, 1.0))


def params(profile, **imp):
    flat = profile_to_parameters(profile)
    flat.update({f'imperfections.{k}': v for k, v in imp.items()})
    return flat


def test_default_is_the_ideal_rig(thesis):
    imp = imperfections_from_parameters(params(thesis), thesis)
    assert imp.sensor_filter is None and imp.amplifier is None and imp.radial_force is None
    assert not imp.speed.active and not imp.forces.active and not imp.noise.has_pink
    np.testing.assert_array_equal(imp.noise.white_rms_m, np.full(5, thesis.sensor_noise_m))


@pytest.mark.parametrize('key,value,message', [
    ('sensor.noise_rms_m', [1e-6, -1e-6, 0, 0, 0], 'sensor.noise_rms_m'),
    ('sensor.noise_rms_m', [1e-6, 1e-6], 'list of 5'),
    ('sensor.lowpass_order', 2, 'sensor.lowpass_corner_hz'),
    ('bearing_force.nonlinear', 'yes', 'bearing_force.nonlinear.*true or false'),
    ('speed.ripple_fraction', 0.01, 'speed.ripple_hz'),
    ('forces.frequencies_hz', [100.0], 'forces.amplitudes_n'),
    ('amplifier.inductance_h', 5e-3, 'amplifier.supply_voltage_v'),
    ('no_such_thing', 1.0, 'unknown imperfection'),
])
def test_bad_imperfections_are_refused_by_name(thesis, key, value, message):
    with pytest.raises(ProfileError, match=message):
        imperfections_from_parameters(params(thesis, **{key: value}), thesis)


def test_supply_too_low_for_the_current_limit_is_refused(thesis):
    with pytest.raises(ProfileError, match='amplifier.supply_voltage_v'):
        imperfections_from_parameters(params(thesis, **{'amplifier.inductance_h': 5e-3,
                                                        'amplifier.supply_voltage_v': 3.0}), thesis)


def test_pink_sum_has_the_roundings_of_lfilter_across_blocks():
    """The compiled 1/f generator (imperfections.pink_sum) gives scipy.signal.lfilter's numbers bit for bit,
    carrying each section's state from block to block."""
    import scipy.signal
    from amb_plant.imperfections import pink_sum
    rng = np.random.default_rng(1)
    poles = np.exp(-2 * np.pi * np.geomspace(1.0, 2000.0, 11) / 12500.0)
    gains = np.sqrt((1.0 - poles ** 2) / 11)
    state_ref = rng.standard_normal((11, 5))
    state = state_ref.copy()
    for _ in range(3):
        drive = rng.standard_normal((11, 500, 5))
        expected = np.zeros((500, 5))
        for k, (a, b) in enumerate(zip(poles, gains)):
            y, _ = scipy.signal.lfilter([b], [1.0, -a], drive[k], axis=0, zi=(a * state_ref[k])[None, :])
            state_ref[k] = y[-1]
            expected += y
        assert np.array_equal(pink_sum(poles, gains, drive, state), expected)
        assert np.array_equal(state, state_ref)


def test_noise_blocks_are_numpys_draws_bit_for_bit():
    """imperfections.noise_block (numba's Generator) gives the numbers of the NumPy formula it replaced, white
    ``rng.standard_normal((rows, 5))·rms`` plus 1/f ``pink_sum(…, pink_rng.standard_normal((sections, rows, 5)), …)
    ·rms``, block after block (the 1/f state carried), and leaves both generators where NumPy leaves them."""
    from amb_plant.imperfections import pink_sum
    noise = SensorNoise(np.array([1e-6, 2e-6, 3e-6, 4e-6, 5e-6]), np.array([1e-7, 0.0, 2e-7, 3e-7, 4e-7]),
                        (1.0, FS / 2), FS)
    gen = NoiseGenerator(noise, np.random.default_rng(11), np.random.default_rng([11, 1]))
    rng, pink_rng = np.random.default_rng(11), np.random.default_rng([11, 1])
    poles, gains = noise.pink_sections()
    state = (pink_rng.standard_normal((poles.size, 5)) * (gains / np.sqrt(1.0 - poles ** 2))[:, None])
    for rows in (4096, 1, 20000):          # 420k normals: the ziggurat's rare paths (wedges, tail) included
        expected = rng.standard_normal((rows, 5)) * noise.white_rms_m
        expected = expected + pink_sum(poles, gains, pink_rng.standard_normal((poles.size, rows, 5)),
                                       state) * noise.pink_rms_m
        assert np.array_equal(gen.block(rows), expected)
        assert gen.rng.bit_generator.state == rng.bit_generator.state
        assert gen.pink_rng.bit_generator.state == pink_rng.bit_generator.state
    white_only = NoiseGenerator(SensorNoise(np.full(5, 1e-6), np.zeros(5), (1.0, FS / 2), FS),
                                np.random.default_rng(4), np.random.default_rng(5))
    assert np.array_equal(white_only.block(300), np.random.default_rng(4).standard_normal((300, 5)) * 1e-6)
