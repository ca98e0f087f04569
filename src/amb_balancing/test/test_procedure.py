"""The rig Protocol: the in-process and bag rigs implement it, and the procedures use nothing else of a rig."""
import math

import numpy as np
import pytest

from amb_balancing import balancing as bal
from amb_balancing import procedure
from amb_balancing.closed_loop import run_closed_loop
from amb_balancing.rigs import BagRig, InProcessRig
from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
from amb_common.profiles import load_profile
from amb_controller.core import ControllerCore
from amb_plant.simulator import PlantSimulator

PROFILE = load_profile('thesis_compressor')
R = PROFILE.correction_radius_m
MASSES = [UnbalanceMass('A', 596e-6, math.radians(-140), R), UnbalanceMass('B', 559e-6, math.radians(-125), R)]


class RecordingRig:
    """A rig that is no InProcessRig: it forwards the Protocol's members only, and logs each call."""

    def __init__(self, inner):
        self.inner = inner
        self.calls = []

    @property
    def touched_down(self):
        return self.inner.touched_down

    @property
    def captures(self):
        return self.inner.captures

    def capture(self, speed_hz, control='pid', revolutions=20, label='', min_revolutions=None, settle_s=None):
        self.calls.append(('capture', speed_hz, control, revolutions))
        return self.inner.capture(speed_hz, control, revolutions, label, min_revolutions, settle_s)

    def attach(self, plane, mass_kg, angle_rad, radius_m=0.0):
        self.calls.append(('attach', plane, mass_kg, angle_rad))
        self.inner.attach(plane, mass_kg, angle_rad, radius_m)


class NoAttach:
    touched_down = False
    captures: list = []

    def capture(self, speed_hz, control='pid', revolutions=20, label='', min_revolutions=None, settle_s=None):
        raise AssertionError('not called')


def _bag_rig_of_one_capture(speed_hz=250.0, settle_s=0.3, revolutions=20, seed=0):
    """What InProcessRig.capture('zorc') runs, recorded and handed to a BagRig as a recording's samples."""
    dist = Disturbances(masses=list(MASSES), runout=[], speed=SpeedSchedule.constant(speed_hz))
    plant = PlantSimulator(PROFILE, dist, seed=seed, initial_state='centred')
    core = ControllerCore(PROFILE)
    core.error_plugins.extend(bal.zero_current_plugins(PROFILE, 'zorc', speed_hz))
    n_settle = int(round(settle_s * PROFILE.control_rate_hz))
    n_capture = int(math.ceil((revolutions + 0.02) / speed_hz * PROFILE.control_rate_hz)) + 2
    rec = run_closed_loop(plant, core, n_settle + n_capture)
    s = slice(n_settle, None)
    return BagRig(rec.step[s], rec.unwrapped_angle_rad[s], rec.speed_hz[s], rec.displacement_m[s],
                  rec.currents_a[s], [], PROFILE.control_rate_hz)


def test_the_rigs_satisfy_the_protocol():
    in_process = InProcessRig(PROFILE, MASSES)
    bag = BagRig([], [], [], np.zeros((0, 5)), np.zeros((0, 5)), [], PROFILE.control_rate_hz)
    for rig in (in_process, bag, RecordingRig(in_process)):
        assert isinstance(rig, procedure.BalancingRig), type(rig).__name__
    assert isinstance(bag, procedure.SessionRig)          # a running rig: ready() and finish()
    assert not isinstance(in_process, procedure.SessionRig)
    assert not isinstance(NoAttach(), procedure.BalancingRig)


def test_the_procedure_runs_through_any_rig_and_only_through_the_protocol():
    direct = procedure.balance_without_trial_weights(InProcessRig(PROFILE, MASSES), PROFILE, 250.0, 'zorc',
                                                     'slow_roll')
    rig = RecordingRig(InProcessRig(PROFILE, MASSES))
    res = procedure.balance_without_trial_weights(rig, PROFILE, 250.0, 'zorc', 'slow_roll')
    assert [c[:3] for c in rig.calls] == [('capture', 250.0, 'zorc'), ('capture', 30.0, 'pid')]
    np.testing.assert_array_equal(res.identified.plane_kgm, direct.identified.plane_kgm)
    assert [c['label'] for c in rig.captures] == ['zorc zero-current @ 250 Hz', 'slow roll @ 30 Hz']
    procedure.attach_correction(rig, res)
    assert [c[:2] for c in rig.calls[2:]] == [('attach', 'A'), ('attach', 'B')]
    # the correction attached, the residual unbalance is small
    u = bal.Unbalance.from_masses(rig.inner.masses)
    assert max(abs(u.plane_kgm)) < 0.05 * max(abs(bal.Unbalance.from_masses(MASSES).plane_kgm))


def test_a_bag_of_the_same_samples_identifies_the_same_unbalance():
    """BagRig and InProcessRig: one identification from the same samples (the bag path is no other code)."""
    in_process = procedure.balance_without_trial_weights(InProcessRig(PROFILE, MASSES), PROFILE, 250.0, 'zorc',
                                                         'none')
    bag = _bag_rig_of_one_capture()
    assert bag.ready() == pytest.approx(250.0)
    from_bag = procedure.balance_without_trial_weights(bag, PROFILE, bag.ready(), 'zorc', 'none')
    np.testing.assert_allclose(from_bag.identified.plane_kgm, in_process.identified.plane_kgm, rtol=1e-9)
    assert from_bag.capture.revolutions == in_process.capture.revolutions == 20
    with pytest.raises(bal.BalancingRefused) as exc:
        procedure.attach_correction(bag, from_bag)
    assert exc.value.code == 'bag'


def test_a_touchdown_refuses_through_the_protocol():
    """A touchdown seen by the rig refuses the identification, whatever the rig."""
    heavy = RecordingRig(InProcessRig(PROFILE, [UnbalanceMass('A', 0.05, 0.0, R)],
                                      [RunoutHarmonic('A', 1, 0.5e-6, 0.0)]))
    with pytest.raises(bal.BalancingRefused) as exc:
        procedure.balance_without_trial_weights(heavy, PROFILE, 250.0, 'zorc', 'none')
    assert heavy.touched_down and exc.value.code == 'touchdown', exc.value.reason


def test_a_capture_on_a_rotor_whose_speed_wanders_still_gets_its_whole_revolutions():
    """A drive whose speed wanders below the commanded one (0.5 % rms, 0.2 s correlation) turns fewer revolutions
    than the commanded speed gives in the capture's steps: seeds 4 and 5 came out 499 of 500 and were refused
    (a thesis_rig campaign lost 22 of 120 cases so, at 0.02 % rms over ~1000-revolution captures).  The rig runs
    on until the revolutions are there; a capture that had them is unchanged (seed 0: the nominal length)."""
    from amb_balancing.rigs import InProcessRig

    p = load_profile('thesis_compressor')
    params = {'imperfections.speed.jitter_fraction_rms': 5e-3, 'imperfections.speed.jitter_correlation_s': 0.2}
    nominal_last = None
    for seed in (0, 4, 5):
        rig = InProcessRig(p, seed=seed, plant_parameters=params)
        cap = rig.capture(250.0, 'zorc', revolutions=500)
        assert cap.revolutions == 500
        last = rig.captures[-1]['last_step']
        if seed == 0:
            nominal_last = last
        else:
            assert last > nominal_last          # these two needed more steps than the commanded speed gives
