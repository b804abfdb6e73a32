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
Generate the README's parameter tables from the parameter tables of the core.

``python -m ismc_controller.tools.docs`` prints them; ``--write README.md`` replaces the text
between the ``<!-- parameters:begin -->`` and ``<!-- parameters:end -->`` markers.  A test
checks that the README holds exactly what this prints, so the two cannot drift apart.
"""

from __future__ import annotations

import pathlib
import sys
from typing import List, Optional

from ismc_controller.core.parameters import specs
from ismc_controller.system.registry import NODES

BEGIN, END = '<!-- parameters:begin -->', '<!-- parameters:end -->'


def _number(value) -> str:
    if isinstance(value, float):
        if value != 0.0 and (abs(value) >= 1e5 or abs(value) < 1e-3):
            return f'{value:.3g}'
        text = f'{value:.6g}'
        return text if '.' in text or 'e' in text else text + '.0'
    return str(value)


def _range(field_spec) -> str:
    if field_spec.choices:
        return ', '.join(f'`{c}`' for c in field_spec.choices)
    if field_spec.minimum is None and field_spec.maximum is None:
        return ''
    low = '−∞' if field_spec.minimum is None else _number(field_spec.minimum)
    high = '∞' if field_spec.maximum is None else _number(field_spec.maximum)
    return f'[{low}, {high}]'


def parameter_tables() -> str:
    """Return the Markdown tables of every node's parameters."""
    lines: List[str] = []
    for node, roles in NODES.items():
        lines += [f'#### `{node}`', '', '| parameter | default | unit | range | meaning |',
                  '|---|---|---|---|---|']
        for role in roles:
            for field_spec in specs(role.table):
                default = field_spec.default
                if isinstance(default, float) and field_spec.name == 'initial_theta':
                    default_text = f'{default:.6g} (20°)'
                elif isinstance(default, str):
                    default_text = f'`{default}`'
                elif isinstance(default, bool):
                    default_text = str(default).lower()
                else:
                    default_text = _number(default)
                name = role.ros_name(field_spec.name)
                lines.append(f'| `{name}` | {default_text} | {field_spec.unit} | '
                             f'{_range(field_spec)} | '
                             f'{field_spec.description.replace("|", chr(92) + "|")} |')
        lines.append('')
    return '\n'.join(lines).rstrip() + '\n'


def replace_between_markers(text: str, generated: str) -> str:
    """Return ``text`` with the marked block replaced by ``generated``."""
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[:start] + '\n' + generated + text[end:]


def main(argv: Optional[List[str]] = None) -> int:
    """Print the tables, or write them into a README (``--write README.md``)."""
    args = sys.argv[1:] if argv is None else argv
    generated = parameter_tables()
    if len(args) == 2 and args[0] == '--write':
        path = pathlib.Path(args[1])
        path.write_text(replace_between_markers(path.read_text(encoding='utf-8'), generated),
                        encoding='utf-8')
        return 0
    sys.stdout.write(generated)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
