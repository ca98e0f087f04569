"""The amplifier's command latency against closed forms (amb_plant.imperfections docstring).

Every test runs the PlantSimulator itself (or the one function the linear loop model shares) and compares the coil
current with what the first-order / voltage-limited current loop gives analytically or by a fine ODE integration.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amb_common.profiles import ProfileError, load_profile
from amb_plant.imperfections import command_delay_weights, imperfections_from_parameters, split_delay
from amb_plant.simulator import PlantSimulator

TWO_PI = 2 * math.pi


@pytest.fixture(scope='module')
def still():
    """Thesis compressor with an ADC too fine to matter, no gravity, and a magnet too weak to move the rotor (the
    coil current is what these tests watch)."""
    return load_profile('thesis_compressor').replace(displacement_counts_per_m=1e12, current_counts_per_a=1e8,
                                                     adc_bits=32, gravity_m_s2=0.0, current_stiffness_n_per_a=1e-3,
                                                     position_stiffness_n_per_m=1e-3)


def imp(**values):
    return {f'imperfections.{k}': v for k, v in values.items()}


def coil_currents(plant, commands):
    """True coil currents at t_0 … t_n for the command rows (one per step)."""
    out = []
    for row in commands:
        out.append(plant.measure().true_currents_a)
        plant.advance(row)
    out.append(plant.measure().true_currents_a)
    return np.array(out)


def held_commands(rng, n, low=-5.0, high=5.0, hold=(1, 6)):
    """Random commands held for a few steps each, per channel (5)."""
    rows = np.zeros((n, 5))
    for ch in range(5):
        k = 0
        while k < n:
            span = int(rng.integers(*hold))
            rows[k:k + span, ch] = rng.uniform(low, high)
            k += span
    return rows


# --------------------------------------------------------------------------------------------- command latency
@pytest.mark.parametrize('ratio', [0.3, 1.0, 1.7, 2.25, 3.0 - 1e-6, 5.0])
def test_command_delay_weights_are_the_two_part_step_of_the_first_order_loop(ratio):
    """c_old for f·T then c_new for (1 − f)·T through di/dt = ω_a(c − i) ends where the constant
    α·c_old + (1 − α)·c_new does, α = e^{−ω_a(1−f)T}(1 − e^{−ω_a f T})/(1 − e^{−ω_a T})."""
    period, bandwidth = 1 / 12500, 2000.0
    d, alpha = command_delay_weights(ratio * period, period, bandwidth)
    d_split, f = split_delay(ratio * period, period)
    assert d == d_split == math.floor(ratio + 1e-9) and f == pytest.approx(ratio - d, abs=1e-9)
    w = TWO_PI * bandwidth
    i0, c_old, c_new = 0.37, 1.2, -0.4
    i_mid = c_old + (i0 - c_old) * math.exp(-w * f * period)
    i_end = c_new + (i_mid - c_new) * math.exp(-w * (1 - f) * period)
    c_eff = alpha * c_old + (1 - alpha) * c_new
    assert c_eff + (i0 - c_eff) * math.exp(-w * period) == pytest.approx(i_end, rel=1e-13)
    assert 0.0 <= alpha < 1.0
    if f == 0.0:
        assert alpha == 0.0        # a whole number of periods: the command of step k − d, unmixed
    # continuous across a whole period: f → 1 weighs the older command fully (it is then c_{k−(d+1)})
    assert command_delay_weights((d + 1 - 1e-6) * period, period, bandwidth)[1] == pytest.approx(1.0, abs=1e-5)


def test_a_step_reaches_the_coil_exactly_tau_later(still):
    """Without a voltage limit the coil current's step response is 1 − e^{−ω_a(t − τ)} for t ≥ τ, 0 before, at
    every sample instant; τ = 2.3 T on xa, 0.5 T on ya, none elsewhere."""
    period = still.control_period_s
    delays = [2.3 * period, 0.0, 0.5 * period, 0.0, 0.0]
    plant = PlantSimulator(still, initial_state='centred',
                           plant_parameters=imp(**{'amplifier.command_delay_s': delays}))
    currents = coil_currents(plant, np.ones((40, 5)))
    t = period * np.arange(41)
    w = TWO_PI * still.amplifier_bandwidth_hz
    for ch, tau in enumerate(delays):
        expected = np.where(t >= tau, -np.expm1(-w * np.maximum(t - tau, 0.0)), 0.0)
        np.testing.assert_allclose(currents[:, ch], expected, rtol=0, atol=1e-13)
    # and without the key the same run is the undelayed loop everywhere
    plain = coil_currents(PlantSimulator(still, initial_state='centred'), np.ones((40, 5)))
    np.testing.assert_allclose(plain[:, 0], -np.expm1(-w * t), rtol=0, atol=1e-13)
    assert not np.allclose(plain[:, 0], currents[:, 0])


def test_the_effective_command_mixes_the_two_delayed_commands(still):
    """Random commands, five delays (none, half, one, 1.25 and 3.6 periods): i_{k+1} = c_eff + (i_k − c_eff)e^{−ω_aT}
    with c_eff = α·c_{k−d−1} + (1 − α)·c_{k−d} (commands before the run are 0)."""
    period = still.control_period_s
    ratios = [0.0, 0.5, 1.0, 1.25, 3.6]
    plant = PlantSimulator(still, initial_state='centred',
                           plant_parameters=imp(**{'amplifier.command_delay_s': [r * period for r in ratios]}))
    commands = held_commands(np.random.default_rng(3), 200, -1.0, 1.0)
    currents = coil_currents(plant, commands)
    decay = math.exp(-TWO_PI * still.amplifier_bandwidth_hz * period)
    padded = np.vstack([np.zeros((6, 5)), commands])        # padded[k + 6] = c_k
    k = np.arange(200)
    for ch, ratio in enumerate(ratios):
        d, alpha = command_delay_weights(ratio * period, period, still.amplifier_bandwidth_hz)
        c_eff = alpha * padded[k + 6 - d - 1, ch] + (1 - alpha) * padded[k + 6 - d, ch]
        np.testing.assert_allclose(currents[1:, ch], c_eff + (currents[:-1, ch] - c_eff) * decay, rtol=0, atol=1e-13)


def voltage_limited_reference(commands, tau, period, omega_a, inductance, resistance, supply):
    """The coil current at t_0 … t_n of L·di/dt = sat(L·ω_a·(c(t) − i) + R·i) − R·i, c(t) = c_k from t_k + τ on,
    by a fine adaptive integration between the instants the command changes."""
    n = len(commands)
    edges = [0.0] + [k * period + tau for k in range(n)] + [n * period]
    values = [0.0] + list(commands) + [commands[-1]]

    def rate(_t, i, c):
        demand = inductance * omega_a * (c - i[0]) + resistance * i[0]
        return [(min(max(demand, -supply), supply) - resistance * i[0]) / inductance]

    samples = period * np.arange(n + 1)
    out = np.zeros(n + 1)
    i = 0.0
    for start, stop, c in zip(edges[:-1], edges[1:], values[:-1]):
        if stop <= start:
            continue
        sol = solve_ivp(rate, (start, stop), [i], args=(c,), rtol=1e-12, atol=1e-14, max_step=period / 20,
                        dense_output=True)
        inside = (samples > start) & (samples <= stop)
        if inside.any():
            out[inside] = sol.sol(samples[inside])[0]
        i = sol.y[0, -1]
    return out


def test_voltage_limited_delayed_loop_is_integrated_exactly_in_two_parts(still):
    """With L and V_s the delayed command drives the voltage-limited loop piecewise: the plant's coil current at the
    samples is a fine ODE integration of the delayed loop, saturated or not (random steps of up to ±5 A)."""
    period = still.control_period_s
    inductance, supply = 9.4e-3, 50.0
    ratios = [0.4, 1.0, 1.7, 2.5, 0.0]
    params = imp(**{'amplifier.inductance_h': inductance, 'amplifier.supply_voltage_v': supply,
                    'amplifier.command_delay_s': [r * period for r in ratios]})
    plant = PlantSimulator(still, initial_state='centred', plant_parameters=params)
    commands = held_commands(np.random.default_rng(11), 60)
    currents = coil_currents(plant, commands)
    omega_a = TWO_PI * still.amplifier_bandwidth_hz
    saturated = 0
    for ch, ratio in enumerate(ratios):
        ref = voltage_limited_reference(commands[:, ch], ratio * period, period, omega_a, inductance,
                                        still.coil_resistance_ohm, supply)
        np.testing.assert_allclose(currents[:, ch], ref, rtol=0, atol=2e-9)
        saturated += int(np.sum(np.abs(np.diff(ref)) > 0.9 * supply / inductance * period))
    assert saturated > 20      # the limit really acted


def test_a_whole_period_delay_is_the_undelayed_run_shifted(still):
    """τ = 3T with the voltage limit: the delayed plant's state at step k + 3 is the undelayed one's at step k, bit
    for bit (the rotor starts at rest, centred, with no force)."""
    period = still.control_period_s
    base = imp(**{'amplifier.inductance_h': 9.4e-3, 'amplifier.supply_voltage_v': 50.0})
    commands = held_commands(np.random.default_rng(5), 50)
    plain = coil_currents(PlantSimulator(still, initial_state='centred', plant_parameters=base), commands)
    late = coil_currents(PlantSimulator(still, initial_state='centred',
                                        plant_parameters={**base, **imp(**{'amplifier.command_delay_s': 3 * period})}),
                         commands)
    assert np.array_equal(late[:3], np.zeros((3, 5)))
    assert np.array_equal(late[3:], plain[:-3])


@pytest.mark.parametrize('value, message', [
    (-1e-5, '>= 0'), ('abc', 'number'), (True, 'number'), ([1e-4, 1e-4, 1e-4], 'list of 5'),
    ([1e-4, 1e-4, 1e-4, 1e-4, math.nan], 'finite'), (5.0, 'at most'),
])
def test_bad_command_delays_are_refused_by_name(value, message):
    profile = load_profile('thesis_compressor')
    with pytest.raises(ProfileError, match=message) as err:
        imperfections_from_parameters(imp(**{'amplifier.command_delay_s': value}), profile)
    assert 'imperfections.amplifier.command_delay_s' in str(err.value)


def test_no_delay_is_the_default(still):
    imp_set = imperfections_from_parameters({}, still)
    assert imp_set.amplifier is None
    one = imperfections_from_parameters(imp(**{'amplifier.command_delay_s': 1e-4}), still)
    np.testing.assert_array_equal(one.amplifier.command_delay_s, np.full(5, 1e-4))
    assert one.amplifier.delayed and not one.amplifier.voltage_limited


# ------------------------------------------------------------------------------------------------------ back-EMF
def coil_reference(i0, command, period, omega_a, inductance, resistance, supply, emf):
    """L·di/dt = sat(L·ω_a·(c − i) + R·i) − R·i − e over one period, by a fine adaptive integration."""
    def rate(_t, i):
        demand = inductance * omega_a * (command - i[0]) + resistance * i[0]
        return [(min(max(demand, -supply), supply) - resistance * i[0] - emf) / inductance]
    return solve_ivp(rate, (0.0, period), [i0], method='DOP853', rtol=1e-13, atol=1e-15,
                     max_step=period / 200).y[0, -1]


@pytest.mark.parametrize('resistance', [1.0, 0.0])
def test_coil_step_with_back_emf_is_the_exact_voltage_limited_loop(resistance):
    """kernels.coil_step against the ODE, over currents, commands and EMFs that leave the loop linear, saturate it,
    let it leave saturation, and (an EMF beyond what the bridge can drive) push it into saturation."""
    from amb_plant.kernels import amplifier_step, coil_step
    period, omega_a, inductance, supply = 1 / 12500, TWO_PI * 2000.0, 9.4e-3, 50.0
    rng = np.random.default_rng(2)
    cases = [(0.0, 0.1, 2.0), (0.0, 5.0, 0.0), (0.0, 5.0, 20.0), (0.0, 5.0, -20.0), (1.0, -4.0, 10.0),
             (0.5, 0.5, 45.0), (0.5, 0.5, -60.0), (2.0, 2.0, 80.0), (-3.0, 6.0, -30.0)]
    cases += [tuple(row) for row in np.column_stack([rng.uniform(-5, 5, 40), rng.uniform(-6, 6, 40),
                                                     rng.uniform(-70, 70, 40)])]
    for i0, c, emf in cases:
        got = coil_step(i0, c, period, omega_a, inductance, resistance, supply, emf)
        ref = coil_reference(i0, c, period, omega_a, inductance, resistance, supply, emf)
        assert got == pytest.approx(ref, abs=1e-9), (i0, c, emf)
        if emf == 0.0:
            assert got == amplifier_step(i0, c, period, omega_a, inductance, resistance, supply)


def test_bearing_velocity_is_the_velocity_states_at_the_bearing_planes():
    """ẋ_b = C_b·A·s: the rigid velocities through the bearing transform, ż, and the modes' η̇ (thesis_rig has one
    bending mode); C_b·B = 0, so nothing else enters."""
    plant = PlantSimulator(load_profile('thesis_rig'), initial_state='centred')
    model = plant.model
    state = np.random.default_rng(4).standard_normal(model.n_states)
    expected = model.bearing_output[:, 0:4] @ state[4:8]
    expected[4] += model.bearing_output[4, 12] * state[13]
    for mode in range(model.n_modes):
        for direction in (0, 1):
            eta = model.modal_position(mode, direction)
            expected += model.bearing_output[:, eta] * state[eta + 2]
    assert model.n_modes == 1
    np.testing.assert_allclose(plant._bearing_velocity @ state, expected, rtol=1e-13, atol=1e-15)
    for speed in (0.0, 1500.0):
        assert np.all(model.bearing_output @ model.continuous_matrices(speed)[1] == 0.0)


@pytest.fixture(scope='module')
def floating():
    """The fine-ADC, gravity-free compressor with the thesis magnet's k_i = 67 N/A but no negative stiffness to speak
    of: a rotor that a tonal force shakes freely."""
    return load_profile('thesis_compressor').replace(displacement_counts_per_m=1e12, current_counts_per_a=1e8,
                                                     adc_bits=32, gravity_m_s2=0.0, current_stiffness_n_per_a=67.0,
                                                     position_stiffness_n_per_m=1e-3)


def test_back_emf_current_error_is_the_first_order_closed_form(floating):
    """A 250 Hz force shakes the rotor (tens of µm, ~2 V of EMF); with zero command and the loop unsaturated the coil
    current obeys i_{k+1} = e^{−ω_aT}·i_k − (1 − e^{−ω_aT})·k_i·ẋ_b(t_k)/(L·ω_a) exactly (the EMF held from t_k), and
    its phasor is −(k_i/L)/(jω + ω_a) of ẋ_b's within what holding e over the step costs (the sampled closed form
    −(1 − e^{−ω_aT})·k_i/(L·ω_a)/(e^{jωT} − e^{−ω_aT}): 0.06 % and 4.2° at 250 Hz)."""
    period = floating.control_period_s
    inductance, supply, f = 9.4e-3, 50.0, 250.0
    params = imp(**{'amplifier.inductance_h': inductance, 'amplifier.supply_voltage_v': supply,
                    'amplifier.back_emf': True, 'forces.frequencies_hz': [f], 'forces.amplitudes_n': [100.0],
                    'forces.phases_deg': [90.0], 'forces.channels': ['xa']})
    plant = PlantSimulator(floating, initial_state='centred', plant_parameters=params)
    rotor = plant.model
    n = 500                                                   # 10 periods
    currents, velocity = [], []
    for _ in range(n + 1):
        s = plant.state
        velocity.append(rotor.bearing_output[:4, 0:4] @ s[4:8])
        currents.append(plant.measure().true_currents_a[:4])
        plant.advance(np.zeros(5))
    i, v = np.array(currents), np.array(velocity)
    omega_a = TWO_PI * floating.amplifier_bandwidth_hz
    decay = math.exp(-omega_a * period)
    k_i = floating.current_stiffness_n_per_a
    emf = k_i * v
    assert 1.5 < np.max(np.abs(emf[:, 0])) < 4.0              # the order the issue quotes: ~2 V at 20 µm, 250 Hz
    np.testing.assert_allclose(i[1:], decay * i[:-1] - (1 - decay) * emf[:-1] / (inductance * omega_a),
                               rtol=1e-9, atol=1e-12)
    # the continuous closed form, on the last 8 whole periods (the start-up transient has decayed with ω_a)
    t = period * np.arange(n + 1)
    tail = slice(100, n)
    w = TWO_PI * f
    basis = np.exp(-1j * w * t[tail])
    closed = -(k_i / inductance) / (1j * w + omega_a)
    held = -(1 - decay) * k_i / (inductance * omega_a) / (np.exp(1j * w * period) - decay)   # e held from t_k
    for ch in (0, 1):
        ratio = np.mean(i[tail, ch] * basis) / np.mean(v[tail, ch] * basis)
        assert abs(ratio / held - 1) < 1e-3
    # the hold costs 0.06 % of magnitude and 4.2° (between ωT/2 and ωT) at 250 Hz against the continuous loop
    assert abs(abs(held) / abs(closed) - 1) < 1e-3
    assert w * period / 2 < np.angle(closed / held) < w * period
    # without the key the same shaking leaves the coil current at zero
    quiet = PlantSimulator(floating, initial_state='centred',
                           plant_parameters={k: v for k, v in params.items() if 'back_emf' not in k})
    assert np.all(np.array([m.true_currents_a for m in run_measure(quiet, 50)]) == 0.0)


def run_measure(plant, n):
    out = []
    for _ in range(n):
        out.append(plant.measure())
        plant.advance(np.zeros(5))
    return out


@pytest.mark.parametrize('params, message', [
    ({'amplifier.back_emf': 'yes', 'amplifier.inductance_h': 5e-3, 'amplifier.supply_voltage_v': 50.0}, 'true or'),
    ({'amplifier.back_emf': True}, 'inductance_h'),
])
def test_bad_back_emf_is_refused_by_name(params, message):
    with pytest.raises(ProfileError, match=message) as err:
        imperfections_from_parameters(imp(**params), load_profile('thesis_compressor'))
    assert 'imperfections.amplifier.back_emf' in str(err.value)


# ------------------------------------------------------------------------------------------------ current sensor
THESIS_CHAIN = {'current_sensor.shunt_ohm': 0.031, 'current_sensor.gain': [8.2, 10.0],
                'current_sensor.adc_range_v': 10.0}


def test_the_thesis_chain_gives_its_counts_per_ampere():
    """31 mΩ × 8.2 × 10 × 32767/10 V = 8329.4 counts/A (eq 5.2), 0.12 mA per count: accepted on thesis_rig; a chain
    that gives other counts is refused, naming both."""
    from amb_plant.imperfections import chain_counts_per_a
    profile = load_profile('thesis_rig')
    counts = chain_counts_per_a(0.031, (8.2, 10.0), 10.0, 16)
    assert counts == pytest.approx(8329.4, abs=0.05) and 1e3 / counts == pytest.approx(0.12, abs=0.001)
    sensor = imperfections_from_parameters(imp(**THESIS_CHAIN), profile).current_sensor
    assert sensor.gains == (8.2, 10.0) and sensor.shunt_ohm == 0.031 and not sensor.noisy and sensor.pole == 0.0
    with pytest.raises(ProfileError, match='current_counts_per_a is 8329.4') as err:
        imperfections_from_parameters(imp(**{**THESIS_CHAIN, 'current_sensor.gain': [8.0, 10.0]}), profile)
    assert 'imperfections.current_sensor.shunt_ohm' in str(err.value) and '8126' in str(err.value)


@pytest.mark.parametrize('params, key, message', [
    ({'current_sensor.shunt_ohm': 0.031}, 'current_sensor.gain', 'missing'),
    ({**THESIS_CHAIN, 'current_sensor.shunt_ohm': -0.031}, 'current_sensor.shunt_ohm', '> 0'),
    ({**THESIS_CHAIN, 'current_sensor.gain': ['x', 10.0]}, 'current_sensor.gain', 'number'),
    ({**THESIS_CHAIN, 'current_sensor.gain': []}, 'current_sensor.gain', 'non-empty'),
    ({'current_sensor.noise_rms_a': -1e-3}, 'current_sensor.noise_rms_a', '>= 0'),
    ({'current_sensor.noise_rms_a': [1e-3, 1e-3]}, 'current_sensor.noise_rms_a', 'list of 5'),
    ({'current_sensor.lowpass_corner_hz': 7000.0}, 'current_sensor.lowpass_corner_hz', 'Nyquist'),
])
def test_bad_current_sensors_are_refused_by_name(params, key, message):
    with pytest.raises(ProfileError, match=message) as err:
        imperfections_from_parameters(imp(**params), load_profile('thesis_rig'))
    assert f"'imperfections.{key}'" in str(err.value)


def test_current_noise_has_its_rms_from_its_own_stream(still):
    """A still rotor with zero current: the current readings are the stated white noise (rms per channel, mean 0,
    uncorrelated from step to step), deterministic per seed, and the displacement noise stream is untouched."""
    rms = [2.4e-3, 1e-3, 0.0, 5e-3, 2e-3]
    base = imp(**{'sensor.noise_rms_m': 3e-7})
    plants = [PlantSimulator(still, seed=9, initial_state='centred',
                             plant_parameters={**base, **imp(**{'current_sensor.noise_rms_a': rms})}) for _ in range(2)]
    plain = PlantSimulator(still, seed=9, initial_state='centred', plant_parameters=base)
    runs = [run_measure(p, 20000) for p in (*plants, plain)]
    currents = [np.array([m.currents_a for m in run]) for run in runs]
    assert np.array_equal(currents[0], currents[1])
    assert np.all(currents[2] == 0.0)
    np.testing.assert_allclose(currents[0].std(axis=0)[[0, 1, 3, 4]], np.array(rms)[[0, 1, 3, 4]], rtol=0.02)
    assert np.all(currents[0][:, 2] == 0.0)
    assert np.all(np.abs(currents[0].mean(axis=0)) < 4 * np.array(rms) / math.sqrt(20000) + 1e-12)
    lag1 = np.mean(currents[0][1:, 0] * currents[0][:-1, 0]) / np.var(currents[0][:, 0])
    assert abs(lag1) < 0.03
    displacement = [np.array([m.displacement_m for m in run]) for run in runs]
    assert np.array_equal(displacement[0], displacement[2])     # the white displacement noise: the same draws
    assert np.all(np.array([m.true_currents_a for m in runs[0]]) == 0.0)


def test_current_lowpass_is_the_matched_pole_first_order(still):
    """A 600 Hz sinusoidal coil current through the linear amplifier: the reading's phasor is H(e^{jωT}) of the true
    current's, H = (1 − a)/(1 − a·e^{−jωT}), a = e^{−2π·f_c·T}."""
    from amb_plant.imperfections import CurrentSensor
    period, f, corner = still.control_period_s, 625.0, 1500.0
    plant = PlantSimulator(still, initial_state='centred',
                           plant_parameters=imp(**{'current_sensor.lowpass_corner_hz': corner}))
    n = 2000                                                   # 100 periods of 625 Hz at 12.5 kHz
    commands = np.zeros((n, 5))
    commands[:, 1] = 0.5 * np.sin(TWO_PI * f * period * np.arange(n))
    meas = []
    for row in commands:
        meas.append(plant.measure())
        plant.advance(row)
    read = np.array([m.currents_a[1] for m in meas])[1000:]
    true = np.array([m.true_currents_a[1] for m in meas])[1000:]
    basis = np.exp(-1j * TWO_PI * f * period * np.arange(1000, n))
    got = np.mean(read * basis) / np.mean(true * basis)
    a = math.exp(-TWO_PI * corner * period)
    expected = (1 - a) / (1 - a * np.exp(-1j * TWO_PI * f * period))
    assert abs(got / expected - 1) < 1e-6          # the ADC step of the fixture is 1e-8 A
    sensor = CurrentSensor(np.zeros(5), corner, still.control_rate_hz)
    assert sensor.magnitude(f) == pytest.approx(abs(expected), rel=1e-12)
    assert abs(expected) < 0.95                    # the filter really acts at this frequency


