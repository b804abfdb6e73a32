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
Fleets: several robots on one DDS graph, each a complete run in its own namespace.

A fleet is a list of :class:`Robot` — a namespace and the scenario that robot runs.  It comes
from ``ismc_run SCENARIO --robots N`` (:func:`fleet_of`: N copies of one scenario, in
``/robot_0`` … or the names given) or from a **fleet file** (:func:`load_fleet`), which lists
per robot its scenario and overrides, so a fleet run is also a small Monte Carlo over DDS::

    # three robots of case (c), one another case, one started elsewhere with another seed
    scenario: paper_c              # every robot's scenario unless it names its own
    overrides:                     # applied to every robot (optional)
      plant: {duration: 5.0}
    robots:
      - name: robot_0
      - name: robot_1
        scenario: paper_b          # a preset or a parameters file (relative to this file)
      - name: robot_2
        overrides:                 # any table of the scenario: controller, plant,
          plant: {initial_x: 1.5, initial_theta: 0.0}   # disturbance, trajectory, ...
          disturbance: {seed: 7}
          controller: {kx: 8.0}

A robot whose scenario was changed by overrides is named ``<scenario>+<robot>`` (e.g.
``paper_c+robot_2``): it is no longer the case its spec was written for, so ``ismc_check``
holds it to the invariants only (a shared ``overrides`` renames every robot alike).

