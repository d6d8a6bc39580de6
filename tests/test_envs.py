"""TorchRL behaviour of the envs: specs, partial resets, seeding, start ranges, faults."""

import dataclasses

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import EnvCreator, ParallelEnv
from torchrl.envs.utils import check_env_specs

from agile_rl.envs import (RANGES, BatchedGateEnv, ComposerGateEnv, StartRanges,
                           make_base_env, make_composer_env)
from agile_rl.envs.factory import load_start_state_dicts, start_state_dicts
from agile_rl.envs.crazyflie import HOVER_ROTOR_THRUST, MAX_ROTOR_THRUST
from agile_rl.envs.initial_state import DRONE_NOMINAL_POSITION
from agile_rl.envs.termination import CRASH_CAUSES, crash_cause

from conftest import STATE_KEYS, action_td, fly

HOVER = np.full(4, HOVER_ROTOR_THRUST)


def test_check_env_specs_composer():
  env = ComposerGateEnv(seed=0)
  check_env_specs(env)
  env.close()


def test_check_env_specs_batched():
  env = BatchedGateEnv(16, seed=0)
  check_env_specs(env)
  env.close()


def test_check_env_specs_parallel_two_workers():
  env = make_base_env(8, num_workers=2, seed=0)
  assert isinstance(env, ParallelEnv)
  assert tuple(env.batch_size) == (2, 4)
  check_env_specs(env)
  # distinct seeds per worker: the workers start their drones elsewhere
  td = env.reset()
  positions = td["drone", "position"]
  assert not torch.equal(positions[0], positions[1])
  # and per simulation inside a worker
  assert len({tuple(p.tolist()) for p in positions.reshape(-1, 3)}) == 8
  env.close()


def test_check_env_specs_parallel_composer_envs():
  env = ParallelEnv(2, EnvCreator(ComposerGateEnv))
  env.set_seed(0)
  check_env_specs(env)
  td = env.reset()
  assert not torch.equal(td["drone", "position"][0], td["drone", "position"][1])
  env.close()


def test_one_worker_is_the_batched_env_itself():
  env = make_base_env(8, seed=0)
  assert isinstance(env, BatchedGateEnv) and tuple(env.batch_size) == (8,)
  env.close()


def test_action_is_clipped_to_the_rotor_limits():
  env = BatchedGateEnv(2, seed=0, dtype=torch.float64)
  env.reset()
  env.step(action_td(env, [[-1.0, 0.5, 0.1, 0.2], [0.0, 0.0, 0.0, 0.0]]))
  np.testing.assert_allclose(env.batch.bind("ctrl"),
                             [[0.0, MAX_ROTOR_THRUST, 0.1, MAX_ROTOR_THRUST],
                              [0.0, 0.0, 0.0, 0.0]])


def test_partial_reset_leaves_other_simulations_untouched():
  env = BatchedGateEnv(4, seed=3, dtype=torch.float64)
  reference = BatchedGateEnv(4, seed=3, dtype=torch.float64)
  env.reset(), reference.reset()
  fly(env, [HOVER * 1.01] * 30), fly(reference, [HOVER * 1.01] * 30)
  before = env.batch.bind("qpos").copy()
  reset = torch.tensor([[False], [True], [False], [False]])
  td = env.reset(_reset_td(env, reset))
  after = env.batch.bind("qpos")
  untouched = [0, 2, 3]
  np.testing.assert_array_equal(after[untouched], before[untouched])
  assert not np.array_equal(after[1], before[1])
  np.testing.assert_array_equal(env.step_count, [30, 0, 30, 30])
  # the reset simulation starts at rest, level, inside the training ranges
  assert td["drone", "linear_velocity"][1].abs().max() == 0
  torch.testing.assert_close(td["drone", "quaternion"][1],
                             torch.tensor([1.0, 0, 0, 0], dtype=torch.float64))
  # and the untouched ones go on exactly as in a batch that was never reset
  out, out_ref = fly(env, [HOVER] * 20), fly(reference, [HOVER] * 20)
  for key in STATE_KEYS:
    torch.testing.assert_close(out[-1][key][untouched],
                               out_ref[-1][key][untouched], rtol=0, atol=0)


