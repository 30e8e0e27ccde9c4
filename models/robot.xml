<!--
  A differential-drive robot (SPEC §6), Pioneer 3-DX-like dimensions (SPEC §2 table: r = 0.0975 m,
  b = 0.33 m, 9 kg, footprint 0.455 × 0.381 m, max speed 1.2 m/s → ω_max = 12.31 rad/s).

  mjformation/world.py loads this file with MjSpec, rescales it to each robot's preset, deletes the
  elements marked "standalone_*" (a floor and a light, so that MuJoCo's viewer shows the robot
  on its own: python -m mujoco.viewer with mjcf=models/robot.xml) and writes one copy per scenario robot into the world.

  Frames and conventions
  - body "chassis": its frame is the AXLE MIDPOINT (the point the unicycle model describes), x forward,
    y left, z up; a freejoint makes the chassis pose the robot pose (x, y, θ).
  - wheels: hinge joints about +y, so a positive wheel speed drives the robot forward. Right wheel at
    y = −b/2, left at +b/2 (ω_R, ω_L order everywhere).
  - collision: each wheel collides through a SPHERE of the wheel radius (one contact under the axle;
    a collision cylinder touches at both rim edges and drifts, SPEC §6), the cylinder is visual only.
    The caster is a small sphere FIXED to the chassis, condim=1 and a higher priority than any floor
    geom, so it is frictionless whatever the floor friction. The chassis box is the footprint L × W.
  - contact bits: wheels and caster (contype 1, conaffinity 0) touch only the floor (conaffinity 1);
    chassis boxes (contype 2, conaffinity 2) touch only other chassis boxes: robot–robot contact is
    footprint contact, and the wheel spheres (which stick out beside the footprint) never touch
    another robot.
  - mass: explicit inertials; 5 % of the mass in each wheel, the chassis CoM placed behind the axle so
    that the caster carries 20 % of the weight (traction ≈ 0.8 μ m g, SPEC §6).

  Wheel motor: a PI controller on wheel speed that MuJoCo runs inside mj_step.
    act_dot = ctrl                               (dyntype integrator: act = θ*, the integrated target
                                                  angle; ctrl = ω*, the wheel speed target)
    τ = kp (θ* − q) + kv (ω* − q̇)               clamped to ±forcerange (the motor torque limit)
      = kp ∫(ω* − ω) dt + kv (ω* − ω)            i.e. a PI on wheel speed error e = ω* − ω.
  MuJoCo's affine bias has no ctrl term when an actuator has an activation, so the backend writes the
  velocity reference term kv·ω* into biasprm[0] next to ctrl each control tick (ω* is held over the
  tick, so this is exact); biasprm = (kv ω*, −kp, −kv). Without that term the servo is
  kp ∫e − kv ω, whose wheel angle lags by kv ω / kp (a time lag of kv/kp). kv is treated implicitly
  by implicitfast; keep kv·dt/(I_wheel + armature) ≲ 1, since at the force limit MuJoCo 4 drops the
  implicit damping (SPEC §6 pitfall). ctrlrange = ±ω_max. The backend also clamps |θ* − q| each tick
  (anti-windup), so a blocked wheel does not wind up and spin free afterwards.
  Calibration (bench/calibrate_physics.py, p3dx): kv = 5 N·m·s/rad, kp = 100 N·m/rad,
  armature 0.01 kg·m², forcerange ±4 N·m; world.py scales kv, kp, armature with m r² and the torque
  with m r for other presets, so every preset has the same closed-loop wheel dynamics.
