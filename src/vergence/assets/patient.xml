<!--
  Patient robot of "Human-Face-Tracking Using Visual Servoing by Patient Robot" (seed 003):
  the simplified model of its Sect. 4 / Fig. 7 with the physical parameters of its Table 1.
  A 4-DoF body q1..q4 carries a 3-DoF eye-vergence head: q5 common tilt, q6 right pan,
  q7 left pan, cameras d_CR = d_CL = 35 mm either side of the head centre (eq. 15-17).

  From Table 1 (used as given):
    lengths  base 0.58, link1 0.08, link2 0.205, link3 0.270, link4 0.3 (x) + 0.3 (z),
             link5 0.070, link6 0.035, link7 0.035 m
    centres of mass  link1 -0.04, link2 0.1025, link3 0.135, link4 (0.15 x, 0.15 z),
             link5 0.0, link6 0.0175, link7 0.0175 m (each along its link)
    masses   link1..link7 3, 3, 3, 1, 1, 1, 1 kg (base: fixed, no mass given)

  ASSUMPTIONS (the paper leaves these open; every one is ours):
  * Frames: world z up; the robot faces +x (the trainee stands in front, at +x); y to the
    robot's left. The base is a fixed 0.58 m pedestal, the body stands on it.
  * Axes: q1 yaw about z (waist), q2 and q3 pitch about y (two lean joints, positive leans
    forward), q4 roll about x at the root of link 4. With q1..q4 = 0 every link is vertical
    and link 4's end points up ("an end-effector of link 4 becomes vertical to the ground",
    Sect. 4): link 4 is an L, 0.3 m forward (x) then 0.3 m up (z), its centre of mass at
    (0.15, 0, 0.15) as Table 1 gives.
  * Link 1's centre of mass "-0.04" is read as 0.04 m below joint 2, i.e. the middle of the
    0.08 m link measured from its far end; every other centre of mass is measured from the
    link's own joint.
  * Link 5 (0.070 m) is the neck piece from link 4's end to the head's tilt axis; the head
    frame Sigma_H (site "head", the seeds' hand frame) sits on that axis midway between the
    cameras: z_H along the viewing direction at zero head angles (world +x), x_H towards the
    right camera (world -y), y_H down (world -z), as the PA-10 head's Sigma_E.
  * Links 6 and 7 (0.035 m, centre 0.0175 m) are the camera arms from the head centre to
    each camera along +-x_H; the 1 kg of each is carried by the camera body at the arm's
    middle.
  * Head axes: q5 tilts both cameras about -x_H, q6 (right, +x_H) and q7 (left, -x_H) pan
    about the tilted y, so eq. 15-17's atan2 forms are the exact desired angles.
  * Inertias: not given; each link is a solid rod (or box for the head) of its length and
    mass, radius 0.05 m for the body links, 0.03 m for link 4, 0.02 m for the camera bodies.
  * Joint limits (not given): q1 +-90 deg, q2 and q3 +-30 deg, q4 +-30 deg, q5 +-45 deg,
    q6 and q7 +-45 deg. Speed limits (not an MJCF attribute: vergence.systems.patient):
    1.0 rad/s for the body, 3.0 rad/s for the camera motors.
  * Torque limits (ctrlrange): 60, 60, 40, 15 N m for the body (about twice the gravity
    torque at full forward lean), 5, 2, 2 N m for the head.
  * Viscous damping 0.5 N m s/rad (body), 0.02 (head); rotor inertia (armature) 0.05 kg m^2
    (body), 0.001 (head); no Coulomb friction.
  * Cameras: pinhole, the horizontal field of view set by the run config's [scene] (46 deg by
    default: the CCD cameras' optics are not given). Each MuJoCo camera looks along its -z
    with y up; vergence converts it to the OpenCV convention (z forward, y down).
-->
<mujoco model="patient_robot">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.40 0.40 0.40" diffuse="0.50 0.50 0.50" specular="0.05 0.05 0.05"/>
  </visual>

  <default>
    <joint damping="0.5" armature="0.05" frictionloss="0" limited="true"/>
    <geom contype="0" conaffinity="0" rgba="0.86 0.80 0.74 1"/>
    <motor ctrllimited="true"/>
    <default class="body_link">
      <geom type="capsule" size="0.05" rgba="0.75 0.78 0.86 1"/>
    </default>
  </default>

  <worldbody>
    <body name="patient_base" pos="0 0 0">
      <geom type="cylinder" size="0.12 0.29" pos="0 0 0.29" rgba="0.30 0.30 0.32 1"/>
      <body name="link1" pos="0 0 0.58">
        <joint name="q1" axis="0 0 1" range="-1.5708 1.5708"/>
        <inertial pos="0 0 0.04" mass="3.0" diaginertia="0.00348 0.00348 0.00375"/>
        <geom class="body_link" fromto="0 0 0 0 0 0.08"/>
        <body name="link2" pos="0 0 0.08">
          <joint name="q2" axis="0 1 0" range="-0.5236 0.5236"/>
          <inertial pos="0 0 0.1025" mass="3.0" diaginertia="0.01238 0.01238 0.00375"/>
          <geom class="body_link" fromto="0 0 0 0 0 0.205"/>
          <body name="link3" pos="0 0 0.205">
            <joint name="q3" axis="0 1 0" range="-0.5236 0.5236"/>
            <inertial pos="0 0 0.135" mass="3.0" diaginertia="0.02010 0.02010 0.00375"/>
            <geom class="body_link" fromto="0 0 0 0 0 0.270"/>
            <body name="link4" pos="0 0 0.270">
              <joint name="q4" axis="1 0 0" range="-0.5236 0.5236"/>
              <inertial pos="0.15 0 0.15" mass="1.0" diaginertia="0.0150 0.0300 0.0150"/>
              <geom class="body_link" size="0.03" fromto="0 0 0 0.3 0 0"/>
              <geom class="body_link" size="0.03" fromto="0.3 0 0 0.3 0 0.3"/>
              <!-- link 5: neck from link 4's end to the tilt axis; the head frame on that axis -->
              <body name="head_mount" pos="0.3 0 0.37" xyaxes="0 -1 0 0 0 -1">
                <inertial pos="0 0 0" mass="1.0" diaginertia="0.0012 0.0012 0.0008"/>
                <geom type="box" size="0.06 0.035 0.02" pos="0 -0.055 0.0" rgba="0.86 0.80 0.74 1"/>
                <geom type="capsule" size="0.015" fromto="0 0.07 0.02 0 0.02 0.02" rgba="0.75 0.78 0.86 1"/>
                <site name="head" pos="0 0 0"/>
                <body name="head_tilt" pos="0 0 0">
                  <joint name="q5" axis="-1 0 0" range="-0.7854 0.7854" armature="0.001" damping="0.02"/>
                  <inertial pos="0 0 0" mass="0.05" diaginertia="0.00005 0.00005 0.00005"/>
                  <geom type="box" name="tilt_bar" size="0.045 0.008 0.008" rgba="0.25 0.25 0.25 1"/>
                  <body name="cam_right_body" pos="0.035 0 0">
                    <joint name="q6" axis="0 1 0" range="-0.7854 0.7854" armature="0.001" damping="0.02"/>
                    <inertial pos="-0.0175 0 0" mass="1.0" diaginertia="0.00016 0.00016 0.0002"/>
                    <geom type="cylinder" size="0.014 0.012" pos="0 0 -0.012" rgba="0.92 0.92 0.92 1"/>
                    <geom type="cylinder" size="0.007 0.002" pos="0 0 0.001" rgba="0.05 0.05 0.05 1"/>
                    <camera name="cam_right" pos="0 0 0" xyaxes="1 0 0 0 -1 0" fovy="35.31"/>
                  </body>
                  <body name="cam_left_body" pos="-0.035 0 0">
                    <joint name="q7" axis="0 1 0" range="-0.7854 0.7854" armature="0.001" damping="0.02"/>
                    <inertial pos="0.0175 0 0" mass="1.0" diaginertia="0.00016 0.00016 0.0002"/>
                    <geom type="cylinder" size="0.014 0.012" pos="0 0 -0.012" rgba="0.92 0.92 0.92 1"/>
                    <geom type="cylinder" size="0.007 0.002" pos="0 0 0.001" rgba="0.05 0.05 0.05 1"/>
                    <camera name="cam_left" pos="0 0 0" xyaxes="1 0 0 0 -1 0" fovy="35.31"/>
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
    <motor name="m1" joint="q1" ctrlrange="-60 60"/>
    <motor name="m2" joint="q2" ctrlrange="-60 60"/>
    <motor name="m3" joint="q3" ctrlrange="-40 40"/>
    <motor name="m4" joint="q4" ctrlrange="-15 15"/>
    <motor name="m5" joint="q5" ctrlrange="-5 5"/>
    <motor name="m6" joint="q6" ctrlrange="-2 2"/>
    <motor name="m7" joint="q7" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
