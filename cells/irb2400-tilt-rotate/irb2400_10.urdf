<?xml version="1.0"?>
<!-- ABB IRB 2400-10 for fiberpost, written from the OPW parameters in
     ../irb2400-mandrel.toml (a1 100, a2 -135, b 0, c1 615, c2 705, c3 755,
     c4 85 mm; offsets 0 0 -90 0 0 0 deg; signs all +1). Joint values are ABB
     axis values: the A3 offset is the rotation of the a3 joint origin.
     Limits: ABB data (ranges, speeds). Collision geometry: conservative
     cylinders and a sphere enclosing each link (no drawings at hand). -->
<robot name="irb2400_10">
  <link name="base_link"/>
  <link name="link_1">
    <collision><origin xyz="0.05 0 0.33" rpy="0 0 0"/><geometry><cylinder radius="0.2" length="0.5"/></geometry></collision>
  </link>
  <link name="link_2">
    <collision><origin xyz="0 0 0.35" rpy="0 0 0"/><geometry><cylinder radius="0.11" length="0.7"/></geometry></collision>
  </link>
  <link name="link_3">
    <collision><origin xyz="-0.07 0 0.4" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.7"/></geometry></collision>
  </link>
  <link name="link_4"/>
  <link name="link_5">
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.08"/></geometry></collision>
  </link>
  <link name="link_6"/>
  <link name="flange"/>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0" velocity="2.618"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.1 0 0.615" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7453292519943295" upper="1.9198621771937625" effort="0" velocity="2.618"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.705" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.0471975511965976" upper="1.1344640137963142" effort="0" velocity="2.618"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="-0.135 0 0.755" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.490658503988659" upper="3.490658503988659" effort="0" velocity="6.2832"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="0" velocity="6.2832"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.981317007977318" upper="6.981317007977318" effort="0" velocity="7.854"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0.085" rpy="0 0 0"/>
  </joint>
</robot>
