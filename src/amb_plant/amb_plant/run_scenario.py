"""run_scenario's core: run a scenario's graph, one process per node, without ros2 launch, and report how it ended.

``run_scenario <scenario.yaml> [--bag DIR] [--run-dir DIR] [--timeout-s S] [--run-id ID] [--json FILE]
[--no-analysis]``

A thin script over the graph harness (amb_common.harness.GraphHarness), which validates nothing late:
the scenario and its profile are checked before anything starts, then every node runs as its own process
in the run's namespace (``/<run id>``), the recorder (amb_balancing's recorder_node) too with ``--bag``,
readiness comes from the ROS graph, and the run ends when the plant, the time master, has simulated the
scenario's duration.  The report: the plant's summary (lift-off, settling, extremes, events, real-time
deadlines), with a bag the bag analysis of the ``analyse`` hook, and last the outcome line
(docs/RUN_REPORT.md).  Exit code: 0 the outcome the scenario expects (``expect:``, by default
levitated), 1 another (touched down, diverged, deadline missed, tripped), 2 a bad parameter or a run-id clash
(nothing started), 3 a node failed, 130/143 interrupted by SIGINT/SIGTERM (every node stopped, the bag
closed).  ``--json`` carries the same fields.

Executables are found on PATH (``source env.sh``) or in the ament index (``<prefix>/lib/<pkg>/<exe>``).

The ``run_scenario`` executable is amb_balancing's (amb_balancing.run_scenario_cli): it is this
:func:`main` with the bag analysis of amb_balancing's ``analyze`` as its hook, so this package names no
executable of a higher one.  ``python -m amb_plant.run_scenario`` runs the same without the analysis.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import Callable

from amb_common import cli, harness
from amb_common.scenario import Scenario, load_scenario
from amb_plant.run_summary import summary_rows
from amb_plant.truth import check_scenario_plant


def format_report(scenario: Scenario, result: harness.RunResult) -> str:
    """The report table of a finished run (without the outcome line, which ends the whole report)."""
    s = result.summary
    lines = [f'# Scenario {scenario.name} ({scenario.profile})', '']

    def fmt(value, scale=1.0, unit='', digits=3):
        return 'not measured (the run ended early)' if value is None else f'{value * scale:.{digits}f}{unit}'

    settle_limit = float(scenario.report.get('settle_within_s', 0.2))
    lines += ['| quantity | value |', '| --- | --- |',
              f'| simulated time | {fmt(s.get("sim_time_s"), unit=" s")} ({s.get("steps")} steps) |']
    lines += [f'| {quantity} | {value} |' for quantity, value in summary_rows(s, settle_limit)] if s else [
        '| plant summary | none: plant_node wrote no summary (see the node exit codes) |']
    if s.get('realtime'):
        rate = s.get('deadline_miss_rate')
        lines += [f'| real-time deadlines missed (no command by the end of its step) | {s.get("deadline_misses")} '
                  f'of {s.get("steps")} ({fmt(rate, 100.0, " %", 2)}; limit '
                  f'{harness.expectations(scenario)["max_deadline_miss_rate"] * 100:.2f} %) |',
                  f'| late commands / loop overruns | {s.get("late_commands")} / {s.get("realtime_overruns")} |',
                  f'| trip (no command for {s.get("trip_after_periods")} periods) | '
                  + (f'tripped at step {s.get("trip_step")}, after {s.get("held_periods")} period(s) held |'
                     if s.get('tripped') else f'none ({s.get("held_periods")} period(s) held) |'),
                  f'| wall time | {fmt(s.get("wall_time_s"), unit=" s", digits=2)} |']
    else:
        lines.append(f'| lock-step rate | {fmt(s.get("steps_per_s"), digits=0)} steps/s '
                     f'(wall {fmt(result.wall_time_s, unit=" s", digits=1)}) |')
    lines += [f'| run | {result.run_id} (namespace {result.namespace}, logs in {result.run_dir}) |',
              f'| node exit codes | {result.exit_codes} |']
    if result.bag:
        rec = result.recorder
        state = ('complete' if rec.get('complete') else 'INCOMPLETE') if rec else 'not closed'
        lines += ['', f'Bag: {result.bag} ({state}, {rec.get("messages", 0)} messages)']
    return '\n'.join(lines)


@cli.command('run_scenario', FileNotFoundError)
def main(argv=None, analyse: Callable[[str, Scenario], None] | None = None) -> int:
    """The run_scenario command line; ``analyse(bag, scenario)`` prints the analysis of a recorded bag after
    the report (skipped by ``--no-analysis``, after a failed node, and without a bag)."""
    parser = cli.ArgumentParser(prog='run_scenario', description=__doc__.split('\n\n')[0])
    parser.add_argument('scenario', help='scenario YAML file')
    parser.add_argument('--bag', help='record a rosbag2 MCAP bag into this (new) directory')
    parser.add_argument('--run-dir', help='where parameter files, logs and the summary go (default: a temp dir, '
                                          'or <bag>.run when recording)')
    parser.add_argument('--timeout-s', type=cli.positive_float, default=None, help='wall-clock limit for the whole run')
    parser.add_argument('--run-id', help='the run id, also its ROS namespace (default: a new one)')
    parser.add_argument('--json', help='write the result (outcome, summary, exit codes) to this JSON file')
    parser.add_argument('--no-analysis', action='store_true', help='skip the bag analysis in the report')
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        check_scenario_plant(scenario.profile, scenario.plant, scenario.source_path)
        run_dir = Path(args.run_dir or (args.bag.rstrip('/') + '.run' if args.bag
                                        else tempfile.mkdtemp(prefix=f'amb-{scenario.name}-')))
        graph = harness.GraphHarness(scenario, run_dir, bag=args.bag, run_id=args.run_id)
        result = graph.run(args.timeout_s)
    except KeyboardInterrupt:        # before or after the harness' own signal handling
        print('run_scenario: interrupted by SIGINT', file=sys.stderr)
        return 130
    if args.json:
        cli.write_json(args.json, {'scenario': scenario.name, **result.as_dict()})
    if result.interrupted:
        bag = f', bag {result.bag} closed' if result.bag and result.recorder else ''
        print(f'run_scenario: interrupted by {result.signal}: stopped {len(result.exit_codes)} nodes{bag} '
              f'(run {result.run_id}, logs in {result.run_dir})', file=sys.stderr)
        return result.exit_code
    print(format_report(scenario, result))
    if analyse is not None and result.bag and result.outcome != 'node failed' and not args.no_analysis:
        analyse(result.bag, scenario)
    if result.outcome == 'node failed' and result.failed_node:
        print(f'(log of {result.failed_node}: {Path(result.run_dir) / (result.failed_node + ".log")})')
    print()
    print(result.outcome_line())
    return result.exit_code


if __name__ == '__main__':
    raise SystemExit(main())
