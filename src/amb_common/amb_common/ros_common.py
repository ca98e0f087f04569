"""Shared wiring for the toolkit's node shells: QoS, parameters, stamps, clean shutdown.

Only the node modules import this (it needs rclpy); the numerical cores never do.
"""
from __future__ import annotations

import array
import math
import os
import signal
import sys
import threading
import time
from typing import Any, NoReturn

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from amb_common.node_parameters import (INT64_MAX, MASTER_TIMEOUT_PARAMETER, MASTER_TIMEOUT_S, RUN_ID_PARAMETER,
                                       ParameterSpec)
from amb_common.profiles import ProfileError, RigProfile, profile_from_parameters

# Lock-step traffic: reliable, deep enough that a slow subscriber (the recorder) is never overrun
# before the plant's flow control holds the graph back.
STEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The acknowledgements of a flow-controlled reader (amb_balancing.recorder_node's protocol, plant_node's
# recorder_window_steps): std_msgs/UInt64 on the reader's progress topic, READY once it is subscribed, then
# the last step it has taken on every step topic it reads; the latest value reaches a late plant at once.
PROGRESS_READY = 2 ** 64 - 1
PROGRESS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


class StopFlag:
    """Set by SIGINT/SIGTERM; the node loops poll it and shut down cleanly.

    The handler only assigns attributes: it takes no lock.  A threading.Event here deadlocked a recorder for
    good: a second SIGTERM arrived while the first handler was inside Event.set(), and the nested handler
    waited for the Event's lock that its own thread held (found alive 80 min after its test, py-spy showing
    the nested StopFlag._handler frames)."""

    def __init__(self):
        self.requested = False
        self.signum = 0

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else ''

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def _handler(self, signum, _frame) -> None:
        self.signum = signum
        self.requested = True

    def ignore_from_now(self) -> None:
        """The run is over: a stop signal from now on (a harness stopping a node that has ended by itself)
        must neither cut the clean-up short nor turn the exit code into death by signal.  SIG_IGN, not a
        handler: at exit Python resets its handlers to SIG_DFL before the middleware's own teardown (Fast
        DDS joins its threads in C++ static destructors), and a SIGINT there killed a recorder that had closed
        its complete bag (exit -2, "node failed")."""
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, signal.SIG_IGN)

    def __bool__(self) -> bool:
        return self.requested


