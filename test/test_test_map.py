"""test/README.md's module -> test files table is the one scripts/test_map.py computes from the tree."""
import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / 'scripts' / 'test_map.py'


def _test_map():
    spec = importlib.util.spec_from_file_location('test_map', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_table_is_up_to_date():
    test_map = _test_map()
    assert test_map.readme_table() == test_map.table(), 'run python scripts/test_map.py and paste the table'


def test_the_table_lists_exactly_the_modules_without_a_named_test_file():
    test_map = _test_map()
    named = {t.stem[len('test_'):] for t in test_map.test_files()}
    listed = {row.split('`')[1] for row in test_map.table().splitlines()[2:]}
    assert listed == {m for m in test_map.modules() if m.rsplit('.', 1)[-1] not in named}
    assert 'amb_controller.loop_model' in listed and 'amb_common.cli' not in listed     # test_cli.py exists
