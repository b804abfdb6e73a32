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
A user's path as checked arrays: poses (x, y[, θ]) with or without times, and why not.

A path reaches the package as a ``nav_msgs/Path`` (converted by the node), a CSV file or a
YAML waypoint list.  All three end here, in :func:`check_points`, which returns a
:class:`PathPoints` or raises :class:`PathError` with the reason and the first bad index:

* empty, or fewer than two distinct points: refused (a path must go somewhere);
* more than :data:`MAX_POSES` = 10⁶ poses: refused before anything is allocated per pose
  (10⁶ poses are 32 MB of float64 arrays; a longer route is split by the caller);
* NaN or infinite coordinate, stamp or heading: refused, with the index;
* stamps: all equal (a ``nav_msgs/Path`` from a planner stamps zero, or every pose with the
  header's time) means *untimed*: the package times the path
  (:mod:`ismc_controller.core.path_timing`); otherwise they must increase strictly, and a
  timed path is passed at each pose at its time;
* repeated points (consecutive, closer than :data:`DUPLICATE_DISTANCE` = 1 µm): dropped from
  an untimed path, keeping the first (planners repeat the start pose; a repeated point
  carries no geometry); refused in a timed path, where a repeat means a stop, at which a
  curve timed by its stamps has no heading.

A ``nav_msgs/Path`` (:func:`points_from_poses`): its ``header.frame_id`` must be the frame the
reference lives in (no tf here: another frame is refused, naming both), its pose count is
checked against :data:`MAX_POSES` before the node converts anything per pose
(:func:`check_pose_count`), and its stamps enter relative to the header stamp.  A path
anchored at the robot (``anchor: robot``) is given in the robot's frame at arrival;
:func:`place_at` moves it into the odometry frame: with the robot at (X, Y, Θ),

    x = X + px cos Θ − py sin Θ,   y = Y + px sin Θ + py cos Θ,   θ = θp + Θ.

The heading column θ is optional and carried along (``PathPoints.theta``), but a
differential-drive base driven forwards heads where it goes: the timed curve's heading is
its tangent, not the given θ.

Formats
-------
CSV: one header line naming the columns, then one pose per line; lines starting with ``#``
are comments.  A refusal names the file and its line (comments counted).  Columns ``x``, ``y``
[m] are required; ``t`` [s] and ``theta`` [rad] optional (``t,x,y[,theta]`` or
``x,y[,theta]``), in any order; other columns are refused (a typo must not pass as an
ignored column).  YAML (parsed by :mod:`ismc_controller.system.path_files`, checked here by
:func:`parse_waypoints`): ``{waypoints: [{x: 0.0, y: 0.0}, {x: 1.0, y: 0.0, theta: 0.0}]}``
with optional ``t`` per waypoint (all or none) and an optional ``frame_id``.

ROS-free core: standard library and numpy.
"""

from __future__ import annotations

import csv
import io
import math
from typing import Any, Mapping, NamedTuple, Optional, Sequence

import numpy as np

MAX_POSES = 1_000_000          # the largest path accepted [poses]
DUPLICATE_DISTANCE = 1e-6      # consecutive points closer than this are one point [m]
CSV_COLUMNS = ('t', 'x', 'y', 'theta')
WAYPOINT_KEYS = CSV_COLUMNS


class PathError(ValueError):
    """A path that cannot be followed; the message says why and where."""


class PathPoints(NamedTuple):
    """A checked path: coordinates [m], stamps [s] or None (untimed), headings [rad] or None."""

    x: np.ndarray
    y: np.ndarray
    t: Optional[np.ndarray] = None
    theta: Optional[np.ndarray] = None
    dropped: int = 0               # repeated points removed from an untimed path

    @property
    def timed(self) -> bool:
        """:return: True if the path carries strictly increasing stamps."""
        return self.t is not None


def _as_column(values: Any, name: str, count: Optional[int], source: str) -> np.ndarray:
    """
    Convert one coordinate sequence to a finite float64 vector.

    :param values: the sequence.
    :param name: its column name, for messages.
    :param count: the length it must have, or None.
    :param source: where the path came from, for messages.
    :return: a new 1-D array.
    :raises PathError: on a wrong shape, a wrong length, too many poses or a non-finite value.
    """
    try:
        size = len(values)
    except TypeError as exc:
        raise PathError(f'{source}: {name} is not a sequence') from exc
    if size > MAX_POSES:
        raise PathError(f'{source}: {size} poses is more than the cap of {MAX_POSES}; '
                        'split the route')
    try:
        column = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PathError(f'{source}: {name} holds a value that is not a number') from exc
    if column.ndim != 1:
        raise PathError(f'{source}: {name} must be one number per pose')
    if count is not None and column.size != count:
        raise PathError(f'{source}: {name} has {column.size} values for {count} poses')
    bad = np.flatnonzero(~np.isfinite(column))
    if bad.size:
        value = float(column[bad[0]])
        raise PathError(f'{source}: {name}[{bad[0]}] = {value!r} is not finite')
    return column


def check_points(x: Sequence[float], y: Sequence[float], t: Optional[Sequence[float]] = None,
                 theta: Optional[Sequence[float]] = None, *, source: str = 'path') -> PathPoints:
    """
    Check a path's arrays and decide whether it is timed (see the module docstring).

    :param x: x coordinates [m].
    :param y: y coordinates [m], as many.
    :param t: stamps [s] relative to the path's header, or None; all equal = untimed.
    :param theta: headings [rad], or None.
    :param source: a name for messages (a file name, a topic).
    :return: the checked path, repeated points dropped if untimed.
    :raises PathError: with the reason (empty, one point, non-finite, too long, stamps not
        increasing, a repeated point in a timed path).
    """
    xs = _as_column(x, 'x', None, source)
    if xs.size == 0:
        raise PathError(f'{source}: the path is empty')
    ys = _as_column(y, 'y', xs.size, source)
    ts = None if t is None else _as_column(t, 't', xs.size, source)
    thetas = None if theta is None else _as_column(theta, 'theta', xs.size, source)
    if xs.size == 1:
        raise PathError(f'{source}: a single pose is not a path (give at least two)')
    if ts is not None and np.all(ts == ts[0]):
        ts = None                                   # untimed: the package times it
    step = np.hypot(np.diff(xs), np.diff(ys))
    repeated = np.flatnonzero(step < DUPLICATE_DISTANCE)
    if ts is not None:
        steps = np.diff(ts)
        bad = np.flatnonzero(~(steps > 0.0))
        if bad.size:
            i = int(bad[0])
            raise PathError(f'{source}: stamps must increase strictly (or all be equal: '
                            f'untimed), but t[{i + 1}] = {float(ts[i + 1])!r} follows '
                            f't[{i}] = {float(ts[i])!r}')
        if repeated.size:
            i = int(repeated[0])
            raise PathError(f'{source}: poses {i} and {i + 1} are at the same place at '
                            f'different times (a stop); a timed path must keep moving - '
                            'give it untimed and the package times the stops')
        return PathPoints(xs, ys, ts, thetas, 0)
    keep = np.ones(xs.size, dtype=bool)
    keep[repeated + 1] = False
    if np.count_nonzero(keep) < 2:
        raise PathError(f'{source}: all {xs.size} poses are at one point; a path must go '
                        'somewhere')
    return PathPoints(xs[keep], ys[keep], None,
                      None if thetas is None else thetas[keep], int(repeated.size))


def parse_csv(text: str, *, source: str = 'csv') -> PathPoints:
    """
    Parse a path from CSV text with a header line (see the module docstring).

    :param text: the whole file.
    :param source: a name for messages, e.g. the file name.
    :return: the checked path.
    :raises PathError: on a missing or unknown column, a short line, a value that is not a
        number, and everything :func:`check_points` refuses.
    """
    # (line number, cells) of every line but comments: numbers as in the file, for messages
    rows = ((number, next(csv.reader([line]), []))
            for number, line in enumerate(io.StringIO(text), start=1)
            if not line.lstrip().startswith('#'))
    header_number, header = next(rows, (0, None))
    if header is None or not any(cell.strip() for cell in header):
        raise PathError(f'{source}: empty file (expected a header line such as "x,y")')
    names = [cell.strip().lower() for cell in header]
    unknown = [name for name in names if name not in CSV_COLUMNS]
    if unknown:
        raise PathError(f'{source} line {header_number}: unknown column {unknown[0]!r} in the '
                        f'header {",".join(names)!r} (known: {", ".join(CSV_COLUMNS)})')
    for required in ('x', 'y'):
        if required not in names:
            raise PathError(f'{source} line {header_number}: missing column {required!r} '
                            f'(header: {",".join(names)!r}; expected t,x,y[,theta] or '
                            'x,y[,theta])')
    if len(set(names)) != len(names):
        raise PathError(f'{source} line {header_number}: a column is named twice in '
                        f'{",".join(names)!r}')
    columns: dict = {name: [] for name in names}
    for line_number, row in rows:
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(names):
            raise PathError(f'{source} line {line_number}: {len(row)} values for the '
                            f'{len(names)} columns {",".join(names)}')
        for name, cell in zip(names, row):
            try:
                value = float(cell)
            except ValueError:
                raise PathError(f'{source} line {line_number}: {cell.strip()!r} in column '
                                f'{name} is not a number') from None
            if not math.isfinite(value):
                raise PathError(f'{source} line {line_number}: {name}[{len(columns[name])}] '
                                f'= {value!r} is not finite')
            columns[name].append(value)
        if len(columns['x']) > MAX_POSES:
            raise PathError(f'{source}: more than the cap of {MAX_POSES} poses; split the '
                            'route')
    return check_points(columns['x'], columns['y'], columns.get('t'), columns.get('theta'),
                        source=source)


def parse_waypoints(document: Any, *, source: str = 'yaml') -> PathPoints:
    """
    Check a loaded YAML waypoint document (see the module docstring).

    :param document: what ``yaml.safe_load`` returned.
    :param source: a name for messages.
    :return: the checked path.
    :raises PathError: on a wrong structure, a missing or unknown key, a value that is not a
        number, stamps on some waypoints only, and everything :func:`check_points` refuses.
    """
    if not isinstance(document, Mapping) or 'waypoints' not in document:
        raise PathError(f'{source}: expected a mapping with a "waypoints" list')
    extra = [key for key in document if key not in ('waypoints', 'frame_id')]
    if extra:
        raise PathError(f'{source}: unknown key {extra[0]!r} (known: waypoints, frame_id)')
    waypoints = document['waypoints']
    if not isinstance(waypoints, list):
        raise PathError(f'{source}: "waypoints" must be a list')
    if len(waypoints) > MAX_POSES:
        raise PathError(f'{source}: {len(waypoints)} poses is more than the cap of '
                        f'{MAX_POSES}; split the route')
    columns: dict = {key: [] for key in WAYPOINT_KEYS}
    for index, waypoint in enumerate(waypoints):
        if not isinstance(waypoint, Mapping):
            raise PathError(f'{source}: waypoint {index} is not a mapping of x, y[, theta, t]')
        for key in waypoint:
            if key not in WAYPOINT_KEYS:
                raise PathError(f'{source}: waypoint {index}: unknown key {key!r} '
                                f'(known: {", ".join(WAYPOINT_KEYS)})')
        for key in ('x', 'y'):
            if key not in waypoint:
                raise PathError(f'{source}: waypoint {index}: missing {key!r}')
        for key, value in waypoint.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise PathError(f'{source}: waypoint {index}: {key} = {value!r} is not a '
                                'number')
            if not math.isfinite(value):
                raise PathError(f'{source}: waypoint {index}: {key} = {value!r} is not '
                                'finite')
            columns[key].append(float(value))
    optional = {}
    for key in ('t', 'theta'):
        if 0 < len(columns[key]) < len(waypoints):
            raise PathError(f'{source}: {key!r} is given on {len(columns[key])} of '
                            f'{len(waypoints)} waypoints (all or none)')
        optional[key] = columns[key] or None
    return check_points(columns['x'], columns['y'], optional['t'], optional['theta'],
                        source=source)


def check_pose_count(count: int, *, source: str = 'path') -> None:
    """
    Refuse a path with more than :data:`MAX_POSES` poses before it is converted.

    :param count: the number of poses.
    :param source: a name for messages.
    :raises PathError: if ``count`` exceeds the cap.
    """
    if count > MAX_POSES:
        raise PathError(f'{source}: {count} poses is more than the cap of {MAX_POSES}; '
                        'split the route')


def check_frame(frame_id: str, expected: str, *, source: str = 'path') -> None:
    """
    Refuse a path in another frame than the reference's (no tf: nothing is transformed).

    :param frame_id: the path's ``header.frame_id``.
    :param expected: the reference's frame (the node's ``frame_id``).
    :param source: a name for messages.
    :raises PathError: naming both frames.
    """
    if frame_id != expected:
        raise PathError(f'{source}: the path is in frame {frame_id!r}, the reference in '
                        f'{expected!r} (no tf here: publish the path in {expected!r})')


def points_from_poses(x: Sequence[float], y: Sequence[float], t: Sequence[float],
                      theta: Optional[Sequence[float]] = None, *, frame_id: str,
                      expected_frame: str, source: str = 'path topic') -> PathPoints:
    """
    Check the poses of a ``nav_msgs/Path``: its frame, then :func:`check_points`.

    :param x: the poses' x [m].
    :param y: the poses' y [m].
    :param t: the poses' stamps relative to the header stamp [s]; all equal = untimed.
    :param theta: the poses' yaw [rad], or None.
    :param frame_id: the path's ``header.frame_id``.
    :param expected_frame: the frame the reference lives in.
    :param source: a name for messages.
    :return: the checked path.
    :raises PathError: a wrong frame, too many poses, and everything :func:`check_points`
        refuses.
    """
    check_frame(frame_id, expected_frame, source=source)
    check_pose_count(len(x), source=source)
    return check_points(x, y, t, theta, source=source)


def place_at(points: PathPoints, x: float, y: float, theta: float) -> PathPoints:
    """
    Move a path given in the robot's frame into the odometry frame (module docstring).

    :param points: a checked path, relative to the robot.
    :param x: the robot's x in the odometry frame [m].
    :param y: the robot's y [m].
    :param theta: the robot's heading [rad].
    :return: the same path in the odometry frame (stamps unchanged).
    :raises PathError: if the robot's pose is not finite.
    """
    if not all(math.isfinite(value) for value in (x, y, theta)):
        raise PathError(f'the robot pose ({x!r}, {y!r}, {theta!r}) is not finite')
    cos, sin = math.cos(theta), math.sin(theta)
    return PathPoints(x + cos * points.x - sin * points.y, y + sin * points.x + cos * points.y,
                      points.t, None if points.theta is None else points.theta + theta,
                      points.dropped)
