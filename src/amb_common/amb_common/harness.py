"""One graph harness: run a scenario's nodes as processes and talk to the running graph.

Modelled on nav2_simple_commander's ``BasicNavigator``: one object, :class:`GraphHarness`, owns everything
that talks to the running system (parameter files, processes, readiness, the wait for the end, stopping,
the results), and the tools are thin scripts over it (``run_scenario``, speed_ramp's graph mode,
``compare_suppression --graph``, sensitivity_sweep's graph blocks, ``balance_scenario --graph``)::

    graph = GraphHarness(scenario, run_dir, bag='runs/x', overrides={'controller_node': {...}})
    try:
        graph.start()                 # parameter files, one process (and process group) per node
        graph.wait_until_ready()      # every node in the ROS graph with its publishers and subscriptions
        graph.wait_until_done()       # the plant, the time master, exits at the end of the scenario
    finally:
        graph.stop()                  # SIGINT, then SIGTERM, SIGKILL after grace periods, per process group
    result = graph.result()           # exit codes, plant and recorder summaries, the outcome
    data = result.bag_by_step()       # the bag read back, aligned by step

or simply ``result = run(scenario, run_dir, bag=...)``.

Isolation (two runs on one ROS_DOMAIN_ID).  Every run has a run id (``RunResult.run_id``); its nodes run
in the namespace ``/<run id>`` (every AMB topic is relative, docs/CONVENTIONS.md; ``/clock`` is remapped
into the namespace), so a plant only ever sees its own run's controller and recorder and vice versa.  The
run id is claimed with a lock file per ROS domain for the run's life (amb_common.run_claim): a second run
with the same id refuses to start with a message naming the clash (:class:`RunClash`); a node started by
hand into a run's namespace is refused by the plant's start gate and by the answering nodes (two
publishers of a time master's topic).  The bag's topic names do not change (the recorder stores them as given).

Readiness comes from the ROS graph only, never from log text: a node of the harness' own (a separate rclpy
context, no publishers or subscriptions of its own) waits until every expected node name is present in the
run's namespace and every expected publisher and subscription is there (``count_publishers`` /
``count_subscribers``).  The lock-step start itself needs *matched* endpoints, which only the endpoints'
owners can see: each node gets ``run_subscribers`` (``topic:count`` per topic it publishes on the
lock-step path) and its first message waits for that many matched subscriptions (the plant's start gate,
ros_common.MatchedPublisher), so every node can be started at once.

Signals: while a harness runs, SIGINT and SIGTERM to this process stop every node it started (the plant
first, so it writes its summary; the recorder last, so it drains and closes the bag with its
metadata.yaml); the result's outcome is then ``interrupted`` and :func:`interrupted_exit_code` gives
128 + the signal number (130, 143).

Nodes (:func:`known_nodes`): this layer names no node.  Each package that has graph nodes declares them
in the ament index (resource type ``amb_graph_nodes``; its ``graph_nodes`` module lists one
:class:`NodeSpec` per executable: package, node name, role, endpoints, the parameters a scenario gives it).
The run's time master (the plant) starts last and stops first; its recorder starts first and stops last.

Outcome (:func:`classify`): ``levitated``, ``touched down``, ``diverged``, ``deadline missed``, ``tripped``,
``node failed`` or ``interrupted``, and whether the scenario's ``expect`` section accepts it; the exit
code follows (``EXIT_*``, docs/RUN_REPORT.md).  In real-time mode a controller that dies during the run is
the plant's to answer (its watchdog trips it, ``trip_after_periods``); the run goes on, recorded, to ``tripped``.
"""
from __future__ import annotations

import functools
import importlib
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import threading
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import yaml

from amb_common.cli import EXIT_USAGE
from amb_common.profiles import ProfileError, load_profile, profile_to_parameters, resolve_profile_path
from amb_common.run_claim import DomainClaim, RunClash, claim_run_id
from amb_common.scenario import EXPECT_DEFAULTS, Scenario

STEP_TOPICS = ('amb/rotor_angle', 'amb/displacement', 'amb/coil_currents', 'amb/true_displacement',
               'amb/current_command')
RECORDED_TOPICS = STEP_TOPICS + ('amb/plant_events', 'amb/controller_status', 'amb/speed_estimate',
                                 'amb/balancing_result', '/clock')     # bag_io.DEFAULT_TOPICS, without rosbags

# exit codes of the tools over the harness (docs/RUN_REPORT.md); interrupted: 128 + signal number
EXIT_OK = 0               # the outcome the scenario expects (by default: levitated)
EXIT_OUTCOME = 1          # the run ended, but not as the scenario expects (touched down, diverged, deadline missed,
#                           tripped)
# EXIT_USAGE (2, amb_common.cli): a bad parameter or key, or a run-id clash: nothing was started
EXIT_NODE_FAILED = 3      # a node failed (or the run hit its wall-clock limit, or the bag is incomplete)
OUTCOMES = ('levitated', 'touched down', 'diverged', 'deadline missed', 'tripped', 'node failed', 'interrupted')

