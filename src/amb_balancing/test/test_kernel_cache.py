"""The compiled loop follows an edited callee (issue 25, item 1): a copy of the package tree, ZORC's delay-line
read-out in amb_controller/repetitive.py edited between two runs, each run a fresh interpreter on numba's on-disk
cache (amb_common.jit).

The oracle is the per-step path in the same process: it calls ``zorc_kernel`` itself (compiled from the edited
file), and the compiled loop is bit-identical to it by construction (test_compiled_loop.py).  With numba's own
stamp (compiled_loop.py only) the loop kernel loads the machine code of the unedited ZORC from the cache and parts
from the per-step path; and an unedited rerun must load the loop kernel from the cache (a warm start).
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import amb_common

pytestmark = pytest.mark.slow

SRC = Path(amb_common.__file__).resolve().parents[2]
PACKAGES = ('amb_common', 'amb_controller', 'amb_plant', 'amb_balancing')
READ_OUT = 'theta - math.pi, offsets'           # ZORC reads the line half a revolution back (repetitive.zorc_kernel)
EDITED = 'theta - 0.5 * math.pi, offsets'       # a quarter of a revolution: another law, same types

RUN = '''
import hashlib, json
import numpy as np
from amb_balancing import compiled_loop
from amb_balancing.closed_loop import run_closed_loop
from amb_common.disturbances import Disturbances, RunoutHarmonic, SpeedSchedule, UnbalanceMass
from amb_common.profiles import load_profile
from amb_controller.core import ControllerCore
from amb_controller.plugins import build_plugins
from amb_plant.simulator import PlantSimulator

profile = load_profile('thesis_rig')


def run(compiled):
    dist = Disturbances(masses=[UnbalanceMass('A', 3e-4, 0.5, profile.correction_radius_m)],
                        runout=[RunoutHarmonic('A', 1, 1e-6, 0.3)], speed=SpeedSchedule.constant(250.0))
    plant = PlantSimulator(profile, dist, seed=1, initial_state='centred')
    core = ControllerCore(profile)
    core.error_plugins.extend(build_plugins(profile, {'suppression.method': 'zorc'})[0])
    rec = run_closed_loop(plant, core, 3000, record=True, compiled=compiled)
    return rec.command_a, rec.currents_a


compiled, per_step = run(True), run(False)
stats = compiled_loop.loop_kernel.stats
print(json.dumps({
    'file': compiled_loop.__file__,
    'same': all(np.array_equal(a, b) for a, b in zip(compiled, per_step)),
    'digest': hashlib.sha256(b''.join(a.tobytes() for a in compiled)).hexdigest(),
    'hits': sum(stats.cache_hits.values()), 'misses': sum(stats.cache_misses.values())}))
'''


def run_copy(root: Path) -> dict:
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE='1',
               PYTHONPATH=os.pathsep.join([*(str(root / p) for p in PACKAGES),
                                           *filter(None, [os.environ.get('PYTHONPATH')])]))
    out = subprocess.run([sys.executable, '-c', RUN], cwd=root, env=env, capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.splitlines()[-1])
    assert Path(result['file']).is_relative_to(root)        # the copy ran, not the worktree
    return result


def test_compiled_loop_follows_an_edited_callee(tmp_path):
    for package in PACKAGES:        # with the cache files: warm when the worktree's cache is (content-keyed stamps)
        shutil.copytree(SRC / package, tmp_path / package, ignore=shutil.ignore_patterns('test'))
    target = tmp_path / 'amb_controller' / 'amb_controller' / 'repetitive.py'
    source = target.read_text()
    assert source.count(READ_OUT) == 1

    before = run_copy(tmp_path)
    assert before['same']
    again = run_copy(tmp_path)
    assert (again['digest'], again['hits'], again['misses']) == (before['digest'], 1, 0)    # warm

    target.write_text(source.replace(READ_OUT, EDITED))
    after = run_copy(tmp_path)
    assert after['same']                        # the compiled loop runs the edited ZORC, as the per-step path,
    assert after['digest'] != before['digest']  # the edit changes the run,
    assert after['misses'] == 1                 # and the loop kernel was recompiled for it