Time, by construction: each robot's plant owns its own clock topic ``<namespace>/clock``, and
every node of the robot (rclpy's time source included) is remapped onto it
(:func:`ismc_controller.system.contract.clock_remap`).  The robots share no state, so each
robot's lock-step run is exactly its solo run, whatever the number of robots; one fleet clock
stepping all robots together would couple them (the slowest robot would pace all, a lost
command stall all) and change nothing in any robot's result.

ROS-free (PyYAML for the file form).
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any, List, Mapping, Optional, Sequence

from ismc_controller.core.parameters import ParameterError
from ismc_controller.system.contract import qualify_namespace
from ismc_controller.system.scenarios import load_scenario, Scenario

#: The largest fleet ``ismc_run`` starts (three processes per robot on one machine).
MAX_ROBOTS = 64
_ROBOT_KEYS = ('name', 'scenario', 'overrides')
_FLEET_KEYS = ('scenario', 'overrides', 'robots')


@dataclasses.dataclass(frozen=True)
class Robot:
    """
    One robot of a fleet.

    :ivar namespace: its fully qualified namespace (``/robot_0``).
    :ivar scenario: what it runs.
    """

    namespace: str
    scenario: Scenario

    @property
    def name(self) -> str:
        """Return the namespace without the leading slash (``robot_0``)."""
        return self.namespace.lstrip('/')


def robot_names(count: int, names: Optional[Sequence[str]] = None) -> List[str]:
    """Return the fully qualified namespaces of ``count`` robots (``/robot_0`` … or ``names``)."""
    if not 1 <= count <= MAX_ROBOTS:
        raise ValueError(f'--robots must be between 1 and {MAX_ROBOTS}, got {count}')
    if names:
        if len(names) != count:
            raise ValueError(f'{len(names)} namespaces given for {count} robots')
        namespaces = [qualify_namespace(n) for n in names]
    else:
        namespaces = [f'/robot_{i}' for i in range(count)]
    _check_distinct(namespaces)
    return namespaces


def _check_distinct(namespaces: Sequence[str]) -> None:
    if '' in namespaces:
        raise ValueError('every robot of a fleet needs a namespace (got the root)')
    seen = set()
    for namespace in namespaces:
        if namespace in seen:
            raise ValueError(f'namespace {namespace} is given twice: two robots would share '
                             'their topics')
        seen.add(namespace)
    for a in namespaces:
        for b in namespaces:
            if a != b and b.startswith(a + '/'):
                raise ValueError(f'namespace {b} lies inside {a}: their topics would mix')


def fleet_of(scenario: Scenario, count: int,
             names: Optional[Sequence[str]] = None) -> List[Robot]:
    """Return ``count`` robots running ``scenario``, in ``/robot_0`` … or ``names``."""
    return [Robot(namespace, scenario) for namespace in robot_names(count, names)]


def _overridden(scenario: Scenario, overrides: Any, what: str) -> Scenario:
    if overrides in (None, {}):
        return scenario
    if not isinstance(overrides, Mapping):
        raise ParameterError([f'{what}: overrides must be a mapping of tables (controller, '
                              f'plant, disturbance, ...), got {type(overrides).__name__}'],
                             'fleet')
    tables = [f.name for f in dataclasses.fields(Scenario) if f.name not in
              ('name', 'description')]
    unknown = [k for k in overrides if k not in tables]
    if unknown:
        raise ParameterError([f'{what}: unknown table(s) {", ".join(map(str, unknown))} '
                              f'(known: {", ".join(tables)})'], 'fleet')
    for table, values in overrides.items():
        if not isinstance(values, Mapping):
            raise ParameterError([f'{what}: overrides.{table} must be a mapping of fields'],
                                 'fleet')
    return scenario.replace(**{k: dict(v) for k, v in overrides.items()})


def parse_fleet(data: Any, base_dir: pathlib.Path = pathlib.Path('.'),
                default_scenario: Optional[str] = None) -> List[Robot]:
    """
    Build the robots of a fleet file's content.

    :param data: the parsed YAML (see the module docstring).
    :param base_dir: where relative scenario files are looked up.
    :param default_scenario: the scenario of robots that name none (the command line's).
    :raises ParameterError: on anything that is not a valid fleet (every reason listed).
    """
    if not isinstance(data, Mapping) or not isinstance(data.get('robots'), list) \
            or not data['robots']:
        raise ParameterError(['a fleet file is a mapping with a non-empty list "robots"'],
                             'fleet')
    unknown = [k for k in data if k not in _FLEET_KEYS]
    if unknown:
        raise ParameterError([f'unknown key(s) {", ".join(map(str, unknown))} (known: '
                              f'{", ".join(_FLEET_KEYS)})'], 'fleet')
    default = data.get('scenario', default_scenario)
    robots: List[Robot] = []
    problems: List[str] = []
    for index, entry in enumerate(data['robots']):
        what = f'robots[{index}]'
        entry = {} if entry is None else entry
        if not isinstance(entry, Mapping):
            problems.append(f'{what}: a mapping with name, scenario, overrides')
            continue
        bad = [k for k in entry if k not in _ROBOT_KEYS]
        if bad:
            problems.append(f'{what}: unknown key(s) {", ".join(map(str, bad))} (known: '
                            f'{", ".join(_ROBOT_KEYS)})')
            continue
        try:
            namespace = qualify_namespace(entry.get('name', f'robot_{index}'))
            name = entry.get('scenario', default)
            if not name:
                raise ValueError('no scenario (give "scenario" here, at the top of the file '
                                 'or on the command line)')
            candidate = base_dir / str(name)
            scenario = load_scenario(str(candidate) if candidate.is_file() else str(name))
            shared = _overridden(scenario, data.get('overrides'), 'overrides')
            own = _overridden(shared, entry.get('overrides'), what)
            if own != scenario:
                own = dataclasses.replace(own, name=f'{scenario.name}+{namespace.lstrip("/")}')
            robots.append(Robot(namespace, own))
        except ParameterError as exc:
            problems += [f'{what}: {p}' for p in exc.problems]
        except ValueError as exc:
            problems.append(f'{what}: {exc}')
    if problems:
        raise ParameterError(problems, 'fleet')
    if len(robots) > MAX_ROBOTS:
        raise ParameterError([f'{len(robots)} robots: at most {MAX_ROBOTS}'], 'fleet')
    try:
        _check_distinct([r.namespace for r in robots])
    except ValueError as exc:
        raise ParameterError([str(exc)], 'fleet') from None
    return robots


def load_fleet(path: str, default_scenario: Optional[str] = None) -> List[Robot]:
    """
    Read a fleet file.

    :raises ParameterError: when the file is missing, not YAML or not a valid fleet.
    """
    import yaml  # noqa: PLC0415 - only the file form needs PyYAML
    file = pathlib.Path(path)
    if not file.is_file():
        raise ParameterError([f'fleet file {path!r} does not exist'], 'fleet')
    try:
        data = yaml.safe_load(file.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        raise ParameterError([f'{path}: not valid YAML ({exc})'], 'fleet') from None
    return parse_fleet(data, file.parent, default_scenario)
