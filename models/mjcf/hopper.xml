<!--
  Hopper: a planar one-legged robot (torso, thigh, leg, foot) that moves by
  hopping forward.  Three root joints (x slide, z slide, pitch hinge) and
  three actuated hinges (thigh, leg, foot).

  The physical parameters follow Gymnasium's v5 asset
  (gymnasium/envs/mujoco/assets/hopper.xml); the compiled MuJoCo model is
  checked against it by tests/fixtures/compare_models.py.
-->
<mujoco model="hopper">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4"/>

  <visual>
    <map znear="0.02"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.4 0.5 0.6" rgb2="0 0 0" width="100" height="100"/>
    <texture name="texgeom" type="cube" builtin="flat" mark="cross" markrgb="1 1 1" random="0.01"
             rgb1="0.8 0.6 0.4" rgb2="0.8 0.6 0.4" width="127" height="1278"/>
    <texture name="texplane" type="2d" builtin="checker" rgb1="0 0 0" rgb2="0.8 0.8 0.8" width="100" height="100"/>
    <material name="MatPlane" texture="texplane" texrepeat="60 60" reflectance="0.5" shininess="1" specular="1"/>
    <material name="geom" texture="texgeom" texuniform="true"/>
  </asset>

  <default>
    <joint type="hinge" limited="true" armature="1" damping="1"/>
    <geom contype="1" conaffinity="1" condim="1" margin="0.001" solref="0.02 1" solimp="0.8 0.8 0.01"
          material="geom" rgba="0.8 0.6 0.4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="200"/>
    <!-- unactuated, unlimited planar root degrees of freedom -->
    <default class="root">
      <joint limited="false" armature="0" damping="0" stiffness="0"/>
    </default>
    <!-- leg segments -->
    <default class="limb">
      <joint axis="0 -1 0"/>
      <geom type="capsule" friction="0.9"/>
    </default>
  </default>

  <worldbody>
    <light directional="true" pos="0 0 1.3" dir="-0 0 -1.3" diffuse="1 1 1" specular="0.1 0.1 0.1"
           cutoff="100" exponent="1"/>
    <geom name="floor" type="plane" size="20 20 0.125" condim="3" material="MatPlane" rgba="0.8 0.9 0.8 1"/>

    <body name="torso" pos="0 0 1.25">
      <camera name="track" mode="trackcom" pos="0 -3 -0.25" xyaxes="1 0 0 0 0 1"/>
      <joint name="rootx" class="root" type="slide" axis="1 0 0" pos="0 0 -1.25"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1" pos="0 0 -1.25" ref="1.25"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0"/>
      <geom name="torso_geom" class="limb" size="0.05 0.19999999999999996"/>

      <body name="thigh" pos="0 0 -0.19999999999999996">
        <joint name="thigh_joint" class="limb" range="-150 0"/>
        <geom name="thigh_geom" class="limb" pos="0 0 -0.2250000000000001" size="0.05 0.22500000000000003"/>

        <body name="leg" pos="0 0 -0.7000000000000001">
          <joint name="leg_joint" class="limb" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg_geom" class="limb" size="0.04 0.25"/>

          <body name="foot" pos="0.13 0 -0.35">
            <joint name="foot_joint" class="limb" pos="-0.13 0 0.1" range="-45 45"/>
            <geom name="foot_geom" class="limb" pos="-0.065 0 0.1" quat="0.7071067811865476 0 -0.7071067811865475 0"
                  size="0.06 0.195" friction="2"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor joint="thigh_joint"/>
    <motor joint="leg_joint"/>
    <motor joint="foot_joint"/>
  </actuator>
</mujoco>
