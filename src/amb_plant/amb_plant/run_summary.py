"""plant_node's run summary (ROS-free): the statistics it keeps while stepping and the report's rows.

:class:`RunStatistics` is fed once per step by plant_node (``sample`` before the step, ``contact`` and
``event`` after it); ``as_dict`` is the summary JSON (``summary_file``) that run_scenario and the harness
read.  :func:`summary_rows` turns a summary into the report's (quantity, value) rows, saying what happened
where a figure does not exist (a run that diverged, never lifted off, never spun).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np


class RunStatistics:
    """Online summary of a run, every figure from the truth the plant has (for the report).

    Touchdowns: every start of contact with a retainer, at any plane and from any state (a resting start's
    contact is where the run begins, not a touchdown).  Saturation: a command or a coil current AT the
    limit, whoever clipped it (the PID clips its own output).  Currents: the coil currents themselves; an
    ADC reading at the end of its range is counted as clipped, it is not the current.
    """

    MAX_LISTED_EVENTS = 1000

    def __init__(self, period_s: float, tolerance_m: float, clearance_m: float, current_limit_a: float = math.inf,
                 current_adc_full_scale_a: float | None = None, initial_state: str = 'resting'):
        self.period_s = period_s
        self.initial_state = initial_state
        self.tolerance_m = tolerance_m
        self.clearance_m = clearance_m
        self.current_limit_a = current_limit_a
        self.current_adc_full_scale_a = current_adc_full_scale_a
        self.liftoff_step = None
        self.last_outside_step = -1
        self.touchdowns_after_liftoff = 0
        self.touchdowns = 0
        self.touchdown_events: list[list] = []      # [step, plane] of the first MAX_LISTED_EVENTS
        self.max_true_radial_m = 0.0
        self.max_abs_current_a = 0.0                # true coil current while spinning
        self.max_abs_current_run_a = 0.0            # true coil current, whole run
        self.max_abs_command_a = 0.0
        self.saturations = 0
        self.saturated_steps = 0
        self.adc_clip_events = 0
        self.current_adc_clipped_steps = 0
        self.displacement_adc_clipped_steps = 0
        self.contact_steps = 0
        self.max_penetration_m = 0.0
        self.max_axial_penetration_m = 0.0
        self.divergence = None
        self.steps = 0
        self.spin_start_step = None

    def sample(self, meas, command: np.ndarray) -> None:
        """One step: the plant's Measurement of step k and the command applied over it."""
        step = meas.step
        self.steps = step + 1
        if meas.true_speed_hz > 0.0 and self.spin_start_step is None:   # the plant's own summary: the truth
            self.spin_start_step = step
        # settling is judged at standstill, before unbalance and runout set the rotor orbiting
        if self.spin_start_step is None and np.max(np.abs(meas.displacement_m[:4])) > self.tolerance_m:
            self.last_outside_step = step
        current = float(np.max(np.abs(meas.true_currents_a)))
        largest_command = float(np.max(np.abs(command)))
        self.max_abs_current_run_a = max(self.max_abs_current_run_a, current)
        self.max_abs_command_a = max(self.max_abs_command_a, largest_command)
        if largest_command >= self.current_limit_a or current >= self.current_limit_a:
            self.saturated_steps += 1
        if meas.adc_clipped & 0b1111100000:
            self.current_adc_clipped_steps += 1
        if meas.adc_clipped & 0b11111:
            self.displacement_adc_clipped_steps += 1
        if self.spin_start_step is not None:
            # the at-speed behaviour (lift-off itself starts at the backup clearance by definition)
            self.max_true_radial_m = max(self.max_true_radial_m, float(np.max(np.abs(meas.true_displacement_m[:4]))))
            self.max_abs_current_a = max(self.max_abs_current_a, current)

    def contact(self, in_contact: bool, penetration_m) -> None:
        """After a step: whether the rotor touched a retainer, and the deepest penetrations so far (A, B, z)."""
        self.contact_steps += int(in_contact)
        self.max_penetration_m = float(max(penetration_m[0], penetration_m[1]))
        self.max_axial_penetration_m = float(penetration_m[2])

    def event(self, kind: str, step: int, channel: str = '', description: str = '') -> None:
        if kind == 'liftoff' and self.liftoff_step is None:
            self.liftoff_step = step
        elif kind == 'touchdown':
            self.touchdowns += 1
            if self.liftoff_step is not None:
                self.touchdowns_after_liftoff += 1
            if len(self.touchdown_events) < self.MAX_LISTED_EVENTS:
                self.touchdown_events.append([step, channel])
        elif kind == 'saturation':
            self.saturations += 1
        elif kind == 'adc_clip':
            self.adc_clip_events += 1
        elif kind == 'diverged':
            self.divergence = (step, description)

    def as_dict(self) -> dict:
        settled = self.last_outside_step + 1
        standstill_end = self.steps if self.spin_start_step is None else self.spin_start_step
        spinning = self.spin_start_step is not None
        return {
            'initial_state': self.initial_state,
            'steps': self.steps,
            'sim_time_s': self.steps * self.period_s,
            'liftoff_time_s': None if self.liftoff_step is None else self.liftoff_step * self.period_s,
            'settle_time_s': settled * self.period_s if settled < standstill_end else None,
            'spin_start_s': None if self.spin_start_step is None else self.spin_start_step * self.period_s,
            'settle_tolerance_m': self.tolerance_m,
            'touchdowns': self.touchdowns,
            'touchdown_events': self.touchdown_events,
            'touchdowns_after_liftoff': self.touchdowns_after_liftoff,
            'contact_steps': self.contact_steps,
            'max_penetration_m': self.max_penetration_m,
            'max_axial_penetration_m': self.max_axial_penetration_m,
            'max_true_radial_while_spinning_m': self.max_true_radial_m if spinning else None,
            'max_abs_current_while_spinning_a': self.max_abs_current_a if spinning else None,
            'max_abs_current_a': self.max_abs_current_run_a,
            'max_abs_command_a': self.max_abs_command_a,
            'current_limit_a': self.current_limit_a,
            'saturation_events': self.saturations,
            'saturated_steps': self.saturated_steps,
            'adc_clip_events': self.adc_clip_events,
            'current_adc_clipped_steps': self.current_adc_clipped_steps,
            'displacement_adc_clipped_steps': self.displacement_adc_clipped_steps,
            'current_adc_full_scale_a': self.current_adc_full_scale_a,
            'backup_clearance_m': self.clearance_m,
            'diverged': self.divergence is not None,
            'divergence_step': None if self.divergence is None else self.divergence[0],
            'divergence_time_s': None if self.divergence is None else self.divergence[0] * self.period_s,
            'divergence_reason': None if self.divergence is None else self.divergence[1],
        }


