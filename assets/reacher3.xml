<!--
  The reacher of pgvl: a planar arm of three hinge joints about z, links of 1.0, 0.8 and 0.6 along
  the x axis of their parent's frame, based at the origin, every joint within ±2.5 rad. Link i points along q0 + ... + qi
  (joint i at the end of link i - 1), the geometry the analytic renderer (pgvl_world::PlanarArm)
  draws. Gravity is zero and contacts are off: the links lie in one plane and pass over each other.
  Each joint carries a position actuator (kp 40) whose control is the joint's target angle, clamped
  to the joint's range. With joint damping 1.2, armature 0.002 and light links (1 g each), one
  control step (5 physics steps of 0.01 s) realises about 88-90 % of a commanded 0.15 rad change,
  the rest follows within the next step with under 2 % overshoot (pgvl-mujoco's tests measure it).
-->
<mujoco model="reacher3">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 0" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1" damping="1.2" armature="0.002" limited="true"/>
    <geom type="capsule" size="0.05" contype="0" conaffinity="0" mass="0.001"/>
    <position kp="40"/>
  </default>

  <worldbody>
    <body name="link0" pos="0 0 0">
      <joint name="joint0" range="-2.5 2.5"/>
      <geom name="link0" fromto="0 0 0 1.0 0 0"/>
      <body name="link1" pos="1.0 0 0">
        <joint name="joint1" range="-2.5 2.5"/>
        <geom name="link1" fromto="0 0 0 0.8 0 0"/>
        <body name="link2" pos="0.8 0 0">
          <joint name="joint2" range="-2.5 2.5"/>
          <geom name="link2" fromto="0 0 0 0.6 0 0"/>
          <site name="fingertip" pos="0.6 0 0" size="0.02"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="joint0" joint="joint0" ctrlrange="-2.5 2.5"/>
    <position name="joint1" joint="joint1" ctrlrange="-2.5 2.5"/>
    <position name="joint2" joint="joint2" ctrlrange="-2.5 2.5"/>
  </actuator>
</mujoco>
