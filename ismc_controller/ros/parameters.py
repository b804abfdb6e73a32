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
Declared parameters from the core's tables, validated on every change.

Each node declares its parameters from the registry's tables
(:func:`ismc_controller.system.registry.node_tables`) with description, unit and range; a
change is validated in the on-set callback (a refused change says why and keeps the old
values) and applied in the post-set callback.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Dict, Iterable, List, Optional

from ismc_controller.core.parameters import from_mapping, specs
from ismc_controller.system.registry import TableRole
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node


def _descriptor(field_spec, read_only: bool) -> ParameterDescriptor:
    unit = f' [{field_spec.unit}]' if field_spec.unit else ''
    descriptor = ParameterDescriptor(description=field_spec.description + unit,
                                     read_only=read_only)
    if field_spec.value_type is float and field_spec.minimum is not None \
            and field_spec.maximum is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(field_spec.minimum), to_value=float(field_spec.maximum),
            step=0.0)]
    elif field_spec.value_type is int and field_spec.minimum is not None \
            and field_spec.maximum is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(field_spec.minimum),
                                                 to_value=int(field_spec.maximum), step=1)]
    if field_spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(field_spec.choices)
    return descriptor


@dataclasses.dataclass
class _Table:
    table: type
    prefix: str
    dynamic: bool
    value: Any
    names: Dict[str, str]   # ROS name → field name


class ParameterTables:
    """
    Declares a node's parameters from core tables and keeps the validated values.

    :param node: the node.
    :param tables: the node's table roles (:func:`ismc_controller.system.registry.node_tables`):
        the table, its ROS prefix and whether it may change at run time.
    :param on_change: called with {table class: new value} after an accepted change.
    """

    def __init__(self, node: Node, tables: Iterable[TableRole],
                 on_change: Optional[Callable[[Dict[type, Any]], None]] = None) -> None:
        """Declare every parameter, read and validate the initial values."""
        self._node = node
        self._tables: List[_Table] = []
        self._on_change = on_change
        for role in tables:
            table, prefix, dynamic = role.table, role.prefix, role.dynamic
            names = {}
            values = {}
            for field_spec in specs(table):
                ros_name = prefix + field_spec.ros_name
                names[ros_name] = field_spec.name
                parameter = node.declare_parameter(
                    ros_name, field_spec.default,
                    _descriptor(field_spec, not dynamic or field_spec.name in role.fixed))
                values[field_spec.name] = parameter.value
            value = from_mapping(table, values, what=f'{node.get_name()} parameters')
            self._tables.append(_Table(table, prefix, dynamic, value, names))
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def get(self, table: type) -> Any:
        """Return the value in force of one table."""
        for entry in self._tables:
            if entry.table is table:
                return entry.value
        raise KeyError(table)

    def _candidates(self, parameters) -> Dict[int, Dict[str, Any]]:
        changes: Dict[int, Dict[str, Any]] = {}
        for parameter in parameters:
            for index, entry in enumerate(self._tables):
                if parameter.name in entry.names:
                    changes.setdefault(index, {})[entry.names[parameter.name]] = \
                        parameter.value
        return changes

    def _validate(self, parameters) -> SetParametersResult:
        try:
            for index, values in self._candidates(parameters).items():
                entry = self._tables[index]
                from_mapping(entry.table, values, base=entry.value,
                             what=f'{self._node.get_name()} parameters')
        except ValueError as exc:
            self._node.get_logger().warning(f'parameter change refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        changed = {}
        for index, values in self._candidates(parameters).items():
            entry = self._tables[index]
            entry.value = from_mapping(entry.table, values, base=entry.value)
            changed[entry.table] = entry.value
        if changed:
            self._node.get_logger().info(
                'parameters changed: ' + ', '.join(p.name for p in parameters))
            if self._on_change is not None:
                self._on_change(changed)