_RUN_ID = re.compile(r'^[A-Za-z][A-Za-z0-9_]{0,62}$')


# ------------------------------------------------------------------------------------------ the nodes
TIME_MASTER = 'time master'   # the plant: started last, stopped first; its exit is the end of the run
RECORDER = 'recorder'         # started first, stopped last (it drains and closes the bag)
NODE_RESOURCE = 'amb_graph_nodes'     # ament index resource type of the node registry (known_nodes)
SUMMARY_FILES = {TIME_MASTER: 'plant_summary.json', RECORDER: 'recorder_summary.json'}   # in the run dir


def _no_topics(params: Mapping[str, Any]) -> tuple[str, ...]:
    return ()


def _no_parameters(scenario: Scenario, run_dir: Path, bag: str | None) -> dict:
    return {}


@dataclass(frozen=True)
class NodeSpec:
    """What the harness knows of one executable: where it is, the name it gives itself, its role, where it
    acknowledges the steps it has taken if the plant must not outrun it (``progress_topic``), and three
    functions of the package that owns the node: its subscriptions and publications for its parameters
    (the readiness check and ``run_subscribers`` are about them) and the parameters a scenario gives it
    (``scenario_parameters(scenario, run_dir, bag)``, before the run's own and the caller's overrides)."""
    executable: str
    package: str
    node_name: str
    progress_topic: str = ''
    role: str = ''                     # TIME_MASTER, RECORDER or ''
    subscriptions: Callable[[Mapping[str, Any]], tuple[str, ...]] = _no_topics
    publications: Callable[[Mapping[str, Any]], tuple[str, ...]] = _no_topics
    scenario_parameters: Callable[[Scenario, Path, 'str | None'], dict] = _no_parameters


@functools.lru_cache(maxsize=1)
def known_nodes() -> dict[str, NodeSpec]:
    """The node registry: every package that has graph nodes declares them, and this layer names none.

    A package registers with an ament index resource of type ``amb_graph_nodes`` named after it (setup.py
    installs ``resource/amb_graph_nodes/<package>``); the resource's text is the module that defines the
    package's ``GRAPH_NODES`` (a tuple of :class:`NodeSpec`).  Exactly one node has the role TIME_MASTER.
    """
    from ament_index_python.resources import get_resource, get_resources
    specs: dict[str, NodeSpec] = {}
    for package in sorted(get_resources(NODE_RESOURCE)):
        module = importlib.import_module(get_resource(NODE_RESOURCE, package)[0].strip())
        for spec in module.GRAPH_NODES:
            first = specs.get(spec.executable)
            if first is not None:
                raise RuntimeError(f'{NODE_RESOURCE}: {spec.executable} is registered by {first.package} and '
                                   f'{spec.package}')
            specs[spec.executable] = spec
    masters = [s.executable for s in specs.values() if s.role == TIME_MASTER]
    if len(masters) != 1:
        raise RuntimeError(f'{NODE_RESOURCE}: the registered nodes need exactly one {TIME_MASTER}, found {masters} '
                           '(source env.sh, or build the workspace with colcon)')
    return specs


def node_with_role(role: str) -> NodeSpec:
    """The registered node of ``role`` (TIME_MASTER, RECORDER)."""
    found = [s for s in known_nodes().values() if s.role == role]
    if not found:
        raise RuntimeError(f'{NODE_RESOURCE}: no registered node has the role {role!r}')
    return found[0]


def summary_path(run_dir: Path, role: str) -> Path:
    """Where the node of ``role`` writes its summary in a run's directory (the harness reads it back)."""
    return Path(run_dir) / SUMMARY_FILES[role]


def profile_parameters(scenario: Scenario) -> dict:
    """The scenario's rig profile as flat node parameters (what the plant and the controller start from)."""
    return profile_to_parameters(load_profile(resolve_profile_path(scenario.profile)))


def find_executable(package: str, executable: str) -> str:
    """Absolute path of a package's executable, as ``ros2 run`` would find it."""
    try:
        from ament_index_python.packages import get_package_prefix
        candidate = os.path.join(get_package_prefix(package), 'lib', package, executable)
        if os.access(candidate, os.X_OK):
            return candidate
    except Exception:
        pass
    found = shutil.which(executable)
    if found:
        return found
    raise FileNotFoundError(f'executable {executable!r} of package {package!r} not found '
                            '(source env.sh, or build the workspace with colcon)')


