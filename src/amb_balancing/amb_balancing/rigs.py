"""The rigs of the balancing procedures that need no running graph: the in-process simulation and a bag.

Both implement :class:`amb_balancing.procedure.BalancingRig` (the bag also ``SessionRig``);
``balancing_node.GraphRig`` is the third, on the live ROS graph.
"""
from __future__ import annotations

import math

import numpy as np

from amb_common.channels import CURRENT_FIELDS, DISPLACEMENT_FIELDS

from amb_balancing import balancing as bal
from amb_balancing.bag_data import aligned, parse_window


RAMP_S = 0.05      # static_means: the time the setpoint takes from one offset to the next [s]
# the graph rig (balancing_node's switch_lead_steps default): each change it makes is scheduled this many steps
# after the previous milestone, so that it lands on a known step whatever the service latency
SWITCH_LEAD_STEPS = 2500


def capture_steps(revolutions: float, speed_hz: float, rate_hz: float) -> int:
    """Steps that hold ``revolutions`` whole revolutions at ``speed_hz``: 0.02 revolution and two steps more, so
    that rounding of the angle never loses the last one."""
    return int(math.ceil((revolutions + 0.02) / speed_hz * rate_hz)) + 2


def static_mean_steps(profile, settle_s: float, average_s: float, roll_hz: float = 0.0) -> tuple[int, int]:
    """static_means: (settling steps after the setpoint ramp, recorded steps) of each offset.  At rest
    (``roll_hz`` 0) ``average_s`` of steps; rolling, enough steps for :func:`roll_revolutions` whole
    revolutions (the capture's rule: revolutions + 0.02, two steps more)."""
    rate = profile.control_rate_hz
    if roll_hz > 0.0:
        return int(round(settle_s * rate)), capture_steps(roll_revolutions(roll_hz, average_s), roll_hz, rate)
    return int(round(settle_s * rate)), max(1, int(round(average_s * rate)))


def roll_revolutions(roll_hz: float, average_s: float) -> int:
    """The whole revolutions a static mean spans while rolling at ``roll_hz``: at least ``average_s``."""
    return max(1, int(math.ceil(average_s * roll_hz - 1e-9)))


def static_mean(displacement_m, currents_a, theta_rad, roll_hz: float, average_s: float) -> tuple:
    """(mean displacement, mean coil current) per channel of one static offset (rows = samples).

    At rest (``roll_hz`` 0, ``theta_rad`` unused) the mean of all rows.  Rolling: the mean over the last
    :func:`roll_revolutions` whole revolutions of the unwrapped rotor angle (harmonics.whole_revolutions), on
    which every synchronous component — the sensor runout of any order and what the loop does with it, the
    unbalance response — averages to zero (self_calibration.calibrate_stiffness).  Refuses (code
    too_few_revolutions) if the rows span fewer."""
    from amb_balancing.harmonics import whole_revolutions

    disp, curr = np.asarray(displacement_m, dtype=float), np.asarray(currents_a, dtype=float)
    if roll_hz <= 0.0:
        return disp.mean(axis=0), curr.mean(axis=0)
    n_rev = roll_revolutions(roll_hz, average_s)
    theta = np.asarray(theta_rad, dtype=float)
    sl = whole_revolutions(theta, max_revs=n_rev)
    if sl.stop - sl.start < 2 or theta[sl.stop - 1] - theta[sl.start] < 2.0 * math.pi * (n_rev - 1):
        raise bal.BalancingRefused(f'too few revolutions at a static offset: {n_rev} whole revolutions at '
                                   f'{roll_hz:g} Hz needed', 'too_few_revolutions')
    return disp[sl].mean(axis=0), curr[sl].mean(axis=0)


