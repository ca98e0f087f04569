"""The repository's root conftest: every test below this directory (src/*/test and test/) gets the shared
fixtures of test/amb_fixtures.py (repo_root, install_dir, ros_env, ros_exe, ros_proc, hand_model, ...).

pytest.ini loads the plugin too (``-p amb_fixtures``, for every run that reads it, wherever its test files
are); this file is for a run that does not read pytest.ini but collects tests under the checkout (another
``-c``, an IDE's runner, ``colcon test`` in a package's directory): pytest loads the root conftest for any
test path below it.  A plugin registered twice is one plugin (pytest keys it by its module name).
"""
import sys
from pathlib import Path

_TEST_DIR = str(Path(__file__).resolve().parent / 'test')
if _TEST_DIR not in sys.path:       # pytest.ini's pythonpath does the same when pytest reads it
    sys.path.insert(0, _TEST_DIR)

pytest_plugins = ('amb_fixtures',)
