"""The gate-angle curriculum: its levels, its promotion rule, and the env's new ranges."""

import numpy as np
import pytest

from agile_rl.envs import BatchedGateEnv
from agile_rl.envs.initial_state import DRONE_NOMINAL_POSITION, RANGES
from agile_rl.objectives.curriculum import GateAngleCurriculum, StartCurriculum


def test_promotes_when_the_window_succeeds_and_stops_at_the_preset():
  curriculum = GateAngleCurriculum("train", start=0.1, step=0.5, promote_at=0.8,
                                   window=3, min_episodes=100)
  assert curriculum.ranges.gate_angle == (-0.1, 0.1)
  assert curriculum.ranges.drone_x == RANGES["train"].drone_x  # drone ranges kept
  assert not curriculum.update(50, 50)  # 100 % but too few episodes yet
  assert curriculum.update(40, 50)  # 90 of 100
  assert curriculum.bound == pytest.approx(0.6)
  # the new level is measured afresh: the earlier successes do not count
  assert not curriculum.update(30, 50) and not curriculum.update(30, 50)
  assert not curriculum.update(30, 50)  # 60 %: stays
  state = curriculum.state_dict()
  promotions = sum(curriculum.update(50, 50) for _ in range(10))
  assert promotions == 2 and curriculum.done  # 0.6 -> 1.1 -> pi/2, capped
  assert curriculum.ranges.gate_angle == pytest.approx((-np.pi / 2, np.pi / 2))
  curriculum.load_state_dict(state)
  assert curriculum.bound == pytest.approx(0.6) and not curriculum.done


def test_bad_settings_are_named():
  with pytest.raises(ValueError, match="curriculum_start"):
    GateAngleCurriculum(start=2.0)
  with pytest.raises(ValueError, match="curriculum_promote_at"):
    GateAngleCurriculum(promote_at=1.5)
  with pytest.raises(ValueError, match=r"curriculum_judge_from=1.0; allowed values: \[0, 1\)"):
    StartCurriculum(judge_from=1.0)


def test_judge_from_keeps_the_levels_faster_swings():
  import torch
  curriculum = StartCurriculum("train", start=0.5, judge_from=0.5)
  bound = curriculum.gate_angle_bound  # half the preset's pi/2
  assert bound == pytest.approx(np.pi / 4)
  angles = torch.tensor([0.0, -0.3 * bound, 0.49 * bound, -0.5 * bound, 0.9 * bound, -bound])
  assert curriculum.judges(angles).tolist() == [False, False, False, True, True, True]
  curriculum.update(1, 1)  # whatever the level, judge_from is a fraction of its bound
  assert StartCurriculum("train", start=0.5).judges(angles).all()  # 0: every episode
  assert StartCurriculum("train", start=0.0, judge_from=0.5).judges(angles[:1]).all()


def test_env_draws_new_kept_angles_from_new_ranges():
  env = BatchedGateEnv(64, ranges="train", training=True, seed=0)
  env.reset()
  wide = np.abs(env.reset()["gate", "angle"].numpy())
  assert wide.max() > 0.5
  env.set_ranges(GateAngleCurriculum("train", start=0.1).ranges)
  first = env.reset()["gate", "angle"].numpy()
  assert np.abs(first).max() <= 0.1
  np.testing.assert_array_equal(env.reset()["gate", "angle"].numpy(), first)  # kept
  env.close()


def test_start_curriculum_widens_gate_and_drone_ranges_from_the_axis():
  curriculum = StartCurriculum("train", start=0.0, step=0.5, promote_at=0.6,
                               window=2, min_episodes=10)
  first = curriculum.ranges
  assert first.gate_angle == (0.0, 0.0)  # the gate hangs still
  assert first.drone_y == (0.0, 0.0) and first.drone_z == (0.0, 0.0)  # on its axis
  assert first.drone_x == RANGES["train"].drone_x  # every distance from the start
  assert not curriculum.update(5, 10)  # 50 %
  assert curriculum.update(7, 10)  # 12 of 20
  assert curriculum.ranges.drone_z == pytest.approx((-0.75, 0.25))
  assert curriculum.gate_angle_bound == pytest.approx(np.pi / 4)
  assert curriculum.update(10, 10) and curriculum.done
  assert curriculum.ranges == RANGES["train"]
  with pytest.raises(ValueError, match="curriculum_start"):
    StartCurriculum(start=-0.1)


