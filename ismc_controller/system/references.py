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
The reference trajectory of a run: an analytic kind, or a path file found, read and timed.

:func:`build_trajectory` is the one builder every consumer of a scenario's reference calls —
the ROS-free simulation (:mod:`ismc_controller.system.simulation`), the reference publisher
node and the scenarios' placement on a path (:func:`path_start`) — so all of them follow the
same :class:`~ismc_controller.core.path_timing.PathTrajectory` of a ``kind: path``:
``path_file`` resolved by :func:`resolve_path_file`, read by
:func:`~ismc_controller.system.path_files.load_path_file`, timed by
:func:`~ismc_controller.core.path_timing.trajectory_from_points` under the table's
``path.*`` limits.  The analytic kinds are :class:`~ismc_controller.core.trajectories.
Trajectory` exactly as before (nothing is read).

Where a relative ``path_file`` is found, first match wins — as the shipped specs and sweeps
are found (:func:`ismc_controller.bag.check.spec.spec_directories`):

1. ``config/`` of the source tree (``paths/warehouse.yaml`` → ``config/paths/warehouse.yaml``);
2. ``share/ismc_controller/config/`` under each ``AMENT_PREFIX_PATH`` entry, then under
   ``sys.prefix`` (the installed copy: ``setup.py`` installs ``config/paths/`` there);
