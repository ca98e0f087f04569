"""The package layering of the README, checked on the source: imports go one way only, and every
package.xml declares what its package imports.

Layers (lower never imports higher; one layer never imports a sibling):
    amb_interfaces  <-  amb_common  <-  amb_plant, amb_controller  <-  amb_balancing
No module imports a node shell or a CLI module (a module named by a console_scripts entry point)
of any package, its own included: what two executables share lives in a core module.

Ties that are not imports, checked on the source too (:func:`_hidden_ties`):
  * entry points: every console_scripts entry of a package's setup.py names a module of that package
    (it installs only its own executables);
  * executables started by name: no module names a higher or sibling package, or one of its executables,
    in a call that finds or starts a process (find_executable, shutil.which, get_package_prefix,
    subprocess.run/Popen/..., os.exec*, NodeSpec); the lower layers reach the nodes and tools of the
    upper ones through a declared look-up instead (the ament index resources amb_graph_nodes and
    amb_profiles, amb_common.harness.known_nodes and profiles.profile_directory) or a hook handed down;
  * share-directory look-ups: no get_package_share_directory / _path of a higher or sibling package.
A string constant of the module (``PKG = 'amb_plant'``) counts as the literal.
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


def _console_scripts(src: Path = SRC) -> dict[str, list[tuple[str, str]]]:
    """package -> [(executable, module)] of its setup.py's console_scripts."""
    found = {}
    for pkg in PYTHON_PACKAGES:
        text = (src / pkg / 'setup.py').read_text(encoding='utf-8')
        found[pkg] = re.findall(r"'\s*([\w-]+)\s*=\s*([\w.]+):\w+\s*'", text)
    return found


def _entry_point_modules() -> set[str]:
    return {module for scripts in _console_scripts().values() for _, module in scripts}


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
            elif top in std or top in ('__future__', 'amb_fixtures'):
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


# ------------------------------------------------------------------------------ ties that are not imports
STARTERS = {'find_executable', 'which', 'get_package_prefix', 'run', 'Popen', 'call', 'check_call', 'check_output',
            'execv', 'execve', 'execvp', 'execvpe', 'execl', 'execlp', 'spawnv', 'spawnvp', 'NodeSpec'}
SHARE_LOOKUPS = {'get_package_share_directory', 'get_package_share_path'}


def _call_name(call: ast.Call) -> str:
    return call.func.attr if isinstance(call.func, ast.Attribute) else getattr(call.func, 'id', '')


