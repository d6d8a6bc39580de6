"""The 19-number observation, checked against a hand-made concatenation."""

import numpy as np
import pytest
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


def test_hide_gate_after_passage_shows_a_still_ring_behind_the_plane_only():
  """The gate terms of the observation are a still ring's (rest centre -
  drone, zero velocity) exactly when a passage memory is set and the drone
  is beyond the gate plane (x >= 2 m); everything else is untouched."""
  from agile_rl.transforms import HideGateAfterPassage
  from agile_rl.transforms.observation import GATE_REST_CENTRE
  observation = torch.randn(4, 19)
  observation[:, 0] = torch.tensor([3.0, 3.0, 1.9, 3.5])  # drone x [m]
  bonus = torch.tensor([[True], [False], [True], [False]])
  passage = torch.tensor([[False], [False], [False], [True]])
  td = TensorDict({"observation": observation.clone(), ("gate_bonus", "paid"): bonus,
                   ("gate_passage", "paid"): passage}, batch_size=[4])
  hide = HideGateAfterPassage([("gate_bonus", "paid"), ("gate_passage", "paid")])
  out = hide(td)["observation"]
  hidden = torch.tensor([True, False, False, True])  # passed and behind the plane
  torch.testing.assert_close(out[~hidden], observation[~hidden], rtol=0, atol=0)
  still = observation[hidden].clone()
  still[:, 7:10] = torch.tensor(GATE_REST_CENTRE) - still[:, 0:3]
  still[:, 16:19] = 0
  torch.testing.assert_close(out[hidden], still, rtol=0, atol=0)
  assert GATE_REST_CENTRE == (2.0, 0.0, 3.0)


def test_make_env_hides_the_gate_after_the_rewards_memories():
  from agile_rl.envs import make_env
  from agile_rl.envs.make_env import find_transforms
  from agile_rl.transforms import HideGateAfterPassage
  from torchrl.envs import Compose
  env = make_env(4, reward="sync_through_held", seed=0, hide_gate_after_passage=True)
  (hide,) = find_transforms(env, HideGateAfterPassage)
  assert hide.in_keys[1:] == [("gate_bonus", "paid"), ("gate_passage", "paid")]
  order = [type(t) for t in env.transform]  # right after the reward terms, which write them
  assert order.index(HideGateAfterPassage) == order.index(Compose) + 1
  td = env.reset()  # nothing passed yet: the ring as it is
  torch.testing.assert_close(td["observation"][:, 7:10],
                             (td["gate", "position"] - td["drone", "position"]).float())
  check_env_specs(env)
  with pytest.raises(ValueError, match="hide_gate_after_passage=True needs a reward "
                     "with a gate bonus or passage term; reward='target' has none"):
    make_env(4, reward="target", hide_gate_after_passage=True)

