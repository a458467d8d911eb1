<!--
  visforce: the constrained-robot station of Dean-Leon et al. (section X, Table I) in MuJoCo.

  A 2-DOF direct-drive arm moves in a HORIZONTAL plane; gravity acts along the joint axes, so it
  produces no joint torque. A JR3 67M25A-140-200N12 wrench sensor at the end of link 2 carries a
  rigid probe that points down to a bearing tip (sphere r = 5 mm) which slides on a steel wall.
  A red emissive marker disc on top of the probe axis is what the overhead camera tracks.

  Frames
  - world: MuJoCo convention, z up. The tip centre moves in the plane world z = 0.
  - base (the paper's x_b frame): body "base" at the origin, rotated 180 deg about world x
    (quat 0 1 0 0): base x = world x, base y = -world y, base z = -world z (down). Both joint
    axes are base z, so forward kinematics in the base frame is
        x_b = [l1 c1 + l2 c12, l1 s1 + l2 s12],  l1 = 0.4 m, l2 = 0.3 m.
    All coordinates inside "base" are base-frame coordinates: NEGATIVE z is UP.
  - JR3 sensor frame: site "jr3", axes aligned with link 2 (rotated q1 + q2 about base z).

  Masses (Table I: m1 = 6.72 kg, m2 = 2.03 kg; inertias are our plausible choices):
  - link 1, 6.72 kg = 3.00 kg aluminium beam (uniform over 0.4 m) + 1.60 kg hub/clamp at joint 1
    + 2.12 kg elbow motor (SGM-04U3B4L stator) at the elbow. COM 0.215 m from joint 1;
    Izz about the COM 0.19 kg m^2 (beam 0.041 + hub 0.077 + motor 0.075).
  - link 2, 2.03 kg in total = 1.70 kg body (1.20 kg beam over 0.3 m + 0.50 kg rotor hub at the
    elbow; COM 0.106 m from joint 2, Izz_c 0.017 kg m^2) + 0.33 kg JR3, probe and tip (body
    "jr3", welded to link 2; COM 0.04 m below the sensor).
  Armature, joint damping and joint frictionloss are all zero: joint friction is the LuGre model
  applied by visforce_sim.station through qfrc_applied, and M(q) equals Pinocchio's exactly.

  Torque limits (peak torques of the Yaskawa direct drives):
  - joint 1 SGM-08A314 (750 W): rated 2.39 N m, peak 7.16 N m  -> ctrlrange +-7.16
  - joint 2 SGM-04U3B4L (400 W): rated 1.27 N m, peak 3.82 N m -> ctrlrange +-3.82

  Contact: only the tip-wall pair collides (every geom has contype = conaffinity = 0; the pair
  is explicit below) with condim 3, mu = 0.15, solref 0.004 1, default solimp,
  solreffriction 0.3 1, elliptic cone, impratio 10, timestep 1 ms (the settings that gave a
  smooth contact force here; the default solreffriction chattered).
  By default (contact.coulomb = applied) visforce_sim.station sets the pair's condim to 1 at
  load and applies the Coulomb friction itself, -mu lambda_n tanh(v_t / v_slip): MuJoCo's soft
  cone lifts a tip sliding under ~1 N off the wall every few ms (visforce_sim.contact_check).
  contact.coulomb = mujoco keeps the condim 3 friction below.
  The wall face is at x_b = x_w - r_tip, with x_w = (beta_v - 136 px) / |alpha_h| = 0.014755 m
  the contact line of the tip CENTRE (image line v = 136 px, eq. 7). The pose written here is
  nominal; visforce_sim.station recomputes the wall and camera poses from the camera
  parameters at load time, so parameters, physics and rendering never disagree.
-->
<mujoco model="visforce_constrained_arm">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="0.001" gravity="0 0 -9.81" cone="elliptic" impratio="10"/>

  <visual>
    <quality offsamples="0"/>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <map znear="0.05" zfar="10"/>
  </visual>

  <statistic extent="1.0" center="0 0 0"/>

  <asset>
    <material name="matte" specular="0.1" shininess="0.1"/>
    <!-- emission 1: the marker is pure red whatever the lighting; no specular highlight -->
    <material name="marker" rgba="1 0 0 1" emission="1" specular="0" shininess="0"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0" condim="1" material="matte"/>
    <default class="link">
      <geom rgba="0.55 0.57 0.60 1"/>
    </default>
    <default class="motor">
      <geom rgba="0.12 0.12 0.14 1"/>
    </default>
    <default class="steel">
      <geom rgba="0.42 0.44 0.47 1"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.4 0.4 0.4"
           specular="0 0 0"/>
    <!-- size[2] of a plane is its rendering grid: 0.01 m made llvmpipe light 90 000 quads per
         frame (12 ms at 640x480); 0.25 m draws the same frame (pixels within 1 level) in 6.6 -->
    <geom name="floor" type="plane" pos="0 0 -0.03" size="1.5 1.5 0.25" rgba="0.18 0.19 0.21 1"/>

    <!-- Steel wall at the tip's height; face at x_b = x_w - r_tip = 0.009755 m, spanning base
         y in [-0.34, -0.04] (world y in [0.04, 0.34]). The box the tip collides with
         ("wall") reaches 0.3 m behind the face, so that no tip speed the arm can reach
         tunnels through it (a sphere whose centre passes the box's centre plane is pushed
         out of the far side; test_sim_core drives the arm into it at saturated torque). It
         is in geom group 3, which the camera does not draw; the camera sees "wall_visual",
         a 30 mm slab with the same face. -->
    <geom name="wall" class="steel" type="box" group="3" pos="-0.140245 0.19 -0.0075"
          size="0.15 0.15 0.0225"/>
    <geom name="wall_visual" class="steel" type="box" pos="-0.005245 0.19 -0.0075"
          size="0.015 0.15 0.0225"/>

    <!-- Overhead camera; pose and fovy are overwritten at load (visforce_sim.camera). -->
    <camera name="overhead" mode="fixed" pos="-0.2016 0.0745 1.357" xyaxes="0 -1 0 1 0 0"
            fovy="45"/>

    <body name="base" pos="0 0 0" quat="0 1 0 0">
      <!-- fixed to the world; its mass plays no role (Pinocchio needs every body's inertia) -->
      <inertial pos="0 0 0" mass="5" diaginertia="0.01 0.01 0.01"/>
      <!-- joint-1 motor (SGM-08A314) as the pedestal, below link 1 -->
      <geom name="pedestal" class="motor" type="cylinder" pos="0 0 -0.0075" size="0.06 0.0375"/>

      <body name="link1" pos="0 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1" range="-2.98 2.98"/>
        <inertial pos="0.215 0 -0.07" mass="6.72" diaginertia="0.01 0.19 0.19"/>
        <geom name="link1_hub" class="link" type="cylinder" pos="0 0 -0.055" size="0.045 0.01"/>
        <geom name="link1_beam" class="link" type="box" pos="0.2 0 -0.055"
              size="0.2 0.02 0.01"/>
        <!-- elbow motor (SGM-04U3B4L), carried by link 1 under link 2 -->
        <geom name="elbow_motor" class="motor" type="cylinder" pos="0.4 0 -0.095"
              size="0.045 0.03"/>

        <body name="link2" pos="0.4 0 0">
          <joint name="joint2" type="hinge" axis="0 0 1" range="-3.05 3.05"/>
          <inertial pos="0.106 0 -0.135" mass="1.70" diaginertia="0.002 0.017 0.017"/>
          <geom name="link2_hub" class="link" type="cylinder" pos="0 0 -0.135" size="0.04 0.01"/>
          <geom name="link2_beam" class="link" type="box" pos="0.15 0 -0.135"
                size="0.15 0.017 0.01"/>
          <geom name="link2_plate" class="link" type="cylinder" pos="0.3 0 -0.135"
                size="0.036 0.01"/>

          <!-- JR3 67M25A-140-200N12 under the end plate of link 2, welded (no joint). Its force
               and torque sensors report what link 2 exerts on this subtree, in the site frame. -->
          <body name="jr3" pos="0.3 0 -0.1125">
            <inertial pos="0 0 0.04" mass="0.33" diaginertia="4e-4 4e-4 1.5e-4"/>
            <site name="jr3" pos="0 0 0" size="0.005"/>
            <geom name="jr3_body" class="steel" type="cylinder" pos="0 0 0" size="0.0335 0.0125"
                  rgba="0.65 0.66 0.68 1"/>
            <!-- aluminium probe, pointing down (base +z) to the bearing tip -->
            <geom name="probe" class="link" type="cylinder" pos="0 0 0.06125" size="0.003 0.04875"
                  rgba="0.7 0.7 0.72 1"/>
            <geom name="tip" type="sphere" pos="0 0 0.1125" size="0.005" rgba="0.3 0.3 0.32 1"/>
            <site name="tip" pos="0 0 0.1125" size="0.002"/>
            <!-- red emissive marker disc on top of the probe axis, facing up (world +z), above
                 everything else so the overhead camera never sees it occluded -->
            <geom name="marker" type="cylinder" pos="0 0 -0.0335" size="0.005 0.0005"
                  material="marker"/>
            <site name="marker" pos="0 0 -0.034" size="0.001"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair name="tip_wall" geom1="tip" geom2="wall" condim="3"
          friction="0.15 0.15 0.005 0.0001 0.0001" solref="0.004 1" solreffriction="0.3 1"/>
  </contact>

  <actuator>
    <motor name="joint1" joint="joint1" gear="1" ctrlrange="-7.16 7.16"/>
    <motor name="joint2" joint="joint2" gear="1" ctrlrange="-3.82 3.82"/>
  </actuator>

  <sensor>
    <force name="jr3_force" site="jr3"/>
    <torque name="jr3_torque" site="jr3"/>
  </sensor>
</mujoco>
