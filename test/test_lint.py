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
Code-style tests with ament's settings, as ``colcon test`` runs them for a ROS 2 package.

flake8 runs through ament_flake8 with its bundled configuration (max-line-length 99,
import-order-style google, single quotes, the flake8-builtins, -comprehensions, -docstrings,
-import-order and -quotes plugins) plus ``docstring-convention = all``, which makes its
flake8-docstrings check what ament_pep257's "ament" convention checks (pydocstyle without
D100-D107, D203, D212, D404: a multi-line docstring starts with its summary on the line after
the opening quotes).  With the bundled configuration alone flake8-docstrings uses pydocstyle's
"pep257" convention, which leaves out D213-D215, D405-D411, D413 and D415-D418 of those; so
ament_pep257 had a second pass of pydocstyle over every file (7 s of ``make test``) for them.
One pass now checks both sets: ``test_pep257`` checks that it does, code by code and on a file
that breaks the codes only ament_pep257's convention has.
"""

import configparser
import os
from pathlib import Path
import subprocess
import sys

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
LINT_PATHS = ('ismc_controller', 'sim_plant', 'test', 'setup.py')


@pytest.fixture
def in_repo_root(monkeypatch):
    """Run the linter from the repository root, so the reported paths are relative to it."""
    monkeypatch.chdir(REPO_ROOT)


def existing_lint_paths() -> list:
    """
    Return the lint targets that exist in this checkout.

    :return: repository-relative paths.
    """
    return [path for path in LINT_PATHS if os.path.exists(REPO_ROOT / path)]


def flake8_config(directory: Path) -> Path:
    """
    Write ament_flake8's bundled configuration with ``docstring-convention = all``.

    flake8-docstrings then reports every pydocstyle code but the configuration's
    ``extend-ignore`` ones, which are ament_pep257's "ament" ignores (and no other D code).

    :param directory: where to write the configuration.
    :return: the configuration file.
    """
    from ament_flake8 import main as flake8_main
    parser = configparser.ConfigParser()
    parser.read(Path(flake8_main.__file__).parent / 'configuration' / 'ament_flake8.ini')
    parser['flake8']['docstring-convention'] = 'all'
    path = directory / 'ament_flake8_and_pep257.ini'
    with open(path, 'w', encoding='utf-8') as handle:
        parser.write(handle)
    return path


@pytest.mark.flake8
@pytest.mark.pep257
@pytest.mark.linter
def test_flake8(in_repo_root, tmp_path):
    # flake8 checks files in a multiprocessing pool, which forks. Forked from this pytest
    # process, which earlier tests have left with DDS and executor threads, a child can inherit
    # a lock held by one of them and hang forever (a CI run lost its 300-s timeout here; 14 s
    # alone). A fresh interpreter has no such threads.
    pytest.importorskip('ament_flake8.main')
    script = ('import sys\n'
              'from ament_flake8.main import main_with_errors\n'
              'rc, errors = main_with_errors(argv=sys.argv[1:])\n'
              'sys.exit(rc)\n')
    result = subprocess.run([sys.executable, '-c', script, '--config',
                             str(flake8_config(tmp_path)), *existing_lint_paths()],
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, \
        'flake8 found code style errors / warnings:\n' + result.stdout + result.stderr


@pytest.mark.pep257
@pytest.mark.linter
def test_pep257(tmp_path, monkeypatch):
    """
    test_flake8's run checks every code ament_pep257 checks, and only those of pydocstyle.

    The codes: pydocstyle's, less ament_pep257's "ament" ignores, are the ones the flake8
    configuration does not ignore.  And on a file: what breaks only codes the "pep257"
    convention leaves out (D213 a summary on the first line, D413 no blank line after the last
    section, D407 a section without its dashes) fails that run; ament_pep257 fails it too;
    with the bundled configuration alone flake8 passed it (the pass this run replaces).
    """
    flake8_main = pytest.importorskip('ament_flake8.main')
    pep257_main = pytest.importorskip('ament_pep257.main')
    from pydocstyle.violations import ErrorRegistry
    config = flake8_config(tmp_path)
    parser = configparser.ConfigParser()
    parser.read(config)
    ignored = {code.strip() for code in parser['flake8']['extend-ignore'].split(',')}
    codes = set(ErrorRegistry.get_error_codes())
    assert codes - set(pep257_main._ament_ignore) == codes - ignored
    assert parser['flake8']['docstring-convention'] == 'all'
    broken = tmp_path / 'broken.py'
    broken.write_text('"""A module."""\n\n\ndef f():\n    """Summary on the first line.\n\n'
                      '    Returns\n    value: one.\n    """\n    return 1\n',
                      encoding='utf-8')
    monkeypatch.chdir(tmp_path)   # ament_flake8 walks the working directory for its excludes
    rc, errors = flake8_main.main_with_errors(argv=['--config', str(config), broken.name])
    found = {error.split(': ')[1].split()[0] for error in errors}
    assert rc == 1 and {'D213', 'D407', 'D413'} <= found, errors
    assert pep257_main.main(argv=[broken.name]) == 1
    assert flake8_main.main_with_errors(argv=[broken.name])[0] == 0


@pytest.mark.linter
def test_copyright_headers():
    # ament_copyright is not on PyPI; test/copyright_check.py applies its apache2 rule.
    from copyright_check import main
    assert main([str(REPO_ROOT / path) for path in existing_lint_paths()]) == 0


@pytest.mark.parametrize('text', [
    '"""No header."""\n',
    '# Copyright 2026 someone\n"""Docstring."""\n',
    '# SPDX-License-Identifier: Apache-2.0\n',
    '# Licensed under the Apache License, Version 2.0 (the "License");\n',
])
def test_copyright_check_refuses_a_missing_or_partial_header(text):
    from copyright_check import header_problem
    assert header_problem(text) is not None


def test_copyright_check_accepts_the_header_after_a_shebang():
    from copyright_check import header_problem, LICENSE_LINES
    header = '#!/usr/bin/env python3\n# Copyright 2026 ismc_controller contributors\n#\n' + \
        ''.join(f'# {line}\n' if line else '#\n' for line in LICENSE_LINES)
    assert header_problem(header + '\n"""Docstring."""\n') is None
