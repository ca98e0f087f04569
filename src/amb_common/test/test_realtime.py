"""amb_common.realtime: absolute sleeps, no GC in the loop, SCHED_FIFO refused where not permitted, affinity
applied, the per-step trace joined by step.  Counting, not timing: no assertion depends on how fast the machine is."""
import gc
import os
import shutil
import subprocess
import sys
import time
import types
import weakref

import numpy as np

import pytest

from amb_common import realtime as rt
from amb_common.profiles import ProfileError


def test_linux_sleeps_to_absolute_deadlines():
    assert rt.ABSOLUTE_SLEEP in ('time', 'libc')        # clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)


def test_sleep_until_never_returns_before_its_deadline_and_a_past_one_returns_at_once():
    t0 = time.monotonic_ns()
    period_ns = 1_000_000
    for k in range(1, 21):
        rt.sleep_until_ns(t0 + k * period_ns)
        assert time.monotonic_ns() >= t0 + k * period_ns
    before = time.monotonic_ns()
    rt.sleep_until_ns(before - 10 ** 9)                  # a second in the past
    assert time.monotonic_ns() - before < 10 ** 9        # did not sleep a second more


class _Cycle:
    def __init__(self):
        self.me = self


def test_no_collection_inside_a_gc_pause_and_one_after():
    assert gc.isenabled()
    with rt.GcPause():
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        ref = weakref.ref(_Cycle())                       # garbage only a collection can free
        for _ in range(50_000):                           # far past generation 0's threshold
            _Cycle()
        assert ref() is not None                          # no collection ran in the block
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert ref() is None                                  # collected on exit, off the loop


def test_a_disabled_gc_pause_changes_nothing():
    with rt.GcPause(enabled=False):
        assert gc.isenabled()


def _refusing_os():
    calls = []

    def refuse(*args):
        calls.append(args)
        raise PermissionError(1, 'Operation not permitted')
    fake = types.SimpleNamespace(SCHED_FIFO=os.SCHED_FIFO, sched_param=os.sched_param,
                                 sched_setscheduler=refuse, sched_setaffinity=lambda pid, cpus: None)
    return fake, calls


def test_sched_fifo_refused_with_one_line_naming_the_parameter():
    fake, calls = _refusing_os()
    with pytest.raises(ProfileError) as refused:
        rt.apply_scheduling(50, -1, sched=fake)
    assert len(calls) == 1 and calls[0][1] == os.SCHED_FIFO          # refused at the first thread
    assert refused.value.parameter == 'realtime_priority' and '\n' not in str(refused.value)


def test_priority_zero_leaves_the_scheduler_alone():
    fake, calls = _refusing_os()
    assert rt.apply_scheduling(0, -1, sched=fake) == [] and calls == []


def without_cap_sys_nice() -> list[str]:
    """A command prefix that runs a child without CAP_SYS_NICE (as root: dropped from its bounding set), so
    SCHED_FIFO is not permitted to it (RLIMIT_RTPRIO is 0 here); [] for a user that has not got it anyway."""
    if os.geteuid() != 0:
        return []
    if not shutil.which('setpriv'):
        pytest.skip('root without setpriv: cannot drop CAP_SYS_NICE for the child')
    return ['setpriv', '--inh-caps=-sys_nice', '--bounding-set=-sys_nice', '--']


def test_sched_fifo_refused_for_a_process_without_the_capability():
    code = ('from amb_common import realtime as rt\n'
            'from amb_common.profiles import ProfileError\n'
            'try:\n    rt.apply_scheduling(10, -1)\nexcept ProfileError as e:\n    print("refused", e.parameter)\n')
    proc = subprocess.run(without_cap_sys_nice() + [sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))
    assert proc.stdout.strip() == 'refused realtime_priority', proc.stdout + proc.stderr


