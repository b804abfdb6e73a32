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
-import-order and -quotes plugins); pep257 runs through ament_pep257 with the "ament"
convention (pydocstyle without D100-D107, D203, D212, D404: a multi-line docstring starts
with its summary on the line after the opening quotes).
"""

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


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(in_repo_root):
    # flake8 checks files in a multiprocessing pool, which forks. Forked from this pytest
    # process, which earlier tests have left with DDS and executor threads, a child can inherit
    # a lock held by one of them and hang forever (a CI run lost its 300-s timeout here; 14 s
    # alone). A fresh interpreter has no such threads.
    pytest.importorskip('ament_flake8.main')
    script = ('import sys\n'
              'from ament_flake8.main import main_with_errors\n'
              'rc, errors = main_with_errors(argv=sys.argv[1:])\n'
              'sys.exit(rc)\n')
    result = subprocess.run([sys.executable, '-c', script, *existing_lint_paths()],
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, \
        'flake8 found code style errors / warnings:\n' + result.stdout + result.stderr


@pytest.mark.pep257
@pytest.mark.linter
def test_pep257(in_repo_root):
    main = pytest.importorskip('ament_pep257.main')
    rc = main.main(argv=existing_lint_paths())
    assert rc == 0, 'Found docstring style errors (listed in the captured stdout above)'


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
