"""The real-time command watchdog of plant_node: hold the last command at most N periods, then trip.

A commercial AMB drive watches its command link: when the controller stops sending, the amplifiers hold the last
command for a short, declared time and then switch off; the rotor lands on its backup bearings.  plant_node does
the same in real-time mode (its ``trip_after_periods``; lock-step waits for every command instead).

Convention: period k is control step k, from its measurement to its deadline (plant_node._run_realtime).  At each
deadline the node says whether any new command arrived during the period (for step k or a late one for an earlier
step: the controller is alive either way; a command flagged ``fault``, the zero a faulted controller sends, does
not count: the drive holds it, and trips if no healthy one follows).  ``silent`` counts the periods in a row that
ended without one.  While 1 ≤ silent ≤ N the plant holds the last command it has; the period at which silent
reaches N + 1 trips: its command and every later one is zero and the coil currents are set to zero
(PlantSimulator.trip).  A controller that answers step s on time and then stops gives steps s+1 … s+N held and
the trip at step s + N + 1.  The trip is latched for the rest of the run (the drive must be re-armed, which a
simulated run does not do).
"""
from __future__ import annotations

from amb_common.profiles import ProfileError


class CommandWatchdog:
    """Counts silent periods (module docstring); ``limit_periods`` = N ≥ 1."""

    def __init__(self, limit_periods: int):
        if isinstance(limit_periods, bool) or not isinstance(limit_periods, int) or limit_periods < 1:
            raise ProfileError('trip_after_periods', f'must be an integer >= 1 (periods the last command is held '
                                                     f'before the trip), got {limit_periods!r}')
        self.limit_periods = limit_periods
        self.silent = 0
        self.held_periods = 0           # periods the last command was held, over the run
        self.trip_step: int | None = None

    @property
    def tripped(self) -> bool:
        return self.trip_step is not None

    def period(self, step: int, arrived: bool) -> bool:
        """The deadline of period ``step``: True when the plant is to trip now (once; ``tripped`` stays)."""
        if self.tripped:
            return False
        self.silent = 0 if arrived else self.silent + 1
        if self.silent > self.limit_periods:
            self.trip_step = step
            return True
        if self.silent:
            self.held_periods += 1
        return False
