<!--
  visforce: the eye-in-hand station of Gans et al. ("SIPVS"): a Staubli TX90 with a camera on
  its wrist, servoing on a planar target of four ArUco markers.

  Source of the arm. Kinematics (joint origins, axes, limits) and the inertial parameters (mass,
  COM, inertia about the COM in the link frame) are those of ROS-Industrial's
  staubli_experimental, staubli_tx90_support/urdf/tx90_macro.xacro, whose joint limits come
  from the Staubli instruction manual. The link bodies here ARE that file's link frames:
      joint_1  origin (0, 0, 0.478) from base_link   axis z  -180 .. +180 deg    400 deg/s
      joint_2  origin (0.050, 0, 0) from link_1      axis y  -130 .. +147.5 deg  400 deg/s
      joint_3  origin (0, 0.050, 0.425) from link_2  axis y  -145 .. +145 deg    430 deg/s
      joint_4  origin (0, 0, 0) from link_3          axis z  -270 .. +270 deg    540 deg/s
      joint_5  origin (0, 0, 0.425) from link_4      axis y  -115 .. +140 deg    475 deg/s
      joint_6  origin (0, 0, 0.100) from link_5      axis z  -270 .. +270 deg    760 deg/s
  (ranges below in radian; the velocity limits live in visforce_sim.eyeinhand). The geoms are
  primitives of about the arm's size (the xacro's meshes are not used); they are visual only.
  MuJoCo's fullinertia is "ixx iyy izz ixy ixz iyz" (the URDF's order is ixx ixy ixz iyy iyz
  izz). Joint damping, friction and armature are zero, as in the xacro.

  Frames (world z up, the robot's base_link at the world origin on the floor z = 0):
  - site "flange": the origin and axes of link_6 (ROS-Industrial's tool0; its "flange" frame
    is this one rotated -90 deg about y, x forward, REP-199). At q = 0 the arm stands straight
    up and every link frame is parallel to the world.
  - body "camera" (added; not in the xacro): the camera's OPTICAL frame, fixed to link_6 with
    the hand-eye transform R_fc = I, p_fc = (0, 0, 0.05) m: optical centre 5 cm along the
    flange z axis, optical axis = flange +z, image x (right) = flange x, image y (down) =
    flange y. This is OpenCV's camera convention (x right, y down, z forward). Site
    "camera_optical" marks it. The MuJoCo <camera> "wrist" sits at the same point rotated
    180 deg about x (quat 0 1 0 0), because a MuJoCo camera looks along its -z with its y up.
    Its fovy 61.927513 deg = 2 atan(240 / 400) gives f = 400 px on a 640 x 480 image; the
    principal point is the image centre, (319.5, 239.5) px with pixel centres at integers.
    visforce_sim.eyeinhand writes fovy and the image size from its config at load.
    The camera body has 0.12 kg (an industrial camera and lens), behind the optical centre.
  - body "target": the planar target's frame: origin at the centre of its printed face,
    x = printed right, y = printed up, z out of the face (OpenCV's marker convention). A 5 mm
    white plate under a textured plane (the texture's top row at +y, its left column at -x).
    Its pose, its size and the texture file are written by visforce_sim.eyeinhand at load
    (the texture, four ArUco DICT_4X4_50 markers, is generated with OpenCV into a cache
    directory; this file alone does not load: "aruco_target.png" does not exist here). The
    pose below is the default: face centre (0.60, -0.19, 0.005) m, turned -150 deg about z.
  - the goal camera (not in this file; visforce_sim.eyeinhand's config) looks straight down
    from (0.45, 0, 0.605) m, d* = 0.6 m.

  Rendering: offsamples = 0, no shadows, a headlight plus one directional light, no skybox
  (a tilted camera sees black past the horizon; a skybox cost 2 ms a frame under llvmpipe),
  a coarse rendering grid on the floor. About 4-5 ms per 640 x 480 frame.

  Drives: each joint has a MuJoCo position actuator (kp, kv) servoing the reference position
  that visforce_sim.eyeinhand integrates from the commanded velocity; the station adds the
  feed-forward (kv q_dot_ref + M q_ddot_ref + Coriolis) through qfrc_applied. gravcomp="1" on
  every moving body cancels gravity exactly (MuJoCo applies it as a passive force). Gains:
  omega = 150 rad/s, critically damped, for the joint inertia at the goal configuration.
  Integrator implicitfast treats the actuators' damping implicitly. No torque limits.

  Joint limits: range on every hinge; MuJoCo enforces them as constraints (a stop holds).
  Nothing collides (contype = conaffinity = 0 everywhere).
-->
<mujoco model="visforce_tx90_eyeinhand">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="implicitfast"/>

  <visual>
    <quality offsamples="0"/>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <map znear="0.01" zfar="5"/>
  </visual>

  <statistic extent="2.0" center="0.4 0 0.5"/>

  <asset>
    <material name="matte" specular="0.1" shininess="0.1"/>
    <material name="yellow" rgba="0.95 0.66 0.10 1" specular="0.2" shininess="0.2"/>
    <material name="alu" rgba="0.66 0.67 0.69 1" specular="0.2" shininess="0.2"/>
    <material name="dark" rgba="0.12 0.12 0.14 1" specular="0.1" shininess="0.1"/>
    <!-- the target's texture: file written at load (visforce_sim.eyeinhand) -->
    <texture name="target" type="2d" file="aruco_target.png"/>
    <material name="target" texture="target" texrepeat="1 1" texuniform="false"
              specular="0" shininess="0" emission="0.25"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0" condim="1" material="matte"/>
    <joint type="hinge" damping="0" armature="0" frictionloss="0"/>
  </default>

  <worldbody>
    <light name="top" pos="0.5 0 3" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <!-- size[2] of a plane is its rendering grid: coarse keeps llvmpipe cheap -->
    <geom name="floor" type="plane" pos="0 0 0" size="8 8 1" rgba="0.30 0.31 0.33 1"/>

    <body name="base_link" pos="0 0 0">
      <inertial pos="0.014288 0.000001 0.122264" mass="10.733459"
                fullinertia="0.096590 0.087591 0.081632 -0.000005 -0.003803 -0.000001"/>
      <geom name="base_foot" type="box" pos="0 0 0.02" size="0.13 0.13 0.02" material="dark"/>
      <geom name="base_column" type="cylinder" pos="0 0 0.18" size="0.1 0.14"
            material="yellow"/>

      <body name="link_1" pos="0 0 0.478" gravcomp="1">
        <joint name="joint_1" axis="0 0 1" range="-3.141592653589793 3.141592653589793"/>
        <inertial pos="0.019143 0.024764 -0.064596" mass="16.934564"
                  fullinertia="0.222318 0.208959 0.157081 0.016499 0.023794 0.031663"/>
        <geom name="link_1_turret" type="cylinder" pos="0 0 -0.095" size="0.11 0.06"
              material="yellow"/>
        <geom name="link_1_shoulder" type="cylinder" pos="0.05 0.06 0" zaxis="0 1 0"
              size="0.1 0.09" material="yellow"/>

        <body name="link_2" pos="0.05 0 0" gravcomp="1">
          <joint name="joint_2" axis="0 1 0" range="-2.2689280275926285 2.5743606466916362"/>
          <inertial pos="-0.000008 0.221181 0.173052" mass="12.98711"
                    fullinertia="0.425299 0.452311 0.054493 0.000005 -0.000004 -0.002920"/>
          <geom name="link_2_arm" type="capsule" fromto="0 0.2 0 0 0.2 0.425" size="0.075"
                material="yellow"/>

          <body name="link_3" pos="0 0.05 0.425" gravcomp="1">
            <joint name="joint_3" axis="0 1 0" range="-2.530727415391778 2.530727415391778"/>
            <inertial pos="0.000002 0.065008 0.003572" mass="7.50151"
                      fullinertia="0.058902 0.056884 0.034271 0 0.000001 -0.003672"/>
            <geom name="link_3_elbow" type="cylinder" pos="0 0.08 0" zaxis="0 1 0"
                  size="0.085 0.075" material="yellow"/>
            <geom name="link_3_root" type="cylinder" pos="0 0 0.07" size="0.07 0.06"
                  material="yellow"/>

            <body name="link_4" pos="0 0 0" gravcomp="1">
              <joint name="joint_4" axis="0 0 1" range="-4.71238898038469 4.71238898038469"/>
              <inertial pos="-0.002488 0.049988 0.296156" mass="4.54015"
                        fullinertia="0.043246 0.038394 0.014525 0.000003 -0.000683 -0.000004"/>
              <geom name="link_4_forearm" type="capsule" fromto="0 0 0.14 0 0 0.34"
                    size="0.055" material="yellow"/>
              <geom name="link_4_fork" type="box" pos="0 0 0.39" size="0.045 0.06 0.035"
                    material="yellow"/>

              <body name="link_5" pos="0 0 0.425" gravcomp="1">
                <joint name="joint_5" axis="0 1 0" range="-2.007128639793479 2.443460952792061"/>
                <inertial pos="0 0.049931 0.222823" mass="0.56876"
                          fullinertia="0.001084 0.001123 0.000383 0 0 0.000001"/>
                <geom name="link_5_wrist" type="cylinder" pos="0 0 0" zaxis="0 1 0"
                      size="0.045 0.055" material="alu"/>
                <geom name="link_5_neck" type="cylinder" pos="0 0 0.055" size="0.035 0.03"
                      material="alu"/>

                <body name="link_6" pos="0 0 0.1" gravcomp="1">
                  <joint name="joint_6" axis="0 0 1" range="-4.71238898038469 4.71238898038469"/>
                  <inertial pos="-0.000243 0.05 -0.006293" mass="0.03098"
                            fullinertia="0.000012 0.000011 0.000022 0 0 0"/>
                  <geom name="link_6_flange" type="cylinder" pos="0 0 -0.008" size="0.032 0.008"
                        material="alu"/>
                  <site name="flange" pos="0 0 0" size="0.004"/>

                  <!-- the camera: optical frame 0.05 m along flange z, axes = flange axes -->
                  <body name="camera" pos="0 0 0.05" gravcomp="1">
                    <inertial pos="0 0 -0.025" mass="0.12" diaginertia="5e-5 5e-5 5e-5"/>
                    <geom name="camera_housing" type="box" pos="0 0 -0.031"
                          size="0.025 0.025 0.019" material="dark"/>
                    <geom name="camera_lens" type="cylinder" pos="0 0 -0.007" size="0.013 0.005"
                          material="dark"/>
                    <site name="camera_optical" pos="0 0 0" size="0.002"/>
                    <camera name="wrist" pos="0 0 0" quat="0 1 0 0" fovy="61.927513064147035"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- the planar target: pose and size written at load -->
    <body name="target" pos="0.6 -0.19 0.005" quat="0.258819 0 0 -0.965926">
      <!-- fixed to the world; its inertia plays no role (Pinocchio, which parses only the
           robot, the first body, would need one) -->
      <inertial pos="0 0 -0.0026" mass="0.5" diaginertia="0.002 0.002 0.004"/>
      <!-- a 5 mm plate under the printed face (z = 0 of the body): on the floor, the face is
           5 mm above it (no depth fighting with the floor) -->
      <geom name="target_plate" type="box" pos="0 0 -0.0026" size="0.1 0.1 0.0024"
            rgba="0.9 0.9 0.9 1"/>
      <geom name="target_face" type="plane" pos="0 0 0" size="0.1 0.1 0.2" material="target"/>
    </body>
  </worldbody>

  <actuator>
    <!-- kp = M_ii omega^2, kv = 2 M_ii omega, omega = 150 rad/s, with M_ii at the goal
         configuration (1.79, 3.23, 0.698, 0.0552, 0.0316, 1.49e-4 kg m^2) -->
    <position name="joint_1" joint="joint_1" kp="40000" kv="540"/>
    <position name="joint_2" joint="joint_2" kp="73000" kv="970"/>
    <position name="joint_3" joint="joint_3" kp="16000" kv="210"/>
    <position name="joint_4" joint="joint_4" kp="1240" kv="16.5"/>
    <position name="joint_5" joint="joint_5" kp="710" kv="9.5"/>
    <position name="joint_6" joint="joint_6" kp="3.4" kv="0.045"/>
  </actuator>
</mujoco>
