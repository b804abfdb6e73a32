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

import math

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


class LatencyHistogram:
    """
    Latencies [ns] in fixed bins: percentiles in constant memory, however long the run.

    A bin is ``bin_ns`` wide (default 10 µs) up to ``limit_ns`` (default 100 ms); larger
    values count in an overflow bin.  A percentile is the upper edge of the bin it falls in,
    so it is at most ``bin_ns`` above the exact order statistic (the maximum if it falls in
    the overflow bin); the maximum is kept exactly.  :meth:`add` is O(1); :meth:`percentile`
    walks the bins (~10⁴: call it at the end of a run, not on a 1 kHz path).
    """

    def __init__(self, bin_ns: int = 10_000, limit_ns: int = 100_000_000) -> None:
        """
        Create an empty histogram.

        :param bin_ns: bin width [ns], > 0.
        :param limit_ns: the end of the last ordinary bin [ns], a multiple of ``bin_ns``.
        :raises ValueError: on a bin or limit that is not positive, or not a multiple.
        """
        if bin_ns <= 0 or limit_ns <= 0 or limit_ns % bin_ns:
            raise ValueError(f'bin {bin_ns} ns and limit {limit_ns} ns: both > 0, the limit '
                             'a multiple of the bin')
        self.bin_ns = int(bin_ns)
        self._bins = [0] * (limit_ns // bin_ns + 1)    # the last one: overflow
        self.count = 0
        self.max_ns: int = 0

    def add(self, latency_ns: int) -> None:
        """Count one latency [ns] (a negative one, a clock step, counts as 0)."""
        latency_ns = max(0, int(latency_ns))
        self._bins[min(latency_ns // self.bin_ns, len(self._bins) - 1)] += 1
        self.count += 1
        if latency_ns > self.max_ns:
            self.max_ns = latency_ns

    def percentile(self, q: float) -> int:
        """
        Return the latency [ns] that a share ``q`` (0 … 1) of the counted ones do not exceed.

        :raises ValueError: if nothing was counted or q is outside [0, 1].
        """
        if not self.count:
            raise ValueError('no latency counted')
        if not 0.0 <= q <= 1.0:
            raise ValueError(f'q must be in [0, 1], got {q!r}')
        rank = max(1, math.ceil(q * self.count))
        seen = 0
        for index, n in enumerate(self._bins):
            seen += n
            if seen >= rank:
                if index == len(self._bins) - 1:
                    return self.max_ns
                return min((index + 1) * self.bin_ns, self.max_ns)
        return self.max_ns   # not reached: the bins sum to count
