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
ismc_controller: integral sliding mode trajectory tracking for a unicycle robot.

After A. Bessas, A. Benalia, F. Boudjema, "Integral Sliding Mode Control for Trajectory
Tracking of Wheeled Mobile Robot in Presence of Uncertainties", J. Control Sci. Eng. 2016,
doi:10.1155/2016/7915375.  The control law is in :mod:`ismc_controller.core.control_law`; the
ROS-free core imports neither rclpy nor message packages (``*_node.py`` modules are the ROS
adapters).
"""

__version__ = '0.1.0'
