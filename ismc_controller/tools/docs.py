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
Generate the documentation's generated parts, so that they cannot drift from their sources.

``python -m ismc_controller.tools.docs`` prints the parameter tables; ``--write`` rewrites every
generated block under ``docs/`` (between its ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``
markers):

======================  ==============  ===============================================
page                    block           source
======================  ==============  ===============================================
``docs/parameters.md``  ``parameters``  the core's parameter tables and ``NODES``
``docs/robustness.md``  ``robustness``  ``docs/robustness.json`` (a ``make robustness``)
``docs/speed.md``       ``speed``       ``bench.json`` (a ``make bench``)
``docs/api/*.md``       whole pages     every module of ``ismc_controller``, ``sim_plant``
======================  ==============  ===============================================

``--robustness runs/robustness/robustness.json`` takes a new run's rows into
``docs/robustness.json``, stamped with the commit checked out and this machine, and then
rewrites the blocks.  Each results block states its machine and commit once.  Tests
(``test/test_readme.py``, ``test/test_docs.py``) check that every block holds what this prints.
``--check-links build/docs/html`` lists every relative link of the built HTML that names no
file, or no id in its page (``make docs`` runs it).
"""

from __future__ import annotations

import html
import json
import os
import pathlib
import platform
import re
import subprocess
import sys
import types
from typing import Callable, Dict, List, Optional, Tuple
from urllib.parse import unquote, urlsplit

from ismc_controller.core.parameters import specs
from ismc_controller.system.registry import NODES
from ismc_controller.system.tables import markdown_table

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOCS = ROOT / 'docs'
ROBUSTNESS_JSON = DOCS / 'robustness.json'
BENCH_JSON = ROOT / 'bench.json'
#: The packages whose modules the API reference lists.
API_PACKAGES = ('ismc_controller', 'sim_plant')


def markers(name: str) -> Tuple[str, str]:
    """Return the begin and end markers of the generated block ``name``."""
    return f'<!-- {name}:begin -->', f'<!-- {name}:end -->'


BEGIN, END = markers('parameters')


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
        rows = []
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
                rows.append((f'`{role.ros_name(field_spec.name)}`', default_text,
                             field_spec.unit, _range(field_spec),
                             field_spec.description.replace('|', chr(92) + '|')))
        lines += [f'## `{node}`', '', markdown_table(
            ('parameter', 'default', 'unit', 'range', 'meaning'), rows), '']
    return '\n'.join(lines).rstrip() + '\n'


def _git(*args: str) -> Optional[str]:
    try:
        out = subprocess.run(('git', *args), cwd=ROOT, capture_output=True, text=True,
                             check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return out or None


def robustness_block(path: pathlib.Path = ROBUSTNESS_JSON) -> str:
    """Return the robustness table of the committed run, with its commit and machine."""
    from ismc_controller.faults.rows import Row, table
    run = json.loads(path.read_text(encoding='utf-8'))
    rows = [Row(**row) for row in run['rows']]
    held = sum(1 for row in rows if row.held)
    lines = [f'`make robustness` at commit `{run["commit"]}` on {run["machine"]}: '
             f'{held} of {len(rows)} rows below held.']
    if run.get('note'):
        lines[0] += ' ' + run['note']
    return '\n'.join(lines) + '\n\n' + table(rows) + '\n'


def import_robustness(run_json: pathlib.Path, path: pathlib.Path = ROBUSTNESS_JSON) -> None:
    """Take a ``make robustness`` run's rows as the committed source, stamped here and now."""
    commit = _git('rev-parse', '--short', 'HEAD') or 'unknown'
    if _git('status', '--porcelain', '--untracked-files=no'):
        commit += ' with local changes'
    machine = f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, ' \
        f'Python {platform.python_version()}'
    rows = json.loads(run_json.read_text(encoding='utf-8'))
    path.write_text(json.dumps({'commit': commit, 'machine': machine, 'note': '',
                                'rows': rows}, indent=1, ensure_ascii=False) + '\n',
                    encoding='utf-8')


def _machine_text(machine: dict) -> str:
    return (f'{machine.get("cpu_model", "?")}, {machine.get("cores", "?")} cores, '
            f'Python {machine.get("python", "?")}, rclpy {machine.get("rclpy", "?")}, '
            f'Fast DDS {machine.get("fast_dds", "?")} ({machine.get("rmw", "?")}); '
            f'load {machine.get("load_average_at_start", 0):.2f} at its start, '
            f'CPU steal {machine.get("cpu_steal_percent", 0):.1f} % over the run')


def speed_stamp(path: pathlib.Path = BENCH_JSON) -> str:
    """Return the stamp line of the speed table: the commit that holds ``bench.json``."""
    commit = _git('log', '-1', '--format=%h', '--', path.name) or 'unknown'
    return f'`make bench`: `bench.json` as committed in `{commit}`.'


def speed_block(path: pathlib.Path = BENCH_JSON, stamp: Optional[str] = None) -> str:
    """Return the speed table of ``bench.json``, with its commit and machine stated once."""
    from ismc_controller.bench.suite import table
    rows = [types.SimpleNamespace(**row) for row in json.loads(path.read_text(encoding='utf-8'))]
    machines = {json.dumps(row.machine, sort_keys=True) for row in rows}
    machine = ('; '.join(_machine_text(json.loads(m)) for m in sorted(machines)))
    met = [row for row in rows if row.met is False]
    summary = (f'{len(rows) - len(met)} of {len(rows)} rows meet their target or have none'
               + (f'; not met: {", ".join(sorted({row.figure for row in met}))}.' if met else '.'))
    return (f'{speed_stamp(path) if stamp is None else stamp} Machine: {machine}. {summary}\n\n'
            + table(rows) + '\n')


def api_modules() -> List[str]:
    """Return the dotted name of every module of the packages, in tree order."""
    names = []
    for package in API_PACKAGES:
        for path in sorted((ROOT / package).rglob('*.py')):
            parts = path.relative_to(ROOT).with_suffix('').parts
            if '__pycache__' in parts or parts[-1] == '__main__':
                continue
            if parts[-1] == '__init__':
                parts = parts[:-1]
            names.append('.'.join(parts))
    return names


#: The folders of the API reference, bottom layer first (``test/test_architecture.py``).
API_FOLDERS = ('ismc_controller', 'ismc_controller.core', 'sim_plant', 'ismc_controller.system',
               'ismc_controller.bag', 'ismc_controller.bag.check', 'ismc_controller.viewer',
               'ismc_controller.sweep', 'ismc_controller.shootout', 'ismc_controller.ros',
               'sim_plant.ros',
               'ismc_controller.launch', 'ismc_controller.faults', 'ismc_controller.bench',
               'ismc_controller.tools')
#: The folders whose modules' members (classes, functions, documented data) are listed; the
#: others — the nodes, the orchestration, the suites and the command lines, used through
#: their command lines and topics — show their module docstrings.  Every member of every
#: folder cost about 40 % more CPU (42 s against 30 s, serial, on a shared 2-core machine).
API_MEMBER_FOLDERS = ('ismc_controller.core', 'sim_plant', 'ismc_controller.system',
                      'ismc_controller.bag', 'ismc_controller.bag.check',
                      'ismc_controller.viewer', 'ismc_controller.sweep')


def _folder(module: str) -> str:
    """Return the folder (package) a module is documented under."""
    is_package = (ROOT / module.replace('.', '/') / '__init__.py').exists()
    return module if is_package else module.rpartition('.')[0]


def api_pages() -> Dict[str, str]:
    """Return the API reference's pages: ``docs/api/`` file name -> text."""
    by_folder: Dict[str, List[str]] = {}
    for name in api_modules():
        folder = _folder(name)
        if folder not in API_FOLDERS:
            raise ValueError(f'{name}: its folder {folder} is not in API_FOLDERS')
        by_folder.setdefault(folder, []).append(name)
    index = ['# API reference', '',
             'Every module of `ismc_controller` and `sim_plant`, from its docstrings, one page',
             'per folder, bottom layer first (see [Architecture](../architecture.md)). Made by',
             '`python -m ismc_controller.tools.docs --write`.', '',
             '```{toctree}', ':maxdepth: 1', '']
    index += [folder for folder in API_FOLDERS if folder in by_folder] + ['```', '']
    pages = {}
    for folder in API_FOLDERS:
        if folder not in by_folder:
            continue
        index.append(f'- [`{folder}`]({folder}.md): '
                     + ', '.join(f'`{name}`' for name in by_folder[folder]))
        lines = [f'# `{folder}`', '']
        for name in by_folder[folder]:
            options = [] if folder in API_MEMBER_FOLDERS else ['   :no-members:']
            lines += [f'## `{name}`', '', '```{eval-rst}', f'.. automodule:: {name}', *options,
                      '```', '']
        pages[f'{folder}.md'] = '\n'.join(lines).rstrip() + '\n'
    pages['index.md'] = '\n'.join(index) + '\n'
    return pages


#: Every generated block: its page, its name, and what it holds.
BLOCKS: Dict[str, Tuple[pathlib.Path, Callable[[], str]]] = {
    'parameters': (DOCS / 'parameters.md', parameter_tables),
    'robustness': (DOCS / 'robustness.md', robustness_block),
    'speed': (DOCS / 'speed.md', speed_block),
}


def block(text: str, name: str) -> str:
    """Return what ``text`` holds between the markers of block ``name``."""
    begin, end = markers(name)
    return text[text.index(begin) + len(begin):text.index(end)]


def replace_between_markers(text: str, generated: str, name: str = 'parameters') -> str:
    """Return ``text`` with the marked block ``name`` replaced by ``generated``."""
    begin, end = markers(name)
    start, stop = text.index(begin) + len(begin), text.index(end)
    return text[:start] + '\n' + generated + text[stop:]


def write_all() -> List[pathlib.Path]:
    """Rewrite every generated block in its page; return the pages."""
    for name, (path, generate) in BLOCKS.items():
        path.write_text(replace_between_markers(path.read_text(encoding='utf-8'), generate(),
                                                name), encoding='utf-8')
    api = DOCS / 'api'
    api.mkdir(exist_ok=True)
    pages = api_pages()
    for stale in {path.name for path in api.glob('*.md')} - set(pages):
        (api / stale).unlink()
    for name, text in pages.items():
        (api / name).write_text(text, encoding='utf-8')
    return [path for path, _ in BLOCKS.values()] + [api / name for name in sorted(pages)]


_ATTRIBUTE = re.compile(r'\s(id|href|src)="([^"]*)"')


def _links_and_ids(page: str) -> Tuple[List[str], set]:
    """Return the relative links (``href``, ``src``) and the ids of one HTML page."""
    links, ids = [], set()
    for key, value in _ATTRIBUTE.findall(page):
        if key == 'id':
            ids.add(html.unescape(value))
        elif value and not urlsplit(value).scheme and not value.startswith('//'):
            links.append(html.unescape(value))
    return links, ids


def broken_links(html_dir: pathlib.Path) -> List[str]:
    """Return every relative link of the built HTML that names no file, or no id in it."""
    pages = {path.resolve(): _links_and_ids(path.read_text(encoding='utf-8'))
             for path in html_dir.rglob('*.html')}
    broken = []
    for path, (links, _) in sorted(pages.items()):
        for link in links:
            parts = urlsplit(link)
            target = (path.parent / unquote(parts.path)).resolve() if parts.path else path
            if not target.is_file():
                broken.append(f'{path.relative_to(html_dir.resolve())}: {link} (no file)')
            elif parts.fragment and target in pages \
                    and unquote(parts.fragment) not in pages[target][1]:
                broken.append(f'{path.relative_to(html_dir.resolve())}: {link} (no such id)')
    return broken


def main(argv: Optional[List[str]] = None) -> int:
    """Print the parameter tables, or rewrite the generated blocks (``--write``)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) == 2 and args[0] == '--robustness':
        import_robustness(pathlib.Path(args[1]))
        args = ['--write']
    if len(args) == 2 and args[0] == '--check-links':
        broken = broken_links(pathlib.Path(args[1]))
        for line in broken:
            print(f'broken link: {line}')
        return 1 if broken else 0
    if args == ['--write']:
        for path in write_all():
            print(f'wrote {path.relative_to(ROOT)}')
        return 0
    if len(args) == 2 and args[0] == '--write':
        path = pathlib.Path(args[1])
        path.write_text(replace_between_markers(path.read_text(encoding='utf-8'),
                                                parameter_tables()), encoding='utf-8')
        return 0
    if args:
        sys.stderr.write('usage: python -m ismc_controller.tools.docs '
                         '[--write [FILE] | --robustness RUN_JSON | --check-links HTML]\n')
        return 2
    sys.stdout.write(parameter_tables())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
