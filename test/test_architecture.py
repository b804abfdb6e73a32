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
Architecture test: the folders are layers, imports run downhill, and the ROS-free part stays so.

The layers, bottom up (docs/architecture.md says what each holds):

====  ==========================  ===============================================
rank  folder                      may import (besides the ranks below it)
====  ==========================  ===============================================
0     ``ismc_controller/core``    standard library, numpy
1     ``sim_plant``               (the plant's model, disturbances, stepping, options)
2     ``ismc_controller/system``  PyYAML (scenarios, registry, simulation, contract)
3     ``ismc_controller/bag``     mcap, matplotlib (plots only) - still no ROS
3     ``ismc_controller/viewer``  standard library (the live viewer's ROS-free parts)
4     ``ismc_controller/sweep``   Dask, pyarrow: sweeps on the batched core, no ROS
4     ``ismc_controller/shootout``  pyarrow: the laws' shoot-out (issue 27), no ROS
5     ``ismc_controller/ros``     rclpy and messages: the ROS adapters
6     ``sim_plant/ros``           the plant's node
7     ``ismc_controller/launch``  the run orchestration library (processes, fleets)
8     ``ismc_controller/faults``  the fault suite (rows, producers, the suite)
8     ``ismc_controller/bench``   the benchmarks and their replicas
9     ``ismc_controller/tools``   the command lines only (run, demo, bench, sweep, ...)
====  ==========================  ===============================================

A module may import modules of its own folder and of lower ranks only, so the folder graph is
acyclic; and the module graph is acyclic too, within a folder as across (an import inside a
function counts: it is the same dependency, only later).  No module imports a ``_private``
name of another (STYLE.md, rule 16): what a neighbour needs has a public name.  Everything
below rank 5 must run and be tested without ROS (STYLE.md, rule 1).  The check reads the
source with :mod:`ast`; nothing is imported.
"""

import ast
from pathlib import Path
from pathlib import PurePosixPath

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
CORE_PACKAGES = ('ismc_controller', 'sim_plant')

# The folders, bottom up: a module belongs to the deepest folder listed that holds it.
LAYERS = {
    'ismc_controller': 0,           # only __init__ (the version)
    'ismc_controller/core': 0,
    'sim_plant': 1,
    'ismc_controller/system': 2,
    'ismc_controller/bag': 3,
    'ismc_controller/bag/check': 3,
    'ismc_controller/viewer': 3,    # the live viewer's ROS-free parts (throttle, front)
    'ismc_controller/sweep': 4,     # ROS-free: the sweep engine runs on the batched core
    'ismc_controller/shootout': 4,  # ROS-free: the laws' shoot-out; Dask comes from the tool
    'ismc_controller/ros': 5,
    'sim_plant/ros': 6,
    'ismc_controller/launch': 7,
    'ismc_controller/faults': 8,
    'ismc_controller/bench': 8,
    'ismc_controller/tools': 9,
}
ROS_RANK = 5  # the first rank allowed to import ROS

# The ROS adapters: the only modules allowed to import rclpy and message packages: every
# module in a folder of rank ROS_RANK or above. Patterns are matched against the
# repository-relative path with PurePosixPath.match (segment by segment from the right, so
# '*' never crosses a '/'). A module goes there only if it converts messages, owns a Node or
# talks to the ROS graph; the logic it calls belongs below.
ADAPTER_MODULES = (
    'ismc_controller/ros/*.py',
    'sim_plant/ros/*.py',
    'ismc_controller/launch/*.py',
    'ismc_controller/faults/*.py',
    'ismc_controller/bench/*.py',
    'ismc_controller/tools/*.py',
)

# Top-level modules that are ROS: the client library, the IDL runtime, and messages.
FORBIDDEN_EXACT = frozenset({
    'rclpy', 'nav_msgs', 'geometry_msgs', 'std_msgs', 'rosgraph_msgs', 'diagnostic_msgs',
    'builtin_interfaces', 'rcl_interfaces', 'sensor_msgs',
})
FORBIDDEN_PREFIXES = ('rosidl_',)
# Any other interface package follows the ROS naming convention.
FORBIDDEN_SUFFIXES = ('_msgs', '_srvs', '_interfaces')

# The one core module that may import matplotlib at module level: it is imported only to plot.
PLOTTING_MODULES = frozenset({'ismc_controller/bag/plots.py'})


def is_adapter(relative_path: str) -> bool:
    """
    Tell whether a module is one of the ROS adapters.

    :param relative_path: path of the module relative to the repository root, with '/'.
    :return: True if it matches one of :data:`ADAPTER_MODULES`.
    """
    path = PurePosixPath(relative_path)
    return any(path.match(pattern) for pattern in ADAPTER_MODULES)


def is_forbidden(module: str) -> bool:
    """
    Tell whether importing a module would pull ROS into the core.

    :param module: a dotted module name as written in the import.
    :return: True for rclpy, rosidl_* and message/service/interface packages.
    """
    top = module.split('.')[0]
    return (top in FORBIDDEN_EXACT or top.startswith(FORBIDDEN_PREFIXES)
            or top.endswith(FORBIDDEN_SUFFIXES))


def _imported_modules(node: ast.AST) -> list:
    """
    List the absolute modules one AST node imports.

    Covers ``import x``, ``from x import y`` and calls ``__import__('x')`` /
    ``importlib.import_module('x')`` with a literal name. Relative imports stay inside the
    package and are not reported.

    :param node: any AST node.
    :return: the dotted module names, possibly empty.
    """
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if isinstance(node, ast.ImportFrom):
        return [node.module] if node.level == 0 and node.module else []
    if (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)):
        function = node.func
        name = (function.id if isinstance(function, ast.Name)
                else function.attr if isinstance(function, ast.Attribute) else '')
        if name in ('__import__', 'import_module'):
            return [node.args[0].value]
    return []


def _module_level_nodes(tree: ast.Module):
    """
    Yield the nodes that run when the module is imported.

    That is everything outside function and lambda bodies (class bodies do run at import).

    :param tree: a parsed module.
    :return: a generator of AST nodes.
    """
    pending = list(ast.iter_child_nodes(tree))
    while pending:
        node = pending.pop()
        yield node
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            pending.extend(ast.iter_child_nodes(node))


def find_violations(source: str, relative_path: str) -> list:
    """
    Check one core module's source for imports the core must not have.

    :param source: the module's source code.
    :param relative_path: its repository-relative path with '/', used in the messages and
        for the matplotlib exemption of :data:`PLOTTING_MODULES`.
    :return: one message per offending import, ``path:line: reason``; empty if clean.
    """
    tree = ast.parse(source, filename=relative_path)
    violations = []
    for node in ast.walk(tree):
        for module in _imported_modules(node):
            if is_forbidden(module):
                violations.append(
                    f'{relative_path}:{node.lineno}: imports {module} (ROS) in the core')
    if relative_path not in PLOTTING_MODULES:
        for node in _module_level_nodes(tree):
            for module in _imported_modules(node):
                if module.split('.')[0] == 'matplotlib':
                    violations.append(
                        f'{relative_path}:{node.lineno}: imports {module} at module level; '
                        'import it inside the plotting function or use '
                        'ismc_controller/bag/plots.py')
    return sorted(violations)


def core_modules() -> list:
    """
    List the core modules of the source tree.

    :return: repository-relative paths with '/', sorted.
    """
    paths = []
    for package in CORE_PACKAGES:
        for path in (REPO_ROOT / package).rglob('*.py'):
            relative_path = path.relative_to(REPO_ROOT).as_posix()
            if '__pycache__' not in path.parts and not is_adapter(relative_path):
                paths.append(relative_path)
    return sorted(paths)


# --- the checker itself, on synthetic sources: it must be able to fail ------------------------

@pytest.mark.parametrize('source', [
    'import rclpy\n',
    'import rclpy.node\n',
    'from rclpy.node import Node\n',
    'def make():\n    from geometry_msgs.msg import Twist\n    return Twist()\n',
    'class Adapter:\n    def f(self):\n        import nav_msgs.msg\n',
    'try:\n    import std_msgs\nexcept ImportError:\n    pass\n',
    'import numpy as np, rosidl_runtime_py\n',
    'from visualization_msgs.msg import Marker\n',
    'import importlib\nimportlib.import_module("rclpy")\n',
    '__import__("sensor_msgs.msg")\n',
])
def test_checker_reports_a_ros_import_anywhere_in_a_core_module(source):
    assert find_violations(source, 'ismc_controller/example.py')


@pytest.mark.parametrize('source', [
    'import matplotlib.pyplot as plt\n',
    'from matplotlib import pyplot\n',
    'class Figure:\n    import matplotlib\n',
    'if True:\n    import matplotlib\n',
])
def test_checker_reports_matplotlib_at_module_level(source):
    assert find_violations(source, 'ismc_controller/bag/report.py')


@pytest.mark.parametrize('source', [
    'import numpy as np\nimport math\nfrom dataclasses import dataclass\n',
    'from . import geometry\nfrom .parameters import spec\n',
    'from ismc_controller.core.geometry import wrap_angle\n',
    'import yaml\nimport mcap\nfrom rosbags.typesys import Stores\n',
    'def plot():\n    import matplotlib.pyplot as plt\n    return plt\n',
    'rclpy_is_mentioned_in_a_name = "import rclpy"\n',
])
def test_checker_accepts_ros_free_code(source):
    assert find_violations(source, 'ismc_controller/example.py') == []


def test_checker_allows_matplotlib_at_module_level_only_in_the_plotting_module():
    source = 'import matplotlib\nmatplotlib.use("Agg")\nimport matplotlib.pyplot as plt\n'
    assert find_violations(source, 'ismc_controller/bag/plots.py') == []
    assert find_violations('import rclpy\n', 'ismc_controller/bag/plots.py')


@pytest.mark.parametrize('relative_path, adapter', [
    ('ismc_controller/ros/controller_node.py', True),
    ('ismc_controller/ros/recorder_node.py', True),
    ('sim_plant/ros/plant_node.py', True),
    ('ismc_controller/tools/run.py', True),
    ('ismc_controller/ros/player.py', True),
    ('ismc_controller/ros/conversions.py', True),
    ('sim_plant/ros/messages.py', True),
    ('ismc_controller/tools/bench.py', True),
    ('ismc_controller/launch/runner.py', True),
    ('ismc_controller/faults/process_faults.py', True),
    ('ismc_controller/bench/graph.py', True),
    ('ismc_controller/sweep/engine.py', False),
    ('ismc_controller/core/control_law.py', False),
    ('ismc_controller/bag/check/rules.py', False),
    ('ismc_controller/bag/ros_schema.py', False),  # a name is no layer: the folder is
    ('ismc_controller/core/node_params.py', False),
    ('ismc_controller/system/contract.py', False),
    ('sim_plant/model.py', False),
    ('sim_plant/run.py', False),
    ('sim_plant/ros/sub/deeper.py', False),  # a star does not cross a slash
])
def test_adapter_modules_are_exactly_the_listed_ones(relative_path, adapter):
    assert is_adapter(relative_path) is adapter


# --- the real source tree --------------------------------------------------------------------

def test_the_core_is_not_empty():
    # Guards against a vacuous pass (wrong root, everything classified as an adapter).
    packages_with_core_modules = {path.split('/')[0] for path in core_modules()}
    assert packages_with_core_modules == set(CORE_PACKAGES)


@pytest.mark.parametrize('relative_path', core_modules())
def test_core_module_imports_no_ros_and_no_module_level_matplotlib(relative_path):
    source = (REPO_ROOT / relative_path).read_text(encoding='utf-8')
    violations = find_violations(source, relative_path)
    assert not violations, '\n'.join(violations)


# --- layers: imports run downhill, the folder graph is acyclic ---------------------------------

def folder_of(relative_path: str) -> str:
    """
    Return the layer folder a module belongs to (the deepest listed folder holding it).

    :param relative_path: repository-relative path with '/'.
    :raises KeyError: when no listed folder holds it (a new folder must be given a rank).
    """
    parts = relative_path.split('/')[:-1]
    while parts:
        folder = '/'.join(parts)
        if folder in LAYERS:
            return folder
        parts.pop()
    raise KeyError(f'{relative_path}: its folder has no rank in LAYERS')


def module_folder(module: str):
    """
    Return the layer folder of a dotted module of this package, or None for others.

    ``ismc_controller.core.geometry`` → ``ismc_controller/core``; a package import
    (``ismc_controller.system``) is its own folder.
    """
    parts = module.split('.')
    if parts[0] not in CORE_PACKAGES:
        return None
    for length in range(len(parts), 0, -1):
        folder = '/'.join(parts[:length])
        if folder in LAYERS:
            return folder
    return None


def layer_violations(source: str, relative_path: str) -> list:
    """
    Check one module's imports against the layers.

    :param source: the module's source.
    :param relative_path: its repository-relative path.
    :return: one ``path:line: reason`` per import that runs uphill or sideways.
    """
    own = folder_of(relative_path)
    tree = ast.parse(source, filename=relative_path)
    violations = []
    for node in ast.walk(tree):
        for module in _imported_modules(node):
            target = module_folder(module)
            if target is None or target == own:
                continue
            uphill = LAYERS[target] > LAYERS[own]
            sideways = LAYERS[target] == LAYERS[own] and not own.startswith(target + '/')
            if uphill or sideways:
                violations.append(f'{relative_path}:{node.lineno}: {own} (rank '
                                  f'{LAYERS[own]}) imports {module} from {target} (rank '
                                  f'{LAYERS[target]})')
    return violations


def all_modules() -> list:
    """Every module of the two packages, repository-relative, sorted."""
    return sorted(path.relative_to(REPO_ROOT).as_posix() for package in CORE_PACKAGES
                  for path in (REPO_ROOT / package).rglob('*.py')
                  if '__pycache__' not in path.parts)


def test_every_module_is_in_a_ranked_folder_and_the_adapters_are_its_ros_ranks():
    for relative_path in all_modules():
        assert is_adapter(relative_path) is (LAYERS[folder_of(relative_path)] >= ROS_RANK), \
            relative_path


@pytest.mark.parametrize('relative_path', all_modules())
def test_imports_run_downhill(relative_path):
    source = (REPO_ROOT / relative_path).read_text(encoding='utf-8')
    violations = layer_violations(source, relative_path)
    assert not violations, '\n'.join(violations)


def test_the_folder_graph_is_acyclic():
    edges = {folder: set() for folder in LAYERS}
    for relative_path in all_modules():
        own = folder_of(relative_path)
        tree = ast.parse((REPO_ROOT / relative_path).read_text(encoding='utf-8'))
        for node in ast.walk(tree):
            for module in _imported_modules(node):
                target = module_folder(module)
                if target is not None and target != own:
                    edges[own].add(target)
    done, active = set(), []

    def visit(folder):
        assert folder not in active, 'import cycle: ' + ' -> '.join(active + [folder])
        if folder in done:
            return
        active.append(folder)
        for target in sorted(edges[folder]):
            visit(target)
        active.pop()
        done.add(folder)
    for folder in LAYERS:
        visit(folder)


@pytest.mark.parametrize('source, path', [
    ('from ismc_controller.ros.qos import topic_qos\n', 'ismc_controller/system/contract.py'),
    ('from ismc_controller.system import contract\n', 'ismc_controller/core/geometry.py'),
    ('import sim_plant.ros.plant_node\n', 'ismc_controller/ros/player.py'),
    ('def f():\n    from ismc_controller.tools.run import main\n', 'ismc_controller/bag/x.py'),
    ('from ismc_controller.bag.check import rules\n', 'ismc_controller/bag/writer.py'),
])
def test_layer_checker_reports_uphill_and_sideways_imports(source, path):
    assert layer_violations(source, path)


@pytest.mark.parametrize('source, path', [
    ('from ismc_controller.core.geometry import wrap_angle\n', 'sim_plant/model.py'),
    ('from ismc_controller.bag.reader import open_bag\n', 'ismc_controller/bag/check/x.py'),
    ('from ismc_controller.system import contract\n', 'sim_plant/ros/plant_node.py'),
    ('import numpy\nfrom . import sibling\n', 'ismc_controller/core/x.py'),
])
def test_layer_checker_accepts_downhill_imports(source, path):
    assert layer_violations(source, path) == []


# --- the module graph: no cycle at all, no private name across modules ------------------------

def module_name(relative_path: str) -> str:
    """Return the dotted module of a repository-relative path (a package is its ``__init__``)."""
    parts = list(PurePosixPath(relative_path).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _imported_names(node: ast.AST, importer: str, is_package: bool) -> list:
    """
    List what one import statement takes: (dotted module, imported name or None).

    Relative imports are resolved against ``importer``; ``from package import module`` gives
    the module itself as its own entry, so the caller can tell a submodule from a name.
    """
    if isinstance(node, ast.Import):
        return [(alias.name, None) for alias in node.names]
    if isinstance(node, ast.ImportFrom):
        if node.level:
            base = importer.split('.')
            base = base if is_package else base[:-1]
            base = base[:len(base) - (node.level - 1)]
            module = '.'.join(base + ([node.module] if node.module else []))
        else:
            module = node.module or ''
        return [(module, alias.name) for alias in node.names]
    return [(module, None) for module in _imported_modules(node)]


def module_graph(sources: dict) -> tuple:
    """
    Build the import graph of a set of modules: every import, at module level or in a function.

    :param sources: dotted module name → (source, is_package).
    :return: (edges: module → set of modules it imports, private: list of
        ``importer:line: imports _name from module`` for each ``_private`` name imported from,
        or read as an attribute of, another module of the set).
    """
    def resolve(dotted):
        parts = dotted.split('.')
        for length in range(len(parts), 0, -1):
            if '.'.join(parts[:length]) in sources:
                return '.'.join(parts[:length])
        return None

    edges = {module: set() for module in sources}
    private = []
    for module, (source, is_package) in sources.items():
        tree = ast.parse(source)
        aliases = {}
        for node in ast.walk(tree):
            for target, name in _imported_names(node, module, is_package):
                full = f'{target}.{name}' if name else target
                found = resolve(full) if full in sources else resolve(target)
                if found is None or found == module:
                    continue
                edges[module].add(found)
                alias = next((a.asname or a.name for a in getattr(node, 'names', [])
                              if a.name == (name or target)), None)
                if full in sources and alias:
                    aliases[alias.split('.')[0]] = full
                if name and name.startswith('_') and not name.startswith('__') \
                        and full not in sources:
                    private.append(f'{module}:{node.lineno}: imports {name} from {target}')
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith('_')
                    and not node.attr.startswith('__')):
                private.append(f'{module}:{node.lineno}: reads {node.attr} of '
                               f'{aliases[node.value.id]}')
    return edges, private


def find_cycle(edges: dict):
    """Return one import cycle as a list of modules (first = last), or None."""
    done, active = set(), []

    def visit(module):
        if module in active:
            return active[active.index(module):] + [module]
        if module in done:
            return None
        active.append(module)
        for target in sorted(edges[module]):
            cycle = visit(target)
            if cycle:
                return cycle
        active.pop()
        done.add(module)
        return None
    for module in sorted(edges):
        cycle = visit(module)
        if cycle:
            return cycle
    return None


def repository_sources() -> dict:
    """Every module of the two packages and of the tests: dotted name → (source, is_package)."""
    paths = all_modules() + sorted(path.relative_to(REPO_ROOT).as_posix()
                                   for path in (REPO_ROOT / 'test').glob('*.py'))
    return {module_name(path): ((REPO_ROOT / path).read_text(encoding='utf-8'),
                                path.endswith('__init__.py')) for path in paths}


PLANTED_CYCLE = {
    'pkg': ('', True),
    'pkg.rows': ('import json\n', False),
    'pkg.launch': ('from pkg.rows import table\n', False),
    # The cycle that issue 24 found: launch → suite (lazily) → launch.
    'pkg.suite': ('from pkg import launch\n', False),
}


def test_cycle_finder_reports_a_planted_cycle_through_a_lazy_import():
    planted = dict(PLANTED_CYCLE)
    planted['pkg.launch'] = ('from pkg.rows import table\n\n\ndef run():\n'
                             '    from pkg.suite import with_relay\n', False)
    edges, _ = module_graph(planted)
    assert find_cycle(edges) in (['pkg.launch', 'pkg.suite', 'pkg.launch'],
                                 ['pkg.suite', 'pkg.launch', 'pkg.suite'])
    assert find_cycle(module_graph(PLANTED_CYCLE)[0]) is None


@pytest.mark.parametrize('source', [
    'from pkg.launch import _Launcher\n',
    'def f():\n    from pkg.launch import _private_context\n',
    'from pkg import launch\nlaunch._run_sequence()\n',
    'import pkg.launch as launch\nx = launch._monitor\n',
])
def test_private_checker_reports_a_private_name_taken_from_another_module(source):
    sources = {'pkg': ('', True), 'pkg.launch': ('', False), 'pkg.fleet': (source, False)}
    assert module_graph(sources)[1]


def test_private_checker_accepts_public_names_dunders_and_own_privates():
    source = ('from pkg.launch import Launcher\nfrom pkg import launch\n'
              'launch.run_sequence()\nlaunch.__name__\n_mine = 1\n_mine\n')
    sources = {'pkg': ('', True), 'pkg.launch': ('', False), 'pkg.fleet': (source, False)}
    assert module_graph(sources)[1] == []


def test_the_module_graph_has_no_import_cycle():
    edges, _ = module_graph(repository_sources())
    cycle = find_cycle(edges)
    assert cycle is None, 'import cycle: ' + ' -> '.join(cycle)


def test_no_module_imports_a_private_name_of_another():
    _, private = module_graph(repository_sources())
    assert private == [], '\n'.join(private)


def test_the_architecture_page_names_every_module_that_exists():
    page = (REPO_ROOT / 'docs' / 'architecture.md').read_text(encoding='utf-8')
    missing = [path for path in all_modules()
               if not path.endswith('__init__.py') and not path.endswith('__main__.py')
               and f'`{PurePosixPath(path).stem}`' not in page]
    assert missing == [], 'docs/architecture.md does not name: ' + ', '.join(missing)
