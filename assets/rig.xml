<!--
  The EgoMimic rig: a table, a torso at its back edge, two ViperX 300 S arms mounted inverted at
  shoulder positions, and an Aria-like head camera at eye position looking down at the workspace.

  World frame: origin on the table top below the point between the shoulders; x forward (away from
  the torso, into the workspace), y left, z up. The table top is the plane z = 0.

  scene.py fills the two "mount" bodies with arms (assets/viperx300s.xml) and appends the task's
  objects to the worldbody.

  Collision bits (contype = own bit, conaffinity = bits it touches):
    1 table  2 toy  4 bowl bottom  8 bowl wall  16 finger
  (the fingers pinch the bowl's walls, never its bottom)
  Everything else (arm links, torso, decoration) is visual only.
-->
<mujoco model="egomimic_rig">
  <compiler angle="radian" autolimits="true"/>
  <!-- tolerance 1e-6 (MuJoCo's default is 1e-8): the solver stops its iterations sooner. At 4096
       environments on one H200 the bowl scene steps 1.25x faster; over the quality tables' seeds
       every demonstrator (the three teleoperators, the three simulated people) scores as before
       (docs/PERFORMANCE.md, "The solver's tolerance"). -->
  <option timestep="0.004" integrator="implicitfast" cone="pyramidal" iterations="6" ls_iterations="8"
          tolerance="1e-6">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="4M"/>
  <!-- MJX computes every candidate pair each step; keep only the 6 nearest (bounding spheres) pairs
       of each collision-function group (planes excluded), so the contact set stays small. Task
       scenes set their own: 4 in the bowl scenes (objects.BOWL_SCENE_MAX_GEOM_PAIRS, checked by
       bench/contact_pairs.py), 10 for the Groceries bag with stacked packs.
       max_contact_points (-1: off) keeps only that many of the deepest contacts of each condim
       group after the narrow phase. -->
  <custom>
    <numeric name="max_geom_pairs" data="6"/>
    <numeric name="max_contact_points" data="-1"/>
  </custom>
  <visual>
    <global offwidth="640" offheight="480"/>
    <!-- Near plane at 8 mm (0.002 x extent): the wrist camera sits 4 cm behind the housing's
         front face, which the default near plane (4 cm) would clip. -->
    <map znear="0.002"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>

  <default>
    <geom solref="0.008 1" solimp="0.95 0.99 0.001" friction="1.2 0.01 0.001"/>
    <default class="arm_visual">
      <geom contype="0" conaffinity="0" group="1" material="arm"/>
    </default>
    <default class="gripper_visual">
      <geom contype="0" conaffinity="0" group="1" material="gripper"/>
    </default>
    <default class="finger">
      <joint type="slide" range="0.021 0.057" armature="0.1" damping="40"/>
      <geom type="box" size="0.022 0.005 0.012" contype="16" conaffinity="11" condim="4" friction="2.0 0.02 0.002"
            mass="0.034" group="1" material="finger"/>
      <position kp="2500" ctrlrange="0.021 0.057" forcerange="-18 18"/>
    </default>
    <!-- Gains from the public ALOHA 2 system identification (kp: waist 43, shoulder 265, elbow 227,
         forearm_roll 78, wrist_angle 37, wrist_rotate 10.4; damping 5.76, 20, 18.49, 6.78, 6.28, 1.2),
         made stiffer: kp x3 for waist/shoulder/elbow and x4 for the wrist joints, damping x sqrt of
         that (same damping ratio). At the identified gains the arm lags a 1.5 rad/s command by
         0.10-0.18 rad (about 100 ms), which misplaces grasps under 50 Hz control; with these the lag
         is 0.06-0.11 rad. Armature stands in for the servo gearing. -->
    <default class="waist">
      <joint armature="0.06" damping="9.98"/>
      <position kp="129" ctrlrange="-3.14158 3.14158"/>
    </default>
    <default class="shoulder">
      <joint armature="0.25" damping="34.6"/>
      <position kp="795" ctrlrange="-1.85005 1.25664"/>
    </default>
    <default class="elbow">
      <joint armature="0.14" damping="32.0"/>
      <position kp="681" ctrlrange="-1.76278 1.6057"/>
    </default>
    <default class="forearm_roll">
      <joint armature="0.06" damping="13.56"/>
      <position kp="312" ctrlrange="-3.14158 3.14158"/>
    </default>
    <default class="wrist_angle">
      <joint armature="0.1" damping="12.56"/>
      <position kp="148" ctrlrange="-1.8675 2.23402"/>
    </default>
    <default class="wrist_rotate">
      <joint armature="0.05" damping="2.4"/>
      <position kp="41.6" ctrlrange="-3.14158 3.14158"/>
    </default>
    <default class="decor">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>

  <asset>
    <material name="table" rgba="0.62 0.50 0.38 1"/>
    <material name="wall" rgba="0.80 0.82 0.85 1"/>
    <material name="torso" rgba="0.18 0.18 0.2 1"/>
    <material name="arm" rgba="0.12 0.12 0.13 1"/>
    <material name="gripper" rgba="0.22 0.22 0.24 1"/>
    <material name="finger" rgba="0.35 0.35 0.38 1"/>
    <material name="toy" rgba="0.9 0.3 0.3 1"/>
    <material name="bowl" rgba="0.3 0.5 0.9 1"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.3 0.3 1.6" dir="0 -0.15 -1" directional="true" diffuse="0.6 0.6 0.6"/>
    <geom name="table" type="plane" size="0 0 0.05" contype="1" conaffinity="22" material="table"/>
    <geom name="back_wall" class="decor" type="box" pos="1.6 0 0.6" size="0.02 2.0 0.6" material="wall"/>
    <body name="torso" pos="-0.14 0 0">
      <geom name="torso" class="decor" type="box" pos="0 0 0.22" size="0.07 0.17 0.22" material="torso"/>
      <geom name="neck" class="decor" type="box" pos="0.04 0 0.5" size="0.04 0.05 0.06" material="torso"/>
    </body>
    <!-- Aria-like head camera: eye height, pitched 62 deg down so the workspace fills the image. The pinhole's field of
         view matches EgoMimic's rectified Aria RGB (480x640, f = 266.5 px: fovy = 2 atan(240/266.5)). -->
    <camera name="cam_high" pos="-0.03 0 0.62" xyaxes="0 -1 0 0.883 0 0.469" fovy="84.0"/>
    <body name="left/mount" pos="-0.02 0.22 0.40" quat="0 1 0 0"/>
    <body name="right/mount" pos="-0.02 -0.22 0.40" quat="0 1 0 0"/>
  </worldbody>
</mujoco>
