<!-- The arm over a writing surface, with light and cameras. -->
<mujoco model="arm scene">
  <include file="arm.xml"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
    <rgba haze="0.9 0.9 0.9 1"/>
  </visual>

  <asset>
    <material name="paper" rgba="0.96 0.96 0.93 1" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="overhead" pos="0 0.3 1.5" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="surface" type="plane" pos="0 0.35 -0.04" size="0.5 0.4 0.01" material="paper"
          contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0.40 0.75" xyaxes="1 0 0 0 1 0" fovy="30"/>
    <camera name="oblique" pos="0 -0.35 0.75" xyaxes="1 0 0 0 0.7 0.7" fovy="40"/>
  </worldbody>
</mujoco>
