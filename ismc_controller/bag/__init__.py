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
ROS-free MCAP layer: rosbag2-compatible schemas, QoS YAML, writing, reading and recovery.

Rank 3 of the layers (docs/architecture.md): the modules of this package and of ``check/``
import only the standard library, numpy, yaml, ``mcap``, ``mcap_ros2`` (matplotlib in
``plots``) and the layers below; the ROS adapters that stand on them, the recorder and the
player, live in :mod:`ismc_controller.ros`.
"""
