"""
Architecture test: the ROS-free core imports no ROS, and no matplotlib at import time.

The core (control law, references, plant, disturbances, simulation, bag analysis) must run and
be tested with numpy and the standard library alone (STYLE.md, rule 1). Every ``.py`` file
under ``ismc_controller/`` and ``sim_plant/`` is core, except the ROS adapters matched by
:data:`ADAPTER_MODULES`. The check reads the source with :mod:`ast`; nothing is imported.
"""

import ast
from pathlib import Path
from pathlib import PurePosixPath

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
CORE_PACKAGES = ('ismc_controller', 'sim_plant')

# The ROS adapters: the only modules allowed to import rclpy and message packages. Patterns
# are matched against the repository-relative path with PurePosixPath.match (segment by
# segment from the right, so '*' never crosses a '/'). Add a module here only if it converts
# messages, owns a Node or talks to the ROS graph; the logic it calls belongs in the core.
ADAPTER_MODULES = (
    '*_node.py',                     # the Nodes, in any package or subpackage
    'ismc_controller/run.py',        # starts the nodes as processes / in one executor
    'ismc_controller/bag/player.py',  # publishes recorded messages on the ROS graph
    'ismc_controller/ros_*.py',      # message conversion, QoS and parameter helpers
    'sim_plant/ros_*.py',
    'ismc_controller/bench.py',      # benchmarks the nodes as well as the core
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
    'from ismc_controller.geometry import wrap_angle\n',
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
    ('ismc_controller/controller_node.py', True),
    ('ismc_controller/bag/recorder_node.py', True),
    ('sim_plant/plant_node.py', True),
    ('ismc_controller/run.py', True),
    ('ismc_controller/bag/player.py', True),
    ('ismc_controller/ros_conversions.py', True),
    ('sim_plant/ros_messages.py', True),
    ('ismc_controller/bench.py', True),
    ('ismc_controller/control_law.py', False),
    ('ismc_controller/bag/check.py', False),
    ('ismc_controller/bag/ros_schema.py', False),  # ros_* is an adapter only where listed
    ('ismc_controller/node_params.py', False),
    ('sim_plant/model.py', False),
    ('sim_plant/run.py', False),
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
