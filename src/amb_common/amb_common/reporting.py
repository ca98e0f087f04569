"""Reports that leave the toolkit as JSON: one conversion and one writer for every command's ``--json`` and
every node's summary file.

Strict JSON (RFC 8259): numpy scalars and arrays become numbers and lists, complex numbers
``{"re": ..., "im": ...}``, and non-finite floats ``null``, explicitly (:func:`jsonable`; ``Infinity``/``NaN``
are not JSON: a value that was not measured, or is unbounded, has no number, and the report's own text
says which).  :func:`json_text` then dumps with ``allow_nan=False``, which refuses anything non-finite that
is left.  One style: two-space indent, keys in the document's order, a final newline.
"""
from __future__ import annotations

import json
import math
import os
import sys
from typing import Any

import numpy as np


def jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(key): jsonable(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(value) for value in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (complex, np.complexfloating)):
        return {'re': jsonable(float(obj.real)), 'im': jsonable(float(obj.imag))}
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def json_text(document: Any) -> str:
    """``document`` as strict JSON text in the toolkit's one style (see the module docstring)."""
    return json.dumps(jsonable(document), indent=2, allow_nan=False) + '\n'


def write_json(path: str | os.PathLike, document: Any) -> None:
    """Write ``document`` to ``path`` as strict JSON (:func:`json_text`), replacing the file atomically (a
    reader, or a tool rewriting it after every case, never leaves half a file); ``-`` writes to stdout."""
    text = json_text(document)
    if str(path) == '-':
        sys.stdout.write(text)
        return
    part = f'{os.fspath(path)}.part'
    with open(part, 'w', encoding='utf-8') as stream:
        stream.write(text)
    os.replace(part, path)
