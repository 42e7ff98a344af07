<!-- Two-link planar human arm in the horizontal plane (no gravity).
     Segment numbers: Uno, Kawato & Suzuki (1989). Joint viscosity B and
     stiffness K are full symmetric 2x2 matrices; their off-diagonal terms
     live in the fixed tendon `biarticular` (coef 1 on both joints adds
     k * [[1, 1], [1, 1]]), so joint stiffness/damping hold K_ii - K_12 and
     B_ii - B_12. See models/README.md for the parameter table. -->
<mujoco model="arm">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <!-- 4 ms RK4: the pen at the 20 ms teaching samples is within 2 um of a 32x finer
       step on whole letters (see models/README.md). -->
  <option timestep="0.004" integrator="RK4" gravity="0 0 0">
    <!-- The arm has no contacts, limits or equality constraints: skipping the
         constraint stage changes no number and saves a tenth of a step. -->
    <flag contact="disable" constraint="disable"/>
  </option>

  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1" armature="0" frictionloss="0"/>
      <geom type="capsule" contype="0" conaffinity="0" density="0"/>
      <motor gear="1" ctrllimited="false"/>
      <default class="visual">
        <geom group="2" rgba="0.85 0.7 0.6 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="upper_arm" childclass="arm">
      <!-- q_rest: pen at (0, 0.40) m, the centre of the writing area. -->
      <joint name="shoulder" stiffness="6" springref="0.5235987756" damping="0.64"/>
      <inertial pos="0.11 0 0" mass="0.9" diaginertia="0.04 0.04 0.065"/>
      <geom name="upper_arm" class="visual" fromto="0 0 0 0.25 0 0" size="0.03"/>
      <body name="forearm" pos="0.25 0 0">
        <joint name="elbow" stiffness="4" springref="1.7141438957" damping="0.72"/>
        <inertial pos="0.15 0 0" mass="1.1" diaginertia="0.06 0.06 0.1"/>
        <geom name="forearm" class="visual" fromto="0 0 0 0.35 0 0" size="0.025"/>
        <site name="pen" pos="0.35 0 0" size="0.008" rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- Off-diagonal viscoelasticity: B12 = 0.10 N m s/rad, K12 = 4 N m/rad.
         springlength = q_rest(shoulder) + q_rest(elbow). -->
    <fixed name="biarticular" stiffness="4" damping="0.1" springlength="2.2377426713">
      <joint joint="shoulder" coef="1"/>
      <joint joint="elbow" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="shoulder" joint="shoulder" class="arm"/>
    <motor name="elbow" joint="elbow" class="arm"/>
  </actuator>

  <sensor>
    <framepos name="pen_pos" objtype="site" objname="pen"/>
    <actuatorfrc name="shoulder_torque" actuator="shoulder"/>
    <actuatorfrc name="elbow_torque" actuator="elbow"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0.5235987756 1.7141438957"/>
  </keyframe>
</mujoco>