3. the working directory (a user's own file, ``./route.csv``).

A name that starts with ``config/`` is also tried without it in 1-2, so the repository-relative
``config/paths/warehouse.yaml`` resolves from any directory.  An absolute name is used as it
is.  Nothing found: :class:`~ismc_controller.core.path_input.PathError` listing where it looked.

A path from a topic (:class:`TopicReference`, the reference publisher's ``path_topic``):
the table's trajectory is followed until the first path is accepted; each accepted path
replaces the current one at the next tick t_k (the tick's time: in lock-step the tick's sim
time), and from then on the reference is the new trajectory at t − t_k:

* an *untimed* path is spliced in from the reference's state at t_k
  (:func:`~ismc_controller.core.path_timing.splice`: the new trajectory's t = 0 has the
  position, heading and speed the old one has at t_k), so the published reference stays
  continuous;
* a *timed* path is followed at its stamps relative to its header stamp, that stamp being
  t_k (a pose stamped 2 s after the header is passed 2 s after the tick that took the path;
  before its first pose's time the reference holds that pose at rest).
  It is taken as given: the planner that timed it owns its continuity.

A path that cannot be built (a splice refused) leaves the current one in place.

ROS-free: standard library, PyYAML (through ``path_files``) and the core.
"""

from __future__ import annotations

import os
from pathlib import Path
import sys
from typing import Any, List, Optional, Tuple

from ismc_controller.core.path_input import PathError, PathPoints
from ismc_controller.core.path_profile import PathTimingParams
from ismc_controller.core.path_timing import (follow_timed_path, PathTrajectory, splice,
                                              trajectory_from_points)
from ismc_controller.core.trajectories import ReferenceSample, Trajectory, TrajectoryParams
from ismc_controller.system.path_files import load_path_file

SOURCE_ROOT = Path(__file__).resolve().parents[2]   # the source tree (or site-packages)
PACKAGE = 'ismc_controller'


def config_directories() -> List[Path]:
    """
    List the directories a relative ``path_file`` is looked up in, in order (module docstring).

    :return: ``config`` of the source tree, then ``share/ismc_controller/config`` under each
        ``AMENT_PREFIX_PATH`` entry and ``sys.prefix``; only those that exist, each once.
    """
    candidates = [SOURCE_ROOT / 'config']
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    candidates += [Path(p) / 'share' / PACKAGE / 'config' for p in prefixes + [sys.prefix]]
    found: List[Path] = []
    for directory in candidates:
        if directory.is_dir() and directory.resolve() not in [d.resolve() for d in found]:
            found.append(directory)
    return found


def resolve_path_file(name: str) -> Path:
    """
    Find a path file by its name (module docstring).

    :param name: an absolute file name, or one relative to the package's config directories
        or the working directory.
    :return: the file, absolute.
    :raises PathError: if it is found nowhere (the message lists where it looked).
    """
    given = Path(name).expanduser()
    if given.is_absolute():
        if not given.is_file():
            raise PathError(f'{given}: no such path file')
        return given
    tails = [given]
    if given.parts and given.parts[0] == 'config' and len(given.parts) > 1:
        tails.append(Path(*given.parts[1:]))
    looked = []
    for directory in config_directories():
        for tail in tails:
            candidate = directory / tail
            looked.append(str(candidate))
            if candidate.is_file():
                return candidate.resolve()
    candidate = Path.cwd() / given
    looked.append(str(candidate))
    if candidate.is_file():
        return candidate.resolve()
    raise PathError(f'{name}: no such path file (looked for {", ".join(looked)})')


def load_path(params: TrajectoryParams) -> PathTrajectory:
    """
    Read and time the path of a ``kind: path`` table.

    :param params: the trajectory table (its ``path_file`` and ``path.*`` limits).
    :return: the timed path, on its own clock (a timed file's stamps).
    :raises PathError: a file not found, unreadable or malformed (naming it, and the line), or
        a path that cannot be timed.
    """
    return trajectory_from_points(load_path_file(resolve_path_file(params.path_file)),
                                  params.path_timing())


def build_trajectory(params: TrajectoryParams) -> Trajectory:
    """
    Build the reference of a trajectory table: analytic, or the timed path of its file.

    :param params: a validated table.
    :return: the trajectory; t = 0 is its start (a path's first pose).
    :raises PathError: for ``kind: path``, see :func:`load_path`.
    """
    if params.kind != 'path':
        return Trajectory(params)
    return Trajectory(params, load_path(params))


def path_start(params: TrajectoryParams) -> Tuple[ReferenceSample, float]:
    """
    Return where and when a path run starts and ends: the first reference and the duration.

    :param params: a ``kind: path`` table.
    :return: (the reference at t = 0: the path's first pose, heading along it; the path's
        duration [s]).
    :raises PathError: see :func:`load_path`.
    :raises ValueError: for another kind.
    """
    if params.kind != 'path':
        raise ValueError(f'path_start needs kind path, not {params.kind!r}')
    trajectory = build_trajectory(params)
    return trajectory.sample(0.0), trajectory.path.duration


class TopicReference:
    """
    The reference of a node that takes paths from a topic (module docstring).

    :ivar path: the accepted topic path being followed, or None (the table's trajectory).
    :ivar switched_at: t_k of the accepted path [s], or None.
    """

    def __init__(self, trajectory: Any, timing: PathTimingParams) -> None:
        """
        Start with the table's trajectory.

        :param trajectory: anything with ``sample(t) -> ReferenceSample`` (t = 0 its start).
        :param timing: the limits an untimed path is timed under (``path.*``).
        """
        self._trajectory = trajectory
        self._timing = timing
        self._pending: Optional[Tuple[PathPoints, Optional[PathTrajectory]]] = None
        self.path: Optional[PathTrajectory] = None
        self.switched_at: Optional[float] = None

    def offer(self, points: PathPoints) -> None:
        """
        Queue a checked path for the next tick; a timed one is built now.

        :param points: checked, in the reference's frame.
        :raises PathError: if a timed path cannot be followed (the current one is kept).
        """
        built = follow_timed_path(points) if points.timed else None
        self._pending = (points, built)

    @property
    def pending(self) -> bool:
        """:return: True if a path waits for the next tick."""
        return self._pending is not None

    def _current(self, t: float) -> ReferenceSample:
        if self.path is None:
            return self._trajectory.sample(t)
        # on the path's clock: 0 = t_k (a timed path's header stamp; a splice's start)
        return self.path.sample(t - self.switched_at)

    def switch(self, t: float) -> Optional[PathTrajectory]:
        """
        Take the queued path at the tick t (module docstring), if one is queued.

        :param t: the tick's reference time [s].
        :return: the new trajectory, or None if nothing was queued.
        :raises PathError: if the splice is refused; the queued path is dropped and the
            current one kept.
        """
        if self._pending is None:
            return None
        points, built = self._pending
        self._pending = None
        if built is None:
            current = self._current(t)
            if current.v < 0.0:
                raise PathError('the reference drives backwards now; a path from the '
                                'topic is spliced in only driving forwards')
            built = splice(current, points.x, points.y, self._timing)
        self.path, self.switched_at = built, float(t)
        return built

    def sample(self, t: float) -> ReferenceSample:
        """
        Return the reference at t: the accepted path's, else the table trajectory's.

        :param t: the tick's reference time [s].
        :return: the sample.
        """
        return self._current(t)
