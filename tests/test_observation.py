"""The 19-number observation, checked against a hand-made concatenation."""

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from agile_rl.envs import BatchedGateEnv, make_base_env
from agile_rl.envs.crazyflie import HOVER_ROTOR_THRUST
from agile_rl.transforms import OBSERVATION_LAYOUT, GateObservation

from conftest import STATE_KEYS, fly


def test_observation_layout_covers_19_numbers_once():
  covered = np.concatenate([np.arange(19)[s] for s, _, _ in OBSERVATION_LAYOUT])
  np.testing.assert_array_equal(covered, np.arange(19))


def test_observation_is_the_thesis_concatenation():
  env = TransformedEnv(BatchedGateEnv(3, seed=4, dtype=torch.float64),
                       GateObservation())
  env.reset()
  td = fly(env, [np.full(4, HOVER_ROTOR_THRUST * 1.05)] * 20)[-1]
  obs = td["observation"]
  assert obs.dtype == torch.float32 and obs.shape == (3, 19)
  drone = td["drone", "position"]
  expected = torch.cat([drone, td["drone", "quaternion"],
                        td["gate", "position"] - drone,
                        td["drone", "linear_velocity"],
                        td["drone", "body_rates"],
                        td["gate", "linear_velocity"]], -1).float()
  torch.testing.assert_close(obs, expected, rtol=0, atol=0)
  # the gate-relative part is the ring centre seen from the drone
  np.testing.assert_allclose(obs[:, 7:10].numpy(),
                             (td["gate", "position"] - drone).numpy(),
                             rtol=1e-6, atol=1e-6)
  assert obs[:, 10:13].abs().max() > 0  # it has been moving
  for key in STATE_KEYS:  # the raw keys stay, in their own dtype
    assert td[key].dtype == torch.float64


def test_observation_after_partial_reset_matches_raw_keys():
  env = TransformedEnv(BatchedGateEnv(4, seed=1), GateObservation())
  env.reset()
  fly(env, [np.full(4, HOVER_ROTOR_THRUST)] * 5)
  reset = torch.tensor([[True], [False], [False], [True]])
  td = env.reset(TensorDict({"_reset": reset}, batch_size=[4]))
  torch.testing.assert_close(td["observation"][:, :3], td["drone", "position"])
  assert td["observation"][[0, 3], 10:16].abs().max() == 0  # at rest


def test_check_env_specs_with_observation():
  check_env_specs(TransformedEnv(BatchedGateEnv(8, seed=0), GateObservation()))
  env = TransformedEnv(make_base_env(8, num_workers=2, seed=0), GateObservation())
  check_env_specs(env)
  env.close()