def test_ghost_gate_only_at_the_first_level():
  curriculum = StartCurriculum("train", step=0.5, window=1, min_episodes=1,
                               ghost_gate=True)
  assert not curriculum.gate_collides
  assert curriculum.update(1, 1) and curriculum.gate_collides
  assert StartCurriculum("train").gate_collides  # off unless asked for


def test_env_starts_on_the_gate_axis_at_the_first_level():
  env = BatchedGateEnv(32, ranges="train", training=True, seed=0)
  env.set_ranges(StartCurriculum("train").ranges)
  start = env.reset()
  np.testing.assert_array_equal(start["gate", "angle"].numpy(), 0.0)
  position = start["drone", "position"].numpy()
  np.testing.assert_allclose(position[:, 1:], [[0.0, 3.0]] * 32, atol=1e-6)
  assert position[:, 0].min() < -1.0 and position[:, 0].max() > 0.0
  env.close()


def test_narrow_share_of_the_simulations_starts_from_the_narrow_ranges():
  """set_ranges(test, narrow_ranges=train, narrow_share=0.5): the first half
  of the simulations start inside the train ranges, each from the uniforms
  its own random state draws, so with share 0 the draws are those of before."""
  def starts(**narrow):
    env = BatchedGateEnv(64, ranges="train", training=True, seed=3)
    env.set_ranges("test", **narrow)
    position = env.reset()["drone", "position"].numpy().copy()
    env.close()
    return position
  wide, mixed = starts(), starts(narrow_ranges="train", narrow_share=0.5)
  test, train = RANGES["test"], RANGES["train"]
  # the uniforms behind the wide starts, mapped onto the train ranges
  unit = ((wide - DRONE_NOMINAL_POSITION - test.drone_low)
          / (test.drone_high - test.drone_low))
  expected = (DRONE_NOMINAL_POSITION + train.drone_low
              + unit * (train.drone_high - train.drone_low))
  np.testing.assert_allclose(mixed[:32], expected[:32], atol=1e-5)
  np.testing.assert_array_equal(mixed[32:], wide[32:])
  np.testing.assert_array_equal(starts(narrow_ranges="train", narrow_share=0.0), wide)
  env = BatchedGateEnv(4, ranges="train", training=True, seed=3)
  with pytest.raises(ValueError, match=r"narrow_share=1.5; allowed values: \[0, 1\]"):
    env.set_ranges("test", narrow_ranges="train", narrow_share=1.5)
  with pytest.raises(ValueError, match="needs narrow_ranges"):
    env.set_ranges("test", narrow_share=0.5)
  env.close()


def test_promotion_waits_for_the_new_levels_episodes():
  curriculum = StartCurriculum("train", step=0.1, window=1, min_episodes=1,
                               settle=3)
  assert curriculum.update(1, 1)  # 0 -> 0.1
  # three iterations of episodes begun at level 0: not counted
  assert not any(curriculum.update(1, 1) for _ in range(3))
  assert curriculum.level == pytest.approx(0.1)
  assert curriculum.update(1, 1) and curriculum.level == pytest.approx(0.2)
  # a resume restarts the window: its first episodes (old clocks) do not judge
  curriculum.update(0, 5)  # settling after the promotion
  curriculum.restart_window()
  assert not any(curriculum.update(1, 1) for _ in range(3))
  assert curriculum.update(1, 1) and curriculum.level == pytest.approx(0.3)


def test_joined_batches_count_one_by_one_for_the_patience_and_the_settling():
  """An update of two joined batches (--full-ranges-batches 2) keeps a level
  and skips its first episodes for as many env steps as two updates of one."""
  one, joined = (StartCurriculum("train", step=0.1, promote_at=0.5, window=1,
                                 min_episodes=1, settle=4, patience=8)
                 for _ in range(2))
  below = [one.update(1, 10) for _ in range(8)]  # 10 %: only the patience promotes
  assert below == [False] * 7 + [True]
  assert [joined.update(1, 10, batches=2) for _ in range(4)] == [False] * 3 + [True]
  assert joined.level == one.level == pytest.approx(0.1)
  # settling: 4 batches, two joined updates, then the new level's episodes judge
  assert [joined.update(10, 10, batches=2) for _ in range(3)] == [False, False, True]
  state = joined.state_dict()
  assert state["batches_at_level"] == 0
  # a checkpoint from before session 23 named the count after iterations
  old = {k: v for k, v in state.items() if k != "batches_at_level"}
  joined.load_state_dict(dict(old, iterations_at_level=7))
  assert joined.update(0, 10) and joined.level == pytest.approx(0.3)  # 8th batch


