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
The license-header check ament_copyright makes, for a tree where ament_copyright is missing.

ament_copyright (ament_lint) is not published on PyPI, so it cannot be installed beside the
Jazzy wheels here.  This check applies its rule for the ``apache2`` license to every ``.py``
file: the first comment block (after an optional shebang) holds a ``Copyright <year> <holder>``
line followed by the Apache-2.0 header text of ament_copyright's ``apache2`` template, line for
line.  On a real ROS install ``ament_copyright`` itself passes the same files.

Usage: ``python test/copyright_check.py PATH...`` — prints one line per file without a valid
header and exits 1 if there is any.
"""

import pathlib
import re
import sys

LICENSE_LINES = (
    'Licensed under the Apache License, Version 2.0 (the "License");',
    'you may not use this file except in compliance with the License.',
    'You may obtain a copy of the License at',
    '',
    '    http://www.apache.org/licenses/LICENSE-2.0',
    '',
    'Unless required by applicable law or agreed to in writing, software',
    'distributed under the License is distributed on an "AS IS" BASIS,',
    'WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.',
    'See the License for the specific language governing permissions and',
    'limitations under the License.',
)
COPYRIGHT = re.compile(r'^Copyright (\d{4})(-\d{4})? \S.*$')


def header_problem(text: str):
    """
    Return why a source file's header is not an Apache-2.0 copyright header, or None.

    :param text: the file's content.
    """
    lines = text.split('\n')
    if lines and lines[0].startswith('#!'):
        lines = lines[1:]
    block = []
    for line in lines:
        if not line.startswith('#'):
            break
        block.append(line[2:] if line.startswith('# ') else line[1:])
    if not block:
        return 'no copyright header (the file does not start with a comment block)'
    if not COPYRIGHT.match(block[0]):
        return f'first header line is not "Copyright <year> <holder>": {block[0]!r}'
    body = block[1:]
    if body and body[0] == '':
        body = body[1:]
    if tuple(body[:len(LICENSE_LINES)]) != LICENSE_LINES:
        return 'the Apache-2.0 license text does not follow the copyright line'
    return None


def main(argv=None) -> int:
    """Check every ``.py`` file under the given paths."""
    problems = 0
    for root in (argv if argv is not None else sys.argv[1:]):
        root = pathlib.Path(root)
        files = [root] if root.is_file() else sorted(root.rglob('*.py'))
        for path in files:
            if '__pycache__' in path.parts:
                continue
            reason = header_problem(path.read_text(encoding='utf-8'))
            if reason is not None:
                problems += 1
                print(f'{path}: {reason}')
    print(f'{problems} file(s) without a valid copyright header' if problems
          else 'copyright headers: all files pass')
    return 1 if problems else 0


if __name__ == '__main__':
    raise SystemExit(main())
