"""Reward terms at hand-made states, and the once-per-episode gate bonus in real envs."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from agile_rl.envs import StartRanges, find_transforms, make_env
from agile_rl.envs.initial_state import TARGET_POSITION
from agile_rl.evaluation import FlyToPoint
from agile_rl.transforms.rewards import (GATE_BONUS_PAID_KEY, PASSAGE_OPENING,
                                         SYNC_MAX, GateBonus, GatePassage,
                                         GateProgress, GateVelocityMatch,
                                         SyncHeldAfterPassage, SyncReward,
                                         TargetAfterPassage, TargetReward,
                                         make_reward)
from agile_rl.transforms.ctbr import C_MAX
from agile_rl.objectives.config import PPOConfig
from agile_rl.envs.crazyflie import GRAVITY

HOVER = [2 * GRAVITY / C_MAX - 1, 0.0, 0.0, 0.0]
LEVEL = [1.0, 0.0, 0.0, 0.0]


def state(position, quaternion=LEVEL, body_rates=(0, 0, 0), gate=(2, 0, 3)):
  row = lambda x: torch.tensor(np.array([x], dtype=np.float64))
  return TensorDict({
      ("drone", "position"): row(position),
      ("drone", "quaternion"): row(quaternion),
      ("drone", "body_rates"): row(body_rates),
      ("gate", "position"): row(gate),
  }, batch_size=[1])


@pytest.mark.parametrize("offset, quaternion, yaw_rate, expected", [
    ((0, 0, 0), LEVEL, 0.0, 3.0),                     # at the target, level
    ((1, 0, 0), LEVEL, 0.0, 0.5 + 0.5 * 2),           # d = 1 m: r_dist = 1/2
    ((0, 2, 0), LEVEL, 0.0, 0.2 + 0.2 * 2),           # d = 2 m: r_dist = 1/5
    ((0, 0, 0), [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0], 0.0,
     1 + 1 * (0.5 + 1)),                              # rolled 90 deg: tilt 1
    ((0, 0, 0), LEVEL, 1.0, 1 + 1 * (1 + 0.5)),       # yaw rate 1 rad/s
    ((0, 0, 3), [0.0, 1.0, 0.0, 0.0], 2.0,
     0.1 + 0.1 * (1 / 5 + 1 / 5)),                    # upside down: tilt 2
])
def test_target_term(offset, quaternion, yaw_rate, expected):
  td = state(TARGET_POSITION + np.array(offset), quaternion, (0.3, -0.2, yaw_rate))
  assert TargetReward().term(None, td).item() == pytest.approx(expected, rel=1e-12)


def test_sync_term():
  td = state([0, 0, 3], gate=(2, 1, 3))
  assert SyncReward().term(None, td).item() == pytest.approx(0.5 + 1.0)
  td = state([0, 0.5, 1], gate=(2, -0.5, 3))
  assert SyncReward().term(None, td).item() == pytest.approx(0.5 + 0.2)


def test_sync_held_after_passage_pays_the_maximum_once_passed():
  """Out of line with the ring (r_sync 1.5): that before the passage, 2 after."""
  held = SyncHeldAfterPassage()
  td = state([0, 0, 3], gate=(2, 1, 3))
  for passed_by_bonus, passed_by_passage, expected in [
      (False, False, 1.5), (True, False, SYNC_MAX), (False, True, SYNC_MAX)]:
    td.set(GATE_BONUS_PAID_KEY, torch.full((1, 1), passed_by_bonus))
    td.set((GatePassage.memory, "paid"), torch.full((1, 1), passed_by_passage))
    assert held.term(None, td).item() == pytest.approx(expected)


def test_sync_before_passage_scales_only_the_terms_before_the_passage():
  """With sync_before_passage = 0.25: 1.5 * 0.25 before the passage, still the
  maximum 2 after it; in a real env the term pays that share of the unscaled
  one at every step before a passage."""
  held, = [term for term in make_reward("sync_through_held", sync_before_passage=0.25)
           if isinstance(term, SyncHeldAfterPassage)]
  td = state([0, 0, 3], gate=(2, 1, 3))
  for passed, expected in [(False, 0.375), (True, SYNC_MAX)]:
    td.set(GATE_BONUS_PAID_KEY, torch.full((1, 1), passed))
    td.set((GatePassage.memory, "paid"), torch.zeros(1, 1, dtype=torch.bool))
    assert held.term(None, td).item() == pytest.approx(expected)
  terms = {}
  for scale in (1.0, 0.25):
    env = make_env(4, reward="sync_through_held", seed=3, sync_before_passage=scale)
    hover = lambda td: td.set("action", torch.tensor([HOVER] * 4, dtype=torch.float32))
    rollout = env.rollout(20, hover, break_when_any_done=False)  # 0.33 s: no passage
    terms[scale] = rollout["next", "reward_terms", "sync_held_after_passage"]
    env.close()
  assert terms[1.0].min() > 0
  torch.testing.assert_close(terms[0.25], 0.25 * terms[1.0])


def test_sync_before_passage_is_checked():
  with pytest.raises(ValueError, match=r"sync_before_passage=1.5; allowed values: \[0, 1\]"):
    make_reward("sync_through_held", sync_before_passage=1.5)
  with pytest.raises(ValueError, match="sync_before_passage=0.5 needs reward 'sync_through_held'"):
    make_reward("sync", sync_before_passage=0.5)
  with pytest.raises(ValueError, match=r"sync_before_passage=-0.1; allowed values"):
    PPOConfig(reward="sync_through_held", sync_before_passage=-0.1)
  with pytest.raises(ValueError, match="sync_before_passage=0.5 needs a reward with "
                     "SyncHeldAfterPassage; allowed: 'sync_through_held'"):
    PPOConfig(reward="sync", sync_before_passage=0.5)


def test_gate_bonus_term_pays_once():
  bonus = GateBonus()
  before = state([2.0, 0.05, 3.0]).set(GATE_BONUS_PAID_KEY,
                                       torch.zeros(1, 1, dtype=torch.bool))
  inside = state([2.0, 0.0, 3.09])
  assert bonus.term(before, inside).item() == 100.0
  assert inside[GATE_BONUS_PAID_KEY].item()
  again = state([2.0, 0.0, 3.0])
  assert bonus.term(inside, again).item() == 0.0
  outside = state([2.0, 0.0, 3.11]).set(GATE_BONUS_PAID_KEY,
                                        torch.zeros(1, 1, dtype=torch.bool))
  assert bonus.term(outside, state([2.0, 0.101, 3.0])).item() == 0.0


def test_gate_progress_pays_the_approach_until_the_bonus():
  progress = GateProgress(scale=10.0)
  unpaid = torch.zeros(1, 1, dtype=torch.bool)
  before = state([0.0, 0.0, 3.0]).set(GATE_BONUS_PAID_KEY, unpaid)
  # 0.5 m closer to the ring centre at (2, 0, 3): +5
  assert progress.term(before, state([0.5, 0.0, 3.0])).item() == pytest.approx(5.0)
  # away from it: the same, negative; the gate's own motion counts too
  assert progress.term(before, state([-0.5, 0.0, 3.0])).item() == pytest.approx(-5.0)
  assert progress.term(before, state([0.0, 0.0, 3.0], gate=(1.5, 0, 3))).item() \
      == pytest.approx(5.0)
  paid = state([2.05, 0.0, 3.0]).set(GATE_BONUS_PAID_KEY, ~unpaid)
  assert progress.term(paid, state([3.0, 0.0, 3.0])).item() == 0.0  # after the bonus
  # a miss: flying on behind the plane, without the bonus, is charged
  missed = state([2.5, 0.5, 3.0]).set(GATE_BONUS_PAID_KEY, unpaid)
  farther = np.hypot(1.5, 0.5) - np.hypot(0.5, 0.5)
  assert progress.term(missed, state([3.5, 0.5, 3.0])).item() \
      == pytest.approx(-10 * farther)


def test_velocity_match_pays_the_sideways_mismatch_removed_until_the_bonus():
  match = GateVelocityMatch(scale=10.0)
  def moving(drone_velocity, gate_velocity, paid=False):
    return state([1.0, 0.0, 3.0]).update({
        ("drone", "linear_velocity"): torch.tensor([drone_velocity], dtype=torch.float64),
        ("gate", "linear_velocity"): torch.tensor([gate_velocity], dtype=torch.float64),
        GATE_BONUS_PAID_KEY: torch.tensor([[paid]])})
  # mismatch (y, z) from (2, 0) to (0.5, 0) m/s: +15; the approach speed (x) does not count
  before = moving([0.0, 0.0, 0.0], [0.0, 2.0, 0.0])
  assert match.term(before, moving([3.0, 1.5, 0.0], [0.0, 2.0, 0.0])).item() \
      == pytest.approx(15.0)
  # falling behind the ring is charged as much
  assert match.term(before, moving([0.0, -1.0, 0.0], [0.0, 2.0, 0.0])).item() \
      == pytest.approx(-10.0)
  # both axes: |(1, 2)| = sqrt(5) m/s matched
  assert match.term(moving([0.0, 0.0, 0.0], [0.0, 1.0, 2.0]),
                    moving([0.0, 1.0, 2.0], [0.0, 1.0, 2.0])).item() \
      == pytest.approx(10 * np.sqrt(5))
  # nothing once the bonus is paid
  assert match.term(moving([0.0, 0.0, 0.0], [0.0, 2.0, 0.0], paid=True),
                    moving([0.0, 2.0, 0.0], [0.0, 2.0, 0.0], paid=True)).item() == 0.0


AT_THE_GATE = StartRanges(gate_angle=(0.0, 0.0), drone_x=(2.0, 2.0),
                          drone_y=(0.0, 0.0), drone_z=(0.0, 0.0))
"""Starts the drone level at the resting ring's centre, (2, 0, 3)."""


