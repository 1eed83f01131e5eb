<!--
  Mitsubishi PA-10 (PA10-7C) 7-DoF arm with a 3-DoF eye-vergence stereo head on its flange.

  Kinematics (PA10-7C, maker's figures): 317 mm base to shoulder, 450 mm upper arm,
  480 mm forearm, 70 mm wrist to flange; joint axes z, y, z, y, z, y, z.
  Joint position limits +-177, +-94, +-174, +-137, +-255, +-165, +-255 deg (in radians below).

  Dynamics (the set used, with its sources):
  * link masses 9.78, 8.41, 3.52, 4.31, 3.45, 1.46, 0.24 kg: OpenHRP3 PA10 sample model
    (data from the maker);
  * centres of mass and inertia tensors: NOT taken from a published set; they are solid-cylinder
    approximations of each link's housing at the masses above (a documented estimate).
    Replace them with J.D. Yamokoski's ROBOOP pa10_dh.conf tensors for a
    closer match;
  * armature (rotor inertia x gear ratio^2, gear 50): 3.0e-4, 3.0e-4, 8.5e-5, 8.5e-5, 2.3e-6 x3
    kg m^2 -> 0.75, 0.75, 0.21, 0.21, 0.006, 0.006, 0.006;
  * viscous friction B 11.2, 14.7, 9.4, 1.1, 1.8, 0.8 N m s/rad and Coulomb friction
    Fc 13.3, 23.1, 10.9, 2.3, 5.5, 1.5 N m (ROBOOP pa10_dh.conf; joint 7 takes joint 6's values);
  * torque limits 232, 232, 100, 100, 14.5, 14.5, 14.5 N m (values commonly quoted for the
    PA10-7CE servo amplifiers; an assumption, not checked against a maker's sheet);
  * speed limits 1, 1, 2, 2, 2, 2pi, 2pi rad/s (maker's figures) live in vergence.robots.limits.

  Head (seed 001 Fig. 5, seed 002 Sect. II): common tilt q8 about the hand's -x axis, pans q9
  (right camera, at +l8R along x) and q10 (left camera, at -l8L) about the tilted y axis.
  Cameras 120 mm from the centre by default (vergence.sim.scene moves them; seed 002 uses 150 mm).
  Camera masses: 0.22 kg each with its pan motor, tilt bar 0.40 kg, bracket 0.60 kg (assumed;
  the Sony FCB-IX11A block camera weighs about 0.1 kg).

  Frames: site "hand" is the hand frame Sigma_E of the seeds (z along the viewing direction at
  zero head angles, x towards the right camera, y down in the image), 100 mm beyond the flange at
  the head's tilt axis. Each MuJoCo camera looks along its -z with y up; vergence converts it to
  the OpenCV convention (z forward, y down).
-->
<mujoco model="pa10_eye_vergence">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
  </visual>

  <default>
    <joint damping="0" frictionloss="0" limited="true"/>
    <geom contype="0" conaffinity="0" rgba="0.82 0.82 0.80 1"/>
    <motor ctrllimited="true"/>
    <default class="arm_link">
      <geom type="capsule" rgba="0.85 0.85 0.82 1"/>
    </default>
    <default class="arm_joint_housing">
      <geom type="cylinder" rgba="0.20 0.35 0.65 1"/>
    </default>
  </default>

  <worldbody>
    <body name="pa10_base" pos="0 0 0">
      <geom type="cylinder" size="0.10 0.04" pos="0 0 0.04" rgba="0.3 0.3 0.3 1"/>
      <body name="link1" pos="0 0 0">
        <joint name="q1" axis="0 0 1" range="-3.08923 3.08923" armature="0.75" damping="11.2" frictionloss="13.3"/>
        <inertial pos="0 0 0.20" mass="9.78" diaginertia="0.1017 0.1017 0.0396"/>
        <geom class="arm_link" fromto="0 0 0.08 0 0 0.27" size="0.075"/>
        <body name="link2" pos="0 0 0.317">
          <joint name="q2" axis="0 1 0" range="-1.64061 1.64061" armature="0.75" damping="14.7" frictionloss="23.1"/>
          <inertial pos="0 0 0.10" mass="8.41" diaginertia="0.0573 0.0573 0.0269"/>
          <geom class="arm_joint_housing" size="0.08 0.07" quat="0.7071068 0.7071068 0 0"/>
          <body name="link3" pos="0 0 0">
            <joint name="q3" axis="0 0 1" range="-3.03687 3.03687" armature="0.21" damping="9.4" frictionloss="10.9"/>
            <inertial pos="0 0 0.25" mass="3.52" diaginertia="0.0296 0.0296 0.0063"/>
            <geom class="arm_link" fromto="0 0 0.06 0 0 0.39" size="0.06"/>
            <body name="link4" pos="0 0 0.450">
              <joint name="q4" axis="0 1 0" range="-2.39110 2.39110" armature="0.21" damping="1.1" frictionloss="2.3"/>
              <inertial pos="0 0 0.10" mass="4.31" diaginertia="0.0263 0.0263 0.0078"/>
              <geom class="arm_joint_housing" size="0.065 0.06" quat="0.7071068 0.7071068 0 0"/>
              <body name="link5" pos="0 0 0">
                <joint name="q5" axis="0 0 1" range="-4.45059 4.45059" armature="0.006" damping="1.8" frictionloss="5.5"/>
                <inertial pos="0 0 0.30" mass="3.45" diaginertia="0.0280 0.0280 0.0043"/>
                <geom class="arm_link" fromto="0 0 0.06 0 0 0.43" size="0.05"/>
                <body name="link6" pos="0 0 0.480">
                  <joint name="q6" axis="0 1 0" range="-2.87979 2.87979" armature="0.006" damping="0.8" frictionloss="1.5"/>
                  <inertial pos="0 0 0.03" mass="1.46" diaginertia="0.00195 0.00195 0.0015"/>
                  <geom class="arm_joint_housing" size="0.05 0.05" quat="0.7071068 0.7071068 0 0"/>
                  <body name="link7" pos="0 0 0">
                    <joint name="q7" axis="0 0 1" range="-4.45059 4.45059" armature="0.006" damping="0.8" frictionloss="1.5"/>
                    <inertial pos="0 0 0.05" mass="0.24" diaginertia="0.000114 0.000114 0.000192"/>
                    <geom type="cylinder" size="0.04 0.01" pos="0 0 0.06" rgba="0.3 0.3 0.3 1"/>
                    <site name="flange" pos="0 0 0.070"/>
                    <!-- head bracket: from the flange to the tilt axis, 100 mm -->
                    <body name="head_mount" pos="0 0 0.170">
                      <inertial pos="0 0 -0.05" mass="0.60" diaginertia="0.002 0.002 0.001"/>
                      <geom type="box" size="0.03 0.03 0.045" pos="0 0 -0.05" rgba="0.25 0.25 0.25 1"/>
                      <site name="hand" pos="0 0 0"/>
                      <body name="head_tilt" pos="0 0 0">
                        <joint name="q8" axis="-1 0 0" range="-1.0472 1.0472" armature="0.001" damping="0.02"/>
                        <inertial pos="0 0 0" mass="0.40" diaginertia="0.0001 0.0025 0.0025"/>
                        <geom type="box" name="tilt_bar" size="0.16 0.012 0.012" rgba="0.25 0.25 0.25 1"/>
                        <body name="cam_right_body" pos="0.120 0 0">
                          <joint name="q9" axis="0 1 0" range="-1.0472 1.0472" armature="0.0005" damping="0.01"/>
                          <inertial pos="0 0 0.01" mass="0.22" diaginertia="0.00015 0.00015 0.0001"/>
                          <geom type="box" size="0.024 0.024 0.035" pos="0 0 -0.045" rgba="0.12 0.12 0.12 1"/>
                          <geom type="cylinder" size="0.014 0.005" pos="0 0 -0.007" rgba="0.05 0.05 0.05 1"/>
                          <camera name="cam_right" pos="0 0 0" xyaxes="1 0 0 0 -1 0" fovy="35.31"/>
                        </body>
                        <body name="cam_left_body" pos="-0.120 0 0">
                          <joint name="q10" axis="0 1 0" range="-1.0472 1.0472" armature="0.0005" damping="0.01"/>
                          <inertial pos="0 0 0.01" mass="0.22" diaginertia="0.00015 0.00015 0.0001"/>
                          <geom type="box" size="0.024 0.024 0.035" pos="0 0 -0.045" rgba="0.12 0.12 0.12 1"/>
                          <geom type="cylinder" size="0.014 0.005" pos="0 0 -0.007" rgba="0.05 0.05 0.05 1"/>
                          <camera name="cam_left" pos="0 0 0" xyaxes="1 0 0 0 -1 0" fovy="35.31"/>
                        </body>
                      </body>
                    </body>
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
    <motor name="m1" joint="q1" ctrlrange="-232 232"/>
    <motor name="m2" joint="q2" ctrlrange="-232 232"/>
    <motor name="m3" joint="q3" ctrlrange="-100 100"/>
    <motor name="m4" joint="q4" ctrlrange="-100 100"/>
    <motor name="m5" joint="q5" ctrlrange="-14.5 14.5"/>
    <motor name="m6" joint="q6" ctrlrange="-14.5 14.5"/>
    <motor name="m7" joint="q7" ctrlrange="-14.5 14.5"/>
    <motor name="m8" joint="q8" ctrlrange="-4 4"/>
    <motor name="m9" joint="q9" ctrlrange="-2 2"/>
    <motor name="m10" joint="q10" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
