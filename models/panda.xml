<!--
  stitchsim arm: a 7-DOF arm with the Franka Emika Panda's kinematics, carrying a needle
  driver. The needle itself is built by stitchsim.robot.scene from the scenario's needle
  (radius, arc, wire diameter; default the Ethicon SH 1/2 circle, R = 8.88 mm) and attached
  to the driver's jaws; models/scene.xml shows the default as built.

  Hand-written, primitives only (capsules, cylinders, boxes); no meshes.

  Sources of the numbers (each is repeated next to where it is used):
  [FCI]   Franka Control Interface documentation, "Robot and interface specifications",
          https://frankaemika.github.io/docs/control_parameters.html :
          the Denavit-Hartenberg table (Craig's modified convention) and the
          "Limits for Panda" table (q_min, q_max, dq_max, tau_max).
  [MENAG] MuJoCo Menagerie, franka_emika_panda/panda.xml (google-deepmind/mujoco_menagerie):
          link masses, centres of mass and inertia tensors (link frames = the DH frames of
          [FCI], so the values are used unchanged), joint armature and damping, and the
          position-servo gains kp / kv of its actuators.
  [EST]   Own geometric estimate (stated where used): link collision primitives and the
          needle driver.

  Kinematics [FCI], modified DH: frame i is frame i-1 moved by
      Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Rot_z(theta_i) Trans_z(d_i)
  so body i has pos = (a_{i-1}, -sin(alpha_{i-1}) d_i, cos(alpha_{i-1}) d_i) and
  quat = (cos(alpha_{i-1}/2), sin(alpha_{i-1}/2), 0, 0) in its parent:
      joint   a_{i-1} [m]   d_i [m]   alpha_{i-1} [rad]
      1       0             0.333     0
      2       0             0         -pi/2
      3       0             0.316     pi/2
      4       0.0825        0         pi/2
      5       -0.0825       0.384     -pi/2
      6       0             0         pi/2
      7       0.088         0         pi/2
      flange  0             0.107     0

  Limits [FCI] "Limits for Panda":
      joint           1        2        3        4        5        6        7
      q_min [rad]   -2.8973  -1.7628  -2.8973  -3.0718  -2.8973  -0.0175  -2.8973
      q_max [rad]    2.8973   1.7628   2.8973  -0.0698   2.8973   3.7525   2.8973
      dq_max [rad/s] 2.1750   2.1750   2.1750   2.1750   2.6100   2.6100   2.6100
      tau_max [Nm]   87       87       87       87       12       12       12

  Contract used by stitchsim.robot (a different arm file given as robot.arm_file must keep it):
  root body "base"; hinge joints driven by one <position> actuator each; numeric
  "joint_velocity_limit" (one value per actuated joint, rad/s); body "jaws" (origin at the
  grasp point on the wire, x = the needle's radial direction there, z = the needle axis;
  stitchsim adds the body "needle", welded to it, with the sites "needle_centre",
  "needle_tip", "needle_grasp", "needle_swage"; a "needle" body already there is replaced);
  optional jaw geoms "jaw_upper" / "jaw_lower" (moved to close on the wire); site
  "flange"; shaft geoms named "driver_shaft_*"; keyframe "home".

  Contact bits: arm and proximal driver geoms contype=2 conaffinity=1, environment geoms
  (scene.xml) contype=1 conaffinity=2, so the arm touches the environment but not itself;
  the jaws and the needle have contype=conaffinity=0: they touch the tissue by design and
  the tissue's reaction is applied as an external force (xfrc_applied), not by contacts.
-->
<mujoco model="stitchsim_panda">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="arm">
      <!-- armature 0.1 kg m^2 and damping 1 N m s/rad: [MENAG] joint defaults.
           actuatorgravcomp: gravity compensation is delivered by the joint motors (the
           Panda controller compensates gravity), so it counts in qfrc_actuator and is
           clamped by actuatorfrcrange = tau_max [FCI]. -->
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="1" actuatorgravcomp="true"/>
      <geom contype="2" conaffinity="1" group="1" rgba="0.93 0.93 0.95 1" density="0"/>
      <default class="arm_dark">
        <geom rgba="0.25 0.25 0.27 1"/>
      </default>
      <default class="big_joint">
        <!-- joints 1-4: tau_max 87 N m [FCI]; kp 4500 / kv 450 (1, 2) and
             kp 3500 / kv 350 (3, 4) N m/rad, N m s/rad [MENAG] -->
        <joint actuatorfrcrange="-87 87"/>
        <position forcerange="-87 87"/>
      </default>
      <default class="small_joint">
        <!-- joints 5-7: tau_max 12 N m [FCI]; kp 2000 / kv 200 [MENAG] -->
        <joint actuatorfrcrange="-12 12"/>
        <position kp="2000" kv="200" forcerange="-12 12"/>
      </default>
    </default>
    <default class="driver">
      <!-- [EST] stainless-steel needle driver: density 7850 kg/m^3, inertia from geoms -->
      <geom contype="2" conaffinity="1" group="1" density="7850" rgba="0.72 0.74 0.78 1"/>
      <default class="driver_shaft">
        <!-- 4 mm diameter shaft, cut into 25 mm segments so that stitchsim can leave out
             of collision avoidance the segments that run above the tissue by design -->
        <geom type="capsule" size="0.002"/>
      </default>
      <default class="driver_jaw">
        <geom type="box" size="0.0005 0.001 0.006" contype="0" conaffinity="0"
              rgba="0.55 0.57 0.6 1"/>
      </default>
    </default>
  </default>

  <custom>
    <!-- dq_max [rad/s] of joints 1..7, [FCI] "Limits for Panda" -->
    <numeric name="joint_velocity_limit" data="2.1750 2.1750 2.1750 2.1750 2.6100 2.6100 2.6100"/>
  </custom>

  <worldbody>
    <!-- The base pose is set by stitchsim (robot.base_offset_mm, robot.base_yaw_deg). -->
    <body name="base" childclass="arm" gravcomp="1">
      <!-- link0 inertial [MENAG] -->
      <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974"
                fullinertia="0.00315 0.00388 0.004285 8.2904e-7 0.00015 8.2299e-6"/>
      <geom name="link0_column" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.065"/>
      <geom name="link0_foot" type="box" pos="-0.07 0 0.04" size="0.08 0.07 0.04" class="arm_dark"/>

      <!-- joint 1: a0 = 0, d1 = 0.333 m, alpha0 = 0 [FCI] -->
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
                  fullinertia="0.70337 0.70661 0.0091170 -0.00013900 0.0067720 0.019169"/>
        <!-- q1 in [-2.8973, 2.8973] rad [FCI] -->
        <joint name="joint1" class="big_joint" range="-2.8973 2.8973"/>
        <geom name="link1_column" type="capsule" fromto="0 0 -0.19 0 0 -0.07" size="0.06"/>
        <geom name="link1_shoulder" type="cylinder" fromto="0 -0.06 0 0 0.06 0" size="0.06"/>

        <!-- joint 2: a1 = 0, d2 = 0, alpha1 = -pi/2 [FCI] -->
        <body name="link2" quat="0.7071068 -0.7071068 0 0" gravcomp="1">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
                    fullinertia="0.0079620 2.8110e-2 2.5995e-2 -3.925e-3 1.0254e-2 7.04e-4"/>
          <!-- q2 in [-1.7628, 1.7628] rad [FCI] -->
          <joint name="joint2" class="big_joint" range="-1.7628 1.7628"/>
          <geom name="link2_upper_arm" type="capsule" fromto="0 0 0 0 -0.2 0" size="0.06"/>

          <!-- joint 3: a2 = 0, d3 = 0.316 m, alpha2 = pi/2 [FCI] -->
          <body name="link3" pos="0 -0.316 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
            <inertial mass="3.228604" pos="2.7518e-2 3.9252e-2 -6.6502e-2"
                      fullinertia="3.7242e-2 3.6155e-2 1.083e-2 -4.761e-3 -1.1396e-2 -1.2805e-2"/>
            <!-- q3 in [-2.8973, 2.8973] rad [FCI] -->
            <joint name="joint3" class="big_joint" range="-2.8973 2.8973"/>
            <geom name="link3_upper_arm" type="capsule" fromto="0 0 -0.13 0 0 -0.04" size="0.06"/>
            <geom name="link3_elbow" type="capsule" fromto="0 0 0 0.0825 0 0" size="0.055"/>

            <!-- joint 4: a3 = 0.0825 m, d4 = 0, alpha3 = pi/2 [FCI] -->
            <body name="link4" pos="0.0825 0 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
              <inertial mass="3.587895" pos="-5.317e-2 1.04419e-1 2.7454e-2"
                        fullinertia="2.5853e-2 1.9552e-2 2.8323e-2 7.796e-3 -1.332e-3 8.641e-3"/>
              <!-- q4 in [-3.0718, -0.0698] rad [FCI] -->
              <joint name="joint4" class="big_joint" range="-3.0718 -0.0698"/>
              <geom name="link4_elbow" type="cylinder" fromto="0 0 -0.055 0 0 0.055" size="0.055"
                    class="arm_dark"/>
              <geom name="link4_forearm" type="capsule" fromto="0 0 0 -0.0825 0.11 0" size="0.05"/>

              <!-- joint 5: a4 = -0.0825 m, d5 = 0.384 m, alpha4 = -pi/2 [FCI] -->
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071068 -0.7071068 0 0" gravcomp="1">
                <inertial mass="1.225946" pos="-1.1953e-2 4.1065e-2 -3.8437e-2"
                          fullinertia="3.5549e-2 2.9474e-2 8.627e-3 -2.117e-3 -4.037e-3 2.29e-4"/>
                <!-- q5 in [-2.8973, 2.8973] rad [FCI] -->
                <joint name="joint5" class="small_joint" range="-2.8973 2.8973"/>
                <geom name="link5_forearm" type="capsule" fromto="0 0 -0.26 0 0 -0.06" size="0.05"/>
                <geom name="link5_wrist" type="capsule" fromto="0 0.035 -0.09 0 0.035 -0.02" size="0.04"/>

                <!-- joint 6: a5 = 0, d6 = 0, alpha5 = pi/2 [FCI] -->
                <body name="link6" quat="0.7071068 0.7071068 0 0" gravcomp="1">
                  <inertial mass="1.666555" pos="6.0149e-2 -1.4117e-2 -1.0517e-2"
                            fullinertia="1.964e-3 4.354e-3 5.433e-3 1.09e-4 -1.158e-3 3.41e-4"/>
                  <!-- q6 in [-0.0175, 3.7525] rad [FCI] -->
                  <joint name="joint6" class="small_joint" range="-0.0175 3.7525"/>
                  <geom name="link6_joint" type="cylinder" fromto="0 0 -0.05 0 0 0.05" size="0.05"
                        class="arm_dark"/>
                  <geom name="link6_arm" type="capsule" fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <geom name="link6_j7_housing" type="cylinder" fromto="0.088 0.045 0 0.088 0 0"
                        size="0.045"/>

                  <!-- joint 7: a6 = 0.088 m, d7 = 0, alpha6 = pi/2 [FCI] -->
                  <body name="link7" pos="0.088 0 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
                    <inertial mass="7.35522e-01" pos="1.0517e-2 -4.252e-3 6.1597e-2"
                              fullinertia="1.2516e-2 1.0027e-2 4.815e-3 -4.28e-4 -1.196e-3 -7.41e-4"/>
                    <!-- q7 in [-2.8973, 2.8973] rad [FCI] -->
                    <joint name="joint7" class="small_joint" range="-2.8973 2.8973"/>
                    <geom name="link7_flange_housing" type="cylinder" fromto="0 0 0 0 0 0.1"
                          size="0.042" class="arm_dark"/>

                    <!-- flange: d = 0.107 m along z7 [FCI] -->
                    <body name="flange" pos="0 0 0.107" gravcomp="1">
                      <site name="flange" size="0.005" rgba="1 0 0 1"/>

                      <!-- Needle driver [EST]. Its shaft is coaxial with the flange axis z7 and
                           with the needle's rotation axis: the needle plane is perpendicular to
                           the shaft, as a surgeon holds a needle driver, and joint 7 does the
                           roll while the rest of the arm orbits the needle centre (radius R).
                           quat: mount angle of the driver about z7, chosen so that q7 is about
                           +pi/2 when the default stitch starts (theta = 0) at the default
                           placement, leaving room on both sides for the pi roll (q7 decreases
                           by pi during a clockwise stitch). -->
                      <body name="driver" childclass="driver" quat="0.58896 0 0 0.80817" gravcomp="1">
                        <!-- 20 mm aluminium adapter plate (density 2700 kg/m^3) -->
                        <geom name="driver_adapter" type="cylinder" fromto="0 0 0 0 0 0.02"
                              size="0.03" density="2700" rgba="0.3 0.3 0.32 1"/>
                        <!-- 150 mm shaft, z = 0.02 .. 0.17 m -->
                        <geom name="driver_shaft_0" class="driver_shaft" fromto="0 0 0.020 0 0 0.045"/>
                        <geom name="driver_shaft_1" class="driver_shaft" fromto="0 0 0.045 0 0 0.070"/>
                        <geom name="driver_shaft_2" class="driver_shaft" fromto="0 0 0.070 0 0 0.095"/>
                        <geom name="driver_shaft_3" class="driver_shaft" fromto="0 0 0.095 0 0 0.120"/>
                        <geom name="driver_shaft_4" class="driver_shaft" fromto="0 0 0.120 0 0 0.145"/>
                        <geom name="driver_shaft_5" class="driver_shaft" fromto="0 0 0.145 0 0 0.170"/>

                        <!-- Jaws: frame origin = grasp point on the wire, on the shaft axis, in
                             the needle plane (180 mm from the flange); x = radial direction of
                             the needle at the grasp (outward), z = shaft axis. The two blades
                             close across the wire along x. -->
                        <body name="jaws" pos="0 0 0.18" gravcomp="1">
                          <geom name="jaw_upper" class="driver_jaw" pos="0.00075 0 -0.004"/>
                          <geom name="jaw_lower" class="driver_jaw" pos="-0.00075 0 -0.004"/>

                          <!-- The needle is not in this file: stitchsim.robot.scene builds it with
                               MjSpec from the scenario's [needle] (radius, arc, wire diameter)
                               as a child body "needle" of the jaws; see models/scene.xml for
                               the default (SH) needle as built. -->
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
    <!-- Position servos: ctrlrange = joint range [FCI], forcerange = tau_max [FCI]
         (through the classes), kp / kv [MENAG]. -->
    <position name="actuator1" joint="joint1" class="big_joint" kp="4500" kv="450"
              ctrlrange="-2.8973 2.8973"/>
    <position name="actuator2" joint="joint2" class="big_joint" kp="4500" kv="450"
              ctrlrange="-1.7628 1.7628"/>
    <position name="actuator3" joint="joint3" class="big_joint" kp="3500" kv="350"
              ctrlrange="-2.8973 2.8973"/>
    <position name="actuator4" joint="joint4" class="big_joint" kp="3500" kv="350"
              ctrlrange="-3.0718 -0.0698"/>
    <position name="actuator5" joint="joint5" class="small_joint" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator6" joint="joint6" class="small_joint" ctrlrange="-0.0175 3.7525"/>
    <position name="actuator7" joint="joint7" class="small_joint" ctrlrange="-2.8973 2.8973"/>
  </actuator>

  <keyframe>
    <!-- Home posture [EST]: driver shaft horizontal, pointing away from the base, elbow up;
         the IK starts here and its posture task pulls toward it. -->
    <key name="home" qpos="0.33 0.34 0.03 -1.9 -1.77 1.8 0" ctrl="0.33 0.34 0.03 -1.9 -1.77 1.8 0"/>
  </keyframe>
</mujoco>
