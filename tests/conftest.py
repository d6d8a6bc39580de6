"""Helpers shared by the tests: real MuJoCo, real TorchRL envs, no mocks."""

import numpy as np
import torch
from tensordict import TensorDict

STATE_KEYS = [("drone", "position"), ("drone", "quaternion"),
              ("drone", "linear_velocity"), ("drone", "body_rates"),
              ("gate", "position"), ("gate", "linear_velocity"),
              ("gate", "angle"), ("gate", "angular_velocity")]


def start_composer(env, drone_position, gate_angle):
  """Resets a ComposerGateEnv, then puts it in a chosen start state."""
  env.reset()
  env.task.set_start_state(env.physics, np.asarray(drone_position, float),
                           gate_angle)
  env.physics.forward()


def action_td(env, thrust):
  """A tensordict holding rotor thrusts [N], broadcast to the env's batch."""
  action = torch.as_tensor(np.asarray(thrust), dtype=env.action_spec.dtype)
  return TensorDict({"action": action.expand(env.action_spec.shape).clone()},
                    batch_size=env.batch_size)


def fly(env, thrusts, stop_when_done=True):
  """Steps `env` through a sequence of rotor thrusts [N] (each broadcast to the
  batch); returns the "next" tensordicts, stopping once any simulation is done."""
  out = []
  for thrust in thrusts:
    td = env.step(action_td(env, thrust))["next"].clone()
    out.append(td)
    if stop_when_done and td["done"].any():
      break
  return out
