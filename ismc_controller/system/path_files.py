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
Path files from disk: CSV or YAML waypoints, checked by :mod:`ismc_controller.core.path_input`.

``load_path_file(path)`` picks the format by the suffix (``.csv``; ``.yaml`` / ``.yml``), reads
at most :data:`MAX_FILE_BYTES` (128 MiB: a file of 10⁶ poses of four numbers is about
50 MB), parses (YAML with ``yaml.safe_load``: no tags, no code) and returns a
:class:`~ismc_controller.core.path_input.PathPoints`, or raises
:class:`~ismc_controller.core.path_input.PathError` naming the file and the reason.  The
formats are documented in :mod:`ismc_controller.core.path_input`; examples ship in
``config/paths/``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

from ismc_controller.core.path_input import parse_csv, parse_waypoints, PathError, PathPoints
import yaml

MAX_FILE_BYTES = 128 * 1024 * 1024
SUFFIXES = ('.csv', '.yaml', '.yml')


def load_path_file(path: Union[str, Path]) -> PathPoints:
    """
    Read a path from a CSV or YAML file.

    :param path: the file.
    :return: the checked path.
    :raises PathError: on a missing, unreadable, too large or malformed file, an unknown
        suffix, or a path :func:`~ismc_controller.core.path_input.check_points` refuses.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise PathError(f'{path}: unknown path file type {suffix!r} (expected '
                        f'{", ".join(SUFFIXES)})')
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise PathError(f'{path}: {size} bytes is more than the cap of {MAX_FILE_BYTES}')
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise PathError(f'{path}: cannot read: {exc.strerror or exc}') from exc
    except UnicodeDecodeError as exc:
        raise PathError(f'{path}: not UTF-8 text') from exc
    if suffix == '.csv':
        return parse_csv(text, source=str(path))
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise PathError(f'{path}: not valid YAML: {exc}') from exc
    return parse_waypoints(document, source=str(path))