-->
<mujoco model="diffdrive">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <worldbody>
    <light name="standalone_light" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="standalone_floor" type="plane" size="0 0 0.05" rgba="0.8 0.8 0.8 1"
          contype="1" conaffinity="1" friction="1 0.005 0.0001"/>

    <body name="chassis" pos="0 0 0.0975">
      <freejoint name="root"/>
      <!-- m = 9 − 2·0.45 kg; CoM x = 0.2·x_caster·9/8.1 (20 % on the caster); solid box inertia
           (world.py recomputes all of this per preset) -->
      <inertial pos="-0.041861 0 0.045375" mass="8.1" diaginertia="0.121904 0.163663 0.237726"/>
      <geom name="chassis" type="box" size="0.2275 0.1905 0.094125" pos="0 0 0.045375"
            contype="2" conaffinity="2" condim="3" friction="0.3 0.005 0.0001"
            rgba="0.75 0.2 0.15 1" mass="0"/>
      <geom name="heading" type="box" size="0.04 0.02 0.004" pos="0.1795 0 0.1435"
            contype="0" conaffinity="0" rgba="1 1 1 1" mass="0"/>
      <geom name="caster" type="sphere" size="0.034125" pos="-0.188375 0 -0.063375"
            contype="1" conaffinity="0" condim="1" priority="3" friction="0 0 0"
            rgba="0.2 0.2 0.2 1" mass="0"/>

      <body name="wheel_right" pos="0 -0.165 0">
        <joint name="wheel_right" type="hinge" axis="0 1 0" armature="0.01"/>
        <!-- 0.45 kg disc of width r/2: I_axle = m r²/2, I_diam = m r² (1/4 + 1/48) -->
        <inertial pos="0 0 0" mass="0.45" diaginertia="0.00115857 0.00213891 0.00115857"/>
        <geom name="wheel_right" type="sphere" size="0.0975" group="3"
              contype="1" conaffinity="0" condim="3" priority="1"
              friction="1 0.005 0.0001" solref="0.005 1" solimp="0.95 0.99 0.001"
              rgba="0.1 0.1 0.1 0.3" mass="0"/>
        <geom name="wheel_right_visual" type="cylinder" size="0.0975 0.024375" zaxis="0 1 0"
              contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1" mass="0"/>
      </body>

      <body name="wheel_left" pos="0 0.165 0">
        <joint name="wheel_left" type="hinge" axis="0 1 0" armature="0.01"/>
        <inertial pos="0 0 0" mass="0.45" diaginertia="0.00115857 0.00213891 0.00115857"/>
        <geom name="wheel_left" type="sphere" size="0.0975" group="3"
              contype="1" conaffinity="0" condim="3" priority="1"
              friction="1 0.005 0.0001" solref="0.005 1" solimp="0.95 0.99 0.001"
              rgba="0.1 0.1 0.1 0.3" mass="0"/>
        <geom name="wheel_left_visual" type="cylinder" size="0.0975 0.024375" zaxis="0 1 0"
              contype="0" conaffinity="0" rgba="0.1 0.1 0.1 1" mass="0"/>
      </body>
    </body>
  </worldbody>

  <!-- Motor power at the physics rate: torque and speed of each wheel at every physics step, kept
       in MuJoCo's sensor history (nsample = physics steps per control tick; world.py sets it per
       scenario, 5 = 10 ms / 2 ms here), so the backend integrates Σ|τ q̇| h exactly each tick. -->
  <sensor>
    <actuatorfrc name="wheel_right_torque" actuator="wheel_right" nsample="5"/>
    <jointvel name="wheel_right_speed" joint="wheel_right" nsample="5"/>
    <actuatorfrc name="wheel_left_torque" actuator="wheel_left" nsample="5"/>
    <jointvel name="wheel_left_speed" joint="wheel_left" nsample="5"/>
  </sensor>

  <actuator>
    <!-- PI on wheel speed (see the header): act = θ*, τ = kp(θ* − q) + kv(ω* − q̇) -->
    <general name="wheel_right" joint="wheel_right" dyntype="integrator"
             gaintype="fixed" gainprm="100" biastype="affine" biasprm="0 -100 -5"
             ctrlrange="-12.3077 12.3077" forcerange="-4 4"/>
    <general name="wheel_left" joint="wheel_left" dyntype="integrator"
             gaintype="fixed" gainprm="100" biastype="affine" biasprm="0 -100 -5"
             ctrlrange="-12.3077 12.3077" forcerange="-4 4"/>
  </actuator>
</mujoco>
