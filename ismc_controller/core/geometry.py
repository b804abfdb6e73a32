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
Planar geometry helpers: angle wrapping and yaw ↔ quaternion (REP 103: z up, yaw about z).

The odometry and reference messages carry the heading as a unit quaternion; the simulation
passes its headings through the same conversion as the nodes, so that the ROS-free run and the
run over DDS see bit-identical inputs.

ROS-free core: standard library only.
"""

from __future__ import annotations

import math
from typing import Tuple

# A quaternion whose norm differs from 1 by more than this is refused: a sender that meant a
# rotation normalises to ~1e-15, so 1e-3 only refuses garbage (zero, NaN, unnormalised).
QUATERNION_NORM_TOLERANCE = 1e-3


def wrap_angle(angle: float) -> float:
    """
    Wrap an angle to (−π, π].

    :param angle: any finite angle [rad].
    :return: the equivalent angle in (−π, π] [rad].
    """
    wrapped = math.remainder(angle, 2.0 * math.pi)  # in [−π, π]
    return math.pi if wrapped == -math.pi else wrapped


def yaw_to_quaternion(yaw: float) -> Tuple[float, float, float, float]:
    """
    Return the quaternion (x, y, z, w) of a rotation by ``yaw`` about z.

    :param yaw: heading [rad].
    :return: (x, y, z, w).
    """
    half = 0.5 * yaw
    return (0.0, 0.0, math.sin(half), math.cos(half))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """
    Return the yaw of a unit quaternion, refusing anything that is not a rotation.

    The roll and pitch of a planar robot are zero; a quaternion with a tilt still gives the
    heading of its x axis projected on the ground plane.

    :param x: quaternion x.
    :param y: quaternion y.
    :param z: quaternion z.
    :param w: quaternion w.
    :return: yaw in (−π, π] [rad].
    :raises ValueError: if a component is not finite or the norm is not 1 within
        :data:`QUATERNION_NORM_TOLERANCE`.
    """
    if not all(math.isfinite(c) for c in (x, y, z, w)):
        raise ValueError(f'quaternion has a non-finite component: {(x, y, z, w)!r}')
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ValueError(f'quaternion is not a unit quaternion (norm {norm:.6g})')
    return wrap_angle(planar_yaw(x, y, z, w))


def planar_yaw(x, y, z, w, atan2=math.atan2):
    """
    Return the heading of a quaternion's x axis on the ground plane, without validation.

    The one yaw formula of the package: :func:`quaternion_to_yaw` validates and calls it on
    floats; the checker calls it on numpy columns with ``atan2=numpy.arctan2``.

    :param x: quaternion x (a float or an array).
    :param y: quaternion y.
    :param z: quaternion z.
    :param w: quaternion w.
    :param atan2: the two-argument arctangent to use.
    :return: yaw in [−π, π] [rad].
    """
    return atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_round_trip(yaw: float) -> float:
    """
    Return ``yaw`` as a receiver of its quaternion sees it (wrapped, ~1e-16 rounding).

    :param yaw: heading [rad].
    :return: the heading after yaw → quaternion → yaw [rad].
    """
    return quaternion_to_yaw(*yaw_to_quaternion(yaw))