def write_params(path, params: Mapping[str, Any]):
    """A ROS parameter file for ``params`` (flat dotted names), under '/**'; returns the path."""
    clean = {k: v for k, v in params.items() if not (isinstance(v, list) and not v)}
    nested: dict = {}
    for name, value in clean.items():
        parts = name.split('.')
        cursor = nested
        for part in parts[:-1]:
            cursor = cursor.setdefault(part, {})
        cursor[parts[-1]] = value
    with open(path, 'w', encoding='utf-8') as stream:
        # '/**' so the file applies whatever name (and namespace) the node gives itself
        yaml.safe_dump({'/**': {'ros__parameters': nested}}, stream, sort_keys=True)
    return path


def new_run_id() -> str:
    return 'amb_' + uuid.uuid4().hex[:10]


def check_run_id(run_id: str) -> str:
    if not isinstance(run_id, str) or not _RUN_ID.match(run_id):
        raise ProfileError('run_id', f'must be a letter then letters, digits or _ (a ROS namespace token, at most '
                                     f'63 characters), got {run_id!r}')
    return run_id


# ---------------------------------------------------------------------------------------- results
class GraphRunError(RuntimeError):
    """A graph run did not end as its scenario expects; ``result`` is the :class:`RunResult`."""

    def __init__(self, message: str, result: 'RunResult'):
        super().__init__(message)
        self.result = result


class GraphInterrupted(GraphRunError):
    """SIGINT or SIGTERM stopped a graph run; ``exit_code`` is 128 + the signal number."""

    @property
    def exit_code(self) -> int:
        return self.result.exit_code


@dataclass
class RunResult:
    run_id: str
    namespace: str
    run_dir: str
    bag: str | None
    exit_codes: dict[str, int]
    summary: dict[str, Any]             # the plant's (plant_summary.json); {} if it wrote none
    recorder: dict[str, Any]            # the recorder's (recorder_summary.json); {} without a bag
    wall_time_s: float
    ready_after_s: float | None         # wall time from the first start to readiness (None: never ready)
    outcome: str                        # one of OUTCOMES
    reason: str                         # why, in words
    expected: bool                      # the scenario's ``expect`` accepts the outcome
    exit_code: int
    failed_node: str | None = None
    signal: str | None = None
    events: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.exit_code == EXIT_OK

    @property
    def interrupted(self) -> bool:
        return self.outcome == 'interrupted'

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out['ok'] = self.ok
        return out

    def outcome_line(self) -> str:
        verdict = 'as expected' if self.expected else 'NOT as expected'
        return f'outcome: {self.outcome} ({self.reason}; {verdict}; exit code {self.exit_code})'

    def check(self) -> 'RunResult':
        """This result, or :class:`GraphInterrupted` / :class:`GraphRunError` if the run did not succeed."""
        if self.interrupted:
            raise GraphInterrupted(f'graph run {self.run_id} interrupted by {self.signal}', self)
        if not self.ok:
            where = f' (logs in {self.run_dir})' if self.outcome == 'node failed' else ''
            raise GraphRunError(f'graph run {self.run_id}: {self.outcome}: {self.reason}{where}', self)
        return self

    def bag_by_step(self, topics: Sequence[str] = STEP_TOPICS[:3]):
        """The recorded bag, every topic's rows at the steps all ``topics`` have (bag_io.read_by_step)."""
        if not self.bag:
            raise ValueError(f'graph run {self.run_id} recorded no bag')
        from amb_common.bag_io import read_by_step
        return read_by_step(self.bag, topics)


def interrupted_exit_code(signal_name: str | None) -> int:
    try:
        return 128 + int(signal.Signals[signal_name or 'SIGINT'])
    except KeyError:
        return 128 + int(signal.SIGINT)


def expectations(scenario: Scenario) -> dict[str, Any]:
    return {**EXPECT_DEFAULTS, **(getattr(scenario, 'expect', None) or {})}


