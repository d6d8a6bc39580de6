"""Where recorded paths first cross the gate plane: offset from the ring centre, heading."""

import numpy as np

from agile_rl.transforms.rewards import GATE_PLANE_X


def heading_deg(quaternion):
  """Yaw [deg] of world-from-body quaternions (..., 4), w x y z."""
  w, x, y, z = np.moveaxis(quaternion, -1, 0)
  return np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def first_crossings(paths):
  """Per episode: (offset (y, z) [m] of the drone from the ring centre where
  its path first crosses the gate plane in +x, interpolated between control
  steps; heading [deg] at the step after), NaN where it never crossed."""
  drone, gate = paths["drone_position"], paths["gate_position"]
  n = drone.shape[0]
  offsets, headings = np.full((n, 2), np.nan), np.full(n, np.nan)
  for i in range(n):
    x = drone[i, :, 0]
    steps = np.flatnonzero((x[:-1] < GATE_PLANE_X) & (x[1:] >= GATE_PLANE_X))
    if not len(steps):
      continue
    k = steps[0]
    fraction = (GATE_PLANE_X - x[k]) / (x[k + 1] - x[k])
    relative = drone[i, k:k + 2, 1:] - gate[i, k:k + 2, 1:]
    offsets[i] = relative[0] + fraction * (relative[1] - relative[0])
    headings[i] = heading_deg(paths["qpos"][i, k + 1, 3:7])
  return offsets, headings
