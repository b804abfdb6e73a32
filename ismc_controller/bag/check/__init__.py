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
``ismc_check``: check a recorded run offline, against the paper's claims and a spec of bounds.

Usage::

    ismc_check BAG [--spec SPEC] [--json OUT] [--plots DIR] [--namespace NS]
               [--recover [--repaired OUT.mcap]]

    python -m ismc_controller.bag.check BAG ...

Exit status: 0 the run passes, 1 it fails (a bound or an invariant), 2 the bag (or the spec)
cannot be used.  From the API: ``check_bag(path, spec).verdict``.

The modules, in the order a check runs them:

==============================================  =================================================
:mod:`~ismc_controller.bag.check.spec`          the spec file: bounds, invariant settings, defaults
:mod:`~ismc_controller.bag.check.extract`       one pass over the bag: the recording, the run's
                                                context, its series and metrics
:mod:`~ismc_controller.bag.check.figures`       the bag figures: topics, steps, wheels
:mod:`~ismc_controller.bag.check.rules`         the bounds and invariants, each a function
                                                returning its check, and the verdict
:mod:`~ismc_controller.bag.check.path_rules`    a path run's figures (cross-track and heading
                                                error, the goal, the limits) and its rules
:mod:`~ismc_controller.bag.check.report`        :func:`check_bag`: the report assembled from
                                                them, as JSON or text
:mod:`~ismc_controller.bag.check.cli`           the ``ismc_check`` command (:func:`main`)
==============================================  =================================================

Topic names and types and the ``ismc_run`` record are those of the run contract
(:mod:`ismc_controller.system.contract`).

ROS-free: the bag is decoded by mcap_ros2 through :mod:`ismc_controller.bag.reader`;
matplotlib is imported only by ``--plots`` (:mod:`ismc_controller.bag.plots`).
"""

from ismc_controller.bag.check.cli import main
from ismc_controller.bag.check.extract import (ANCHOR_TOPIC, read, Recording, REQUIRED_TOPICS,
                                               REQUIRED_TYPES, RUN_METADATA, RUN_TOPICS,
                                               RunContext, RunSeries)
from ismc_controller.bag.check.figures import GAP_FACTOR
from ismc_controller.bag.check.report import (check_bag, CheckReport, default_repaired_path,
                                              recover_and_check)
from ismc_controller.bag.check.rules import Check, Evidence, LIMIT_TOLERANCE
from ismc_controller.bag.check.spec import (BAG_FIGURES, Bound, choose_spec, DEFAULT_INVARIANTS,
                                            find_spec, load_spec, parse_spec, PathLike, Spec,
                                            spec_directories, SPEC_METRICS, SpecError)

__all__ = [
    'ANCHOR_TOPIC', 'BAG_FIGURES', 'Bound', 'Check', 'check_bag', 'CheckReport', 'choose_spec',
    'DEFAULT_INVARIANTS', 'default_repaired_path', 'Evidence', 'find_spec', 'GAP_FACTOR',
    'LIMIT_TOLERANCE', 'load_spec', 'main', 'parse_spec', 'PathLike', 'read', 'Recording',
    'recover_and_check', 'REQUIRED_TOPICS', 'REQUIRED_TYPES', 'RUN_METADATA', 'RUN_TOPICS',
    'RunContext', 'RunSeries', 'Spec', 'spec_directories', 'SPEC_METRICS', 'SpecError',
]
