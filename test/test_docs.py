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
The documentation: its generated parts are current, and ``make docs`` builds it.

``make docs`` (Sphinx + MyST + autodoc, warnings are errors) is run once per session into
``build/docs`` — the directory a developer's ``make docs`` uses, so a second run re-reads only
what changed.  The built index and an API page are opened in Debian's headless Chromium
(``test/browser/render.js``, as ``test_report_html.py`` does), and every relative link of the
built HTML must name a file, and an id where it has one.
"""

import json
import os
import pathlib
import subprocess
import time

from ismc_controller.tools import docs
import pytest

from browser import browser_or_skip  # noqa: I100 - a helper beside the tests

ROOT = pathlib.Path(__file__).resolve().parent.parent
HTML = ROOT / 'build' / 'docs' / 'html'
RENDER = ROOT / 'test' / 'browser' / 'render.js'


def _page(path: pathlib.Path) -> str:
    return path.read_text(encoding='utf-8')


# ------------------------------------------------------------------ the generated parts
def test_the_robustness_table_is_generated_from_the_committed_json():
    assert docs.block(_page(docs.DOCS / 'robustness.md'), 'robustness').strip() \
        == docs.robustness_block().strip(), 'run `python -m ismc_controller.tools.docs --write`'


def test_the_speed_table_is_generated_from_bench_json():
    # The stamp names the commit that holds bench.json, which a regenerating commit cannot
    # know yet: it is checked for its form, the rest for its content.
    stamp, _, rest = docs.block(_page(docs.DOCS / 'speed.md'), 'speed').strip().partition(' ')
    generated = docs.speed_block(stamp='@').strip().partition(' ')[2]
    assert rest.partition('Machine:')[2] == generated.partition('Machine:')[2], \
        'run `python -m ismc_controller.tools.docs --write`'
    assert stamp == '`make' and 'as committed in `' in rest.partition('Machine:')[0]


def test_the_api_pages_list_every_module():
    pages = docs.api_pages()
    on_disk = {path.name: _page(path) for path in (docs.DOCS / 'api').glob('*.md')}
    assert on_disk == pages, 'run `python -m ismc_controller.tools.docs --write`'
    listed = _page(docs.DOCS / 'api' / 'index.md')
    for module in docs.api_modules():
        assert f'`{module}`' in listed


def test_a_results_block_states_its_commit_and_machine_once():
    run = json.loads(_page(docs.ROBUSTNESS_JSON))
    text = docs.robustness_block()
    assert text.count(run['commit']) == 1 and text.count(run['machine']) == 1
    assert docs.speed_block().count('AMD EPYC') == 1


def test_broken_links_are_found(tmp_path):
    (tmp_path / 'a.html').write_text('<p id="here"><a href="b.html#x">b</a> <a href="#here">'
                                     'a</a> <a href="gone.html">g</a> <img src="x.png">'
                                     '<a href="https://example.org/">e</a></p>')
    (tmp_path / 'b.html').write_text('<p id="y"></p>')
    assert docs.broken_links(tmp_path) == [
        'a.html: b.html#x (no such id)', 'a.html: gone.html (no file)', 'a.html: x.png (no file)']


# ------------------------------------------------------------------------- the build
@pytest.fixture(scope='session')
def built():
    """Run ``make docs`` once for the session; return its wall time in seconds."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('AMENT_PREFIX_PATH', str(ROOT / '.venv'))
    start = time.monotonic()
    result = subprocess.run(['make', '-s', '-C', str(ROOT), 'docs'], env=env,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, (result.stdout + result.stderr)[-4000:]
    return time.monotonic() - start


@pytest.mark.timeout(660)
def test_make_docs_writes_html_with_an_index(built):
    assert (HTML / 'index.html').is_file()
    for page in ('parameters', 'recording', 'realtime', 'sweeps', 'fleets', 'robustness',
                 'speed', 'architecture', 'api/index', 'api/ismc_controller.core',
                 'history/index'):
        assert (HTML / f'{page}.html').is_file(), page


@pytest.mark.timeout(660)
def test_every_relative_link_of_the_built_html_resolves(built):
    assert docs.broken_links(HTML) == []


@pytest.mark.timeout(900)
def test_the_index_and_the_api_render_in_chromium(built, tmp_path):
    node, chromium = browser_or_skip()
    pages = [HTML / 'index.html', HTML / 'api' / 'ismc_controller.core.html']
    result = subprocess.run([node, str(RENDER), chromium, str(tmp_path), *map(str, pages)],
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    index, core = json.loads(result.stdout)
    for page in (index, core):
        errors = [m for m in page['console'] if m['level'] in ('error', 'assert')]
        assert errors + page['exceptions'] == [], page
    assert index['title'].startswith('ismc_controller'), index['title']
    assert 'Integral Sliding Mode' in index['text']
    for link in ('Parameters', 'Real time', 'Speed', 'API reference'):
        assert link in index['text'], link
    # The API page holds the law's module, from its docstring, and its members.
    assert 'ismc_controller.core.control_law' in core['text']
    assert 'Integral sliding mode control of a unicycle' in core['text']
    assert 'ControllerParams' in core['text']
