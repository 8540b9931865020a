<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mls</name>
  <version>0.1.0</version>
  <description>Acquisition and direct georeferencing for a backpack mobile laser scanner
    (Hokuyo UTM-30LX-EW, RTK GNSS + GNSS compass, ADIS16488 IMU, HMC5883L magnetometer, PPS/SCS trigger
    bridge): device drivers and emulators, a GNSS/IMU EKF at 100 Hz, georeferenced PointCloud2 with
    per-point uncertainty, plane-based calibration, evaluation, record and replay.</description>
  <maintainer email="mls@example.org">mls developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pyproj</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <!-- From PyPI on a ROS install (no rosdep keys): rosbags, mcap, mcap-ros2-support, pymap3d, laspy.
       `pip install -r requirements.in` (or the pinned requirements.txt) brings them. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