def _literals(node: ast.AST, constants: dict[str, str]):
    """The string literals of a call argument (into lists, tuples, starred), module constants resolved."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        yield node.value
    elif isinstance(node, ast.Name) and node.id in constants:
        yield constants[node.id]
    elif isinstance(node, (ast.List, ast.Tuple, ast.Set)):
        for item in node.elts:
            yield from _literals(item, constants)
    elif isinstance(node, ast.Starred):
        yield from _literals(node.value, constants)


def _hidden_ties(src: Path = SRC) -> list[str]:
    """Upward (or sideways) ties the import check cannot see; see the module docstring."""
    scripts = _console_scripts(src)
    problems = [f'{pkg}/setup.py installs {exe} = {module}: a module of another package'
                for pkg, entries in scripts.items() for exe, module in entries if module.split('.')[0] != pkg]
    owner = {exe: pkg for pkg, entries in scripts.items() for exe, _ in entries}
    for pkg in PYTHON_PACKAGES:
        above = {other for other in LAYER if other != pkg and LAYER[other] >= LAYER[pkg]}
        for path in sorted((src / pkg / pkg).rglob('*.py')):
            tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
            constants = {target.id: node.value.value for node in tree.body if isinstance(node, ast.Assign)
                         and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)
                         for target in node.targets if isinstance(target, ast.Name)}
            shown = path.relative_to(src)
            for call in (n for n in ast.walk(tree) if isinstance(n, ast.Call)):
                name = _call_name(call)
                if name not in STARTERS | SHARE_LOOKUPS:
                    continue
                for text in (s for arg in [*call.args, *(k.value for k in call.keywords)]
                             for s in _literals(arg, constants)):
                    where = f'{shown}:{call.lineno} {name}({text!r})'
                    if name in SHARE_LOOKUPS and text in above:
                        problems.append(f'{where}: reads the share directory of {text}, not below {pkg}')
                    elif text in above:
                        problems.append(f'{where}: names the package {text}, not below {pkg}')
                    elif owner.get(text) in above:
                        problems.append(f'{where}: starts {owner[text]}\'s executable {text} by name')
    return problems


def test_no_hidden_upward_ties_in_entry_points_started_executables_or_share_lookups():
    assert _hidden_ties() == []


def _fake_tree(root: Path, scripts: dict[str, list[str]], modules: dict[str, str]) -> Path:
    for pkg in PYTHON_PACKAGES:
        (root / pkg / pkg).mkdir(parents=True)
        entries = ''.join(f"'{line}', " for line in scripts.get(pkg, []))
        (root / pkg / 'setup.py').write_text(f"setup(entry_points={{'console_scripts': [{entries}]}})\n")
    for rel, text in modules.items():
        (root / rel).write_text(text)
    return root


CLEAN_TREE = {
    'amb_plant': ['plant_node = amb_plant.plant_node:main'],
    'amb_balancing': ['analyze = amb_balancing.analyze:main', 'run_scenario = amb_balancing.run_scenario_cli:main'],
}


def test_the_tie_checker_passes_a_clean_tree(tmp_path):
    """Own executables, lower packages' share directories and hooks are not ties."""
    root = _fake_tree(tmp_path, CLEAN_TREE, {
        'amb_balancing/amb_balancing/run_scenario_cli.py':
            "import subprocess\nsubprocess.run([find_executable('amb_balancing', 'analyze'), 'bag'])\n",
        'amb_plant/amb_plant/data.py': "PKG = 'amb_interfaces'\nget_package_share_directory(PKG)\n",
        'amb_common/amb_common/harness.py': "find_executable(spec.package, spec.executable)\n"
                                            "'a docstring naming amb_balancing and analyze'\n",
    })
    assert _hidden_ties(root) == []


@pytest.mark.parametrize('scripts,modules,expected', [
    # an executable installed by a package whose module is another's (amb_controller installing speed_ramp)
    ({'amb_controller': ['speed_ramp = amb_balancing.speed_ramp_cli:main']}, {},
     'amb_controller/setup.py installs speed_ramp = amb_balancing.speed_ramp_cli: a module of another package'),
    # a lower package starting a higher one's executable by name (run_scenario starting analyze)
    ({}, {'amb_plant/amb_plant/run_scenario.py': "import subprocess\nsubprocess.run(['analyze', 'bag'])\n"},
     "amb_plant/amb_plant/run_scenario.py:2 run('analyze'): starts amb_balancing's executable analyze by name"),
    ({}, {'amb_plant/amb_plant/run_scenario.py': "exe = find_executable('amb_balancing', 'analyze')\n"},
     "amb_plant/amb_plant/run_scenario.py:1 find_executable('amb_balancing'): names the package amb_balancing, "
     "not below amb_plant"),
    # a node table of the lowest layer naming the executables above it (harness.KNOWN_NODES)
    ({}, {'amb_common/amb_common/harness.py': "NODES = [NodeSpec('recorder_node', 'amb_balancing', 'recorder')]\n"},
     "amb_common/amb_common/harness.py:1 NodeSpec('amb_balancing'): names the package amb_balancing, not below "
     "amb_common"),
    # a sibling is not below either
    ({}, {'amb_controller/amb_controller/x.py': "import shutil\nshutil.which('plant_node')\n"},
     "amb_controller/amb_controller/x.py:2 which('plant_node'): starts amb_plant's executable plant_node by name"),
    # amb_common.profiles reading amb_plant's share directory, through a module constant
    ({}, {'amb_common/amb_common/profiles.py': "PKG = 'amb_plant'\nd = get_package_share_directory(PKG)\n"},
     "amb_common/amb_common/profiles.py:2 get_package_share_directory('amb_plant'): reads the share directory of "
     "amb_plant, not below amb_common"),
])
def test_the_tie_checker_catches_each_planted_violation(tmp_path, scripts, modules, expected):
    tree = {pkg: CLEAN_TREE.get(pkg, []) + scripts.get(pkg, []) for pkg in PYTHON_PACKAGES}
    problems = _hidden_ties(_fake_tree(tmp_path, tree, modules))
    assert expected in problems, problems
