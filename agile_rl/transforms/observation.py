"""The policy's 19-number observation (thesis section 3.2.1), assembled from the raw keys."""

import torch
from torchrl.data import Unbounded
from torchrl.envs.transforms import Transform

from agile_rl.envs.swinging_gate import BAR_LENGTH, HINGE_POSITION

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
DRONE_POSITION, GATE_OFFSET, GATE_VELOCITY = slice(0, 3), slice(7, 10), slice(16, 19)

GATE_REST_CENTRE = (float(HINGE_POSITION[0]), float(HINGE_POSITION[1]),
                    float(HINGE_POSITION[2] - BAR_LENGTH))
"""The ring centre of a gate hanging still, world frame [m]: (2, 0, 3)."""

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


class HideGateAfterPassage(Transform):
  """Once the drone has passed through the ring this episode and is beyond
  the gate plane (world x >= the hinge's), the observation's gate terms are
  those of a ring hanging still: "gate centre - drone position" relative to
  `GATE_REST_CENTRE` and "gate centre linear velocity" zero. Before that, and
  for raw keys, rewards and termination always, nothing changes.

  Beyond the thesis. The passage is the one-time terms' memories of the
  step's end (`passage_keys`, e.g. ``("gate_bonus", "paid")``; any of them
  set), so place it after the reward terms; `gate_plane_x` [m, world x] is
  the gate plane's position (the hinge's). Why: trained policies follow the
  swinging ring after their passage (run 27a's, at x ~ 3.9 m, moved in y in
  phase with the ring, 0.6-0.75 of its swing, ending 0.4-0.9 m from the
  target after swings of 0.5-1.6 rad) although nothing pays for it; they
  hover tightly after a still ring (0.08 m). With the ring hidden after the
  passage the same policy ends 0.08 m from the target whatever the swing
  (docs/learning.md, session 28). The drone needs no sight of a ring behind
  it: the target is fixed.
  """

  def __init__(self, passage_keys, in_key="observation", gate_plane_x=HINGE_POSITION[0]):
    passage_keys = [tuple(key) if isinstance(key, (list, tuple)) else key
                    for key in passage_keys]
    if not passage_keys:
      raise ValueError("passage_keys is empty; allowed: the memories of one-time "
                       "reward terms, e.g. [('gate_bonus', 'paid')]")
    super().__init__(in_keys=[in_key, *passage_keys], out_keys=[in_key])
    self.gate_plane_x = float(gate_plane_x)
    self.register_buffer("rest_centre", torch.tensor(GATE_REST_CENTRE))

  def _call(self, next_tensordict):
    observation = next_tensordict.get(self.in_keys[0])
    passed = torch.stack([next_tensordict.get(key) for key in self.in_keys[1:]]).any(0)
    drone = observation[..., DRONE_POSITION]
    behind = passed & (drone[..., :1] >= self.gate_plane_x)
    still = observation.clone()
    still[..., GATE_OFFSET] = self.rest_centre.to(drone.dtype) - drone
    still[..., GATE_VELOCITY] = 0.0
    next_tensordict.set(self.out_keys[0], torch.where(behind, still, observation))
    return next_tensordict

  forward = _call

  def _reset(self, tensordict, tensordict_reset):
    return self._call(tensordict_reset)