# ---------------------------------------------------------------------------------------------- hysteresis ripple
@pytest.mark.parametrize('e_tot', [0.0, 12.0, -30.0])
def test_ripple_is_the_hysteresis_triangle_at_its_switching_frequency(e_tot):
    """kernels.ripple_step sampled finely: a triangle between ±h/2 rising at (V_s − e)/L, falling at (V_s + e)/L, at
    f_sw = (V_s² − e²)/(2·h·L·V_s); one long step lands where many short ones do (it is advanced exactly)."""
    from amb_plant.kernels import ripple_step
    supply, inductance, band = 50.0, 9.4e-3, 0.15
    rise, fall = (supply - e_tot) / inductance, (supply + e_tot) / inductance
    f_sw = (supply ** 2 - e_tot ** 2) / (2 * band * inductance * supply)
    dt = 1e-8
    n = int(round(2e-3 / dt))                     # 2 ms: 20-35 periods
    ripple = np.array([[0.0], [1.0]])
    values = np.empty(n)
    for k in range(n):
        ripple_step(ripple, 0, band, rise, fall, dt)
        values[k] = ripple[0, 0]
    assert values.max() == pytest.approx(band / 2, abs=rise * dt) and values.min() == pytest.approx(-band / 2,
                                                                                                     abs=fall * dt)
    slopes = np.diff(values) / dt
    rising = np.abs(slopes / rise - 1) < 1e-6
    falling = np.abs(slopes / fall + 1) < 1e-6
    tops = np.flatnonzero((slopes[:-1] > 0) & (slopes[1:] < 0))          # one per period
    measured = (len(tops) - 1) / ((tops[-1] - tops[0]) * dt)
    assert measured == pytest.approx(f_sw, rel=1e-4)
    # every fine step but the ones with a turn in them rises at (V_s − e)/L or falls at (V_s + e)/L
    assert np.sum(~(rising | falling)) <= 2 * (len(tops) + 1)
    whole = slice(tops[0] + 1, tops[-1] + 1)      # whole periods: the time rising over the time falling
    assert np.sum(rising[whole]) / np.sum(falling[whole]) == pytest.approx(fall / rise, rel=1e-3)
    # exact over a long interval: one step of the whole time is the fine stepping's end point
    once = np.array([[0.0], [1.0]])
    ripple_step(once, 0, band, rise, fall, n * dt)
    assert once[0, 0] == pytest.approx(values[-1], abs=1e-9) and once[1, 0] == ripple[1, 0]