def init_ros(args=None) -> StopFlag:
    """rclpy.init without rclpy's own signal handlers, and ours installed instead."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    stop.install()
    return stop


def plain_value(value: Any) -> Any:
    """A parameter value as plain Python (rclpy hands arrays over as array.array)."""
    return list(value) if isinstance(value, array.array) else value


def with_changes(params: dict[str, Any], changes) -> dict[str, Any]:
    """``params`` as a parameter request would leave them (for an on-set check before anything changes)."""
    merged = dict(params)
    merged.update({p.name: plain_value(p.value) for p in changes})
    return merged


def all_parameters(node: Node) -> dict[str, Any]:
    """Every parameter the node was given (declared from overrides), flat dotted names -> values."""
    return {name: plain_value(param.value) for name, param in node.get_parameters_by_prefix('').items()}


def declare_defaults(node: Node, defaults: dict[str, Any]) -> None:
    """Declare parameters that the params file may leave out."""
    for name, value in defaults.items():
        if not node.has_parameter(name):
            node.declare_parameter(name, value)


def descriptor(name: str, spec: ParameterSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of a node parameter: type of its default, description, range, read-only."""
    d = ParameterDescriptor(name=name, description=spec.description, read_only=spec.read_only,
                            type=Parameter.Type.from_parameter_value(spec.default).value)
    if spec.range is not None:
        low, high = spec.range
        if isinstance(spec.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        elif isinstance(spec.default, int) and not isinstance(spec.default, bool):
            d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
        else:
            raise TypeError(f'parameter {name!r}: a range needs a float or int default')
    return d


def _as_declared_type(default: Any, value: Any) -> Any:
    """An int given for a float parameter is that float (YAML writes ``2`` for 2.0); lists alike."""
    def number(v):
        return float(v) if isinstance(v, int) and not isinstance(v, bool) else v
    if isinstance(default, float):
        return number(value)
    if isinstance(default, list) and default and isinstance(default[0], float) and isinstance(value, list):
        return [number(v) for v in value]
    return value


def declare_parameters(node: Node, specs: dict[str, ParameterSpec]) -> dict[str, Any]:
    """Declare the node's own parameters with their descriptors; returns their values.

    The nodes declare the rig profile's parameters from the overrides (``--params-file <profile.yaml>``
    holds dozens); such an override of one of ``specs`` was declared without a descriptor, so it is
    declared again here with it.  A value of the wrong type or outside the range raises ProfileError
    naming the parameter (the reason is rclpy's, with the range).
    """
    values = {}
    for name, spec in specs.items():
        described = descriptor(name, spec)
        if node.has_parameter(name):
            value = _as_declared_type(spec.default, plain_value(node.get_parameter(name).value))
            node.undeclare_parameter(name)
        else:
            value = spec.default
        given = Parameter.Type.from_parameter_value(value).value if value is not None else None
        if given != described.type:
            raise ProfileError(name, f'must be of type {type(spec.default).__name__} like its default '
                                     f'{spec.default!r}, got {value!r}')
        try:
            node.declare_parameter(name, value, described, ignore_override=True)
        except InvalidParameterValueException as error:
            raise ProfileError(name, str(error).split('Reason: ', 1)[-1]) from None
        values[name] = plain_value(node.get_parameter(name).value)
    return values


def profile_from_node(node: Node) -> RigProfile:
    """Validate the node's parameters as a rig profile (raises ProfileError naming the parameter)."""
    return profile_from_parameters(all_parameters(node), source=f'parameters of {node.get_name()}')


def step_stamp_ns(step: int, period_ns: int, rate_hz: float) -> int:
    """Simulated time of the step in integer nanoseconds (exact when the period is a whole number of ns)."""
    return step * period_ns if period_ns else round(step * 1e9 / rate_hz)


def stamp(msg_header, step: int, period_ns: int, rate_hz: float) -> None:
    """Header stamp = simulated time of the step (exact in integer nanoseconds)."""
    ns = step_stamp_ns(step, period_ns, rate_hz)
    msg_header.stamp.sec = ns // 1_000_000_000
    msg_header.stamp.nanosec = ns % 1_000_000_000


def exact_period_ns(rate_hz: float) -> int:
    """The control period in ns when it is a whole number of ns, else 0 (then stamps are rounded)."""
    period = 1e9 / rate_hz
    return int(round(period)) if abs(period - round(period)) < 1e-6 else 0


def fail(node: Node | None, message: str, code: int = 2) -> NoReturn:
    """Stop the process with a message naming the problem."""
    if node is not None:
        node.get_logger().fatal(message)
    print(f'error: {message}', file=sys.stderr, flush=True)
    try:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    finally:
        sys.exit(code)


class LockStepSpinner:
    """Waits for lock-step traffic faster than an executor can.

    The subscriptions on the lock-step path ("hot") are taken directly through an rcl wait set: in
    bench/bench_pingpong.py a wait set with take_message runs 2-3x the round trips per second of
    SingleThreadedExecutor.spin_once, which rebuilds its wait set and task list on every call.
    Everything else (services, timers, parameter events, other subscriptions) still goes through an
    executor, at least every ``housekeeping_s``.  Callbacks and their order per subscription are the same
    either way, so results do not depend on which path took a message.

    ``spin_once(timeout, wait_on=[...])`` sleeps on those hot subscriptions only and then also takes, without
    waiting, one message from each other hot one: a node that needs several messages of one step waits for
    the one its sender publishes last and is woken once per step, not once per message.

    The wait set is rclpy's internal binding (pinned rclpy 7.1.6); without it this falls back to the
    executor alone.  ``events=True`` hands everything to rclpy's EventsExecutor instead (one of the variants
    bench/bench_lockstep.py measures).
    """

    def __init__(self, node: Node, hot_subscriptions, housekeeping_s: float = 0.02, events: bool = False):
        from rclpy.executors import SingleThreadedExecutor
        self.events = events
        if events:
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor(context=node.context)
        else:
            self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.hot = list(hot_subscriptions)
        self.housekeeping_s = housekeeping_s
        self._next_housekeeping = 0.0
        self.wait_set = None
        if events:
            return
        try:
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
            self.wait_set = _rclpy.WaitSet(len(self.hot), 0, 0, 0, 0, 0, node.context.handle)
            self.by_pointer = {sub.handle.pointer: sub for sub in self.hot}
        except Exception:
            self.wait_set = None

    def _take_one(self, sub) -> bool:
        got = sub.handle.take_message(sub.msg_type, sub.raw)
        if got is None:
            return False
        sub.callback(got[0])
        return True

    def spin_once(self, timeout_s: float, wait_on=None) -> None:
        if self.wait_set is None:
            self.executor.spin_once(timeout_sec=timeout_s)
            return
        now = time.monotonic()
        if now >= self._next_housekeeping:
            self._next_housekeeping = now + self.housekeeping_s
            self.executor.spin_once(timeout_sec=0.0)
        # wait first and take one message per ready subscription: a take on an empty subscription costs
        # as much as a take that returns a message, and the wait returns at once while data is queued
        waited = self.hot if wait_on is None else wait_on
        ws = self.wait_set
        ws.clear_entities()
        for sub in waited:
            ws.add_subscription(sub.handle)
        ws.wait(int(min(timeout_s, self.housekeeping_s) * 1e9))
        for pointer in ws.get_ready_entities('subscription'):
            self._take_one(self.by_pointer[pointer])
        if wait_on is not None:
            for sub in self.hot:
                if sub not in wait_on:
                    self._take_one(sub)

    def shutdown(self) -> None:
        self.executor.shutdown()


class MatchedPublisher:
    """A publisher whose first message waits until its run's subscriptions have matched it.

    Lock-step topics are volatile: a message published before the writer has matched the reader is
    simply not delivered, and the graph then waits forever for it.  The plant already waits for its
    subscribers before step 0; this covers the answers (the controller's first command, the estimator's
    first estimate).  ``subscribers``: how many to wait for -- the harness tells each node per topic
    (``run_subscribers``, :func:`run_subscribers`; waiting for one let a recorder that matched first take
    the command the plant never got); a node started by hand waits for one.  Matching happens in the DDS
    threads, so a short sleep loop is enough; after the first match nothing is checked any more.
    """

    def __init__(self, publisher, timeout_s: float = 60.0, subscribers: int = 1):
        self.publisher = publisher
        self.timeout_s = timeout_s
        self.subscribers = int(subscribers)
        self.matched = self.subscribers <= 0

    def publish(self, msg) -> None:
        if not self.matched:
            deadline = time.monotonic() + self.timeout_s
            while self.publisher.get_subscription_count() < self.subscribers and time.monotonic() < deadline:
                time.sleep(0.001)
            self.matched = True
        self.publisher.publish(msg)


class _NeverByExecutor(CallbackGroup):
    """A callback group whose entities no executor takes: their owner polls them itself."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


class DeferredService:
    """A service whose requests are answered later, when the work they start is done.

    A long procedure (a balancing run) runs in the node's own loop, which spins the executor while it
    waits for the graph; a service callback cannot wait for it without blocking that loop, and an
    awaiting coroutine callback would be resumed on every ``spin_once`` instead of the wait set being
    served (rclpy 7.1.6).  So the executor never takes these requests: :meth:`take` polls them and
    :meth:`answer` sends each response with its request's header, whenever it is ready.
    """

    def __init__(self, node: Node, srv_type, name: str):
        self.srv_type = srv_type
        self.service = node.create_service(srv_type, name, self._not_called, callback_group=_NeverByExecutor())

    @staticmethod
    def _not_called(request, response):
        raise RuntimeError('DeferredService requests are taken with take()')

    def take(self) -> list:
        """Every (request, header) that has arrived, oldest first."""
        taken = []
        while True:
            with self.service.handle:
                request, header = self.service.handle.service_take_request(self.srv_type.Request) or (None, None)
            if header is None:
                return taken
            taken.append((request, header))

    def answer(self, header, response) -> None:
        self.service.send_response(response, header)


def run_subscribers(params: dict[str, Any], topic: str | None = None, default: int = 1):
    """The ``run_subscribers`` parameter (``['topic:count', ...]``, given by amb_common.harness): how many
    subscriptions of the node's run each of its topics has.  With ``topic``: that topic's count
    (``default`` when the node was started by hand); else the whole mapping.  ProfileError names it."""
    counts: dict[str, int] = {}
    for entry in params.get('run_subscribers', []) or []:
        name, sep, count = str(entry).rpartition(':')
        if not sep or not name or not count.isdigit():
            raise ProfileError('run_subscribers', f"entries must be 'topic:count', got {entry!r}")
        counts[name] = int(count)
    if topic is None:
        return counts
    return counts.get(topic, default) if counts else default


class TimeMasterWatch:
    """Whether the run's time master (the publisher of ``amb/displacement``, the plant) is there.

    A node started by hand spins forever once its plant has gone; with this it stops
    ``master_timeout_s`` of wall time after the last publisher disappeared (never before one was seen).
    Two publishers at once are two plants in one namespace: :meth:`poll` raises ProfileError naming them
    (the run clashes with another; nothing it computes could be trusted).  The graph is asked at most
    every ``period_s``.
    """

    def __init__(self, node: Node, timeout_s: float, topic: str = 'amb/displacement', period_s: float = 0.2):
        self.node = node
        self.timeout_s = float(timeout_s)
        self.topic = topic
        self.period_s = period_s
        self.seen = False
        self.last_seen = time.monotonic()
        self._next = 0.0

    def poll(self) -> str:
        """'' while all is well; why to stop once the master has been gone for ``timeout_s``."""
        now = time.monotonic()
        if now < self._next or self.timeout_s <= 0.0:
            return ''
        self._next = now + self.period_s
        count = self.node.count_publishers(self.topic)
        if count > 1:
            who = ', '.join(f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                            for i in self.node.get_publishers_info_by_topic(self.node.resolve_topic_name(self.topic)))
            raise ProfileError('run_id', f'run clash: {count} time masters publish '
                                         f'{self.node.resolve_topic_name(self.topic)} ({who})')
        if count:
            self.seen = True
            self.last_seen = now
            return ''
        if self.seen and now - self.last_seen > self.timeout_s:
            return f'time master gone: no publisher of {self.topic} for {self.timeout_s:g} s'
        return ''


TEARDOWN_TIMEOUT_S = 20      # run_node: the middleware's teardown after the node's files are closed, at most


def arm_teardown_watchdog(timeout_s: float) -> None:
    """SIGALRM in ``timeout_s`` with its default action (the kernel ends the process), from the main thread.

    Armed once the node's results are written: a middleware teardown that hangs (Fast DDS joins its threads in
    C++ static destructors, after Python has finalised, where no Python code runs) must not leave an orphan that
    never exits (seen once under load: a node of a SIGKILLed run_scenario still alive after 60 s).  Its exit is
    then death by SIGALRM, which the harness reports as a node failure."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.alarm(max(1, int(math.ceil(timeout_s))))


