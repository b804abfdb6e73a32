"""
ismc_controller: integral sliding mode trajectory tracking for a unicycle robot.

After A. Bessas, A. Benalia, F. Boudjema, "Integral Sliding Mode Control for Trajectory
Tracking of Wheeled Mobile Robot in Presence of Uncertainties", J. Control Sci. Eng. 2016,
doi:10.1155/2016/7915375.  The control law is in :mod:`ismc_controller.core.control_law`; the
ROS-free core imports neither rclpy nor message packages (``*_node.py`` modules are the ROS
adapters).
"""

__version__ = '0.1.0'
