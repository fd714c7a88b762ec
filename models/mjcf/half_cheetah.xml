<!--
  HalfCheetah: a planar two-legged "cheetah" (torso with head, back leg and
  front leg of three segments each) that learns to run forward.

  State: rootx (slide), rootz (slide), rooty (hinge), then the hinges
  bthigh, bshin, bfoot, fthigh, fshin, ffoot; each of the latter six is driven
  by a torque motor of the same name.

  The physical parameters follow Gymnasium's v5 asset
  (gymnasium/envs/mujoco/assets/half_cheetah.xml); the compiled MuJoCo model
  is checked against it by tests/fixtures/compare_models.py.  The total mass
  is set to 14 with compiler/settotalmass (deprecated in MuJoCo 3, which
  prints a warning but still rescales the masses), as in the original.
-->
<mujoco model="cheetah">
  <compiler angle="radian" inertiafromgeom="true" settotalmass="14"/>
  <option timestep="0.01" gravity="0 0 -9.81"/>
  <size nstack="300000" nuser_geom="1"/>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="1 1 1" rgb2="0 0 0" width="100" height="100"/>
    <texture name="texgeom" type="cube" builtin="flat" mark="cross" markrgb="1 1 1" random="0.01"
             rgb1="0.8 0.6 0.4" rgb2="0.8 0.6 0.4" width="127" height="1278"/>
    <texture name="texplane" type="2d" builtin="checker" rgb1="0 0 0" rgb2="0.8 0.8 0.8" width="100" height="100"/>
    <material name="MatPlane" texture="texplane" texrepeat="60 60" reflectance="0.5" shininess="1" specular="1"/>
    <material name="geom" texture="texgeom" texuniform="true"/>
  </asset>

  <default>
    <joint type="hinge" limited="true" armature="0.1" damping="0.01" stiffness="8"
           solreflimit="0.02 1" solimplimit="0 0.8 0.03"/>
    <geom contype="1" conaffinity="0" condim="3" friction="0.4 0.1 0.1" solref="0.02 1" solimp="0 0.8 0.01"
          rgba="0.8 0.6 0.4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
    <!-- unactuated, unlimited planar root degrees of freedom -->
    <default class="root">
      <joint limited="false" armature="0" damping="0" stiffness="0"/>
    </default>
    <!-- leg segments: pitch hinges and capsules of radius 0.046 -->
    <default class="limb">
      <joint axis="0 1 0"/>
      <geom type="capsule" size="0.046"/>
      <default class="lower">
        <geom rgba="0.9 0.6 0.6 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light directional="true" pos="0 0 1.3" dir="-0 0 -1.3" diffuse="1 1 1" specular="0.1 0.1 0.1"
           cutoff="100" exponent="1"/>
    <geom name="floor" type="plane" size="40 40 40" conaffinity="1" material="MatPlane" rgba="0.8 0.9 0.8 1"/>

    <body name="torso" pos="0 0 0.7">
      <camera name="track" mode="trackcom" pos="0 -3 0.3" xyaxes="1 0 0 0 0 1"/>
      <joint name="rootx" class="root" type="slide" axis="1 0 0"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0"/>
      <geom name="torso" class="limb" fromto="-0.5 0 0 0.5 0 0"/>
      <geom name="head" class="limb" pos="0.6 0 0.1" axisangle="0 1 0 0.87" size="0.046 0.15"/>

      <!-- back leg -->
      <body name="bthigh" pos="-0.5 0 0">
        <joint name="bthigh" class="limb" range="-0.52 1.05" stiffness="240" damping="6"/>
        <geom name="bthigh" class="limb" pos="0.1 0 -0.13" axisangle="0 1 0 -3.8" size="0.046 0.145"/>
        <body name="bshin" pos="0.16 0 -0.25">
          <joint name="bshin" class="limb" range="-0.785 0.785" stiffness="180" damping="4.5"/>
          <geom name="bshin" class="lower" pos="-0.14 0 -0.07" axisangle="0 1 0 -2.03" size="0.046 0.15"/>
          <body name="bfoot" pos="-0.28 0 -0.14">
            <joint name="bfoot" class="limb" range="-0.4 0.785" stiffness="120" damping="3"/>
            <geom name="bfoot" class="lower" pos="0.03 0 -0.097" axisangle="0 1 0 -0.27" size="0.046 0.094"/>
          </body>
        </body>
      </body>

      <!-- front leg -->
      <body name="fthigh" pos="0.5 0 0">
        <joint name="fthigh" class="limb" range="-1 0.7" stiffness="180" damping="4.5"/>
        <geom name="fthigh" class="limb" pos="-0.07 0 -0.12" axisangle="0 1 0 0.52" size="0.046 0.133"/>
        <body name="fshin" pos="-0.14 0 -0.24">
          <joint name="fshin" class="limb" range="-1.2 0.87" stiffness="120" damping="3"/>
          <geom name="fshin" class="lower" pos="0.065 0 -0.09" axisangle="0 1 0 -0.6" size="0.046 0.106"/>
          <body name="ffoot" pos="0.13 0 -0.18">
            <joint name="ffoot" class="limb" range="-0.5 0.5" stiffness="60" damping="1.5"/>
            <geom name="ffoot" class="lower" pos="0.045 0 -0.07" axisangle="0 1 0 -0.6" size="0.046 0.07"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="bthigh" joint="bthigh" gear="120"/>
    <motor name="bshin" joint="bshin" gear="90"/>
    <motor name="bfoot" joint="bfoot" gear="60"/>
    <motor name="fthigh" joint="fthigh" gear="120"/>
    <motor name="fshin" joint="fshin" gear="60"/>
    <motor name="ffoot" joint="ffoot" gear="30"/>
  </actuator>
</mujoco>
