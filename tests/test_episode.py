"""Episode bookkeeping: outcomes against known behaviour, the strict traversal test."""

import pytest
import torch

from agile_rl.envs import StartRanges, make_env
from agile_rl.transforms.episode import (CRASHED, NOT_PASSED, RUNNING, SUCCESS,
                                         crosses_gate_inside)

from test_rewards import AT_THE_GATE, HOVER


def start_at(x, y, z, gate_angle=0.0):
  return StartRanges(gate_angle=(gate_angle, gate_angle), drone_x=(x, x),
                     drone_y=(y, y), drone_z=(z - 3.0, z - 3.0))


def fly_episode(ranges, action, reward="sync", num_envs=2):
  """One episode of a constant policy action; returns the "next" tensordicts."""
  env = make_env(num_envs, reward=reward, ranges=ranges, seed=0)
  td = env.reset()
  out = []
  for _ in range(700):
    td["action"] = torch.tensor(action).expand(env.action_spec.shape).clone()
    td = env.step(td)["next"]
    out.append(td.clone())
    if td["done"].all():
      break
  env.close()
  return out


def test_hovering_in_the_ring_is_a_success():
  out = fly_episode(AT_THE_GATE, HOVER)
  assert len(out) == 700
  last = out[-1]["episode"]
  assert (last["outcome"] == SUCCESS).all()
  assert (last["traversal_step"] == 1).all() and last["traversed"].all()
  # it never crossed the plane from the start side: not a strict traversal
  assert not last["traversed_strict"].any() and not last["strict_success"].any()
  assert (last["step_count"] == 700).all()
  assert all((td["episode", "outcome"] == RUNNING).all() for td in out[:-1])
  # the return sums every reward of the episode
  total = torch.stack([td["reward"] for td in out]).sum(0)
  # (a float32 running sum over 700 steps: agrees to ~1e-5 relative)
  torch.testing.assert_close(last["return"], total.float(), rtol=2e-5, atol=0)


def test_hovering_away_from_the_gate_is_not_passed():
  out = fly_episode(start_at(-2.0, 0.0, 3.0), HOVER)
  last = out[-1]["episode"]
  assert len(out) == 700 and (last["outcome"] == NOT_PASSED).all()
  assert (last["traversal_step"] == -1).all()


def test_each_episode_keeps_its_gate_start_angle_across_resets():
  """("episode", "start_gate_angle") is the hinge angle the episode began
  with, at every step of it, and a reset simulation's new one (evaluation
  mode: every episode draws its angle; training keeps one per simulation)."""
  ranges = StartRanges(gate_angle=(-1.2, 1.2), drone_x=(-2.0, -2.0),
                       drone_y=(0.0, 0.0), drone_z=(0.0, 0.0))
  env = make_env(4, reward="sync", ranges=ranges, seed=3, training=False)
  td = env.reset()
  start = td["gate", "angle"].float()
  assert torch.equal(td["episode", "start_gate_angle"], start)
  assert start.abs().max() > 0.1 and len(set(start.flatten().tolist())) == 4
  resets = 0
  for _ in range(120):  # falling: every episode crashes within a few dozen steps
    td["action"] = torch.tensor([-1.0, 0.0, 0.0, 0.0]).expand(env.action_spec.shape).clone()
    out, td = env.step_and_maybe_reset(td)
    assert torch.equal(out["next", "episode", "start_gate_angle"], start)
    done = out["next", "done"].squeeze(-1)
    if done.any():
      resets += int(done.sum())
      new = td["gate", "angle"].float()
      assert torch.equal(td["episode", "start_gate_angle"][done], new[done])
      assert not torch.equal(new[done], start[done])  # a fresh draw
      start = torch.where(done[:, None], new, start)
  env.close()
  assert resets >= 4


def test_falling_is_a_crash():
  out = fly_episode(start_at(-2.0, 0.0, 3.0), [-1.0, 0.0, 0.0, 0.0])
  last = out[-1]["episode"]
  assert len(out) < 700 and (last["outcome"] == CRASHED).all()
  assert out[-1]["terminated"].all()


def test_flying_through_the_resting_ring_is_a_strict_traversal():
  """Tip forward from (1.2, 0, 3), level out, and coast through x = 2 at the
  ring's height: crossing inside the opening, then on towards the target."""
  env = make_env(1, reward="sync", ranges=start_at(1.2, 0.0, 3.0), seed=0)
  td = env.reset()
  crossed_at = None
  for t in range(240):
    pitch = 0.5 if t < 6 else -0.5 if t < 12 else 0.0
    td["action"] = torch.tensor([[HOVER[0], 0.0, pitch, 0.0]])
    td = env.step(td)["next"]
    if crossed_at is None and td["episode", "traversed_strict"].item():
      crossed_at = t
      assert abs(td["drone", "position"][0, 2].item() - 3.0) < 0.2
  env.close()
  assert crossed_at is not None and not td["terminated"].item()
  assert td["drone", "position"][0, 0].item() > 2.0


@pytest.mark.parametrize("before, after, gate0, gate1, expected", [
    ((1.9, 0.0, 3.0), (2.1, 0.0, 3.0), (2, 0, 3), (2, 0, 3), True),
    ((1.9, 0.0, 3.0), (2.1, 0.0, 3.0), (2, 0.3, 3), (2, 0.3, 3), False),  # hits the tube line
    ((2.1, 0.0, 3.0), (1.9, 0.0, 3.0), (2, 0, 3), (2, 0, 3), False),      # wrong way
    ((1.8, 0.0, 3.0), (1.95, 0.0, 3.0), (2, 0, 3), (2, 0, 3), False),     # not there yet
    # endpoints off-centre either way; the interpolated crossing is at the centre
    ((1.9, -0.4, 3.0), (2.1, 0.4, 3.0), (2, 0, 3), (2, 0, 3), True),
    # the gate swings past: at the crossing instant it is 0.5 m away
    ((1.9, 0.0, 3.0), (2.1, 0.0, 3.0), (2, 0.0, 3), (2, 1.0, 3), False),
])
def test_strict_crossing(before, after, gate0, gate1, expected):
  t = lambda x: torch.tensor([x], dtype=torch.float64)
  assert crosses_gate_inside(t(before), t(after), t(gate0), t(gate1)).item() is expected
