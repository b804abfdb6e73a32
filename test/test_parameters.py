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
Unit tier: the parameter tables and their spec machinery (ismc_controller.core.parameters).

Every table of the package is exercised through the same functions, so the tests iterate all
of them: a table added later is covered without a new test.
"""

import dataclasses
import math

from ismc_controller.core.control_law import ControllerParams
from ismc_controller.core.node_params import ControllerNodeParams, ReferenceNodeParams
from ismc_controller.core.parameters import (from_mapping, ParameterError, spec, specs, to_mapping,
                                             validate)
from ismc_controller.core.trajectories import TrajectoryParams
import pytest
from sim_plant.disturbances import DisturbanceParams
from sim_plant.model import PlantParams
from sim_plant.params import PlantNodeParams

TABLES = [ControllerParams, ControllerNodeParams, PlantParams, PlantNodeParams,
          DisturbanceParams, TrajectoryParams, ReferenceNodeParams]


@dataclasses.dataclass(frozen=True)
class Example:
    """A small table with one field of each kind, for the machinery tests."""

    gain: float = spec(1.0, 'A gain.', '1/s', minimum=0.0, maximum=10.0)
    count: int = spec(3, 'A count.', minimum=1, maximum=5)
    enabled: bool = spec(False, 'A switch.')
    kind: str = spec('a', 'A choice.', choices=('a', 'b'))


def float_fields(table):
    return [s for s in specs(table) if s.value_type is float]


def bad_value(field_spec):
    """Return a value of the right type that violates the field's bounds or choices, or None."""
    if field_spec.value_type is str:
        return '__not_a_choice__' if field_spec.choices else None
    if field_spec.value_type is bool:
        return None
    if field_spec.maximum is not None:
        return field_spec.value_type(field_spec.maximum) + field_spec.value_type(1)
    if field_spec.minimum is not None:
        return field_spec.value_type(field_spec.minimum) - field_spec.value_type(1)
    return None


@pytest.mark.parametrize('table', TABLES, ids=lambda t: t.__name__)
def test_defaults_of_every_table_are_valid_and_have_a_description(table):
    assert validate(table()) == []
    for field_spec in specs(table):
        assert field_spec.description.strip()
        assert isinstance(field_spec.default, field_spec.value_type)
        if field_spec.value_type is float:
            assert math.isfinite(field_spec.default)


@pytest.mark.parametrize('table', TABLES, ids=lambda t: t.__name__)
def test_validate_returns_one_message_per_bad_field(table):
    bad = {s.name: bad_value(s) for s in specs(table) if bad_value(s) is not None}
    assert bad, 'the table has no bounded field to break'
    problems = validate(dataclasses.replace(table(), **bad))
    assert len(problems) == len(bad)
    for name, message in zip(bad, problems):
        assert message.startswith(name + ':')


def test_validate_reports_each_kind_of_problem_with_its_field_name():
    instance = Example(gain=-1.0, count=9, enabled='yes', kind='c')
    problems = validate(instance)
    assert [p.split(':')[0] for p in problems] == ['gain', 'count', 'enabled', 'kind']
    assert 'below the minimum' in problems[0] and 'above the maximum' in problems[1]


@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_non_finite_numbers_are_refused(value):
    with pytest.raises(ParameterError) as info:
        from_mapping(Example, {'gain': value})
    assert len(info.value.problems) == 1 and info.value.problems[0].startswith('gain:')
    assert 'finite' in info.value.problems[0]


@pytest.mark.parametrize('field,value', [
    ('gain', '1.0'),      # a string for a number
    ('gain', True),       # a bool is not a float, although Python says bool ⊂ int
    ('count', 2.0),       # a float for an integer
    ('count', False),
    ('enabled', 1),       # an integer for a bool
    ('enabled', 'true'),
    ('kind', 1),
])
def test_from_mapping_refuses_wrong_types(field, value):
    with pytest.raises(ParameterError) as info:
        from_mapping(Example, {field: value})
    assert len(info.value.problems) == 1
    assert info.value.problems[0].startswith(field + ':')


