<mujoco model="mjxgrasp_table">
  <!-- A table top whose upper surface is the world plane z = 0.
       The site "placement_area" (half extents, on the surface) is where scene builders put objects.
       Loads in plain MuJoCo (python -m mujoco.viewer, then open this file). -->
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="support_table" type="box" pos="0 0 -0.02" size="0.6 0.4 0.02" rgba="0.82 0.8 0.76 1"/>
    <site name="placement_area" type="box" pos="0 0 0" size="0.22 0.16 0.001" rgba="0 0 0 0"/>
  </worldbody>
</mujoco>
