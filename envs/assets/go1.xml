<!--
  Go1-class quadruped for MJX on height fields. Written for this project (no meshes, nothing downloaded).

  Figures follow Unitree's published Go1 model: link masses, centres of mass and principal inertias, the hip,
  thigh and calf offsets (0.1881 / 0.04675 / 0.08 / 0.213 / 0.213 m), joint ranges and the motor torque limits
  (23.7 N*m hip/abduction, 35.55 N*m knee). Total mass 12.74 kg.

  Collision model, chosen for MJX speed on height fields (sphere-hfield is the cheapest pair MJX has; boxes cost
  ~18x, cylinders are unsupported):
    * four foot spheres (r = 0.023 m) and four knee spheres (r = 0.025 m) collide with the terrain only;
    * the trunk, hips and thighs are visual only. Trunk/hip contact with the ground is detected geometrically
      (envs/observations.py: body points vs the height map), which ends the episode as a fall.
  The terrain (a height field) is added by envs/robot.py, sized from the config.

  Actuators are PD position servos: tau = kp (q_target - q) - kv qdot, clipped to the torque limit.
  kp and kv here are the nominal gains; domain randomization scales them per episode.
-->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>

  <!-- timestep, solver iterations and integrator: see envs/robot.py PhysicsConfig (chosen by benchmarks/physics_settings.py, held by tests/envs/test_physics.py). -->
  <option timestep="0.004" integrator="Euler" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <default class="go1">
      <geom contype="0" conaffinity="0" condim="3" group="1" rgba="0.15 0.15 0.17 1"/>
      <joint axis="0 1 0" damping="0.1" armature="0.01"/>
      <position kp="30" kv="0.8" forcerange="-23.7 23.7"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.863 0.863"/>
        <position ctrlrange="-0.863 0.863"/>
      </default>
      <default class="hip">
        <joint range="-0.686 4.501"/>
        <position ctrlrange="-0.686 4.501"/>
      </default>
      <default class="knee">
        <joint range="-2.818 -0.888"/>
        <position ctrlrange="-2.818 -0.888" forcerange="-35.55 35.55"/>
      </default>
      <default class="foot">
        <!-- Collides with the terrain (contype 1). Friction comes from the terrain geom (higher priority). -->
        <geom type="sphere" size="0.023" pos="0 0 -0.213" contype="0" conaffinity="1" group="3" rgba="0.3 0.3 0.3 1"/>
      </default>
      <default class="knee_bumper">
        <geom type="sphere" size="0.025" contype="0" conaffinity="1" group="3" rgba="0.3 0.3 0.3 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.33" childclass="go1">
      <inertial pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 0.708996" mass="5.204"
        diaginertia="0.0716565 0.0630105 0.0168101"/>
      <freejoint name="root"/>
      <geom name="trunk" type="box" size="0.1881 0.04675 0.057"/>
      <geom name="head" type="box" size="0.03 0.06 0.045" pos="0.21 0 0"/>
      <site name="imu" pos="0 0 0"/>
      <camera name="track" mode="trackcom" pos="0 -1.2 0.5" xyaxes="1 0 0 0 0.4 1"/>

      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049166 0.00762615 -8.865e-05" quat="0.507341 0.514169 0.495027 0.482891" mass="0.68"
          diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom type="sphere" size="0.046" pos="0 -0.04 0"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
            diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FR_thigh_joint" class="hip"/>
          <geom type="capsule" size="0.02" fromto="0 0 0 0 0 -0.213"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
              mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom type="capsule" size="0.012" fromto="0 0 0 0 0 -0.2"/>
            <geom name="FR_knee" class="knee_bumper"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot" pos="0 0 -0.213" size="0.023"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049166 -0.00762615 -8.865e-05" quat="0.482891 0.495027 0.514169 0.507341" mass="0.68"
          diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom type="sphere" size="0.046" pos="0 0.04 0"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
            diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FL_thigh_joint" class="hip"/>
          <geom type="capsule" size="0.02" fromto="0 0 0 0 0 -0.213"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
              mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom type="capsule" size="0.012" fromto="0 0 0 0 0 -0.2"/>
            <geom name="FL_knee" class="knee_bumper"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot" pos="0 0 -0.213" size="0.023"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049166 0.00762615 -8.865e-05" quat="0.495027 0.482891 0.507341 0.514169" mass="0.68"
          diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom type="sphere" size="0.046" pos="0 -0.04 0"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
            diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RR_thigh_joint" class="hip"/>
          <geom type="capsule" size="0.02" fromto="0 0 0 0 0 -0.213"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
              mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom type="capsule" size="0.012" fromto="0 0 0 0 0 -0.2"/>
            <geom name="RR_knee" class="knee_bumper"/>
            <geom name="RR_foot" class="foot"/>
            <site name="RR_foot" pos="0 0 -0.213" size="0.023"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049166 -0.00762615 -8.865e-05" quat="0.514169 0.507341 0.482891 0.495027" mass="0.68"
          diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom type="sphere" size="0.046" pos="0 0.04 0"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
            diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RL_thigh_joint" class="hip"/>
          <geom type="capsule" size="0.02" fromto="0 0 0 0 0 -0.213"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
              mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom type="capsule" size="0.012" fromto="0 0 0 0 0 -0.2"/>
            <geom name="RL_knee" class="knee_bumper"/>
            <geom name="RL_foot" class="foot"/>
            <site name="RL_foot" pos="0 0 -0.213" size="0.023"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="hip"/>
    <position name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <position name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="hip"/>
    <position name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <position name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="hip"/>
    <position name="RR_calf" joint="RR_calf_joint" class="knee"/>
    <position name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="hip"/>
    <position name="RL_calf" joint="RL_calf_joint" class="knee"/>
  </actuator>

  <sensor>
    <!-- Touch-style foot sensing is computed from the contact solution (envs/robot.py foot_forces); these
         sensors are for users of the plain MuJoCo model and viewers. -->
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- Standing pose (legged_gym's Go1/A1 defaults): abduction +-0.1, thigh 0.8 front / 1.0 rear, knee -1.5. -->
    <key name="home" qpos="0 0 0.33 1 0 0 0  -0.1 0.8 -1.5  0.1 0.8 -1.5  -0.1 1.0 -1.5  0.1 1.0 -1.5"
      ctrl="-0.1 0.8 -1.5  0.1 0.8 -1.5  -0.1 1.0 -1.5  0.1 1.0 -1.5"/>
  </keyframe>
</mujoco>
