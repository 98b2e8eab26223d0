# The rosdep keys package.xml may name, as rosdistro resolves them: extracted from
# https://github.com/ros/rosdistro at commit 8468e88ccd523427f9131e39d2af0938f1c298b2
# (2026-08-22), rosdep/python.yaml (the python3-* keys: the apt packages rosdep installs)
# and jazzy/distribution.yaml (the release repository of each ROS package key).
# Refresh: take the same entries from a newer checkout, and the commit and date above.
python:
  python3-hypothesis: {debian: [python3-hypothesis], ubuntu: [python3-hypothesis]}
  python3-numpy: {debian: [python3-numpy], ubuntu: [python3-numpy]}
  python3-pytest: {debian: [python3-pytest], ubuntu: [python3-pytest]}
  python3-serial: {debian: [python3-serial], ubuntu: [python3-serial]}
  python3-yaml: {debian: [python3-yaml], ubuntu: [python3-yaml]}
  # For the record: pip-only, so never an exec_depend (the build farm cannot release it,
  # and rosdep install stops at Ubuntu 24.04's externally-managed environment).
  python3-rosbags-pip: {debian: {pip: {packages: [rosbags]}}, ubuntu: {pip: {packages: [rosbags]}}}
jazzy:
  ament_flake8: ament_lint
  ament_index_python: ament_index
  ament_pep257: ament_lint
  builtin_interfaces: rcl_interfaces
  diagnostic_msgs: common_interfaces
  geometry_msgs: common_interfaces
  launch: launch
  launch_ros: launch_ros
  rcl_interfaces: rcl_interfaces
  rclpy: rclpy
  rosgraph_msgs: rcl_interfaces
  sensor_msgs: common_interfaces
  std_msgs: common_interfaces
  std_srvs: common_interfaces
  trajectory_msgs: common_interfaces
