<!--
  The gantry of gantry.xml with servo drives (the default, [rig] drive = "servo"): each axis a
  servo amplifier in velocity mode, a PI velocity loop whose force is clamped to the motor's
  peak rating (gantry_sim.rig.servo). Written by scripts/fit_axis_mechanics.py (its servo
  write mode, see its docstring) from gantry.xml and models/servo-figures.json: edit those,
  not this file. Masses, stiffnesses, dampings and loop gains are fitted to the rig's axis
  models; models/README.md ("The servo drives") lists each with its source.
-->
<mujoco model="gantry">
  <compiler angle="radian" autolimits="true" />

  <!-- 0.5 ms, implicitfast: the step resolves the velocity loops (each loop's time constant
       over its carriage is at least two steps) and the figures converge: a run at a 4 times
       finer step gives the same errors and motor forces within a few per cent (gantry-sim
       study convergence). No auto-reset: a diverging run must stop with an error, never
       restart silently. Sleep: bodies at rest (the parked parts) are skipped until moved,
       which changes no result (tested). -->
  <!-- noslip_iterations: MuJoCo's friction constraints are soft (a carriage under a force
       below its Coulomb friction crept at 94 % of its free speed); five iterations of the
       no-slip solver make a carriage at rest stick and the parts ride the belt without
       slipping (tests/test_gantry_sim/test_rig_effects.py). -->
  <option timestep="0.0005" integrator="implicitfast" noslip_iterations="5">
    <flag autoreset="disable" sleep="enable" />
  </option>

  <default>
    <default class="gantry">
      <geom contype="0" conaffinity="0" group="1" />
      <joint type="slide" limited="false" armature="0" />
      <default class="x">
        <joint axis="1 0 0" />
        <geom rgba="0.55 0.57 0.62 1" />
      </default>
      <default class="y">
        <joint axis="0 1 0" />
        <geom rgba="0.35 0.47 0.70 1" />
      </default>
      <default class="z">
        <joint axis="0 0 1" />
        <geom rgba="0.80 0.50 0.20 1" />
      </default>
      <default class="absorber">
        <geom type="box" rgba="0.3 0.3 0.3 0.4" group="2" />
      </default>
    </default>
    <default class="part">
      <geom type="box" size="0.01 0.01 0.01" mass="0.01" rgba="0.85 0.2 0.2 1" friction="1 0.01 0.001" contype="1" conaffinity="1" condim="3" />
    </default>
    <default class="fixture">
      <geom contype="1" conaffinity="1" rgba="0.25 0.25 0.27 1" friction="1 0.01 0.001" />
    </default>
  </default>

  <worldbody>
    <!-- Conveyor: a static belt whose surface moves at the rig's 0.0575 m/s along X. -->
    <geom name="conveyor_belt" class="fixture" type="box" size="0.6 0.05 0.01" pos="0.1 0.35 0.09" surfacevel="0.0575 0 0" rgba="0.15 0.15 0.15 1" />
    <geom name="conveyor_frame_left" class="gantry" type="box" size="0.6 0.005 0.02" pos="0.1 0.295 0.09" rgba="0.5 0.5 0.5 1" />
    <geom name="conveyor_frame_right" class="gantry" type="box" size="0.6 0.005 0.02" pos="0.1 0.405 0.09" rgba="0.5 0.5 0.5 1" />
    <!-- Bin beside the conveyor, under the gantry's home position. -->
    <geom name="bin_floor" class="fixture" type="box" size="0.06 0.06 0.005" pos="0 0.2 0.005" />
    <geom name="bin_wall_xm" class="fixture" type="box" size="0.005 0.06 0.03" pos="-0.065 0.2 0.03" />
    <geom name="bin_wall_xp" class="fixture" type="box" size="0.005 0.06 0.03" pos="0.065 0.2 0.03" />
    <geom name="bin_wall_ym" class="fixture" type="box" size="0.06 0.005 0.03" pos="0 0.135 0.03" />
    <geom name="bin_wall_yp" class="fixture" type="box" size="0.06 0.005 0.03" pos="0 0.265 0.03" />
    <site name="bin_center" pos="0 0.2 0.01" size="0.005" />
    <site name="part_arrival" pos="-0.01725 0.35 0.111" size="0.005" />

    <!-- End stops: each carriage joint is limited to the axis's travel (models/README.md), so
         an axis driven past it hits a stop (MuJoCo joint limit) that the runs report.
         Friction: each carriage's Coulomb friction (frictionloss, N) and viscous friction
         (damping, N s/m) on its guides (models/README.md); a scenario may change them
         (gantry_sim.rig.axis_rig), and the force ripple, the Stribeck term and the encoders'
         resolution, which MuJoCo does not model, act from the simulator. -->

    <!-- X axis: carriage (20 kg) and its flexible frame, bridge and tuned mass. -->
    <body name="x_carriage" childclass="x" pos="0 0.2 0.45">
      <inertial pos="0 0 0" mass="20" diaginertia="0.5 0.5 0.5" />
      <joint name="x_carriage" class="x" frictionloss="10" damping="20" limited="true" solreflimit="0.002 1" solimplimit="0.99 0.999 0.001" range="-0.15 0.35" />
      <geom name="x_carriage_geom" class="x" type="box" size="0.04 0.3 0.02" />
      <body name="x_frame" pos="0 0 0.03">
        <inertial pos="0 0 0" mass="11.7687" diaginertia="0.3 0.3 0.3" />
        <joint name="x_frame" class="x" stiffness="1.2107e+06" damping="12525.8" />
        <geom name="x_frame_geom" class="x" type="box" size="0.03 0.28 0.01" />
        <body name="x_absorber" pos="0 -0.25 0.03">
          <inertial pos="0 0 0" mass="34.3353" diaginertia="0.5 0.5 0.5" />
          <joint name="x_absorber" class="x" stiffness="728366" damping="1020.38" />
          <geom name="x_absorber_geom" class="absorber" size="0.03 0.03 0.02" />
        </body>
        <!-- The bridge carries the Y and Z axes: 4.70 kg of its own, 15 kg with them. -->
        <body name="x_bridge" pos="0 0 0.03">
          <inertial pos="0 0 0" mass="2" diaginertia="0.2 0.2 0.2" />
          <joint name="x_bridge" class="x" stiffness="5.87338e+06" damping="1087.36" />
          <geom name="x_bridge_geom" class="x" type="box" size="0.02 0.3 0.015" />

          <!-- Y axis: carriage (3 kg), head (4 kg with the Z axis) and two tuned masses. -->
          <body name="y_carriage" childclass="y" pos="0 0 -0.06">
            <inertial pos="0 0 0" mass="3" diaginertia="0.05 0.05 0.05" />
            <joint name="y_carriage" class="y" frictionloss="5" damping="10" limited="true" solreflimit="0.002 1" solimplimit="0.99 0.999 0.001" range="-0.15 0.35" />
            <geom name="y_carriage_geom" class="y" type="box" size="0.05 0.04 0.02" />
            <body name="y_head" pos="0 0 -0.03">
              <inertial pos="0 0 0" mass="2.2" diaginertia="0.03 0.03 0.03" />
              <joint name="y_head" class="y" stiffness="6.72878e+06" damping="2855.53" />
              <geom name="y_head_geom" class="y" type="box" size="0.04 0.03 0.01" />
              <body name="y_absorber_a" pos="0.06 0 0">
                <inertial pos="0 0 0" mass="3" diaginertia="0.02 0.02 0.02" />
                <joint name="y_absorber_a" class="y" stiffness="4747.01" damping="66.5822" />
                <geom name="y_absorber_a_geom" class="absorber" size="0.015 0.015 0.015" />
              </body>
              <body name="y_absorber_b" pos="-0.06 0 0">
                <inertial pos="0 0 0" mass="3" diaginertia="0.005 0.005 0.005" />
                <joint name="y_absorber_b" class="y" stiffness="1630.3" damping="21.0114" />
                <geom name="y_absorber_b_geom" class="absorber" size="0.01 0.01 0.01" />
              </body>

              <!-- Z axis, counterbalanced: carriage (1.5 kg) with the gripper, quill (33 g)
                   carrying the position encoder. -->
              <body name="z_carriage" childclass="z" pos="0 0 -0.292" gravcomp="1">
                <inertial pos="0 0 0" mass="1.5" diaginertia="0.01 0.01 0.01" />
                <joint name="z_carriage" class="z" frictionloss="2" damping="5" limited="true" solreflimit="0.002 1" solimplimit="0.99 0.999 0.001" range="-0.1 0.1" armature="6.24" />
                <geom name="z_carriage_geom" class="z" type="box" size="0.012 0.012 0.1" pos="0 0 0.1" />
                <geom name="gripper_pad" class="z" type="cylinder" size="0.008 0.004" pos="0 0 -0.004" rgba="0.1 0.1 0.1 1" />
                <site name="gripper" pos="0 0 -0.008" size="0.004" />
                <body name="z_quill" pos="0.02 0 0.05" gravcomp="1">
                  <inertial pos="0 0 0" mass="0.3" diaginertia="1e-4 1e-4 1e-4" />
                  <joint name="z_quill" class="z" stiffness="20" damping="105.862" />
                  <geom name="z_quill_geom" class="z" type="box" size="0.004 0.004 0.03" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- Parts: a pool parked in the air beside the rig (gravity compensated while parked);
         each cycle one is placed at the arrival spot, and a placed one is parked again. -->
    <body name="part_0" pos="-0.60 -0.3 0.5" gravcomp="1">
      <freejoint name="part_0_free" />
      <geom name="part_0_geom" class="part" />
    </body>
    <body name="part_1" pos="-0.55 -0.3 0.5" gravcomp="1">
      <freejoint name="part_1_free" />
      <geom name="part_1_geom" class="part" />
    </body>
    <body name="part_2" pos="-0.50 -0.3 0.5" gravcomp="1">
      <freejoint name="part_2_free" />
      <geom name="part_2_geom" class="part" />
    </body>
    <body name="part_3" pos="-0.45 -0.3 0.5" gravcomp="1">
      <freejoint name="part_3_free" />
      <geom name="part_3_geom" class="part" />
    </body>
  </worldbody>

  <equality>
    <!-- Grasp: switched on at the pick after writing the current relative pose. -->
    <weld name="grasp_0" body1="z_carriage" body2="part_0" active="false" />
    <weld name="grasp_1" body1="z_carriage" body2="part_1" active="false" />
    <weld name="grasp_2" body1="z_carriage" body2="part_2" active="false" />
    <weld name="grasp_3" body1="z_carriage" body2="part_3" active="false" />
  </equality>

  <tendon>
    <!-- Measured positions: the sum of the joint positions up to the measured body. -->
    <fixed name="x_measured">
      <joint joint="x_carriage" coef="1" />
      <joint joint="x_frame" coef="1" />
      <joint joint="x_bridge" coef="1" />
    </fixed>
    <fixed name="y_measured">
      <joint joint="y_carriage" coef="1" />
      <joint joint="y_head" coef="1" />
    </fixed>
    <fixed name="z_measured">
      <joint joint="z_carriage" coef="1" />
      <joint joint="z_quill" coef="1" />
    </fixed>
    <!-- The drives' lines: Z's acts on the carriage and, weakly, the quill. -->
    <fixed name="x_drive_line" actuatorfrclimited="true" actuatorfrcrange="-1000 1000">
      <joint joint="x_carriage" coef="1" />
    </fixed>
    <fixed name="y_drive_line" actuatorfrclimited="true" actuatorfrcrange="-300 300">
      <joint joint="y_carriage" coef="1" />
    </fixed>
    <fixed name="z_drive_line" actuatorfrclimited="true" actuatorfrcrange="-1255.4 1255.4">
      <joint joint="z_carriage" coef="1" />
      <joint joint="z_quill" coef="0.083518" />
    </fixed>
  </tendon>

  <actuator>
    <!-- Servo amplifiers in velocity mode (gantry_sim.rig.servo): the command u (V) sets
         the velocity demand Kvc u; a PI velocity loop, the proportional part <axis>_drive,
         kv (Kvc u - v), after a first-order lag on Y and Z standing for the drive's delay,
         and the integral part <axis>_drive_i, ki (Kvc integral(u) - q), both on the axis's
         drive tendon, whose actuatorfrcrange clamps their sum to the peak force rating. -->
    <general name="x_drive" tendon="x_drive_line" ctrlrange="-10 10" gainprm="1620.48" biastype="affine" biasprm="0 0 -20000" />
    <general name="x_drive_i" tendon="x_drive_line" ctrlrange="-10 10" dyntype="integrator" gainprm="242220" biastype="affine" biasprm="0 -2.98949e+06 0" />
    <general name="y_drive" tendon="y_drive_line" ctrlrange="-10 10" dyntype="filterexact" actearly="true" dynprm="0.000726" gainprm="428.358" biastype="affine" biasprm="0 0 -2855.53" />
    <general name="y_drive_i" tendon="y_drive_line" ctrlrange="-10 10" dyntype="integrator" gainprm="66064.7" biastype="affine" biasprm="0 -440402 0" />
    <general name="z_drive" tendon="z_drive_line" ctrlrange="-10 10" dyntype="filterexact" actearly="true" dynprm="0.000746" gainprm="94.4152" biastype="affine" biasprm="0 0 -4720.29" />
    <general name="z_drive_i" tendon="z_drive_line" ctrlrange="-10 10" dyntype="integrator" gainprm="13383.3" biastype="affine" biasprm="0 -669096 0" />
  </actuator>

  <sensor>
    <tendonpos name="x_position" tendon="x_measured" />
    <tendonpos name="y_position" tendon="y_measured" />
    <tendonpos name="z_position" tendon="z_measured" />
  </sensor>
</mujoco>
