<?xml version="1.0"?>
<!-- generated from the base configuration by cob_icm_controller.core.description.urdf_text -->
<robot name="cob3_base">
  <material name="body"><color rgba="0.55 0.6 0.65 1"/></material>
  <material name="caster"><color rgba="0.25 0.25 0.25 1"/></material>
  <material name="wheel"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="base_link"/>
  <link name="base_body_link">
    <visual>
      <origin xyz="0.0 0.0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.56 0.46 0.12"/></geometry>
      <material name="body"/>
    </visual>
  </link>
  <joint name="base_body_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base_body_link"/>
    <origin xyz="0.0 0.0 0.075" rpy="0 0 0"/>
  </joint>
  <link name="fl_caster_rotation_link">
    <visual>
      <origin xyz="0.0 0.0 0.0375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.075"/></geometry>
      <material name="caster"/>
    </visual>
  </link>
  <joint name="fl_caster_rotation_joint" type="continuous">
    <parent link="base_link"/>
    <child link="fl_caster_rotation_link"/>
    <origin xyz="0.235 0.185 0.075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="100.0" velocity="24.4"/>
  </joint>
  <link name="fl_caster_r_wheel_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.04"/></geometry>
      <material name="wheel"/>
    </visual>
  </link>
  <joint name="fl_caster_r_wheel_joint" type="continuous">
    <parent link="fl_caster_rotation_link"/>
    <child link="fl_caster_r_wheel_link"/>
    <origin xyz="0.0 0.022 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="100.0" velocity="12.267"/>
  </joint>
  <link name="bl_caster_rotation_link">
    <visual>
      <origin xyz="0.0 0.0 0.0375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.075"/></geometry>
      <material name="caster"/>
    </visual>
  </link>
  <joint name="bl_caster_rotation_joint" type="continuous">
    <parent link="base_link"/>
    <child link="bl_caster_rotation_link"/>
    <origin xyz="-0.235 0.185 0.075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="100.0" velocity="24.4"/>
  </joint>
  <link name="bl_caster_r_wheel_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.04"/></geometry>
      <material name="wheel"/>
    </visual>
  </link>
  <joint name="bl_caster_r_wheel_joint" type="continuous">
    <parent link="bl_caster_rotation_link"/>
    <child link="bl_caster_r_wheel_link"/>
    <origin xyz="0.0 0.022 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="100.0" velocity="12.267"/>
  </joint>
  <link name="br_caster_rotation_link">
    <visual>
      <origin xyz="0.0 0.0 0.0375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.075"/></geometry>
      <material name="caster"/>
    </visual>
  </link>
  <joint name="br_caster_rotation_joint" type="continuous">
    <parent link="base_link"/>
    <child link="br_caster_rotation_link"/>
    <origin xyz="-0.235 -0.185 0.075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="100.0" velocity="24.4"/>
  </joint>
  <link name="br_caster_r_wheel_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.04"/></geometry>
      <material name="wheel"/>
    </visual>
  </link>
  <joint name="br_caster_r_wheel_joint" type="continuous">
    <parent link="br_caster_rotation_link"/>
    <child link="br_caster_r_wheel_link"/>
    <origin xyz="0.0 0.022 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="100.0" velocity="12.267"/>
  </joint>
  <link name="fr_caster_rotation_link">
    <visual>
      <origin xyz="0.0 0.0 0.0375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.075"/></geometry>
      <material name="caster"/>
    </visual>
  </link>
  <joint name="fr_caster_rotation_joint" type="continuous">
    <parent link="base_link"/>
    <child link="fr_caster_rotation_link"/>
    <origin xyz="0.235 -0.185 0.075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="100.0" velocity="24.4"/>
  </joint>
  <link name="fr_caster_r_wheel_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.04"/></geometry>
      <material name="wheel"/>
    </visual>
  </link>
  <joint name="fr_caster_r_wheel_joint" type="continuous">
    <parent link="fr_caster_rotation_link"/>
    <child link="fr_caster_r_wheel_link"/>
    <origin xyz="0.0 0.022 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="100.0" velocity="12.267"/>
  </joint>
</robot>
