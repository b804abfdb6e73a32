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
Sphinx configuration of the HTML documentation (``make docs``).

The configuration a ROS build farm's ``rosdoc2`` gives a Python package: Sphinx with
``myst_parser`` for the Markdown pages, ``sphinx_rtd_theme``, and ``autodoc`` (with
``napoleon``) for the API reference from the docstrings.  ``make docs`` runs it with
``-W --keep-going``: a warning is an error (the relative links are then checked by
``tools/docs.py --check-links``).
"""

import pathlib
import re
import sys

import sphinx.pycode.parser

ROOT = pathlib.Path(__file__).resolve().parent.parent
# autodoc imports the source tree, as the tests do.
sys.path.insert(0, str(ROOT))

project = 'ismc_controller'
author = 'ismc_controller contributors'
copyright = '2026, ismc_controller contributors'  # noqa: A001 (Sphinx's name)
release = ''

extensions = [
    'sphinx.ext.autodoc',
    'sphinx.ext.napoleon',
    'myst_parser',
]

source_suffix = {'.md': 'markdown'}
root_doc = 'index'
exclude_patterns = ['_build', 'robustness.json', 'foxglove_layout.json']

myst_heading_anchors = 4
myst_enable_extensions = ['colon_fence']

# The API reference: each module's docstring and its public members, in source order.
# A package's re-exports (its ``__all__``) are documented where they are defined, once.
autodoc_default_options = {
    'members': True,
    'member-order': 'bysource',
    'show-inheritance': True,
    'ignore-module-all': True,
}
autodoc_typehints = 'none'
# The docstrings name types and neighbours informally (``Scenario``, ``wire.read_clock``,
# ``rclpy.node.Node``): prose for a reader of the source, not references this build could
# resolve, so they are not checked (no ``-n``).  Links between the pages are checked: a
# missing one is a warning, hence an error (``-W``), and test/test_docs.py checks every
# relative link of the built HTML.  A short name that two modules define (``suite``) stays
# unlinked rather than failing the build.
nitpicky = False
suppress_warnings = ['ref.python']

# autodoc reads each module's source for its ``#:`` comments and the source order (an ``ast``
# walk), and also tokenizes it for the line numbers of its definitions, which only
# ``sphinx.ext.viewcode`` uses: not loaded here, and the tokenizer was about a third of the
# build's time, so it is skipped.


def _no_definitions(self):
    self.definitions = {}


sphinx.pycode.parser.Parser.parse_definition = _no_definitions

# The docstrings are written for the source first: ``|s|`` is an absolute value, not an RST
# substitution, and a few simple tables have a row wider than its columns.  Rather than
# change the code, the build reads them that way: bars outside literals become the
# same-width U+2223 (tables keep their columns), a trailing ``_`` (``numpy.bool_``) is not a
# link, and a simple table that does not parse is shown as preformatted text.
_LITERAL = re.compile(r'(``.+?``|`[^`]*`_{0,2}|\\S)')
_BORDER = re.compile(r'^\s*=+( +=+)+\s*$')


def _inline(line):
    parts = _LITERAL.split(line)
    for i in range(0, len(parts), 2):
        parts[i] = parts[i].replace('|', '\u2223')
        parts[i] = re.sub(r'(?<=\w)_(?=[\s.,;:)\]]|$)', r'\\_', parts[i])
    return ''.join(parts)


def _table_is_broken(rows, border):
    gaps = [m.span() for m in re.finditer(r' +', border.rstrip())]
    return any(row[a:b].strip() for row in rows if not _BORDER.match(row) for a, b in gaps)


def _tables(lines):
    out, i = [], 0
    while i < len(lines):
        if not _BORDER.match(lines[i]):
            out.append(lines[i])
            i += 1
            continue
        j, borders = i, 0
        while j < len(lines) and lines[j].strip():
            borders += bool(_BORDER.match(lines[j]))
            j += 1
            if borders == 3:
                break
        table = lines[i:j]
        if _table_is_broken(table, lines[i]):
            indent = len(lines[i]) - len(lines[i].lstrip())
            out += [' ' * indent + '::', ''] + ['    ' + row for row in table] + ['']
        else:
            out += table
        i = j
    return out


def _docstring(app, what, name, obj, options, lines):
    literal_indent = None
    for k, line in enumerate(lines):
        indent = len(line) - len(line.lstrip())
        if literal_indent is not None:
            if not line.strip() or indent > literal_indent:
                continue
            literal_indent = None
        stripped = line.strip()
        grid_row = stripped.startswith('|') and stripped.endswith('|') and stripped.count('|') > 2
        if stripped.startswith(('+-', '+=')) or grid_row:
            continue
        if not stripped.startswith('>>>'):
            lines[k] = _inline(line)
        if stripped.endswith('::'):
            literal_indent = indent
    lines[:] = _tables(lines)


def setup(app):
    app.connect('autodoc-process-docstring', _docstring)
    return {'parallel_read_safe': True, 'parallel_write_safe': True}


html_theme = 'sphinx_rtd_theme'
html_title = 'ismc_controller documentation'
html_static_path = []
