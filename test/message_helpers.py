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
