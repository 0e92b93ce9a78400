<!-- Cassie on an inclined plane. The incline (rotation about world y) is set at load time by
     hzd_jax.model.assets.load_model(Terrain(kind="slope", slope=RAD)); this file holds it level. -->
<mujoco model="cassie_slope">
  <include file="cassie.xml"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <asset>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.3 0.3 0.2" rgb2="0.2 0.2 0.1" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="grid" texture="grid" texuniform="true" texrepeat="5 5"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001" solref="0.005 1"/>
    <camera name="side" pos="0 -3.2 1.0" xyaxes="1 0 0 0 0.3 1" mode="trackcom"/>
  </worldbody>
</mujoco>
