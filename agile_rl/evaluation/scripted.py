"""`FlyToPoint`: a hand-written position controller that speaks the policy's action.

It checks the pipeline against known behaviour: flown straight at the target
through a gate that hangs still, it must traverse and succeed; aimed through
the bar, it must crash. It reads raw keys, not ``"observation"``.
"""

import torch
from tensordict.nn import TensorDictModuleBase

from agile_rl.envs.crazyflie import GRAVITY
from agile_rl.transforms.ctbr import C_MAX, OMEGA_MAX


def rotation_matrix(quaternion):
  """World-from-body rotation matrices (..., 3, 3) of unit quaternions w x y z."""
  w, x, y, z = quaternion.unbind(-1)
  return torch.stack([
      torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
      torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
      torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
  ], -2)


class FlyToPoint(TensorDictModuleBase):
  """Flies each drone to `point` (world frame, m) and holds it there.

  A cascade: a PD on position gives the wanted acceleration (at most
  `max_acceleration` m/s² sideways), its thrust direction sets the body z
  axis, and the tilt error becomes body-rate setpoints; yaw is held at 0.
  Writes ``"action"`` in [-1, 1]^4 (thrust, roll, pitch, yaw rate).
  """

  def __init__(self, point, position_gain=2.0, velocity_gain=2.5,
               attitude_gain=8.0, yaw_gain=2.0, max_acceleration=3.0):
    super().__init__()
    self.in_keys = [("drone", "position"), ("drone", "linear_velocity"),
                    ("drone", "quaternion")]
    self.out_keys = ["action"]
    self.register_buffer("point", torch.as_tensor(point, dtype=torch.float32))
    self.register_buffer("omega_max", torch.tensor(OMEGA_MAX, dtype=torch.float32))
    self.gains = (position_gain, velocity_gain, attitude_gain, yaw_gain)
    self.max_acceleration = max_acceleration

  def forward(self, tensordict):
    kp, kd, k_attitude, k_yaw = self.gains
    position = tensordict.get(("drone", "position")).float()
    velocity = tensordict.get(("drone", "linear_velocity")).float()
    rotation = rotation_matrix(tensordict.get(("drone", "quaternion")).float())
    acceleration = kp * (self.point - position) - kd * velocity
    sideways = acceleration[..., :2]
    norm = torch.linalg.vector_norm(sideways, dim=-1, keepdim=True)
    sideways = sideways * (self.max_acceleration / norm.clamp_min(self.max_acceleration))
    force = torch.cat([sideways, acceleration[..., 2:] + GRAVITY], -1)  # per unit mass
    body_z = rotation[..., :, 2]
    thrust = (force * body_z).sum(-1, keepdim=True).clamp(0, C_MAX)
    wanted_z = force / torch.linalg.vector_norm(force, dim=-1, keepdim=True)
    tilt_error = torch.linalg.cross(body_z, wanted_z)  # world frame, rad (small)
    rates = k_attitude * (rotation.transpose(-1, -2) @ tilt_error.unsqueeze(-1)).squeeze(-1)
    rates[..., 2] = -k_yaw * rotation[..., 1, 0]  # body x's world-y part ~ yaw
    action = torch.cat([2 * thrust / C_MAX - 1, rates / self.omega_max], -1)
    tensordict.set("action", action.clamp(-1, 1))
    return tensordict
