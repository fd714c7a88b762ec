<!--
  Walker2d: a planar biped (torso plus two three-segment legs) that learns to
  walk forward.  Three root joints (x slide, z slide, pitch hinge) and six
  actuated hinges (thigh, leg, foot on each side).

  The physical parameters follow Gymnasium's v5 asset
  (gymnasium/envs/mujoco/assets/walker2d_v5.xml, feet friction 1.9); the
  compiled MuJoCo model is checked against it by
  tests/fixtures/compare_models.py.
-->
<mujoco model="walker2d">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4"/>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.4 0.5 0.6" rgb2="0 0 0" width="100" height="100"/>
    <texture name="texgeom" type="cube" builtin="flat" mark="cross" markrgb="1 1 1" random="0.01"
             rgb1="0.8 0.6 0.4" rgb2="0.8 0.6 0.4" width="127" height="1278"/>
    <texture name="texplane" type="2d" builtin="checker" rgb1="0 0 0" rgb2="0.8 0.8 0.8" width="100" height="100"/>
    <material name="MatPlane" texture="texplane" texrepeat="60 60" reflectance="0.5" shininess="1" specular="1"/>
    <material name="geom" texture="texgeom" texuniform="true"/>
  </asset>

  <default>
    <joint type="hinge" limited="true" armature="0.01" damping="0.1"/>
    <geom contype="1" conaffinity="0" condim="3" density="1000" friction="0.7 0.1 0.1" rgba="0.8 0.6 0.4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="100"/>
    <!-- unactuated, unlimited planar root degrees of freedom -->
    <default class="root">
      <joint limited="false" armature="0" damping="0" stiffness="0"/>
    </default>
    <!-- leg segments; the left leg only differs in colour -->
    <default class="limb">
      <joint axis="0 -1 0"/>
      <geom type="capsule" friction="0.9"/>
      <default class="foot">
        <geom pos="-0.1 0 0.1" quat="0.7071067811865476 0 -0.7071067811865475 0" size="0.06 0.1" friction="1.9"/>
      </default>
      <default class="left">
        <geom rgba="0.7 0.3 0.6 1"/>
        <default class="left_foot">
          <geom pos="-0.1 0 0.1" quat="0.7071067811865476 0 -0.7071067811865475 0" size="0.06 0.1" friction="1.9"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <light directional="true" pos="0 0 1.3" dir="-0 0 -1.3" diffuse="1 1 1" specular="0.1 0.1 0.1"
           cutoff="100" exponent="1"/>
    <geom name="floor" type="plane" size="40 40 40" conaffinity="1" material="MatPlane" rgba="0.8 0.9 0.8 1"/>

    <body name="torso" pos="0 0 1.25">
      <camera name="track" mode="trackcom" pos="0 -3 -0.25" xyaxes="1 0 0 0 0 1"/>
      <joint name="rootx" class="root" type="slide" axis="1 0 0" pos="0 0 -1.25"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1" pos="0 0 -1.25" ref="1.25"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0"/>
      <geom name="torso_geom" class="limb" size="0.05 0.19999999999999996"/>

      <!-- right leg -->
      <body name="thigh" pos="0 0 -0.19999999999999996">
        <joint name="thigh_joint" class="limb" range="-150 0"/>
        <geom name="thigh_geom" class="limb" pos="0 0 -0.2250000000000001" size="0.05 0.22500000000000003"/>
        <body name="leg" pos="0 0 -0.7000000000000001">
          <joint name="leg_joint" class="limb" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg_geom" class="limb" size="0.04 0.25"/>
          <body name="foot" pos="0.2 0 -0.35">
            <joint name="foot_joint" class="limb" pos="-0.2 0 0.1" range="-45 45"/>
            <geom name="foot_geom" class="foot"/>
          </body>
        </body>
      </body>

      <!-- left leg -->
      <body name="thigh_left" pos="0 0 -0.19999999999999996">
        <joint name="thigh_left_joint" class="left" range="-150 0"/>
        <geom name="thigh_left_geom" class="left" pos="0 0 -0.2250000000000001" size="0.05 0.22500000000000003"/>
        <body name="leg_left" pos="0 0 -0.7000000000000001">
          <joint name="leg_left_joint" class="left" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg_left_geom" class="left" size="0.04 0.25"/>
          <body name="foot_left" pos="0.2 0 -0.35">
            <joint name="foot_left_joint" class="left" pos="-0.2 0 0.1" range="-45 45"/>
            <geom name="foot_left_geom" class="left_foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor joint="thigh_joint"/>
    <motor joint="leg_joint"/>
    <motor joint="foot_joint"/>
    <motor joint="thigh_left_joint"/>
    <motor joint="leg_left_joint"/>
    <motor joint="foot_left_joint"/>
  </actuator>
</mujoco>
