<mujoco model="mjxgrasp_bin">
  <!-- A picking bin, 400 x 300 mm inside, 150 mm walls, on a table. Bin floor top = world plane z = 0.
       Loads in plain MuJoCo. -->
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="support_table" type="box" pos="0 0 -0.025" size="0.6 0.4 0.02" rgba="0.82 0.8 0.76 1"/>
    <geom name="support_bin_floor" type="box" pos="0 0 -0.0025" size="0.21 0.16 0.0025" rgba="0.3 0.3 0.32 1"/>
    <geom name="support_bin_wall_px" type="box" pos="0.205 0 0.075" size="0.005 0.16 0.075" rgba="0.3 0.3 0.32 1"/>
    <geom name="support_bin_wall_nx" type="box" pos="-0.205 0 0.075" size="0.005 0.16 0.075" rgba="0.3 0.3 0.32 1"/>
    <geom name="support_bin_wall_py" type="box" pos="0 0.155 0.075" size="0.21 0.005 0.075" rgba="0.3 0.3 0.32 1"/>
    <geom name="support_bin_wall_ny" type="box" pos="0 -0.155 0.075" size="0.21 0.005 0.075" rgba="0.3 0.3 0.32 1"/>
    <site name="placement_area" type="box" pos="0 0 0" size="0.17 0.12 0.001" rgba="0 0 0 0"/>
  </worldbody>
</mujoco>
