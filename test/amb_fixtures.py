"""Shared pytest fixtures of the AMB toolkit: a pytest plugin, loaded by the repository's root conftest.py.

Every test under the checkout sees them, whichever way pytest is started (``make test``,
``python -m pytest src/amb_plant/test`` from the root, ``colcon test``): pytest loads the root
conftest.py for every test path below it, and it puts test/ on sys.path and names this plugin.  Helpers
for test code are imported from here by name (``from amb_fixtures import profile_params``); the
package code never imports it, so the packages do not depend on pytest at run time.

Fixtures
--------
repo_root      Path of the checkout.
install_dir    Path of the colcon install space; FAILS the test if it is missing or not on the paths
               (deselect the tests that need it with ``-m "not ros"``: every test that uses one of the
               fixtures below is marked ``ros`` automatically).
ros_env        dict: a copy of os.environ with a ROS_DOMAIN_ID unique to this test (and to
               concurrently running pytest processes), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
               The same values are also set on os.environ for the duration of the test, so an
               in-process ``rclpy.init()`` and ``subprocess.Popen(..., env=ros_env)`` agree.
ros_exe        ros_exe(pkg, exe) -> absolute path of install/<pkg>/lib/<pkg>/<exe>.
ros_proc       ros_proc(argv, **popen_kwargs) -> Popen started with env=ros_env in its own
               process group, stdout+stderr to a log file (``proc.log_path``); terminated
               (SIGINT, then SIGKILL) at teardown.

Everything here expects the environment of ``env.sh`` (``make test`` sources it).
"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
INSTALL_DIR = REPO_ROOT / 'install'


def _install_problem() -> str | None:
    if not (INSTALL_DIR / 'amb_interfaces').is_dir():
        return (f'{INSTALL_DIR} has no colcon install space: run `make setup` '
                '(scripts/setup.sh) first, then `make test` (or `source env.sh; pytest`).')
    amen = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    if str(INSTALL_DIR / 'amb_interfaces') not in amen:
        return ('the install space is not on AMENT_PREFIX_PATH: run the tests via `make test` '
                'or `source env.sh` first.')
    return None


def _need_install():
    # A fail, never a skip: a skipped graph test exits 0, so a broken environment would look like a pass.
    problem = _install_problem()
    if problem is not None:
        pytest.fail(problem + ' (to run only the ROS-free tests, deselect the others with -m "not ros")',
                    pytrace=False)


# fixtures that need the install space: a test using one is a ROS test whatever its markers say
_ROS_FIXTURES = frozenset({'install_dir', 'ros_env', 'ros_exe', 'ros_proc'})


def pytest_report_header(config):
    problem = _install_problem()
    return [f'amb install space: {"OK" if problem is None else "NOT USABLE - " + problem}',
            f'RMW_IMPLEMENTATION={os.environ.get("RMW_IMPLEMENTATION", "")} '
            f'ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")}']


def pytest_collection_modifyitems(config, items):
    # so that `-m "not ros"` deselects every test that would need the install space
    for item in items:
        if _ROS_FIXTURES & set(getattr(item, 'fixturenames', ())) and item.get_closest_marker('ros') is None:
            item.add_marker(pytest.mark.ros)


def pytest_runtest_setup(item):
    # Tests marked @pytest.mark.ros need the install space even without using ros_env.
    if item.get_closest_marker('ros') is not None:
        _need_install()


def profile_params(profile: str = 'thesis_compressor', **changes) -> dict:
    """A shipped profile as flat ROS parameters with some changed (a value of None removes the name)."""
    from amb_common.profiles import load_profile, profile_to_parameters
    params = profile_to_parameters(load_profile(profile))
    for name, value in changes.items():
        if value is None:
            params.pop(name)
        else:
            params[name] = value
    return params


@pytest.fixture(scope='session')
def hand_model():
    """test/hand_model.py, the rig's independent closed form (a fixture, so that src/*/test import nothing new)."""
    import hand_model as module
    return module


@pytest.fixture(scope='session')
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope='session')
def install_dir() -> Path:
    _need_install()
    return INSTALL_DIR


@pytest.fixture
def ros_env(request, install_dir, monkeypatch) -> dict:
    # a domain id of its own, shared-locked with concurrent pytest processes (xdist workers, two checkouts)
    from amb_common.run_claim import claim_free_domain
    with claim_free_domain(request.node.nodeid) as lock:
        monkeypatch.setenv('ROS_DOMAIN_ID', str(lock.domain))
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
        monkeypatch.setenv('RMW_IMPLEMENTATION', os.environ.get('RMW_IMPLEMENTATION') or 'rmw_fastrtps_cpp')
        monkeypatch.setenv('PYTHONUNBUFFERED', '1')
        yield dict(os.environ)


@pytest.fixture(scope='session')
def ros_exe(install_dir):
    def _exe(pkg: str, exe: str) -> str:
        path = install_dir / pkg / 'lib' / pkg / exe
        if not (path.is_file() and os.access(path, os.X_OK)):
            raise FileNotFoundError(f'{path} is missing or not executable (rebuild: make build)')
        return str(path)
    return _exe


@pytest.fixture
def ros_proc(ros_env, tmp_path):
    procs: list[subprocess.Popen] = []

    def _start(argv, **kwargs) -> subprocess.Popen:
        argv = [str(a) for a in argv]
        log_path = tmp_path / f'proc{len(procs)}_{Path(argv[0]).name}.log'
        kwargs.setdefault('env', ros_env)
        kwargs.setdefault('stdin', subprocess.DEVNULL)
        if 'stdout' not in kwargs:
            log = open(log_path, 'wb')
            kwargs['stdout'] = log
            kwargs.setdefault('stderr', subprocess.STDOUT)
        kwargs.setdefault('start_new_session', True)
        proc = subprocess.Popen(argv, **kwargs)
        proc.log_path = log_path
        procs.append(proc)
        return proc

    yield _start

    for proc in procs:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT)
                proc.wait(timeout=5)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(timeout=5)
        if proc.stdout is not None and not isinstance(proc.stdout, int):
            try:
                proc.stdout.close()
            except Exception:
                pass


def read_log(proc) -> str:
    """Text logged so far by a ros_proc() process (for assertion messages)."""
    try:
        return Path(proc.log_path).read_text(errors='replace')
    except (OSError, AttributeError):
        return ''


# read_log as a fixture too (src/*/test need not import this module)
@pytest.fixture
def proc_log():
    return read_log

