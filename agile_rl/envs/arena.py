"""The flight arena: a floor to see altitude against, light and a camera."""

from dm_control import composer


class FlightArena(composer.Arena):
  """An open space with a visual floor at z = 0.

  Nothing in the arena collides: the drone crashes by the altitude limit
  (z < 0.2 m) long before it could touch the floor, and skipping floor
  contacts keeps collision detection to the drone-gate pairs.
  """

  def _build(self, name="arena"):
    super()._build(name=name)
    self._mjcf_root.visual.headlight.ambient = [0.4, 0.4, 0.4]
    self._mjcf_root.statistic.extent = 6.0
    self._mjcf_root.statistic.center = [2.0, 0.0, 3.0]
    self._mjcf_root.asset.add(
        "texture", name="sky", type="skybox", builtin="gradient", width=256,
        height=256, rgb1=[0.55, 0.7, 0.85], rgb2=[0.1, 0.15, 0.25])
    self._mjcf_root.asset.add(
        "texture", name="grid", type="2d", builtin="checker", width=256,
        height=256, rgb1=[0.25, 0.3, 0.35], rgb2=[0.35, 0.4, 0.45])
    self._mjcf_root.asset.add("material", name="grid", texture="grid",
                              texrepeat=[20, 20], reflectance=0.1)
    self._floor = self._mjcf_root.worldbody.add(
        "geom", name="floor", type="plane", size=[25, 25, 0.1],
        material="grid", contype=0, conaffinity=0)
    self._mjcf_root.worldbody.add("light", name="sun", pos=[2, -2, 10],
                                  dir=[0, 0.2, -1], directional=True)
    # Behind the start, looking along +x: the ring face-on, its swing in y-z.
    self._mjcf_root.worldbody.add("camera", name="behind", pos=[-5.0, 0.0, 3.5],
                                  xyaxes=[0, -1, 0, 0.1, 0, 1])
    # Side view from -y: the drone's path along +x, the ring edge-on.
    self._mjcf_root.worldbody.add("camera", name="side", pos=[1.5, -9.0, 3.5],
                                  xyaxes=[1, 0, 0, 0, 0.1, 1])
    self._mjcf_root.worldbody.add("camera", name="chase", pos=[-3.0, -3.0, 4.5],
                                  xyaxes=[0.7, -0.7, 0, 0.25, 0.25, 0.93])
