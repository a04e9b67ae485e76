<!-- CartPole-v1 as a MuJoCo model (ahpso_jax `cartpole_mjx`).
     Gym's constants: cart 1.0 kg, pole a uniform 0.1 kg rod of length 1.0 m
     (half-length 0.5) hinged at the cart, force 10 N, 0.02 s per step, no
     friction, gravity 9.8. The rod's inertia about its centre is m L^2 / 12.
     MuJoCo integrates semi-implicit Euler where Gym uses explicit Euler: that
     is the (small, tested) difference between the two trajectories. -->
<mujoco model="cartpole">
  <option timestep="0.02" gravity="0 0 -9.8" integrator="Euler" iterations="1" ls_iterations="4">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.001 0.001 0.001"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
        <inertial pos="0 0 0.5" mass="0.1" diaginertia="0.00833333333 0.00833333333 0.000001"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="push" joint="slider" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
