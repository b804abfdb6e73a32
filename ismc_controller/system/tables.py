# Copyright 2026 ismc_controller contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Tables and JSON for people and programs: one helper each, used by every report of the package.

* :func:`text_table` — columns aligned with spaces, a dashed rule under the header (what
  ``ismc_run``, ``ismc_check`` and ``ismc_demo`` print);
* :func:`markdown_table` — a GitHub-flavoured Markdown table (the README's and the docs'
  generated tables: the fault suite, the bench, the real-time figures);
* :func:`json_safe` — a value made of numpy scalars, tuples and non-finite floats turned
  into what :func:`json.dumps` writes as strict JSON (``inf``/``nan`` as strings);
* :func:`write_json_atomically` — a report file another process reads: whole or not at all.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import tempfile
from typing import Any, Mapping, Sequence, Union

import numpy as np


def text_table(header: Sequence[Any], rows: Sequence[Sequence[Any]]) -> str:
    """
    Return the rows as a text table: columns left-aligned to their widest cell.

    :param header: the column titles.
    :param rows: the cells, one sequence per row, as many as the header has (``str()`` of each).
    :return: the header, a rule of dashes, the rows; trailing spaces stripped, no final newline.
    """
    cells = [[str(cell) for cell in row] for row in [header, *rows]]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]

    def line(row):
        return '  '.join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip()
    return '\n'.join([line(cells[0]), '  '.join('-' * width for width in widths),
                      *(line(row) for row in cells[1:])])


def markdown_table(header: Sequence[Any], rows: Sequence[Sequence[Any]]) -> str:
    """
    Return the rows as a Markdown table.

    :param header: the column titles (Markdown allowed; a ``|`` in a cell must come escaped).
    :param rows: the cells, one sequence per row (``str()`` of each).
    :return: the header line, the ``|---|`` rule and one line per row, no final newline.
    """
    def line(row):
        return '| ' + ' | '.join(str(cell) for cell in row) + ' |'
    return '\n'.join([line(header), '|' + '---|' * len(header), *(line(row) for row in rows)])


def json_safe(value: Any) -> Any:
    """
    Return ``value`` with only what strict JSON holds.

    numpy scalars become their Python values, mappings get string keys, tuples become lists,
    and a non-finite float becomes its string (``'inf'``, ``'nan'``) — so a report computed
    with numpy is never lost at its last step to :func:`json.dumps` refusing it.

    :param value: any nesting of mappings, lists, tuples, numbers, strings, None.
    :return: the same structure, JSON-serialisable with ``allow_nan=False``.
    """
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, Mapping):
        return {str(key): json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    return value


def write_json_atomically(path: Union[str, os.PathLike], data: Any) -> None:
    """
    Write ``data`` (made :func:`json_safe`) to ``path`` as JSON: a temporary file, then a rename.

    A process killed while writing leaves the old file or none, never half of one, so the
    reader (another process, after this one ended) finds a whole report or none.

    :param path: the file; its folder must exist.
    :param data: what :func:`json_safe` accepts.
    :raises OSError: if it cannot be written (no temporary file is left behind).
    """
    target = pathlib.Path(path)
    descriptor, temporary = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp',
                                             dir=target.parent)
    try:
        with os.fdopen(descriptor, 'w', encoding='utf-8') as handle:
            json.dump(json_safe(data), handle, sort_keys=True, allow_nan=False)
            handle.write('\n')
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, target)
    except BaseException:
        pathlib.Path(temporary).unlink(missing_ok=True)
        raise
