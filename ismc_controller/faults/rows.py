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
The fault suite's report rows: one fault, one level, one metric against its bound.

A leaf of the fault room: the producers (:mod:`.bag_fuzz`, :mod:`.link_faults`,
:mod:`.process_faults`) and the suite (:mod:`.suite`) build :class:`Row` objects; nothing
here imports them back, so the room has no import cycle.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, Sequence

from ismc_controller.system.tables import json_safe, markdown_table


@dataclasses.dataclass
class Row:
    """One line of the report."""

    fault: str
    level: Any
    metric: str
    value: float
    bound: str
    held: bool

    def to_json(self) -> Dict[str, Any]:
        """
        Return the row as the report's JSON object: plain Python values only.

        A row computed with numpy carries numpy scalars (``numpy.bool_`` from a comparison),
        which :mod:`json` refuses; they are turned into their Python values here, so that a
        long run is never lost at its last step.
        """
        return {key: json_safe(value) for key, value in dataclasses.asdict(self).items()}


def table(rows: Sequence[Row]) -> str:
    """Return the rows as a Markdown table."""
    return markdown_table(('fault', 'level', 'metric', 'value', 'bound', 'held'),
                          [(row.fault, row.level, row.metric, f'{row.value:g}', row.bound,
                            'yes' if row.held else '**no**') for row in rows])