def hover(env, steps, td):
  out = []
  for _ in range(steps):
    td["action"] = torch.tensor(HOVER).expand(env.action_spec.shape).clone()
    td = env.step_and_maybe_reset(td)
    out.append(td[0]["next"].clone())
    td = td[1]
  return out, td


@pytest.mark.parametrize("num_workers", [1, 2])
def test_gate_bonus_once_per_episode_and_per_env_on_partial_reset(num_workers):
  env = make_env(4, num_workers, reward="sync", ranges=AT_THE_GATE, seed=0)
  td = env.reset()
  out, td = hover(env, 10, td)
  gate = torch.stack([o["reward_terms", "gate"] for o in out])  # (T, *batch, 1)
  # paid at the first step only, in every env (workers included)
  assert (gate[0] == 100).all() and (gate[1:] == 0).all()
  # sync and target terms are there too
  reward = torch.stack([o["reward"] for o in out])
  terms = sum(torch.stack([o["reward_terms", k] for o in out])
              for k in ("target", "gate", "sync"))
  torch.testing.assert_close(reward, terms)
  # partially reset one env: it is paid again, the others are not
  reset = torch.zeros(env.batch_size + (1,), dtype=torch.bool)
  reset.view(-1)[1] = True
  td.set("_reset", reset)
  td = env.reset(td)
  assert td["reward_terms", "gate"].abs().max() == 0
  out, td = hover(env, 3, td)
  gate = torch.stack([o["reward_terms", "gate"] for o in out]).reshape(3, 4)
  np.testing.assert_array_equal(gate.numpy(),
                                [[0, 100, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
  # a full reset pays everyone again
  td = env.reset()
  out, _ = hover(env, 1, td)
  assert (out[0]["reward_terms", "gate"] == 100).all()
  env.close()


@pytest.mark.parametrize("reward", ["target", "sparse", "sync", "sync_progress",
                                    "sync_passage", "sync_velocity", "sync_through",
                                    "sync_through_hover", "sync_through_held"])
@pytest.mark.parametrize("num_workers", [1, 2])
def test_check_env_specs_make_env(reward, num_workers):
  env = make_env(4, num_workers, reward=reward, seed=0)
  check_env_specs(env)
  assert set(env.observation_spec["reward_terms"].keys()) == {
      "target": {"target"}, "sparse": {"target", "gate"},
      "sync": {"target", "gate", "sync"},
      "sync_progress": {"target", "gate", "sync", "progress"},
      "sync_passage": {"target", "gate", "sync", "progress", "passage"},
      "sync_velocity": {"target", "gate", "sync", "progress", "passage",
                        "velocity_match"},
      "sync_through": {"gate", "sync", "progress", "passage",
                       "target_after_passage"},
      "sync_through_hover": {"gate", "progress", "passage", "sync_until_passage",
                             "target_after_passage"},
      "sync_through_held": {"gate", "progress", "passage", "sync_held_after_passage",
                            "target_after_passage"}}[reward]
  env.close()


@pytest.mark.parametrize("reward", ["sync_through", "sync_through_hover",
                                    "sync_through_held"])
@pytest.mark.parametrize("start_y, through", [(0.0, True), (1.5, False)])
def test_target_term_is_paid_only_after_passing_through_the_ring(start_y, through, reward):
  """Flown straight at the target past a still ring: through its centre
  (start on its axis) or beside it (start 1.5 m to the side, crossing the
  plane 0.6 m off the centre). "sync_through" pays r_target from the
  passage (or the bonus sphere) on, and never without one;
  "sync_through_hover" pays the sync terms until then, and not after,
  "sync_through_held" their maximum after ("sync_through": throughout)."""
  ranges = StartRanges(gate_angle=(0.0, 0.0), drone_x=(-1.0, -1.0),
                       drone_y=(start_y, start_y), drone_z=(0.0, 0.0))
  env = make_env(2, reward=reward, ranges=ranges, seed=0, training=False)
  policy = FlyToPoint(TARGET_POSITION)
  target, sync = TargetReward(), SyncReward()
  sync_key = {"sync_through": "sync", "sync_through_hover": "sync_until_passage",
              "sync_through_held": "sync_held_after_passage"}[reward]
  td = env.reset()
  paid, passed, full, paid_sync, full_sync = [], [], [], [], []
  for _ in range(300):
    td, td_next = env.step_and_maybe_reset(policy(td))
    step = td["next"]
    paid.append(step["reward_terms", "target_after_passage"][0].item())
    paid_sync.append(step["reward_terms", sync_key][0].item())
    passed.append(step["gate_passage", "paid"][0].item()
                  or step[GATE_BONUS_PAID_KEY][0].item())
    assert not step["done"].any()
    full.append(target.term(td, step)[0].item())
    full_sync.append(sync.term(td, step)[0].item())
    td = td_next
  paid, passed, full, paid_sync, full_sync = map(
      np.array, (paid, passed, full, paid_sync, full_sync))
  assert passed.any() == through
  np.testing.assert_allclose(paid[~passed], 0.0)
  np.testing.assert_allclose(paid[passed], full[passed], rtol=1e-5)
  assert full.min() > 0  # the faithful term would have paid every step
  np.testing.assert_allclose(paid_sync[~passed], full_sync[~passed], rtol=1e-5)
  if reward == "sync_through":
    np.testing.assert_allclose(paid_sync[passed], full_sync[passed], rtol=1e-5)
  elif reward == "sync_through_hover":
    np.testing.assert_allclose(paid_sync[passed], 0.0)
  else:
    np.testing.assert_allclose(paid_sync[passed], SYNC_MAX)
  assert full_sync.min() > 0.5  # the faithful terms would have paid every step
  if through:
    assert paid[-1] > 2.5  # hovering at the target, level
  env.close()


def test_ungated_target_term_pays_before_the_passage():
  """`TargetAfterPassage(gated=False)` (a ghost gate's curriculum level) is
  r_target at every step, beside the ring as well."""
  ranges = StartRanges(gate_angle=(0.0, 0.0), drone_x=(-1.0, -1.0),
                       drone_y=(1.5, 1.5), drone_z=(0.0, 0.0))
  env = make_env(2, reward="sync_through", ranges=ranges, seed=0, training=False)
  after_passage, = find_transforms(env, TargetAfterPassage)
  after_passage.gated = False
  policy, target = FlyToPoint(TARGET_POSITION), TargetReward()
  td = env.reset()
  for _ in range(60):
    td, td_next = env.step_and_maybe_reset(policy(td))
    step = td["next"]
    assert not step["gate_passage", "paid"].any()
    torch.testing.assert_close(step["reward_terms", "target_after_passage"],
                               target.term(td, step).to(torch.float32))
    td = td_next
  env.close()


def test_unknown_reward():
  with pytest.raises(ValueError, match="reward='dense'.*'target', 'sparse', 'sync'"):
    make_reward("dense")
  with pytest.raises(ValueError, match="reward='dense'"):
    make_env(4, reward="dense")


def test_passage_opening_is_an_option():
  passage, = [term for term in make_reward("sync_passage", passage_opening=0.1)
              if isinstance(term, GatePassage)]
  assert passage.opening == 0.1
  # 0.05 m off the centre: half the scale with a 0.1 m opening, nothing beyond it
  before = state([1.99, 0.05, 3.0]).set(("gate_passage", "paid"),
                                        torch.zeros(1, 1, dtype=torch.bool))
  assert passage.term(before, state([2.01, 0.05, 3.0])).item() == pytest.approx(50.0)
  wide = state([1.99, 0.12, 3.0]).set(("gate_passage", "paid"),
                                      torch.zeros(1, 1, dtype=torch.bool))
  assert passage.term(wide, state([2.01, 0.12, 3.0])).item() == 0.0
  with pytest.raises(ValueError, match=r"passage_opening=0.3; allowed values: \(0, 0.205\] m"):
    make_reward("sync_passage", passage_opening=0.3)
  with pytest.raises(ValueError, match="passage_opening=0.0"):
    PPOConfig(passage_opening=0.0)
  PPOConfig(passage_opening=0.205)  # as typed


def centre_crossing(vx_before, vx_after):
  """(before, after) of a step crossing the gate plane through the ring
  centre in +x, the drone's world-x velocity [m/s] at either end."""
  velocity = lambda vx: torch.tensor([[vx, 0.0, 0.0]], dtype=torch.float64)
  before = state([1.99, 0.0, 3.0]).set(("gate_passage", "paid"),
                                       torch.zeros(1, 1, dtype=torch.bool))
  before.set(("drone", "linear_velocity"), velocity(vx_before))
  after = state([2.01, 0.0, 3.0]).set(("drone", "linear_velocity"), velocity(vx_after))
  return before, after


@pytest.mark.parametrize("speeds, share", [((1.0, 1.0), 0.25), ((1.5, 2.5), 0.5),
                                           ((4.0, 4.0), 1.0), ((7.0, 9.0), 1.0),
                                           ((-1.0, 0.5), 0.0)])
def test_passage_full_speed_pays_a_slow_crossing_in_proportion(speeds, share):
  """With passage_full_speed = 4 m/s a passage through the centre earns
  min(1, v_x / 4) of the scale, v_x averaged over the crossing step."""
  passage, = [term for term in make_reward("sync_through_held", passage_full_speed=4.0)
              if isinstance(term, GatePassage)]
  before, after = centre_crossing(*speeds)
  assert passage.term(before, after).item() == pytest.approx(100 * share)
  assert after["gate_passage", "paid"].item()  # paid (if little): once only
  # 0 (the default) pays any speed in full, and reads no velocity
  assert GatePassage().term(state([1.99, 0.0, 3.0]).set(
      ("gate_passage", "paid"), torch.zeros(1, 1, dtype=torch.bool)),
      state([2.01, 0.0, 3.0])).item() == pytest.approx(100.0)


@pytest.mark.parametrize("full_speed, speeds, share", [
    (0.0, (4.0, 4.0), 1.0), (0.0, (5.0, 5.0), 1.0), (0.0, (7.0, 8.0), 0.5),
    (0.0, (10.0, 12.0), 0.0), (4.0, (2.0, 2.0), 0.5), (4.0, (6.0, 6.0), 0.8)])
def test_passage_max_speed_pays_a_dash_less(full_speed, speeds, share):
  """With passage_max_speed = 5 m/s a passage through the centre earns
  clamp(2 - v_x / 5, 0, 1) of the scale (nothing from 10 m/s on), times
  min(1, v_x / full_speed) when that is set too."""
  passage, = [term for term in make_reward("sync_through_held", passage_full_speed=full_speed,
                                           passage_max_speed=5.0)
              if isinstance(term, GatePassage)]
  before, after = centre_crossing(*speeds)
  assert passage.term(before, after).item() == pytest.approx(100 * share)


def test_passage_max_speed_is_checked():
  with pytest.raises(ValueError, match=r"passage_max_speed=-1.0; allowed values: 0 \(no limit\)"):
    make_reward("sync_passage", passage_max_speed=-1)
  with pytest.raises(ValueError, match=r"passage_max_speed=3.0; .* >= passage_full_speed \(4.0\)"):
    make_reward("sync_passage", passage_full_speed=4, passage_max_speed=3)
  with pytest.raises(ValueError, match=r"max_speed=3.0; allowed values: 0 \(no limit\) or >= full_speed"):
    GatePassage(full_speed=4.0, max_speed=3.0)
  with pytest.raises(ValueError, match=r"max_speed=-5.0; allowed values: 0 \(no limit\) or > 0 m/s"):
    GatePassage(max_speed=-5.0)
  with pytest.raises(ValueError, match=r"passage_max_speed=-2.0; allowed values: 0 \(off\) or > 0"):
    PPOConfig(reward="sync_through_held", passage_max_speed=-2.0)
  with pytest.raises(ValueError, match=r"passage_max_speed=3.0; allowed values: 0 \(off\) or >= passage_full_speed"):
    PPOConfig(reward="sync_through_held", passage_full_speed=4.0, passage_max_speed=3.0)
  with pytest.raises(ValueError, match="passage_max_speed needs a reward with GatePassage"):
    PPOConfig(reward="sync", passage_max_speed=5.0)


def test_passage_full_speed_is_checked():
  with pytest.raises(ValueError, match=r"passage_full_speed=-1.0; allowed values: >= 0 m/s"):
    make_reward("sync_passage", passage_full_speed=-1)
  with pytest.raises(ValueError, match=r"passage_full_speed=-2.0; allowed values: 0 \(off\) or > 0"):
    PPOConfig(reward="sync_through_held", passage_full_speed=-2.0)
  with pytest.raises(ValueError, match="passage_full_speed needs a reward with GatePassage; "
                                       "allowed: .*'sync_through_held'.*got reward='sync'"):
    PPOConfig(reward="sync", passage_full_speed=4.0)
  assert PPOConfig(reward="sync_through_held", passage_full_speed=4.0).passage_full_speed == 4.0


def test_gate_bonus_size_is_an_option():
  bonuses = [term.bonus for term in make_reward("sync", gate_bonus=1000.0)
             if isinstance(term, GateBonus)]
  assert bonuses == [1000.0]
  before = state([2.0, 0.05, 3.0]).set(GATE_BONUS_PAID_KEY,
                                       torch.zeros(1, 1, dtype=torch.bool))
  assert GateBonus(1000.0).term(before, state([2.0, 0.0, 3.0])).item() == 1000.0
  with pytest.raises(ValueError, match="gate_bonus=-1.0; allowed values: >= 0"):
    make_env(4, reward="sync", gate_bonus=-1)


def test_gate_passage_pays_a_safe_crossing_once_graded_to_the_centre():
  passage = GatePassage()
  unpaid = lambda td: td.set(("gate_passage", "paid"), torch.zeros(1, 1, dtype=torch.bool))
  # crossing x = 2 m half-way between the steps, 0.05 m off the centre there
  # (the gate moves 0.02 m in y meanwhile: the crossing point is interpolated)
  before = unpaid(state([1.95, 0.06, 3.0], gate=(2, 0.0, 3)))
  after = state([2.05, 0.06, 3.0], gate=(2, 0.02, 3))
  expected = 100 * (1 - 0.05 / PASSAGE_OPENING)
  assert passage.term(before, after).item() == pytest.approx(expected)
  assert after["gate_passage", "paid"].item()
  back = state([1.95, 0.0, 3.0])
  again = state([2.05, 0.0, 3.0])
  assert passage.term(after, back).item() == 0.0  # -x: not a passage
  back.set(("gate_passage", "paid"), after["gate_passage", "paid"])
  assert passage.term(back, again).item() == 0.0  # once per episode
  # outside the opening (the sphere would touch the tube): nothing, not paid
  wide = unpaid(state([1.95, 0.21, 3.0]))
  wide_after = state([2.05, 0.21, 3.0])
  assert passage.term(wide, wide_after).item() == 0.0
  assert not wide_after["gate_passage", "paid"].item()
  # no crossing: nothing
  near = unpaid(state([1.90, 0.0, 3.0]))
  assert passage.term(near, state([1.99, 0.0, 3.0])).item() == 0.0
