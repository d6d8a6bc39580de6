"""The raw keys both TorchRL envs write, their sensors, units and frames, and their specs.

TorchRL specs carry no units, so this table is where they are stated; both envs
expose it as ``env.raw_key_units``.
"""

import numpy as np
import torch
from torchrl.data import Bounded, Categorical, Composite, Unbounded

from agile_rl.envs.crazyflie import MAX_ROTOR_THRUST

RAW_KEYS = {
    # key: (sensor name in the compiled model, size, unit and frame)
    ("drone", "position"): ("crazyflie/position", 3, "m, world frame"),
    ("drone", "quaternion"): ("crazyflie/quaternion", 4,
                              "unit quaternion w x y z, world from body"),
    ("drone", "linear_velocity"): ("crazyflie/linear_velocity", 3,
                                   "m/s, world frame"),
    ("drone", "body_rates"): ("crazyflie/body_rates", 3,
                              "rad/s, body frame (gyro)"),
    ("gate", "position"): ("gate/position", 3, "m, world frame, ring centre"),
    ("gate", "linear_velocity"): ("gate/linear_velocity", 3,
                                  "m/s, world frame, ring centre"),
    ("gate", "angle"): ("gate/angle", 1, "rad, hinge angle about world x, 0 = hanging"),
    ("gate", "angular_velocity"): ("gate/angular_velocity", 1,
                                   "rad/s, hinge rate about world x"),
}
CONTACT_SENSOR = "drone_gate_contact"
"""Sensor counting the drone's contacts with any gate geom."""
ACTION_UNITS = "N, thrust of rotors 1-4 along body z, clipped to [0, 0.15]"
NUM_ROTORS = 4

UNITS = {key: unit for key, (_, _, unit) in RAW_KEYS.items()}
UNITS["action"] = ACTION_UNITS


def make_specs(batch_size, dtype, action_low=0.0, action_high=MAX_ROTOR_THRUST):
  """(observation, action, reward, done) specs for a batch shape; the action's
  bounds default to the rotor thrusts' [N]."""
  batch_size = torch.Size(batch_size)
  groups = {}
  for (group, name), (_, size, _) in RAW_KEYS.items():
    groups.setdefault(group, {})[name] = Unbounded(
        shape=(*batch_size, size), dtype=dtype)
  observation = Composite(
      {group: Composite(leaves, shape=batch_size)
       for group, leaves in groups.items()}, shape=batch_size)
  shape = (*batch_size, NUM_ROTORS)
  action = Bounded(low=torch.as_tensor(action_low, dtype=dtype).expand(shape),
                   high=torch.as_tensor(action_high, dtype=dtype).expand(shape),
                   shape=shape, dtype=dtype)
  reward = Unbounded(shape=(*batch_size, 1), dtype=dtype)
  flag = Categorical(2, shape=(*batch_size, 1), dtype=torch.bool)
  done = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(),
                   shape=batch_size)
  return observation, action, reward, done


def checked_action(action, batch_size, low, high, what):
  """The action tensor as float64 numpy, clipped to [low, high].

  Raises:
    ValueError: the action's shape is not batch_size + (4,) or it holds a
      non-finite value; raised before anything is stepped.
  """
  expected = (*batch_size, NUM_ROTORS)
  if tuple(action.shape) != expected:
    raise ValueError(
        f"action has shape {tuple(action.shape)}; allowed: {expected} "
        f"(batch shape + {what})")
  values = action.detach().to("cpu", torch.float64).numpy()
  if not np.isfinite(values).all():
    raise ValueError(f"action holds a non-finite value; allowed values: "
                     f"finite {what} (clipped to [{low}, {high}])")
  return np.clip(values, low, high)


def rotor_thrusts(action, batch_size):
  """The action tensor as float64 rotor thrusts [N] for MuJoCo, clipped to
  [0, MAX_ROTOR_THRUST]; ValueError as `checked_action`."""
  return checked_action(action, batch_size, 0.0, MAX_ROTOR_THRUST,
                        "4 rotor thrusts in N")
