"""The one decorator for the project's numba kernels: an on-disk cache that is never stale.

numba's own ``cache=True`` checks a cached kernel against the file that defines it and nothing else.  A kernel's
machine code also holds every kernel it calls (compiled into it) and every global constant it reads (frozen at
compile time), and those live in other files: ``compiled_loop.loop_kernel`` calls the PID, the plug-ins
(repetitive, notch, LMS, excitation), the cross-feedback, the speed estimator and the plant's kernels.  Edit a
callee and numba loads the old machine code without a word (issue 25: ZORC's read-out edited, the in-process run
unchanged, the graph's fresh compile changed).

:func:`njit` is ``numba.njit`` with the cache's source stamp replaced by the stamp of the kernel's *source
closure*: its own module and, transitively, every module of the project that a module in the closure imports.
The closure is read from the ``import`` / ``from … import`` statements of each file outside its function bodies
(the AST), resolved to files without importing anything.  A kernel reads globals only, and a module's globals are
what it defines or imports at module level, so whatever a kernel can call or read is in its closure.  A module "of
the project" is one whose source is a ``.py`` file outside the interpreter's standard library and outside every
``site-packages`` / ``dist-packages`` directory (numpy, numba, rclpy, …; numba's index already carries numba's
version).  The stamp is the SHA-256 over the sorted (module name, SHA-256 of the file's bytes) pairs: content, not
paths or modification times, so a copied tree of the same content shares the cache, and an edit of a file (a
callee, a constant, a comment) recompiles the kernels whose closure holds that file, and no other.

Limits (stated, not checked): code reached other than through a module-level import statement
(``importlib.import_module``, ``exec``, ``global`` + ``import`` in a function, a constant read from a data file at
import time) is not in the closure.  numba keeps one index per function: going back to an earlier version of a
file compiles again (nothing stale is ever loaded; an old version is not kept either).

The cache files stay where numba puts them (``__pycache__`` next to the source, ``NUMBA_CACHE_DIR`` when set, the
user cache directory when ``__pycache__`` is not writable), with numba's file names and index keys (signature, CPU,
the function's own bytecode); only the stamp differs, so a cache numba wrote with its own stamp is simply not
fresh (compiled again once, no ``make clean`` needed).  This uses numba's cache classes (``numba.core.caching``),
which are internal: requirements.txt pins numba, and amb_common/test/test_jit.py and
amb_balancing/test/test_kernel_cache.py show the cache follows an edited callee.
"""
from __future__ import annotations

import ast
import functools
import hashlib
import importlib.machinery
import os
import sys
import sysconfig

import numba
from numba.core import caching
from numba.core.dispatcher import Dispatcher

__all__ = ['njit', 'source_closure', 'source_stamp']

_EXTERNAL_DIRS = ('site-packages', 'dist-packages')
_STDLIB = tuple({os.path.realpath(sysconfig.get_paths()[key]) + os.sep for key in ('stdlib', 'platstdlib')})


@functools.lru_cache(maxsize=None)
def _is_project_file(path: str | None) -> bool:
    """A ``.py`` source outside the standard library and every site-/dist-packages directory (module docstring)."""
    if not path or not path.endswith('.py') or not os.path.isfile(path):
        return False
    real = os.path.realpath(path)
    if real.startswith(_STDLIB):
        return False
    return not any(part in _EXTERNAL_DIRS for part in real.split(os.sep))


@functools.lru_cache(maxsize=None)
def _module_file(name: str) -> str | None:
    """The source file of module ``name``, without importing it (a loaded module's own ``__file__`` first)."""
    module = sys.modules.get(name)
    if module is not None:
        return getattr(module, '__file__', None)
    path = None
    spec = None
    for i, part in enumerate(name.split('.')):
        if i and path is None:          # the parent is a plain module: ``name`` is an attribute, not a module
            return None
        try:
            spec = importlib.machinery.PathFinder.find_spec(part, path)
        except (ImportError, ValueError):
            return None
        if spec is None:
            return None
        path = spec.submodule_search_locations
    return spec.origin if spec is not None else None


def _stat_key(path: str) -> tuple[str, int, int]:
    st = os.stat(path)
    return path, st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=None)
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    with open(path, 'rb') as f:
        return hashlib.sha256(f.read()).hexdigest()


