"""Offscreen renders of recorded episodes, and gifs of them.

Rendering needs an OpenGL back end: headless, ``MUJOCO_GL=egl`` (the package's
default without a display) or ``MUJOCO_GL=osmesa``. The recorded ``qpos`` of
`run_episodes(..., trajectories=k)` is replayed on the task's compiled model,
so a render shows exactly the evaluated simulation.
"""

import os

import mujoco
import numpy as np
from dm_control import mjcf

from agile_rl.envs.task import SwingingGateTask

def render_trajectories(qpos, episodes=4, every=2, width=320, height=240,
                        camera="chase"):
  """Frames (n, height, width, 3) uint8 of the first `episodes` recorded paths,
  one after the other, every `every`-th control step (60 Hz / every).

  `camera` is one of the arena's fixed cameras: "chase" (behind and to the
  side: start region, gate and target), "behind" (the ring face-on) or
  "side"; fixed, so a gif stores little more than what moves. A path ends
  at its first NaN (the episode's end).
  """
  if os.environ.get("MUJOCO_GL") == "disable":
    raise RuntimeError("rendering is off (MUJOCO_GL=disable); set MUJOCO_GL=egl "
                       "or osmesa to render headless")
  qpos = np.asarray(qpos)
  physics = mjcf.Physics.from_mjcf_model(SwingingGateTask().root_entity.mjcf_model)
  model = physics.model.ptr
  data = mujoco.MjData(model)
  # The Crazyflie is 9 cm across: show its collision sphere (what touches the
  # gate), a little more opaque than in the model.
  sphere = model.geom("crazyflie/collision").id
  model.geom_rgba[sphere] = (1.0, 0.55, 0.0, 0.45)
  option = mujoco.MjvOption()
  option.geomgroup[3] = 1
  if camera not in _camera_names(model):
    raise ValueError(f"camera={camera!r}; allowed values: "
                     f"{', '.join(map(repr, _camera_names(model)))}")
  frames = []
  with mujoco.Renderer(model, height, width) as renderer:
    # Software GL renders shadows and reflections slowly; a video needs neither.
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    for path in qpos[:episodes]:
      for state in path[::every]:
        if np.isnan(state).any():
          break
        data.qpos[:] = state
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera, option)
        frames.append(renderer.render().copy())
  physics.free()
  if not frames:
    raise ValueError("no recorded step to render (all paths empty)")
  return np.stack(frames)


def write_gif(frames, path, fps=30):
  """Writes frames (n, h, w, 3) uint8 as a looping gif (Pillow)."""
  from PIL import Image
  # One palette of 64 colours for all frames, no dithering: a few hundred KB.
  sample = Image.fromarray(np.concatenate(frames[::max(1, len(frames) // 8)], 0))
  palette = sample.quantize(colors=64, method=Image.Quantize.MEDIANCUT)
  images = [Image.fromarray(frame).quantize(palette=palette, dither=Image.Dither.NONE)
            for frame in frames]
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  images[0].save(path, save_all=True, append_images=images[1:],
                 duration=int(round(1000 / fps)), loop=0, optimize=True)
  return path


def _camera_names(model):
  return [model.camera(index).name for index in range(model.ncam)]
