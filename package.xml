<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ismc_controller</name>
  <version>0.1.0</version>
  <description>
    Integral sliding mode trajectory-tracking controller for a unicycle robot
    (Bessas, Benalia and Boudjema, 2016), with a ROS-free core, thin rclpy nodes,
    a simulated plant (sim_plant) and MCAP bag recording and analysis.
  </description>
  <maintainer email="ismc_controller@users.noreply.github.com">ismc_controller maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Runtime: ROS 2 client library and the message packages the nodes use. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <!-- Runtime: the ROS-free core. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <!--
    Bag recording and analysis also use the PyPI packages `mcap`, `mcap-ros2-support` and
    `rosbags` (pinned in requirements.txt). They are deliberately not declared here: no rosdep
    key for them was found in ros/rosdistro rosdep/python.yaml (checked 2025 revisions: there is
    no python3-mcap*, mcap-* or python-mcap* key), and an undefined key makes
    `rosdep install` fail for the whole workspace. Install them with
    `pip install -r requirements.txt`. If a key is added upstream, declare it here, e.g.
    <exec_depend>python3-mcap-pip</exec_depend>.
    The same holds for `ismc_sweep`'s `dask`, `distributed` and `pyarrow` (pinned in
    requirements.txt): no rosdep key for them could be confirmed, so they are not declared.
    The live view (ismc_foxglove) uses the PyPI package `foxglove-sdk` the same way (pinned in
    requirements.txt, installed with pip; a rosdep key for it was not looked for).
  -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
    <!-- The documentation (docs/, a Sphinx + MyST project) as rosdoc2 builds it. -->
    <rosdoc2>docs/rosdoc2.yaml</rosdoc2>
  </export>
</package>
