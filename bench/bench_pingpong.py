#!/usr/bin/env python3
"""Raw rclpy lock-step ping-pong between two processes: the transport ceiling of a
plant/controller graph that advances one control step per round trip.

Process A ("plant") publishes, for step k, amb/rotor_angle, amb/displacement and
amb/coil_currents. Process B ("controller") waits for the Displacement and RotorAngle of
step k and answers amb/current_command for step k. A waits for that before step k+1.

    python bench/bench_pingpong.py                       # default variant matrix, table
    python bench/bench_pingpong.py --variants single     # one variant
    python bench/bench_pingpong.py --wait waitset --qos best_effort --transport UDPv4 -n 20000

Variants (a variant = wait mechanism x QoS x Fast DDS builtin transport):
  --wait executor   SingleThreadedExecutor.spin_once(timeout) with subscription callbacks
         spin_once  rclpy.spin_once(node, timeout_sec=...) (global executor; re-adds the node)
         events     rclpy.experimental.EventsExecutor (C++ events executor) spin_once
         mt         MultiThreadedExecutor.spin_once (stalls in rclpy 7.1.x; not in the default matrix)
         waitset    hand-rolled rcl WaitSet + take_message (no executor, no callbacks)
         poll       busy take_message loop (burns a core per process; 2 cores here)
  --qos reliable | best_effort   (KEEP_LAST, depth --depth, volatile)
  --transport DEFAULT (SHM + UDPv4) | UDPv4 | SHM   -> FASTDDS_BUILTIN_TRANSPORTS
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import time

from amb_common import cli

WAITS = ('executor', 'spin_once', 'events', 'mt', 'waitset', 'poll')
QOSES = ('reliable', 'best_effort')
TRANSPORTS = ('DEFAULT', 'UDPv4', 'SHM')

# name -> (wait, qos, transport); the default matrix run by `make bench`
MATRIX = {
    'executor': ('executor', 'reliable', 'DEFAULT'),
    'spin_once': ('spin_once', 'reliable', 'DEFAULT'),
    'events': ('events', 'reliable', 'DEFAULT'),
    'mt': ('mt', 'reliable', 'DEFAULT'),
    'waitset': ('waitset', 'reliable', 'DEFAULT'),
    'executor_be': ('executor', 'best_effort', 'DEFAULT'),
    'waitset_be': ('waitset', 'best_effort', 'DEFAULT'),
    'executor_udp': ('executor', 'reliable', 'UDPv4'),
    'waitset_udp': ('waitset', 'reliable', 'UDPv4'),
    'waitset_shm': ('waitset', 'reliable', 'SHM'),
    'events_be': ('events', 'best_effort', 'DEFAULT'),
    'poll': ('poll', 'reliable', 'DEFAULT'),
}
# 'mt' is left out: MultiThreadedExecutor.spin_once() in rclpy 7.1.x stalls in this lock-step
# use (the executor caches its wait generator across spin_once calls); run it with --variants mt.
DEFAULT_VARIANTS = ['executor', 'spin_once', 'events', 'waitset', 'executor_be', 'waitset_be',
                    'events_be', 'executor_udp', 'waitset_udp', 'waitset_shm', 'poll']


def make_qos(kind: str, depth: int):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(
        depth=depth, history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE,
        reliability=ReliabilityPolicy.RELIABLE if kind == 'reliable' else ReliabilityPolicy.BEST_EFFORT)


class Waiter:
    """Deliver messages of the given subscriptions to their callbacks, one wait at a time."""

    def __init__(self, kind: str, node, subs):
        import rclpy
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
        self.kind, self.node, self.subs = kind, node, subs
        self._rclpy = rclpy
        if kind == 'executor':
            self.ex = SingleThreadedExecutor(context=node.context)
        elif kind == 'mt':
            self.ex = MultiThreadedExecutor(num_threads=2, context=node.context)
        elif kind == 'events':
            from rclpy.experimental import EventsExecutor
            self.ex = EventsExecutor(context=node.context)
        else:
            self.ex = None
        if self.ex is not None:
            self.ex.add_node(node)
        if kind in ('waitset', 'poll'):
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
            self.ws = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, node.context.handle)
            self.by_ptr = {s.handle.pointer: s for s in subs}

    def _take_all(self, sub) -> int:
        n = 0
        while True:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is None:
                return n
            sub.callback(got[0])
            n += 1

    def once(self, timeout_s: float) -> None:
        k = self.kind
        if k in ('executor', 'mt', 'events'):
            self.ex.spin_once(timeout_sec=timeout_s)
        elif k == 'spin_once':
            self._rclpy.spin_once(self.node, timeout_sec=timeout_s)
        elif k == 'waitset':
            ws = self.ws
            ws.clear_entities()
            for s in self.subs:
                ws.add_subscription(s.handle)
            ws.wait(int(timeout_s * 1e9))
            for ptr in ws.get_ready_entities('subscription'):
                self._take_all(self.by_ptr[ptr])
        elif k == 'poll':
            t_end = time.monotonic() + timeout_s
            while True:
                if sum(self._take_all(s) for s in self.subs):
                    return
                if time.monotonic() > t_end:
                    return

    def close(self):
        if self.ex is not None:
            self.ex.shutdown()


# --------------------------------------------------------------------------- process B
def run_controller(args) -> int:
    import rclpy
    from amb_interfaces.msg import CoilCurrents, CurrentCommand, Displacement, RotorAngle

    rclpy.init(args=None)
    node = rclpy.create_node('bench_pingpong_controller')
    qos = make_qos(args.qos, args.depth)
    state = {'disp': -1, 'angle': -1, 'answered': -1, 'stop': False, 'cpu': {}}
    pub = node.create_publisher(CurrentCommand, 'amb/current_command', qos)
    cmd = CurrentCommand()

    def maybe_answer():
        k = state['disp']
        if k == state['angle'] and k > state['answered']:
            cmd.step = k
            cmd.i_xa_a = 1e-3 * (k % 7)
            pub.publish(cmd)
            state['answered'] = k
            if k == args.warmup or k == args.warmup + args.steps:
                state['cpu'][k] = time.process_time()

    def on_disp(m):
        if m.step == 2**64 - 1:
            state['stop'] = True
            return
        state['disp'] = m.step
        maybe_answer()

    def on_angle(m):
        state['angle'] = m.step
        maybe_answer()

    subs = [node.create_subscription(RotorAngle, 'amb/rotor_angle', on_angle, qos),
            node.create_subscription(Displacement, 'amb/displacement', on_disp, qos),
            node.create_subscription(CoilCurrents, 'amb/coil_currents', lambda m: None, qos)]
    w = Waiter(args.wait, node, subs)
    deadline = time.monotonic() + args.max_seconds
    try:
        while not state['stop'] and time.monotonic() < deadline and rclpy.ok():
            w.once(0.1)
    finally:
        w.close()
        node.destroy_node()
        rclpy.shutdown()
    cpu = state['cpu']
    if cpu.get(args.warmup) is not None and cpu.get(args.warmup + args.steps) is not None:
        print(f'CONTROLLER_CPU_US {1e6 * (cpu[args.warmup + args.steps] - cpu[args.warmup]) / args.steps:.2f}',
              flush=True)
    return 0


# --------------------------------------------------------------------------- process A
def run_plant(args) -> dict:
    import rclpy
    from amb_interfaces.msg import CoilCurrents, CurrentCommand, Displacement, RotorAngle

    rclpy.init(args=None)
    node = rclpy.create_node('bench_pingpong_plant')
    qos = make_qos(args.qos, args.depth)
    p_angle = node.create_publisher(RotorAngle, 'amb/rotor_angle', qos)
    p_disp = node.create_publisher(Displacement, 'amb/displacement', qos)
    p_cur = node.create_publisher(CoilCurrents, 'amb/coil_currents', qos)
    last = {'step': -1}

    def on_cmd(m):
        if m.step > last['step']:
            last['step'] = m.step

    sub = node.create_subscription(CurrentCommand, 'amb/current_command', on_cmd, qos)
    w = Waiter(args.wait, node, [sub])
    angle, disp, cur = RotorAngle(), Displacement(), CoilCurrents()

    def publish(k):
        angle.step = disp.step = cur.step = k
        angle.angle_rad = (k * 0.01) % 6.283185307179586
        disp.x_sa_m = 1e-6 * (k % 11)
        cur.i_xa_a = 1e-3 * (k % 5)
        p_angle.publish(angle)
        p_disp.publish(disp)
        p_cur.publish(cur)

    result = {'ok': False}
    try:
        # discovery: re-publish step 0 until B answers (B may start late / match late)
        t0 = time.monotonic()
        while last['step'] < 0:
            if time.monotonic() - t0 > args.discovery_timeout:
                raise TimeoutError('controller process never answered step 0 (discovery?)')
            publish(0)
            t_retry = time.monotonic() + 0.05
            while last['step'] < 0 and time.monotonic() < t_retry:
                w.once(0.01)
        t_disc = time.monotonic() - t0

        lat = []
        k = 0
        lost = 0
        total = args.warmup + args.steps
        t_start = None
        while k < total:
            k += 1
            if k == args.warmup + 1:
                t_start = time.perf_counter()
                cpu_start = time.process_time()
            ts = time.perf_counter()
            publish(k)
            t_resend = time.monotonic() + args.resend_after
            while last['step'] < k:
                w.once(args.resend_after)
                if last['step'] < k and time.monotonic() > t_resend:
                    # best-effort may drop: resend this step (counted as a loss)
                    lost += 1
                    publish(k)
                    t_resend = time.monotonic() + args.resend_after
            if k > args.warmup:
                lat.append(time.perf_counter() - ts)
        elapsed = time.perf_counter() - t_start
        cpu = time.process_time() - cpu_start
        lat.sort()
        result = {
            'ok': True, 'steps': args.steps, 'elapsed_s': elapsed,
            'steps_per_s': args.steps / elapsed,
            'p50_us': 1e6 * lat[len(lat) // 2],
            'p99_us': 1e6 * lat[min(len(lat) - 1, int(0.99 * len(lat)))],
            'max_us': 1e6 * lat[-1], 'mean_us': 1e6 * statistics.fmean(lat),
            'resends': lost, 'discovery_s': t_disc, 'plant_cpu_us': 1e6 * cpu / args.steps,
        }
    finally:
        # tell B to stop
        disp.step = 2**64 - 1
        for _ in range(3):
            p_disp.publish(disp)
            time.sleep(0.01)
        w.close()
        node.destroy_node()
        rclpy.shutdown()
    return result


# --------------------------------------------------------------------------- driver
def variant_env(transport: str, domain: int) -> dict:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.pop('FASTDDS_BUILTIN_TRANSPORTS', None)
    if transport != 'DEFAULT':
        env['FASTDDS_BUILTIN_TRANSPORTS'] = transport
    return env


def run_variant(name, wait, qos, transport, args) -> dict:
    """Start B, then A (each a fresh process of this script), collect A's result."""
    import json
    domain = args.domain or random.randint(201, 230)
    env = variant_env(transport, domain)
    common = [sys.executable, os.path.abspath(__file__), '--wait', wait, '--qos', qos,
              '--depth', str(args.depth), '-n', str(args.steps), '--warmup', str(args.warmup),
              '--max-seconds', str(args.max_seconds), '--resend-after', str(args.resend_after)]
    b = subprocess.Popen(common + ['--role', 'controller'], env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                         text=True)
    try:
        a = subprocess.run(common + ['--role', 'plant'], env=env, stdin=subprocess.DEVNULL,
                           capture_output=True, text=True, timeout=args.max_seconds + 30)
        line = [ln for ln in a.stdout.splitlines() if ln.startswith('RESULT ')]
        if a.returncode != 0 or not line:
            return {'ok': False, 'error': (a.stderr or a.stdout).strip().splitlines()[-1:]}
        result = json.loads(line[-1][len('RESULT '):])
        try:
            out = b.communicate(timeout=5)[0]
            cpu = [ln.split()[1] for ln in out.splitlines() if ln.startswith('CONTROLLER_CPU_US ')]
            if cpu:
                result['controller_cpu_us'] = float(cpu[-1])
        except subprocess.TimeoutExpired:
            pass
        return result
    except subprocess.TimeoutExpired:
        return {'ok': False, 'error': ['timeout']}
    finally:
        if b.poll() is None:
            try:
                b.wait(timeout=5)
            except subprocess.TimeoutExpired:
                b.kill()
                b.wait()


