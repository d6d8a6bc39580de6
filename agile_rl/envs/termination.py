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


CRASH_CAUSES = {0: "none", 1: "gate contact", 2: "flipped", 3: "ground", 4: "lost"}
"""Codes of `crash_cause`: 0 the episode did not crash; 1 the drone touched
the gate (bar or ring); 2 |roll| or |pitch| > pi/2; 3 altitude < 0.2 m;
4 more than 20 m from the ring centre."""


def crash_cause(drone_position, drone_quaternion, gate_position):
  """Why each of a batch of crashed states ended, as CRASH_CAUSES codes.

  From the state at the crash, without the contact count: a crash that is
  not lost, on the ground or flipped is a gate contact (a diverged
  simulation, reset as a crash, reads as one too). Where two causes hold
  at once the first of lost, ground, flipped is named.
  Arguments as `crash_mask`, (..., 3) and (..., 4); returns int (...).
  """
  roll, pitch = roll_pitch(drone_quaternion)
  distance = np.linalg.norm(gate_position - drone_position, axis=-1)
  flipped = (np.abs(roll) > MAX_TILT_ANGLE) | (np.abs(pitch) > MAX_TILT_ANGLE)
  return np.select([distance > MAX_GATE_DISTANCE,
                    drone_position[..., 2] < MIN_ALTITUDE, flipped],
                   [4, 3, 2], default=1)
