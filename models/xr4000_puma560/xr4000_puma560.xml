<!-- Nomadic XR4000 base, driven as a unicycle, carrying a Unimation Puma560 arm.
     Every number is accounted for in README.md beside this file. Standard DH convention (Corke/Paul):
     each arm body's frame is the DH frame i-1, its joint turns about the body's z axis, and the child
     body sits at Tz(d_i) Tx(a_i) Rx(alpha_i). -->
<mujoco model="xr4000_puma560">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="xr4000_puma560">
      <joint limited="true"/>
      <geom contype="0" conaffinity="0"/>
      <site group="4" size="0.015" rgba="1 0.3 0.1 1"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
      </default>
      <default class="base_collision">
        <!-- The base collides with the world (contype 1); it does not touch the floor (see README). -->
        <geom group="3" contype="1" conaffinity="1" density="0" friction="0.6 0.005 0.0001"/>
      </default>
      <default class="arm_collision">
        <!-- Arm links touch only obstacles (scene.xml: contype 1, conaffinity 3), not each other or the base. -->
        <geom group="3" contype="2" conaffinity="0" density="0"/>
      </default>
      <default class="base_planar">
        <joint limited="false" damping="0" armature="0"/>
      </default>
      <default class="puma">
        <joint type="hinge" axis="0 0 1"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="xr_body" rgba="0.82 0.82 0.80 1"/>
    <material name="xr_bumper" rgba="0.15 0.15 0.15 1"/>
    <material name="puma_shell" rgba="0.90 0.88 0.80 1"/>
    <material name="puma_dark" rgba="0.25 0.25 0.27 1"/>
    <material name="puma_tool" rgba="0.55 0.57 0.60 1"/>
  </asset>

  <worldbody>
    <!-- Base frame: origin on the floor at the base centre, x along the heading. -->
    <body name="base" childclass="xr4000_puma560">
      <joint name="base_x" class="base_planar" type="slide" axis="1 0 0"/>
      <joint name="base_y" class="base_planar" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" class="base_planar" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0.325" mass="160" diaginertia="10.53 10.53 9.8"/>
      <geom name="base_collision" class="base_collision" type="cylinder" size="0.35 0.32" pos="0 0 0.33"/>
      <geom name="base_body_visual" class="visual" type="cylinder" size="0.35 0.27" pos="0 0 0.37" material="xr_body"/>
      <geom name="base_bumper_visual" class="visual" type="cylinder" size="0.352 0.05" pos="0 0 0.06" material="xr_bumper"/>
      <geom name="base_deck_visual" class="visual" type="cylinder" size="0.34 0.01" pos="0 0 0.64" material="xr_bumper"/>
      <geom name="base_heading_visual" class="visual" type="box" size="0.04 0.10 0.012" pos="0.29 0 0.648" material="puma_tool"/>
      <!-- The shoulder point (deck 0.65 + d1 0.6718) in the base's axes: the workspace sensor's frame. -->
      <site name="shoulder_base" pos="0 0 1.3218"/>

      <!-- Puma560 mounting flange on the deck, DH frame 0. -->
      <body name="link1" pos="0 0 0.65" gravcomp="1">
        <joint name="j1" class="puma" range="-2.792526803190927 2.792526803190927" armature="0.784" damping="5.80"/>
        <inertial pos="0 0 0.336" mass="10" diaginertia="0.35 0.35 0.35"/>
        <geom name="link1_pedestal_visual" class="visual" type="cylinder" size="0.10 0.24" pos="0 0 0.24" material="puma_dark"/>
        <geom name="link1_trunk_visual" class="visual" type="cylinder" size="0.085 0.12" pos="0 0 0.55" material="puma_shell"/>
        <geom name="link1_collision" class="arm_collision" type="cylinder" size="0.10 0.33" pos="0 0 0.33"/>

        <!-- DH frame 1: z along joint 2. Its origin is the shoulder (axes 1 and 2 intersect). -->
        <body name="link2" pos="0 0 0.6718" quat="0.70710678 0.70710678 0 0" gravcomp="1">
          <joint name="j2" class="puma" range="-0.7853981633974483 3.9269908169872414" armature="2.325" damping="9.50"/>
          <inertial pos="0.068 0.006 0.2275" mass="17.4" diaginertia="0.13 0.524 0.539"/>
          <site name="shoulder"/>
          <geom name="link2_hub_visual" class="visual" type="cylinder" size="0.10 0.13" pos="0 0 0.11" material="puma_shell"/>
          <geom name="link2_arm_visual" class="visual" type="box" size="0.24 0.065 0.045" pos="0.20 0 0.235" material="puma_shell"/>
          <geom name="link2_elbow_visual" class="visual" type="cylinder" size="0.07 0.05" pos="0.4318 0 0.235" material="puma_shell"/>
          <geom name="link2_collision" class="arm_collision" type="capsule" size="0.07" fromto="0 0 0.235 0.4318 0 0.235"/>

          <!-- DH frame 2: the elbow, z along joint 3. -->
          <body name="link3" pos="0.4318 0 0" gravcomp="1">
            <joint name="j3" class="puma" range="-3.9269908169872414 0.7853981633974483" armature="0.577" damping="3.98"/>
            <inertial pos="0 0.070 0.16415" quat="0.70710678 -0.70710678 0 0" mass="4.8" diaginertia="0.066 0.086 0.0200"/>
            <geom name="link3_elbow_visual" class="visual" type="cylinder" size="0.06 0.045" pos="0 0 0.15005" material="puma_shell"/>
            <geom name="link3_forearm_visual" class="visual" type="cylinder" size="0.045 0.15" pos="0.0203 0.18 0.15005" quat="0.70710678 -0.70710678 0 0" material="puma_shell"/>

            <!-- DH frame 3: z along joint 4, the forearm axis. -->
            <body name="link4" pos="0.0203 0 0.15005" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
              <joint name="j4" class="puma" range="-1.9198621771937625 2.9670597283903604" armature="0.191" damping="0.41"/>
              <inertial pos="0 0 0.4508" quat="0.70710678 0.70710678 0 0" mass="0.82" diaginertia="0.0018 0.0013 0.0018"/>
              <geom name="link4_forearm_visual" class="visual" type="cylinder" size="0.04 0.07" pos="0 0 0.34" material="puma_shell"/>
              <geom name="link4_collision" class="arm_collision" type="capsule" size="0.045" fromto="0 0 0.03 0 0 0.40"/>

              <!-- DH frame 4: its origin is the wrist centre (axes 4, 5 and 6 intersect). -->
              <body name="link5" pos="0 0 0.4318" quat="0.70710678 0.70710678 0 0" gravcomp="1">
                <joint name="j5" class="puma" range="-1.7453292519943295 1.7453292519943295" armature="0.171" damping="0.43"/>
                <inertial pos="0 0 0" quat="0.70710678 -0.70710678 0 0" mass="0.34" diaginertia="0.0003 0.0004 0.0003"/>
                <site name="wrist_center"/>
                <geom name="link5_wrist_visual" class="visual" type="cylinder" size="0.035 0.04" material="puma_dark"/>
                <geom name="link5_collision" class="arm_collision" type="sphere" size="0.05"/>

                <!-- DH frame 5: z along joint 6, the tool axis. -->
                <body name="link6" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
                  <joint name="j6" class="puma" range="-4.642575810304916 4.642575810304916" armature="0.194" damping="0.22"/>
                  <inertial pos="0 0 0.032" mass="0.09" diaginertia="0.00015 0.00015 0.00004"/>
                  <geom name="link6_flange_visual" class="visual" type="cylinder" size="0.03 0.012" pos="0 0 0.045" material="puma_tool"/>
                  <geom name="link6_palm_visual" class="visual" type="box" size="0.045 0.015 0.012" pos="0 0 0.07" material="puma_tool"/>
                  <geom name="link6_finger_left_visual" class="visual" type="box" size="0.008 0.012 0.035" pos="0.03 0 0.115" material="puma_dark"/>
                  <geom name="link6_finger_right_visual" class="visual" type="box" size="0.008 0.012 0.035" pos="-0.03 0 0.115" material="puma_dark"/>
                  <geom name="link6_collision" class="arm_collision" type="capsule" size="0.04" fromto="0 0 0.03 0 0 0.12"/>
                  <site name="gripper" pos="0 0 0.15"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Velocity servos, one per joint, named as the joint: ctrl in m/s or rad/s, force in N or N m. -->
    <velocity name="base_x" joint="base_x" kv="2000" ctrlrange="-1.0 1.0" forcerange="-250 250"/>
    <velocity name="base_y" joint="base_y" kv="2000" ctrlrange="-1.0 1.0" forcerange="-250 250"/>
    <velocity name="base_yaw" joint="base_yaw" kv="3000" ctrlrange="-1.5 1.5" forcerange="-60 60"/>
    <velocity name="j1" joint="j1" kv="1000" ctrlrange="-1 1" forcerange="-97.6 97.6"/>
    <velocity name="j2" joint="j2" kv="1000" ctrlrange="-1 1" forcerange="-186.4 186.4"/>
    <velocity name="j3" joint="j3" kv="500" ctrlrange="-1 1" forcerange="-89.4 89.4"/>
    <velocity name="j4" joint="j4" kv="60" ctrlrange="-2 2" forcerange="-24.2 24.2"/>
    <velocity name="j5" joint="j5" kv="60" ctrlrange="-2 2" forcerange="-20.1 20.1"/>
    <velocity name="j6" joint="j6" kv="60" ctrlrange="-2 2" forcerange="-21.3 21.3"/>
  </actuator>

  <sensor>
    <!-- The workspace is checked on this: the wrist centre from the shoulder, in the base's axes (z up).
         Its norm is the shoulder-wrist distance, its x-y part the horizontal distance. -->
    <framepos name="wrist_from_shoulder" objtype="site" objname="wrist_center" reftype="site" refname="shoulder_base"/>
  </sensor>

  <keyframe>
    <!-- Arm elbow up, wrist centre 0.666 m from the shoulder and 0.34 m below it, gripper pointing down. -->
    <key name="home" qpos="0 0 0  0 0.174533 -2.967060 0 -0.349066 0" ctrl="0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
