<mujoco model="mjxgrasp_table">
  <!-- A 0.72 x 0.53 m tray-sized table top whose upper surface is the world plane z = 0.
       Loads in plain MuJoCo: python -m mujoco.viewer --mjcf=scenes/table.xml -->
  <compiler angle="radian"/>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1"/>
    <body name="table" pos="0 0 -0.01">
      <geom name="table_top" type="box" size="0.36 0.265 0.01" rgba="0.8 0.8 0.78 1" friction="0.6 0.005 0.0001"/>
    </body>
    <camera name="overhead" pos="0 0 0.6" xyaxes="1 0 0 0 1 0" fovy="42.6"/>
  </worldbody>
</mujoco>
