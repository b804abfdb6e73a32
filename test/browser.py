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

"""The headless browser the page tests use: Debian's chromium, driven from node."""

import os
import shutil

import pytest


def browser_or_skip():
    """
    Return (node, chromium), or skip the test saying what is missing (fail it under CI).

    :return: the paths of the node and chromium executables.
    """
    chromium = shutil.which('chromium') or shutil.which('chromium-browser')
    node = shutil.which('node')
    missing = None
    if chromium is None:
        missing = "chromium is not installed (make test-deps installs Debian's chromium)"
    elif node is None:
        missing = 'node is not installed (make test-deps installs nodejs)'
    if missing:
        if os.environ.get('CI'):
            pytest.fail(f'cannot run the browser test: {missing}')
        pytest.skip(f'cannot run the browser test: {missing}')
    return node, chromium
