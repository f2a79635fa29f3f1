<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>furuta_ros</name>
  <version>0.1.0</version>
  <description>
    Simulation, dual adaptive neural-network control (Zabihifar, Yushchenko and Navvabi, 2020),
    recording and analysis of a Furuta (rotary inverted) pendulum.
  </description>
  <maintainer email="maintainers@users.noreply.furutaros.example">furuta_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- What the package imports at run time (rclpy nodes, messages, the launch files). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- The mcap library (recorder, bag reader) has no rosdep key of its own; this key installs
       mcap-ros2-support from PyPI, which requires mcap (>= 1.6 for its 0.6 release). -->
  <exec_depend>mcap-ros2-support</exec_depend>

  <!-- The tests: linters, oracles (sympy, scipy), property tests, an independent bag reader. -->
  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>launch_testing</test_depend>
  <test_depend>launch_testing_ros</test_depend>
  <test_depend>ros2cli</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-sympy</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
