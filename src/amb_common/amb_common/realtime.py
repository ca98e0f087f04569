"""Real-time pacing as real-time Linux users do it, ROS-free: absolute deadlines, no GC in the loop, SCHED_FIFO
and CPU affinity where permitted, and a per-step latency trace.

Conventions: every time is CLOCK_MONOTONIC in integer nanoseconds (``time.monotonic_ns()`` on Linux), one clock
for every process of the machine, so the plant's and the controller's stamps of one step can be subtracted.
A step's deadline is absolute, ``t0 + (k + 1)·T`` (T the control period in ns, amb_common.ros_common
.exact_period_ns), never ``now + T``: a relative sleep adds its wake-up error to every later step (drift), an
absolute one does not.

- :func:`sleep_until_ns`: ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, deadline)`` (POSIX; ``time
  .clock_nanosleep`` where Python has it, else libc through ctypes), ``time.sleep`` of what is left otherwise.
- :class:`GcPause`: ``gc.collect(); gc.freeze(); gc.disable()`` on entry (what start-up allocated is moved to the
  permanent generation and never scanned again; no collection can start inside the loop), ``gc.enable()`` and one
  collection on exit, off the critical path.
- :func:`apply_scheduling`: ``os.sched_setscheduler(0, SCHED_FIFO, priority)`` and ``os.sched_setaffinity(0,
  {cpu})``; refused where not permitted (PermissionError: no CAP_SYS_NICE / RLIMIT_RTPRIO) with a ProfileError
  naming the parameter, which the node shells turn into one line and exit 2.  ``sched`` is the seam a test mocks.
- :class:`StepTimes`: preallocated per-step stamps (no allocation in the loop), written as .npz; :func:`join_traces`
  puts the plant's and the controller's side by side by step (:data:`TRACE_FIELDS`).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time

import numpy as np

from amb_common.profiles import ProfileError

CLOCK_MONOTONIC = getattr(time, 'CLOCK_MONOTONIC', 1)
TIMER_ABSTIME = 1                    # <time.h>
EINTR = 4

# the joined trace (join_traces): per step, CLOCK_MONOTONIC [ns]
TRACE_FIELDS = ('step', 'plant_publish_ns', 'controller_take_ns', 'command_publish_ns', 'plant_take_ns',
                'deadline_ns')
PLANT_FIELDS = ('plant_publish_ns', 'plant_take_ns', 'deadline_ns')
CONTROLLER_FIELDS = ('controller_take_ns', 'command_publish_ns')


class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


def _libc_clock_nanosleep():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        function = libc.clock_nanosleep
    except (OSError, AttributeError):
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.POINTER(_Timespec)]
    function.restype = ctypes.c_int
    return function


_CLOCK_NANOSLEEP = _libc_clock_nanosleep()
ABSOLUTE_SLEEP = (hasattr(time, 'clock_nanosleep') and 'time') or (_CLOCK_NANOSLEEP is not None and 'libc') or ''


def sleep_until_ns(deadline_ns: int) -> None:
    """Sleep until CLOCK_MONOTONIC reads ``deadline_ns`` (absolute; returns at once if it has passed)."""
    if ABSOLUTE_SLEEP == 'time':
        time.clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, deadline_ns / 1e9)   # Python >= 3.13 (POSIX)
        return
    if ABSOLUTE_SLEEP == 'libc':
        when = _Timespec(*divmod(int(deadline_ns), 1_000_000_000))
        while _CLOCK_NANOSLEEP(CLOCK_MONOTONIC, TIMER_ABSTIME, ctypes.byref(when), None) == EINTR:
            pass                     # a signal: the deadline is absolute, sleep on to it
        return
    remaining = deadline_ns - time.monotonic_ns()
    if remaining > 0:
        time.sleep(remaining / 1e9)


MAX_REALTIME_RATE_HZ = 1.0e6      # a period of 1 us: below it CLOCK_MONOTONIC's integer ns cannot pace the steps


def check_realtime_rate(rate_hz: float) -> None:
    """A rate real-time mode can pace: at most :data:`MAX_REALTIME_RATE_HZ` (a period that is not a whole number
    of ns is paced by t0 + round((k + 1)·1e9 / rate), exact on average)."""
    if not rate_hz <= MAX_REALTIME_RATE_HZ:
        shortest_ns = 1e9 / MAX_REALTIME_RATE_HZ
        raise ProfileError('control_rate_hz', f'real-time mode paces periods of at least {shortest_ns:g} ns on '
                                              f'CLOCK_MONOTONIC; {rate_hz:g} Hz is a period of '
                                              f'{1e9 / rate_hz:.3g} ns')


class GcPause:
    """No garbage collection inside the ``with`` block (module docstring); ``enabled=False``: does nothing."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.was_enabled = gc.isenabled()

    def __enter__(self) -> GcPause:
        if self.enabled:
            gc.collect()
            gc.freeze()
            gc.disable()
        return self

    def __exit__(self, *exc) -> None:
        if self.enabled:
            gc.unfreeze()
            if self.was_enabled:
                gc.enable()
            gc.collect()