def classify(summary: Mapping[str, Any], expect: Mapping[str, Any], *, failed: str | None = None,
             interrupted: str | None = None, initial_state: str = 'resting') -> tuple[str, str, bool]:
    """(outcome, reason, expected) of a run from the plant's summary.

    ``failed``: why a node failed (its name and exit code), if one did; ``interrupted``: the signal that
    stopped the run.  Precedence: interrupted, node failed, tripped (real-time mode: the controller was silent
    for the plant's ``trip_after_periods``, the drive switched off; never expected), deadline missed (the cause
    of what follows; counted up to a trip), diverged, touched down, levitated.  A touchdown counts from any
    state once the rotor had been levitated (after ``liftoff_time_s``, or from a centred start); a rotor that
    never lifted off is 'touched down' as well.  ``expect`` (the scenario's,
    :data:`amb_common.scenario.EXPECT_DEFAULTS`) says which outcome is wanted: ``touchdown`` and ``divergence``
    true make that outcome the expected one (and its absence a failure).
    """
    expect = {**EXPECT_DEFAULTS, **dict(expect)}
    if interrupted:
        return 'interrupted', f'stopped by {interrupted}', False
    if failed:
        return 'node failed', failed, False
    if not summary:
        return 'node failed', 'plant_node wrote no summary', False
    if summary.get('interrupted'):
        return 'node failed', f'plant_node stopped early ({summary.get("stop_signal") or "no signal"})', False
    want_touchdown, want_divergence = bool(expect['touchdown']), bool(expect['divergence'])
    touchdowns = _touchdowns(summary)
    rate = summary.get('deadline_miss_rate')
    if summary.get('realtime') and summary.get('tripped'):
        after = f'; then {touchdowns} touchdown(s)' if touchdowns else ''
        return ('tripped', f'the last command held {summary.get("trip_after_periods")} periods without a new one, '
                f'then the plant tripped at step {summary.get("trip_step")} (coil currents zero; '
                f'{summary.get("deadline_misses")} deadline(s) missed before){after}', False)
    if summary.get('realtime') and rate is not None and rate > float(expect['max_deadline_miss_rate']):
        # first: missed commands are the cause of whatever the rotor did next
        after = f'; then {touchdowns} touchdown(s)' if touchdowns else ''
        return ('deadline missed', f'{summary.get("deadline_misses")} of {summary.get("steps")} steps without their '
                f'command by the deadline ({rate:.2%} > {float(expect["max_deadline_miss_rate"]):.2%}){after}', False)
    if summary.get('diverged'):
        return 'diverged', summary.get('divergence_reason') or 'the plant\'s divergence guard ended the run', \
            want_divergence
    never_lifted = initial_state == 'resting' and summary.get('liftoff_time_s') is None
    if touchdowns or never_lifted:
        if never_lifted:
            why = 'the rotor never lifted off the backup bearings'
        else:
            first = (summary.get('touchdown_events') or [[None]])[0][0]
            period = summary['sim_time_s'] / summary['steps'] if summary.get('steps') else None
            at = '' if first is None or period is None else f', first at {first * period:.4f} s'
            why = f'{touchdowns} touchdown(s) after levitating{at}'
        return 'touched down', why, want_touchdown and not want_divergence
    lifted = summary.get('liftoff_time_s')
    why = 'levitated throughout' if lifted is None else f'lifted off at {lifted * 1e3:.1f} ms, no touchdown after'
    if want_touchdown or want_divergence:
        return 'levitated', why + ' (the scenario expects ' + ('a touchdown' if want_touchdown else
                                                               'divergence') + ')', False
    return 'levitated', why, True


def _touchdowns(summary: Mapping[str, Any]) -> int:
    """Touchdowns after the rotor was levitated, whichever count the plant's summary has."""
    if summary.get('touchdowns') is not None:
        return int(summary['touchdowns'])
    return int(summary.get('touchdowns_after_liftoff') or 0)


# ----------------------------------------------------------------------------------------- processes
class NodeProcess:
    """One node, its own process group, its log file."""

    def __init__(self, name: str, argv: list[str], log_path: Path, env: dict):
        self.name = name
        self.log_path = log_path
        self.log = open(log_path, 'w', encoding='utf-8')
        self.proc = subprocess.Popen(argv, stdout=self.log, stderr=subprocess.STDOUT, env=env,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    def poll(self) -> int | None:
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def close(self) -> int:
        code = self.proc.wait()
        if not self.log.closed:
            self.log.close()
        return code

    def last_line(self) -> str:
        """The node's last log line (for the report of a failed node; never used for readiness)."""
        try:
            lines = [line.strip() for line in self.log_path.read_text(errors='replace').splitlines() if line.strip()]
        except OSError:
            return ''
        return lines[-1] if lines else ''


def stop_processes(processes: Sequence[NodeProcess], grace_s: float = 10.0) -> dict[str, int]:
    """SIGINT to every process group at once, SIGTERM after ``grace_s``, SIGKILL 5 s later; exit codes."""
    for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        running = [p for p in processes if p.poll() is None]
        if not running:
            break
        for p in running:
            p.signal(sig)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and any(p.poll() is None for p in running):
            time.sleep(0.02)
    return {p.name: p.close() for p in processes}


class _SignalTrap:
    """SIGINT/SIGTERM to this process while a harness runs: remember it; the harness' loops stop the run."""

    def __init__(self):
        self.signal_name: str | None = None
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handler)

    def _handler(self, signum, _frame) -> None:
        if self.signal_name is None:
            self.signal_name = signal.Signals(signum).name

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}


class _Stop(Exception):
    """Internal: a wait ended early (signal, failed node, timeout); the harness stops the run."""


