<!-- AIRBOT Play on a desk: the desk surface is the plane z = 0 that the arm base stands on. -->
<mujoco model="airbot_play scene">
  <include file="airbot_play.xml"/>

  <statistic center="0.25 0 0.2" extent="0.8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-25" offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.35 0.45 0.55" rgb2="0.05 0.05 0.08" width="256" height="256"/>
    <texture type="2d" name="desk" builtin="checker" mark="edge" rgb1="0.55 0.45 0.35" rgb2="0.5 0.41 0.32"
             markrgb="0.4 0.32 0.25" width="300" height="300"/>
    <material name="desk" texture="desk" texrepeat="8 8" reflectance="0.05"/>
  </asset>

  <worldbody>
    <light pos="0.3 -0.4 1.5" dir="-0.1 0.3 -1" directional="true"/>
    <geom name="desk" type="plane" size="1 1 0.05" material="desk" contype="1" conaffinity="1" condim="4"
          friction="0.4 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001"/>
    <camera name="overview" pos="0.95 -0.75 0.65" xyaxes="0.62 0.78 0 -0.3 0.24 0.92" fovy="50"/>
  </worldbody>

  <!--
    Peg on desk: the same friction, solref and solimp as the two geoms (the peg's tool_collision class), plus a
    friction reference time constant (solreffriction) of 0.5 s instead of solref's 4 ms.

    Why: in MuJoCo's soft elliptic-cone contact a sliding contact carries force only while the normal residual
    jar_n = a_n - aref_n stays below mu |jar_t|, with jar_t = a_t + b_t v_t and b_t = 2 / (dmax timeconst); the
    steady contact force needs mu b_t v_t < f_n R_n (R_n the normal regulariser). With solref's 4 ms
    (b_t = 505 1/s), 4 cm/s of sliding at mu 0.4 asks for 8 m/s^2 of separation, more than the press gives the
    arm: the peg hopped off the desk in about 70 % of the physics steps (5 um hops at 200 Hz, true force chattering
    0-37 N around a 7.5 N mean; a free peg on two slide joints does the same, mu = 0 removes it). With 0.5 s
    (b_t = 4 1/s) the sliding force is smooth and still mu f_n. The price: MuJoCo's friction is
    velocity-regularised, and the same b_t sets the creep under a tangential load below the friction limit
    (v = F_t R_n / (impratio b_t)): about 1 mm/s at 60-80 % of the limit here (4 ms: 10 um/s). Only peg-desk
    contacts use this pair; the peg-in-hole block keeps the geoms' parameters.
  -->
  <contact>
    <pair name="peg_desk" geom1="peg" geom2="desk" condim="4" friction="0.4 0.4 0.005 0.0001 0.0001"
          solref="0.004 1" solreffriction="0.5 1" solimp="0.95 0.99 0.001 0.5 2"/>
  </contact>
</mujoco>