def test_from_mapping_coerces_integers_to_floats_for_float_fields():
    built = from_mapping(Example, {'gain': 2})
    assert built.gain == 2.0 and type(built.gain) is float
    assert type(from_mapping(Example, {'count': 2}).count) is int


@pytest.mark.parametrize('table', TABLES, ids=lambda t: t.__name__)
def test_integer_values_for_every_float_field_become_floats(table):
    mapping = {}
    for field_spec in float_fields(table):
        low = -1e3 if field_spec.minimum is None else field_spec.minimum
        high = 1e3 if field_spec.maximum is None else field_spec.maximum
        integer = min(max(1, math.ceil(low)), math.floor(high))
        if low <= integer <= high:      # some fields (e.g. integration_step) admit no integer
            mapping[field_spec.name] = integer
    assert mapping
    instance = from_mapping(table, mapping)
    for key in mapping:
        assert type(getattr(instance, key)) is float


def test_from_mapping_refuses_unknown_keys_and_names_them():
    with pytest.raises(ParameterError) as info:
        from_mapping(Example, {'gian': 1.0})
    assert info.value.problems[0].startswith('gian: unknown parameter')
    assert 'gain' in info.value.problems[0]  # the message lists the known names


def test_from_mapping_reports_every_reason_at_once():
    # Its docstring: "raises ParameterError with every reason when a key is unknown or a value
    # is bad" — a file with a typo and a bad value should not need two rounds to fix.
    with pytest.raises(ParameterError) as info:
        from_mapping(Example, {'gian': 1.0, 'count': 99, 'kind': 'z'})
    assert [p.split(':')[0] for p in info.value.problems] == ['gian', 'count', 'kind']


def test_parameter_error_is_a_value_error_listing_every_problem():
    error = ParameterError(['a: bad', 'b: worse'], 'thing')
    assert isinstance(error, ValueError)
    assert error.problems == ['a: bad', 'b: worse']
    assert str(error) == 'invalid thing: a: bad; b: worse'


def test_from_mapping_starts_from_base_and_leaves_it_unchanged():
    base = Example(gain=5.0, count=2)
    built = from_mapping(Example, {'kind': 'b'}, base=base)
    assert built == Example(gain=5.0, count=2, kind='b')
    assert base.kind == 'a'


def test_from_mapping_runs_cross_field_checks():
    with pytest.raises(ParameterError) as info:
        from_mapping(TrajectoryParams, {'kind': 'circle', 'angular_frequency': 0.0})
    assert info.value.problems[0].startswith('angular_frequency:')


@pytest.mark.parametrize('table', TABLES, ids=lambda t: t.__name__)
def test_to_mapping_round_trips_through_from_mapping(table):
    # Change every field to another valid value, so that the round trip carries information.
    changes = {}
    for field_spec in specs(table):
        if field_spec.value_type is bool:
            changes[field_spec.name] = not field_spec.default
        elif field_spec.value_type is str and field_spec.choices:
            changes[field_spec.name] = next(c for c in field_spec.choices
                                            if c != field_spec.default)
        elif field_spec.value_type is str:
            changes[field_spec.name] = field_spec.default + '_other'
        elif field_spec.value_type in (int, float):
            low = field_spec.minimum if field_spec.minimum is not None else -1e3
            high = field_spec.maximum if field_spec.maximum is not None else 1e3
            low, high = max(low, -1e3), min(high, 1e3)
            candidate = field_spec.value_type(low + 0.37 * (high - low))
            if candidate == field_spec.default:
                candidate = field_spec.value_type(high)
            changes[field_spec.name] = candidate
    changed = dataclasses.replace(table(), **changes)
    assert validate(changed) == []
    assert all(getattr(changed, key) != getattr(table(), key) for key in changes)
    mapping = to_mapping(changed)
    assert list(mapping) == [s.name for s in specs(table)]
    assert from_mapping(table, mapping) == changed
