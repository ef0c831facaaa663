<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flexjoint_ros</name>
  <version>0.1.0</version>
  <description>
    Simulation, cascade control and non-linear high-gain observation of a 2-axis
    flexible-joint SCARA robot during machining, as a ROS 2 node graph with
    MCAP rosbag2 recording and offline replay.
  </description>

  <maintainer email="dev@example.com">flexjoint_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <!-- flexjoint certs (tools/certs.py): the openssl command makes the run CA -->
  <exec_depend>openssl</exec_depend>
  <!-- launch/flexjoint.launch.py only (not needed by `flexjoint run`) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- bag/_mcap.py: the MCAP chunk codecs (mcap's own dependencies) -->
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <!-- No rosdep key for these: pip-installed keys (rosdep's "-pip" convention), or
       `pip install rosbags mcap mcap-ros2-support` as the README says. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <!-- tools/live_view.py: the Foxglove WebSocket server of the live view -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <!-- The linters are run through ruff, configured like ament_flake8 and ament_pep257. -->
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <!-- test/bag/test_bag_roundtrip.py only: an independent decoder of our bags -->
  <test_depend>python3-mcap-ros2-support-pip</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- test/bag/test_bag_doctor.py: pymcap-cli doctor, an independent MCAP checker -->
  <test_depend>python3-pymcap-cli-pip</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>
  <!-- test/ros/test_live_view.py: a WebSocket client of the live view -->
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
