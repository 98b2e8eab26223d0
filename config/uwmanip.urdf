<?xml version="1.0"?>
<!--
  uwmanip: the 2-DOF underwater manipulator of Liu et al. (TDE-NRLSMC), with its gripper.

  The one description of the arm: the mock's plant and every node's position, velocity and
  torque limits default from it (uwmanip_control/core/arm_description.py parses it, and
  test/test_arm_description.py holds the plant, the limits and this file equal).

  Frames: the root is the arm's own, arm_base_link (x forward, z up), so the arm mounts on
  a vehicle whose body frame is base_link (REP-105) by one static transform, base_link ->
  arm_base_link (doc/vehicle.md); at q = 0 both links hang straight down (-z).
  Both joints turn about -y, so a positive angle swings the link forward (+x) and up, and
  q2 is link 2's angle relative to link 1 (the paper's Figure 1 convention).

  Links (Tables 1 and 2): link 1 is 0.3 m (D-H a1 = 300 mm), 10 kg; link 2 is 7 kg and
  0.2405 m (from Table 2's inertia about its joint, 0.135 = m l^2 / 3).  Table 2's Ixx = Iyy
  are read as inertias about the joint axis; URDF wants them about the centre of mass at
  mid-length: I_c = I_joint - m (l/2)^2 = 0.111 and 0.03378 kg m^2.  Izz (about the link's
  own axis) is Table 2's.  The links are 0.127 m tubes (the diameter that makes the wet
  holding torque match the paper's Section 4.2, see plant.py).

  Limits: effort = the FHA-14C-100 / FHA-11C-100 peaks (28 / 11 N m), velocity = their
  58 r/min (6.0737 rad/s).  The paper gives no workspace, so the position limits are
  conservative values (+-1.9 rad shoulder, +-2.4 rad elbow): the driver and the servo
  firmware refuse torque that pushes a joint past them.  The safety_controller's soft
  limits, 0.15 rad inside, are where the controller's soft-limit band starts and the range
  a reference may use; k_position [1/s] and k_velocity [N m s/rad] are its gains.  Measure
  your vehicle (hull, cameras, thrusters) and tighten them before the first wet run.
  The mock's mechanical hard stops sit 0.15 rad beyond the position limits.

  The gripper (RSF-11B-100) opens over 0..1.5 rad (the driver's gripper_open / gripper_closed)
  and is commanded by position; its mass is not in Table 2 and the plant lumps it into link
  2, so its link carries no inertia here.  Its effort limit (5 N m) is not used by any node:
  the RSF-11B's peak torque is unconfirmed.
-->
<robot name="uwmanip">
  <link name="arm_base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="arm_base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.9" upper="1.9" effort="28.0" velocity="6.0737"/>
    <safety_controller soft_lower_limit="-1.75" soft_upper_limit="1.75" k_position="10.0"
                       k_velocity="20.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.111" iyy="0.111" izz="0.0156" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0635" length="0.3"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0635" length="0.3"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.4" upper="2.4" effort="11.0" velocity="6.0737"/>
    <safety_controller soft_lower_limit="-2.25" soft_upper_limit="2.25" k_position="10.0"
                       k_velocity="20.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.12025" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.0337795625" iyy="0.0337795625" izz="0.0047" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.12025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0635" length="0.2405"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.12025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0635" length="0.2405"/></geometry>
    </collision>
  </link>

  <joint name="gripper_joint" type="revolute">
    <parent link="link2"/>
    <child link="gripper"/>
    <origin xyz="0 0 -0.2405" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.5" effort="5.0" velocity="1.0"/>
  </joint>

  <link name="gripper">
    <visual>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.08 0.04 0.08"/></geometry>
    </visual>
  </link>
</robot>
