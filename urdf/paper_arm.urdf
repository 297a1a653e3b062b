<?xml version="1.0"?>
<!--
  The 3-joint, 4-link arm of the paper (Fig. 2), in metres.

  Fig. 2 is not in the text we have, so this is our reading of it, written down so that it can be
  checked and changed:

  * The paper's frame is y-up: joint 1 "rotates about the y-axis" is a base yaw about the vertical
    y axis, and joints 2 and 3 "rotate about the x-axis" are pitch joints (shoulder and elbow) whose
    axis is x when the yaw is zero. This reading also explains the paper's scene: both obstacles,
    (15, -1, -5) cm and (10, -2, -14) cm, lie at the goals' height (y between -4 and 4 cm) on the
    circle swept by the yaw joint, so a reaching motion that turns about y from a home pose at the
    back passes through both of them.
  * L1 = 1.7 cm is a vertical column from the base (origin) to joint 1.
  * L2 = 1.7 cm is a horizontal shoulder offset from joint 1 to joint 2, along the arm's forward
    direction (+z at zero yaw). We put it forward rather than on top of L1 because a column of
    3.4 cm leaves the far, low corner of the grid, (16, -4, +-4) cm, 18.1 cm away from the
    shoulder, beyond the 16.7 cm reach of L3 + L4. With the offset, every one of the 75 grid goals
    lies between 10.3 cm and 15.9 cm from the shoulder: inside the 3.3 to 16.7 cm annulus of
    L3 + L4 with at least 8 mm to spare, and an elbow bend of at least 37 degrees.
  * L3 = 6.7 cm (upper arm) from joint 2 to joint 3, L4 = 10 cm (forearm) from joint 3 to the
    fixed frame `end_effector` at the tip; both along +z at the zero configuration.
  * Sign conventions (right-hand rule): a positive q1 turns the arm from +z towards +x; positive
    q2 and q3 tilt it downwards (towards -y).

  Joint limits keep the elbow on one side (q3 > 0), so inverse kinematics has a single branch
  over the goal grid and the goal-to-joints map that the GPR learns is smooth.
  Collision geometry: cylinders of 3 mm radius along each link. Visual geometry: the same links
  plus spheres at the joints.
-->
<robot name="paper_arm">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link_blue"><color rgba="0.20 0.40 0.80 1"/></material>
  <material name="link_orange"><color rgba="0.95 0.55 0.10 1"/></material>
  <material name="joint_dark"><color rgba="0.15 0.15 0.15 1"/></material>

  <!-- link 1: the base column, L1 = 0.017 m along +y -->
  <link name="link1">
    <inertial>
      <origin xyz="0 0.0085 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.3e-6" ixy="0" ixz="0" iyy="2.3e-7" iyz="0" izz="1.3e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0085 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.005" length="0.017"/></geometry>
      <material name="base_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.0085 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.003" length="0.017"/></geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0.017 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="1.0" velocity="6.0"/>
  </joint>

  <!-- link 2: the shoulder offset, L2 = 0.017 m along +z -->
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.0085"/>
      <mass value="0.03"/>
      <inertia ixx="7.9e-7" ixy="0" ixz="0" iyy="7.9e-7" iyz="0" izz="1.4e-7"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0055"/></geometry>
      <material name="joint_dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0085" rpy="0 0 0"/>
      <geometry><cylinder radius="0.004" length="0.017"/></geometry>
      <material name="base_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0085" rpy="0 0 0"/>
      <geometry><cylinder radius="0.003" length="0.017"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.017" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0" upper="2.0" effort="1.0" velocity="6.0"/>
  </joint>

  <!-- link 3: the upper arm, L3 = 0.067 m along +z -->
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.0335"/>
      <mass value="0.06"/>
      <inertia ixx="2.3e-5" ixy="0" ixz="0" iyy="2.3e-5" iyz="0" izz="2.7e-7"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.005"/></geometry>
      <material name="joint_dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.0335" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0035" length="0.067"/></geometry>
      <material name="link_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0335" rpy="0 0 0"/>
      <geometry><cylinder radius="0.003" length="0.067"/></geometry>
    </collision>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.067" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.05" upper="2.8" effort="1.0" velocity="6.0"/>
  </joint>

  <!-- link 4: the forearm, L4 = 0.10 m along +z -->
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="0.08"/>
      <inertia ixx="6.7e-5" ixy="0" ixz="0" iyy="6.7e-5" iyz="0" izz="3.6e-7"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0045"/></geometry>
      <material name="joint_dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.003" length="0.10"/></geometry>
      <material name="link_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.003" length="0.10"/></geometry>
    </collision>
  </link>

  <joint name="end_effector_joint" type="fixed">
    <parent link="link4"/>
    <child link="end_effector"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
  <link name="end_effector">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.004"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>
</robot>
