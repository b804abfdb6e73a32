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
``ismc_check --html``: the page's content, and the pages in a real browser.

The browser is Debian's headless Chromium, driven by ``test/browser/render.js`` (node, over
the DevTools protocol on a pipe): for each page it returns the rendered text, the console
messages and uncaught exceptions, and a screenshot of each figure's drawing.  A page must show
its verdict and metrics, have no console error and no figure that rendered blank.  A control
page with a console error, an exception and an empty figure checks that these checks fail.
Without chromium or node (``make test-deps`` installs both) the browser tests are skipped with
the reason, and fail under CI (``CI`` set).
"""

import json
import pathlib
import re
import subprocess

from ismc_controller.bag.check.cli import main as check_main
from ismc_controller.bag.check.html import render, write_index
from ismc_controller.bag.check.report import CheckReport
from ismc_controller.bag.check.rules import format_value
from ismc_controller.core.metrics import METRIC_KEYS
import pytest

from browser import browser_or_skip  # noqa: I100 - a helper beside the tests

pytest.importorskip('matplotlib')
from PIL import Image, ImageStat  # noqa: E402,I100 - pillow comes with matplotlib

ROOT = pathlib.Path(__file__).resolve().parent.parent
BAGS = ROOT / 'bags'
RENDER = ROOT / 'test' / 'browser' / 'render.js'
CASES = {'paper_a': 'FAIL — as the spec expects', 'paper_b': 'PASS', 'paper_c': 'PASS'}


EXIT_CODES = {'paper_a': 1, 'paper_b': 0, 'paper_c': 0}


@pytest.fixture(scope='module')
def reports(tmp_path_factory):
    """
    Check the committed bags with ``ismc_check BAG --json … --html …``; write an index.

    :return: ({case: (metrics from the JSON report, the HTML page)}, the index page).
    """
    out = tmp_path_factory.mktemp('html')
    written = {}
    for case in CASES:
        page, report_json = out / case / 'report.html', out / case / 'check.json'
        code = check_main([str(BAGS / f'{case}.mcap'), '--json', str(report_json),
                           '--html', str(page)])
        assert code == EXIT_CODES[case], case   # --html keeps the check's exit code
        written[case] = (json.loads(report_json.read_text(encoding='utf-8')), page)
    index_entries = [(case, CheckReport(path=case, description=case,
                                        metrics={k: data.get(k) for k in METRIC_KEYS},
                                        verdict=data['verdict']), f'{case}/report.html')
                     for case, (data, _) in written.items()]
    return written, write_index(index_entries, out / 'index.html')


# ------------------------------------------------------------------------ without a browser
def test_the_page_is_self_contained_and_leads_with_the_verdict(reports):
    written, _ = reports
    for case, (metrics, path) in written.items():
        page = path.read_text(encoding='utf-8')
        # Nothing to fetch: no script, stylesheet, image or frame, no reference that is
        # not to the page itself (SVG's url(#id) and the xmlns names are not fetched).
        lowered = re.sub(r'xmlns(:\w+)?="[^"]*"', '', page.lower())
        for tag in ('<script', '<link', '<img', '<iframe', '<object', '@import'):
            assert tag not in lowered, (case, tag)
        assert not re.search(r'url\((?!#)', lowered), case
        assert not re.search(r'(src|href)\s*=\s*["\'](?!#)', lowered), case
        assert not re.search(r'https?://', lowered), case
        assert page.count('<figure class="paper-figure"') == 4
        assert page.count('<svg') == 4
        verdict = page.index('id="verdict"')
        assert verdict < page.index('id="checks"') < page.index('id="fig4"')
        assert CASES[case] in page
        assert format_value(metrics['rms_position_error']) in page
        assert 'id="parameters"' in page and 'id="topics"' in page


def test_a_report_without_series_is_refused():
    with pytest.raises(ValueError, match='no series'):
        render(CheckReport(path='run.mcap'))


def test_ismc_check_html_on_an_unusable_bag_writes_nothing(tmp_path, capsys):
    missing = tmp_path / 'missing.html'
    assert check_main([str(tmp_path / 'nothing.mcap'), '--html', str(missing)]) == 2
    assert not missing.exists()
    assert 'ismc_check:' in capsys.readouterr().err


# --------------------------------------------------------------------------- in a browser


def _render(pages, out):
    node, chromium = browser_or_skip()
    result = subprocess.run([node, str(RENDER), chromium, str(out), *map(str, pages)],
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout)


def blank(png) -> bool:
    """Tell whether a screenshot is (nearly) one colour: nothing was drawn."""
    image = Image.open(png).convert('L')
    stat = ImageStat.Stat(image)
    histogram = image.histogram()
    inked = sum(histogram[:200]) / max(1, image.width * image.height)
    return stat.stddev[0] < 5.0 or inked < 0.005


def _errors(page):
    return [m for m in page['console'] if m['level'] in ('error', 'assert')] \
        + page['exceptions']


CONTROL_PAGE = (
    '<!DOCTYPE html><html><head><meta charset="utf-8"><title>control</title></head><body>'
    '<p>verdict: none</p>'
    '<figure id="blank"><svg width="400" height="300"></svg><figcaption>empty'
    '</figcaption></figure>'
    '<figure id="drawn"><svg width="400" height="300"><rect x="10" y="10" width="380" '
    'height="280" fill="none" stroke="black" stroke-width="4"/><line x1="10" y1="290" '
    'x2="390" y2="10" stroke="blue" stroke-width="3"/></svg></figure>'
    '<script>console.error("deliberate"); notDefined();</script></body></html>')


@pytest.fixture(scope='module')
def rendered(reports, tmp_path_factory):
    """
    Render the reports, the index and the control page in one browser (one start of it).

    render.js opens each page in a tab of its own, with its own console and exceptions.

    :return: ([(case, rendered report page)], the rendered index, the rendered control page).
    """
    written, index = reports
    out = tmp_path_factory.mktemp('rendered')
    control = out / 'control.html'
    control.write_text(CONTROL_PAGE, encoding='utf-8')
    pages = [path for _, path in written.values()] + [index, control]
    pages_rendered = _render(pages, out / 'shots')
    assert len(pages_rendered) == len(pages)
    return list(zip(written, pages_rendered)), pages_rendered[-2], pages_rendered[-1]


@pytest.mark.timeout(300)
def test_each_report_renders_in_chromium_with_its_verdict_metrics_and_figures(reports,
                                                                              rendered):
    written, _ = reports
    report_pages, index_page, _ = rendered
    assert [case for case, _ in report_pages] == list(written) == list(CASES)
    for case, page in report_pages:
        metrics, _ = written[case]
        assert _errors(page) == [], (case, page['console'], page['exceptions'])
        text = page['text']
        assert f'verdict: {CASES[case]}' in text, (case, text[:400])
        for key in ('rms_position_error', 'max_abs_s1', 'max_abs_s2'):
            assert key in text and format_value(metrics[key]) in text, (case, key)
        assert [f['id'] for f in page['figures']] == ['fig4', 'fig5', 'fig6', 'fig7']
        for figure in page['figures']:
            assert figure['svgs'] == 1 and figure['width'] > 300 and figure['height'] > 200
            assert not blank(figure['screenshot']), (case, figure)
    assert _errors(index_page) == []
    for case in CASES:
        assert case in index_page['text']
    assert 'FAIL — as the spec expects' in index_page['text']


@pytest.mark.timeout(300)
def test_the_browser_check_sees_console_errors_and_blank_figures(rendered):
    # The control page, rendered with the reports (the same browser, a tab of its own).
    _, _, page = rendered
    assert 'verdict: none' in page['text'], page['text'][:200]
    assert any(m['text'] == 'deliberate' for m in page['console'] if m['level'] == 'error')
    assert any('notDefined' in e for e in page['exceptions'])
    figures = {f['id']: f for f in page['figures']}
    assert blank(figures['blank']['screenshot'])
    assert not blank(figures['drawn']['screenshot'])
