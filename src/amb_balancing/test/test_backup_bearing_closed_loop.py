"""The backup bearings hold the rotor in closed loop: the three cases of the reliability issue "the rig
never lies" (amb_plant.simulator / kernels docstrings for the Hertz contact), each within 20 % of the clearance.

A PID with a 20-step command delay, a 20 g unbalance at 250 Hz, a rotor dropped at speed.  Each failed on
the explicit contact this replaced (the rotor left to 1e7 m and beyond, or 0.56 mm into the 0.25 mm
clearance); here each stays bounded.
"""
import collections
import math

import numpy as np
import pytest

from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
from amb_common.profiles import load_profile
from amb_controller.core import ControllerCore
from amb_plant.simulator import PlantSimulator

TWO_PI = 2.0 * math.pi


@pytest.fixture(scope='module')
def thesis():
    return load_profile('thesis_compressor')


def bearing_xy(plant) -> np.ndarray:
    """(x, y) of the rotor axis at the two bearing planes [m], shape (2, 2)."""
    s = plant.state
    return np.array([[s[0] + s[3] * z, s[1] - s[2] * z] for z in plant.model.z_bearing])


def run_controlled(profile, disturbances, seconds, initial_state='resting', delay_steps=0, stop_at_s=None):
    """The PID of the profile in the loop; commands delayed by ``delay_steps``; zero current after
    ``stop_at_s``.  Returns the plant and (x, y) at the bearing planes per step, shape (n, 2, 2)."""
    plant = PlantSimulator(profile, disturbances, seed=1, initial_state=initial_state)
    core = ControllerCore(profile)
    queue = collections.deque([np.zeros(5)] * delay_steps)
    xy = []
    for k in range(int(round(seconds * profile.control_rate_hz))):
        m = plant.measure()
        queue.append(core.step(m.displacement_m, m.angle_rad, m.speed_hz))
        command = queue.popleft()
        if stop_at_s is not None and k >= stop_at_s * profile.control_rate_hz:
            command = np.zeros(5)
        plant.advance(command)
        xy.append(bearing_xy(plant))
    return plant, np.array(xy)


def default_disturbances(profile, masses=None):
    """The default scenario's unbalance, runout and spin-up (scenarios/default.yaml)."""
    masses = masses or [UnbalanceMass('A', 300e-6, math.radians(30.0), profile.correction_radius_m),
                        UnbalanceMass('B', 250e-6, math.radians(200.0), profile.correction_radius_m)]
    runout = [RunoutHarmonic('A', 1, 2e-6, math.radians(40.0)), RunoutHarmonic('B', 1, 2e-6, math.radians(-60.0))]
    return Disturbances(masses=masses, runout=runout, speed=SpeedSchedule([0.0, 0.3, 1.3], [0.0, 0.0, 250.0]))


def test_a_pid_with_a_20_step_command_delay_hammers_the_retainers_but_stays_bounded(thesis):
    """The delayed PID is unstable: it drives ±6 A in step with the rotor's wall-to-wall bounce (about
    0.2 J per traverse) through lift-off, spin-up and 250 Hz.  On the explicit contact the rotor left
    to 1.8e7 m (1e72 m with friction off).  Bounded now, by the retainers' physics: the Hertz contact of the
    7009 pair (K from its geometry) with the 0.88 restitution stops ~0.7 m/s impacts at 19.5 % of the
    clearance (the linear 3e8 N/m law it replaced: 20.7 %), far inside the air gap, and the guard never trips.
    The hammering is chaotic: rounding-level changes and 0.5-4x the contact sub-steps gave 18.9-19.9 % (the #11
    note).  The deepest impacts come during lift-off and spin-up (by 0.8 s); 1.5 s covers lift-off, the whole
    spin-up and 50 revolutions at 250 Hz (the 2 s this ran before reach no deeper)."""
    plant, xy = run_controlled(thesis, default_disturbances(thesis), 1.5, delay_steps=20)
    radial = np.hypot(xy[..., 0], xy[..., 1])
    c = thesis.backup_clearance_m
    assert np.all(np.isfinite(radial)) and plant.failure is None
    deepest = np.max(plant.max_penetration_m[:2])          # over the contact sub-steps
    assert np.max(radial) - c <= deepest < 0.2 * c
    touchdowns = sum(e.kind == 'touchdown' for e in plant.take_events())
    assert touchdowns > 50          # it really hammers