def _reset_td(env, reset):
  return TensorDict({"_reset": reset}, batch_size=env.batch_size)


@pytest.mark.parametrize("name", ["train", "test"])
def test_start_states_cover_the_preset_ranges(name):
  ranges = RANGES[name]
  env = BatchedGateEnv(2000, seed=1, ranges=name, training=False,
                       dtype=torch.float64)
  td = env.reset()
  offset = td["drone", "position"].numpy() - DRONE_NOMINAL_POSITION
  angle = td["gate", "angle"].numpy()[:, 0]
  for column, (low, high) in enumerate(
      [ranges.drone_x, ranges.drone_y, ranges.drone_z]):
    assert offset[:, column].min() >= low and offset[:, column].max() <= high
    # uniform: the sample spans (nearly) the whole range
    assert offset[:, column].min() < low + 0.02 * (high - low)
    assert offset[:, column].max() > high - 0.02 * (high - low)
  assert angle.min() >= -np.pi / 2 and angle.max() <= np.pi / 2
  assert angle.min() < -1.5 and angle.max() > 1.5
  assert abs(angle.mean()) < 0.1
  # gate released from rest
  assert td["gate", "linear_velocity"].abs().max() == 0


def test_close_start_share_draws_that_share_from_the_metre_nearest_the_gate():
  # 30 % from the last metre of x in [-3, 1], the rest uniform over it: the
  # last metre holds 0.3 + 0.7 / 4 = 47.5 % of the starts, each other metre 17.5 %
  close = dataclasses.replace(RANGES["train"], close_start_share=0.3)
  env = BatchedGateEnv(4000, seed=2, ranges=close, training=False,
                       dtype=torch.float64)
  x = env.reset()["drone", "position"].numpy()[:, 0] - DRONE_NOMINAL_POSITION[0]
  assert x.min() >= -3.0 and x.max() <= 1.0
  counts, _ = np.histogram(x, bins=4, range=(-3.0, 1.0))
  assert counts / len(x) == pytest.approx([0.175, 0.175, 0.175, 0.475], abs=0.025)
  env.close()
  # a share of 0 is the preset: the same seed draws the same starts
  starts = []
  for ranges in ("train", dataclasses.replace(RANGES["train"], close_start_share=0.0)):
    env = BatchedGateEnv(256, seed=2, ranges=ranges, training=False)
    starts.append(env.reset()["drone", "position"])
    env.close()
  assert torch.equal(*starts)
  with pytest.raises(ValueError, match=r"close_start_share=1.0; allowed values: \[0, 1\)"):
    dataclasses.replace(RANGES["train"], close_start_share=1.0)
  with pytest.raises(ValueError, match="close_start_depth=0.0; allowed values: > 0"):
    dataclasses.replace(RANGES["train"], close_start_depth=0.0)


def test_two_stage_scheme_keeps_gate_angles_in_training_only():
  training = BatchedGateEnv(64, seed=5, training=True)
  evaluation = BatchedGateEnv(64, seed=5, training=False)
  first_t, first_e = training.reset(), evaluation.reset()
  second_t, second_e = training.reset(), evaluation.reset()
  torch.testing.assert_close(first_t["gate", "angle"],
                             second_t["gate", "angle"])
  assert not torch.equal(first_t["drone", "position"],
                         second_t["drone", "position"])
  assert (first_e["gate", "angle"] != second_e["gate", "angle"]).all()
  assert not torch.equal(first_e["drone", "position"],
                         second_e["drone", "position"])
  # a new seed starts a new run: new gate angles
  training.set_seed(6)
  assert (training.reset()["gate", "angle"] != first_t["gate", "angle"]).all()
  # and the same seed reproduces the run
  training.set_seed(5)
  torch.testing.assert_close(training.reset()["gate", "angle"],
                             first_t["gate", "angle"])


