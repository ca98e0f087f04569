"""The user documentation points only at what the repository holds, and keeps its promised shape.

Checked on README.md and every docs/*.md:

* every reference to a repository file exists: relative markdown links (resolved from the document's folder),
  paths under the repository's top-level folders (``src/...``, ``bench/...``, ``test/...``, ``docs/...``,
  ``scripts/...``, ``.ci/...``, and ``notes/...``, which the repository does not have), ``python <file>``
  commands, and dotted module names ``amb_<pkg>.<module>``; a ``<placeholder>`` or ``*`` in a path matches
  any name (``src/<pkg>/test/`` exists when some ``src/*/test/`` does);
* no line carries a date (``20YY-MM-DD``): the documents describe the toolkit, not a lab notebook;
* README.md's first code block is exactly the two set-up-free commands, ``make run`` and ``make test``;
* README.md's module map has one row per module under ``src/*/<pkg>/``, and no row for a module that is gone.

The finders are checked on planted text too, so that a finder that found nothing would fail.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / 'README.md'
DOCS = sorted([README] + list((ROOT / 'docs').glob('*.md')))
PYTHON_PACKAGES = ('amb_common', 'amb_plant', 'amb_controller', 'amb_balancing')

# top-level folders whose paths are repository references (notes/ is not in the repository: always missing)
ROOTS = ('.ci', 'bench', 'docs', 'notes', 'scripts', 'src', 'test')
PATH_RE = re.compile(r'(?<![\w./<>*-])((?:' + '|'.join(re.escape(r) for r in ROOTS) + r')/[\w./*<>-]*)')
LINK_RE = re.compile(r'\]\(([^)\s#]+)(?:#[^)]*)?\)')
PYTHON_FILE_RE = re.compile(r'\bpython3?\s+([\w./-]+\.py)\b')
MODULE_RE = re.compile(r'\b(' + '|'.join(PYTHON_PACKAGES) + r')((?:\.\w+)+)')
DATE_RE = re.compile(r'20\d\d-\d\d-\d\d')
MAP_ROW_RE = re.compile(r'^\| (amb_\w+) \| `([\w.]+)` \|', re.MULTILINE)


def _exists(base: Path, reference: str) -> bool:
    pattern = re.sub(r'<[^>]*>', '*', reference.rstrip('.,:;'))
    if '*' in pattern:
        return any(base.glob(pattern.rstrip('/')))
    return (base / pattern).exists()


def _module_exists(package: str, dotted: str) -> bool:
    """``amb_pkg.a.b.attr``: the package's first component must be a module or subpackage; later components
    may be submodules or attributes (functions, classes), which are not checked."""
    parts = dotted.strip('.').split('.')
    where = ROOT / 'src' / package / package
    return (where / f'{parts[0]}.py').exists() or (where / parts[0] / '__init__.py').exists()


def missing_references(text: str, doc_dir: Path) -> list[str]:
    """Every repository reference of ``text`` that does not exist (links relative to ``doc_dir``)."""
    missing = []
    for target in LINK_RE.findall(text):
        if re.match(r'[a-z]+:', target):               # http:, https:, mailto:
            continue
        if not _exists(doc_dir, target):
            missing.append(target)
    for ref in PATH_RE.findall(text) + PYTHON_FILE_RE.findall(text):
        if not _exists(ROOT, ref):
            missing.append(ref)
    for package, dotted in MODULE_RE.findall(text):
        if not _module_exists(package, dotted):
            missing.append(package + dotted)
    return missing


def dated_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if DATE_RE.search(line)]


def first_code_block_commands(text: str) -> list[str]:
    match = re.search(r'^```[\w-]*\n(.*?)^```', text, re.MULTILINE | re.DOTALL)
    assert match, 'README.md has no code block'
    return [line.split('#', 1)[0].strip() for line in match.group(1).splitlines() if line.split('#', 1)[0].strip()]


def source_modules() -> set[tuple[str, str]]:
    """(package, dotted module) for every module under src/<pkg>/<pkg>/, subpackages included."""
    out = set()
    for package in PYTHON_PACKAGES:
        base = ROOT / 'src' / package / package
        for path in base.rglob('*.py'):
            rel = path.relative_to(base).with_suffix('')
            if rel.name == '__init__':
                if rel.parent == Path('.'):
                    continue
                rel = rel.parent
            out.add((package, '.'.join(rel.parts)))
    return out


@pytest.mark.parametrize('doc', DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_repository_reference_exists(doc):
    assert missing_references(doc.read_text(encoding='utf-8'), doc.parent) == []


@pytest.mark.parametrize('doc', DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_dated_lines(doc):
    assert dated_lines(doc.read_text(encoding='utf-8')) == []


def test_the_finders_catch_planted_mistakes():
    planted = ('see notes/gcal.md and [the run](docs/NO_SUCH.md); run `python bench/bench_nothing.py`, '
               '`python other_script.py`, `src/amb_plant/profiles/no_such.yaml`, `src/<pkg>/no_such_dir/`, '
               '`amb_balancing.no_such_module.fn` and [CONVENTIONS](CONVENTIONS.md)\n'
               'Measured 2026-12-21 on the idle machine\n')
    assert missing_references(planted, ROOT) == [
        'docs/NO_SUCH.md', 'CONVENTIONS.md', 'notes/gcal.md', 'docs/NO_SUCH.md', 'bench/bench_nothing.py',
        'src/amb_plant/profiles/no_such.yaml', 'src/<pkg>/no_such_dir/', 'bench/bench_nothing.py',
        'other_script.py', 'amb_balancing.no_such_module.fn']
    assert dated_lines(planted) == ['Measured 2026-12-21 on the idle machine']
    present = ('[conventions](docs/CONVENTIONS.md#axes), `python bench/run_all.py`, `src/<pkg>/test/`, '
               '`bench/bench_*.py`, `amb_balancing.closed_loop.run_closed_loop`, [x](https://example.org/a)')
    assert missing_references(present, ROOT) == []
    assert first_code_block_commands('text\n```bash\nmake run   # a\n\nmake test  # b\n```\n') == ['make run',
                                                                                             'make test']


def test_readme_starts_with_the_two_set_up_free_commands():
    assert first_code_block_commands(README.read_text(encoding='utf-8')) == ['make run', 'make test']


def test_the_module_map_has_one_row_per_module():
    rows = MAP_ROW_RE.findall(README.read_text(encoding='utf-8'))
    assert len(rows) == len(set(rows)), 'a module has two rows'
    modules = source_modules()
    assert len(modules) > 50
    assert sorted(modules - set(rows)) == [], 'modules without a row in the README module map'
    assert sorted(set(rows) - modules) == [], 'module-map rows for modules that do not exist'
