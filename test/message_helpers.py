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

"""Helpers shared by the bag tests: field-by-field comparison of decoded messages."""

import array

import numpy as np


def assert_same_values(expected, actual, where: str = 'msg') -> None:
    """Compare an rclpy message with a decoded one, field by field."""
    if hasattr(expected, 'get_fields_and_field_types'):
        for field in expected.get_fields_and_field_types():
            assert_same_values(getattr(expected, field), getattr(actual, field),
                               f'{where}.{field}')
    elif isinstance(expected, bytes) and len(expected) == 1 and isinstance(actual, int):
        assert expected[0] == actual, where  # a `byte` scalar: rclpy bytes, readers int
    elif isinstance(expected, (list, tuple, array.array, np.ndarray)):
        expected_list, actual_list = list(expected), list(actual)
        assert len(expected_list) == len(actual_list), where
        for index, (e, a) in enumerate(zip(expected_list, actual_list)):
            assert_same_values(e, a, f'{where}[{index}]')
    else:
        assert expected == actual, f'{where}: {expected!r} != {actual!r}'
