"""Early termination (thesis table 3.2), vectorised over any leading batch shape.

The composer task (batch of one) and `BatchedGateEnv` both call `crash_mask`,
so the two envs end episodes by the same definition.
"""

import numpy as np

MAX_GATE_DISTANCE = 20.0
"""Drone-to-gate-centre distance beyond which the drone is lost [m]."""
MIN_ALTITUDE = 0.2
"""Altitude below which the drone has crashed [m]."""
MAX_TILT_ANGLE = np.pi / 2
"""Largest |roll| or |pitch| before the drone counts as flipped [rad]."""
MAX_EPISODE_STEPS = 700
"""Control steps after which an episode is truncated (not terminated)."""


def roll_pitch(quaternion):
  """Roll and pitch [rad] of world-from-body quaternions (..., 4), w x y z.

  Z-Y-X (yaw, pitch, roll) Euler angles. Pitch lies in [-pi/2, pi/2] by
  construction, so |pitch| > pi/2 never holds and the tilt test reduces to
  |roll| > pi/2, i.e. the body z axis pointing below the horizon.
  """
  w, x, y, z = np.moveaxis(quaternion, -1, 0)
  roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
  pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
  return roll, pitch


def crash_mask(drone_position, drone_quaternion, gate_position, gate_contacts):
  """True where an episode ends early.

  Args:
    drone_position: world-frame drone positions [m], (..., 3).
    drone_quaternion: drone orientations, w x y z, (..., 4).
    gate_position: world-frame ring-centre positions [m], (..., 3).
    gate_contacts: number of drone-gate contacts, (...).

  Returns:
    A bool array of the batch shape (...).
  """
  roll, pitch = roll_pitch(drone_quaternion)
  distance = np.linalg.norm(gate_position - drone_position, axis=-1)
  return ((distance > MAX_GATE_DISTANCE)
          | (drone_position[..., 2] < MIN_ALTITUDE)
          | (np.abs(roll) > MAX_TILT_ANGLE)
          | (np.abs(pitch) > MAX_TILT_ANGLE)
          | (np.asarray(gate_contacts) > 0))
