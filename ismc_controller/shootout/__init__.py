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
The shoot-out of issue 27: every tracking law of the registry on the same seeded conditions.

:mod:`.conditions` (the scenarios and the robot's conditions, the tuning set apart),
:mod:`.metrics` (the figures of one run), :mod:`.tuning` (one grid per law, scored on the
tuning set), :mod:`.runner` (the runs, locally or on Dask; the table and the summary),
:mod:`.plots` and :mod:`.report` (the PNGs and the generated ``docs/shootout.md``).
"""
