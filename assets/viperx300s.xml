<!--
  ViperX 300 S (6 DoF + parallel-jaw gripper), primitive geoms only.

  Kinematics are the public ones (child body offset from parent; joint; axis; range). Link geoms are
  capsules/boxes sized like the real links. Only the fingers collide (class "finger"); the rest of the
  arm is visual (contype=conaffinity=0), which keeps MJX's contact set small.

  This file is a template: scene.py inserts it once per arm and prefixes every name with the arm's
  name ("left/", "right/"). The base body's pose is set by the rig.

  Actuator gains and joint damping follow the public ALOHA 2 system identification. Armature and
  gravity compensation stand in for the servo's gearing and its position loop's integral term, which
  hold an inverted arm against gravity on the real robot.
-->
<mujoco model="viperx300s">
  <worldbody>
    <body name="base_link">
      <geom class="arm_visual" type="box" pos="0 0 0.03" size="0.07 0.055 0.03" mass="0.9"/>
      <body name="shoulder_link" pos="0 0 0.079" gravcomp="1">
        <joint name="waist" class="waist" axis="0 0 1" range="-3.14158 3.14158"/>
        <geom class="arm_visual" type="capsule" fromto="0 0 -0.018 0 0 0.03" size="0.042" mass="0.8"/>
        <body name="upper_arm_link" pos="0 0 0.04805" gravcomp="1">
          <joint name="shoulder" class="shoulder" axis="0 1 0" range="-1.85005 1.25664"/>
          <geom class="arm_visual" type="capsule" fromto="0 0 0 0.05955 0 0.3" size="0.032" mass="0.79"/>
          <body name="upper_forearm_link" pos="0.05955 0 0.3" gravcomp="1">
            <joint name="elbow" class="elbow" axis="0 1 0" range="-1.76278 1.6057"/>
            <geom class="arm_visual" type="capsule" fromto="0 0 0 0.2 0 0" size="0.028" mass="0.42"/>
            <site name="elbow_kp" pos="0 0 0" group="4"/>
            <body name="lower_forearm_link" pos="0.2 0 0" gravcomp="1">
              <joint name="forearm_roll" class="forearm_roll" axis="1 0 0" range="-3.14158 3.14158"/>
              <geom class="arm_visual" type="capsule" fromto="0 0 0 0.1 0 0" size="0.025" mass="0.25"/>
              <site name="forearm_kp" pos="0 0 0" group="4"/>
              <body name="wrist_link" pos="0.1 0 0" gravcomp="1">
                <joint name="wrist_angle" class="wrist_angle" axis="0 1 0" range="-1.8675 2.23402"/>
                <geom class="arm_visual" type="capsule" fromto="0 0 0 0.06 0 0" size="0.024" mass="0.1"/>
                <site name="wrist_kp" pos="0 0 0" group="4"/>
                <body name="gripper_link" pos="0.069744 0 0" gravcomp="1">
                  <joint name="wrist_rotate" class="wrist_rotate" axis="1 0 0" range="-3.14158 3.14158"/>
                  <geom name="gripper_housing" class="gripper_visual" type="box" pos="0.032 0 0" size="0.034 0.046 0.022" mass="0.22"/>
                  <geom class="gripper_visual" type="box" pos="-0.004 0 0.032" size="0.01 0.018 0.01" mass="0.01"/>
                  <site name="gripper_kp" pos="0.045 0 0" group="4"/>
                  <site name="tcp" pos="0.1 0 0" group="4"/>
                  <!-- D405-like wrist camera above the housing's front edge, 45 deg down: the fingers at the
                       bottom of the image, the grasped object in the middle. -->
                  <camera name="wrist_cam" pos="0.052 0 0.045" xyaxes="0 -1 0 0.707 0 0.707" fovy="58"/>
                  <body name="left_finger_link" pos="0.066 0 0" gravcomp="1">
                    <joint name="left_finger" class="finger" axis="0 1 0"/>
                    <geom name="left_pad" class="finger" pos="0.022 -0.016 0"/>
                  </body>
                  <body name="right_finger_link" pos="0.066 0 0" gravcomp="1">
                    <joint name="right_finger" class="finger" axis="0 -1 0"/>
                    <geom name="right_pad" class="finger" pos="0.022 0.016 0"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="waist" class="waist" joint="waist"/>
    <position name="shoulder" class="shoulder" joint="shoulder"/>
    <position name="elbow" class="elbow" joint="elbow"/>
    <position name="forearm_roll" class="forearm_roll" joint="forearm_roll"/>
    <position name="wrist_angle" class="wrist_angle" joint="wrist_angle"/>
    <position name="wrist_rotate" class="wrist_rotate" joint="wrist_rotate"/>
    <position name="left_finger" class="finger" joint="left_finger"/>
    <position name="right_finger" class="finger" joint="right_finger"/>
  </actuator>
</mujoco>