class InProcessRig:
    """The simulated rig run in-process: a fresh steady run per capture.

    The rotor is brought to speed from the centred state, zero-current control switched on, a settling
    time waited, then a whole number of revolutions recorded (``amb_balancing.closed_loop``).
    """

    can_inject = True     # capture(..., injection=...) and static_means: the self-calibrations run on it

    def __init__(self, profile, masses=(), runout=(), seed: int = 0, settle_s: float = 0.3, plant_parameters=None):
        self.profile = profile
        self.plant_parameters = dict(plant_parameters or {})     # the plant's truth and imperfections only
        self.masses = list(masses)
        self.runout = list(runout)
        self.seed = seed
        self.settle_s = settle_s
        self.touched_down = False
        self.captures: list[dict] = []
        self.n_captures = 0
        self.events: list = []
        self.zero_current_gain: float | None = None     # ZORC gain (None: the profile's default)

    def static_means(self, setpoints_m, settle_s: float = 0.15, average_s: float = 0.05,
                     roll_hz: float = 0.0) -> list:
        """Rotor levitated under PID, at rest (``roll_hz`` 0) or turning at ``roll_hz`` with the rig's masses
        and sensor runout (a rotor at rest reads the runout of its stop angle); per setpoint (5 channels [m],
        applied in turn) the measured displacement and coil current after ``settle_s``, averaged by
        :func:`static_mean` (``average_s``; rolling, over whole revolutions) (self_calibration)."""
        from amb_balancing.closed_loop import run_closed_loop
        from amb_controller.core import RAMP_STAGE_STEPS, ControllerCore, SetpointRamp
        from amb_common.disturbances import Disturbances, SpeedSchedule
        from amb_plant.simulator import PlantSimulator

        p = self.profile
        dist = Disturbances(masses=list(self.masses), runout=list(self.runout),
                            speed=SpeedSchedule.constant(float(roll_hz)))
        plant = PlantSimulator(p, dist, seed=self.seed + self.n_captures, initial_state='centred',
                               plant_parameters=self.plant_parameters)
        self.n_captures += 1
        core = ControllerCore(p)
        n_settle, n_avg = static_mean_steps(p, settle_s, average_s, roll_hz)
        out = []
        for point in setpoints_m:       # the setpoint moves in stages: no derivative kick saturates the coils
            ramp = SetpointRamp(core.setpoint_m, point, RAMP_S, p.control_rate_hz)
            for k in range(1, ramp.stages + 1):
                core.setpoint_m = ramp.stage(k)
                run_closed_loop(plant, core, RAMP_STAGE_STEPS, record=False)
            run_closed_loop(plant, core, n_settle, record=False)
            rec = run_closed_loop(plant, core, n_avg)
            out.append(static_mean(rec.displacement_m, rec.currents_a, rec.unwrapped_angle_rad, roll_hz, average_s))
        events = plant.take_events()
        if any(e.kind == 'touchdown' for e in events) or plant.in_contact or core.faulted:
            self.touched_down = True
            raise bal.BalancingRefused('the rotor touched down during the static offsets', 'touchdown')
        steps = plant.step_index
        self.captures.append({'label': 'static offsets (stiffness calibration)', 'first_step': 0,
                              'last_step': int(steps) - 1, 'window_s': [0.0, int(steps) / p.control_rate_hz]})
        return out

    def attach(self, plane: str, mass_kg: float, angle_rad: float, radius_m: float = 0.0) -> None:
        from amb_common.disturbances import UnbalanceMass

        self.masses.append(UnbalanceMass(plane, mass_kg, angle_rad, radius_m or self.profile.correction_radius_m))

    def remove_last(self) -> None:
        self.masses.pop()

    def capture(self, speed_hz: float, control: str = 'pid', revolutions: int = 20, label: str = '',
                min_revolutions: int | None = None, settle_s: float | None = None,
                injection: dict | None = None) -> bal.SyncCapture:
        """(BalancingRig.capture.)  ``injection`` {'plane': 0|1, 'amplitude_m': d}: a forward circular
        synchronous signal of peak d injected at the sensor summing point of that plane's x and y
        channels, behind the zero-current plug-in (amb_controller.excitation; self_calibration)."""
        from amb_balancing.closed_loop import run_closed_loop
        from amb_controller.core import ControllerCore
        from amb_common.disturbances import Disturbances, SpeedSchedule
        from amb_plant.simulator import PlantSimulator

        p = self.profile
        dist = Disturbances(masses=list(self.masses), runout=list(self.runout),
                            speed=SpeedSchedule.constant(speed_hz))
        plant = PlantSimulator(p, dist, seed=self.seed + self.n_captures, initial_state='centred',
                               plant_parameters=self.plant_parameters)
        self.n_captures += 1
        core = ControllerCore(p)
        zero_current = control in ('notch', 'zorc')
        if zero_current:
            try:
                core.error_plugins.extend(bal.zero_current_plugins(p, control, speed_hz, self.zero_current_gain))
            except ValueError as exc:   # e.g. the ZORC gain has no stable value at this speed
                raise bal.BalancingRefused(f'{control} zero-current control refused at {speed_hz:g} Hz: {exc}',
                                           'unstable_control') from exc
        if injection is not None:
            core.error_plugins.extend(forward_injection(p, speed_hz, injection['plane'], injection['amplitude_m']))
        settle = self.settle_s if settle_s is None else settle_s
        if not zero_current:
            settle = min(settle, 0.2)
        n_settle = int(round(settle * p.control_rate_hz))
        n_capture = capture_steps(revolutions, speed_hz, p.control_rate_hz)
        rec = run_closed_loop(plant, core, n_settle + n_capture)
        rec, n_capture = _until_whole_revolutions(plant, core, rec, n_settle, n_capture, revolutions, speed_hz)
        events = plant.take_events()
        self.events.extend(events)
        touched = any(e.kind == 'touchdown' for e in events) or plant.in_contact or core.faulted
        self.touched_down = self.touched_down or touched
        cap = bal.capture_from_record(rec, start=n_settle, control='zero_current' if zero_current else 'pid',
                                      min_revolutions=revolutions if min_revolutions is None else min_revolutions,
                                      max_revolutions=revolutions, touched_down=touched,
                                      label=label or f'{control}@{speed_hz:g}Hz')
        first, last = n_settle, n_settle + n_capture - 1      # steps of this capture's own run
        self.captures.append({'label': cap.label, 'first_step': first, 'last_step': last,
                              'window_s': [first / p.control_rate_hz, (last + 1) / p.control_rate_hz]})
        return cap