def run_node(node_class, args=None) -> int:
    """``main()`` of every node shell: init without rclpy's signal handlers, build, run, close, shut down.

    ``node_class(stop)`` builds the node; its ``run()`` returns the exit code; an optional ``close()``
    releases what ``run()`` used (spinners, files) before the node is destroyed.  Our own SIGINT/SIGTERM
    handler (:class:`StopFlag`) lets the loops drain and write their results; a context shut down from
    outside ends the run like a signal.  Once ``close()`` has returned, the rest of the process' life is
    bounded by :data:`TEARDOWN_TIMEOUT_S` (:func:`arm_teardown_watchdog`).
    """
    stop = init_ros(args)
    node = None
    try:
        node = node_class(stop)
        return node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        stop.ignore_from_now()
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            arm_teardown_watchdog(TEARDOWN_TIMEOUT_S)
            shutdown(node)
        else:
            arm_teardown_watchdog(TEARDOWN_TIMEOUT_S)
            if rclpy.ok():
                rclpy.shutdown()


def shutdown(node: Node) -> None:
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


__all__ = ['STEP_QOS', 'EVENT_QOS', 'INT64_MAX', 'StopFlag', 'LockStepSpinner', 'MatchedPublisher', 'DeferredService',
           'TimeMasterWatch', 'run_subscribers', 'MASTER_TIMEOUT_S', 'ParameterSpec', 'RUN_ID_PARAMETER',
           'MASTER_TIMEOUT_PARAMETER', 'PROGRESS_READY', 'PROGRESS_QOS', 'descriptor',
           'init_ros', 'all_parameters', 'declare_defaults', 'declare_parameters', 'plain_value', 'with_changes',
           'profile_from_node', 'run_node', 'stamp', 'step_stamp_ns', 'exact_period_ns', 'fail', 'shutdown',
           'TEARDOWN_TIMEOUT_S', 'arm_teardown_watchdog',
           'ProfileError']