@cli.command('bench_pingpong')
def main(argv=None) -> int:
    ap = cli.ArgumentParser(prog='bench_pingpong', description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('-n', '--steps', type=int, default=5000, help='timed steps per variant')
    ap.add_argument('--warmup', type=int, default=500, help='untimed steps first')
    ap.add_argument('--variants', default=','.join(DEFAULT_VARIANTS),
                    help=f'comma list from {sorted(MATRIX)} (ignored with --wait)')
    ap.add_argument('--wait', choices=WAITS, help='run a single ad-hoc variant with this wait mechanism')
    ap.add_argument('--qos', choices=QOSES, default='reliable')
    ap.add_argument('--depth', type=int, default=10)
    ap.add_argument('--transport', choices=TRANSPORTS, default='DEFAULT')
    ap.add_argument('--domain', type=int, default=0, help='ROS_DOMAIN_ID (default: random 201..230)')
    ap.add_argument('--max-seconds', type=float, default=60.0)
    ap.add_argument('--resend-after', type=float, default=0.2,
                    help='re-publish a step if no answer after this many seconds (best-effort losses)')
    ap.add_argument('--discovery-timeout', type=float, default=20.0)
    ap.add_argument('--role', choices=('plant', 'controller'), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.role == 'controller':
        return run_controller(args)
    if args.role == 'plant':
        import json
        print('RESULT ' + json.dumps(run_plant(args)), flush=True)
        return 0

    if args.wait:
        variants = {f'{args.wait}/{args.qos}/{args.transport}': (args.wait, args.qos, args.transport)}
    else:
        names = [v.strip() for v in args.variants.split(',') if v.strip()]
        unknown = [v for v in names if v not in MATRIX]
        if unknown:
            ap.error(f'unknown variants {unknown}; choose from {sorted(MATRIX)}')
        variants = {v: MATRIX[v] for v in names}

    print(f'bench_pingpong: {args.steps} lock-step round trips per variant (+{args.warmup} warm-up), '
          f'depth {args.depth}, RMW {os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")}, '
          f'discovery {os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")}', flush=True)
    hdr = (f'{"variant":<14} {"wait":<10} {"qos":<12} {"transport":<9} {"steps/s":>9} '
           f'{"p50 us":>8} {"p99 us":>8} {"max us":>9} {"resend":>6} {"A cpu us":>9} {"B cpu us":>9}')
    rows = []
    print(hdr)
    print('-' * len(hdr), flush=True)
    for name, (wait, qos, transport) in variants.items():
        r = run_variant(name, wait, qos, transport, args)
        rows.append((name, r))
        if r.get('ok'):
            print(f'{name:<14} {wait:<10} {qos:<12} {transport:<9} {r["steps_per_s"]:>9.0f} '
                  f'{r["p50_us"]:>8.0f} {r["p99_us"]:>8.0f} {r["max_us"]:>9.0f} {r["resends"]:>6} '
                  f'{r["plant_cpu_us"]:>9.1f} {r.get("controller_cpu_us", float("nan")):>9.1f}', flush=True)
        else:
            print(f'{name:<14} {wait:<10} {qos:<12} {transport:<9} {"FAILED":>9}  {r.get("error")}', flush=True)
    good = [(n, r) for n, r in rows if r.get('ok')]
    if good:
        n, r = max(good, key=lambda nr: nr[1]['steps_per_s'])
        print(f'fastest: {n} at {r["steps_per_s"]:.0f} steps/s')
    # EventsExecutor is experimental in rclpy 7.1.x (occasionally never matches within the
    # discovery timeout): its failures are reported but do not fail the bench.
    fatal = [n for n, r in rows if not r.get('ok') and variants[n][0] != 'events']
    return 0 if good and not fatal else 1


if __name__ == '__main__':
    sys.exit(main())