MAX_EXTENSION = 0.1     # _until_whole_revolutions: a capture runs at most 10 % longer than the nominal speed needs


def _until_whole_revolutions(plant, core, rec, n_settle: int, n_capture: int, revolutions: int, speed_hz: float):
    """(record, capture steps) with at least ``revolutions`` whole revolutions after ``n_settle``: a rotor whose
    speed wanders below the commanded one (drive jitter) needs more steps than the commanded speed gives (a
    thesis_rig capture of 1015 revolutions came out 1014).  Runs on in steps of the shortfall, at most
    MAX_EXTENSION of the capture more; the capture then refuses as before.  Nothing changes for a capture that
    already has its revolutions."""
    import dataclasses

    from amb_balancing.closed_loop import run_closed_loop

    rate = plant.profile.control_rate_hz
    limit = n_capture + int(math.ceil(MAX_EXTENSION * n_capture))
    while n_capture < limit:
        theta = rec.unwrapped_angle_rad
        short = revolutions - (theta[-1] - theta[n_settle]) / (2.0 * math.pi)
        if short <= 0.0:
            break
        more = min(limit - n_capture, capture_steps(short, speed_hz, rate))
        tail = run_closed_loop(plant, core, more)
        rec = dataclasses.replace(rec, **{f.name: np.concatenate([getattr(rec, f.name), getattr(tail, f.name)])
                                          for f in dataclasses.fields(rec) if getattr(rec, f.name) is not None})
        n_capture += more
    return rec, n_capture


def forward_injection(profile, speed_hz: float, plane: int, amplitude_m: float) -> list:
    """S0 excitation plug-ins (amb_controller.excitation.forward_circle, the controller's
    ``excitation.mode: forward_circle``) on plane ``plane``'s x and y channels at ``speed_hz`` with y lagging
    x by 90°: the y phasor is −j times the x phasor, a forward circle."""
    from amb_controller.excitation import forward_circle

    return forward_circle(profile.control_rate_hz, plane, amplitude_m, [speed_hz])