def test_a_20_g_unbalance_at_250_hz_whirls_on_the_retainer_within_a_fifth_of_the_clearance(thesis):
    """The graph case of the issue in-process: 20 g on plane A (1.2 kN at 250 Hz, three times what the
    magnets can push back) with the default spin-up.  The old contact (1e7 N/m, explicit) let the rotor
    0.56 mm into the 0.25 mm clearance (0.46 mm in the issue's graph run); on the retainer it whirls in
    contact within 20 % (5.5 % measured)."""
    masses = [UnbalanceMass('A', 20e-3, math.radians(30.0), thesis.correction_radius_m),
              UnbalanceMass('B', 250e-6, math.radians(200.0), thesis.correction_radius_m)]
    plant, xy = run_controlled(thesis, default_disturbances(thesis, masses), 1.6)
    radial = np.hypot(xy[..., 0], xy[..., 1])
    c = thesis.backup_clearance_m
    assert np.max(radial) < 1.2 * c and np.max(plant.max_penetration_m[:2]) < 0.2 * c and plant.failure is None
    at_speed = radial[int(1.3 * thesis.control_rate_hz):, 0]
    assert np.mean(at_speed > c) > 0.9             # plane A whirls on its retainer at 250 Hz


@pytest.mark.parametrize('mass_a_kg', [300e-6, 2e-3])
def test_a_rotor_dropped_at_250_hz_lands_and_runs_on_the_retainers(thesis, mass_a_kg):
    """Levitated at 250 Hz, then the controller stops (zero current): the rotor falls and runs on the
    retainers, pulled outward by k_x.  With the default 300 mg it stays down at the bottom; with 2 g its
    unbalance whirls it forward, bouncing round the retainer.  Either way within 20 % of the clearance, touchdowns
    are events, the guard never trips.  On the old contact both drops diverged (1e7 m and 1e22 m)."""
    masses = [UnbalanceMass('A', mass_a_kg, 0.5, thesis.correction_radius_m),
              UnbalanceMass('B', 250e-6, 3.5, thesis.correction_radius_m)]
    dist = Disturbances(masses=masses, speed=SpeedSchedule.constant(250.0))
    plant, xy = run_controlled(thesis, dist, 0.6, initial_state='centred', stop_at_s=0.2)
    radial = np.hypot(xy[..., 0], xy[..., 1])
    rate, c = thesis.control_rate_hz, thesis.backup_clearance_m
    assert np.max(radial[int(0.1 * rate): int(0.2 * rate)]) < 0.5 * c      # levitated before the drop
    assert np.max(plant.max_penetration_m[:2]) < 0.2 * c and plant.failure is None
    dropped = radial[int(0.3 * rate):]
    events = plant.take_events()
    assert {'A', 'B'} <= {e.channel for e in events if e.kind == 'touchdown' and e.step >= 0.2 * rate}
    angle = np.unwrap(np.arctan2(xy[int(0.3 * rate):, 0, 1], xy[int(0.3 * rate):, 0, 0]))
    if mass_a_kg < 1e-3:
        assert np.min(dropped) > 0.5 * c and abs(angle[-1] - angle[0]) < math.pi
    else:
        # it bounces round the retainer rather than rolling on it: which 7-23 % of each 40 ms it spends in
        # contact is chaotic (it moved with the CPU's BLAS summation order), but with no current it cannot stay
        # off the retainer for long (it falls the clearance in about 7 ms), so every plane touches in every 50 ms
        window = int(0.05 * rate)
        touched = [np.any(dropped[k:k + window] > c, axis=0) for k in range(0, len(dropped) - window + 1, window)]
        assert np.all(touched), touched
        assert (angle[-1] - angle[0]) / TWO_PI > 5.0       # forward whirl, with the rotation