def _partial_reset(env, ids):
  reset = torch.zeros(env.batch_size + (1,), dtype=torch.bool)
  reset.view(-1, 1)[ids] = True
  return env.reset(TensorDict({"_reset": reset}, env.batch_size))


@pytest.mark.parametrize("num_workers", [1, 2])
def test_saved_start_state_samplers_continue_the_run(num_workers):
  """A checkpoint's start-state samplers: an env made afresh with the same
  seed and loaded with them draws what the saved env draws next (drone starts
  and kept gate angles), not what a fresh env draws."""
  def make():
    return make_base_env(16, num_workers, seed=3, training=True)
  run, fresh, resumed = make(), make(), make()
  for env in (run, fresh, resumed):
    env.reset()
  for ids in ([0, 5, 9], [5, 12, 15]):  # episodes end at different times
    _partial_reset(run, ids)
  saved = start_state_dicts(run)
  assert len(saved) == num_workers
  load_start_state_dicts(resumed, saved)
  expected, drawn, afresh = run.reset(), resumed.reset(), fresh.reset()
  torch.testing.assert_close(drawn["drone", "position"], expected["drone", "position"])
  torch.testing.assert_close(drawn["gate", "angle"], expected["gate", "angle"])
  assert not torch.equal(afresh["drone", "position"], expected["drone", "position"])
  # another seed's samplers are refused, and the env is left as it was
  other = make_base_env(16, num_workers, seed=4, training=True)
  with pytest.raises(ValueError, match="simulation seeds are not this env's: "
                     "saved with another seed or num_envs"):
    load_start_state_dicts(other, saved)
  # and another number of processes is named as such
  processes = make_base_env(16, 3 - num_workers, seed=3, training=True)
  with pytest.raises(ValueError, match=f"from {num_workers} processes, this "
                     f"env has {3 - num_workers}: saved with another num_workers"):
    load_start_state_dicts(processes, saved)
  for env in (run, fresh, resumed, other, processes):
    env.close()


def test_resumed_clocks_end_episodes_when_the_interrupted_run_would():
  """The saved clocks: after the resumed env's full reset every simulation
  starts afresh but keeps its control-step count, so the episodes that
  began together in the interrupted run are truncated together at 700 steps
  of their clock, and those that began later, later."""
  run, resumed = (BatchedGateEnv(8, seed=3, training=True) for _ in range(2))
  run.reset()
  hover = TensorDict({"action": torch.full((8, 4), HOVER_ROTOR_THRUST,
                                           dtype=torch.float64)}, [8])
  for step in range(40):
    if step == 15:
      _partial_reset(run, [2, 6])
    run.step(hover.clone())
  assert run.step_count.tolist() == [40, 40, 25, 40, 40, 40, 25, 40]
  resumed.load_start_state_dict(run.start_state_dict())
  resumed.reset()
  assert resumed.step_count.tolist() == run.step_count.tolist()
  truncated_at = {}
  for step in range(1, 676):
    out = resumed.step(hover.clone())["next"]
    for i in np.flatnonzero(out["truncated"].reshape(-1).numpy()):
      truncated_at.setdefault(int(i), step)
    assert not out["terminated"].any()  # a level drone at hover thrust stays up
  assert truncated_at == {i: 660 if i not in (2, 6) else 675 for i in range(8)}
  # a fresh env's full reset starts every clock at zero
  fresh = BatchedGateEnv(8, seed=3, training=True)
  fresh.reset()
  assert fresh.step_count.tolist() == [0] * 8
  for env in (run, resumed, fresh):
    env.close()


def test_resumed_clocks_reach_parallel_workers():
  """The same through `make_base_env`'s ParallelEnv: each worker takes its
  own saved clocks at the resumed env's first reset."""
  run, resumed = (make_base_env(8, 2, seed=3, training=True) for _ in range(2))
  td = run.reset()
  for _ in range(7):
    td["action"] = torch.full((2, 4, 4), HOVER_ROTOR_THRUST, dtype=torch.float64)
    td = run.step(td)["next"]
  load_start_state_dicts(resumed, start_state_dicts(run))
  resumed.reset()
  assert [list(c) for c in resumed.step_count()] == [[7] * 4, [7] * 4]
  for env in (run, resumed):
    env.close()