# -------------------------------------------------------------------------------------------- graph
class GraphWatcher:
    """A node of the harness' own (own rclpy context, no endpoints): what the ROS graph shows."""

    def __init__(self, name: str = ''):
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        self._rclpy = rclpy
        self.context = Context()
        domain = os.environ.get('ROS_DOMAIN_ID')
        rclpy.init(context=self.context, domain_id=int(domain) if domain else None,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name or f'amb_harness_{uuid.uuid4().hex[:8]}', context=self.context,
                                      start_parameter_services=False, enable_rosout=False)

    def nodes_in(self, namespace: str) -> list[str]:
        ns = namespace.rstrip('/') or '/'
        return sorted(name for name, node_ns in self.node.get_node_names_and_namespaces()
                      if (node_ns.rstrip('/') or '/') == ns)

    def publishers(self, topic: str) -> int:
        return self.node.count_publishers(topic)

    def subscribers(self, topic: str) -> int:
        return self.node.count_subscribers(topic)

    def missing(self, names: Sequence[str] = (), namespace: str = '/', publishers: Mapping[str, int] | None = None,
                subscribers: Mapping[str, int] | None = None) -> list[str]:
        """What the graph does not show yet: nodes of ``names`` in ``namespace``, and at least the given number
        of publishers / subscriptions per (fully qualified) topic; [] once everything is there."""
        present = set(self.nodes_in(namespace))
        out = [f'node {namespace.rstrip("/")}/{n}' for n in sorted(set(names) - present)]
        for what, counts, count in (('publishers', publishers, self.publishers),
                                    ('subscriptions', subscribers, self.subscribers)):
            for topic, needed in (counts or {}).items():
                have = count(topic)
                if have < needed:
                    out.append(f'{topic} ({have}/{needed} {what})')
        return out

    def wait_for(self, names: Sequence[str] = (), namespace: str = '/', publishers: Mapping[str, int] | None = None,
                 subscribers: Mapping[str, int] | None = None, timeout_s: float = 30.0) -> list[str]:
        """Wait until :meth:`missing` is empty (returns []) or ``timeout_s`` passed (returns what is missing)."""
        deadline = time.monotonic() + timeout_s
        while True:
            missing = self.missing(names, namespace, publishers, subscribers)
            if not missing or time.monotonic() > deadline:
                return missing
            time.sleep(0.05)

    def close(self) -> None:
        try:
            self.node.destroy_node()
        finally:
            if self.context.ok():
                self._rclpy.shutdown(context=self.context)


def _fq(namespace: str, topic: str) -> str:
    """A node's topic name as the graph shows it: relative names in the run's namespace, /clock remapped there."""
    if topic == '/clock' or not topic.startswith('/'):
        return f'{namespace}/{topic.lstrip("/")}'
    return topic


