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

"""The README is short and agrees with the code; the parameters page is generated."""

import pathlib
import re

from ismc_controller.tools.docs import block, parameter_tables

ROOT = pathlib.Path(__file__).resolve().parent.parent
README = (ROOT / 'README.md').read_text(encoding='utf-8')


PARAMETERS = (ROOT / 'docs' / 'parameters.md').read_text(encoding='utf-8')


def test_the_parameter_tables_are_generated_from_the_core_tables():
    assert block(PARAMETERS, 'parameters').strip() == parameter_tables().strip(), \
        'run `python -m ismc_controller.tools.docs --write`'


def test_readme_is_short_and_says_how_things_are():
    assert len(README.splitlines()) <= 300
    # No history in the README: no commit hashes (docs/history/ and git hold them).
    hashes = [word for word in re.findall(r'`([0-9a-f]{7,40})`', README)
              if re.search(r'[a-f]', word) and re.search(r'[0-9]', word)]
    assert hashes == []


def test_readme_links_to_files_that_exist():
    for target in re.findall(r'\]\(([^)#\s]+)(?:#[^)]*)?\)', README):
        if not target.startswith(('http://', 'https://')):
            assert (ROOT / target).exists(), target


def test_readme_opens_with_the_two_commands_and_ci_runs_the_test_one():
    first_block = re.search(r'```bash\n(.*?)```', README, re.S).group(1).splitlines()
    commands = [line.split('#')[0].strip() for line in first_block if line.strip()]
    assert commands == ['make demo', 'make test']
    ci = (ROOT / '.ci' / 'run').read_text(encoding='utf-8')
    assert re.search(r'^make test$', ci, re.M)


def test_every_topic_in_the_readme_is_one_the_nodes_use():
    from ismc_controller.ros.recorder_node import KNOWN_TOPICS
    table = README[README.index('| topic | type |'):]
    table = table[:table.index('\n\n')]
    names = set()
    for row in table.splitlines()[2:]:
        names.update(re.findall(r'`([^`]+)`', row.split('|')[1]))
    assert names == set(KNOWN_TOPICS)