def test_affinity_is_applied():
    cpu = max(os.sched_getaffinity(0))
    code = ('import os, threading\nfrom amb_common import realtime as rt\n'
            'stop = threading.Event()\nworker = threading.Thread(target=stop.wait)\nworker.start()\n'
            f'print(rt.apply_scheduling(0, {cpu}))\n'
            'print(sorted(os.sched_getaffinity(0)), sorted(os.sched_getaffinity(worker.native_id)))\n'
            'stop.set()\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))
    # every thread of the process, the one started before the call too
    assert proc.stdout.splitlines() == [f"['pinned to CPU {cpu} (2 threads)']", f'[{cpu}] [{cpu}]'], proc.stderr


def test_bad_priority_and_cpu_are_named():
    with pytest.raises(ProfileError, match="'realtime_priority'"):
        rt.check_scheduling(1000, -1)
    with pytest.raises(ProfileError, match="'realtime_cpu'"):
        rt.check_scheduling(0, 10 ** 6)


def test_traces_join_by_step_and_give_the_spans():
    plant = rt.StepTimes(4, rt.PLANT_FIELDS)
    controller = rt.StepTimes(8, rt.CONTROLLER_FIELDS)
    for k in range(3):                                   # step 3 never ran
        base = 10_000 * k
        plant.stamp('plant_publish_ns', k, base)
        controller.stamp('controller_take_ns', k, base + 100)
        controller.stamp('command_publish_ns', k, base + 300)
        if k != 1:                                       # step 1's command never came
            plant.stamp('plant_take_ns', k, base + 700)
        plant.stamp('deadline_ns', k, base + 1000)
    joined = rt.join_traces({'step': np.arange(4), **plant.times}, {'step': np.arange(8), **controller.times})
    assert list(joined['step']) == [0, 1, 2] and tuple(joined) == rt.TRACE_FIELDS
    spans = rt.latency_figures(joined)
    assert np.allclose(spans['round_trip_s'][[0, 2]], 700e-9) and np.isnan(spans['round_trip_s'][1])
    assert np.allclose(spans['controller_wake_s'], 100e-9) and np.allclose(spans['controller_compute_s'], 200e-9)
    assert np.allclose(spans['slack_s'][[0, 2]], 300e-9)
    assert np.isnan(spans['plant_lateness_s'][0]) and np.allclose(spans['plant_lateness_s'][1:], 9_000e-9)


def test_step_times_saved_as_npz(tmp_path):
    times = rt.StepTimes(3, rt.PLANT_FIELDS)
    times.stamp('deadline_ns', 1, 42)
    times.stamp('deadline_ns', 7, 43)                    # outside: ignored
    times.save(tmp_path / 't.npz')
    with np.load(tmp_path / 't.npz') as data:
        assert list(data['deadline_ns']) == [-1, 42, -1] and list(data['step']) == [0, 1, 2]


def test_sched_fifo_reaches_every_thread_where_permitted():
    code = ('import os, threading\nfrom amb_common import realtime as rt\n'
            'from amb_common.profiles import ProfileError\n'
            'stop = threading.Event()\nworker = threading.Thread(target=stop.wait)\nworker.start()\n'
            'try:\n    rt.apply_scheduling(1, -1)\nexcept ProfileError:\n    print("refused")\nelse:\n'
            '    print(os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getscheduler(worker.native_id) == '
            'os.SCHED_FIFO)\nstop.set()\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))
    if proc.stdout.strip() == 'refused':
        pytest.skip('SCHED_FIFO is not permitted to this user (the refusal is tested above)')
    assert proc.stdout.strip() == 'True True', proc.stdout + proc.stderr


def test_a_rate_real_time_mode_cannot_pace_is_named():
    rt.check_realtime_rate(12_500.0)
    rt.check_realtime_rate(3_000.0)                   # not a whole number of ns: paced by rounded deadlines
    with pytest.raises(ProfileError, match="'control_rate_hz'"):
        rt.check_realtime_rate(2.0e6)
