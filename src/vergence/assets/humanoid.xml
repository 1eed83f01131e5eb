<!--
  Upper-torso humanoid of seed 004 ("Flexible Self-Calibrated Visual Servoing for a Humanoid
  Robot"): one Puma-260-class 6-DoF arm with a 1-DoF gripper carrying n_g = 7 red LEDs, a
  Biclops-style pan/tilt head with two parallel cameras, and a table with three cylindrical
  blocks (blue, green, yellow) that carry one colour spot on the top and one on the bottom face.

  Arm (Puma 260 link lengths from a public course handout on the arm, in inches:
  a = 13.0 base to shoulder, b = 2.5 shoulder offset, c = 8.0 upper arm, d = 2.5 elbow offset,
  e = 8.0 forearm, f = 2.5 wrist centre to the front of the flange; g = 0.5 and h = 1.1 are not
  used): 0.3302, 0.0635, 0.2032, 0.0635, 0.2032, 0.0635 m. Layout as a PUMA: j1 about the vertical,
  j2 shoulder and j3 elbow about the lateral axis, a spherical wrist j4 (forearm roll), j5 (bend),
  j6 (flange roll). Zero posture: upper arm and forearm stretched horizontally along the base's
  +x; the shoulder offset b and the elbow offset d are lateral and opposite, so the wrist centre
  lies in the plane of j1. Joint ranges (handout, deg): j1 -180..110, j2 -75..240, j3 -235..60,
  j4 -580..40, j5 -30..200, j6 -215..295, applied about this zero (radians below), except that
  the wrist rolls j4 and j6 keep their spans (620 and 510 deg) centred on this zero: the
  handout's zeros are not this model's, and its j4 limit of +40 deg would sit next to the
  grasping postures here. Masses, torque limits, damping: assumed (the
  Puma 260 weighs about 13 kg; the links here 4.2 kg in all, enough for a stable servo).

  Gripper (a parallel stand-in for the Otto Bock hand's one DoF): two fingers on slide joints
  coupled by an equality (grasp width eps from the "grip" encoder: eps = 0.070 - 2 grip).
  Site "gripper" is the gripper frame G: origin at the grasp centre between the fingers,
  z the approach direction (out of the palm), x the closing direction.
  Seven LEDs (emissive red; the system flashes them one at a time by their geom colour): one
  on each palm face low on the palm, a fifth higher on the +y face (so the pattern has no
  symmetry and each of the +y and the +-x faces shows two LEDs apart in height), one on each
  finger's outer face near the tip; they sit as close to the grasp centre as the hand allows
  (the pose is extrapolated from them to the grasp centre, so a camera scale error grows with
  that distance): four on the palm faces,
  one more on the palm's +y face, one on each finger's outer face (these move with eps); each LED sits on its face
  (centre 4.5 mm out) so it is seen whole from anywhere in front of that face.
  No gripper geom collides with anything (contype 0); grasping is simulated kinematically
  (vergence.systems.humanoid).

  Head: base frame B = site "head_base" (x right, y down, z forward: the seed's camera axes at
  zero pan and tilt), pan alpha about y_B, tilt beta about the panned x axis (seed 004 eq. 9:
  H = Ry(alpha) Rx(beta)); both axes through the cameras' midpoint. Cameras 50 mm either side
  of it (baseline b = 100 mm, set by the system), parallel optical axes.
-->
<mujoco model="humanoid_puma260">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="960" offheight="720"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
  </visual>
  <default>
    <joint damping="0.5" armature="0.02"/>
    <motor ctrllimited="true"/>
    <geom contype="0" conaffinity="0" rgba="0.32 0.33 0.35 1"/>
    <default class="led">
      <geom type="sphere" size="0.004" contype="0" conaffinity="0" rgba="1 0.05 0.05 1"/>
    </default>
  </default>
  <asset>
    <material name="led" emission="1"/>
  </asset>
  <worldbody>
    <geom name="table" type="box" pos="0.45 0.05 -0.015" size="0.25 0.30 0.015"
          rgba="0.56 0.52 0.47 1" contype="1" conaffinity="1" friction="0.8 0.01 0.001"/>
    <geom name="torso" type="box" pos="-0.10 0 0.20" size="0.07 0.16 0.22" rgba="0.5 0.5 0.52 1"/>

    <!-- head: pan/tilt centre 500 mm above the table top -->
    <body name="head_base" pos="0 0 0.50">
      <site name="head_base" xyaxes="0 -1 0 0 0 -1" size="0.005"/>
      <body name="pan">
        <joint name="pan" axis="0 0 -1" range="-2.9 2.9" damping="0.05" armature="0.002"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
        <geom type="cylinder" size="0.02 0.02" pos="0 0 -0.03"/>
        <body name="tilt">
          <joint name="tilt" axis="0 -1 0" range="-1.3 0.5" damping="0.05" armature="0.002"/>
          <inertial pos="0 0 0" mass="0.4" diaginertia="0.001 0.001 0.001"/>
          <geom name="tilt_bar" type="box" size="0.012 0.075 0.012" pos="-0.025 0 0"/>
          <body name="cam_left_body" pos="0 0.05 0">
            <geom type="cylinder" size="0.012 0.015" pos="-0.012 0 0" euler="0 1.5708 0"/>
            <camera name="cam_left" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="33.4"/>
          </body>
          <body name="cam_right_body" pos="0 -0.05 0">
            <geom type="cylinder" size="0.012 0.015" pos="-0.012 0 0" euler="0 1.5708 0"/>
            <camera name="cam_right" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="33.4"/>
          </body>
        </body>
      </body>
    </body>

    <!-- arm: Puma-260-class, base beside the table, shoulder 280 mm above the table top -->
    <body name="puma_base" pos="0.22 -0.30 -0.0502">
      <geom type="cylinder" size="0.045 0.15" pos="0 0 0.1"/>
      <body name="link1">
        <joint name="j1" axis="0 0 1" range="-3.1416 1.9199"/>
        <inertial pos="0 0 0.25" mass="1.2" diaginertia="0.01 0.01 0.004"/>
        <geom type="cylinder" size="0.035 0.04" pos="0 0 0.29"/>
        <body name="link2" pos="0 0 0.3302">
          <joint name="j2" axis="0 1 0" range="-1.3090 4.1888"/>
          <inertial pos="0.10 0.0635 0" mass="1.2" diaginertia="0.001 0.005 0.005"/>
          <geom type="cylinder" size="0.03 0.035" pos="0 0.03 0" euler="1.5708 0 0"/>
          <geom type="capsule" size="0.025" fromto="0 0.0635 0 0.2032 0.0635 0"/>
          <body name="link3" pos="0.2032 0.0635 0">
            <joint name="j3" axis="0 -1 0" range="-4.1015 1.0472"/>
            <inertial pos="0.10 -0.0635 0" mass="1.0" diaginertia="0.001 0.004 0.004"/>
            <geom type="cylinder" size="0.025 0.035" pos="0 -0.03 0" euler="1.5708 0 0"/>
            <geom type="capsule" size="0.02" fromto="0 -0.0635 0 0.2032 -0.0635 0"/>
            <body name="link4" pos="0.2032 -0.0635 0">
              <joint name="j4" axis="1 0 0" range="-5.4105 5.4105"/>
              <inertial pos="0 0 0" mass="0.3" diaginertia="0.0002 0.0002 0.0002"/>
              <body name="link5">
                <joint name="j5" axis="0 1 0" range="-0.5236 3.4907"/>
                <inertial pos="0.02 0 0" mass="0.2" diaginertia="0.0001 0.0001 0.0001"/>
                <geom type="sphere" size="0.022"/>
                <body name="link6">
                  <joint name="j6" axis="1 0 0" range="-4.4506 4.4506"/>
                  <inertial pos="0.04 0 0" mass="0.1" diaginertia="0.00005 0.00005 0.00005"/>
                  <geom type="cylinder" size="0.016 0.02" pos="0.04 0 0" euler="0 1.5708 0"/>
                  <!-- gripper: z along the flange axis (parent x), x along parent -z -->
                  <body name="gripper_body" pos="0.0635 0 0" euler="0 1.5708 0">
                    <inertial pos="0 0 0.04" mass="0.3" diaginertia="0.0004 0.0004 0.0002"/>
                    <geom name="palm" type="box" size="0.037 0.017 0.025" pos="0 0 0.025"
                          rgba="0.22 0.22 0.24 1"/>
                    <site name="gripper" pos="0 0 0.095" size="0.004"/>
                    <geom name="led_0" class="led" material="led" pos="-0.012 0.0215 0.042"/>
                    <geom name="led_1" class="led" material="led" pos="0.012 -0.0215 0.042"/>
                    <geom name="led_2" class="led" material="led" pos="0.0415 0 0.038"/>
                    <geom name="led_3" class="led" material="led" pos="-0.0415 0 0.038"/>
                    <geom name="led_4" class="led" material="led" pos="0.022 0.0215 0.015"/>
                    <body name="finger_a" pos="0.041 0 0.08">
                      <joint name="grip" type="slide" axis="-1 0 0" range="0 0.033" damping="2"
                             armature="0.01"/>
                      <inertial pos="0 0 0" mass="0.03" diaginertia="1e-5 1e-5 1e-5"/>
                      <geom name="finger_a" type="box" size="0.006 0.012 0.03" rgba="0.2 0.2 0.22 1"/>
                      <geom name="led_5" class="led" material="led" pos="0.0105 0 0.022"/>
                    </body>
                    <body name="finger_b" pos="-0.041 0 0.08">
                      <joint name="grip_b" type="slide" axis="1 0 0" range="0 0.033" damping="2"
                             armature="0.01"/>
                      <inertial pos="0 0 0" mass="0.03" diaginertia="1e-5 1e-5 1e-5"/>
                      <geom name="finger_b" type="box" size="0.006 0.012 0.03" rgba="0.2 0.2 0.22 1"/>
                      <geom name="led_6" class="led" material="led" pos="-0.0105 0 0.022"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- the loop's scene body "target": the humanoid tracks its own gripper, so this stays empty -->
    <body name="target" mocap="true" pos="0 0 -1"/>

    <!-- blocks: cylinders 44 mm across, 40 mm tall; light body, saturated spot on top and bottom -->
    <body name="block_blue" pos="0.40 -0.05 0.0201">
      <freejoint name="block_blue"/>
      <geom name="block_blue" type="cylinder" size="0.022 0.02" rgba="0.62 0.66 0.80 1" mass="0.04"
            contype="1" conaffinity="1" friction="0.8 0.01 0.001" condim="4"/>
      <geom name="spot_blue_top" type="cylinder" size="0.008 0.0004" pos="0 0 0.0202" rgba="0.05 0.2 1 1"/>
      <geom name="spot_blue_bottom" type="cylinder" size="0.008 0.0004" pos="0 0 -0.0202" rgba="0.05 0.2 1 1"/>
    </body>
    <body name="block_green" pos="0.45 0.05 0.0201">
      <freejoint name="block_green"/>
      <geom name="block_green" type="cylinder" size="0.022 0.02" rgba="0.64 0.78 0.64 1" mass="0.04"
            contype="1" conaffinity="1" friction="0.8 0.01 0.001" condim="4"/>
      <geom name="spot_green_top" type="cylinder" size="0.008 0.0004" pos="0 0 0.0202" rgba="0 0.8 0.1 1"/>
      <geom name="spot_green_bottom" type="cylinder" size="0.008 0.0004" pos="0 0 -0.0202" rgba="0 0.8 0.1 1"/>
    </body>
    <body name="block_yellow" pos="0.35 0.08 0.0201">
      <freejoint name="block_yellow"/>
      <geom name="block_yellow" type="cylinder" size="0.022 0.02" rgba="0.82 0.80 0.62 1" mass="0.04"
            contype="1" conaffinity="1" friction="0.8 0.01 0.001" condim="4"/>
      <geom name="spot_yellow_top" type="cylinder" size="0.008 0.0004" pos="0 0 0.0202" rgba="1 0.85 0 1"/>
      <geom name="spot_yellow_bottom" type="cylinder" size="0.008 0.0004" pos="0 0 -0.0202" rgba="1 0.85 0 1"/>
    </body>
  </worldbody>
  <equality>
    <joint joint1="grip_b" joint2="grip" polycoef="0 1 0 0 0"/>
  </equality>
  <actuator>
    <motor name="j1" joint="j1" ctrlrange="-30 30"/>
    <motor name="j2" joint="j2" ctrlrange="-30 30"/>
    <motor name="j3" joint="j3" ctrlrange="-15 15"/>
    <motor name="j4" joint="j4" ctrlrange="-4 4"/>
    <motor name="j5" joint="j5" ctrlrange="-4 4"/>
    <motor name="j6" joint="j6" ctrlrange="-4 4"/>
    <motor name="grip" joint="grip" ctrlrange="-30 30"/>
    <motor name="pan" joint="pan" ctrlrange="-5 5"/>
    <motor name="tilt" joint="tilt" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
