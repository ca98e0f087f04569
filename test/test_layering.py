"""The package layering of the README, checked on the source: imports go one way only, and every
package.xml declares what its package imports.

Layers (lower never imports higher; one layer never imports a sibling):
    amb_interfaces  <-  amb_common  <-  amb_plant, amb_controller  <-  amb_balancing
No module imports a node shell or a CLI module (a module named by a console_scripts entry point)
of any package, its own included: what two executables share lives in a core module.
"""
from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / 'src'
LAYER = {'amb_interfaces': 0, 'amb_common': 1, 'amb_plant': 2, 'amb_controller': 2, 'amb_balancing': 3}
PYTHON_PACKAGES = ('amb_common', 'amb_plant', 'amb_controller', 'amb_balancing')

# import name -> the rosdep key that provides it
ROSDEP_KEY = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest',
    'rclpy': 'rclpy', 'rcl_interfaces': 'rcl_interfaces', 'std_msgs': 'std_msgs',
    'rosgraph_msgs': 'rosgraph_msgs', 'builtin_interfaces': 'builtin_interfaces',
    'ament_index_python': 'ament_index_python',
}
# import names that pip provides (no rosdep key): package.xml must name them in a comment
PIP_ONLY = {'rosbags', 'mcap', 'mcap_ros2', 'numba', 'control', 'dask', 'distributed', 'ross', 'tqdm'}


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every absolute import in a file, function-local ones included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
            found += [(node.lineno, f'{node.module}.{alias.name}') for alias in node.names]
    return found


def _entry_point_modules() -> set[str]:
    modules = set()
    for pkg in PYTHON_PACKAGES:
        text = (SRC / pkg / 'setup.py').read_text(encoding='utf-8')
        modules |= set(re.findall(r"=\s*([\w.]+):main'", text))
    return modules


def _package_modules(pkg: str) -> list[Path]:
    return sorted((SRC / pkg / pkg).rglob('*.py'))


def _module_name(pkg: str, path: Path) -> str:
    rel = path.relative_to(SRC / pkg).with_suffix('')
    return '.'.join(rel.parts)


def _declared(pkg: str) -> tuple[set[str], set[str], str]:
    text = (SRC / pkg / 'package.xml').read_text(encoding='utf-8')
    root = ET.fromstring(text)
    run = {e.text.strip() for tag in ('depend', 'exec_depend', 'build_depend') for e in root.iter(tag)}
    test = run | {e.text.strip() for e in root.iter('test_depend')}
    comments = ' '.join(re.findall(r'<!--(.*?)-->', text, flags=re.S))
    return run, test, comments


def _violations(pkg: str, files: list[Path], allowed: set[str], comments: str, is_test: bool) -> list[str]:
    entry_points = _entry_point_modules()
    std = set(sys.stdlib_module_names)
    problems = []
    for path in files:
        own = _module_name(pkg, path) if not is_test and path.is_relative_to(SRC / pkg) else None
        for line, module in _imports(path):
            top = module.split('.')[0]
            shown = path.relative_to(SRC) if path.is_relative_to(SRC) else path.name
            where = f'{shown}:{line} imports {module}'
            if top in LAYER:
                if top != pkg and LAYER[top] >= LAYER[pkg] and not (is_test and top in allowed):
                    problems.append(f'{where}: {top} is not below {pkg}')
                if top != pkg and top not in allowed:
                    problems.append(f'{where}: {pkg}/package.xml does not declare {top}')
                if not is_test and module in entry_points and module != own:
                    problems.append(f'{where}: a node shell or CLI module')
            elif top in std or top in ('__future__', 'conftest'):
                continue
            elif top in PIP_ONLY:
                if not re.search(rf'\b{top}\b', comments):
                    problems.append(f'{where}: {pkg}/package.xml has no comment naming the pip requirement')
            elif top in ROSDEP_KEY:
                if ROSDEP_KEY[top] not in allowed:
                    problems.append(f'{where}: {pkg}/package.xml does not declare {ROSDEP_KEY[top]}')
            else:
                problems.append(f'{where}: unknown third-party module (add it to this test\'s tables)')
    return problems


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_package_modules_import_only_lower_layers_and_declare_them(pkg):
    run, _, comments = _declared(pkg)
    assert _violations(pkg, _package_modules(pkg), run, comments, is_test=False) == []


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_package_tests_import_only_what_package_xml_declares(pkg):
    _, test, comments = _declared(pkg)
    files = sorted((SRC / pkg / 'test').glob('*.py')) if (SRC / pkg / 'test').is_dir() else []
    assert _violations(pkg, files, test, comments, is_test=True) == []


def test_numba_is_imported_by_the_kernel_decorator_only():
    """Every compiled kernel goes through amb_common.jit.njit (its cache is keyed on the kernel's source closure):
    a module importing numba itself could bring back numba's own cache, stale when a callee in another file is
    edited (issue 25)."""
    found = [f'{path.relative_to(SRC)}:{line} imports {module}'
             for pkg in PYTHON_PACKAGES for path in _package_modules(pkg)
             for line, module in _imports(path) if module.split('.')[0] == 'numba']
    assert found and all(where.startswith('amb_common/amb_common/jit.py:') for where in found), found


def test_declared_package_dependencies_have_no_cycle():
    graph = {pkg: {d for d in _declared(pkg)[1] if d in LAYER} for pkg in PYTHON_PACKAGES}
    graph['amb_interfaces'] = set()

    def visit(pkg, trail):
        assert pkg not in trail, f'dependency cycle: {" -> ".join(trail + [pkg])}'
        for dep in graph[pkg]:
            visit(dep, trail + [pkg])

    for pkg in graph:
        visit(pkg, [])


def test_the_checker_catches_an_upward_import(tmp_path):
    """The checker itself: a controller module importing the balancing package is a violation."""
    bad = tmp_path / 'bad.py'
    bad.write_text('def f():\n    from amb_balancing import harmonics\n')
    run, _, comments = _declared('amb_controller')
    problems = _violations('amb_controller', [bad], run, comments, is_test=False)
    assert any('not below amb_controller' in p for p in problems)
    sneaky = tmp_path / 'sneaky.py'
    sneaky.write_text('import amb_controller.controller_node\nimport numba\n')
    assert any('node shell' in p for p in _violations('amb_controller', [sneaky], run, '', is_test=False))
    assert any('pip requirement' in p for p in _violations('amb_controller', [sneaky], run, '', is_test=False))
