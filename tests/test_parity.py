"""The composer env and the batched env are one task: same starts, same trajectories."""

import numpy as np
import pytest
import torch

from agile_rl.envs import BatchedGateEnv, ComposerGateEnv
from agile_rl.envs.crazyflie import HOVER_ROTOR_THRUST

from conftest import STATE_KEYS, fly, start_composer

PITCH = np.array([-1.0, -1.0, 1.0, 1.0])


def into_the_ring():
  """Rotor thrusts [N] that tip the drone forward and back to level, climbing
  slowly: from (0, 0, 3.3) it flies along +x into the top of the resting ring."""
  thrusts = []
  for t in range(700):
    pulse = 1 if t < 6 else -1 if t < 12 else 0
    thrusts.append((HOVER_ROTOR_THRUST + 0.001 * pulse * PITCH) * 1.005)
  return thrusts


def swinging_past():
  """Rotor thrusts [N] for a climb with a gentle sideways drift: the drone
  survives the whole episode beside the swinging gate."""
  roll = np.array([1.0, -1.0, -1.0, 1.0])
  thrusts = []
  for t in range(700):
    pulse = 1 if 50 <= t < 55 else -1 if 55 <= t < 60 else 0
    thrusts.append((HOVER_ROTOR_THRUST + 0.0005 * pulse * roll) * 1.001)
  return thrusts


def both_envs(drone_position, gate_angle):
  batched = BatchedGateEnv(1, seed=0, dtype=torch.float64)
  batched.reset()
  batched.set_start_states([0], np.asarray([drone_position]), [gate_angle])
  composer = ComposerGateEnv(seed=0, dtype=torch.float64)
  start_composer(composer, drone_position, gate_angle)
  return batched, composer


def assert_same_trajectory(batched, composer, thrusts):
  out_b = fly(batched, thrusts)
  out_c = fly(composer, thrusts)
  assert len(out_b) == len(out_c)
  for td_b, td_c in zip(out_b, out_c):
    for key in STATE_KEYS:
      assert torch.abs(td_b[key][0] - td_c[key]).max() <= 1e-9, key
    for flag in ("done", "terminated", "truncated"):
      assert td_b[flag][0].item() == td_c[flag].item(), flag
  # the MuJoCo states themselves, not only the sensor readings
  np.testing.assert_allclose(batched.batch.bind("qpos")[0],
                             composer.physics.data.qpos, rtol=0, atol=1e-9)
  np.testing.assert_allclose(batched.batch.bind("qvel")[0],
                             composer.physics.data.qvel, rtol=0, atol=1e-9)
  return out_b


def test_parity_through_a_crash_into_the_gate():
  batched, composer = both_envs([0.0, 0.0, 3.3], 0.0)
  out = assert_same_trajectory(batched, composer, into_the_ring())
  assert out[-1]["terminated"].item()
  assert 100 < len(out) < 700
  assert batched.gate_contacts()[0] > 0 and composer.gate_contacts() > 0
  # it hit the ring, it did not fall or fly away
  assert out[-1]["drone", "position"][0, 2].item() > 3.0
  assert abs(out[-1]["drone", "position"][0, 0].item() - 2.0) < 0.2


def test_parity_over_a_whole_truncated_episode():
  batched, composer = both_envs([-1.0, 1.0, 2.5], -1.2)
  out = assert_same_trajectory(batched, composer, swinging_past())
  assert len(out) == 700
  assert out[-1]["truncated"].item() and not out[-1]["terminated"].item()
  angles = torch.stack([td["gate", "angle"][0, 0] for td in out])
  assert angles.max() > 1.0 and angles.min() < -1.0  # the gate really swung


@pytest.mark.parametrize("ranges, training", [("train", True), ("test", False)])
def test_same_seed_same_start_states(ranges, training):
  """Simulation i of a batch seeded s starts where a composer env seeded
  simulation_seeds[i] starts, episode after episode."""
  batched = BatchedGateEnv(3, seed=7, ranges=ranges, training=training,
                           dtype=torch.float64)
  composers = [ComposerGateEnv(seed=int(s), ranges=ranges, training=training,
                               dtype=torch.float64)
               for s in batched.simulation_seeds]
  for _ in range(3):
    td_b = batched.reset()
    for i, env in enumerate(composers):
      td_c = env.reset()
      for key in STATE_KEYS:
        torch.testing.assert_close(td_b[key][i], td_c[key], rtol=0, atol=0)
