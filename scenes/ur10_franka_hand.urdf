<?xml version="1.0"?>
<!--
  UR10 (CB series) with a Franka-style parallel hand, an eye-in-hand camera and a grip site.
  Written for monopick from the published UR10 kinematics (ur_description names and joint origins)
  and the Franka hand's published dimensions. Primitive geometry only (cylinders, boxes, spheres),
  so the same file feeds Newton's URDF importer, pytorch-kinematics and monopick's ray caster.

  Frames worth knowing:
    base_link      robot base, z up; the environment mounts it on a stand.
    ee_link        tool flange, x out of the flange (ur_description convention).
    panda_hand     Franka hand, z along the fingers, fingers slide along +-y.
    grip_site      grip centre (the CPE), 0.1025 m beyond the hand origin along its z.
    *_fingertip    finger tip points used by the reward (P_c, P_d in the paper).
    camera_link    eye-in-hand camera. It looks along its own -z axis with +y up and +x right
                   (the USD / OpenGL camera convention, as Newton's SensorCamera uses).
                   Mounted on wrist_3_link: mount offset (-0.2403, -0.0087, 0.04259) m and
                   rpy (-pi/2, 0, 1.26536) from the authors' task give a frame that looks along
                   its +x with +z up; camera_link is that frame turned so its -z looks along +x.
-->
<robot name="ur10_franka_hand">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.02"/><mass value="4.0"/>
      <inertia ixx="0.0061" ixy="0" ixz="0" iyy="0.0061" iyz="0" izz="0.0113"/></inertial>
    <visual><origin xyz="0 0 0.019"/><geometry><cylinder radius="0.075" length="0.038"/></geometry></visual>
    <collision><origin xyz="0 0 0.019"/><geometry><cylinder radius="0.075" length="0.038"/></geometry></collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.1273" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="330" velocity="2.16"/>
  </joint>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0 0"/><mass value="7.778"/>
      <inertia ixx="0.0314" ixy="0" ixz="0" iyy="0.0314" iyz="0" izz="0.0219"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><cylinder radius="0.075" length="0.178"/></geometry></visual>
    <collision><origin xyz="0 0 0"/><geometry><cylinder radius="0.075" length="0.178"/></geometry></collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0.220941 0" rpy="0 1.570796 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.283185" upper="6.283185" effort="330" velocity="2.16"/>
  </joint>
  <link name="upper_arm_link">
    <inertial><origin xyz="0 0 0.306"/><mass value="12.93"/>
      <inertia ixx="0.4218" ixy="0" ixz="0" iyy="0.4218" iyz="0" izz="0.0364"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><cylinder radius="0.075" length="0.2"/></geometry></visual>
    <visual><origin xyz="0 -0.045 0.306"/><geometry><cylinder radius="0.06" length="0.5"/></geometry></visual>
    <collision><origin xyz="0 -0.045 0.306"/><geometry><cylinder radius="0.06" length="0.5"/></geometry></collision>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="0 -0.1719 0.612" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.141593" upper="3.141593" effort="150" velocity="3.15"/>
  </joint>
  <link name="forearm_link">
    <inertial><origin xyz="0 0 0.286"/><mass value="3.87"/>
      <inertia ixx="0.1111" ixy="0" ixz="0" iyy="0.1111" iyz="0" izz="0.0109"/></inertial>
    <visual><origin xyz="0 0.03 0" rpy="1.570796 0 0"/><geometry><cylinder radius="0.06" length="0.17"/></geometry></visual>
    <visual><origin xyz="0 0 0.29"/><geometry><cylinder radius="0.045" length="0.46"/></geometry></visual>
    <collision><origin xyz="0 0 0.29"/><geometry><cylinder radius="0.045" length="0.46"/></geometry></collision>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="0 0 0.5723" rpy="0 1.570796 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.283185" upper="6.283185" effort="54" velocity="3.2"/>
  </joint>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 0.06 0"/><mass value="1.96"/>
      <inertia ixx="0.0051" ixy="0" ixz="0" iyy="0.0020" iyz="0" izz="0.0051"/></inertial>
    <visual><origin xyz="0 0.06 0" rpy="1.570796 0 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></visual>
    <collision><origin xyz="0 0.06 0" rpy="1.570796 0 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></collision>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0.1149 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="54" velocity="3.2"/>
  </joint>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0 0.06"/><mass value="1.96"/>
      <inertia ixx="0.0051" ixy="0" ixz="0" iyy="0.0051" iyz="0" izz="0.0020"/></inertial>
    <visual><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></visual>
    <collision><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></collision>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0 0.1157" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.283185" upper="6.283185" effort="54" velocity="3.2"/>
  </joint>
  <link name="wrist_3_link">
    <inertial><origin xyz="0 0.07 0"/><mass value="0.202"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0 0.07 0" rpy="1.570796 0 0"/><geometry><cylinder radius="0.045" length="0.044"/></geometry></visual>
    <collision><origin xyz="0 0.07 0" rpy="1.570796 0 0"/><geometry><cylinder radius="0.045" length="0.044"/></geometry></collision>
  </link>

  <joint name="ee_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="ee_link"/>
    <origin xyz="0 0.0922 0" rpy="0 0 1.570796"/>
  </joint>
  <link name="ee_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>

  <joint name="hand_fixed_joint" type="fixed">
    <parent link="ee_link"/><child link="panda_hand"/>
    <origin xyz="0 0 0" rpy="0 1.570796 0"/>
  </joint>
  <link name="panda_hand">
    <inertial><origin xyz="0 0 0.03"/><mass value="0.73"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0025"/></inertial>
    <visual><origin xyz="0 0 0.011"/><geometry><cylinder radius="0.035" length="0.022"/></geometry></visual>
    <visual><origin xyz="0 0 0.04"/><geometry><box size="0.04 0.2 0.036"/></geometry></visual>
    <collision><origin xyz="0 0 0.04"/><geometry><box size="0.04 0.2 0.036"/></geometry></collision>
  </link>

  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_hand"/><child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
  <link name="panda_leftfinger">
    <inertial><origin xyz="0 0.01 0.027"/><mass value="0.015"/>
      <inertia ixx="4e-6" ixy="0" ixz="0" iyy="4e-6" iyz="0" izz="1e-6"/></inertial>
    <visual><origin xyz="0 0.008 0.027"/><geometry><box size="0.02 0.016 0.054"/></geometry></visual>
    <collision><origin xyz="0 0.008 0.027"/><geometry><box size="0.02 0.016 0.054"/></geometry></collision>
  </link>
  <joint name="panda_leftfinger_tip_joint" type="fixed">
    <parent link="panda_leftfinger"/><child link="panda_leftfinger_tip"/>
    <origin xyz="0 0 0.044" rpy="0 0 0"/>
  </joint>
  <link name="panda_leftfinger_tip">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>

  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_hand"/><child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
  <link name="panda_rightfinger">
    <inertial><origin xyz="0 -0.01 0.027"/><mass value="0.015"/>
      <inertia ixx="4e-6" ixy="0" ixz="0" iyy="4e-6" iyz="0" izz="1e-6"/></inertial>
    <visual><origin xyz="0 -0.008 0.027"/><geometry><box size="0.02 0.016 0.054"/></geometry></visual>
    <collision><origin xyz="0 -0.008 0.027"/><geometry><box size="0.02 0.016 0.054"/></geometry></collision>
  </link>
  <joint name="panda_rightfinger_tip_joint" type="fixed">
    <parent link="panda_rightfinger"/><child link="panda_rightfinger_tip"/>
    <origin xyz="0 0 0.044" rpy="0 0 0"/>
  </joint>
  <link name="panda_rightfinger_tip">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>

  <joint name="grip_site_joint" type="fixed">
    <parent link="panda_hand"/><child link="grip_site"/>
    <origin xyz="0 0 0.1025" rpy="0 0 0"/>
  </joint>
  <link name="grip_site">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>

  <joint name="camera_mount_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="camera_mount"/>
    <origin xyz="-0.2403 -0.0087 0.04259" rpy="-1.570796 0 1.26536"/>
  </joint>
  <link name="camera_mount">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera_mount"/><child link="camera_link"/>
    <origin xyz="0 0 0" rpy="1.570796 0 -1.570796"/>
  </joint>
  <link name="camera_link">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
</robot>
