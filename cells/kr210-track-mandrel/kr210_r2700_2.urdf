<?xml version="1.0"?>
<!-- KUKA KR 210 R2700-2 for fiberpost, written from the OPW parameters in
     ../kr210-mandrel.toml (a1 330, a2 -115, b 0, c1 645, c2 1150, c3 1220,
     c4 215 mm; offsets 0 -90 0 0 0 0 deg; signs -1 1 1 -1 1 -1). Joint values
     are KUKA axis values: the sign corrections are the axis directions and the
     A2 offset is the rotation of the a2 joint origin. Limits: KUKA data.
     Collision geometry: conservative cylinders and a sphere enclosing each link
     (no drawings at hand): turret r 320 mm, upper arm r 180 mm over its 1150 mm,
     forearm r 140 mm over 900 mm from the elbow, ending 200 mm before the wrist centre, where the wrist
     sphere r 130 mm at the wrist centre takes over (a forearm cylinder reaching the wrist would swallow the
     A5 housing and forbid the placement head's legitimate A5 range). -->
<robot name="kr210_r2700_2">
  <link name="base_link"/>
  <link name="link_1">
    <collision><origin xyz="0.15 0 0.35" rpy="0 0 0"/><geometry><cylinder radius="0.32" length="0.55"/></geometry></collision>
  </link>
  <link name="link_2">
    <collision><origin xyz="0 0 0.575" rpy="0 0 0"/><geometry><cylinder radius="0.18" length="1.15"/></geometry></collision>
  </link>
  <link name="link_3">
    <collision><origin xyz="-0.06 0 0.57" rpy="0 0 0"/><geometry><cylinder radius="0.14" length="0.9"/></geometry></collision>
  </link>
  <link name="link_4"/>
  <link name="link_5">
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.13"/></geometry></collision>
  </link>
  <link name="link_6"/>
  <link name="flange"/>
  <joint name="a1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.2288591161895095" upper="3.2288591161895095" effort="0" velocity="2.0385"/>
  </joint>
  <joint name="a2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.33 0 0.645" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.443460952792061" upper="-0.08726646259971647" effort="0" velocity="1.9443"/>
  </joint>
  <joint name="a3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 1.15" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.9321531433504737" effort="0" velocity="1.9548"/>
  </joint>
  <joint name="a4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="-0.115 0 1.22" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-6.1086523819801535" upper="6.1086523819801535" effort="0" velocity="3.1241"/>
  </joint>
  <joint name="a5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1816615649929116" upper="2.1816615649929116" effort="0" velocity="3.0020"/>
  </joint>
  <joint name="a6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-6.1086523819801535" upper="6.1086523819801535" effort="0" velocity="3.8397"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0.215" rpy="0 0 0"/>
  </joint>
</robot>