class BagRig:
    """A recording as a rig: one capture from the synchronous samples of a window; nothing can be attached.

    ``steps``, ``theta`` (unwrapped rotor angle [rad]), ``speed`` [Hz], ``disp`` [m] and ``curr`` [A]
    (5 channels each) are the samples that have a rotor angle and a finite radial displacement;
    ``touchdown_steps`` the steps of the recorded touchdowns.
    """

    def __init__(self, steps, theta, speed, disp, curr, touchdown_steps, control_rate_hz: float):
        self.steps = np.asarray(steps, dtype=np.int64)
        self.theta = np.asarray(theta, dtype=float)
        self.speed = np.asarray(speed, dtype=float)
        self.disp = np.asarray(disp, dtype=float)
        self.curr = np.asarray(curr, dtype=float)
        self.touchdown_steps = [int(s) for s in touchdown_steps]
        self.rate = float(control_rate_hz)
        self.speed_hz = float(np.mean(self.speed)) if len(self.speed) else 0.0
        self.touched_down = False
        self.captures: list[dict] = []

    @classmethod
    def from_bag(cls, path: str, window: str, profile) -> 'BagRig':
        """The samples of bag ``path`` in ``window`` ('t0:t1' seconds; '' or 'all': the whole bag)."""
        from amb_common import bag_io
        from amb_common.angle_sensing import angle_sensor_of, sensed_from_columns
        from amb_interfaces.msg import PlantEvent

        data = bag_io.read_bag(path, topics=('amb/rotor_angle', 'amb/displacement', 'amb/coil_currents',
                                             'amb/plant_events'),
                               required=('amb/rotor_angle', 'amb/displacement'), progress=False)
        rate = profile.control_rate_hz
        ra = data['amb/rotor_angle']
        order = np.argsort(ra['step'].astype(np.int64), kind='stable')
        steps = ra['step'].astype(np.int64)[order]
        t0, t1 = (parse_window(window) if window else None) or (None, None)
        t = steps / rate
        keep = np.ones(len(steps), dtype=bool)
        if t0 is not None:
            keep &= t >= t0
        if t1 is not None:
            keep &= t < t1
        steps = steps[keep]
        theta, speed = sensed_from_columns(ra, order, rate, angle_sensor_of(profile))    # the sensed angle
        theta, speed = theta[keep], speed[keep]
        disp = aligned(data, 'amb/displacement', DISPLACEMENT_FIELDS, steps)
        curr = aligned(data, 'amb/coil_currents', CURRENT_FIELDS, steps)
        curr = np.zeros_like(disp) if curr is None else np.where(np.isfinite(curr), curr, 0.0)
        good = np.all(np.isfinite(disp[:, :4]), axis=1)
        events = data.get('amb/plant_events')
        touchdowns = []
        if events is not None and len(events):
            touchdowns = [int(s) for s, k in zip(events['step'], events['kind'].astype(int))
                          if k == PlantEvent.TOUCHDOWN]
        return cls(steps[good], theta[good], speed[good], disp[good], curr[good], touchdowns, rate)

    def ready(self, margin: float = 0.2) -> float:
        """The recorded speed [Hz] (a bag cannot be refused for its state before the capture)."""
        return self.speed_hz

    def finish(self, speed_hz: float | None = None) -> None:
        """Nothing to put back in a recording."""

    def attach(self, plane, mass_kg, angle_rad, radius_m=0.0) -> None:
        raise bal.BalancingRefused('cannot attach masses to a recording', 'bag')

    def capture(self, speed_hz, control='pid', revolutions=20, label='', min_revolutions=None,
                settle_s=None) -> bal.SyncCapture:
        if len(self.steps) == 0:
            raise bal.BalancingRefused('no samples with rotor angle and displacement in the bag window', 'no_angle')
        lo, hi = int(self.steps[0]), int(self.steps[-1])
        touched = any(lo <= s <= hi for s in self.touchdown_steps)
        self.touched_down = touched
        cap = bal.capture_from_arrays(self.disp, self.curr, self.theta,
                                      control='zero_current' if control in ('notch', 'zorc') else 'pid',
                                      min_revolutions=revolutions if min_revolutions is None else min_revolutions,
                                      max_revolutions=revolutions, touched_down=touched, speed_hz=self.speed_hz,
                                      label=label or f'bag {control}@{speed_hz:g}Hz')
        self.captures.append({'label': cap.label, 'first_step': lo, 'last_step': hi,
                              'window_s': [lo / self.rate, (hi + 1) / self.rate]})
        return cap
