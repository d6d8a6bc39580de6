"""The task's y -> -y mirror: the sign vectors against mirrored flights in the
real physics, and the mirror-symmetric networks against them."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

import agile_rl.envs.crazyflie as cf
from agile_rl.envs.initial_state import StartRanges
from agile_rl.envs.make_env import make_env
from agile_rl.objectives.networks import PRIVILEGED_KEYS, make_actor_critic
from agile_rl.objectives.symmetry import (MIRROR_ACTION_SIGNS,
                                          MIRROR_OBSERVATION_SIGNS,
                                          MIRROR_PRIVILEGED_SIGNS)
from agile_rl.transforms.ctbr import C_MAX

HOVER_A0 = 2 * cf.GRAVITY / C_MAX - 1
OBSERVATION = torch.tensor(MIRROR_OBSERVATION_SIGNS)
ACTION = torch.tensor(MIRROR_ACTION_SIGNS)


def _flight(gate_angle, drone_y, actions, yaw_rate_max):
  """The observations and privileged readings of one flight from a fixed
  start under the given action sequence."""
  ranges = StartRanges(gate_angle=(gate_angle, gate_angle), drone_x=(-1.0, -1.0),
                       drone_y=(drone_y, drone_y), drone_z=(-0.3, -0.3))
  env = make_env(1, ranges=ranges, seed=0, yaw_rate_max=yaw_rate_max)
  td = env.reset()
  observations, privileged = [], []
  for action in actions:
    td["action"] = action[None]
    td = env.step(td)["next"]
    assert not td["done"].any()  # the comparison is of free flight
    observations.append(td["observation"][0].clone())
    privileged.append(torch.cat([td[key][0].float() for key in PRIVILEGED_KEYS]))
  env.close()
  return torch.stack(observations), torch.stack(privileged)


@pytest.mark.parametrize("yaw_rate_max", [3.0, 0.0])
def test_mirrored_actions_fly_the_mirrored_flight(yaw_rate_max):
  generator = torch.Generator().manual_seed(3)
  # a climbing, rolling, pitching and turning flight of 1 s beside a swinging gate
  actions = torch.rand(60, 4, generator=generator) * 0.6 - 0.3
  actions[:, 0] += HOVER_A0 + 0.05
  flight, flight_privileged = _flight(0.6, 0.4, actions, yaw_rate_max)
  mirror, mirror_privileged = _flight(-0.6, -0.4, actions * ACTION, yaw_rate_max)
  assert (flight[:, 1] - flight[0, 1]).abs().max() > 0.05  # it moved sideways
  assert flight[:, 15].abs().max() > 0.1 or yaw_rate_max == 0.0  # and turned
  torch.testing.assert_close(mirror, flight * OBSERVATION, atol=1e-4, rtol=1e-4)
  torch.testing.assert_close(mirror_privileged,
                             flight_privileged * torch.tensor(MIRROR_PRIVILEGED_SIGNS),
                             atol=1e-4, rtol=1e-4)
  # and not trivially: the unmirrored actions fly another flight
  other, _ = _flight(-0.6, -0.4, actions, yaw_rate_max)
  assert (other - flight * OBSERVATION).abs().max() > 0.05


def _mirrored(td):
  out = td.clone()
  out["observation"] = td["observation"] * OBSERVATION
  for key, sign in zip(PRIVILEGED_KEYS, MIRROR_PRIVILEGED_SIGNS):
    out[key] = td[key] * sign
  return out


def _random_states(n):
  generator = torch.Generator().manual_seed(0)
  return TensorDict({
      "observation": torch.randn(n, 19, generator=generator) * 2,
      ("gate_bonus", "paid"): (torch.rand(n, 1, generator=generator) > 0.5).float(),
      ("gate", "angle"): torch.randn(n, 1, generator=generator),
      ("gate", "angular_velocity"): torch.randn(n, 1, generator=generator)}, [n])


@pytest.mark.parametrize("observation_scales", ["running", "fixed"])
def test_mirror_symmetric_networks(observation_scales):
  actor, critic, norm = make_actor_critic((32, 32), (32, 32), privileged_critic=True,
                                          observation_scales=observation_scales,
                                          mirror_symmetric=True)
  for parameter in list(actor.parameters()) + list(critic.parameters()):
    torch.nn.init.normal_(parameter, std=0.3)  # not the near-zero initial layer
  states = _random_states(64)
  norm.update(states["observation"] + 1.0)  # statistics that are not symmetric
  with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
    action = actor(states.clone())["action"]
    mirrored_action = actor(_mirrored(states))["action"]
    value = critic(states.clone())["state_value"]
    mirrored_value = critic(_mirrored(states))["state_value"]
  torch.testing.assert_close(mirrored_action, action * ACTION)
  torch.testing.assert_close(mirrored_value, value)
  assert action[:, 1].abs().max() > 0.01 and value.std() > 0.01  # not constant
  # a state that is its own mirror image gets no roll or yaw command
  own = _random_states(8)
  own["observation"] = own["observation"] * (OBSERVATION > 0)
  with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
    own_action = actor(own)["action"]
  assert own_action[:, [1, 3]].abs().max() < 1e-6
  assert own_action[:, [0, 2]].abs().max() > 0.01

  # the same networks without the mirror are not symmetric
  plain_actor, _, _ = make_actor_critic((32, 32), (32, 32))
  plain_actor.load_state_dict(actor.state_dict())
  with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
    plain = plain_actor(states.clone())["action"]
    plain_mirrored = plain_actor(_mirrored(states))["action"]
  assert (plain_mirrored - plain * ACTION).abs().max() > 0.01
