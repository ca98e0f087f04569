#!/usr/bin/env python3
"""Which test files test a module whose tests are not in ``test_<module>.py``: the table of test/README.md.

    python scripts/test_map.py            # print the markdown table
    python scripts/test_map.py --check    # exit 1 if test/README.md's table differs from it

A module is every ``src/<pkg>/<pkg>/**/*.py`` but ``__init__.py``; a test file is every ``test_*.py`` under
``src/*/test`` and ``test/``.  A module "has a named test file" if some test file is ``test_<module>.py``.
For the others, the test files that import the module (``import pkg.mod``, ``from pkg.mod import ...``,
``from pkg import mod``; function-local imports included), or run it (a string literal naming its
console_scripts executable, or ``'-m', '<its dotted name>'`` in a list; marked "by name"), are listed; none is said
as such.
"""
from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / 'test' / 'README.md'
BEGIN, END = '<!-- test_map: begin -->', '<!-- test_map: end -->'


def modules() -> dict[str, Path]:
    """dotted name -> path of every package module."""
    found = {}
    for pkg_dir in sorted((ROOT / 'src').glob('*/*/__init__.py')):
        package_root = pkg_dir.parent.parent
        for path in sorted(pkg_dir.parent.rglob('*.py')):
            if path.name != '__init__.py':
                found['.'.join(path.relative_to(package_root).with_suffix('').parts)] = path
    return found


def test_files() -> list[Path]:
    return sorted([*ROOT.glob('src/*/test/test_*.py'), *ROOT.glob('test/test_*.py')])


def executables() -> dict[str, str]:
    """console_scripts executable -> its module, from every package's setup.py."""
    found = {}
    for setup in sorted((ROOT / 'src').glob('*/setup.py')):
        found.update(re.findall(r"'\s*([\w-]+)\s*=\s*([\w.]+):\w+\s*'", setup.read_text(encoding='utf-8')))
    return found


def used_modules(path: Path, known: set[str], exes: dict[str, str]) -> tuple[set[str], set[str]]:
    """(modules the test file imports, modules it runs as an executable or with python -m)."""
    imported, literals = set(), set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            imported |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            imported.add(node.module)
            imported |= {f'{node.module}.{alias.name}' for alias in node.names}
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in exes:
            literals.add(exes[node.value])
        elif isinstance(node, (ast.List, ast.Tuple)):        # [..., '-m', 'pkg.module', ...]
            items = [e.value if isinstance(e, ast.Constant) else None for e in node.elts]
            literals |= {b for a, b in zip(items, items[1:]) if a == '-m' and isinstance(b, str)}
    return imported & known, (literals & known) - imported


def table() -> str:
    mods = modules()
    tests = test_files()
    named = {t.stem[len('test_'):] for t in tests}
    exes = executables()
    users: dict[str, list[str]] = {m: [] for m in mods}
    for t in tests:
        imported, run = used_modules(t, set(mods), exes)
        for m in imported:
            users[m].append(f'`{t.relative_to(ROOT)}`')
        for m in run:
            users[m].append(f'`{t.relative_to(ROOT)}` (by name)')
    rows = ['| module | tested in |', '| --- | --- |']
    for name in sorted(mods):
        if name.rsplit('.', 1)[-1] in named:
            continue
        where = ', '.join(sorted(users[name])) or 'no test file imports or runs it'
        rows.append(f'| `{name}` | {where} |')
    return '\n'.join(rows)


def readme_table() -> str:
    text = README.read_text(encoding='utf-8')
    return text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip()


def main(argv: list[str]) -> int:
    if argv[1:] == ['--check']:
        if readme_table() != table():
            print(f'{README.relative_to(ROOT)} is out of date: run python scripts/test_map.py and paste the table',
                  file=sys.stderr)
            return 1
        return 0
    print(table())
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
