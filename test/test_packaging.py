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
Packaging tests: package.xml, setup.py and setup.cfg agree, and colcon can build the package.

The colcon test builds a copy of the package in a temporary workspace with the colcon of the
running interpreter's environment (``.venv`` under ``make test``) and checks the install
layout that ``ros2 run`` and ``ament_index_python`` rely on.
"""

import ast
import configparser
import importlib.util
import os
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_NAME = 'ismc_controller'

# The console scripts the README, the launch code and the tests rely on: script -> entry point.
EXPECTED_CONSOLE_SCRIPTS = {
    'ismc_demo': 'ismc_controller.tools.demo:main',
    'reference_publisher': 'ismc_controller.ros.reference_node:main',
    'ismc_controller': 'ismc_controller.ros.controller_node:main',
    'sim_plant': 'sim_plant.ros.plant_node:main',
    'ismc_run': 'ismc_controller.tools.run:cli',
    'ismc_record': 'ismc_controller.ros.recorder_node:main',
    'ismc_play': 'ismc_controller.ros.player:main',
    'ismc_check': 'ismc_controller.bag.check.cli:main',
    'ismc_sweep': 'ismc_controller.tools.sweep:main',
    'ismc_foxglove': 'ismc_controller.ros.foxglove_bridge:main',
    'fault_relay': 'ismc_controller.ros.fault_relay:main',
    'link_relay': 'ismc_controller.ros.link_relay:main',
}

# What the package copied into the colcon workspace consists of (what setup.py packages).
PACKAGE_PATHS = ('package.xml', 'setup.py', 'setup.cfg', 'LICENSE', 'resource', 'config',
                 'ismc_controller', 'sim_plant')


def setup_keywords() -> dict:
    """
    Read the literal keyword arguments of the ``setup()`` call in setup.py, without running it.

    Module-level ``name = <literal>`` assignments are resolved, so ``name=package_name`` works.

    :return: keyword name -> value, for every keyword whose value is a literal expression.
    """
    tree = ast.parse((REPO_ROOT / 'setup.py').read_text(encoding='utf-8'))
    constants = {}
    for statement in tree.body:
        if isinstance(statement, ast.Assign) and isinstance(statement.value, ast.Constant):
            for target in statement.targets:
                if isinstance(target, ast.Name):
                    constants[target.id] = statement.value.value
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == 'setup'):
            keywords = {}
            for keyword in node.keywords:
                if isinstance(keyword.value, ast.Name) and keyword.value.id in constants:
                    keywords[keyword.arg] = constants[keyword.value.id]
                    continue
                try:
                    keywords[keyword.arg] = ast.literal_eval(keyword.value)
                except ValueError:
                    pass  # not a literal (e.g. find_packages(...), data_files with glob)
            return keywords
    raise AssertionError('setup.py has no setup() call')


def console_scripts() -> dict:
    """
    Parse the console_scripts entry points declared in setup.py.

    :return: script name -> ``module:function``.
    """
    entries = setup_keywords()['entry_points']['console_scripts']
    scripts = {}
    for entry in entries:
        name, target = (part.strip() for part in entry.split('=', 1))
        scripts[name] = target
    return scripts


def test_package_xml_is_format_3_with_the_setup_py_name_and_version():
    root = ElementTree.parse(REPO_ROOT / 'package.xml').getroot()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    keywords = setup_keywords()
    assert root.findtext('name') == keywords['name'] == PACKAGE_NAME
    assert root.findtext('version') == keywords['version'] == '0.1.0'
    assert root.findtext('license') == keywords['license'] == 'Apache-2.0'
    assert root.findtext('export/build_type') == 'ament_python'


def test_package_xml_declares_the_runtime_and_test_dependencies():
    root = ElementTree.parse(REPO_ROOT / 'package.xml').getroot()
    exec_depends = {element.text for element in root.iter('exec_depend')}
    test_depends = {element.text for element in root.iter('test_depend')}
    assert {'rclpy', 'nav_msgs', 'geometry_msgs', 'std_msgs', 'rosgraph_msgs',
            'diagnostic_msgs', 'builtin_interfaces', 'rcl_interfaces',
            'python3-numpy', 'python3-yaml'} <= exec_depends
    assert {'python3-pytest', 'ament_flake8', 'ament_pep257'} <= test_depends


def test_package_xml_is_valid_for_catkin_pkg():
    catkin_pkg_package = pytest.importorskip('catkin_pkg.package')
    package = catkin_pkg_package.parse_package(str(REPO_ROOT / 'package.xml'))
    package.validate()  # raises InvalidPackage with the reason
    assert package.name == PACKAGE_NAME
    assert package.package_format == 3


def test_setup_cfg_puts_scripts_in_lib_package_with_underscore_keys():
    parser = configparser.RawConfigParser()
    parser.read(REPO_ROOT / 'setup.cfg', encoding='utf-8')
    assert parser.get('develop', 'script_dir') == '$base/lib/ismc_controller'
    assert parser.get('install', 'install_scripts') == '$base/lib/ismc_controller'
    # setuptools deprecates the dashed spellings (script-dir, install-scripts).
    for section in ('develop', 'install'):
        assert not [key for key in parser.options(section) if '-' in key], section


def test_setup_py_declares_the_expected_console_scripts():
    assert console_scripts() == EXPECTED_CONSOLE_SCRIPTS


@pytest.mark.parametrize('script', sorted(EXPECTED_CONSOLE_SCRIPTS))
def test_console_script_target_module_defines_main(script):
    module, function = EXPECTED_CONSOLE_SCRIPTS[script].split(':')
    path = REPO_ROOT.joinpath(*module.split('.')).with_suffix('.py')
    assert path.is_file(), f'{script}: {path.relative_to(REPO_ROOT)} does not exist'
    tree = ast.parse(path.read_text(encoding='utf-8'))
    defined = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    defined |= {alias.asname or alias.name for node in tree.body
                if isinstance(node, ast.ImportFrom) for alias in node.names}
    assert function in defined, f'{script}: {module} has no top-level def {function}()'


def test_resource_marker_exists_and_is_empty():
    marker = REPO_ROOT / 'resource' / PACKAGE_NAME
    assert marker.is_file()
    assert marker.stat().st_size == 0


def test_installed_share_directory_is_found_through_the_ament_index():
    if not os.environ.get('AMENT_PREFIX_PATH'):
        pytest.skip('AMENT_PREFIX_PATH is not set (make test sets it to .venv)')
    ament_index_python = pytest.importorskip('ament_index_python.packages')
    try:
        share = Path(ament_index_python.get_package_share_directory(PACKAGE_NAME))
    except ament_index_python.PackageNotFoundError:
        pytest.fail(f'{PACKAGE_NAME} is not installed under AMENT_PREFIX_PATH='
                    f'{os.environ["AMENT_PREFIX_PATH"]} (run make venv)')
    installed = ElementTree.parse(share / 'package.xml').getroot()
    assert installed.findtext('version') == setup_keywords()['version']
    for source in sorted((REPO_ROOT / 'config').glob('*.yaml')):
        assert (share / 'config' / source.name).is_file(), f'{source.name} is not installed'


def test_colcon_build_installs_scripts_share_and_ament_marker(tmp_path):
    if importlib.util.find_spec('colcon_core') is None:
        pytest.skip('colcon is not importable in this environment (pip install '
                    'colcon-common-extensions, or use make test)')
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.is_file():
        pytest.skip(f'no colcon executable next to {sys.executable}')
    source = tmp_path / 'src' / PACKAGE_NAME
    source.mkdir(parents=True)
    for name in PACKAGE_PATHS:
        path = REPO_ROOT / name
        if path.is_dir():
            shutil.copytree(path, source / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))
        elif path.is_file():
            shutil.copy2(path, source / name)
    environment = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    environment.pop('COLCON_DEFAULTS_FILE', None)
    result = subprocess.run(
        [str(colcon), 'build', '--base-paths', str(tmp_path / 'src'),
         '--event-handlers', 'console_cohesion+', 'desktop_notification-', 'status-',
         'terminal_title-'],
        cwd=tmp_path, env=environment, stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=240)
    assert result.returncode == 0, f'colcon build failed:\n{result.stdout}'

    prefix = tmp_path / 'install' / PACKAGE_NAME
    for script in EXPECTED_CONSOLE_SCRIPTS:
        path = prefix / 'lib' / PACKAGE_NAME / script
        assert path.is_file(), f'{path.relative_to(tmp_path)} missing:\n{result.stdout}'
        assert os.access(path, os.X_OK), f'{path.relative_to(tmp_path)} is not executable'
    assert (prefix / 'share' / PACKAGE_NAME / 'package.xml').is_file()
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / PACKAGE_NAME).is_file()
