<mujoco model="ewb_scene">
  <include file="ewb_caliper.xml"/>
  <statistic center="0 0 0.12" extent="0.4"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>
  </visual>
  <worldbody>
    <light name="top" pos="0 0 1.5" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.05" pos="0 0 -0.25" rgba="0.8 0.8 0.8 1" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
