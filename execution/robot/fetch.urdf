<?xml version="1.0"?>
<!--
  goalscene's own Fetch description, written from the joint table of the public fetch_description
  (fetch_ros, melodic 0.8.3; see /work/shared/reference/fetch-robot.md). Collision geometry is
  primitive shapes only (boxes, cylinders, capsules); the official meshes are not shipped.
  version="1.2" is needed for Pinocchio to parse <capsule>.
  Deviations from the official file, on purpose: the three continuous roll joints are revolute with
  limits +-pi (arm_with_torso is then a plain 8-vector); the bellows, wheels, laser and estop are not
  modelled; the two fingers are independent prismatic joints (drive them together).
-->
<robot name="fetch" version="1.2">
  <link name="base_link">
    <collision>
      <origin xyz="0 0 0.1795" rpy="0 0 0"/>
      <geometry><cylinder radius="0.288" length="0.359"/></geometry>
    </collision>
  </link>

  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <origin xyz="-0.086875 0 0.37743" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.38615" effort="450" velocity="0.1"/>
  </joint>
  <link name="torso_lift_link">
    <!-- the column, and the shoulder-mount block apart (one box over both flags the tuck pose).
         The block is smaller than the reference's bounds (x ..0.17, y +-0.10, z 0.10..0.40): the
         tucked arm folds around it as a U at x ~0.15, |y| ~0.14, z 0.06..0.35, so with capsules of
         radius 0.055 those bounds would flag the tuck pose; x 0.05..0.15, y +-0.06, z 0.14..0.30
         leaves 16 mm to shoulder_lift in the tuck pose. -->
    <collision>
      <origin xyz="-0.0675 0 0.315" rpy="0 0 0"/>
      <geometry><box size="0.235 0.34 0.57"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.10 0 0.22" rpy="0 0 0"/>
      <geometry><box size="0.10 0.12 0.16"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="shoulder_pan_link"/>
    <origin xyz="0.119525 0 0.34858" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6056" upper="1.6056" effort="33.82" velocity="1.256"/>
  </joint>
  <link name="shoulder_pan_link">
    <collision>
      <origin xyz="0.063 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.055" length="0.120"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_pan_link"/>
    <child link="shoulder_lift_link"/>
    <origin xyz="0.117 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.221" upper="1.518" effort="131.76" velocity="1.454"/>
  </joint>
  <link name="shoulder_lift_link">
    <collision>
      <origin xyz="0.056 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.055" length="0.122"/></geometry>
    </collision>
  </link>

  <joint name="upperarm_roll_joint" type="revolute">
    <parent link="shoulder_lift_link"/>
    <child link="upperarm_roll_link"/>
    <origin xyz="0.219 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="76.94" velocity="1.571"/>
  </joint>
  <link name="upperarm_roll_link">
    <collision>
      <origin xyz="0.0685 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.055" length="0.123"/></geometry>
    </collision>
  </link>

  <joint name="elbow_flex_joint" type="revolute">
    <parent link="upperarm_roll_link"/>
    <child link="elbow_flex_link"/>
    <origin xyz="0.133 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.251" upper="2.251" effort="66.18" velocity="1.521"/>
  </joint>
  <link name="elbow_flex_link">
    <collision>
      <origin xyz="0.057 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.055" length="0.108"/></geometry>
    </collision>
  </link>

  <joint name="forearm_roll_joint" type="revolute">
    <parent link="elbow_flex_link"/>
    <child link="forearm_roll_link"/>
    <origin xyz="0.197 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="29.35" velocity="1.571"/>
  </joint>
  <link name="forearm_roll_link">
    <collision>
      <origin xyz="0.0725 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.055" length="0.099"/></geometry>
    </collision>
  </link>

  <joint name="wrist_flex_joint" type="revolute">
    <parent link="forearm_roll_link"/>
    <child link="wrist_flex_link"/>
    <origin xyz="0.1245 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.16" upper="2.16" effort="25.7" velocity="2.268"/>
  </joint>
  <link name="wrist_flex_link">
    <collision>
      <origin xyz="0.0325 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.055" length="0.059"/></geometry>
    </collision>
  </link>

  <joint name="wrist_roll_joint" type="revolute">
    <parent link="wrist_flex_link"/>
    <child link="wrist_roll_link"/>
    <origin xyz="0.1385 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="7.36" velocity="2.268"/>
  </joint>
  <link name="wrist_roll_link">
    <collision>
      <origin xyz="-0.0015 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.043"/></geometry>
    </collision>
  </link>

  <!-- gripper_link's origin is the tool-centre frame, between the finger pads -->
  <joint name="gripper_axis" type="fixed">
    <parent link="wrist_roll_link"/>
    <child link="gripper_link"/>
    <origin xyz="0.16645 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_link">
    <collision>
      <origin xyz="-0.093 0 0" rpy="0 0 0"/>
      <geometry><box size="0.122 0.126 0.08"/></geometry>
    </collision>
  </link>

  <!-- each pad's inner face sits at |y| = joint value, so the opening is twice the joint value -->
  <joint name="r_gripper_finger_joint" type="prismatic">
    <parent link="gripper_link"/>
    <child link="r_gripper_finger_link"/>
    <origin xyz="0 0.015425 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.05" effort="60" velocity="0.05"/>
  </joint>
  <link name="r_gripper_finger_link">
    <collision>
      <origin xyz="0 -0.008275 0" rpy="0 0 0"/>
      <geometry><box size="0.060 0.0143 0.0263"/></geometry>
    </collision>
  </link>

  <joint name="l_gripper_finger_joint" type="prismatic">
    <parent link="gripper_link"/>
    <child link="l_gripper_finger_link"/>
    <origin xyz="0 -0.015425 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.05" effort="60" velocity="0.05"/>
  </joint>
  <link name="l_gripper_finger_link">
    <collision>
      <origin xyz="0 0.008275 0" rpy="0 0 0"/>
      <geometry><box size="0.060 0.0143 0.0263"/></geometry>
    </collision>
  </link>

  <joint name="head_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="head_pan_link"/>
    <origin xyz="0.053125 0 0.603001" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.57" upper="1.57" effort="0.32" velocity="1.57"/>
  </joint>
  <link name="head_pan_link">
    <collision>
      <origin xyz="0.0365 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.323 0.286 0.07"/></geometry>
    </collision>
  </link>

  <joint name="head_tilt_joint" type="revolute">
    <parent link="head_pan_link"/>
    <child link="head_tilt_link"/>
    <origin xyz="0.14253 0 0.057999" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.76" upper="1.45" effort="0.68" velocity="1.57"/>
  </joint>
  <link name="head_tilt_link">
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><box size="0.11 0.21 0.11"/></geometry>
    </collision>
  </link>

  <joint name="head_camera_joint" type="fixed">
    <parent link="head_tilt_link"/>
    <child link="head_camera_link"/>
    <origin xyz="0.055 0 0.0225" rpy="0 0 0"/>
  </joint>
  <link name="head_camera_link"/>

  <joint name="head_camera_rgb_joint" type="fixed">
    <parent link="head_camera_link"/>
    <child link="head_camera_rgb_frame"/>
    <origin xyz="0 0.02 0" rpy="0 0 0"/>
  </joint>
  <link name="head_camera_rgb_frame"/>

  <joint name="head_camera_rgb_optical_joint" type="fixed">
    <parent link="head_camera_rgb_frame"/>
    <child link="head_camera_rgb_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="head_camera_rgb_optical_frame"/>

  <joint name="head_camera_depth_joint" type="fixed">
    <parent link="head_camera_link"/>
    <child link="head_camera_depth_frame"/>
    <origin xyz="0 0.045 0" rpy="0 0 0"/>
  </joint>
  <link name="head_camera_depth_frame"/>

  <joint name="head_camera_depth_optical_joint" type="fixed">
    <parent link="head_camera_depth_frame"/>
    <child link="head_camera_depth_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="head_camera_depth_optical_frame"/>
</robot>
