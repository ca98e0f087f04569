"""run_scenario: run a scenario's graph and report how it ended; with ``--bag``, the bag's harmonic analysis too.

``run_scenario <scenario.yaml> [--bag DIR] [--run-dir DIR] [--timeout-s S] [--run-id ID] [--json FILE]
[--no-analysis]``

The run and its report are amb_plant.run_scenario's (see there); this package adds the analysis step, the
``analyze`` executable on the recorded bag over the last 0.5 s (harmonics 1, 3, 5, 7), because both the
scenario runner and the analysis are visible from here.
"""
from __future__ import annotations

import subprocess
import sys

from amb_common.harness import find_executable
from amb_common.scenario import Scenario
from amb_plant import run_scenario


def analyse_bag(bag: str, scenario: Scenario) -> None:
    """Print ``analyze``'s harmonic table of the bag's last 0.5 s (or why there is none)."""
    try:
        analyze = find_executable('amb_balancing', 'analyze')
    except FileNotFoundError as error:
        print(f'(no bag analysis: {error})')
        return
    print()
    sys.stdout.flush()
    subprocess.run([analyze, bag, '--harmonics', '1,3,5,7', '--window',
                    f'{max(0.0, scenario.duration_s - 0.5)}:{scenario.duration_s}'], check=False)


def main(argv=None) -> int:
    return run_scenario.main(argv, analyse=analyse_bag)


if __name__ == '__main__':
    raise SystemExit(main())