def test_staggered_clocks_spread_a_resumed_runs_episode_ends():
  """A resume with another seed cannot take the saved clocks: stagger_clocks
  starts each simulation's clock at its own random step from the next full
  reset on, so the first episodes are truncated at spread-out times instead
  of all at 700 steps; through the ParallelEnv each worker draws its own."""
  env = BatchedGateEnv(8, seed=3, training=True)
  env.stagger_clocks()
  env.reset()
  clocks = env.step_count.tolist()
  assert all(0 <= c < 700 for c in clocks) and len(set(clocks)) > 4
  hover = TensorDict({"action": torch.full((8, 4), HOVER_ROTOR_THRUST,
                                           dtype=torch.float64)}, [8])
  truncated_at = {}
  for step in range(1, 701):
    out = env.step(hover.clone())["next"]
    for i in np.flatnonzero(out["truncated"].reshape(-1).numpy()):
      truncated_at.setdefault(int(i), step)
  assert truncated_at == {i: 700 - c for i, c in enumerate(clocks)}
  env.close()
  parallel = make_base_env(8, 2, seed=3, training=True)
  parallel.stagger_clocks()
  parallel.reset()
  workers = [list(c) for c in parallel.step_count()]
  assert all(0 <= c < 700 for w in workers for c in w) and workers[0] != workers[1]
  parallel.close()


def test_composer_two_stage_scheme():
  env = make_composer_env(seed=2, training=True)
  angles = [env.reset().observation["gate/angle"][0] for _ in range(3)]
  assert angles[0] == angles[1] == angles[2]
  env = make_composer_env(seed=2, training=False)
  angles = [env.reset().observation["gate/angle"][0] for _ in range(3)]
  assert len(set(angles)) == 3


def test_truncation_at_700_steps():
  env = BatchedGateEnv(2, seed=0)
  env.reset()
  env.set_start_states([0, 1], np.array([[-2.0, 0.0, 3.0], [-2.0, 1.0, 2.0]]),
                       [0.0, 0.0])
  out = fly(env, [HOVER] * 700, stop_when_done=False)
  assert not any(td["done"].any() for td in out[:-1])
  assert out[-1]["truncated"].all() and not out[-1]["terminated"].any()
  assert out[-1]["done"].all()


def test_staggered_start_spreads_the_truncations():
  # a still gate, drones well before it: hovering in place, no one crashes
  far = StartRanges(gate_angle=(0.0, 0.0), drone_x=(-3.0, -2.0), drone_y=(-0.5, 0.5),
                    drone_z=(0.0, 0.0))
  env = BatchedGateEnv(8, ranges=far, seed=0, staggered_start=True)
  td = env.reset()
  def hover_and_reset(steps):
    nonlocal td
    truncated = []
    for _ in range(steps):
      td.set("action", torch.tensor(HOVER, dtype=torch.float32).expand(8, 4).clone())
      out, td = env.step_and_maybe_reset(td)
      assert not out["next", "terminated"].any()
      truncated.append(out["next", "truncated"].reshape(-1).numpy())
    return np.stack(truncated)
  # all began together: all truncate together at 700 ...
  first = hover_and_reset(700)
  assert not first[:-1].any() and first[-1].all()
  # ... and start the next episode at random clocks, ending spread out
  clock = env.step_count
  assert ((0 <= clock) & (clock < 700)).all() and len(set(clock.tolist())) > 4
  second = hover_and_reset(700)
  np.testing.assert_array_equal(second.argmax(0) + 1, 700 - clock)
  # only the first truncation staggers: the third episodes start at 0 and
  # have run the clock[i] steps left of the window
  np.testing.assert_array_equal(env.step_count, clock)
  # off by default: every episode runs its full 700 steps
  plain = BatchedGateEnv(8, ranges=far, seed=0)
  plain.reset()
  assert (plain.step_count == 0).all()


