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
    main = pytest.importorskip('ament_flake8.main')
    rc, errors = main.main_with_errors(argv=existing_lint_paths())
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)


@pytest.mark.pep257
@pytest.mark.linter
def test_pep257(in_repo_root):
    main = pytest.importorskip('ament_pep257.main')
    rc = main.main(argv=existing_lint_paths())
    assert rc == 0, 'Found docstring style errors (listed in the captured stdout above)'
