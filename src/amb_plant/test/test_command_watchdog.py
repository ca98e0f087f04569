"""The real-time trip, ROS-free: the watchdog's count (amb_plant.command_watchdog) and the tripped plant
(PlantSimulator.trip) against the closed form of a rotor falling onto its backup bearing with zero current."""
import math

import numpy as np
import pytest

from amb_common.profiles import ProfileError, load_profile
from amb_plant.command_watchdog import CommandWatchdog
from amb_plant.simulator import PlantSimulator


@pytest.mark.parametrize('limit', [1, 3, 50])
def test_a_silent_controller_trips_after_exactly_the_declared_periods(limit):
    dog = CommandWatchdog(limit)
    last = 40                                        # the controller answers steps 0 … 40, then stops
    trips = [k for k in range(200) if dog.period(k, arrived=k <= last)]
    assert trips == [last + limit + 1] and dog.trip_step == last + limit + 1
    assert dog.held_periods == limit                 # steps last+1 … last+limit held the last command


def test_any_arrival_restarts_the_count_and_the_trip_is_latched():
    dog = CommandWatchdog(3)
    pattern = [True, False, False, False, True, False, False, False, True]    # 3 silent, never 4
    assert not any(dog.period(k, arrived) for k, arrived in enumerate(pattern))
    assert not dog.tripped and dog.held_periods == 6
    assert [dog.period(k, False) for k in range(9, 13)] == [False, False, False, True]
    assert dog.trip_step == 12
    assert not dog.period(13, True) and dog.tripped and dog.trip_step == 12    # a late answer re-arms nothing


@pytest.mark.parametrize('limit', [0, -1, 2.5, True, '3'])
def test_a_trip_limit_below_one_period_is_refused_naming_it(limit):
    with pytest.raises(ProfileError) as error:
        CommandWatchdog(limit)
    assert error.value.parameter == 'trip_after_periods'


def test_a_tripped_plant_has_zero_current_and_lands_when_the_closed_form_says():
    """Held by the current that carries the weight (i₀ = m·g / 2·k_i at ya, yb), then tripped: the coil currents
    are zero from the trip on, and the rotor falls under gravity and the (bias's) negative stiffness,
    m·ÿ = 2·k_x·y − m·g at both (symmetric) bearings, so y(t) = (y₀ − g/ω²)·cosh ωt + (ẏ₀/ω)·sinh ωt + g/ω²,
    ω² = 2·k_x/m, and touches down when y = −c."""
    p = load_profile('thesis_compressor')
    assert p.bearing_a_m == p.bearing_b_m and p.gravity_direction == (0.0, -1.0, 0.0)   # what the closed form needs
    plant = PlantSimulator(p, initial_state='centred')
    i0 = p.mass_kg * p.gravity_m_s2 / (2.0 * p.current_stiffness_n_per_a)
    for _ in range(30):
        plant.advance(np.array([0.0, 0.0, i0, i0, 0.0]))
    assert abs(plant.state[1]) < 0.1 * p.backup_clearance_m and np.all(plant.state[10:12] > 0.5 * i0)
    assert np.all(plant.state[[0, 2, 3]] == 0.0)     # no x, no tilt: the fall is the translation's alone
    plant.take_events()
    trip_step = plant.step_index
    y0, vy0 = plant.state[1], plant.state[5]
    plant.trip('test')
    omega = math.sqrt(2.0 * p.position_stiffness_n_per_m / p.mass_kg)
    sag = p.gravity_m_s2 / omega ** 2

    def y(t):
        return (y0 - sag) * math.cosh(omega * t) + vy0 / omega * math.sinh(omega * t) + sag

    t_land = next(k for k in range(1, 10 ** 5) if y(k * p.control_period_s) <= -p.backup_clearance_m)
    events = []
    for _ in range(t_land + 20):
        meas = plant.measure()
        assert np.all(meas.true_currents_a == 0.0) and np.all(meas.currents_a == 0.0)
        plant.advance(np.zeros(5))
        events += plant.take_events()
    assert events[0].kind == 'trip' and events[0].step == trip_step
    touchdown = next(e for e in events if e.kind == 'touchdown')
    # contact starts inside step trip_step + t_land − 1 (y crosses −c between its start and its end)
    assert touchdown.step - trip_step == t_land - 1
