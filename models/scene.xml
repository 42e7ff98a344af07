<!-- The arm over a writing surface, with light and cameras. -->
<mujoco model="arm scene">
  <include file="arm.xml"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.9 0.9 0.9 1"/>
  </visual>

  <asset>
    <material name="paper" rgba="0.85 0.85 0.82 1" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="overhead" pos="0 0.3 1.5" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
    <geom name="surface" type="plane" pos="0 0.4 -0.04" size="1.2 1.2 0.01" material="paper"
          contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0.385 0.42" xyaxes="1 0 0 0 1 0" fovy="30"/>
    <camera name="oblique" pos="0 0.02 0.38" xyaxes="1 0 0 0 0.7071 0.7071" fovy="45"/>
    <!-- Looks straight down; the renderer moves it over each movement's teaching trajectory to frame it. -->
    <camera name="paper" pos="0 0.4 0.5" xyaxes="1 0 0 0 1 0" fovy="30"/>
  </worldbody>
</mujoco>