@pytest.mark.parametrize("start, thrust, why", [
    ([0.0, 0.0, 0.5], np.zeros(4), "altitude below 0.2 m"),
    ([-2.0, 0.0, 3.0], [0.0, 0.0, 0.02, 0.02], "flipped"),
])
def test_crash_terminates_and_names_its_cause(start, thrust, why):
  env = BatchedGateEnv(1, seed=0, dtype=torch.float64)
  env.reset()
  env.set_start_states([0], np.array([start]), [0.0])
  out = fly(env, [np.asarray(thrust)] * 200)
  assert out[-1]["terminated"].all() and not out[-1]["truncated"].any(), why
  assert len(out) < 200
  position = out[-1]["drone", "position"][0]
  if why.startswith("altitude"):
    assert position[2] < 0.2 and len(out) > 1
  else:
    w, x, y, _ = out[-1]["drone", "quaternion"][0].tolist()
    assert 1 - 2 * (x * x + y * y) < 0  # body z below the horizon
    previous = out[-2]["drone", "quaternion"][0].tolist()
    assert 1 - 2 * (previous[1] ** 2 + previous[2] ** 2) >= 0
  cause = crash_cause(*(out[-1][key].numpy() for key in (
      ("drone", "position"), ("drone", "quaternion"), ("gate", "position"))))
  assert CRASH_CAUSES[int(cause[0])] == ("ground" if why.startswith("altitude")
                                         else "flipped")


def test_gate_collisions_can_be_turned_off_and_on():
  """Hovering on the ring's tube (its top, (2, 0, 3.3)): a contact, a crash
  at the first step; with the gate's collisions off, 30 steps of hover."""
  env = BatchedGateEnv(2, seed=0, dtype=torch.float64)
  env.reset()
  on_the_ring = np.array([[2.0, 0.0, 3.3], [2.0, 0.0, 3.3]])
  env.set_start_states([0, 1], on_the_ring, [0.0, 0.0])
  out = fly(env, [HOVER] * 30)
  assert len(out) == 1 and out[0]["terminated"].all()
  env.set_gate_collisions(False)
  assert not env.gate_collides
  env.set_start_states([0, 1], on_the_ring, [0.0, 0.0])
  out = fly(env, [HOVER] * 30)
  assert len(out) == 30 and not out[-1]["done"].any()
  env.set_gate_collisions(True)
  env.set_start_states([0, 1], on_the_ring, [0.0, 0.0])
  assert fly(env, [HOVER] * 30)[0]["terminated"].all()
  env.close()


def test_gate_solid_in_a_share_of_the_simulations():
  """A solid fraction of 0.5 over 4 simulations on the ring's tube: the first
  two crash at the first step, the other two hover on; bad fractions are named."""
  env = BatchedGateEnv(4, seed=0, dtype=torch.float64)
  env.reset()
  env.set_gate_solid_fraction(0.5)
  np.testing.assert_array_equal(env.gate_solid, [True, True, False, False])
  assert not env.gate_collides and env.gate_solid_fraction == 0.5
  env.set_start_states(np.arange(4), np.array([[2.0, 0.0, 3.3]] * 4), [0.0] * 4)
  first = fly(env, [HOVER])[0]
  np.testing.assert_array_equal(first["terminated"].reshape(-1).numpy(),
                                [True, True, False, False])
  with pytest.raises(ValueError, match=r"fraction=1.5; allowed values: \[0, 1\]"):
    env.set_gate_solid_fraction(1.5)
  env.close()


@pytest.mark.parametrize("field, value", [("qvel", np.nan), ("qpos", np.inf),
                                          ("qpos", 1e12)])
