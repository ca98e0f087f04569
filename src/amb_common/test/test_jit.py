"""amb_common.jit: a cached kernel follows an edit of a callee or of a constant in another file, stays warm when
nothing it imports changed, and numba's own ``cache=True`` goes stale in the same scenario (the defect of issue 25).

Each run is a fresh interpreter (the on-disk cache is what is tested) on a two-file package in a temporary
directory: ``kernel(x) = 2·bump(x) + OFFSET`` with ``bump(x) = x + STEP`` and ``OFFSET`` in the callee's file, so the
closed form after each edit is known.  ``PYTHONDONTWRITEBYTECODE`` keeps Python's own .pyc (checked by mtime in
seconds) out of the way of same-size edits within one second.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

OURS = 'from amb_common.jit import njit as jit'
NUMBA_ALONE = 'import numba\njit = numba.njit(cache=True)'

CALLER = '''{header}
from jitdemo_callee import OFFSET, bump


@jit
def kernel(x):
    return 2.0 * bump(x) + OFFSET
'''
CALLEE = '''{header}
OFFSET = {offset!r}


@jit
def bump(x):
    return x + {step!r}
'''
UNRELATED = 'VALUE = {value!r}\n'      # a module of the tree the kernel does not import
RUN = ('from jitdemo_caller import kernel; s = kernel.stats; v = kernel(1.0); '
       'print(v, sum(s.cache_hits.values()), sum(s.cache_misses.values()))')


def write(root: Path, header: str, step: float, offset: float, value: int = 0) -> None:
    (root / 'jitdemo_caller.py').write_text(CALLER.format(header=header))
    (root / 'jitdemo_callee.py').write_text(CALLEE.format(header=header, step=step, offset=offset))
    (root / 'jitdemo_unrelated.py').write_text(UNRELATED.format(value=value))


def run(root: Path) -> tuple[float, int, int]:
    """(kernel(1.0), cache hits, cache misses) of the caller in a fresh interpreter."""
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE='1',
               PYTHONPATH=os.pathsep.join([str(root), *filter(None, [os.environ.get('PYTHONPATH')])]))
    out = subprocess.run([sys.executable, '-c', RUN], cwd=root, env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    value, hits, misses = out.stdout.split()
    return float(value), int(hits), int(misses)


def closed_form(step: float, offset: float) -> float:
    return 2.0 * (1.0 + step) + offset


def test_cache_follows_edits_of_callee_and_constant(tmp_path):
    write(tmp_path, OURS, step=1.0, offset=0.0)
    assert run(tmp_path) == (closed_form(1.0, 0.0), 0, 1)          # cold: compiled and saved
    assert run(tmp_path) == (closed_form(1.0, 0.0), 1, 0)          # warm: loaded from the cache
    write(tmp_path, OURS, step=2.0, offset=0.0)                    # the callee's body, in another file
    assert run(tmp_path) == (closed_form(2.0, 0.0), 0, 1)
    write(tmp_path, OURS, step=2.0, offset=0.5)                    # a constant the caller imports (frozen in)
    assert run(tmp_path) == (closed_form(2.0, 0.5), 0, 1)
    write(tmp_path, OURS, step=2.0, offset=0.5, value=1)           # a file outside the kernel's closure
    assert run(tmp_path) == (closed_form(2.0, 0.5), 1, 0)


def test_numba_cache_alone_goes_stale(tmp_path):
    """The scenario above does detect the defect: with numba's own stamp the edited callee is not seen."""
    write(tmp_path, NUMBA_ALONE, step=1.0, offset=0.0)
    assert run(tmp_path) == (closed_form(1.0, 0.0), 0, 1)
    write(tmp_path, NUMBA_ALONE, step=2.0, offset=0.0)
    assert run(tmp_path) == (closed_form(1.0, 0.0), 1, 0)          # stale: the old callee, from the cache


def test_njit_refuses_a_cache_option():
    from amb_common.jit import njit

    with pytest.raises(TypeError, match="'cache'"):
        njit(cache=False)


def test_closure_is_the_module_level_imports(tmp_path, monkeypatch):
    """source_closure follows module-level imports (absolute, relative, ``from pkg import module``), not the ones
    inside functions, and stops at files outside the project (the standard library here)."""
    from amb_common.jit import source_closure

    pkg = tmp_path / 'jitdemo_pkg'
    pkg.mkdir()
    (pkg / '__init__.py').write_text('')
    (pkg / 'a.py').write_text('import json\nfrom . import b\nfrom .c import X\n\n\ndef f():\n'
                              '    import jitdemo_pkg.d\n')
    (pkg / 'b.py').write_text('')
    (pkg / 'c.py').write_text('X = 1\n')
    (pkg / 'd.py').write_text('')
    monkeypatch.syspath_prepend(str(tmp_path))
    closure = source_closure('jitdemo_pkg.a', str(pkg / 'a.py'))
    assert sorted(closure) == ['jitdemo_pkg', 'jitdemo_pkg.a', 'jitdemo_pkg.b', 'jitdemo_pkg.c']
