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
The live viewer's ROS-free parts: what reaches a viewer, and the front that speaks to it.

:mod:`~ismc_controller.viewer.live` decides which messages are forwarded (a wall-clock
throttle per topic, so a lock-step run faster than real time is decimated for the viewer,
never slowed by it) and keeps the robot's trail; :mod:`~ismc_controller.viewer.subprotocol`
is the WebSocket front that accepts both names of the Foxglove protocol.  The node that
joins them to ROS and to the ``foxglove-sdk`` server is
:mod:`ismc_controller.ros.foxglove_bridge`.  Standard library only.
"""
