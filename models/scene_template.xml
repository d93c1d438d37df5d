<!--
  stitchsim scene template: the arm (panda.xml) beside a table with the tissue block on it.
  stitchsim.robot.scene edits it with MjSpec for a scenario (block size, arm placement, the
  needle on the driver's jaws, cameras) before compiling; models/scene.xml is the result for
  the default scenario (scenarios/block_10x10.toml), generated: load that one to look at
  the scene, edit this one (and regenerate scene.xml) to change it.

  World frame: z up, floor at z = 0, table top at z = 0.75 m.
  Tissue frame (site "tissue_origin", the reference point (0, 0) of the 2D tissue model: the
  bottom corner of the cross-section at the free edge x = 0, at mid-depth):
      x_t = world +x   (across the block, toward the clamped edge x = W)
      y_t = world +z   (up; the top surface is y = H)
      n_t = x_t cross y_t = world -y   (along the block depth; the needle rotation axis)
  The static body "bench" carries the tissue frame, so the block, the clamp and the table are
  placed in tissue coordinates.

  The values below are a 100 x 100 mm cross-section, 40 mm deep. stitchsim.robot.scene
  resizes the block with mujoco.MjSpec (W, H, thickness) before compiling and moves the
  table edge, the clamp, the arm's base and pedestal, and the cameras with it.

  The arm stands on its own pedestal on the robot side of the table (world +y, i.e. -n_t),
  and the block sits at that table edge: the needle driver's shaft is parallel to the needle
  axis n_t and only a few millimetres above the tissue surface, so the wrist must be beyond
  the table edge to stay clear of the table top.

  Environment geoms: contype=1 conaffinity=2 (they collide with the arm, not each other).
-->
<mujoco model="stitchsim_scene">
  <include file="panda.xml"/>

  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <visual>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture name="floor_grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36"
             rgb2="0.26 0.28 0.3" width="512" height="512"/>
    <material name="floor_mat" texture="floor_grid" texrepeat="6 6" reflectance="0.05"/>
    <material name="tissue_mat" rgba="0.93 0.62 0.6 0.55" specular="0.2"/>
    <material name="table_mat" rgba="0.55 0.45 0.35 1"/>
    <material name="clamp_mat" rgba="0.3 0.32 0.36 1" specular="0.6"/>
  </asset>

  <default>
    <default class="environment">
      <geom contype="1" conaffinity="2" group="0"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0.3 0.6 2.5" dir="-0.1 -0.25 -1" directional="true"
           diffuse="0.6 0.6 0.6" castshadow="true"/>
    <light name="bite_spot" pos="0.03 -0.5 1.2" dir="0 0.6 -0.6" diffuse="0.5 0.5 0.5"
           cutoff="30" castshadow="false"/>
    <geom name="floor" class="environment" type="plane" size="3 3 0.05" material="floor_mat"/>

    <!-- The bench: a static body whose frame IS the tissue frame (quat = rot_x(+pi/2) maps
         x_t, y_t, n_t to world x, z, -y), at the table top (world z = 0.75 m). Everything on
         it is given in tissue coordinates, metres. -->
    <body name="bench" pos="0 0 0.75" quat="0.70710678 0.70710678 0 0">
      <site name="tissue_origin" size="0.003" rgba="0 0 1 1"/>
      <!-- W x H cross-section, thickness along n_t, centred on the mid-depth plane. -->
      <geom name="tissue" class="environment" type="box" pos="0.05 0.05 0"
            size="0.05 0.05 0.02" material="tissue_mat"/>
      <!-- Clamp on the fixed edge x = W: 15 mm jaw block, 5 mm over the block on each side. -->
      <geom name="clamp" class="environment" type="box" pos="0.1075 0.0525 0"
            size="0.0075 0.0525 0.025" material="clamp_mat"/>
      <!-- Table top (40 mm slab, top at y_t = 0), robot-side edge 5 mm in front of the
           block's near face n_t = -thickness/2, extending 0.6 m away from the robot. -->
      <geom name="table" class="environment" type="box" pos="0.05 -0.02 0.275"
            size="0.4 0.02 0.3" material="table_mat"/>
      <geom name="table_leg_0" class="environment" type="box" pos="-0.3 -0.395 0.075"
            size="0.025 0.355 0.025" material="table_mat"/>
      <geom name="table_leg_1" class="environment" type="box" pos="0.4 -0.395 0.075"
            size="0.025 0.355 0.025" material="table_mat"/>
      <geom name="table_leg_2" class="environment" type="box" pos="-0.3 -0.395 0.525"
            size="0.025 0.355 0.025" material="table_mat"/>
      <geom name="table_leg_3" class="environment" type="box" pos="0.4 -0.395 0.525"
            size="0.025 0.355 0.025" material="table_mat"/>
      <!-- "closeup" looks along the needle axis (-n_t) at the needle plane from beyond the far
           face of the translucent block: image x = x_t, image y = y_t, as in the 2D model. -->
      <camera name="closeup" pos="0.025 0.1 0.12" fovy="25"/>
    </body>

    <!-- Pedestal under the arm's base, sized and placed by stitchsim.robot.scene (values here:
         the default placement). The arm's base pose itself is set in code: compiled raw,
         this file leaves the base at the world origin. -->
    <body name="pedestal">
      <geom name="pedestal" class="environment" type="box" pos="-0.55 0.45 0.225"
            size="0.12 0.12 0.225" rgba="0.2 0.2 0.22 1"/>
    </body>

    <!-- Whole robot and table (re-aimed by stitchsim.robot.scene for the actual placement). -->
    <camera name="overview" pos="0.9 -1.2 1.6" xyaxes="0.8 0.6 0 -0.3 0.4 0.87" fovy="45"/>
  </worldbody>
</mujoco>
