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
Which node owns which parameter tables: the one registry.

Each node's full parameter set is the union of its tables:

=======================  ===================================================================
node                     tables (Scenario field; ROS prefix; changeable at run time)
=======================  ===================================================================
``ismc_controller``      ControllerParams (``controller``; run time but ``law``),
                         ControllerNodeParams, PathFollowingParams (``path_following``),
                         SlidingHealthParams (``sliding_health``; ``health.``), the peer
                         laws' PurePursuitParams (``pure_pursuit``; ``pure_pursuit.``),
                         RegulatedPurePursuitParams (``regulated_pure_pursuit``; same
                         prefix), MppiParams (``mppi``; ``mppi.``)
``sim_plant``            PlantParams, PlantNodeParams, DisturbanceParams (``disturbance.``;
                         run time), WheelParams (``wheels.``)
``reference_publisher``  TrajectoryParams, ReferenceNodeParams
=======================  ===================================================================

Everything that needs this fact reads it here: the nodes declare their parameters from
:func:`node_tables`, :class:`~ismc_controller.system.scenarios.Scenario` reads and writes
parameters files with it, and the README's tables are generated from it.  A field's ROS name is
its table's prefix followed by the field's ``ros_name`` (its spec, one place).

ROS-free: standard library and the core's tables.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Collection, Dict, Optional, Tuple, Union

from ismc_controller.core.control_law import ControllerParams
from ismc_controller.core.faults import FaultParams, RelayNodeParams
from ismc_controller.core.link import LinkParams, LinkRelayNodeParams
from ismc_controller.core.mppi import MppiParams
from ismc_controller.core.node_params import ControllerNodeParams, ReferenceNodeParams
from ismc_controller.core.parameters import specs
from ismc_controller.core.path_supervisor import PathFollowingParams
from ismc_controller.core.pure_pursuit import PurePursuitParams
from ismc_controller.core.regulated_pure_pursuit import RegulatedPurePursuitParams
from ismc_controller.core.sliding_health import SlidingHealthParams
from ismc_controller.core.trajectories import TrajectoryParams
from sim_plant.disturbances import ALWAYS_WRITTEN, DisturbanceParams
from sim_plant.model import PlantParams
from sim_plant.params import PlantNodeParams
from sim_plant.wheels import WheelParams


@dataclasses.dataclass(frozen=True)
class TableRole:
    """
    One parameter table as one node holds it.

    :ivar table: the parameter dataclass.
    :ivar scenario_field: the field of ``Scenario`` that holds its value.
    :ivar prefix: prepended to each field's ``ros_name`` to make the ROS parameter name.
    :ivar dynamic: whether the node accepts changes while running.
    :ivar fixed: fields of a dynamic table that are read-only all the same (``law``).
    :ivar written: which fields a generated parameters file holds: True for all, otherwise
        the names always written (the others only when not at their defaults).
    """

    table: type
    scenario_field: str
    prefix: str = ''
    dynamic: bool = False
    fixed: Collection[str] = ()
    written: Union[bool, Collection[str]] = ()

    def ros_name(self, field_name: str) -> str:
        """Return the ROS parameter name of one of the table's fields."""
        for field_spec in specs(self.table):
            if field_spec.name == field_name:
                return self.prefix + field_spec.ros_name
        raise KeyError(f'{self.table.__name__} has no field {field_name!r}')


NODES: Dict[str, Tuple[TableRole, ...]] = {
    'ismc_controller': (
        TableRole(ControllerParams, 'controller', dynamic=True, fixed=('law',), written=True),
        TableRole(ControllerNodeParams, 'controller_node'),
        TableRole(PathFollowingParams, 'path_following'),
        TableRole(SlidingHealthParams, 'sliding_health', prefix='health.'),
        TableRole(PurePursuitParams, 'pure_pursuit', prefix='pure_pursuit.'),
        TableRole(RegulatedPurePursuitParams, 'regulated_pure_pursuit',
                  prefix='regulated_pure_pursuit.'),
        TableRole(MppiParams, 'mppi', prefix='mppi.')),
    'sim_plant': (
        TableRole(PlantParams, 'plant', written=True),
        TableRole(PlantNodeParams, 'plant_node'),
        TableRole(DisturbanceParams, 'disturbance', prefix='disturbance.', dynamic=True,
                  written=ALWAYS_WRITTEN),
        TableRole(WheelParams, 'wheels', prefix='wheels.', written=('enabled',))),
    'reference_publisher': (
        TableRole(TrajectoryParams, 'trajectory', written=True),
        TableRole(ReferenceNodeParams, 'reference_node')),
}


#: Nodes outside the three of a run (not part of a Scenario or its parameters files): the
#: fault relay of the robustness suite (:mod:`ismc_controller.ros.fault_relay`) and the
#: real-time link relay (:mod:`ismc_controller.ros.link_relay`).
AUXILIARY_NODES: Dict[str, Tuple[TableRole, ...]] = {
    'fault_relay': (TableRole(FaultParams, 'faults'),
                    TableRole(RelayNodeParams, 'relay_node')),
    'link_relay': (TableRole(LinkParams, 'link'),
                   TableRole(LinkRelayNodeParams, 'link_relay_node')),
}


def node_tables(node: str) -> Tuple[TableRole, ...]:
    """
    Return the tables one node declares.

    :param node: ``ismc_controller``, ``sim_plant``, ``reference_publisher`` or an auxiliary
        node (``fault_relay``, ``link_relay``).
    :raises KeyError: for another name.
    """
    return NODES[node] if node in NODES else AUXILIARY_NODES[node]


def all_roles() -> Tuple[TableRole, ...]:
    """Return every table of every node, in registry order."""
    return tuple(role for roles in NODES.values() for role in roles)


def owner(node: str, ros_name: str) -> Optional[Tuple[TableRole, str]]:
    """
    Return (table role, field name) owning a node's ROS parameter, or None.

    :param node: the node's name.
    :param ros_name: the full ROS parameter name, e.g. ``disturbance.p1.bias``.
    """
    for role in NODES[node]:
        if not ros_name.startswith(role.prefix):
            continue
        for field_spec in specs(role.table):
            if role.prefix + field_spec.ros_name == ros_name:
                return role, field_spec.name
    return None


def role_of(table: type) -> TableRole:
    """Return the role of a table (each table belongs to exactly one node)."""
    for role in all_roles():
        if role.table is table:
            return role
    raise KeyError(table)


def scenario_fields() -> Dict[str, Any]:
    """Return Scenario field name → table class, as the registry defines them."""
    return {role.scenario_field: role.table for role in all_roles()}
