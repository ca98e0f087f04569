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
