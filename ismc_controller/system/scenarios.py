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
Scenarios: one run's complete parameters, and the paper's cases as named presets.

A :class:`Scenario` holds every parameter table of the three nodes.  Its file form is a
**ROS 2 parameters file** — the same YAML passes to the nodes with ``--params-file`` and to the
ROS-free simulation — with one entry per node (``ismc_controller``, ``sim_plant``,
``reference_publisher``; the disturbance nested under ``sim_plant``'s ``disturbance:``).

The paper's scenario (Sec. 5): robot at (2 m, 0.5 m, 20°), circle R = 2 m, ω = 1 rad/s,
10 s, controller at 200 Hz, τ = 0.02 s, disturbance (46) as the case asks:

======  ===========  =====================  ==================================
preset  law          disturbance            paper
======  ===========  =====================  ==================================
paper_a uc only      matched + unmatched    Figs. 4–7 (a): does not settle
paper_b ISMC         matched only           (b): converges, matched rejected
paper_c ISMC         matched + unmatched    (c): small ripple from p2 alone
paper_d uc only      none                   the undisturbed nominal loop
paper_e uc only      matched only           what (b) rejects
nominal_unmatched uc only  unmatched only   the yardstick of (c)
======  ===========  =====================  ==================================

The same loop on a differential-drive base (the wheel layer, :mod:`sim_plant.wheels`), with the
controller shaping its commands to the same wheel limits
(:mod:`ismc_controller.core.wheel_shaping`):

=======================  =================================================================
preset                   what it shows
=======================  =================================================================
diff_drive_b             case (b) on wheels r = 0.1 m, b = 0.5 m, ≤ 60 rad/s, ≤ 3000 rad/s²
                         (the circle needs 17.5 / 22.5 rad/s); the pose from an external
                         localisation (``odometry_source: ground_truth``): the slip of (46)
                         is matched and rejected
diff_drive_slip          case (c) on the same base, (46) as wheel slip (p1, p3) and skid
                         (p2), the pose from encoder odometry (4096 ticks/rev, radii off by
                         +0.2 % / −0.2 %, separation by +1 %): the encoders do not see the
                         slip, so the estimate tracks and the true pose drifts
diff_drive_small_base    a small base (r = 0.033 m, b = 0.16 m, 6.67 rad/s: 0.22 m/s, the
                         TurtleBot3 Burger), stamped cmd_vel, a feasible circle R = 0.5 m at
                         0.15 m/s, encoder odometry
diff_drive_limits        the small base asked for 0.3 m/s: the shaping scales the commands
                         down (curvature kept), the surface stays bounded, the check reports
                         the saturation
=======================  =================================================================

A user's path (``kind: path``, :mod:`ismc_controller.system.references`): :func:`on_path` puts a
scenario on a path file — its disturbance, rates and gains kept, the plant placed at the
path's first pose heading along it (:func:`place_on_path`: ``initial_x/y/theta`` from the
timed path's t = 0), the run as long as the path's duration and :data:`GOAL_TAIL` more,
and the controller's path supervision on (the goal and progress checkers, the feedback).
Without a scenario the base is :func:`undisturbed_base` (ISMC at 200 Hz, no disturbance) and
the name ``path_<stem>``
(``<scenario>_path_<stem>`` with one), so ``ismc_check`` judges it by the shipped spec of that
name when there is one (``config/specs/path_warehouse.yaml``, ``path_slalom.yaml``) and by the
invariants otherwise.  ``ismc_run [SCENARIO] --path FILE`` runs it.  (The path runs are not
presets: a preset reads its file when the presets are listed.)

ROS-free core (PyYAML is imported only by the file functions and the path files' reader).
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any, Dict, Mapping, Optional, Sequence

from ismc_controller.core.control_law import ControllerParams
from ismc_controller.core.mppi import MppiParams
from ismc_controller.core.node_params import ControllerNodeParams, ReferenceNodeParams
from ismc_controller.core.parameters import (flatten, from_mapping, nest, ParameterError,
                                             specs, to_ros_mapping)
from ismc_controller.core.path_supervisor import PathFollowingParams
from ismc_controller.core.pure_pursuit import PurePursuitParams
from ismc_controller.core.regulated_pure_pursuit import RegulatedPurePursuitParams
from ismc_controller.core.sliding_health import SlidingHealthParams
from ismc_controller.core.trajectories import TrajectoryParams
from ismc_controller.system.registry import NODES, owner, scenario_fields
from sim_plant.disturbances import DisturbanceParams, paper_profile
from sim_plant.model import PlantParams
from sim_plant.params import PlantNodeParams
from sim_plant.wheels import WheelParams

# Parameters every ROS node has; allowed in a parameters file and ignored here.
ROS_COMMON_PARAMETERS = ('use_sim_time', 'start_type_description_service')


@dataclasses.dataclass(frozen=True)
class Scenario:
    """Every parameter of one run."""

    name: str = 'custom'
    description: str = ''
    controller: ControllerParams = ControllerParams()
    controller_node: ControllerNodeParams = ControllerNodeParams()
    path_following: PathFollowingParams = PathFollowingParams()
    sliding_health: SlidingHealthParams = SlidingHealthParams()
    pure_pursuit: PurePursuitParams = PurePursuitParams()
    regulated_pure_pursuit: RegulatedPurePursuitParams = RegulatedPurePursuitParams()
    mppi: MppiParams = MppiParams()
    trajectory: TrajectoryParams = TrajectoryParams()
    reference_node: ReferenceNodeParams = ReferenceNodeParams()
    plant: PlantParams = PlantParams()
    plant_node: PlantNodeParams = PlantNodeParams()
    disturbance: DisturbanceParams = DisturbanceParams()
    wheels: WheelParams = WheelParams()

    def replace(self, **tables: Mapping[str, Any]) -> 'Scenario':
        """
        Return a copy with some fields of some tables changed.

        :param tables: table field name (``controller``, ``plant`` …) → {field: value}.
        :return: the new, validated scenario.
        :raises ParameterError: on a bad value.
        """
        changes = {}
        for table_name, values in tables.items():
            if table_name in ('name', 'description'):
                changes[table_name] = values
                continue
            current = getattr(self, table_name)
            changes[table_name] = from_mapping(type(current), values, base=current,
                                               what=f'{table_name} parameters')
        return dataclasses.replace(self, **changes)

    def to_ros_parameters(self) -> dict:
        """Return the scenario as a ROS 2 parameters-file mapping (node → ros__parameters)."""
        out: Dict[str, Any] = {}
        for node, roles in NODES.items():
            flat: Dict[str, Any] = {}
            for role in roles:
                values = to_ros_mapping(getattr(self, role.scenario_field),
                                        written=role.written)
                flat.update({role.prefix + key: item for key, item in values.items()})
            out[node] = {'ros__parameters': nest(flat)}
        return out

    def node_parameters(self, node: str) -> Dict[str, Any]:
        """
        Return one node's parameters as flat ROS names (``disturbance.p1.bias`` …).

        :param node: ``ismc_controller``, ``sim_plant`` or ``reference_publisher``.
        :return: ROS parameter name → value, every parameter of the node's tables.
        """
        flat: Dict[str, Any] = {}
        for role in NODES[node]:
            values = to_ros_mapping(getattr(self, role.scenario_field))
            flat.update({role.prefix + key: item for key, item in values.items()})
        return flat

    @classmethod
    def from_ros_parameters(cls, data: Mapping[str, Any], *, name: str = 'custom',
                            description: str = '') -> 'Scenario':
        """
        Build a scenario from a ROS 2 parameters-file mapping.

        Node entries may be ``name``, ``/name`` or ``/**/name`` (any namespace: what
        :func:`dump_scenario` writes); ``/**`` entries may hold only the common ROS
        parameters (``use_sim_time`` …).  Missing parameters keep their defaults.

        :param data: the parsed YAML.
        :param name: the scenario's name.
        :param description: a one-line description.
        :return: the validated scenario.
        :raises ParameterError: on an unknown node or parameter, or a bad value.
        """
        if not isinstance(data, Mapping):
            raise ParameterError(['the file must map node names to ros__parameters'],
                                 'scenario')
        problems = []
        tables: Dict[str, Dict[str, Any]] = {}
        for node_key, entry in data.items():
            node = str(node_key).lstrip('/')
            if node.startswith('**/'):
                node = node[3:]
            well_formed = isinstance(entry, Mapping) and set(entry) == {'ros__parameters'}
            params = (entry['ros__parameters'] or {}) if well_formed else None
            if not isinstance(params, Mapping):
                problems.append(f'{node_key}: expected exactly one key, ros__parameters, '
                                'holding a mapping')
                continue
            flat = flatten(params)
            if node == '**':
                problems.extend(f'/**: {key}: only common ROS parameters may be set for all '
                                'nodes' for key in flat if key not in ROS_COMMON_PARAMETERS)
                continue
            if node not in NODES:
                problems.append(f'{node_key}: unknown node (known: {", ".join(NODES)})')
                continue
            for key, value in flat.items():
                if key in ROS_COMMON_PARAMETERS:
                    continue
                found = owner(node, key)
                if found is None:
                    problems.append(f'{node}: {key}: unknown parameter')
                    continue
                role, field = found
                tables.setdefault(role.scenario_field, {})[field] = value
        if problems:
            raise ParameterError(problems, 'scenario')
        disturbance = tables.pop('disturbance', None)
        scenario = cls(name=name, description=description).replace(**tables)
        if disturbance is not None:  # a profile in a file replaces the default one whole
            scenario = dataclasses.replace(scenario, disturbance=from_mapping(
                DisturbanceParams, disturbance, what='disturbance profile'))
        return scenario


def _check_registry() -> None:
    """Fail at import if Scenario's fields and the registry disagree (one source of truth)."""
    declared = {f.name: f.type for f in dataclasses.fields(Scenario)
                if f.name not in ('name', 'description')}
    expected = {name: table.__name__ for name, table in scenario_fields().items()}
    if declared != expected:
        raise AssertionError(f'Scenario fields {declared} differ from the registry {expected}')


_check_registry()


def _paper(name: str, description: str, mode: str, disturbance: str) -> Scenario:
    return Scenario(name=name, description=description,
                    controller=ControllerParams(mode=mode),
                    plant=PlantParams(odom_rate=200.0, duration=10.0),
                    trajectory=TrajectoryParams(kind='circle', radius=2.0,
                                                angular_frequency=1.0),
                    disturbance=paper_profile(disturbance))


#: The paper's base for the wheel presets: r, b and the limits (controller and plant alike).
_PAPER_BASE = {'wheel_radius': 0.1, 'wheel_separation': 0.5, 'wheel_speed_max': 60.0,
               'wheel_acceleration_max': 3000.0}
#: A small base (TurtleBot3 Burger: 0.22 m/s, Dynamixel 4096 ticks/rev).
_SMALL_BASE = {'wheel_radius': 0.033, 'wheel_separation': 0.16, 'wheel_speed_max': 6.67,
               'wheel_acceleration_max': 60.0}


def _diff_drive(name: str, description: str, base: Scenario, wheels: Mapping[str, Any],
                shaping: Mapping[str, float], **changes: Mapping[str, Any]) -> Scenario:
    tables = dict(changes)
    tables['controller'] = dict(shaping, **tables.get('controller', {}))
    tables['wheels'] = dict(shaping, enabled=True, **wheels)
    return dataclasses.replace(base.replace(**tables), name=name, description=description)


def _diff_drive_presets(paper: Dict[str, Scenario]) -> Dict[str, Scenario]:
    slip_odometry = {'encoder_resolution': 4096, 'left_wheel_radius_multiplier': 1.002,
                     'right_wheel_radius_multiplier': 0.998,
                     'wheel_separation_multiplier': 1.01}
    small = {'plant': {'initial_x': 0.1, 'initial_y': -0.1, 'initial_theta': 0.35,
                       'duration': 20.0},
             'controller': {'m1': 0.02, 'm2': 0.2},
             'controller_node': {'use_stamped_cmd_vel': True},
             'plant_node': {'use_stamped_cmd_vel': True}}
    return {preset.name: preset for preset in (
        _diff_drive('diff_drive_b', 'Case (b) on a differential-drive base with wheel '
                    'limits, the pose from ground truth: wheel slip rejected.',
                    paper['paper_b'], {'odometry_source': 'ground_truth'}, _PAPER_BASE),
        _diff_drive('diff_drive_slip', 'Case (c) as wheel slip and skid on a '
                    'differential-drive base, the pose from encoder odometry: the '
                    'estimate tracks, the true pose drifts.', paper['paper_c'],
                    slip_odometry, _PAPER_BASE),
        _diff_drive('diff_drive_small_base', 'A small differential-drive base (0.22 m/s) '
                    'on a feasible circle, encoder odometry, stamped cmd_vel.',
                    paper['paper_d'].replace(controller={'mode': 'ismc'}),
                    {'encoder_resolution': 4096}, _SMALL_BASE,
                    trajectory={'radius': 0.5, 'angular_frequency': 0.3}, **small),
        _diff_drive('diff_drive_limits', 'The small base asked for 0.3 m/s, more than its '
                    'wheels allow: commands scaled, curvature kept, surface bounded.',
                    paper['paper_d'].replace(controller={'mode': 'ismc'}),
                    {'encoder_resolution': 4096}, _SMALL_BASE,
                    trajectory={'radius': 0.5, 'angular_frequency': 0.6}, **small),
    )}


def undisturbed_base() -> Scenario:
    """Return the scenario a path runs in when none is given: ISMC at 200 Hz, undisturbed."""
    return Scenario(name='path', description='Undisturbed ISMC at 200 Hz on a path.',
                    controller=ControllerParams(mode='ismc'),
                    plant=PlantParams(odom_rate=200.0),
                    disturbance=paper_profile('none'))


#: How long a path run goes on after the reference has reached the goal [s]: the robot
#: arrives within its tracking error, the goal checker holds once it is stopped (the step
#: after the zero command, for this plant), and the zero command is held to the end.
GOAL_TAIL = 1.0


def place_on_path(scenario: Scenario) -> Scenario:
    """
    Start the plant where a ``kind: path`` scenario's path starts, and run for its duration.

    :param scenario: a scenario whose trajectory is ``kind: path``.
    :return: the scenario with ``initial_x``, ``initial_y``, ``initial_theta`` = the
        reference at t = 0 (the first pose, heading along the path) and ``duration`` = the
        path's duration.
    :raises ismc_controller.core.path_input.PathError: if the path cannot be read or timed.
    :raises ValueError: if the trajectory is not a path.
    """
    from ismc_controller.system.references import path_start  # noqa: PLC0415 - PyYAML
    start, duration = path_start(scenario.trajectory)
    return scenario.replace(plant={'initial_x': start.x, 'initial_y': start.y,
                                   'initial_theta': start.theta,
                                   'duration': duration + GOAL_TAIL},
                            path_following={'enabled': True})


def apply_settings(scenario: Scenario, settings: Sequence[str],
                   where: str = '--set') -> Scenario:
    """
    Return the scenario with ``TABLE.KEY=VALUE`` settings applied (``ismc_run --set``).

    TABLE is a table of the scenario (``controller``, ``plant``, ``disturbance``, ``mppi`` …),
    KEY one of its fields by field name or by ROS name below the table's prefix
    (``disturbance.p1.sine_amplitude``, ``mppi.PathAlignCritic.cost_weight``), VALUE parsed as
    YAML (``0.5``, ``true``, ``mppi``); the same syntax as ``ismc_sweep --set``.  All settings
    are applied at once and validated with the tables' cross-field checks.

    :param scenario: the scenario.
    :param settings: the ``TABLE.KEY=VALUE`` strings.
    :param where: the option's name, for the messages.
    :return: the new scenario.
    :raises ParameterError: naming the setting, with the valid tables, keys or values.
    """
    import yaml  # noqa: PLC0415 - only settings need PyYAML

    tables = [f.name for f in dataclasses.fields(Scenario)
              if f.name not in ('name', 'description')]
    changes: Dict[str, Dict[str, Any]] = {}
    for item in settings:
        name, sep, text = item.partition('=')
        table, _, key = name.strip().partition('.')
        if not sep or not key:
            raise ParameterError([f'{item!r}: expected TABLE.KEY=VALUE, e.g. '
                                  'controller.law=mppi'], where)
        if table not in tables:
            raise ParameterError([f'{item!r}: no table {table!r}; tables: '
                                  f'{", ".join(tables)}'], where)
        fields = {spec_.name: spec_.name for spec_ in specs(getattr(Scenario, table))}
        fields.update({spec_.ros_name: spec_.name for spec_ in specs(getattr(Scenario, table))})
        if key not in fields:
            raise ParameterError([f'{item!r}: {table} has no parameter {key!r}; its '
                                  f'parameters: {", ".join(sorted(set(fields.values())))}'],
                                 where)
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ParameterError([f'{item!r}: the value is not YAML: {exc}'], where) from None
        changes.setdefault(table, {})[fields[key]] = value
    return scenario.replace(**changes) if changes else scenario


def on_path(path_file: str, base: Optional[Scenario] = None, *, name: Optional[str] = None,
            description: Optional[str] = None) -> Scenario:
    """
    Return a scenario on a path file (the module docstring): ``base`` with ``kind: path``.

    :param path_file: the path file, as :func:`~ismc_controller.system.references.
        resolve_path_file` finds it.
    :param base: the scenario whose disturbance, rates and gains are kept (default
        :func:`undisturbed_base`).
    :param name: the scenario's name (default ``path_<stem>``, or ``<base>_path_<stem>``).
    :param description: its description (default: the base's, on the file).
    :return: the validated scenario, placed on the path.
    :raises ismc_controller.core.path_input.PathError: if the path cannot be read or timed.
    :raises ParameterError: on a bad table.
    """
    stem = pathlib.Path(path_file).stem
    if base is None:
        base, default_name = undisturbed_base(), f'path_{stem}'
    else:
        default_name = f'{base.name}_path_{stem}'
    text = description if description is not None else \
        f'{base.description.rstrip(".")} — on the path {path_file}.'
    scenario = base.replace(name=name or default_name, description=text,
                            trajectory={'kind': 'path', 'path_file': str(path_file)})
    return place_on_path(scenario)


def presets() -> Dict[str, Scenario]:
    """Return the named presets, a new dict each call (scenarios are immutable)."""
    cases = (
        ('paper_a', 'Paper case (a): nominal law, matched and unmatched disturbance (46).',
         'nominal', 'both'),
        ('paper_b', 'Paper case (b): ISMC, matched disturbance only.', 'ismc', 'matched'),
        ('paper_c', 'Paper case (c): ISMC, matched and unmatched disturbance (46).',
         'ismc', 'both'),
        ('paper_d', 'Nominal law, no disturbance (the undisturbed loop).', 'nominal', 'none'),
        ('paper_e', 'Nominal law, matched disturbance only.', 'nominal', 'matched'),
        ('nominal_unmatched', 'Nominal law, unmatched disturbance p2 only (the yardstick of '
         'case (c)).', 'nominal', 'unmatched'),
    )
    paper = {name: _paper(name, text, mode, dist) for name, text, mode, dist in cases}
    return dict(paper, **_diff_drive_presets(paper))


def load_scenario(name_or_path: str) -> Scenario:
    """
    Return a preset by name, or load a ROS 2 parameters file.

    :param name_or_path: ``paper_b`` or ``path/to/file.yaml``.
    :return: the scenario.
    :raises ParameterError: on a bad file or an unknown name.
    """
    table = presets()
    if name_or_path in table:
        return table[name_or_path]
    path = pathlib.Path(name_or_path)
    if not path.is_file():
        raise ParameterError([f'{name_or_path!r} is neither a preset '
                              f'({", ".join(table)}) nor a file'], 'scenario')
    import yaml  # noqa: PLC0415 - only the file form needs PyYAML
    text = path.read_text(encoding='utf-8')
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError([f'{path}: not valid YAML ({exc})'], 'scenario') from None
    description = ''
    first = text.splitlines()[:1]
    if first and first[0].startswith('#'):
        description = first[0].lstrip('# ').strip()
    return Scenario.from_ros_parameters(data or {}, name=path.stem, description=description)


def dump_scenario(scenario: Scenario, path: Optional[pathlib.Path] = None) -> str:
    """
    Return (and optionally write) the scenario as a ROS 2 parameters file.

    The nodes are keyed ``/**/<node>``, so the file applies in any namespace
    (``-r __ns:=/robot1``): rcl matches a plain ``<node>`` key only at the root, and a
    namespaced node would silently run on its defaults.

    :param scenario: the scenario.
    :param path: where to write it, or None.
    :return: the YAML text; its first line is a comment with the description.
    """
    import yaml  # noqa: PLC0415 - only the file form needs PyYAML
    text = (f'# {scenario.description or scenario.name}\n'
            '# Generated by `python -m ismc_controller.system.scenarios`; a ROS 2 parameters file '
            'for '
            'the three nodes.\n'
            + yaml.safe_dump({f'/**/{node}': entry for node, entry
                              in scenario.to_ros_parameters().items()}, sort_keys=False,
                             default_flow_style=False))
    if path is not None:
        pathlib.Path(path).write_text(text, encoding='utf-8')
    return text


def main(argv: Optional[list] = None) -> int:
    """Write the presets as parameter files: ``python -m ismc_controller.system.scenarios DIR``."""
    import sys
    args = sys.argv[1:] if argv is None else argv
    directory = pathlib.Path(args[0] if args else 'config')
    directory.mkdir(parents=True, exist_ok=True)
    for name, scenario in presets().items():
        dump_scenario(scenario, directory / f'{name}.yaml')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
