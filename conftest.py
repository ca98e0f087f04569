"""The repository's root conftest: every test below this directory (src/*/test and test/) gets the shared
fixtures of test/amb_fixtures.py (repo_root, install_dir, ros_env, ros_exe, ros_proc, hand_model, ...).

pytest loads this file for any test path under the checkout, so ``python -m pytest src/amb_plant/test``
from the root and ``colcon test`` (pytest in each package) see the fixtures as ``make test`` does.
"""
import sys
from pathlib import Path

_TEST_DIR = str(Path(__file__).resolve().parent / 'test')
if _TEST_DIR not in sys.path:       # pytest.ini's pythonpath does the same when pytest reads it
    sys.path.insert(0, _TEST_DIR)

pytest_plugins = ('amb_fixtures',)
