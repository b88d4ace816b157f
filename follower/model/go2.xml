<!--
  Unitree Go2: tandem's robot description, the one file that the controller and both simulators
  read (parsed by tandem-follower's `model::mjcf`).

  Figures: link masses, centres of mass, principal inertias and their orientations, joint origins,
  axes, names, position and torque limits, armature, damping, friction loss, foot spheres and
  collision primitives are those of the MuJoCo Menagerie Go2 (unitree_go2, model revision
  2025-02-16); the IMU and LiDAR mounting poses are the URDF's `imu` and `radar` frames; the
  velocity limits, which MJCF joints cannot carry, are the URDF's and live in <custom>.
  Only collision primitives are described; there are no meshes.

  Conventions (docs/conventions.md): SI units; base frame x forward, y left, z up; legs FL, FR, RL,
  RR; joints hip (abduction, x), thigh (y), calf (knee, y).
-->
<mujoco model="go2">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>

  <default>
    <default class="go2">
      <joint type="hinge" axis="0 1 0" damping="2" armature="0.01" frictionloss="0.2"/>
      <geom friction="0.6 0.005 0.0001" margin="0.001" condim="1"/>
      <motor ctrlrange="-23.7 23.7"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-1.0472 1.0472"/>
      </default>
      <default class="front_thigh">
        <joint range="-1.5708 3.4907"/>
      </default>
      <default class="rear_thigh">
        <joint range="-0.5236 4.5379"/>
      </default>
      <default class="knee">
        <joint range="-2.7227 -0.83776"/>
        <motor ctrlrange="-45.43 45.43"/>
      </default>
      <!-- Foot contact as in the menagerie: soft (solimp), torsional and rolling friction
           (condim 6), and priority over the ground's friction coefficients. -->
      <default class="foot">
        <geom type="sphere" size="0.022" pos="-0.002 0 -0.213" priority="1" condim="6"
          friction="0.8 0.02 0.01" solimp="0.015 1 0.022"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.29" childclass="go2">
      <freejoint name="root"/>
      <inertial mass="6.921" pos="0.021112 0 -0.005366"
        quat="-0.000543471 0.713435 -0.00173769 0.700719" diaginertia="0.107027 0.0980771 0.0244531"/>
      <geom name="trunk" type="box" size="0.1881 0.04675 0.057"/>
      <geom name="head_upper" type="cylinder" size="0.05 0.045" pos="0.285 0 0.01"/>
      <geom name="head_lower" type="sphere" size="0.047" pos="0.293 0 -0.06"/>
      <site name="imu" pos="-0.02557 0 0.04232"/>
      <!-- L1 LiDAR: the URDF `radar` frame, rpy (0, 2.8782, 0). Users report that real clouds
           need a calibrated orientation; treat this as the nominal mounting. -->
      <site name="lidar" pos="0.28945 0 -0.046825" quat="0.1313159683 0 0.9913405653 0"/>

      <!-- Front left -->
      <body name="FL_hip" pos="0.1934 0.0465 0">
        <inertial mass="0.678" pos="-0.0054 0.00194 -0.000105"
          quat="0.497014 0.499245 0.505462 0.498237" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom name="FL_hip" type="cylinder" size="0.046 0.02" pos="0 0.08 0" quat="0.707107 0.707107 0 0"/>
        <body name="FL_thigh" pos="0 0.0955 0">
          <inertial mass="1.152" pos="-0.00374 -0.0223 -0.0327"
            quat="0.829533 0.0847635 -0.0200632 0.551623" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="FL_thigh_joint" class="front_thigh"/>
          <geom name="FL_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" quat="0.707107 0 0.707107 0"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial mass="0.241352" pos="0.00629595 -0.000622121 -0.141417"
              quat="0.710672 0.00154099 -0.00450087 0.703508" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom name="FL_calf_upper" type="cylinder" size="0.012 0.06" pos="0.008 0 -0.06" quat="0.994493 0 -0.104807 0"/>
            <geom name="FL_calf_lower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" quat="0.999688 0 0.0249974 0"/>
            <geom name="FL_foot" class="foot"/>
          </body>
        </body>
      </body>

      <!-- Front right -->
      <body name="FR_hip" pos="0.1934 -0.0465 0">
        <inertial mass="0.678" pos="-0.0054 -0.00194 -0.000105"
          quat="0.498237 0.505462 0.499245 0.497014" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom name="FR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" quat="0.707107 0.707107 0 0"/>
        <body name="FR_thigh" pos="0 -0.0955 0">
          <inertial mass="1.152" pos="-0.00374 0.0223 -0.0327"
            quat="0.551623 -0.0200632 0.0847635 0.829533" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="FR_thigh_joint" class="front_thigh"/>
          <geom name="FR_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" quat="0.707107 0 0.707107 0"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial mass="0.241352" pos="0.00629595 0.000622121 -0.141417"
              quat="0.703508 -0.00450087 0.00154099 0.710672" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom name="FR_calf_upper" type="cylinder" size="0.013 0.06" pos="0.01 0 -0.06" quat="0.995004 0 -0.0998334 0"/>
            <geom name="FR_calf_lower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" quat="0.999688 0 0.0249974 0"/>
            <geom name="FR_foot" class="foot"/>
          </body>
        </body>
      </body>

      <!-- Rear left -->
      <body name="RL_hip" pos="-0.1934 0.0465 0">
        <inertial mass="0.678" pos="0.0054 0.00194 -0.000105"
          quat="0.505462 0.498237 0.497014 0.499245" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom name="RL_hip" type="cylinder" size="0.046 0.02" pos="0 0.08 0" quat="0.707107 0.707107 0 0"/>
        <body name="RL_thigh" pos="0 0.0955 0">
          <inertial mass="1.152" pos="-0.00374 -0.0223 -0.0327"
            quat="0.829533 0.0847635 -0.0200632 0.551623" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="RL_thigh_joint" class="rear_thigh"/>
          <geom name="RL_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" quat="0.707107 0 0.707107 0"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial mass="0.241352" pos="0.00629595 -0.000622121 -0.141417"
              quat="0.710672 0.00154099 -0.00450087 0.703508" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom name="RL_calf_upper" type="cylinder" size="0.013 0.06" pos="0.01 0 -0.06" quat="0.995004 0 -0.0998334 0"/>
            <geom name="RL_calf_lower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" quat="0.999688 0 0.0249974 0"/>
            <geom name="RL_foot" class="foot"/>
          </body>
        </body>
      </body>

      <!-- Rear right -->
      <body name="RR_hip" pos="-0.1934 -0.0465 0">
        <inertial mass="0.678" pos="0.0054 -0.00194 -0.000105"
          quat="0.499245 0.497014 0.498237 0.505462" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom name="RR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" quat="0.707107 0.707107 0 0"/>
        <body name="RR_thigh" pos="0 -0.0955 0">
          <inertial mass="1.152" pos="-0.00374 0.0223 -0.0327"
            quat="0.551623 -0.0200632 0.0847635 0.829533" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="RR_thigh_joint" class="rear_thigh"/>
          <geom name="RR_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" quat="0.707107 0 0.707107 0"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial mass="0.241352" pos="0.00629595 0.000622121 -0.141417"
              quat="0.703508 -0.00450087 0.00154099 0.710672" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom name="RR_calf_upper" type="cylinder" size="0.013 0.06" pos="0.01 0 -0.06" quat="0.995004 0 -0.0998334 0"/>
            <geom name="RR_calf_lower" type="cylinder" size="0.011 0.0325" pos="0.02 0 -0.148" quat="0.999688 0 0.0249974 0"/>
            <geom name="RR_foot" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <motor name="FL_thigh" joint="FL_thigh_joint" class="front_thigh"/>
    <motor name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <motor name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <motor name="FR_thigh" joint="FR_thigh_joint" class="front_thigh"/>
    <motor name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <motor name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <motor name="RL_thigh" joint="RL_thigh_joint" class="rear_thigh"/>
    <motor name="RL_calf" joint="RL_calf_joint" class="knee"/>
    <motor name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <motor name="RR_thigh" joint="RR_thigh_joint" class="rear_thigh"/>
    <motor name="RR_calf" joint="RR_calf_joint" class="knee"/>
  </actuator>

  <!-- Joint velocity limits [rad/s] from the URDF (MuJoCo joints have none). -->
  <custom>
    <numeric name="velocity_limit/FL_hip_joint" data="30.1"/>
    <numeric name="velocity_limit/FL_thigh_joint" data="30.1"/>
    <numeric name="velocity_limit/FL_calf_joint" data="15.70"/>
    <numeric name="velocity_limit/FR_hip_joint" data="30.1"/>
    <numeric name="velocity_limit/FR_thigh_joint" data="30.1"/>
    <numeric name="velocity_limit/FR_calf_joint" data="15.70"/>
    <numeric name="velocity_limit/RL_hip_joint" data="30.1"/>
    <numeric name="velocity_limit/RL_thigh_joint" data="30.1"/>
    <numeric name="velocity_limit/RL_calf_joint" data="15.70"/>
    <numeric name="velocity_limit/RR_hip_joint" data="30.1"/>
    <numeric name="velocity_limit/RR_thigh_joint" data="30.1"/>
    <numeric name="velocity_limit/RR_calf_joint" data="15.70"/>
  </custom>

  <keyframe>
    <!-- Standing: every leg at (0, 0.9, −1.8); feet touch the ground with the trunk at 0.288 m. -->
    <key name="stand" qpos="0 0 0.2884 1 0 0 0  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"/>
  </keyframe>
</mujoco>