def _ms(value_s: float) -> str:
    return f'{value_s * 1e3:.1f} ms'


def summary_rows(s: Mapping[str, Any], settle_within_s: float) -> list[tuple[str, str]]:
    """(quantity, value) rows of a plant summary for the run report."""
    rows = []
    ended = (f'the run diverged at {s["divergence_time_s"]:.4f} s' if s.get('diverged')
             else f'in {s.get("sim_time_s", 0.0):.3f} s')
    if s.get('diverged'):
        rows.append(('DIVERGED (the plant\'s guard ended the run)',
                     f'at {s["divergence_time_s"]:.4f} s (step {s["divergence_step"]}): {s["divergence_reason"]}'))
    if s.get('liftoff_time_s') is not None:
        liftoff = _ms(s['liftoff_time_s'])
    elif s.get('initial_state') == 'centred':
        liftoff = 'none needed: the run starts centred'
    else:
        liftoff = f'did not lift off ({ended})'
    rows.append(('lift-off from backup bearing', liftoff))
    spin = s.get('spin_start_s')
    standstill_s = spin if spin is not None else s.get('sim_time_s', 0.0)
    if s.get('settle_time_s') is not None:
        settle = _ms(s['settle_time_s'])
    elif standstill_s <= 0.0:
        settle = 'not judged: the rotor spins from the start'
    else:
        settle = f'not within the standstill phase (0 to {_ms(standstill_s)})'
    tolerance_um = s.get('settle_tolerance_m', 0.0) * 1e6
    rows.append((f'all radial channels within {tolerance_um:.1f} um of set-point (at standstill) from',
                 f'{settle} (limit {settle_within_s * 1e3:.0f} ms)'))
    rows.append(('spin-up starts', _ms(spin) if spin is not None else 'no spin-up: standstill throughout'))
    clearance_um = s.get('backup_clearance_m', 0.0) * 1e6
    rows.append(('touchdowns (every start of contact with a retainer)',
                 f'{s.get("touchdowns")} ({s.get("contact_steps")} steps in contact, deepest '
                 f'{s.get("max_penetration_m", 0.0) * 1e6:.1f} um into the {clearance_um:.0f} um clearance)'))
    radial = s.get('max_true_radial_while_spinning_m')
    rows.append(('max true radial displacement (any axis) while spinning',
                 'not spinning' if radial is None else
                 f'{radial * 1e6:.1f} um (backup clearance {clearance_um:.0f} um)'))
    current = s.get('max_abs_current_while_spinning_a')
    full_scale = s.get('current_adc_full_scale_a')
    adc = (f'; the current ADC clipped at {full_scale:.3f} A in {s.get("current_adc_clipped_steps")} steps'
           if s.get('current_adc_clipped_steps') else '')
    rows.append(('max coil current (true) while spinning',
                 'not spinning' if current is None else f'{current:.3f} A (limit {s.get("current_limit_a")} A{adc})'))
    rows.append(('saturation events (command or current at the limit)',
                 f'{s.get("saturation_events")} ({s.get("saturated_steps")} steps at the limit)'))
    return rows