def _module_level(tree: ast.Module):
    """Every node of the module outside function bodies: the imports there are the ones that bind the module's
    globals (a kernel reads globals only; an import inside a function binds a local)."""
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        yield node
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            todo.extend(ast.iter_child_nodes(node))


@functools.lru_cache(maxsize=None)
def _imported_names(path: str, mtime_ns: int, size: int, module: str) -> tuple[str, ...]:
    """Every module name the file of ``module`` may import: for ``import a.b`` a and a.b, for ``from a import x``
    a and a.x (a.x kept only if it turns out to be a module), relative imports resolved against ``module``."""
    with open(path, 'rb') as f:
        tree = ast.parse(f.read(), filename=path)
    package = module if os.path.basename(path) == '__init__.py' else module.rpartition('.')[0]
    names: list[str] = []
    for node in _module_level(tree):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split('.') if package else []
                if node.level - 1 > len(parts):
                    continue
                base = '.'.join(parts[:len(parts) - (node.level - 1)])
                base = f'{base}.{node.module}' if node.module and base else (node.module or base)
            else:
                base = node.module or ''
            if not base:
                continue
            names.append(base)
            names.extend(f'{base}.{alias.name}' for alias in node.names if alias.name != '*')
    expanded = []
    for name in names:          # importing a.b.c runs a/__init__.py and a/b/__init__.py as well
        parts = name.split('.')
        expanded.extend('.'.join(parts[:i]) for i in range(1, len(parts) + 1))
    return tuple(dict.fromkeys(expanded))


def source_closure(module: str, path: str) -> dict[str, str]:
    """{module name: source file} of ``module`` (file ``path``) and every project module it imports, transitively."""
    return dict(_closure(module, path))


@functools.lru_cache(maxsize=None)
def _closure(module: str, path: str) -> tuple[tuple[str, str], ...]:
    # once per module and process, like the import it describes (the names' files are resolved once too)
    found = {module: path}
    todo = [module]
    while todo:
        name = todo.pop()
        for imported in _imported_names(*_stat_key(found[name]), name):
            if imported in found:
                continue
            file = _module_file(imported)
            if _is_project_file(file):
                found[imported] = file
                todo.append(imported)
    return tuple(found.items())


def source_stamp(module: str, path: str) -> str:
    """SHA-256 over the sorted (module name, content digest) pairs of :func:`source_closure`."""
    closure = source_closure(module, path)
    h = hashlib.sha256()
    for name in sorted(closure):
        h.update(f'{name}\0{_file_digest(*_stat_key(closure[name]))}\n'.encode())
    return h.hexdigest()


class _ClosureStamp:
    """Locator mix-in: the source stamp is :func:`source_stamp` of the function's module."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        self._module = py_func.__module__

    def get_source_stamp(self):
        return ('source-closure', source_stamp(self._module, self._py_file))


class _UserProvidedLocator(_ClosureStamp, caching.UserProvidedCacheLocator):
    pass


class _InTreeLocator(_ClosureStamp, caching.InTreeCacheLocator):
    pass


class _UserWideLocator(_ClosureStamp, caching.UserWideCacheLocator):
    pass


class _ClosureCacheImpl(caching.CompileResultCacheImpl):
    # numba's order (NUMBA_CACHE_DIR, __pycache__, the user cache dir); for a function without a source file
    # (``python -c``, a REPL) numba refuses to cache, as with its own cache=True
    _locator_classes = [_UserProvidedLocator, _InTreeLocator, _UserWideLocator]


class ClosureKeyedCache(caching.FunctionCache):
    """numba's per-function cache with the source-closure stamp (module docstring)."""
    _impl_class = _ClosureCacheImpl


def njit(func=None, **options):
    """``numba.njit(**options)`` (``nogil=True`` unless given) with the on-disk cache keyed on the kernel's source
    closure (module docstring).  ``@njit`` or ``@njit(fastmath=False)``; ``cache`` is not an option (always on).
    Under ``NUMBA_DISABLE_JIT=1`` the plain function, as numba."""
    if 'cache' in options:
        raise TypeError("amb_common.jit.njit always caches (keyed on the source closure): drop 'cache'")
    options.setdefault('nogil', True)

    def decorate(f):
        dispatcher = numba.njit(**options)(f)
        if isinstance(dispatcher, Dispatcher):
            dispatcher._cache = ClosureKeyedCache(dispatcher.py_func)   # as Dispatcher.enable_caching, our cache
        return dispatcher

    return decorate if func is None else decorate(func)