def test_ghost_gate_needs_the_start_curriculum():
  from agile_rl.objectives.config import PPOConfig
  with pytest.raises(ValueError, match="curriculum_ghost_gate=True needs curriculum='start_state'"):
    PPOConfig(curriculum="gate_angle", curriculum_ghost_gate=True)
  with pytest.raises(ValueError, match="curriculum_ghost_widening=True needs"):
    PPOConfig(curriculum="none", curriculum_ghost_widening=True)
  with pytest.raises(ValueError, match="exclude each other"):
    PPOConfig(curriculum="start_state", curriculum_start=0.0,
              curriculum_ghost_gate=True, curriculum_ghost_widening=True)
  with pytest.raises(ValueError, match="curriculum_demote_at=0.8"):
    PPOConfig(curriculum="start_state", curriculum_demote_at=0.8)
  assert PPOConfig(curriculum="start_state", curriculum_start=0.0,
                   curriculum_ghost_gate=True).curriculum_ghost_gate


def test_ghost_widening_widens_without_collisions_then_solidifies():
  curriculum = StartCurriculum("train", step=0.5, window=1, min_episodes=1,
                               ghost_widening=True)
  levels = []
  while not curriculum.done:
    levels.append((curriculum.range_scale, curriculum.gate_solid_fraction))
    assert curriculum.update(1, 1)
  assert levels == [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 0.5)]
  assert curriculum.gate_collides and curriculum.ranges == RANGES["train"]
  with pytest.raises(ValueError, match="exclude each other"):
    StartCurriculum(ghost_gate=True, ghost_widening=True)