def test_the_sampled_ripple_has_the_triangles_rms_and_aliases_into_the_reading(still):
    """Zero command (e_tot = 0), h = 0.15 A on a 50 V, 9.4 mH coil: the current samples are the ripple, rms h/(2√3),
    and their spectrum peaks where f_sw = V_s/(2hL) = 17.7 kHz folds into 0 … f_s/2 (|f_sw − f_s| = 5.2 kHz)."""
    supply, inductance, band = 50.0, 9.4e-3, 0.15
    params = imp(**{'amplifier.inductance_h': inductance, 'amplifier.supply_voltage_v': supply,
                    'amplifier.hysteresis_band_a': band})
    plant = PlantSimulator(still, initial_state='centred', plant_parameters=params)
    n = 2 ** 15
    meas = run_measure(plant, n)
    read = np.array([m.currents_a[0] for m in meas])
    assert np.all(np.array([m.true_currents_a for m in meas]) == 0.0)       # the averaged current: untouched
    assert np.sqrt(np.mean(read ** 2)) == pytest.approx(band / (2 * math.sqrt(3)), rel=0.01)
    assert np.max(np.abs(read)) <= band / 2 + 1e-8
    f_s = still.control_rate_hz
    f_sw = supply / (2 * band * inductance)
    alias = abs(f_sw - round(f_sw / f_s) * f_s)
    spectrum = np.abs(np.fft.rfft(read * np.hanning(n)))
    freqs = np.fft.rfftfreq(n, 1 / f_s)
    assert freqs[np.argmax(spectrum)] == pytest.approx(alias, abs=2 * f_s / n)


