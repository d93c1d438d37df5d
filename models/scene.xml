<!--
  stitchsim scene as built for block_10x10.toml (generated: do not edit).
  Regenerate it with python -m stitchsim.robot.scene, option write models/scene.xml,
  from models/scene_template.xml (table, block, clamp, cameras), models/panda.xml
  (the arm and needle driver) and the scenario (block size, [robot] placement,
  [needle], bite). tests/test_robot_model.py checks that it matches
  stitchsim.robot.scene.build_scenario_scene for that scenario. For another
  scenario, stitchsim feasibility with option scene-out writes the scene it checks.
-->
<mujoco model="stitchsim_scene">
  <compiler angle="radian" />
  <option timestep="0.001" integrator="implicitfast" />
  <size nkey="1" />
  <visual>
    <global offwidth="1280" offheight="720" />
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0 0 0" />
  </visual>
  <default>
    <default class="arm">
      <joint actuatorgravcomp="true" armature="0.1" damping="1" />
      <geom contype="2" group="1" rgba="0.93 0.93 0.95 1" density="0" />
      <default class="arm_dark">
        <geom rgba="0.25 0.25 0.27 1" />
      </default>
      <default class="big_joint">
        <joint actuatorfrcrange="-87 87" />
        <general forcerange="-87 87" input="pos" biastype="affine" biasprm="0 -1" />
      </default>
      <default class="small_joint">
        <joint actuatorfrcrange="-12 12" />
        <general forcerange="-12 12" input="pos" biastype="affine" gainprm="2000" biasprm="0 -2000 -200" />
      </default>
    </default>
    <default class="driver">
      <geom contype="2" group="1" rgba="0.72 0.74 0.78 1" density="7850" />
      <default class="driver_shaft">
        <geom size="0.002 0 0" type="capsule" />
      </default>
      <default class="driver_jaw">
        <geom size="0.0005 0.001 0.006" type="box" contype="0" conaffinity="0" rgba="0.55 0.57 0.6 1" />
      </default>
    </default>
    <default class="environment">
      <geom conaffinity="2" />
    </default>
  </default>
  <asset>
    <texture type="2d" colorspace="auto" name="floor_grid" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.3" width="512" height="512" />
    <material name="floor_mat" texture="floor_grid" texrepeat="6 6" reflectance="0.05" />
    <material name="tissue_mat" specular="0.2" rgba="0.93 0.62 0.6 0.55" />
    <material name="table_mat" rgba="0.55 0.45 0.35 1" />
    <material name="clamp_mat" specular="0.6" rgba="0.3 0.32 0.36 1" />
  </asset>
  <worldbody>
    <geom name="floor" class="environment" size="3.0 3.0 0.05" type="plane" material="floor_mat" />
    <camera name="overview" quat="0.824124756524272 0.44438368251919386 0.1666853953347362 0.3091237735545301" pos="0.8364564867711318 -1.033804703028751 1.848956486771132" />
    <light name="sun" pos="0.3 0.6 2.5" dir="-0.09656090991705353 -0.2414022747926338 -0.9656090991705352" diffuse="0.6 0.6 0.6" type="directional" />
    <light name="bite_spot" castshadow="false" pos="0.03 -0.5 1.2" dir="0.0 0.7071067811865475 -0.7071067811865475" cutoff="30" diffuse="0.5 0.5 0.5" />
    <body name="base" childclass="arm" pos="-0.5500000000000002 0.4500000000000001 0.44999999999999996" quat="0.9455185755993168 0.0 0.0 -0.3255681544571567" gravcomp="1">
      <inertial pos="-0.041018 -0.00014 0.049974" quat="0.006304743395559476 0.7512445646474637 0.007417745723970082 0.6599521432245956" mass="0.629769" diaginertia="0.004304650123430995 0.0038798390919025393 0.0031305107846664577" />
      <geom name="link0_column" size="0.065 0.07" pos="0.0 0.0 0.07" quat="6.123233995736766e-17 1.0 0.0 0.0" type="cylinder" />
      <geom name="link0_foot" class="arm_dark" size="0.08 0.07 0.04" pos="-0.07 0.0 0.04" type="box" />
      <body name="link1" pos="0.0 0.0 0.333" gravcomp="1">
        <inertial pos="0.003875 0.002081 -0.04762" quat="0.7115491591649379 0.0063435381667687665 -0.013112159869966214 0.7024853200450121" mass="4.970684" diaginertia="0.7071370144886014 0.7034354292338572 0.008524556277543102" />
        <joint name="joint1" class="big_joint" range="-2.8973 2.8973" />
        <geom name="link1_column" size="0.06 0.06" pos="0.0 0.0 -0.13" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" />
        <geom name="link1_shoulder" size="0.06 0.06" quat="0.7071067811865476 0.7071067811865475 0.0 -0.0" type="cylinder" />
        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0.0 0.0" gravcomp="1">
          <inertial pos="-0.003141 -0.02872 0.003495" quat="-0.16817480284289127 0.8283658833137916 -0.1228775526580429 0.5200272166947526" mass="0.646926" diaginertia="0.031032642565176665 0.028300106936833876 0.002734250497989519" />
          <joint name="joint2" class="big_joint" range="-1.7628 1.7628" />
          <geom name="link2_upper_arm" size="0.06 0.1" pos="0.0 -0.1 0.0" quat="0.7071067811865476 -0.7071067811865475 0.0 0.0" type="capsule" />
          <body name="link3" pos="0.0 -0.316 0.0" quat="0.7071067811865476 0.7071067811865476 0.0 0.0" gravcomp="1">
            <inertial pos="0.027518 0.039252 -0.066502" quat="0.6627688154510456 -0.006783331530300737 0.2520531687823756 0.7050962230686904" mass="3.228604" diaginertia="0.04150138828861057 0.04147925727066558 0.0012463544407238258" />
            <joint name="joint3" class="big_joint" range="-2.8973 2.8973" />
            <geom name="link3_upper_arm" size="0.06 0.045" pos="0.0 0.0 -0.085" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" />
            <geom name="link3_elbow" size="0.055 0.04125" pos="0.04125 0.0 0.0" quat="0.7071067811865476 0.0 -0.7071067811865475 0.0" type="capsule" />
            <body name="link4" pos="0.0825 0.0 0.0" quat="0.7071067811865476 0.7071067811865476 0.0 0.0" gravcomp="1">
              <inertial pos="-0.05317 0.104419 0.027454" quat="0.6505803380648963 0.5298217208852506 -0.09620337157529757 0.5355175805695881" mass="3.587895" diaginertia="0.03495964042412708 0.028148276242039784 0.010620083333833187" />
              <joint name="joint4" class="big_joint" range="-3.0718 -0.0698" />
              <geom name="link4_elbow" class="arm_dark" size="0.055 0.055" quat="6.123233995736766e-17 1.0 0.0 0.0" type="cylinder" />
              <geom name="link4_forearm" size="0.05 0.06875" pos="-0.04125 0.055 0.0" quat="0.7071067811865476 0.5656854249492379 0.42426406871192845 -0.0" type="capsule" />
              <body name="link5" pos="-0.0825 0.384 0.0" quat="0.7071067811865476 -0.7071067811865476 0.0 0.0" gravcomp="1">
                <inertial pos="-0.011953 0.041065 -0.038437" quat="0.987313261388638 -0.012195349714457498 0.07191866671900189 -0.1410372387308908" mass="1.225946" diaginertia="0.036762538266730434 0.028853091260661566 0.008034370472607995" />
                <joint name="joint5" class="small_joint" range="-2.8973 2.8973" />
                <geom name="link5_forearm" size="0.05 0.1" pos="0.0 0.0 -0.16" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" />
                <geom name="link5_wrist" size="0.04 0.034999999999999996" pos="0.0 0.035 -0.055" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" />
                <body name="link6" quat="0.7071067811865476 0.7071067811865476 0.0 0.0" gravcomp="1">
                  <inertial pos="0.060149 -0.014117 -0.010517" quat="0.10107538106878017 0.593319902124511 0.028722697791211893 0.7980791111890853" mass="1.666555" diaginertia="0.005842761226567756 0.004310373704197246 0.0015978650692349983" />
                  <joint name="joint6" class="small_joint" range="-0.0175 3.7525" />
                  <geom name="link6_joint" class="arm_dark" size="0.05 0.05" quat="6.123233995736766e-17 1.0 0.0 0.0" type="cylinder" />
                  <geom name="link6_arm" size="0.045 0.044" pos="0.044 0.0 0.0" quat="0.7071067811865476 0.0 -0.7071067811865475 0.0" type="capsule" />
                  <geom name="link6_j7_housing" size="0.045 0.0225" pos="0.088 0.0225 0.0" quat="0.7071067811865476 -0.7071067811865475 0.0 0.0" type="cylinder" />
                  <body name="link7" pos="0.088 0.0 0.0" quat="0.7071067811865476 0.7071067811865476 0.0 0.0" gravcomp="1">
                    <inertial pos="0.010517 -0.004252 0.061597" quat="0.9929385219121223 -0.07620412059109807 0.07335951841924426 -0.05370665475716065" mass="0.735522" diaginertia="0.012734492874724498 0.01010547714435624 0.004518029980919319" />
                    <joint name="joint7" class="small_joint" range="-2.8973 2.8973" />
                    <geom name="link7_flange_housing" class="arm_dark" size="0.042 0.05" pos="0.0 0.0 0.05" quat="6.123233995736766e-17 1.0 0.0 0.0" type="cylinder" />
                    <body name="flange" pos="0.0 0.0 0.107" gravcomp="1">
                      <site name="flange" rgba="1 0 0 1" />
                      <body name="driver" childclass="driver" quat="0.5889562806055934 0.0 0.0 0.8081648962527547" gravcomp="1">
                        <geom name="driver_adapter" size="0.03 0.01" pos="0.0 0.0 0.01" quat="6.123233995736766e-17 1.0 0.0 0.0" type="cylinder" rgba="0.3 0.3 0.32 1" density="2700" />
                        <geom name="driver_shaft_0" class="driver_shaft" size="0.002 0.012499999999999999" pos="0.0 0.0 0.0325" quat="6.123233995736766e-17 1.0 0.0 0.0" />
                        <geom name="driver_shaft_1" class="driver_shaft" size="0.002 0.012500000000000004" pos="0.0 0.0 0.0575" quat="6.123233995736766e-17 1.0 0.0 0.0" />
                        <geom name="driver_shaft_2" class="driver_shaft" size="0.002 0.012499999999999997" pos="0.0 0.0 0.0825" quat="6.123233995736766e-17 1.0 0.0 0.0" />
                        <geom name="driver_shaft_3" class="driver_shaft" size="0.002 0.012499999999999997" pos="0.0 0.0 0.1075" quat="6.123233995736766e-17 1.0 0.0 0.0" />
                        <geom name="driver_shaft_4" class="driver_shaft" size="0.002 0.012499999999999997" pos="0.0 0.0 0.1325" quat="6.123233995736766e-17 1.0 0.0 0.0" />
                        <geom name="driver_shaft_5" class="driver_shaft" size="0.002 0.012500000000000011" pos="0.0 0.0 0.1575" quat="6.123233995736766e-17 1.0 0.0 0.0" />
                        <body name="jaws" pos="0.0 0.0 0.18" gravcomp="1">
                          <geom name="jaw_upper" class="driver_jaw" pos="0.00083 0.0 -0.004" />
                          <geom name="jaw_lower" class="driver_jaw" pos="-0.00083 0.0 -0.004" />
                          <body name="needle" pos="-0.00888 0.0 0.0" quat="0.17410813759359606 0.0 0.0 -0.9847265389049334" gravcomp="1">
                            <geom name="needle_wire_00" size="0.00033 0.0007739429955992047" pos="0.008812546423374205 0.0007709979088411708 0.0" quat="0.7071067811865476 0.7044160264027586 0.061628416716219166 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_01" size="0.00033 0.0007739429955992044" pos="0.008544781659663638 0.00228956734520714 0.0" quat="0.7071067811865476 0.6830127018922194 0.18301270189221913 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_02" size="0.00033 0.0007739429955992044" pos="0.008017388029092342 0.003738569436365969 0.0" quat="0.7071067811865476 0.6408563820557884 0.29883623873012016 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_03" size="0.00033 0.0007739429955992049" pos="0.00724639012025117 0.005073976987008235 0.0" quat="0.7071067811865476 0.5792279653395691 0.405579787672639 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_04" size="0.00033 0.0007739429955992047" pos="0.0062552143144564976 0.0062552143144564976 0.0" quat="0.7071067811865476 0.5000000000000001 0.4999999999999998 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_05" size="0.00033 0.0007739429955992043" pos="0.0050739769870082356 0.00724639012025117 0.0" quat="0.7071067811865476 0.40557978767263886 0.5792279653395691 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_06" size="0.00033 0.0007739429955992048" pos="0.00373856943636597 0.00801738802909234 0.0" quat="0.7071067811865476 0.29883623873011966 0.6408563820557884 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_07" size="0.00033 0.0007739429955992049" pos="0.002289567345207141 0.008544781659663638 0.0" quat="0.7071067811865476 0.1830127018922198 0.6830127018922191 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_08" size="0.00033 0.0007739429955992047" pos="0.0007709979088411714 0.008812546423374205 0.0" quat="0.7071067811865476 0.061628416716219166 0.7044160264027586 -0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_09" size="0.00033 0.0007739429955992049" pos="-0.0007709979088411703 0.008812546423374205 0.0" quat="0.7071067811865476 -0.06162841671621916 0.7044160264027586 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_10" size="0.00033 0.0007739429955992047" pos="-0.00228956734520714 0.008544781659663638 0.0" quat="0.7071067811865476 -0.18301270189221905 0.6830127018922193 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_11" size="0.00033 0.0007739429955992041" pos="-0.0037385694363659683 0.008017388029092342 0.0" quat="0.7071067811865476 -0.2988362387301203 0.6408563820557882 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_12" size="0.00033 0.0007739429955992055" pos="-0.005073976987008235 0.00724639012025117 0.0" quat="0.7071067811865476 -0.40557978767263864 0.5792279653395694 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_13" size="0.00033 0.0007739429955992037" pos="-0.0062552143144564976 0.0062552143144564976 0.0" quat="0.7071067811865476 -0.5 0.5 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_14" size="0.00033 0.0007739429955992058" pos="-0.00724639012025117 0.005073976987008235 0.0" quat="0.7071067811865476 -0.5792279653395691 0.40557978767263886 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_15" size="0.00033 0.0007739429955992034" pos="-0.008017388029092342 0.00373856943636597 0.0" quat="0.7071067811865476 -0.6408563820557884 0.2988362387301198 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_16" size="0.00033 0.0007739429955992041" pos="-0.008544781659663638 0.0022895673452071425 0.0" quat="0.7071067811865476 -0.6830127018922191 0.18301270189222 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <geom name="needle_wire_17" size="0.00033 0.0007739429955992055" pos="-0.008812546423374205 0.0007709979088411728 0.0" quat="0.7071067811865476 -0.7044160264027587 0.061628416716219096 0.0" type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.9 1" />
                            <site name="needle_centre" size="0.001" rgba="0 1 0 1" />
                            <site name="needle_tip" size="0.0006" pos="0.00888 0.0 0.0" rgba="1 0 0 1" />
                            <site name="needle_grasp" size="0.0006" pos="-0.008341629690084725 0.00304493253020441 0.0" rgba="0 0 1 1" />
                            <site name="needle_swage" size="0.0006" pos="-0.00888 1.0874863576428498e-18 0.0" rgba="1 1 0 1" />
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
    </body>
    <body name="bench" pos="0.0 0.0 0.75" quat="0.7071067811865476 0.7071067811865476 0.0 0.0">
      <geom name="tissue" class="environment" size="0.05 0.05 0.0022756" pos="0.05 0.05 0.0" type="box" material="tissue_mat" />
      <geom name="clamp" class="environment" size="0.0075 0.052500000000000005 0.0072756" pos="0.10750000000000001 0.052500000000000005 0.0" type="box" material="clamp_mat" />
      <geom name="table" class="environment" size="0.4 0.02 0.3" pos="0.05 -0.02 0.2927244" type="box" material="table_mat" />
      <geom name="table_leg_0" class="environment" size="0.025 0.355 0.025" pos="-0.30000000000000004 -0.395 0.0427244" type="box" material="table_mat" />
      <geom name="table_leg_1" class="environment" size="0.025 0.355 0.025" pos="0.4 -0.395 0.0427244" type="box" material="table_mat" />
      <geom name="table_leg_2" class="environment" size="0.025 0.355 0.025" pos="-0.30000000000000004 -0.395 0.5427243999999999" type="box" material="table_mat" />
      <geom name="table_leg_3" class="environment" size="0.025 0.355 0.025" pos="0.4 -0.395 0.5427243999999999" type="box" material="table_mat" />
      <site name="tissue_origin" size="0.003" rgba="0 0 1 1" />
      <camera name="closeup" pos="0.025 0.1 0.1022756" fovy="25" />
    </body>
    <body name="pedestal">
      <geom name="pedestal" class="environment" size="0.12 0.12 0.22499999999999998" pos="-0.5500000000000002 0.4500000000000001 0.22499999999999998" quat="0.9455185755993168 0.0 0.0 -0.3255681544571567" type="box" rgba="0.2 0.2 0.22 1" />
    </body>
  </worldbody>
  <actuator>
    <general name="actuator1" class="big_joint" joint="joint1" ctrlrange="-2.8973 2.8973" gainprm="4500" biasprm="0 -4500 -450" />
    <general name="actuator2" class="big_joint" joint="joint2" ctrlrange="-1.7628 1.7628" gainprm="4500" biasprm="0 -4500 -450" />
    <general name="actuator3" class="big_joint" joint="joint3" ctrlrange="-2.8973 2.8973" gainprm="3500" biasprm="0 -3500 -350" />
    <general name="actuator4" class="big_joint" joint="joint4" ctrlrange="-3.0718 -0.0698" gainprm="3500" biasprm="0 -3500 -350" />
    <general name="actuator5" class="small_joint" joint="joint5" ctrlrange="-2.8973 2.8973" />
    <general name="actuator6" class="small_joint" joint="joint6" ctrlrange="-0.0175 3.7525" />
    <general name="actuator7" class="small_joint" joint="joint7" ctrlrange="-2.8973 2.8973" />
  </actuator>
  <custom>
    <numeric name="joint_velocity_limit" size="7" data="2.175 2.175 2.175 2.175 2.61 2.61 2.61" />
  </custom>
  <keyframe>
    <key name="home" qpos="0.33 0.34 0.03 -1.9 -1.77 1.8 0" ctrl="0.33 0.34 0.03 -1.9 -1.77 1.8 0" />
  </keyframe>
</mujoco>
