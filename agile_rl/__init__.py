"""agile_rl: learning agile flight through a swinging gate, with TorchRL on MuJoCo."""

import os

# dm_control picks its OpenGL back end at import. Without a display, GLFW
# cannot start; EGL renders headless. Users may set MUJOCO_GL themselves.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
  os.environ["MUJOCO_GL"] = "egl"

# After MUJOCO_GL; envs first: the transforms and objectives build on it.
from agile_rl import envs  # noqa: E402
from agile_rl.objectives.policy import controller_options, load_policy  # noqa: E402

__all__ = ["controller_options", "load_policy"]