def test_the_ripple_is_in_the_reading_only(still):
    """Random commands through the voltage-limited loop with and without the band: every state (rotor, coil
    currents) is bit for bit the same, so no ripple reaches the force; the readings differ by less than h/2."""
    base = imp(**{'amplifier.inductance_h': 9.4e-3, 'amplifier.supply_voltage_v': 50.0})
    commands = held_commands(np.random.default_rng(8), 400, -3.0, 3.0, hold=(5, 40))
    runs = []
    for extra in ({}, imp(**{'amplifier.hysteresis_band_a': 0.2})):
        plant = PlantSimulator(still, initial_state='centred', plant_parameters={**base, **extra})
        states, readings = [], []
        for row in commands:
            readings.append(plant.measure().currents_a)
            states.append(plant.state.copy())
            plant.advance(row)
        runs.append((np.array(states), np.array(readings)))
    assert np.array_equal(runs[0][0], runs[1][0])
    difference = runs[1][1] - runs[0][1]
    assert np.max(np.abs(difference)) <= 0.1 + 1e-7 and np.std(difference) > 0.03


@pytest.mark.parametrize('params, message', [
    ({'amplifier.hysteresis_band_a': 0.1}, 'inductance_h'),
    ({'amplifier.hysteresis_band_a': -0.1, 'amplifier.inductance_h': 5e-3, 'amplifier.supply_voltage_v': 50.0},
     '>= 0'),
    ({'amplifier.hysteresis_band_a': 4.0, 'amplifier.inductance_h': 5e-3, 'amplifier.supply_voltage_v': 50.0},
     'implausibly'),
])
def test_bad_hysteresis_bands_are_refused_by_name(params, message):
    with pytest.raises(ProfileError, match=message) as err:
        imperfections_from_parameters(imp(**params), load_profile('thesis_compressor'))
    assert "'imperfections.amplifier.hysteresis_band_a'" in str(err.value)
