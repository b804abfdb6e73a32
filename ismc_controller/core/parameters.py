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
One table per parameter set: frozen dataclasses whose field metadata is the spec.

Every tunable of the package (controller gains, plant settings, reference trajectory,
disturbance profile) is a field of a frozen dataclass built with :func:`spec`.  The metadata
carries the description, the SI unit, the bounds and (for strings) the allowed choices.
Everything else is derived from that one table:

* :func:`validate` returns one human-readable message per bad field;
* :func:`from_mapping` builds an instance from a plain mapping (a YAML file, ROS parameters),
  refusing unknown keys and wrong types with the reason;
* the ROS nodes declare their parameters by iterating :func:`specs` (description, unit and
  range go into the ``ParameterDescriptor``), and the README's parameter tables are checked
  against it by a test.

This module is part of the ROS-free core: standard library only.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterator, Mapping, Optional, Sequence, Type, TypeVar

T = TypeVar('T')


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """The description of one parameter, as stored in a dataclass field's metadata."""

    name: str
    value_type: type
    default: Any
    description: str
    unit: str
    minimum: Optional[float]
    maximum: Optional[float]
    choices: Optional[tuple]
    ros_name: str = ''

    def __post_init__(self) -> None:
        """Make the ROS name default to the field name."""
        if not self.ros_name:
            object.__setattr__(self, 'ros_name', self.name)

    def check(self, value: Any) -> Optional[str]:
        """
        Return why ``value`` is not acceptable for this field, or None if it is.

        :param value: the candidate value, already of the field's Python type.
        :return: a one-line reason, or None.
        """
        if self.value_type is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f'{self.name}: expected a number, got {value!r}'
            if not math.isfinite(value):
                return f'{self.name}: must be finite, got {value!r}'
        elif self.value_type is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f'{self.name}: expected an integer, got {value!r}'
        elif self.value_type is bool:
            if not isinstance(value, bool):
                return f'{self.name}: expected true or false, got {value!r}'
        elif self.value_type is str:
            if not isinstance(value, str):
                return f'{self.name}: expected a string, got {value!r}'
        if self.minimum is not None and value < self.minimum:
            return (f'{self.name}: {value!r} is below the minimum {self.minimum} '
                    f'{self.unit}').strip()
        if self.maximum is not None and value > self.maximum:
            return (f'{self.name}: {value!r} is above the maximum {self.maximum} '
                    f'{self.unit}').strip()
        if self.choices is not None and value not in self.choices:
            allowed = ', '.join(repr(c) for c in self.choices)
            return f'{self.name}: {value!r} is not one of {allowed}'
        return None


def spec(default: Any, description: str, unit: str = '', *,
         minimum: Optional[float] = None, maximum: Optional[float] = None,
         choices: Optional[Sequence] = None, ros_name: Optional[str] = None) -> Any:
    """
    Declare one parameter field with its spec.

    :param default: the default value; its type is the field's type.
    :param description: what the parameter means, one sentence.
    :param unit: the SI unit, e.g. ``'m/s'``; empty for dimensionless.
    :param minimum: the inclusive lower bound, or None.
    :param maximum: the inclusive upper bound, or None.
    :param choices: the allowed values of a string parameter, or None.
    :param ros_name: the parameter's name on the ROS side (below its table's prefix), when it
        is not the field name: dots make it nested in a parameters file
        (``p1.sine_amplitude``).  The one place a field's ROS name is written.
    :return: a :func:`dataclasses.field` carrying the spec in its metadata.
    """
    meta = {'description': description, 'unit': unit, 'minimum': minimum,
            'maximum': maximum, 'choices': tuple(choices) if choices is not None else None,
            'ros_name': ros_name or ''}
    return dataclasses.field(default=default, metadata=meta)


def specs(cls_or_instance: Any) -> Iterator[FieldSpec]:
    """
    Iterate the field specs of a parameter table, in declaration order.

    :param cls_or_instance: a parameter dataclass or an instance of one.
    :return: an iterator of :class:`FieldSpec`.
    """
    cls = cls_or_instance if isinstance(cls_or_instance, type) else type(cls_or_instance)
    for f in dataclasses.fields(cls):
        if 'description' not in f.metadata:
            continue
        yield FieldSpec(name=f.name, value_type=type(f.default), default=f.default,
                        description=f.metadata['description'], unit=f.metadata['unit'],
                        minimum=f.metadata['minimum'], maximum=f.metadata['maximum'],
                        choices=f.metadata['choices'], ros_name=f.metadata['ros_name'])


def validate(instance: Any) -> list:
    """
    Check every field of a parameter table against its spec.

    :param instance: an instance of a parameter dataclass.
    :return: one message per bad field; empty when all are good.
    """
    problems = []
    for field_spec in specs(instance):
        reason = field_spec.check(getattr(instance, field_spec.name))
        if reason is not None:
            problems.append(reason)
    extra = getattr(instance, 'extra_checks', None)
    if extra is not None and not problems:
        problems.extend(extra())
    return problems


