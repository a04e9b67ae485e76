<!-- The InvertedPendulum model shared by Brax and Gymnasium (bodies, joints,
     damping 1, gear 100, ctrlrange [-3, 3], 0.02 s timestep, Euler), taken from
     brax/envs/assets/inverted_pendulum.xml (Apache-2.0).
     Changed, for speed only: the Newton solver runs 1 iteration with 4 line-search
     steps (Brax: 100 and 50), and contacts are off (every geom already has
     contype 0, so none could occur). With no active joint limit the constraint
     problem is empty and the step is exact; tests/test_envs.py checks the
     trajectory against Brax's own model. -->
<mujoco model="inverted pendulum">
  <compiler inertiafromgeom="true"/>
  <default>
    <joint armature="0" damping="1" limited="true"/>
    <geom contype="0" friction="1 0.1 0.1" rgba="0.4 0.33 0.26 1.0"/>
    <motor ctrlrange="-3 3"/>
  </default>
  <option gravity="0 0 -9.81" timestep="0.02" iterations="1" ls_iterations="4">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <geom name="rail" pos="0 0 0" quat="0.707 0 0.707 0" size="0.02 1" type="capsule" rgba="1 1 1 1"/>
    <body name="cart" pos="0 0 0">
      <joint axis="1 0 0" limited="true" name="slider" pos="0 0 0" range="-1 1" type="slide"/>
      <geom name="cart" pos="0 0 0" quat="0.707 0 0.707 0" size="0.1 0.1" type="capsule"/>
      <body name="pole" pos="0 0 0">
        <joint axis="0 1 0" name="hinge" pos="0 0 0" range="-90 90" type="hinge"/>
        <geom fromto="0 0 0 0.001 0 0.6" name="cpole" size="0.049 0.3" type="capsule"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor ctrllimited="true" ctrlrange="-3 3" gear="100" joint="slider" name="slide"/>
  </actuator>
</mujoco>
