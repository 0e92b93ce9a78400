<!-- Cassie on rough ground: a 20 m x 20 m heightfield, 200 x 200 samples (10 cm), at most 0.15 m high.
     Heights are generated at load time by hzd_jax.model.assets.load_model(Terrain(kind="rough",
     amplitude=M, wavelength=M, seed=N)) (smooth random plane waves, flat within 1 m of the origin);
     this file holds the grid only, so on its own it is flat. -->
<mujoco model="cassie_rough">
  <include file="cassie.xml"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <asset>
    <hfield name="terrain" nrow="200" ncol="200" size="10 10 0.15 0.05"/>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.25 0.35 0.2" rgb2="0.15 0.25 0.1" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="grid" texture="grid" texuniform="true" texrepeat="5 5"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="hfield" hfield="terrain" material="grid" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001" solref="0.005 1"/>
    <camera name="side" pos="0 -3.2 1.0" xyaxes="1 0 0 0 0.3 1" mode="trackcom"/>
  </worldbody>
</mujoco>