def test_widening_to_the_test_ranges_comes_after_the_full_train_ranges():
  curriculum = StartCurriculum("train", step=0.5, window=1, min_episodes=1,
                               widen_to="test")
  seen = []
  while True:
    seen.append((curriculum.level, curriculum.progress, curriculum.ranges))
    if curriculum.done:
      break
    assert curriculum.update(1, 1)
  assert [(level, progress) for level, progress, _ in seen] == [
      (0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (1.5, 1.0), (2.0, 1.0)]
  train, test = RANGES["train"], RANGES["test"]
  assert seen[2][2] == train  # the preset's own levels end at 1
  halfway = seen[3][2]
  assert halfway.drone_x == pytest.approx((-3.5, 1.25))  # x widens too
  assert halfway.drone_y == pytest.approx((-1.5, 1.5))
  assert halfway.drone_z == pytest.approx((-1.75, 1.25))
  assert halfway.gate_angle == pytest.approx(test.gate_angle)
  assert seen[4][2] == test and curriculum.gate_angle_bound == pytest.approx(np.pi / 2)
  assert not curriculum.update(1, 1)  # the wider preset is the last level
  with pytest.raises(ValueError, match="exclude each other"):
    StartCurriculum(ghost_widening=True, widen_to="test")
  with pytest.raises(ValueError, match="ranges='wide' is not a preset"):
    StartCurriculum(widen_to="wide")
  from agile_rl.objectives.config import PPOConfig
  with pytest.raises(ValueError, match=r"curriculum_widen_to='wide'; allowed values: 'none', 'train', 'test'"):
    PPOConfig(curriculum="start_state", curriculum_widen_to="wide")
  with pytest.raises(ValueError, match="curriculum_widen_to='test' needs curriculum='start_state'"):
    PPOConfig(curriculum="gate_angle", curriculum_widen_to="test")
  with pytest.raises(ValueError, match="exclude each other"):
    PPOConfig(curriculum="start_state", curriculum_widen_to="test",
              curriculum_ghost_widening=True)


def test_env_starts_beyond_the_train_ranges_while_widening():
  curriculum = StartCurriculum("train", step=0.5, window=1, min_episodes=1,
                               widen_to="test")
  for _ in range(3):  # 0 -> 0.5 -> 1 -> 1.5: halfway to the test ranges
    curriculum.update(1, 1)
  env = BatchedGateEnv(256, ranges="train", training=True, seed=0)
  env.set_ranges(curriculum.ranges)
  offset = env.reset()["drone", "position"].numpy() - [0.0, 0.0, 3.0]
  low, high = curriculum.ranges.drone_low, curriculum.ranges.drone_high
  assert (offset >= low - 1e-6).all() and (offset <= high + 1e-6).all()
  train = RANGES["train"]
  beyond = (offset < train.drone_low) | (offset > train.drone_high)
  assert beyond.any(axis=0).all()  # starts beyond the train box in x, y and z
  env.close()


def test_demotes_after_a_whole_failing_window_not_below_the_first_level():
  curriculum = StartCurriculum("train", start=0.1, step=0.1, promote_at=0.5,
                               window=2, min_episodes=10, demote_at=0.2)
  assert not curriculum.update(0, 100)  # a first level is never left downward
  assert not curriculum.update(0, 100) and curriculum.level == pytest.approx(0.1)
  assert curriculum.update(100, 100) and curriculum.level == pytest.approx(0.2)
  assert not curriculum.update(10, 100)  # 10 % but half a window
  assert not curriculum.update(30, 100)  # 20 % over the window: stays
  assert curriculum.update(0, 100)  # 15 % over the window: down
  assert curriculum.level == pytest.approx(0.1)
  with pytest.raises(ValueError, match="curriculum_demote_at"):
    StartCurriculum(promote_at=0.4, demote_at=0.4)


def test_progress_runs_from_the_first_level_to_the_last():
  curriculum = StartCurriculum("train", start=0.2, step=0.4, window=1, min_episodes=1)
  progress = [curriculum.progress]
  while not curriculum.done:
    assert curriculum.update(1, 1)
    progress.append(curriculum.progress)
  assert progress == pytest.approx([0.0, 0.5, 1.0])
  assert StartCurriculum("train", start=1.0).progress == 1.0  # no levels to go
  widening = StartCurriculum("train", step=0.5, ghost_widening=True)
  assert widening.final == 2.0 and widening.progress == 0.0


def test_narrowing_passage_needs_a_curriculum_and_a_passage_term():
  from agile_rl.objectives.config import PPOConfig
  with pytest.raises(ValueError, match="curriculum_passage_opening needs a curriculum"):
    PPOConfig(reward="sync_through", curriculum_passage_opening=0.1)
  with pytest.raises(ValueError, match="needs a reward with GatePassage; allowed: 'sync_passage'"):
    PPOConfig(reward="sync", curriculum="start_state", curriculum_passage_opening=0.1)
  with pytest.raises(ValueError, match=r"curriculum_passage_opening=0.3; allowed values: 0 \(off\)"):
    PPOConfig(reward="sync_through", curriculum="start_state",
              curriculum_passage_opening=0.3)
  assert PPOConfig(reward="sync_through", curriculum="start_state",
                   curriculum_passage_opening=0.1).curriculum_passage_opening == 0.1


def test_passage_narrows_on_through_the_widening():
  from agile_rl.objectives.config import PPOConfig
  config = PPOConfig(reward="sync_through", curriculum="start_state",
                     curriculum_widen_to="test", curriculum_passage_opening=0.1,
                     curriculum_widening_passage_opening=0.08)
  assert config.passage_opening_at(0.0) == pytest.approx(0.205)
  assert config.passage_opening_at(0.5) == pytest.approx(0.1525)
  assert config.passage_opening_at(1.0, 0.0) == pytest.approx(0.1)
  assert config.passage_opening_at(1.0, 0.5) == pytest.approx(0.09)
  assert config.passage_opening_at(1.0, 1.0) == pytest.approx(0.08)
  without = PPOConfig(reward="sync_through", curriculum="start_state",
                      curriculum_widen_to="test", curriculum_passage_opening=0.1)
  assert without.passage_opening_at(1.0, 1.0) == pytest.approx(0.1)
  with pytest.raises(ValueError, match=r"curriculum_widening_passage_opening=0.12; "
                     r"allowed values: 0 \(off\) or \(0, curriculum_passage_opening=0.1\]"):
    PPOConfig(reward="sync_through", curriculum="start_state", curriculum_widen_to="test",
              curriculum_passage_opening=0.1, curriculum_widening_passage_opening=0.12)
  with pytest.raises(ValueError, match="curriculum_passage_opening=0.0"):
    PPOConfig(reward="sync_through", curriculum="start_state", curriculum_widen_to="test",
              curriculum_widening_passage_opening=0.08)
  with pytest.raises(ValueError, match="needs a widening"):
    PPOConfig(reward="sync_through", curriculum="start_state",
              curriculum_passage_opening=0.1, curriculum_widening_passage_opening=0.08)


def test_late_passage_opening_holds_over_the_budgets_last_share():
  from agile_rl.objectives.config import PPOConfig
  config = PPOConfig(reward="sync_through", total_frames=1000, late_passage_opening=0.08)
  assert config.late_passage_opening_at(0) is None
  assert config.late_passage_opening_at(799) is None
  assert config.late_passage_opening_at(800) == pytest.approx(0.08)  # last 0.2
  assert config.late_passage_opening_at(1000) == pytest.approx(0.08)
  assert PPOConfig(reward="sync_through", total_frames=1000).late_passage_opening_at(1000) is None
  half = PPOConfig(reward="sync_through", total_frames=1000, late_passage_opening=0.08,
                   late_passage_opening_last=0.5)
  assert half.late_passage_opening_at(499) is None
  assert half.late_passage_opening_at(500) == pytest.approx(0.08)
  with pytest.raises(ValueError, match=r"late_passage_opening=-0.1; allowed values: 0 \(off\) or > 0 m"):
    PPOConfig(reward="sync_through", late_passage_opening=-0.1)
  with pytest.raises(ValueError, match=r"late_passage_opening_last=0; allowed values: \(0, 1\]"):
    PPOConfig(reward="sync_through", late_passage_opening=0.08, late_passage_opening_last=0)
  with pytest.raises(ValueError, match="late_passage_opening needs a reward with GatePassage"):
    PPOConfig(reward="sync", late_passage_opening=0.08)


def test_patience_promotes_a_level_that_plateaus_below_the_rate():
  curriculum = StartCurriculum("train", step=0.5, promote_at=0.5, window=2,
                               min_episodes=10, settle=1, patience=4)
  # 20 % success, settling included: the fourth iteration at a level promotes
  changes = [curriculum.update(20, 100) for _ in range(8)]
  assert changes == [False, False, False, True] * 2 and curriculum.done
  assert not curriculum.update(0, 100)  # the last level is kept
  resumed = StartCurriculum("train", step=0.5, promote_at=0.5, window=2,
                            min_episodes=10, patience=3)
  resumed.update(20, 100)
  state = resumed.state_dict()  # a checkpoint one iteration into level 0
  resumed.update(20, 100)
  resumed.load_state_dict(state)
  assert [resumed.update(20, 100) for _ in range(2)] == [False, True]
  with pytest.raises(ValueError, match=r"patience=-1; allowed values: integers >= 0"):
    StartCurriculum(patience=-1)
  from agile_rl.objectives.config import PPOConfig
  with pytest.raises(ValueError, match="curriculum_patience_frames"):
    PPOConfig(curriculum="start_state", curriculum_patience_frames=-5)


def test_ghost_target_needs_a_ghost_gate_and_the_gated_target():
  from agile_rl.objectives.config import PPOConfig
  with pytest.raises(ValueError, match="curriculum_ghost_target=True needs a ghost gate"):
    PPOConfig(reward="sync_through", curriculum="start_state",
              curriculum_ghost_target=True)
  with pytest.raises(ValueError, match="needs a reward with TargetAfterPassage; "
                                       "allowed: 'sync_through', 'sync_through_hover', 'sync_through_held' "
                                       "\\(got reward='sync'\\)"):
    PPOConfig(reward="sync", curriculum="start_state", curriculum_ghost_gate=True,
              curriculum_ghost_target=True)
  assert PPOConfig(reward="sync_through", curriculum="start_state",
                   curriculum_ghost_gate=True,
                   curriculum_ghost_target=True).curriculum_ghost_target


def test_window_rate_is_measured_once_settled_and_with_enough_episodes():
  curriculum = StartCurriculum("train", step=0.5, promote_at=0.9, window=2,
                               min_episodes=100, settle=1)
  assert curriculum.window_rate is None
  curriculum.update(50, 60)  # at the first level nothing settles yet
  assert curriculum.window_rate is None and not curriculum.window_full  # 60 < 100
  curriculum.update(30, 60)
  assert curriculum.window_rate == pytest.approx(80 / 120) and curriculum.window_full
  curriculum.restart_window()  # a resume or a rollback
  assert curriculum.window_rate is None
  curriculum.update(100, 100)  # skipped: settling
  assert curriculum.window_rate is None
  curriculum.update(10, 100)
  assert curriculum.window_rate == pytest.approx(0.1) and not curriculum.window_full


def test_rollback_keeps_the_levels_best_window_and_returns_it_after_a_collapse():
  import torch
  from agile_rl.objectives.rollback import LevelRollback
  rollback = LevelRollback(below=0.5, min_best=0.2)
  weights = torch.zeros(3)
  def state():  # live tensors, as state dicts hold them
    return {"actor": {"w": weights}, "lr": float(weights[0])}
  for rate in (None, 0.1, 0.4):
    weights += 1  # an update
    assert rollback.observe(0.3, rate, True, state) is None
  assert rollback.best_rate == 0.4  # kept after the third update: weights 3
  weights += 1
  assert rollback.observe(0.3, 0.25, True, state) is None  # 0.25 >= 0.5 x 0.4
  assert rollback.observe(0.3, 0.1, False, state) is None  # not a whole window
  kept = rollback.observe(0.3, 0.1, True, state)
  assert kept["lr"] == 3.0 and torch.equal(kept["actor"]["w"], torch.full((3,), 3.0))
  assert rollback.rollbacks == 1
  # a new level has its own best; one never at min_best does not roll back
  assert rollback.observe(0.4, 0.15, True, state) is None
  assert rollback.observe(0.4, 0.0, True, state) is None and rollback.rollbacks == 1
  resumed = LevelRollback(below=0.5, min_best=0.1)
  resumed.load_state_dict(rollback.state_dict())
  assert resumed.observe(0.4, 0.05, True, state)["lr"] == 4.0 and resumed.rollbacks == 2
  with pytest.raises(ValueError, match=r"below=1.0; allowed values: \(0, 1\)"):
    LevelRollback(below=1.0, min_best=0.2)
  with pytest.raises(ValueError, match=r"min_best=0; allowed values: \(0, 1\]"):
    LevelRollback(below=0.5, min_best=0)
  from agile_rl.objectives.config import PPOConfig
  with pytest.raises(ValueError, match=r"curriculum_rollback_below=0.5 needs a curriculum"):
    PPOConfig(curriculum_rollback_below=0.5)
  with pytest.raises(ValueError, match=r"curriculum_rollback_below=-0.1; allowed values: \[0, 1\)"):
    PPOConfig(curriculum="start_state", curriculum_rollback_below=-0.1)
  with pytest.raises(ValueError, match=r"curriculum_rollback_min_best=1.5; allowed values"):
    PPOConfig(curriculum="start_state", curriculum_rollback_min_best=1.5)


def test_rollback_to_the_promotion_keeps_the_levels_first_state():
  """keep="promotion": the state kept is the one at the level's first
  observed update (right after its promotion), whatever the windows after
  it; the trigger is the same as keep="best"'s."""
  import torch
  from agile_rl.objectives.rollback import LevelRollback
  rollback = LevelRollback(below=0.5, min_best=0.2, keep="promotion")
  weights = torch.zeros(3)
  def state():
    return {"actor": {"w": weights}, "lr": float(weights[0])}
  for rate in (None, 0.1, 0.4, 0.3):  # promoted at the first: weights 1
    weights += 1
    assert rollback.observe(0.3, rate, True, state) is None
  assert rollback.best_rate == 0.4
  weights += 1
  kept = rollback.observe(0.3, 0.1, True, state)  # 0.1 < 0.5 x 0.4
  assert kept["lr"] == 1.0 and torch.equal(kept["actor"]["w"], torch.ones(3))
  weights += 1  # the next level's first update (settling: no rate): weights 6
  assert rollback.observe(0.4, None, True, state) is None and rollback.best_rate == -1.0
  weights += 1
  assert rollback.observe(0.4, 0.3, True, state) is None
  weights += 1
  assert rollback.observe(0.4, 0.1, True, state)["lr"] == 6.0
  assert rollback.rollbacks == 2
  with pytest.raises(ValueError, match=r"keep='last'; allowed values: best, promotion"):
    LevelRollback(below=0.5, min_best=0.2, keep="last")
  from agile_rl.objectives.config import PPOConfig
  with pytest.raises(ValueError, match=r"curriculum_rollback_to='last'; allowed values: "
                                       r"best, promotion"):
    PPOConfig(curriculum="start_state", curriculum_rollback_to="last")


def test_restored_training_state_is_the_kept_one_and_stays_kept():
  """With real networks and Adam: after a rollback the parameters, the
  moments and the rate are the kept ones, and the updates after it do not
  change the kept state (the optimiser works on a copy)."""
  import torch
  from tensordict import TensorDict
  from agile_rl.objectives.networks import OBSERVATION_SIZE, make_actor_critic
  from agile_rl.objectives.rollback import (LevelRollback, restore_training_state,
                                            training_state)
  torch.manual_seed(0)
  actor, critic, _ = make_actor_critic((16,), (16,))
  parameters = list(actor.parameters()) + list(critic.parameters())
  optimizer = torch.optim.Adam(parameters, lr=1e-3)
  data = TensorDict({"observation": torch.randn(64, OBSERVATION_SIZE)}, [64])
  def step():
    optimizer.zero_grad()
    out = critic(actor(data.clone()))
    (out["state_value"].square().mean() + out["loc"].square().mean()).backward()
    optimizer.step()
  def first_moment(optimizer):  # Adam's exp_avg of its first trained parameter
    state = optimizer.state_dict()["state"]
    return state[min(state)]["exp_avg"]
  rollback = LevelRollback(below=0.5, min_best=0.2)
  step()
  rollback.observe(0.3, 0.6, True, lambda: training_state(actor, critic, optimizer, 2e-3))
  kept_actor = {k: v.clone() for k, v in actor.state_dict().items()}
  kept_moment = first_moment(optimizer).clone()
  for _ in range(3):
    step()
  def moved():
    return [name for name, value in actor.state_dict().items()
            if not torch.equal(value, kept_actor[name])]
  assert moved()  # the three updates changed the actor: the restore has work
  kept = rollback.observe(0.3, 0.1, True, lambda: training_state(actor, critic, optimizer, 5e-4))
  for _ in range(2):  # a rollback, further updates, then a second rollback
    lr = restore_training_state(kept, actor, critic, optimizer)
    assert lr == 2e-3
    for name, value in actor.state_dict().items():
      assert torch.equal(value, kept_actor[name]), name
    assert torch.equal(first_moment(optimizer), kept_moment)
    step()
    step()
  assert moved()  # the updates after a rollback do train


def test_min_stay_keeps_the_named_levels_for_their_batches_only():
  curriculum = StartCurriculum("train", start=0.0, step=0.5, promote_at=0.5,
                               window=2, min_episodes=10, min_stay=3,
                               min_stay_levels=(0.5, 0.5))
  # 90 % success: level 0 is not held and promotes at once; level 0.5 is
  # held for 3 batches, then promotes on the next full-rate window
  assert curriculum.update(90, 100) and curriculum.level == 0.5
  assert [curriculum.update(90, 100) for _ in range(3)] == [False, False, True]
  assert curriculum.level == 1.0
  below = StartCurriculum("train", start=0.0, step=0.5, promote_at=0.5,
                          window=2, min_episodes=10, min_stay=2,
                          min_stay_levels=(0.0, 1.0))
  # at 20 % the stay alone does not promote: it only delays success
  assert not any(below.update(20, 100) for _ in range(5)) and below.level == 0.0
  state = below.state_dict()  # the stay counts batches that a resume keeps
  resumed = StartCurriculum("train", start=0.0, step=0.5, promote_at=0.5,
                            window=2, min_episodes=10, min_stay=2,
                            min_stay_levels=(0.0, 1.0))
  resumed.load_state_dict(state)
  assert resumed.update(90, 100) and resumed.level == 0.5
  with pytest.raises(ValueError, match=r"min_stay=5; allowed values: at most patience=4"):
    StartCurriculum(min_stay=5, patience=4)
  with pytest.raises(ValueError, match=r"curriculum_min_stay_levels=\(1.1, 0.7\)"):
    StartCurriculum(min_stay=1, min_stay_levels=(1.1, 0.7))
  from agile_rl.objectives.config import PPOConfig
  with pytest.raises(ValueError, match=r"curriculum_min_stay_frames=9; allowed "
                     r"values: \[0, curriculum_patience_frames=8\]"):
    PPOConfig(curriculum="start_state", curriculum_patience_frames=8,
              curriculum_min_stay_frames=9)
  with pytest.raises(ValueError, match="curriculum_min_stay_frames=4 needs a curriculum"):
    PPOConfig(curriculum="none", curriculum_min_stay_frames=4)
