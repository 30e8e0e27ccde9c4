<!--
  The arena every scenario world starts from (SPEC §6): a large floor, lights and two cameras.
  mjformation/world.py loads it with MjSpec, sets the floor friction, adds friction patches and
  puts one robot (models/robot.xml) per scenario robot into its worldbody, prefixed "<name>/".

  Solver options from the SPEC §6 measurements: timestep 2 ms, implicitfast (the wheel servo's
  damping is implicit), elliptic friction cones with impratio 10 (less creep in wheel contacts).
  The floor has priority 0: each wheel geom (priority 1) sets the wheel–floor contact parameters,
  friction patches (priority 2) override the wheel on the patch, and the caster (priority 3) stays
  frictionless everywhere. Contact bits: the floor (1/1) touches wheels and casters only.
-->
<mujoco model="arena">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75"
             width="512" height="512" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
    <material name="patch" rgba="0.55 0.8 1 0.9"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 20" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.6 0.6 0.6"/>
    <light name="key" pos="-10 -10 15" dir="1 1 -1.5" directional="true" castshadow="false"
           diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="200 200 0.5" material="floor"
          contype="1" conaffinity="1" condim="3" priority="0" friction="1 0.005 0.0001"/>
    <!-- world.py moves both cameras over the fleet's starting area -->
    <camera name="top" mode="fixed" pos="0 0 20" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="perspective" mode="fixed" pos="0 -12 9" xyaxes="1 0 0 0 0.6 0.8" fovy="45"/>
  </worldbody>
</mujoco>
