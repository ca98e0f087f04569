"""The toolkit's command lines: one frame for every CLI and bench script.

* Parse: :class:`ArgumentParser` is argparse's with a one-line error (``prog: error: argument
  --rate-hz-s: must be > 0, got 0``; argparse would print the usage first); its sub-parsers are the same
  class.  The ``type=`` helpers check a value's range where it is parsed, so a CLI never sees a zero rate or
  a negative count.
* Refuse: a bad argument or profile is one line ``prog: error: <what, naming it>`` on stderr and exit code 2,
  never a traceback.  :func:`command`, the decorator of every CLI's ``main``, turns a
  :class:`~amb_common.profiles.ProfileError` (or another given exception) escaping it into that line and
  returns the exit code; :func:`fail_usage` prints the line for a check that needs several arguments
  together.
* ``--json``: :func:`write_json` (amb_common.reporting, re-exported here) is the one writer, strict JSON
  (RFC 8259): non-finite floats are written as ``null``, explicitly, and ``allow_nan=False`` refuses
  anything non-finite left; one style (see amb_common.reporting).  The nodes' summary files use it too.
* ``--plots``: :func:`pyplot` is the one place matplotlib is set up (the ``Agg`` back end: files, no
  display); it returns ``matplotlib.pyplot``.
"""
from __future__ import annotations

import argparse
import functools
import math
import sys
from typing import Any, Callable, NoReturn

from amb_common.profiles import ProfileError
from amb_common.reporting import json_text, write_json   # the one --json writer (re-exported)

EXIT_USAGE = 2


class ArgumentParser(argparse.ArgumentParser):
    """argparse.ArgumentParser whose errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message}\n')


def fail_usage(prog: str, message: str) -> int:
    """Print the one-line usage error of ``prog``; returns the exit code (2) for ``return fail_usage(...)``."""
    print(f'{prog}: error: {message}', file=sys.stderr)
    return EXIT_USAGE


def command(prog: str, *also: type[BaseException]) -> Callable[[Callable[..., int | None]], Callable[..., int]]:
    """The frame of a CLI's ``main(argv=None, ...)``: it returns the exit code, never raises it, never a traceback
    for bad input.

    A :class:`~amb_common.profiles.ProfileError` (a bad parameter, key or profile, a run-id clash) or one of
    ``also`` (the tool's own bad-input errors, e.g. a malformed file) escaping ``main`` is :func:`fail_usage`'s
    one line and exit code 2; argparse's exits (a bad argument: its one line and 2, ``--help``: 0) become
    the return value; ``None`` is 0.  ``@cli.command('analyze', bag_io.BagError)`` above ``def main``.
    """
    def frame(main: Callable[..., int | None]) -> Callable[..., int]:
        @functools.wraps(main)
        def framed(*args: Any, **kwargs: Any) -> int:
            try:
                code = main(*args, **kwargs)
            except SystemExit as stop:
                code = stop.code
            except (ProfileError, *also) as error:
                return fail_usage(prog, str(error))
            if code is None or isinstance(code, int):
                return code or 0
            print(code, file=sys.stderr)       # SystemExit('text'): the text, exit code 1 (as sys.exit does)
            return 1
        return framed
    return frame


def pyplot():
    """``matplotlib.pyplot`` on the file-only ``Agg`` back end: every ``--plots`` sets matplotlib up here."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _number(kind: type, check: Callable[[float], bool], what: str):
    def parse(text: str):
        try:
            value = kind(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f'must be {what}, got {text!r}') from None
        if not (math.isfinite(value) and check(value)):
            raise argparse.ArgumentTypeError(f'must be {what}, got {text!r}')
        return value
    parse.__name__ = what      # argparse names the type in some messages
    return parse


finite_float = _number(float, lambda v: True, 'a finite number')
positive_float = _number(float, lambda v: v > 0.0, 'a finite number > 0')
non_negative_float = _number(float, lambda v: v >= 0.0, 'a finite number >= 0')
fraction = _number(float, lambda v: 0.0 < v < 1.0, 'a number between 0 and 1 (exclusive)')
positive_int = _number(int, lambda v: v > 0, 'a whole number > 0')
non_negative_int = _number(int, lambda v: v >= 0, 'a whole number >= 0')


__all__ = ['ArgumentParser', 'EXIT_USAGE', 'fail_usage', 'finite_float', 'fraction', 'json_text', 'non_negative_float',
           'non_negative_int', 'positive_float', 'positive_int', 'pyplot', 'command', 'write_json']