def test_diverging_simulation_is_reset_and_reported_as_a_crash(field, value):
  env = BatchedGateEnv(4, seed=0, dtype=torch.float64)
  reference = BatchedGateEnv(4, seed=0, dtype=torch.float64)
  env.reset(), reference.reset()
  fly(env, [HOVER] * 10), fly(reference, [HOVER] * 10)
  env.batch.bind(field)[2, 0] = value  # inject a diverged state
  td = env.step(action_td(env, HOVER))["next"]
  td_ref = reference.step(action_td(reference, HOVER))["next"]
  np.testing.assert_array_equal(td["terminated"][:, 0].numpy(),
                                [False, False, True, False])
  assert not td["truncated"].any()
  for key in STATE_KEYS:
    assert torch.isfinite(td[key]).all()
    torch.testing.assert_close(td[key][[0, 1, 3]], td_ref[key][[0, 1, 3]],
                               rtol=0, atol=0)
  # the batch goes on: reset the crashed one, keep flying all four
  env.reset(_reset_td(env, td["done"]))
  out = fly(env, [HOVER] * 5)
  assert len(out) == 5 and not out[-1]["done"].any()
  assert np.isfinite(env.batch.bind("qpos")).all()


# --- bad input ---------------------------------------------------------------

@pytest.mark.parametrize("num_envs", [0, -4, 2.5, "8", True])
def test_bad_num_envs(num_envs):
  with pytest.raises(ValueError, match="num_envs.*allowed values"):
    make_base_env(num_envs)
  with pytest.raises(ValueError, match="num_envs.*allowed values"):
    BatchedGateEnv(num_envs)


def test_num_envs_not_divisible_by_workers():
  with pytest.raises(ValueError, match="num_envs=10.*num_workers=4.*multiples of 4"):
    make_base_env(10, num_workers=4)
  with pytest.raises(ValueError, match="num_workers.*allowed values"):
    make_base_env(8, num_workers=0)


def test_unknown_preset():
  for make in (lambda: make_base_env(8, ranges="wide"),
               lambda: make_base_env(8, num_workers=2, ranges="wide"),
               lambda: make_composer_env(ranges="wide"),
               lambda: BatchedGateEnv(4, ranges="wide")):
    with pytest.raises(ValueError, match="ranges='wide'.*'train', 'test'"):
      make()


@pytest.mark.parametrize("action, match", [
    (np.full((2, 5), HOVER_ROTOR_THRUST), r"action has shape \(2, 5\).*\(2, 4\)"),
    (np.full((2, 3), HOVER_ROTOR_THRUST), r"action has shape \(2, 3\).*\(2, 4\)"),
    (np.array([[np.nan, 0, 0, 0], [0, 0, 0, 0]]), "non-finite"),
    (np.array([[np.inf, 0, 0, 0], [0, 0, 0, 0]]), "non-finite"),
])
def test_bad_action_is_refused_before_stepping(action, match):
  env = BatchedGateEnv(2, seed=0, dtype=torch.float64)
  env.reset()
  before = env.batch.bind("qpos").copy(), env.step_count
  with pytest.raises(ValueError, match=match):
    env.step(TensorDict({"action": torch.as_tensor(action)}, batch_size=[2]))
  np.testing.assert_array_equal(env.batch.bind("qpos"), before[0])
  np.testing.assert_array_equal(env.step_count, before[1])


def test_bad_action_composer():
  env = ComposerGateEnv(seed=0, dtype=torch.float64)
  env.reset()
  qpos = env.physics.data.qpos.copy()
  with pytest.raises(ValueError, match="non-finite"):
    env.step(TensorDict({"action": torch.tensor([np.nan, 0, 0, 0])}, []))
  np.testing.assert_array_equal(env.physics.data.qpos, qpos)


def test_bad_nthread_and_integrator():
  with pytest.raises(ValueError, match="nthread.*allowed values"):
    BatchedGateEnv(4, nthread=0)
  with pytest.raises(ValueError, match="integrator='leapfrog'.*'euler'"):
    BatchedGateEnv(4, integrator="leapfrog")