class GraphHarness:
    """A scenario's graph: start it, see it ready, wait for its end, stop it, hand back the results."""

    def __init__(self, scenario: Scenario, run_dir: str | Path, *, bag: str | None = None,
                 overrides: Mapping[str, Mapping[str, Any]] | None = None, run_id: str | None = None,
                 startup_timeout_s: float = 120.0, stop_grace_s: float = 10.0):
        self.scenario = scenario
        self.run_dir = Path(run_dir)
        self.bag = str(bag) if bag else None
        self.overrides = {k: dict(v) for k, v in (overrides or {}).items()}
        self.run_id = check_run_id(run_id) if run_id else new_run_id()
        self.namespace = '/' + self.run_id
        self.startup_timeout_s = float(startup_timeout_s)
        self.stop_grace_s = float(stop_grace_s)
        self.processes: list[NodeProcess] = []
        self.exit_codes: dict[str, int] = {}
        self.failed: str | None = None
        self.failed_node: str | None = None
        self.ready_after_s: float | None = None
        self._plan = self._plan_nodes()
        self._roles = {spec.executable: spec.role for spec, _ in self._plan}
        self._trap = _SignalTrap()
        self._watcher: GraphWatcher | None = None
        self._lock: DomainClaim | None = None
        self._t0: float | None = None
        self._stopped = False
        self._wall_time_s = 0.0

    # -------------------------------------------------------------------------------- the plan
    def _plan_nodes(self) -> list[tuple[NodeSpec, dict]]:
        """(spec, parameters) of every node, in start order: the recorder first, the plant last."""
        sc = self.scenario
        if self.bag and os.path.exists(self.bag):
            raise ProfileError('--bag', f'{self.bag} exists already; choose a new directory (bags are never '
                                        'overwritten)')
        known = known_nodes()
        master = node_with_role(TIME_MASTER)
        names = [n for n in sc.nodes if n != master.executable]
        if self.bag and not any(known[n].role == RECORDER for n in names if n in known):
            names.insert(0, node_with_role(RECORDER).executable)
        plan: list[tuple[NodeSpec, dict]] = []
        for name in names:
            spec = known.get(name)
            if spec is None:
                raise ProfileError('scenario.nodes', f'unknown node executable {name!r} (known: {sorted(known)})')
            plan.append((spec, spec.scenario_parameters(sc, self.run_dir, self.bag)))
        for n, extra in enumerate(sc.extra_nodes):
            if not isinstance(extra, Mapping) or not extra.get('executable') or not extra.get('package'):
                raise ProfileError(f'scenario.extra_nodes[{n}]', 'must be a mapping {package, executable, parameters}')
            spec = known.get(extra['executable']) or NodeSpec(str(extra['executable']), str(extra['package']), '')
            plan.append((spec, dict(extra.get('parameters', {}) or {})))
        plan.append((master, master.scenario_parameters(sc, self.run_dir, self.bag)))
        seen = set()
        for spec, params in plan:
            if spec.executable in seen:
                raise ProfileError('scenario.extra_nodes', f'{spec.executable} is started twice')
            seen.add(spec.executable)
            params.update(self.overrides.get(spec.executable, {}))
        unknown = sorted(set(self.overrides) - seen)
        if unknown:
            raise ProfileError('overrides', f'no node {unknown[0]!r} in this run (nodes: {sorted(seen)})')
        readers = [spec.progress_topic for spec, params in plan if spec.progress_topic and not params.get('bag')]
        if readers:
            # the plant waits for every reader that must not miss a step (the recorder, balancing_node); stay
            # inside the publishers' KEEP_LAST history (ros_common.STEP_QOS depth 1000): a reliable writer
            # overwrites samples a reader has not taken once its history is full
            plant = plan[-1][1]
            plant.setdefault('recorder_window_steps', 800)
            plant['progress_topics'] = readers
        # the run's own parameters: its id, and per topic how many of its subscriptions a publisher waits for
        subscribers = self.expected_subscribers(plan)
        for spec, params in plan:
            params['run_id'] = self.run_id
            params['run_subscribers'] = [f'{t}:{subscribers.get(t, 0)}' for t in spec.publications(params)]
        return plan

    @staticmethod
    def expected_subscribers(plan) -> dict[str, int]:
        counts: dict[str, int] = {}
        for spec, params in plan:
            for topic in spec.subscriptions(params):
                counts[topic] = counts.get(topic, 0) + 1
        return counts

    def expected_endpoints(self) -> tuple[set[str], dict[str, int], dict[str, int]]:
        """(node names, publishers per topic, subscribers per topic) readiness waits for (fully qualified)."""
        names = {spec.node_name for spec, _ in self._plan if spec.node_name}
        pubs: dict[str, int] = {}
        subs: dict[str, int] = {}
        for spec, params in self._plan:
            for topic in spec.publications(params):
                pubs[_fq(self.namespace, topic)] = pubs.get(_fq(self.namespace, topic), 0) + 1
            for topic in spec.subscriptions(params):
                subs[_fq(self.namespace, topic)] = subs.get(_fq(self.namespace, topic), 0) + 1
        return names, pubs, subs

    def node_parameters(self, executable: str) -> dict:
        for spec, params in self._plan:
            if spec.executable == executable:
                return params
        raise KeyError(executable)

    # ---------------------------------------------------------------------------------- running
    def start(self) -> None:
        """Claim the run id, write the parameter files, start every node (own process group each)."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._lock = claim_run_id(self.run_id)
        self._trap.install()
        env = dict(os.environ)
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', env['ROS_AUTOMATIC_DISCOVERY_RANGE'])
        env.setdefault('PYTHONUNBUFFERED', '1')
        env['AMB_RUN_ID'] = self.run_id          # lets anyone find the run's processes (/proc/<pid>/environ)
        # a node outlives a harness killed with SIGKILL only until it notices: SIGTERM on the parent's death
        prefix = ['setpriv', '--pdeathsig', 'TERM', '--'] if shutil.which('setpriv') else []
        self._t0 = time.monotonic()
        try:
            self._watcher = GraphWatcher()
            for spec, params in self._plan:
                self._check_signal()
                params_file = write_params(self.run_dir / f'{spec.executable}.params.yaml', params)
                argv = prefix + [find_executable(spec.package, spec.executable), '--ros-args',
                                 '-r', f'__ns:={self.namespace}', '-r', f'/clock:={self.namespace}/clock',
                                 '--params-file', str(params_file)]
                self.processes.append(NodeProcess(spec.executable, argv, self.run_dir / f'{spec.executable}.log', env))
        except _Stop:
            self.stop()
        except BaseException:
            self.stop()
            raise

    @property
    def plant(self) -> NodeProcess:
        return self.processes[-1]         # started last (the plan's order)

    def _check_signal(self) -> None:
        if self._trap.signal_name:
            raise _Stop()

    @property
    def realtime(self) -> bool:
        return bool(self.scenario.plant.get('realtime', False))

    def _check_nodes(self, during: str) -> None:
        """A node that exited non-zero fails the run; during start-up, any node that exited does.  The plant's
        exit is the end of the run: its code is judged with its summary (:meth:`result`).  In real-time mode a
        node other than the plant and the recorder that dies during the run (a controller, SIGKILLed say) is
        the plant's to handle, as on a rig: its watchdog holds the last command, then trips, and the run goes
        on to its end, recorded (the exit code is judged with the plant's summary)."""
        for proc in self.processes:
            code = proc.poll()
            if code is None or proc.name in self.exit_codes or proc is self.plant:
                continue
            self.exit_codes[proc.name] = code
            if during != 'start-up' and self.realtime and proc.name != 'recorder_node':
                continue
            if code != 0 or during == 'start-up':
                last = proc.last_line()
                self.failed_node = proc.name
                self.failed = f'{proc.name} exited with code {code} during {during}' + (f': {last}' if last else '')
                raise _Stop()

    def wait_until_ready(self, timeout_s: float | None = None) -> bool:
        """Until every node is in the graph with its endpoints (True), or the plant is already done (True).

        A node that exits during start-up fails the run, named; so does a node that never appears within
        ``timeout_s`` (default: the harness' ``startup_timeout_s``), or a foreign node in the run's namespace.
        """
        timeout_s = self.startup_timeout_s if timeout_s is None else timeout_s
        names, pubs, subs = self.expected_endpoints()
        deadline = time.monotonic() + timeout_s
        w = self._watcher
        try:
            while True:
                self._check_signal()
                if self.plant.poll() is not None:   # a short run may end before the graph shows every node
                    return True
                self._check_nodes('start-up')
                present = w.nodes_in(self.namespace)
                foreign = [n for n in present if n not in names]
                if foreign and all(spec.node_name for spec, _ in self._plan):
                    self.failed = (f'run clash: node(s) {", ".join(foreign)} in {self.namespace} were not started '
                                   f'by this run')
                    raise _Stop()
                missing = w.missing(names, self.namespace, pubs, subs)
                if not missing:
                    self.ready_after_s = time.monotonic() - self._t0
                    return True
                if time.monotonic() > deadline:
                    self.failed = f'not ready after {timeout_s:.0f} s: missing {", ".join(missing)}'
                    absent = sorted(names - set(present))
                    self.failed_node = next((spec.executable for spec, _ in self._plan if spec.node_name in absent),
                                            None)
                    raise _Stop()
                time.sleep(0.05)
        except _Stop:
            self.stop()
            return False

    def is_done(self) -> bool:
        return self.plant.poll() is not None

    def wait_until_done(self, timeout_s: float | None = None) -> bool:
        """Until the plant exits (True); False if a node failed, ``timeout_s`` (wall) passed or a signal came."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        try:
            while not self.is_done():
                self._check_signal()
                self._check_nodes('the run')
                if deadline is not None and time.monotonic() > deadline:
                    self.failed = f'wall-clock timeout of {timeout_s:g} s reached'
                    raise _Stop()
                time.sleep(0.05)
            return True
        except _Stop:
            self.stop()
            return False

    def stop(self) -> None:
        """Stop every node: the plant first (it writes its summary), the recorder last (it closes the bag)."""
        if self._stopped:
            return
        self._stopped = True
        try:
            if self.processes:
                plant = [p for p in self.processes if self._roles.get(p.name) == TIME_MASTER]
                recorder = [p for p in self.processes if self._roles.get(p.name) == RECORDER]
                others = [p for p in self.processes if p not in plant and p not in recorder]
                for group in (plant, others, recorder):
                    for name, code in stop_processes(group, self.stop_grace_s).items():
                        self.exit_codes.setdefault(name, code)
        finally:
            if self._t0 is not None:
                self._wall_time_s = time.monotonic() - self._t0
            if self._watcher is not None:
                self._watcher.close()
                self._watcher = None
            if self._lock is not None:
                self._lock.release()
                self._lock = None
            self._trap.restore()

    # ----------------------------------------------------------------------------------- results
    def result(self) -> RunResult:
        self.stop()
        summary = _read_json(summary_path(self.run_dir, TIME_MASTER))
        recorder = _read_json(summary_path(self.run_dir, RECORDER)) if self.bag else {}
        failed = self.failed
        if failed is None:
            # a plant whose summary says it diverged or tripped ended its run itself (with its own exit code); in
            # real-time mode a tripped plant answered a node that died (_check_nodes): the trip is the outcome
            bad = [(n, c) for n, c in self.exit_codes.items()
                   if c != 0 and not (self._roles.get(n) == TIME_MASTER
                                      and (summary.get('diverged') or summary.get('tripped')))
                   and not (summary.get('tripped') and self.realtime
                            and self._roles.get(n) not in (TIME_MASTER, RECORDER))]
            if bad:
                self.failed_node = bad[0][0]
                proc = next(p for p in self.processes if p.name == bad[0][0])
                failed = f'{bad[0][0]} exited with code {bad[0][1]}' + (
                    f': {proc.last_line()}' if proc.last_line() else '')
        if failed is None and self.bag and summary and not summary.get('interrupted'):
            failed = _bag_problem(recorder, int(summary.get('steps', 0)), bool(summary.get('tripped')))
            if failed:
                self.failed_node = next(n for n, r in self._roles.items() if r == RECORDER)
        outcome, reason, expected = classify(summary, expectations(self.scenario), failed=failed,
                                             interrupted=self._trap.signal_name,
                                             initial_state=self.scenario.initial_state)
        died = [f'{n} exited with code {c}' for n, c in self.exit_codes.items()
                if c != 0 and n not in ('plant_node', 'recorder_node')]
        if outcome == 'tripped' and died:
            reason += f' ({", ".join(died)})'
        if outcome == 'interrupted':
            code = interrupted_exit_code(self._trap.signal_name)
        elif expected:
            code = EXIT_OK
        else:
            code = EXIT_NODE_FAILED if outcome == 'node failed' else EXIT_OUTCOME
        events = {k: summary.get(k) for k in ('touchdowns', 'touchdowns_after_liftoff', 'saturation_events',
                                              'deadline_misses', 'late_commands', 'realtime_overruns',
                                              'deadline_miss_rate', 'diverged', 'tripped', 'trip_step')
                  if k in summary}
        if recorder:
            events['bag_gaps'] = recorder.get('gaps', [])
        return RunResult(run_id=self.run_id, namespace=self.namespace, run_dir=str(self.run_dir), bag=self.bag,
                         exit_codes=dict(self.exit_codes), summary=summary, recorder=recorder,
                         wall_time_s=self._wall_time_s, ready_after_s=self.ready_after_s, outcome=outcome,
                         reason=reason, expected=expected, exit_code=code,
                         failed_node=self.failed_node if outcome == 'node failed' else None,
                         signal=self._trap.signal_name, events=events)

    def run(self, timeout_s: float | None = None) -> RunResult:
        """start, wait_until_ready, wait_until_done (``timeout_s`` of wall time for the whole run), stop."""
        self.start()
        if self._stopped:            # a signal during start-up
            return self.result()
        start = time.monotonic()
        if self.wait_until_ready(None if timeout_s is None else min(self.startup_timeout_s, timeout_s)):
            self.wait_until_done(None if timeout_s is None else max(0.0, timeout_s - (time.monotonic() - start)))
        return self.result()


def run(scenario: Scenario, run_dir: str | Path | None = None, *, bag: str | None = None,
        overrides: Mapping[str, Mapping[str, Any]] | None = None, timeout_s: float | None = None,
        run_id: str | None = None) -> RunResult:
    """Run a scenario's graph to its end (:meth:`GraphHarness.run`); ``run_dir`` defaults to a new temp dir."""
    run_dir = Path(run_dir) if run_dir else Path(tempfile.mkdtemp(prefix=f'amb-{scenario.name}-'))
    return GraphHarness(scenario, run_dir, bag=bag, overrides=overrides, run_id=run_id).run(timeout_s)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _bag_problem(recorder: Mapping[str, Any], steps: int, tripped: bool = False) -> str | None:
    """Why the bag of a completed run is not whole (None if it is): every step topic, steps 0..steps-1; after a
    real-time trip the commands end where the controller stopped (amb/current_command then ends anywhere)."""
    if not recorder:
        return 'recorder_node wrote no summary (bag not closed)'
    if recorder.get('gaps'):
        gap = recorder['gaps'][0]
        return f'bag has {len(recorder["gaps"])} step gap(s), first on {gap["topic"]}: {gap["description"]}'
    for topic, last in (recorder.get('last_step') or {}).items():
        if topic in STEP_TOPICS and last != steps - 1 and not (tripped and topic == 'amb/current_command'):
            return f'bag: {topic} ends at step {last}, the plant ran {steps} steps'
    return None


def processes_of_run(run_id: str) -> list[int]:
    """Pids of the live processes started by the run ``run_id`` (their environment has AMB_RUN_ID)."""
    marker = f'AMB_RUN_ID={run_id}'.encode()
    found = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/environ', 'rb') as stream:
                if marker in stream.read().split(b'\0'):
                    with open(f'/proc/{entry}/stat', 'rb') as stat:
                        if stat.read().rsplit(b')', 1)[1].split()[0] != b'Z':
                            found.append(int(entry))
        except OSError:
            continue
    return found


__all__ = ['GraphHarness', 'GraphWatcher', 'RunResult', 'RunClash', 'GraphRunError', 'GraphInterrupted', 'NodeSpec',
           'known_nodes', 'node_with_role', 'profile_parameters', 'summary_path', 'TIME_MASTER', 'RECORDER',
           'OUTCOMES', 'EXIT_OK', 'EXIT_OUTCOME', 'EXIT_USAGE', 'EXIT_NODE_FAILED', 'classify', 'expectations',
           'find_executable', 'write_params', 'run', 'interrupted_exit_code', 'processes_of_run', 'new_run_id',
           'check_run_id']