def coerce(field_spec: FieldSpec, value: Any) -> Any:
    """
    Convert a value read from YAML or a ROS parameter to the field's type.

    Integers are accepted for float fields (YAML ``1`` means 1.0 here); nothing else is
    converted, so a string for a number is refused by :meth:`FieldSpec.check`.

    :param field_spec: the target field.
    :param value: the raw value.
    :return: the converted value (or the raw value when no conversion applies).
    """
    if field_spec.value_type is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class ParameterError(ValueError):
    """Raised when a parameter set is invalid; ``problems`` lists every reason."""

    def __init__(self, problems: Sequence[str], what: str = 'parameters') -> None:
        """Build the error from its list of reasons."""
        self.problems = list(problems)
        super().__init__(f'invalid {what}: ' + '; '.join(self.problems))


def from_mapping(cls: Type[T], mapping: Optional[Mapping[str, Any]], *,
                 base: Optional[T] = None, what: str = 'parameters') -> T:
    """
    Build and validate a parameter table from a plain mapping.

    :param cls: the parameter dataclass.
    :param mapping: field name to value; unknown names are refused.
    :param base: start from this instance instead of the defaults.
    :param what: a name for error messages, e.g. ``'controller parameters'``.
    :return: a validated instance.
    :raises ParameterError: with every reason when a key is unknown or a value is bad.
    """
    mapping = dict(mapping or {})
    known = {s.name: s for s in specs(cls)}
    problems = [f'{key}: unknown parameter (known: {", ".join(known)})'
                for key in mapping if key not in known]
    values = {}
    for key, value in mapping.items():
        if key in known:
            values[key] = coerce(known[key], value)
    start = base if base is not None else cls()
    for key, value in values.items():
        reason = known[key].check(value)
        if reason is not None:
            problems.append(reason)
    if problems:
        raise ParameterError(problems, what)
    instance = dataclasses.replace(start, **values)
    problems = validate(instance)
    if problems:
        raise ParameterError(problems, what)
    return instance


def to_mapping(instance: Any) -> dict:
    """
    Return the parameter table as a plain dict (field name to value).

    :param instance: an instance of a parameter dataclass.
    :return: a new dict, suitable for YAML.
    """
    return {s.name: coerce(s, getattr(instance, s.name)) for s in specs(instance)}


def from_ros_mapping(cls: Type[T], mapping: Optional[Mapping[str, Any]], *,
                     base: Optional[T] = None, what: str = 'parameters') -> T:
    """
    Build and validate a parameter table from ROS names (``p1.sine_amplitude`` …).

    :param cls: the parameter dataclass.
    :param mapping: ROS name (below the table's prefix) or nested mapping → value.
    :param base: start from this instance instead of the defaults.
    :param what: a name for error messages.
    :return: a validated instance.
    :raises ParameterError: on an unknown name or a bad value.
    """
    by_ros_name = {s.ros_name: s.name for s in specs(cls)}
    flat = flatten(mapping or {})
    unknown = [f'{key}: unknown parameter (known: {", ".join(by_ros_name)})'
               for key in flat if key not in by_ros_name]
    if unknown:
        raise ParameterError(unknown, what)
    return from_mapping(cls, {by_ros_name[k]: v for k, v in flat.items()}, base=base,
                        what=what)


def to_ros_mapping(instance: Any, *, written: Any = True) -> dict:
    """
    Return a parameter table as a flat mapping of ROS names (below its prefix).

    :param instance: an instance of a parameter dataclass.
    :param written: True: every field; otherwise a collection of the field names that are
        always written, the others only when they differ from their defaults.
    :return: ROS name → value, in declaration order.
    """
    defaults = to_mapping(type(instance)())
    out = {}
    for field_spec in specs(instance):
        value = coerce(field_spec, getattr(instance, field_spec.name))
        if written is True or field_spec.name in written \
                or value != defaults[field_spec.name]:
            out[field_spec.ros_name] = value
    return out


def flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict:
    """
    Return a nested mapping as dotted keys (``{'p1': {'bias': 1}}`` → ``{'p1.bias': 1}``).

    :param mapping: the nested mapping (as a YAML parameters file holds it).
    :param prefix: prepended to every key.
    :return: a new flat dict.
    """
    flat: dict = {}
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            flat.update(flatten(value, f'{prefix}{key}.'))
        else:
            flat[f'{prefix}{key}'] = value
    return flat


def nest(flat: Mapping[str, Any]) -> dict:
    """
    Return dotted keys as a nested mapping, the inverse of :func:`flatten`.

    :param flat: dotted key → value.
    :return: a new nested dict, keys in first-seen order.
    """
    nested: dict = {}
    for key, value in flat.items():
        *parents, leaf = key.split('.')
        node = nested
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = value
    return nested
