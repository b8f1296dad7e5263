<mujoco model="mjxgrasp_tray">
  <!-- A shallow meal tray (GN 1/1-like, 530 x 325 mm outside, 25 mm rim) on a table.
       Tray floor top = world plane z = 0. Loads in plain MuJoCo. -->
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="support_table" type="box" pos="0 0 -0.043" size="0.6 0.4 0.02" rgba="0.82 0.8 0.76 1"/>
    <geom name="support_tray_floor" type="box" pos="0 0 -0.0015" size="0.265 0.1625 0.0015" rgba="0.35 0.55 0.7 1"/>
    <geom name="support_tray_wall_px" type="box" pos="0.2625 0 0.0125" size="0.0025 0.1625 0.0125" rgba="0.35 0.55 0.7 1"/>
    <geom name="support_tray_wall_nx" type="box" pos="-0.2625 0 0.0125" size="0.0025 0.1625 0.0125" rgba="0.35 0.55 0.7 1"/>
    <geom name="support_tray_wall_py" type="box" pos="0 0.16 0.0125" size="0.265 0.0025 0.0125" rgba="0.35 0.55 0.7 1"/>
    <geom name="support_tray_wall_ny" type="box" pos="0 -0.16 0.0125" size="0.265 0.0025 0.0125" rgba="0.35 0.55 0.7 1"/>
    <site name="placement_area" type="box" pos="0 0 0" size="0.23 0.13 0.001" rgba="0 0 0 0"/>
  </worldbody>
</mujoco>
