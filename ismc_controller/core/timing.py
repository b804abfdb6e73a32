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
Time in integer nanoseconds, as ROS messages carry it, and the one conversion to seconds.

Every node and the ROS-free simulation convert with these functions, so both see the same
floats: step k of a run at rate f is at t_k = k·T with T = round(10⁹ / f) ns, and
``seconds(t_k)`` is the same double everywhere.

ROS-free core: standard library only.
"""

NANOSECONDS_PER_SECOND = 1_000_000_000


def stamp_nanoseconds(stamp) -> int:
    """
    Return a ``builtin_interfaces/Time`` (any object with ``sec`` and ``nanosec``) in ns.

    :param stamp: the stamp, from rclpy or from a bag decoder.
    :return: sec·10⁹ + nanosec [ns].
    """
    return int(stamp.sec) * NANOSECONDS_PER_SECOND + int(stamp.nanosec)


def seconds(nanoseconds: int) -> float:
    """
    Convert integer nanoseconds to seconds — the one conversion every node uses.

    :param nanoseconds: a time or duration [ns].
    :return: the same in seconds (correctly rounded) [s].
    """
    return nanoseconds / NANOSECONDS_PER_SECOND


def period_nanoseconds(rate: float) -> int:
    """
    Return the integer period of a rate.

    :param rate: [Hz], > 0.
    :return: round(10⁹ / rate) [ns].
    """
    return int(round(NANOSECONDS_PER_SECOND / rate))


def step_count(duration: float, period_ns: int) -> int:
    """
    Return N, the number of plant steps of a run (samples are N + 1).

    :param duration: [s].
    :param period_ns: [ns].
    :return: round(duration / T).
    """
    return int(round(duration * NANOSECONDS_PER_SECOND / period_ns))
