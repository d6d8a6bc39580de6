"""The policy's 19-number observation (thesis section 3.2.1), assembled from the raw keys."""

import torch
from torchrl.data import Unbounded
from torchrl.envs.transforms import Transform

OBSERVATION_LAYOUT = (
    # (slice of "observation", what, unit and frame)
    (slice(0, 3), "drone position", "m, world frame"),
    (slice(3, 7), "drone orientation quaternion", "w x y z, world from body"),
    (slice(7, 10), "gate centre - drone position", "m, world frame"),
    (slice(10, 13), "drone linear velocity", "m/s, world frame"),
    (slice(13, 16), "drone body rates", "rad/s, body frame"),
    (slice(16, 19), "gate centre linear velocity", "m/s, world frame"),
)
OBSERVATION_SIZE = 19

_RAW_KEYS = [("drone", "position"), ("drone", "quaternion"),
             ("gate", "position"), ("drone", "linear_velocity"),
             ("drone", "body_rates"), ("gate", "linear_velocity")]


class GateObservation(Transform):
  """Writes the float32 ``"observation"`` of OBSERVATION_LAYOUT; the raw keys stay.

  Physical values, unnormalised: the controller and the reward terms read the
  raw keys, and a normalisation, if any, writes a key of its own.
  """

  def __init__(self, out_key="observation"):
    super().__init__(in_keys=list(_RAW_KEYS), out_keys=[out_key])

  def _call(self, next_tensordict):
    drone, quaternion, gate, velocity, rates, gate_velocity = (
        next_tensordict.get(key) for key in self.in_keys)
    observation = torch.cat(
        [drone, quaternion, gate - drone, velocity, rates, gate_velocity],
        dim=-1).to(torch.float32)
    next_tensordict.set(self.out_keys[0], observation)
    return next_tensordict

  forward = _call

  def _reset(self, tensordict, tensordict_reset):
    return self._call(tensordict_reset)

  def transform_observation_spec(self, observation_spec):
    observation_spec[self.out_keys[0]] = Unbounded(
        shape=(*observation_spec.shape, OBSERVATION_SIZE), dtype=torch.float32,
        device=observation_spec.device)
    return observation_spec
