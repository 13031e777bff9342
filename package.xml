<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>blimp_learning</name>
  <version>0.1.0</version>
  <description>Online multi-task Gaussian-process learning of a blimp's vertical dynamics with maximum information gain: simulator, learner, LQR controller and MCAP recorder.</description>
  <maintainer email="dev@blimp-learning.invalid">blimp_learning developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every third-party import of blimp_learning/ and blimp_sim/ (test_dependencies.py checks both ways). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- No rosdep key (none known; a missing key fails the whole `rosdep install`), so
       `pip install -r requirements.txt` installs them: control (python-control), mcap, rosbags,
       threadpoolctl (Debian has python3-threadpoolctl, rosdep has no key for it that we know of),
       osqp (the MPC's QP solver).
       Optional, imported only by the demo's live view (its foxglove option): foxglove-sdk (requirements-foxglove.txt, the
       setup.py extra foxglove); a robot with apt ROS runs foxglove_bridge instead.
       Optional, the pip extra "cluster" (requirements-cluster.txt): dask and distributed, for
       the experiments' Dask backend only. -->

  <test_depend>domain_coordinator</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>python3-sklearn</test_depend>
  <!-- Tests without a rosdep key, from `pip install -r requirements-dev.txt`: ruff (the linter
       test_foundation.py runs), mcap-ros2-support (a second MCAP reader), colcon-common-extensions
       (test_colcon.py), websockets (test_foxglove.py's Foxglove WebSocket client). -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