def check_scheduling(priority: int, cpu: int, prefix: str = 'realtime_') -> None:
    """What the descriptors' ranges cannot say: the priority within SCHED_FIFO's, the CPU one of this machine."""
    if priority:
        low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
        if not low <= priority <= high:
            raise ProfileError(f'{prefix}priority', f'SCHED_FIFO priority must be {low}..{high} (0: do not change '
                                                    f'the scheduler), got {priority}')
    if cpu >= 0 and cpu not in os.sched_getaffinity(0):
        raise ProfileError(f'{prefix}cpu', f'CPU {cpu} is not one this process may run on '
                                           f'({sorted(os.sched_getaffinity(0))}); -1: any')


def process_threads() -> list[int]:
    """The thread ids of this process (Linux /proc/self/task; [0], this thread, elsewhere)."""
    try:
        return sorted(int(t) for t in os.listdir('/proc/self/task'))
    except OSError:
        return [0]


def apply_scheduling(priority: int, cpu: int, prefix: str = 'realtime_', sched=os) -> list[str]:
    """SCHED_FIFO at ``priority`` (0: leave the scheduler) and affinity to ``cpu`` (-1: leave it); what was done.

    Applied to every thread the process has (the DDS middleware's receive and event threads exist once the node
    does; a message is only as early as the thread that delivers it) and so inherited by every later one.
    ``sched`` is the seam for the os calls (``sched_setscheduler``, ``sched_param``, ``sched_setaffinity``)."""
    done = []
    threads = process_threads()
    if cpu >= 0:
        try:
            for tid in threads:
                sched.sched_setaffinity(tid, {int(cpu)})
        except ProcessLookupError:
            pass                        # a thread that has ended meanwhile
        except (PermissionError, OSError) as error:
            raise ProfileError(f'{prefix}cpu', f'cannot pin to CPU {cpu}: {error}') from None
        done.append(f'pinned to CPU {cpu} ({len(threads)} threads)')
    if priority:
        try:
            for tid in threads:
                try:
                    sched.sched_setscheduler(tid, sched.SCHED_FIFO, sched.sched_param(int(priority)))
                except ProcessLookupError:
                    pass                # a thread that has ended meanwhile
        except PermissionError:
            raise ProfileError(f'{prefix}priority', f'SCHED_FIFO priority {priority} is not permitted for this '
                                                    f'user (needs CAP_SYS_NICE or an RLIMIT_RTPRIO >= {priority}, '
                                                    f'e.g. limits.conf rtprio); 0 runs without it') from None
        done.append(f'SCHED_FIFO priority {priority} ({len(threads)} threads)')
    return done


class StepTimes:
    """Per-step CLOCK_MONOTONIC stamps [ns], preallocated (-1: not stamped); ``stamp`` costs an array store."""

    def __init__(self, n_steps: int, fields):
        self.fields = tuple(fields)
        self.n_steps = int(n_steps)
        self.times = {f: np.full(self.n_steps, -1, dtype=np.int64) for f in self.fields}

    def stamp(self, field: str, step: int, ns: int | None = None) -> None:
        if 0 <= step < self.n_steps:
            self.times[field][step] = time.monotonic_ns() if ns is None else ns

    def save(self, path: str) -> None:
        np.savez(path, step=np.arange(self.n_steps, dtype=np.int64), **self.times)


def join_traces(plant: dict, controller: dict | None) -> dict[str, np.ndarray]:
    """The plant's and the controller's StepTimes (as loaded from their .npz) on one step axis
    (:data:`TRACE_FIELDS`); the steps the plant ran only (its ``plant_publish_ns`` stamped)."""
    ran = np.asarray(plant['plant_publish_ns']) >= 0
    steps = np.asarray(plant['step'])[ran]
    joined = {'step': steps}
    for field in PLANT_FIELDS:
        joined[field] = np.asarray(plant[field])[ran]
    for field in CONTROLLER_FIELDS:
        column = np.full(len(steps), -1, dtype=np.int64)
        if controller is not None:
            theirs = np.asarray(controller[field])
            inside = steps < len(theirs)
            column[inside] = theirs[steps[inside]]
        joined[field] = column
    return {field: joined[field] for field in TRACE_FIELDS}


def latency_figures(joined: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per step [s] (NaN where a stamp is missing): round trip (plant publish to plant take), the wake-up of
    the controller (plant publish to its take), its compute (take to command publish), the return (command
    publish to plant take), the deadline slack (deadline minus plant take; < 0: the command came late) and the
    plant's own lateness (step k's publish minus step k−1's deadline: its wake-up from the sleep plus its step
    work; NaN at step 0)."""
    def span(a, b):
        x, y = joined[a].astype(float), joined[b].astype(float)
        out = (y - x) * 1e-9
        out[(joined[a] < 0) | (joined[b] < 0)] = np.nan
        return out
    lateness = np.full(len(joined['step']), np.nan)
    publish, deadline = joined['plant_publish_ns'], joined['deadline_ns']
    ok = (publish[1:] >= 0) & (deadline[:-1] >= 0)
    lateness[1:][ok] = (publish[1:][ok] - deadline[:-1][ok]) * 1e-9
    return {'round_trip_s': span('plant_publish_ns', 'plant_take_ns'),
            'plant_lateness_s': lateness,
            'controller_wake_s': span('plant_publish_ns', 'controller_take_ns'),
            'controller_compute_s': span('controller_take_ns', 'command_publish_ns'),
            'command_return_s': span('command_publish_ns', 'plant_take_ns'),
            'slack_s': span('plant_take_ns', 'deadline_ns')}
