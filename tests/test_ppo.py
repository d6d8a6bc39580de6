"""PPO recipes on their real code path: smoke runs, resume, checkpoints, learning."""

import glob
import json
import math
import os
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from agile_rl import load_policy
from agile_rl.envs import make_env
from agile_rl.objectives.averaging import WeightAverage
from agile_rl.objectives.checkpoint import (load_checkpoint, save_checkpoint,
                                             set_aside_scalars_after)
from agile_rl.objectives.config import PPOConfig
from agile_rl.objectives.policy import average_policies, export_policy, read_policy

ROOT = os.path.join(os.path.dirname(__file__), os.pardir)
RECIPES = os.path.join(ROOT, "recipes")
TINY = ["--num-envs", "32", "--horizon", "16", "--minibatch-size", "256",
        "--eval-every", "2", "--eval-episodes", "8", "--checkpoint-every", "2"]


def run_recipe(name, run_dir, *args):
  env = dict(os.environ, MUJOCO_GL="disable", WANDB_MODE="offline",
             WANDB_SILENT="true")
  return subprocess.run(
      [sys.executable, os.path.join(RECIPES, f"{name}.py"), *TINY,
       "--run-dir", str(run_dir), *args],
      env=env, capture_output=True, text=True, timeout=600)


def logged_scalars(run_dir, name, scalar, group="train"):
  """A run's logged <group>/<scalar> ("train" or "eval") as (frames, value) rows."""
  path = os.path.join(run_dir, name, "scalars", group, f"{scalar}.csv")
  with open(path) as file:
    return [(int(line.split(",")[0]), float(line.split(",")[1]))
            for line in file if line.strip()]


def frames_logged(run_dir, name):
  return [frames for frames, _ in logged_scalars(run_dir, name, "kl")]


@pytest.fixture(scope="module")
def sync_run(tmp_path_factory):
  run_dir = tmp_path_factory.mktemp("runs")
  result = run_recipe("ppo_sync", run_dir, "--total-frames", "2048")
  assert result.returncode == 0, result.stderr[-3000:]
  return run_dir


@pytest.mark.parametrize("recipe", ["ppo_target", "ppo_sparse", "ppo_sync"])
def test_recipe_smoke_and_resume(recipe, tmp_path, sync_run):
  reward = recipe.split("_")[1]
  run_dir = sync_run if recipe == "ppo_sync" else tmp_path
  if recipe != "ppo_sync":
    result = run_recipe(recipe, run_dir, "--total-frames", "2048")
    assert result.returncode == 0, result.stderr[-3000:]
  name = f"ppo_{reward}_s0"
  checkpoint = os.path.join(run_dir, name, "checkpoint.pt")
  state = load_checkpoint(checkpoint)
  assert state["frames"] == 2048 and state["iteration"] == 4
  assert state["config"]["reward"] == reward
  assert os.path.isfile(os.path.join(run_dir, name, "best.pt"))
  assert glob.glob(os.path.join(run_dir, name, "wandb", "offline-run-*"))
  assert frames_logged(run_dir, name) == [512, 1024, 1536, 2048]
  assert os.path.isfile(os.path.join(run_dir, name, "scalars", "eval",
                                     "success_rate.csv"))
  # resuming continues the frame counter: the curves join without a gap
  result = run_recipe(recipe, run_dir, "--total-frames", "3072",
                      "--resume", checkpoint)
  assert result.returncode == 0, result.stderr[-3000:]
  assert "resumed with total_frames 2048 -> 3072" in result.stderr
  assert frames_logged(run_dir, name) == [512, 1024, 1536, 2048, 2560, 3072]
  resumed = load_checkpoint(checkpoint)
  assert resumed["frames"] == 3072
  # the resume logged into the checkpoint's wandb run: two offline folders, one id
  folders = glob.glob(os.path.join(run_dir, name, "wandb", "offline-run-*"))
  assert len(folders) == 2
  assert {folder.rsplit("-", 1)[1] for folder in folders} == {state["wandb_id"]}
  assert resumed["wandb_id"] == state["wandb_id"]
  # the envs' samplers went on from the checkpoint's: each simulation keeps
  # its gate angle, and its random state moved on
  (before,), (after,) = state["start_states"], resumed["start_states"]
  assert torch.isfinite(before["kept_gate_angle"]).all()
  torch.testing.assert_close(after["kept_gate_angle"], before["kept_gate_angle"])
  assert not (torch.equal(after["positions"], before["positions"])
              and torch.equal(after["keys"], before["keys"]))


def test_a_resume_with_another_seed_staggers_the_episode_clocks(tmp_path, sync_run):
  """Another seed cannot take the saved start-state samplers nor their clocks;
  the resumed run's clocks then start at random steps, not all at 0, so its
  episodes do not end together 700 steps later for the rest of the run."""
  checkpoint = os.path.join(sync_run, "ppo_sync_s0", "checkpoint.pt")
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "4096",
                      "--resume", checkpoint, "--seed", "5")
  assert result.returncode == 0, result.stderr[-3000:]
  assert "episode clocks staggered" in result.stdout + result.stderr
  (saved,) = load_checkpoint(os.path.join(tmp_path, "ppo_sync_s5",
                                          "checkpoint.pt"))["start_states"]
  clocks = saved["clocks"].tolist()  # a few iterations after the resume
  assert saved["clocks_staggered"].all() and max(clocks) > 100
  assert len(set(clocks)) > 8, clocks


def test_sync_plus_recipe_runs_its_curriculum(tmp_path):
  """ppo_sync_plus's real path: reward sync_through_held with the fast rate loop,
  the start curriculum at its first level with the ghost gate (r_target
  paid before the passage there, so it is logged) and the passage narrowing
  with its levels (0.205 m at the first), the level judged by its faster
  half, fixed scales, separate clipping,
  the privileged critic, value normalisation and the mirror-symmetric
  networks, and the late margin over the budget's last fifth, all logged
  and checkpointed."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "1024")
  assert result.returncode == 0, result.stderr[-3000:]
  state = load_checkpoint(os.path.join(tmp_path, "ppo_sync_plus_s0", "checkpoint.pt"))
  assert state["config"]["reward"] == "sync_through_held"
  assert tuple(state["config"]["rate_d_gains"]) == (0.0, 0.0, 0.0)
  assert state["config"]["curriculum"] == "start_state"
  assert state["config"]["curriculum_passage_opening"] == 0.1
  assert state["config"]["observation_scales"] == "fixed"
  assert state["config"]["clip_grad_separately"] and state["config"]["privileged_critic"]
  assert state["config"]["normalize_value"] and state["config"]["mirror_symmetric"]
  assert state["critic"]["module.value_norm.count"] == 1024
  assert state["curriculum"]["level"] == 0.0
  assert state["config"]["curriculum_patience_frames"] == 8_000_000
  assert state["config"]["curriculum_judge_from"] == 0.5
  assert state["config"]["curriculum_ghost_target"]
  assert state["curriculum"]["batches_at_level"] == 2
  scalars = os.path.join(tmp_path, "ppo_sync_plus_s0", "scalars", "train")
  with open(os.path.join(scalars, "curriculum_gate_collides.csv")) as file:
    assert [line.split(",")[1].strip() for line in file] == ["0.0", "0.0"]
  # the opening for the next batch: after the second (1024 >= 0.8 x 1024
  # frames) the budget's last fifth has begun, so the late margin's 0.08 m
  assert state["config"]["late_passage_opening"] == 0.08
  with open(os.path.join(scalars, "passage_opening.csv")) as file:
    assert [float(line.split(",")[1]) for line in file] == pytest.approx([0.205, 0.08])
  for name in ("reward_progress", "reward_passage", "reward_target_after_passage",
               "reward_sync_held_after_passage", "grad_norm_actor", "grad_norm_critic"):
    assert os.path.isfile(os.path.join(scalars, f"{name}.csv"))
  with open(os.path.join(scalars, "reward_target_after_passage.csv")) as file:
    assert min(float(line.split(",")[1]) for line in file) > 0.01


def test_curriculum_narrows_the_passage_opening(tmp_path):
  """The passage's opening follows the curriculum's progress: 0.205 m at the
  first level (the test above), --curriculum-passage-opening at the last (a
  run started there: a tiny run ends no episode that could promote it;
  without the late margin, whose share the run's one batch ends in)."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "512",
                      "--curriculum-start", "1.0", "--curriculum-passage-opening",
                      "0.12", "--late-passage-opening", "0", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  openings = logged_scalars(tmp_path, "ppo_sync_plus_s0", "passage_opening")
  assert [opening for _, opening in openings] == pytest.approx([0.12])


def test_passage_opening_narrows_on_through_the_widening(tmp_path):
  """--curriculum-widening-passage-opening: the opening narrows on from the
  recipe's 0.1 m at level 1 (the train ranges) to 0.08 m at level 2 (the
  test ranges); a run started half-way, at level 1.5, passes 0.09 m
  (without the late margin, as above)."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "512",
                      "--curriculum-start", "1.5",
                      "--curriculum-widening-passage-opening", "0.08",
                      "--late-passage-opening", "0", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  openings = logged_scalars(tmp_path, "ppo_sync_plus_s0", "passage_opening")
  assert [opening for _, opening in openings] == pytest.approx([0.09])


def test_late_passage_opening_narrows_the_last_share(tmp_path):
  """--late-passage-opening 0.08 over the last half of four 512-step
  iterations (an update each), at level 1 (the curriculum's 0.1 m): the opening is 0.08 m for
  the batches collected after the second iteration, whose end starts the
  share, and stays so (the log reads the opening in force for the next batch)."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "2048",
                      "--curriculum-start", "1.0", "--late-passage-opening", "0.08",
                      "--late-passage-opening-last", "0.5", "--full-ranges-batches", "1",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  openings = logged_scalars(tmp_path, "ppo_sync_plus_s0", "passage_opening")
  assert [opening for _, opening in openings] == pytest.approx([0.1, 0.08, 0.08, 0.08])


def test_curriculum_judges_the_levels_faster_swings(tmp_path):
  """--curriculum-judge-from 0.5 at level 0.5 (gate start angles within
  ±45°): of the episodes ended in an iteration (a young policy's crashes),
  only those begun at |theta0| >= 22.5° judge it."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "4096",
                      "--curriculum-start", "0.5", "--curriculum-judge-from", "0.5",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  def logged(scalar):
    return [value for _, value in logged_scalars(tmp_path, "ppo_sync_plus_s0", scalar)]
  ended, judged = logged("episodes_ended"), logged("episodes_judged")
  assert len(ended) == len(judged) == 8
  assert all(j <= e for e, j in zip(ended, judged)), (ended, judged)
  assert 0 < sum(judged) < sum(ended), (ended, judged)


def test_curriculum_patience_promotes_without_successes(tmp_path):
  """--curriculum-patience-frames 600 rounds up to two 512-step iterations:
  a tiny run, which ends no episode, is promoted at the second and fourth.
  With --curriculum-ghost-target, r_target is paid in the two iterations
  collected with the ghost gate (level 0) and not in the two after, with the
  gate solid and no drone through the ring."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "2048",
                      "--curriculum-patience-frames", "600",
                      "--curriculum-ghost-target", "true", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  def logged(scalar):
    return [value for _, value in logged_scalars(tmp_path, "ppo_sync_plus_s0", scalar)]
  assert logged("curriculum_level") == pytest.approx([0.0, 0.1, 0.1, 0.2])
  target = logged("reward_target_after_passage")
  assert min(target[:2]) > 0.01 and target[2:] == [0.0, 0.0], target
  assert logged("reward_passage") == [0.0] * 4


def test_curriculum_rollback_is_logged_checkpointed_and_resumed(tmp_path):
  """--curriculum-rollback-below on the recipe's path: a tiny run ends no
  episode, so no window is measured and nothing rolls back (the rule and the
  restore are tested in test_curriculum.py); the count is logged, the
  rollback's state checkpointed and read back by a resume."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "1024",
                      "--curriculum-rollback-below", "0.5", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  checkpoint = os.path.join(tmp_path, "ppo_sync_plus_s0", "checkpoint.pt")
  state = load_checkpoint(checkpoint)
  assert state["rollback"] == {"level": 0.0, "best_rate": -1.0, "best_state": None,
                               "rollbacks": 0}
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "2048",
                      "--curriculum-rollback-below", "0.5", "--logger", "csv",
                      "--resume", checkpoint)
  assert result.returncode == 0, result.stderr[-3000:]
  rollbacks = logged_scalars(tmp_path, "ppo_sync_plus_s0", "rollbacks")
  assert [frames for frames, _ in rollbacks] == [512, 1024, 1536, 2048]
  assert {count for _, count in rollbacks} == {0.0}
  result = run_recipe("ppo_sync", tmp_path, "--curriculum-rollback-below", "0.5")
  assert result.returncode == 2
  assert "curriculum_rollback_below=0.5 needs a curriculum" in result.stderr


def test_first_minibatch_kl_is_zero(sync_run):
  kls = [kl for _, kl in logged_scalars(sync_run, "ppo_sync_s0", "kl_first_minibatch")]
  assert len(kls) >= 4 and max(abs(k) for k in kls) < 1e-5
  # torchrl's sampled estimate is logged beside the closed form the schedule reads
  assert len(logged_scalars(sync_run, "ppo_sync_s0", "kl_sampled")) == len(kls)


def test_load_policy_works_for_any_num_envs(sync_run):
  policy = load_policy(os.path.join(sync_run, "ppo_sync_s0", "best.pt"))
  for num_envs in (3, 17):
    env = make_env(num_envs, seed=1)
    td = env.reset()
    first = policy(td.clone())["action"]
    assert first.shape == (num_envs, 4) and first.abs().max() <= 1
    torch.testing.assert_close(policy(td.clone())["action"], first)  # deterministic
    rollout = env.rollout(20, policy)
    assert rollout["action"].shape == (num_envs, 20, 4)
    env.close()


def test_exported_policy_file_acts_like_its_checkpoint(sync_run, tmp_path):
  checkpoint = os.path.join(sync_run, "ppo_sync_s0", "best.pt")
  path = tmp_path / "policies" / "sync.pt"
  export_policy(checkpoint, path, note="test")
  assert os.path.getsize(path) < os.path.getsize(checkpoint) / 2
  env = make_env(5, seed=2)
  td = env.reset()
  torch.testing.assert_close(load_policy(path)(td.clone())["action"],
                             load_policy(checkpoint)(td.clone())["action"])
  env.close()
  assert read_policy(path)["provenance"] == {"note": "test"}
  foreign = tmp_path / "foreign.pt"
  torch.save({"format": "something/1"}, foreign)
  with pytest.raises(ValueError, match="foreign.pt.*neither an agile_rl policy file"):
    load_policy(foreign)
  half = tmp_path / "half.pt"
  half.write_bytes(path.read_bytes()[:1000])
  with pytest.raises(ValueError, match="half.pt.*truncated or corrupt"):
    load_policy(half)


def test_kept_checkpoints_average_into_a_policy_file(tmp_path):
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "2048",
                      "--keep-checkpoints", "true", "--eval-every", "0")
  assert result.returncode == 0, result.stderr[-3000:]
  kept = sorted(glob.glob(os.path.join(tmp_path, "ppo_sync_s0", "checkpoints", "*.pt")))
  # 512 frames an iteration, a checkpoint every 2 iterations
  assert [os.path.basename(p) for p in kept] == ["000000001024.pt", "000000002048.pt"]
  first, last = (load_checkpoint(p) for p in kept)
  assert not torch.equal(first["actor"]["module.0.module.mlp.0.weight"],
                         last["actor"]["module.0.module.mlp.0.weight"])
  out = tmp_path / "averaged.pt"
  run = subprocess.run([sys.executable, os.path.join(RECIPES, "average_policies.py"),
                        str(out), *kept], capture_output=True, text=True, timeout=120)
  assert run.returncode == 0, run.stderr
  assert "the mean of 2 actors, 1,024 to 2,048 frames" in run.stdout
  averaged = read_policy(out)
  for key, value in last["actor"].items():
    if torch.is_floating_point(value):
      torch.testing.assert_close(averaged["actor"][key],
                                 (first["actor"][key] + value) / 2)
    else:
      assert torch.equal(averaged["actor"][key], value)
  assert averaged["frames"] == 2048 and averaged["provenance"]["averaged_frames"] == [1024, 2048]
  env = make_env(3, seed=1)
  action = load_policy(out)(env.reset())["action"]
  assert action.shape == (3, 4) and torch.isfinite(action).all()
  env.close()
  other = tmp_path / "other.pt"
  save_checkpoint(other, dict(last, config=dict(last["config"], actor_hidden=[64, 64])))
  run = subprocess.run([sys.executable, os.path.join(RECIPES, "average_policies.py"),
                        str(tmp_path / "bad.pt"), kept[0], str(other)],
                       capture_output=True, text=True, timeout=120)
  assert run.returncode == 2 and "actor_hidden=" in run.stderr
  assert not os.path.exists(tmp_path / "bad.pt")
  with pytest.raises(ValueError, match="paths: 1 given; averaging needs at least two"):
    average_policies(kept[:1], tmp_path / "one.pt")


def test_a_resume_from_an_earlier_checkpoint_sets_aside_the_rows_past_it(tmp_path):
  """A run killed between checkpoints (SIGKILL) logged iterations its
  checkpoint does not hold: resumed from there, its csv files go on from the
  checkpoint's step, each step logged once."""
  flags = ["--total-frames", "2048", "--keep-checkpoints", "true"]
  result = run_recipe("ppo_sync", tmp_path, *flags)
  assert result.returncode == 0, result.stderr[-3000:]
  earlier = os.path.join(tmp_path, "ppo_sync_s0", "checkpoints", "000000001024.pt")
  result = run_recipe("ppo_sync", tmp_path, *flags, "--resume", earlier)
  assert result.returncode == 0, result.stderr[-3000:]
  assert "csv rows past the checkpoint's 1024 frames" in result.stderr
  assert frames_logged(tmp_path, "ppo_sync_s0") == [512, 1024, 1536, 2048]
  evaluated = logged_scalars(tmp_path, "ppo_sync_s0", "success_rate", group="eval")
  assert [frames for frames, _ in evaluated] == [1024, 2048]


def test_scalars_past_a_step_are_set_aside(tmp_path):
  scalars = tmp_path / "scalars" / "train"
  scalars.mkdir(parents=True)
  (scalars / "kl.csv").write_text("512,0.1\n1024,0.2\n1536,0.3\n")
  (scalars / "kl.csv").chmod(0o644)
  (scalars / "lr.csv").write_text("512,0.001\n")
  (tmp_path / "scalars" / "notes.txt").write_text("1536,kept\n")
  assert set_aside_scalars_after(tmp_path, 1024) == 1
  assert (scalars / "kl.csv").read_text() == "512,0.1\n1024,0.2\n"
  assert (scalars / "kl.csv.dropped").read_text() == "1536,0.3\n"  # aside, not lost
  assert (scalars / "kl.csv").stat().st_mode & 0o777 == 0o644  # not the temporary file's 0600
  assert (scalars / "lr.csv").read_text() == "512,0.001\n"
  assert (tmp_path / "scalars" / "notes.txt").read_text() == "1536,kept\n"
  assert set_aside_scalars_after(tmp_path, 1024) == 0
  assert sorted(p.name for p in scalars.iterdir()) == ["kl.csv", "kl.csv.dropped", "lr.csv"]


def test_checkpoints_get_the_mode_of_a_plain_file(tmp_path):
  # written through a private temporary file, they were 0600 whatever the umask
  umask = os.umask(0o022)
  try:
    save_checkpoint(tmp_path / "new.pt", {"frames": 1})
    assert (tmp_path / "new.pt").stat().st_mode & 0o777 == 0o644
    (tmp_path / "new.pt").chmod(0o640)  # a mode the user chose is kept
    save_checkpoint(tmp_path / "new.pt", {"frames": 2})
    assert (tmp_path / "new.pt").stat().st_mode & 0o777 == 0o640
  finally:
    os.umask(umask)
  assert torch.load(tmp_path / "new.pt", weights_only=True)["frames"] == 2


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
  scalars = tmp_path / "scalars"
  scalars.mkdir()
  (scalars / "kl.csv").write_text("512,0.1\n1024,0.2\n")
  save_checkpoint(tmp_path / "checkpoint.pt", {"frames": 1})

  def full_disk(*args):
    raise OSError(28, "No space left on device")

  monkeypatch.setattr(os, "replace", full_disk)
  with pytest.raises(OSError, match="No space left"):
    save_checkpoint(tmp_path / "checkpoint.pt", {"frames": 2})
  with pytest.raises(OSError, match="No space left"):
    set_aside_scalars_after(tmp_path, 512)
  monkeypatch.undo()
  assert torch.load(tmp_path / "checkpoint.pt", weights_only=True)["frames"] == 1
  assert (scalars / "kl.csv").read_text() == "512,0.1\n1024,0.2\n"
  assert not list(tmp_path.rglob("*.tmp"))
  # the retry (the resume run again) sets the row aside once, not twice
  assert set_aside_scalars_after(tmp_path, 512) == 1
  assert (scalars / "kl.csv").read_text() == "512,0.1\n"
  assert (scalars / "kl.csv.dropped").read_text() == "1024,0.2\n"


def test_weight_average_means_float_state_and_swaps_back():
  module = torch.nn.Linear(3, 2)
  module.register_buffer("count", torch.tensor(0))  # integer state: the last
  average = WeightAverage()
  with pytest.raises(ValueError, match="no update taken in yet"):
    average.averaged_state_dict()
  weights = [torch.randn(2, 3) for _ in range(3)]
  for step, weight in enumerate(weights):
    with torch.no_grad():
      module.weight.copy_(weight)
      module.count.fill_(step)
    average.update(module.state_dict(), step=10 * step)
  assert (average.count, average.first_step, average.last_step) == (3, 0, 20)
  with torch.no_grad():  # the mean is of the states taken in, not the module's now
    module.weight.zero_()
    module.count.fill_(7)
  mean = average.averaged_state_dict()
  torch.testing.assert_close(mean["weight"], sum(weights) / 3)
  assert mean["weight"].dtype == torch.float32 and mean["count"] == 2
  assert list(mean) == list(module.state_dict())
  with average.swapped_in(module):
    torch.testing.assert_close(module.weight, sum(weights) / 3)
    assert module.count == 2
  assert not module.weight.any() and module.count == 7  # its own again, exactly
  copy = WeightAverage()
  copy.load_state_dict(average.state_dict())
  assert copy.averaged_state_dict().keys() == mean.keys()
  for key, value in mean.items():
    assert torch.equal(copy.averaged_state_dict()[key], value)
  with pytest.raises(ValueError, match="keys differ"):
    average.update({"weight": module.weight})
  written_before = {k: v for k, v in average.state_dict().items() if k != "last"}
  copy.load_state_dict(written_before)  # session 45's checkpoints: float entries only
  assert torch.equal(copy.averaged_state_dict()["weight"], mean["weight"])


def test_evaluations_do_not_change_what_a_run_learns(tmp_path):
  """A run evaluated after every update and one never evaluated draw the same
  noise and minibatches, so their updates agree bit for bit (until session 57
  each evaluation reseeded torch's stream: the runs parted at the first one)."""
  scalars = {}
  for every in ("1", "0"):
    result = run_recipe("ppo_sync", tmp_path / every, "--total-frames", "2048",
                        "--eval-every", every)
    assert result.returncode == 0, result.stderr[-3000:]
    scalars[every] = {name: logged_scalars(tmp_path / every, "ppo_sync_s0", name)
                      for name in ("kl", "loss_objective", "loss_critic")}
  assert len(logged_scalars(tmp_path / "1", "ppo_sync_s0", "success_rate",
                            group="eval")) == 4
  assert not os.path.isdir(tmp_path / "0" / "ppo_sync_s0" / "scalars" / "eval")
  assert len(scalars["1"]["kl"]) == 4 and scalars["1"] == scalars["0"]


def test_average_actor_last_writes_the_mean_of_the_last_updates(tmp_path):
  """--average-actor-last 0.5 of 4 updates: averaged.pt is the mean of the
  actors after updates 3 and 4 (those the kept checkpoints hold), scored by
  the last evaluation, and a resume carries the running mean on."""
  flags = ("--total-frames", "2048", "--average-actor-last", "0.5",
           "--keep-checkpoints", "true", "--checkpoint-every", "1")
  result = run_recipe("ppo_sync", tmp_path / "whole", *flags)
  assert result.returncode == 0, result.stderr[-3000:]
  run = tmp_path / "whole" / "ppo_sync_s0"
  assert "the mean actor of the last 2 updates, 1,536 to 2,048 frames" in result.stdout
  kept = {int(os.path.basename(p)[:-3]): load_checkpoint(p)
          for p in glob.glob(os.path.join(run, "checkpoints", "*.pt"))}
  assert sorted(kept) == [512, 1024, 1536, 2048]
  assert kept[1024]["actor_average"]["count"] == 0  # nothing averaged yet
  assert kept[1536]["actor_average"]["count"] == 1
  averaged = read_policy(run / "averaged.pt")
  assert averaged["frames"] == 2048 and averaged["provenance"] == {
      "averaged_updates": 2, "averaged_from_frames": 1536, "averaged_to_frames": 2048}
  by_hand = average_policies([run / "checkpoints" / f"{f:012d}.pt" for f in (1536, 2048)],
                             tmp_path / "by_hand.pt")
  weight = "module.0.module.mlp.0.weight"
  assert not torch.equal(kept[1536]["actor"][weight], kept[2048]["actor"][weight])
  for key, value in by_hand["actor"].items():
    torch.testing.assert_close(averaged["actor"][key], value)
  evaluations = logged_scalars(tmp_path / "whole", "ppo_sync_s0", "success_rate",
                               group="eval_averaged")
  assert [frames for frames, _ in evaluations] == [2048]
  env = make_env(3, seed=1)
  action = load_policy(run / "averaged.pt")(env.reset())["action"]
  assert action.shape == (3, 4) and torch.isfinite(action).all()
  env.close()

  # resumed after update 3: the mean goes on from the checkpoint's
  resumed = run_recipe("ppo_sync", tmp_path / "resumed", *flags, "--resume",
                       str(run / "checkpoints" / "000000001536.pt"))
  assert resumed.returncode == 0, resumed.stderr[-3000:]
  again = tmp_path / "resumed" / "ppo_sync_s0"
  last = load_checkpoint(again / "checkpoint.pt")
  assert last["actor_average"]["count"] == 2
  for key, value in read_policy(again / "averaged.pt")["actor"].items():
    torch.testing.assert_close(value, (kept[1536]["actor"][key] + last["actor"][key]) / 2)

  # a checkpoint from before the option: the mean starts at the resume, said
  older = tmp_path / "older.pt"
  save_checkpoint(older, {k: v for k, v in kept[1536].items()
                          if k not in ("actor_average", "format")})
  resumed = run_recipe("ppo_sync", tmp_path / "older", *flags, "--resume", str(older))
  assert resumed.returncode == 0, resumed.stderr[-3000:]
  assert "holds no actor average: averaged.pt averages from 1,536 frames on" in resumed.stderr
  assert read_policy(tmp_path / "older" / "ppo_sync_s0" / "averaged.pt")[
      "provenance"]["averaged_updates"] == 1

  bad = run_recipe("ppo_sync", tmp_path / "bad", "--average-actor-last", "1.5")
  assert bad.returncode == 2
  assert "average_actor_last=1.5; allowed values: [0, 1]" in bad.stderr
  assert not os.path.exists(tmp_path / "bad")


def test_bad_checkpoints_give_clear_errors(sync_run, tmp_path):
  good = os.path.join(sync_run, "ppo_sync_s0", "checkpoint.pt")
  data = open(good, "rb").read()
  truncated = tmp_path / "truncated.pt"
  truncated.write_bytes(data[: len(data) // 2])
  with pytest.raises(ValueError, match="truncated.pt.*truncated or corrupt"):
    load_checkpoint(truncated)
  corrupt = tmp_path / "corrupt.pt"
  for seed in range(64):  # garbage fails the unpickler in many ways
    corrupt.write_bytes(np.random.default_rng(seed).bytes(4096))
    with pytest.raises(ValueError, match="corrupt.pt.*truncated or corrupt"):
      load_checkpoint(corrupt)
  foreign = tmp_path / "foreign.pt"
  torch.save({"weights": torch.zeros(3)}, foreign)
  with pytest.raises(ValueError, match="foreign.pt.*not an agile_rl PPO checkpoint"):
    load_checkpoint(foreign)
  with pytest.raises(ValueError, match=r"checkpoint.pt.*another architecture: "
                     r"actor_hidden: checkpoint [\(\[]256, 256, 128[\)\]], "
                     r"config \(64, 64\)"):
    load_checkpoint(good, PPOConfig(actor_hidden=(64, 64)))
  with pytest.raises(FileNotFoundError, match="missing.pt"):
    load_checkpoint(tmp_path / "missing.pt")
  # and through the recipe's --resume: a clear message, nothing overwritten
  result = run_recipe("ppo_sync", tmp_path, "--resume", str(truncated))
  assert result.returncode != 0 and "truncated or corrupt" in result.stderr


def test_checkpoints_with_the_options_first_name_still_load(sync_run, tmp_path):
  # Runs 20b and 20c were written as full_ranges_horizon (control steps per
  # update): 32 with 16-step batches is full_ranges_batches 2.
  state = load_checkpoint(os.path.join(sync_run, "ppo_sync_s0", "checkpoint.pt"))
  state["config"].pop("full_ranges_batches")
  state["config"]["full_ranges_horizon"] = 32
  old = tmp_path / "old.pt"
  save_checkpoint(old, state)
  assert load_checkpoint(old)["config"]["full_ranges_batches"] == 2
  exported = tmp_path / "old_policy.pt"
  export_policy(old, exported)
  policy = read_policy(exported)  # a policy file of the first name, too
  policy["config"].pop("full_ranges_batches")
  policy["config"]["full_ranges_horizon"] = 32
  save_checkpoint(exported, policy)
  assert read_policy(exported)["config"]["full_ranges_batches"] == 2
  load_policy(exported)  # builds its PPOConfig


def test_full_ranges_batches_join_once_the_curriculum_is_full(tmp_path):
  """--full-ranges-batches 2: each update trains on two collected batches
  once the curriculum is at its full ranges. Level 0.9 promotes (patience)
  at the second 512-step batch; from then on an update, and its log row,
  comes every 1024 steps, and the evaluations stay every two batches
  (--eval-every 2)."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "4096",
                      "--curriculum-start", "0.9", "--curriculum-patience-frames", "600",
                      "--full-ranges-batches", "2", "--curriculum-widen-to", "none",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  levels = logged_scalars(tmp_path, "ppo_sync_plus_s0", "curriculum_level")
  assert [frames for frames, _ in levels] == [512, 1024, 2048, 3072, 4096]
  assert [level for _, level in levels] == pytest.approx([0.9, 1.0, 1.0, 1.0, 1.0])
  evaluations = logged_scalars(tmp_path, "ppo_sync_plus_s0", "success_rate", "eval")
  assert [frames for frames, _ in evaluations] == [1024, 2048, 3072, 4096]


def test_full_ranges_batches_from_joins_them_at_an_earlier_level(tmp_path):
  """--full-ranges-batches-from 0.5: from level 0.9 of a curriculum that
  starts at 0.8 (halfway to the full ranges) the updates train on two
  batches, 1024 steps a log row; at level 0.8 on one. The patience (600
  steps: two batches) counts joined batches one by one: level 0.9 promotes
  at its first update."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "3072",
                      "--curriculum-start", "0.8", "--curriculum-patience-frames", "600",
                      "--full-ranges-batches", "2", "--full-ranges-batches-from", "0.5",
                      "--curriculum-widen-to", "none", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  levels = logged_scalars(tmp_path, "ppo_sync_plus_s0", "curriculum_level")
  assert [frames for frames, _ in levels] == [512, 1024, 2048, 3072]
  assert [level for _, level in levels] == pytest.approx([0.8, 0.9, 1.0, 1.0])


def test_full_ranges_batches_until_leaves_a_gap_of_single_batches(tmp_path):
  """--full-ranges-batches-from 0.2 --full-ranges-batches-until 0.6 with
  levels from 0.5 (progress = (level - 0.5) / 0.5): levels 0.6 and 0.7
  train on two batches an update, 0.5, 0.8 and 0.9 on one, and the full
  ranges on two again. The patience (1000 steps: two 512-step batches)
  promotes every level after two collected batches."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "6144",
                      "--curriculum-start", "0.5", "--curriculum-step", "0.1",
                      "--curriculum-patience-frames", "1000",
                      "--full-ranges-batches", "2", "--full-ranges-batches-from", "0.2",
                      "--full-ranges-batches-until", "0.6",
                      "--curriculum-widen-to", "none", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  joined = logged_scalars(tmp_path, "ppo_sync_plus_s0", "batches_joined")
  levels = logged_scalars(tmp_path, "ppo_sync_plus_s0", "curriculum_level")
  assert [frames for frames, _ in joined] == [frames for frames, _ in levels]
  # an update trains at the level the update before it logged (after promotion)
  trained_at = [0.5] + [level for _, level in levels[:-1]]
  assert trained_at == pytest.approx([0.5, 0.5, 0.6, 0.7, 0.8, 0.8, 0.9, 0.9, 1.0])
  assert [batches for _, batches in joined] == [1, 1, 2, 2, 1, 1, 1, 1, 2]
  result = run_recipe("ppo_sync_plus", tmp_path, "--full-ranges-batches-from", "0.6",
                      "--full-ranges-batches-until", "0.5")
  assert result.returncode == 2 and "full_ranges_batches_until" in result.stderr


def test_full_ranges_batches_after_frames_join_them_at_a_stalled_level(tmp_path):
  """--full-ranges-batches-after-frames 1000: a level held for two 512-step
  batches trains on two at a time until it changes (here by the patience,
  2000 steps: four batches); the next level starts again with one."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "4096",
                      "--curriculum-start", "0.5", "--curriculum-step", "0.1",
                      "--curriculum-patience-frames", "2000",
                      "--full-ranges-batches", "2",
                      "--full-ranges-batches-after-frames", "1000",
                      "--curriculum-widen-to", "none", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  joined = logged_scalars(tmp_path, "ppo_sync_plus_s0", "batches_joined")
  assert [frames for frames, _ in joined] == [512, 1024, 2048, 2560, 3072, 4096]
  assert [batches for _, batches in joined] == [1, 1, 2, 1, 1, 2]
  levels = logged_scalars(tmp_path, "ppo_sync_plus_s0", "curriculum_level")
  assert [level for _, level in levels] == pytest.approx([0.5, 0.5, 0.6, 0.6, 0.6, 0.7])
  result = run_recipe("ppo_sync_plus", tmp_path, "--full-ranges-batches-after-frames", "-1")
  assert result.returncode == 2 and "full_ranges_batches_after_frames" in result.stderr
  result = run_recipe("ppo_sync_plus", tmp_path, "--full-ranges-batches-after-frames", "1000",
                      "--full-ranges-batches", "1")
  assert result.returncode == 2 and "full_ranges_batches >= 2" in result.stderr


def test_widening_to_the_test_ranges_runs_beyond_the_full_train_ranges(tmp_path):
  """--curriculum-widen-to test: past level 1 (the train ranges, where the
  batches are joined) the levels go on to 2, the test ranges, promoted here
  by the patience (600 steps: two batches, one joined update); the opening
  stays the last level's (without the late margin, which a run this short
  would reach)."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "4096",
                      "--curriculum-start", "1.0", "--curriculum-step", "0.5",
                      "--curriculum-patience-frames", "600",
                      "--curriculum-widen-to", "test", "--late-passage-opening", "0",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  levels = logged_scalars(tmp_path, "ppo_sync_plus_s0", "curriculum_level")
  assert [frames for frames, _ in levels] == [1024, 2048, 3072, 4096]  # joined
  assert [level for _, level in levels] == pytest.approx([1.5, 2.0, 2.0, 2.0])
  opening = logged_scalars(tmp_path, "ppo_sync_plus_s0", "passage_opening")
  assert [value for _, value in opening] == pytest.approx([0.1] * 4)  # last from level 1


def levels_and_shares(tmp_path, share_name):
  """A ppo_sync_plus run's logged curriculum levels and `train/<share_name>`,
  values only, after checking that both were logged at the same steps."""
  levels = logged_scalars(tmp_path, "ppo_sync_plus_s0", "curriculum_level")
  shares = logged_scalars(tmp_path, "ppo_sync_plus_s0", share_name)
  assert [frames for frames, _ in shares] == [frames for frames, _ in levels]
  return [level for _, level in levels], [share for _, share in shares]


def test_widened_train_share_comes_with_the_widenings_end(tmp_path):
  """--widened-train-share: at level 2 (the test ranges), not before, the
  env draws that share of its simulations' starts from the train ranges
  (what the env holds is logged)."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "4096",
                      "--curriculum-start", "1.0", "--curriculum-step", "0.5",
                      "--curriculum-patience-frames", "600",
                      "--widened-train-share", "0.5", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  levels, shares = levels_and_shares(tmp_path, "train_ranges_share")
  assert levels == pytest.approx([1.5, 2.0, 2.0, 2.0])
  assert shares == pytest.approx([0.0, 0.5, 0.5, 0.5])
  result = run_recipe("ppo_sync_plus", tmp_path, "--widened-train-share", "1")
  assert result.returncode == 2
  assert "widened_train_share=1.0; allowed values: [0, 1)" in result.stderr
  result = run_recipe("ppo_sync_plus", tmp_path, "--widened-train-share", "0.5",
                      "--curriculum-widen-to", "none")
  assert result.returncode == 2 and "needs a widening" in result.stderr


def test_close_starts_come_with_the_full_ranges(tmp_path):
  """--close-start-share: the env draws its share of starts near the gate
  from level 1 on, not before (what the env's ranges hold is logged)."""
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "3072",
                      "--curriculum-start", "0.9", "--curriculum-patience-frames", "600",
                      "--curriculum-widen-to", "none", "--close-start-share", "0.5",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  levels, shares = levels_and_shares(tmp_path, "close_start_share")
  assert levels == pytest.approx([0.9, 1.0, 1.0, 1.0])
  assert shares == pytest.approx([0.0, 0.5, 0.5, 0.5])
  result = run_recipe("ppo_sync_plus", tmp_path, "--close-start-share", "1")
  assert result.returncode == 2
  assert "close_start_share=1.0; allowed values: [0, 1)" in result.stderr


def test_bad_options_are_refused_before_anything_runs(tmp_path):
  result = run_recipe("ppo_sync", tmp_path, "--reward", "dense")
  assert result.returncode == 2
  assert "reward='dense'; allowed values: 'target', 'sparse', 'sync'" in result.stderr
  assert not os.listdir(tmp_path)
  result = run_recipe("ppo_sync", tmp_path, "--minibatch-size", "300")
  assert result.returncode == 2 and "minibatch_size=300" in result.stderr
  result = run_recipe("ppo_sync", tmp_path, "--curriculum-judge-from", "0.5")
  assert result.returncode == 2 and "curriculum_judge_from=0.5 needs a curriculum" in result.stderr
  result = run_recipe("ppo_sync", tmp_path, "--checkpoint-every", "0")
  assert result.returncode == 2 and "checkpoint_every=0; allowed values: integers >= 1" in result.stderr
  result = run_recipe("ppo_sync", tmp_path, "--full-ranges-batches", "0")
  assert result.returncode == 2
  assert "full_ranges_batches=0; allowed values: integers >= 1" in result.stderr
  result = run_recipe("ppo_sync", tmp_path, "--gae-value-passes", "3")
  assert result.returncode == 2
  assert "gae_value_passes=3; allowed values: 1, 2" in result.stderr


def test_help_lists_every_option_with_its_doc(capsys):
  # argparse %-formats help strings; a doc with a bare "%" used to crash --help.
  import dataclasses
  sys.path.insert(0, RECIPES)
  from ppo import parse_args
  with pytest.raises(SystemExit) as exit_:
    parse_args("ppo_sync", ["--help"])
  assert exit_.value.code == 0
  text = " ".join(capsys.readouterr().out.split())
  for field in dataclasses.fields(PPOConfig):
    assert "--" + field.name.replace("_", "-") in text
  assert "succeeded in 77 % against 66 %" in text


def test_sync_plus_budget_and_batch_defaults():
  # With the std floor lifted at the test ranges the last 25 M of the
  # thesis's budget paid on both seeds (docs/learning.md, runs 30b, 31b):
  # the improved recipe's budget is 65.5 M, its floor 0.1 until level 2.0.
  result = subprocess.run(
      [sys.executable, os.path.join(RECIPES, "ppo_sync_plus.py"), "--help"],
      env=dict(os.environ, MUJOCO_GL="disable"), capture_output=True, text=True,
      timeout=120)
  assert result.returncode == 0, result.stderr[-2000:]
  text = " ".join(result.stdout.split())
  assert "--total-frames TOTAL_FRAMES" in text
  assert "(default 65536000)" in text
  assert "(default 40009728)" not in text
  for flag, default in (("ACTION_STD_MIN", "0.1"), ("ACTION_STD_MIN_UNTIL_LEVEL", "2.0")):
    match = re.search(rf"--{flag.lower().replace('_', '-')} {flag} .*?\(default ([\d.]+)\)", text)
    assert match and match.group(1) == default, (flag, text[-500:])
  # and trains on twice the batch once the curriculum is at the full ranges
  # (run 20c: 95.0 % at 39.3 M against 18b's 83.7 %)
  match = re.search(r"--full-ranges-batches FULL_RANGES_BATCHES .*?\(default (\d+)\)", text)
  assert match and match.group(1) == "2", text[-500:]
  # and widens the starts on to the test ranges after the train ranges (run
  # 21d: 73.3 % on the test ranges against 20c's 63.9 %, train 93.6 / 95.0 %)
  match = re.search(r"--curriculum-widen-to CURRICULUM_WIDEN_TO .*?\(default '(\w*)'\)", text)
  assert match and match.group(1) == "test", text[-500:]
  # and holds the policy's pre-tanh means inside 3 with rl-games' bounds
  # loss, the rate adapted once per update: neither seed stalled (runs 35a,
  # 36a: 96.3 / 98.1 %) where the per-update rate without it did (33a, 31a)
  # and the per-minibatch one reached 85.3 / 96.1 % (32b, 32a)
  match = re.search(r"--lr-adapt-every LR_ADAPT_EVERY .*?\(default '(\w*)'\)", text)
  assert match and match.group(1) == "update", text[-500:]
  match = re.search(r"--bounds-loss-coeff BOUNDS_LOSS_COEFF .*?\(default ([\d.]+)\)", text)
  assert match and match.group(1) == "1.0", text[-500:]


def test_learning_beats_the_random_policy(tmp_path):
  """Target reward, 40 iterations of 256 envs x 32 steps (~2 min on 2 cores):
  the deterministic evaluation's return must clearly beat a random policy's.
  Measured with this seed: 84 after 327,680 frames vs 12.7 for random actions."""
  sys.path.insert(0, RECIPES)
  from random_baseline import random_baseline
  random_return = random_baseline(128, reward="target", seed=0)["episode_return"]
  result = run_recipe(
      "ppo_target", tmp_path, "--num-envs", "256", "--horizon", "32",
      "--minibatch-size", "2048", "--total-frames", "327680", "--eval-every",
      "1000", "--eval-episodes", "128", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  _, trained_return = logged_scalars(tmp_path, "ppo_target_s0", "episode_return", "eval")[-1]
  assert trained_return > 3 * random_return, (trained_return, random_return)


def test_privileged_critic_reads_the_bonus_memory_and_the_swing():
  """The asymmetric critic's value changes with the bonus memory and the
  gate's angle (keys the actor never reads); the plain critic's does not."""
  from agile_rl.objectives.networks import PRIVILEGED_KEYS, make_actor_critic
  env = make_env(8, 1, reward="sync_progress", seed=0)
  state = env.reset()
  torch.manual_seed(0)
  actor, privileged, _ = make_actor_critic((32,), (32,), privileged_critic=True)
  _, plain, _ = make_actor_critic((32,), (32,))
  assert set(PRIVILEGED_KEYS) <= set(privileged.in_keys)
  assert set(actor.in_keys) == {"observation"}
  paid = state.clone()
  paid["gate_bonus", "paid"] = ~state["gate_bonus", "paid"]
  swung = state.clone()
  swung["gate", "angle"] = state["gate", "angle"] + 0.5
  value = privileged(state.clone())["state_value"]
  assert value.shape == (8, 1)
  for changed in (paid, swung):
    assert not torch.allclose(privileged(changed)["state_value"], value)
    torch.testing.assert_close(plain(changed)["state_value"],
                               plain(state.clone())["state_value"])
  env.close()


def test_fixed_observation_scales_stay_and_load_with_the_policy(tmp_path):
  """With observation_scales="fixed" the norm keeps the physical scales
  through training, and the saved policy acts with them."""
  from agile_rl.objectives.networks import (FIXED_OBSERVATION_MEAN,
                                            FIXED_OBSERVATION_STD, make_actor_critic)
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "1024",
                      "--observation-scales", "fixed")
  assert result.returncode == 0, result.stderr[-3000:]
  state = load_checkpoint(os.path.join(tmp_path, "ppo_sync_s0", "checkpoint.pt"))
  means = [v for k, v in state["actor"].items() if k.endswith("norm.mean")]
  stds = [v.sqrt() for k, v in state["actor"].items() if k.endswith("norm.var")]
  torch.testing.assert_close(means[0], torch.tensor(FIXED_OBSERVATION_MEAN))
  torch.testing.assert_close(stds[0], torch.tensor(FIXED_OBSERVATION_STD))
  policy = load_policy(os.path.join(tmp_path, "ppo_sync_s0", "checkpoint.pt"))
  norm = next(m for m in policy.modules() if hasattr(m, "freeze"))
  torch.testing.assert_close(norm.var.sqrt(), torch.tensor(FIXED_OBSERVATION_STD))
  with pytest.raises(ValueError, match="observation_scales='ema'"):
    make_actor_critic(observation_scales="ema")


def test_value_normalisation_scales_the_critic_by_the_targets(tmp_path):
  """With normalize_value the critic's value is mean + std · MLP output in
  the statistics of the run's value targets (rewards units, not ~0 as the
  MLP's initial output), and a run without it does not resume from it."""
  from agile_rl.objectives.networks import make_actor_critic
  torch.manual_seed(0)
  _, critic, _ = make_actor_critic((32,), (32,), normalize_value=True)
  observation = torch.randn(64, 19)
  raw = critic.module.mlp(critic.module.norm(observation))
  critic.module.value_norm.update(300.0 + 50.0 * torch.randn(4096, 1))
  value = critic(TensorDict(observation=observation, batch_size=[64]))["state_value"]
  mean, std = critic.module.value_norm.mean, critic.module.value_norm.var.sqrt()
  assert abs(mean.item() - 300.0) < 5 and abs(std.item() - 50.0) < 5
  torch.testing.assert_close(value, mean + std * raw, rtol=1e-4, atol=1e-3)

  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "1024",
                      "--normalize-value", "true")
  assert result.returncode == 0, result.stderr[-3000:]
  checkpoint = os.path.join(tmp_path, "ppo_sync_s0", "checkpoint.pt")
  state = load_checkpoint(checkpoint)
  targets = state["critic"]["module.value_norm.count"]
  assert targets == 1024  # every sample's value target went in
  assert state["critic"]["module.value_norm.var"] > 0
  with pytest.raises(ValueError, match="normalize_value"):
    load_checkpoint(checkpoint, PPOConfig(normalize_value=False))


def test_mirror_symmetric_run_loads_a_symmetric_policy(tmp_path):
  """--mirror-symmetric trains and saves networks that `load_policy` rebuilds
  mirror-symmetric: the policy flies a mirrored state mirrored; a checkpoint
  without the mirror is another architecture."""
  from agile_rl.objectives.symmetry import MIRROR_ACTION_SIGNS, MIRROR_OBSERVATION_SIGNS
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "1024",
                      "--mirror-symmetric", "true", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  checkpoint = os.path.join(tmp_path, "ppo_sync_plus_s0", "checkpoint.pt")
  assert load_checkpoint(checkpoint)["config"]["mirror_symmetric"]
  policy = load_policy(checkpoint)
  observation = torch.randn(16, 19, generator=torch.Generator().manual_seed(0))
  action = policy(TensorDict(observation=observation, batch_size=[16]))["action"]
  mirrored = policy(TensorDict(observation=observation * torch.tensor(MIRROR_OBSERVATION_SIGNS),
                               batch_size=[16]))["action"]
  torch.testing.assert_close(mirrored, action * torch.tensor(MIRROR_ACTION_SIGNS))
  with pytest.raises(ValueError, match="mirror_symmetric"):
    load_checkpoint(checkpoint, PPOConfig(mirror_symmetric=False))


def test_bfloat16_hidden_layers_match_float32_and_do_not_depend_on_the_batch():
  """The thesis's trained [256, 256, 128] actor (`policies/sync.pt`) with its
  hidden layers in bfloat16: its mean actions within 0.05 of float32's, in
  float32, and each row's the same whether computed alone, in chunks or
  shuffled, so the log-probabilities of collection and update agree (the
  update's first KL is 0)."""
  import dataclasses
  from agile_rl.objectives.networks import GaussianHead
  from agile_rl.objectives.policy import build_actor, config_from_dict
  state = read_policy(os.path.join(os.path.dirname(RECIPES), "policies", "sync.pt"))
  config = config_from_dict(state["config"])
  heads = []
  for dtype in ("float32", "bfloat16"):
    actor = build_actor(dataclasses.replace(config, hidden_dtype=dtype))
    actor.load_state_dict(state["actor"])
    heads.append(next(m for m in actor.modules() if isinstance(m, GaussianHead)))
  norm = heads[0].norm
  generator = torch.Generator().manual_seed(0)
  observation = norm.mean + norm.var.sqrt() * torch.randn(4096, 19, generator=generator)
  with torch.no_grad():
    exact, rounded = (head(observation)[0] for head in heads)
    chunked = torch.cat([heads[1](part)[0] for part in observation.split(500)])
    order = torch.randperm(4096, generator=generator)
    shuffled = heads[1](observation[order])[0]
  assert rounded.dtype == torch.float32
  assert 0 < (rounded - exact).abs().max() < 0.05  # rounded, not recomputed in float32
  assert torch.equal(chunked, rounded)
  assert torch.equal(shuffled, rounded[order])
  with pytest.raises(ValueError, match="hidden_dtype='float16'; allowed values: 'float32', 'bfloat16'"):
    PPOConfig(hidden_dtype="float16")


def test_bfloat16_run_loads_a_bfloat16_policy(tmp_path):
  """--hidden-dtype bfloat16 trains (its first minibatch's KL 0: collection
  and update compute the same log-probabilities) and saves a policy that
  `load_policy` rebuilds in bfloat16; resuming in float32 is refused."""
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "1024",
                      "--hidden-dtype", "bfloat16", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  folder = os.path.join(tmp_path, "ppo_sync_s0")
  checkpoint = os.path.join(folder, "checkpoint.pt")
  assert load_checkpoint(checkpoint)["config"]["hidden_dtype"] == "bfloat16"
  with open(os.path.join(folder, "scalars", "train", "kl_first_minibatch.csv")) as file:
    first_kl = [float(line.split(",")[1]) for line in file if line.strip()]
  assert first_kl and max(abs(kl) for kl in first_kl) < 1e-6
  policy = load_policy(checkpoint)
  heads = [m for m in policy.modules() if hasattr(m, "hidden_dtype")]
  assert heads and all(head.hidden_dtype == "bfloat16" for head in heads)
  observation = torch.randn(16, 19, generator=torch.Generator().manual_seed(0))
  action = policy(TensorDict(observation=observation, batch_size=[16]))["action"]
  assert action.dtype == torch.float32 and action.abs().max() <= 1
  with pytest.raises(ValueError, match="hidden_dtype"):
    load_checkpoint(checkpoint, PPOConfig(hidden_dtype="float32"))


def test_kl_target_falls_geometrically_to_its_final_value():
  config = PPOConfig(total_frames=1000, kl_target=0.008, kl_target_final=0.002,
                     kl_decay_start=0.5)
  assert config.kl_target_at(0) == config.kl_target_at(500) == 0.008
  assert config.kl_target_at(750) == pytest.approx(0.004)  # the geometric mean
  assert config.kl_target_at(1000) == config.kl_target_at(2000) == pytest.approx(0.002)
  assert PPOConfig(kl_target_final=0.0).kl_target_at(10**9) == PPOConfig().kl_target
  with pytest.raises(ValueError, match=r"kl_target_final=0.01; allowed values: "
                     r"0 \(off\) or \(0, kl_target=0.008\]"):
    PPOConfig(kl_target_final=0.01)
  with pytest.raises(ValueError, match=r"kl_decay_start=1.0; allowed values: \[0, 1\)"):
    PPOConfig(kl_decay_start=1.0)


def test_analytic_kl_is_blind_to_saturated_actions_and_exact_otherwise():
  from torchrl.envs.utils import ExplorationType, set_exploration_type
  from agile_rl.objectives.kl import gaussian_kl
  from agile_rl.objectives.networks import GaussianHead, make_actor_critic
  torch.manual_seed(0)
  loc_old, loc_new = torch.randn(256, 4), torch.randn(256, 4)
  scale_old, scale_new = torch.rand(256, 4) + 0.1, torch.rand(256, 4) + 0.1
  expected = torch.distributions.kl_divergence(
      torch.distributions.Normal(loc_old, scale_old),
      torch.distributions.Normal(loc_new, scale_new)).sum(-1).mean()
  torch.testing.assert_close(gaussian_kl(loc_old, scale_old, loc_new, scale_new), expected)
  # A policy whose second action sits far in the tanh's tail (pre-tanh -12):
  # at equal parameters the sampled estimate is tens of nats, the closed form 0.
  actor, _, _ = make_actor_critic((32, 32), (32, 32))
  head = next(m for m in actor.modules() if isinstance(m, GaussianHead))
  with torch.no_grad():
    head.mlp[-1].bias.copy_(torch.tensor([0.0, -12.0, 0.0, 0.0]))
  batch = TensorDict({"observation": torch.randn(1024, 19)}, [1024])
  with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
    actor(batch)
    sampled = (batch["action_log_prob"] - actor.get_dist(batch).log_prob(batch["action"])).mean()
    loc, scale = head(batch["observation"])
  assert sampled > 1.0
  assert gaussian_kl(batch["loc"], batch["scale"], loc, scale) == 0
  with pytest.raises(ValueError, match="kl_estimate='exact'; allowed values: 'analytic', 'sampled'"):
    PPOConfig(kl_estimate="exact")


def test_the_loss_forward_pass_gives_the_gaussian_of_the_analytic_kl():
  from torchrl.envs.utils import ExplorationType, set_exploration_type
  from torchrl.objectives import ClipPPOLoss
  from agile_rl.objectives.kl import LastGaussian, gaussian_kl
  from agile_rl.objectives.networks import GaussianHead, make_actor_critic
  torch.manual_seed(0)
  actor, critic, _ = make_actor_critic((32, 32), (32, 32), mirror_symmetric=True)
  head = next(m for m in actor.modules() if isinstance(m, GaussianHead))
  batch = TensorDict({"observation": torch.randn(512, 19)}, [512])
  with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
    actor(batch)  # the collecting policy's loc, scale, action, log-prob
  batch["advantage"] = torch.randn(512, 1)
  batch["value_target"] = torch.randn(512, 1)
  for p in head.mlp.parameters():  # a policy that moved since the collection
    p.data.add_(0.05 * torch.randn_like(p))
  current = LastGaussian(head)
  loss = ClipPPOLoss(actor, critic)
  out = loss(batch)
  with torch.no_grad():
    loc, scale = head(batch["observation"])  # the second pass it replaces
  torch.testing.assert_close(current.loc, loc)
  torch.testing.assert_close(current.scale, scale)
  assert not current.loc.requires_grad
  kl = gaussian_kl(batch["loc"], batch["scale"], current.loc, current.scale)
  assert kl > 1e-4 and kl == pytest.approx(
      gaussian_kl(batch["loc"], batch["scale"], loc, scale).item(), rel=1e-5)
  # the collecting policy's Gaussian stays in the batch: the loss works on a copy
  assert not torch.equal(batch["loc"], current.loc)
  (out["loss_objective"] + out["loss_critic"]).backward()  # the graph is intact
  assert next(head.mlp.parameters()).grad is not None
  current.remove()
  head(batch["observation"][:3])
  assert current.loc.shape[0] == 512  # removed: the hook keeps nothing more


def test_one_critic_pass_gives_the_advantages_of_torchrls_two():
  """write_state_values + GAE(value_network=None), as the recipes run them,
  against torchrl's GAE with the value network (two passes) on real flights:
  the shipped policy's, truncated at 700 steps, and a random policy's,
  which crash; rows of 64 steps, two collected batches joined along time."""
  from torchrl.collectors import Collector
  from torchrl.objectives.value import GAE
  from agile_rl import controller_options
  from agile_rl.objectives.networks import make_actor_critic
  from agile_rl.objectives.values import write_state_values
  policy_file = os.path.join(ROOT, "policies", "sync_plus_full_batch.pt")
  torch.manual_seed(0)
  random_actor, critic, _ = make_actor_critic(
      (32, 32), (32, 32), privileged_critic=True, normalize_value=True,
      mirror_symmetric=True)
  def flights(policy, steps, **env_options):
    collector = Collector(make_env(8, reward="sync_through_held", seed=0, **env_options),
                          policy, frames_per_batch=8 * steps // 2,
                          total_frames=8 * steps, auto_register_policy_transforms=False)
    halves = list(collector)  # two consecutive batches, joined as the recipe does
    collector.shutdown()
    return torch.cat(halves, dim=-1)
  hovering = flights(load_policy(policy_file), 768, **controller_options(policy_file))
  crashing = flights(random_actor, 256)
  # rows of 64 steps from step 32 on: one of each straddles the join
  rows = torch.cat([hovering[:, 32 + i * 64:32 + (i + 1) * 64] for i in range(11)]
                   + [crashing[:, 32 + i * 64:32 + (i + 1) * 64] for i in range(3)], 0)
  assert rows["next", "truncated"].sum() >= 8  # step 700 of each hovering flight
  assert rows["next", "terminated"].sum() >= 4
  two_passes = GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False)
  from_values = GAE(gamma=0.99, lmbda=0.95, value_network=None, average_gae=False)
  with torch.no_grad():
    expected = two_passes(rows.clone())
    got = from_values(write_state_values(critic, rows.clone()))
  for key in ("advantage", "value_target", "state_value", ("next", "state_value")):
    torch.testing.assert_close(got[key], expected[key], rtol=1e-6, atol=1e-5)


def test_lr_min_floors_the_adaptive_learning_rate(tmp_path):
  """A KL target no iteration meets divides the rate by 1.5 every update:
  1e-3, then 6.7e-4, then the floor --lr-min 5e-4 and no lower."""
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "2048",
                      "--kl-target", "1e-9", "--lr-min", "5e-4", "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  lrs = [lr for _, lr in logged_scalars(tmp_path, "ppo_sync_s0", "lr")]
  assert lrs == pytest.approx([1e-3 / 1.5, 5e-4, 5e-4, 5e-4])
  result = run_recipe("ppo_sync", tmp_path, "--lr-min", "0.002")
  assert result.returncode == 2
  assert "lr_min=0.002; allowed values: (0, min(lr=0.001, 0.01)]" in result.stderr


def test_adapted_lr_is_rl_games_rule_within_its_floor_and_ceiling():
  config = PPOConfig(kl_target=0.008, lr_min=1e-4)
  assert config.adapted_lr(1e-3, 0.017, 0) == pytest.approx(1e-3 / 1.5)  # > 2x target
  assert config.adapted_lr(1e-3, 0.0039, 0) == pytest.approx(1.5e-3)  # < target / 2
  assert config.adapted_lr(1e-3, 0.008, 0) == 1e-3  # in between: kept
  assert config.adapted_lr(1.2e-4, 1.0, 0) == 1e-4  # the floor
  assert config.adapted_lr(9e-3, 0.0, 0) == 1e-2  # the ceiling, LR_MAX
  assert PPOConfig(kl_target=0.0).adapted_lr(1e-3, 1.0, 0) == 1e-3  # a fixed rate


def test_lr_adapts_after_every_minibatch_with_lr_adapt_every_minibatch(tmp_path):
  """rl-games' "legacy" schedule: a KL target no step meets divides the rate
  at each of an update's 10 minibatches (2 per epoch x 5 epochs), where the
  default divides it once per update; the first minibatch of an update starts
  at KL ~ 0 and may raise it once."""
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "2048",
                      "--kl-target", "1e-9", "--lr-adapt-every", "minibatch",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  lrs = [lr for _, lr in logged_scalars(tmp_path, "ppo_sync_s0", "lr")]
  assert len(lrs) == 4
  assert any(lrs[0] == pytest.approx(1e-3 / 1.5 ** k) for k in (8, 9, 10))
  # later updates: steps of 1.5 from the initial rate or, once it met the
  # floor of 1e-6 (where a step moves the policy by less than the target and
  # the rate rises again), from the floor
  for lr in lrs[1:]:
    steps = [math.log(lr / start) / math.log(1.5) for start in (1e-3, 1e-6)]
    assert any(k == pytest.approx(round(k), abs=1e-6) for k in steps), lr
  result = run_recipe("ppo_sync", tmp_path, "--lr-adapt-every", "minibatch",
                      "--kl-estimate", "sampled")
  assert result.returncode == 2
  assert "lr_adapt_every='minibatch' needs kl_estimate='analytic'" in result.stderr
  result = run_recipe("ppo_sync", tmp_path, "--lr-adapt-every", "epoch")
  assert result.returncode == 2
  assert "lr_adapt_every='epoch'; allowed values: 'update', 'minibatch'" in result.stderr


def test_bounds_loss_is_zero_inside_the_bound_and_pulls_a_mean_back_to_it():
  from agile_rl.objectives.bounds import bounds_loss, share_beyond
  loc = torch.tensor([[0.5, -2.9, 2.0, 0.0], [1.0, -1.0, 2.99, -0.1]], requires_grad=True)
  inside = bounds_loss(loc, 3.0)
  inside.backward()
  assert inside.item() == 0.0 and torch.count_nonzero(loc.grad) == 0
  assert share_beyond(loc.detach(), 3.0) == 0.0
  loc = torch.tensor([[5.0, -4.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], requires_grad=True)
  outside = bounds_loss(loc, 3.0)
  outside.backward()
  # (2^2 + 1^2) / 2 samples; descent moves each mean towards the bound
  assert outside.item() == pytest.approx(2.5)
  assert loc.grad[0, 0] > 0 > loc.grad[0, 1]
  assert torch.count_nonzero(loc.grad[:, 2:]) == 0 and torch.count_nonzero(loc.grad[1]) == 0
  assert share_beyond(loc.detach(), 3.0) == pytest.approx(2 / 8)


def test_recipe_adds_the_bounds_loss_and_logs_the_means_beyond_it(tmp_path):
  """A bound every initial mean exceeds and a heavy weight: the penalty is
  logged and falls as the updates pull the means in; without the weight the
  share beyond the bound is still logged."""
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "2048",
                      "--bounds-loss-coeff", "100", "--action-loc-bound", "1e-4",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  penalties = [value for _, value in logged_scalars(tmp_path, "ppo_sync_s0", "loss_bounds")]
  assert len(penalties) == 4 and penalties[0] > 0
  assert penalties[-1] < 0.5 * penalties[0]
  beyond = logged_scalars(tmp_path, "ppo_sync_s0", "loc_beyond_bound")
  assert len(beyond) == 4 and beyond[0][1] > 0.9
  result = run_recipe("ppo_sync", tmp_path / "off", "--total-frames", "1024",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  assert len(logged_scalars(tmp_path / "off", "ppo_sync_s0", "loc_beyond_bound")) == 2
  assert not os.path.exists(os.path.join(tmp_path, "off", "ppo_sync_s0", "scalars",
                                         "train", "loss_bounds.csv"))
  for flag, value, allowed in (("--bounds-loss-coeff", "-1", ">= 0"),
                               ("--action-loc-bound", "0", "> 0")):
    result = run_recipe("ppo_sync", tmp_path, flag, value)
    assert result.returncode == 2
    name = flag[2:].replace("-", "_")
    assert f"{name}={float(value)!r}; allowed values: {allowed}" in result.stderr


def test_recipe_adapts_the_learning_rate_to_the_scheduled_kl_target(tmp_path):
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "2048",
                      "--kl-target-final", "0.001", "--kl-decay-start", "0",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  targets = logged_scalars(tmp_path, "ppo_sync_s0", "kl_target")
  config = PPOConfig(total_frames=2048, kl_target_final=0.001, kl_decay_start=0)
  assert [t for _, t in targets] == pytest.approx(
      [config.kl_target_at(frames) for frames, _ in targets])
  assert targets[0][1] > targets[-1][1] == pytest.approx(0.001)
  # rl-games' rule against each iteration's own target
  lrs, kls = (logged_scalars(tmp_path, "ppo_sync_s0", scalar) for scalar in ("lr", "kl"))
  for (_, lr_before), (_, lr), (_, kl), (_, target) in zip(
      [[0, 1e-3]] + lrs[:-1], lrs, kls, targets):
    expected = (lr_before / 1.5 if kl > 2 * target else
                lr_before * 1.5 if kl < target / 2 else lr_before)
    assert lr == pytest.approx(min(max(expected, 1e-6), 1e-2))
  # a checkpoint written before the option existed: resuming says it is new
  checkpoint = os.path.join(tmp_path, "ppo_sync_s0", "checkpoint.pt")
  state = load_checkpoint(checkpoint)
  del state["config"]["kl_target_final"], state["config"]["kl_estimate"]
  save_checkpoint(checkpoint, state)
  result = run_recipe("ppo_sync", tmp_path, "--total-frames", "2560",
                      "--kl-target-final", "0.001", "--kl-decay-start", "0",
                      "--logger", "csv", "--resume", checkpoint)
  assert result.returncode == 0, result.stderr[-3000:]
  assert ("resumed with total_frames 2048 -> 2560; kl_target_final (new since "
          "the checkpoint) 0.001; kl_estimate (new since the checkpoint) "
          "'analytic' (its run had 'sampled')") in result.stderr


def test_action_std_min_floors_the_scale_and_stops_its_gradient_there():
  from agile_rl.objectives.networks import GaussianHead, make_actor_critic
  from agile_rl.objectives.policy import build_actor
  stds = torch.tensor([0.1, 0.3, 0.05, 0.5])
  observation = torch.randn(8, 19)
  actor, _, _ = make_actor_critic((32,), (32,), action_std_min=0.2)
  head = next(m for m in actor.modules() if isinstance(m, GaussianHead))
  with torch.no_grad():
    head.log_std.copy_(stds.log())
  _, scale = head(observation)
  torch.testing.assert_close(scale, torch.tensor([0.2, 0.3, 0.2, 0.5]).expand(8, 4))
  scale.sum().backward()
  gradient = head.log_std.grad  # d(8 * exp(log_std)) / d(log_std) where not floored
  assert gradient[0] == 0 and gradient[2] == 0
  torch.testing.assert_close(gradient[[1, 3]], 8 * stds[[1, 3]])
  # without the floor (the default) the scale is exp(log_std), however small
  plain, _, _ = make_actor_critic((32,), (32,))
  plain_head = next(m for m in plain.modules() if isinstance(m, GaussianHead))
  with torch.no_grad():
    plain_head.log_std.copy_(stds.log())
  torch.testing.assert_close(plain_head(observation)[1], stds.expand(8, 4))
  # a policy file's actor is built with its run's floor
  built = build_actor(PPOConfig(action_std_min=0.2))
  assert next(m for m in built.modules() if isinstance(m, GaussianHead)).std_min == 0.2
  for bad in (-0.1, 1.0):
    with pytest.raises(ValueError, match=re.escape(
        f"action_std_min={bad!r}; allowed values: [0, 1) (0: no floor)")):
      PPOConfig(action_std_min=bad)


def test_action_std_min_until_level_lifts_the_floor_where_the_levels_reach_it(tmp_path):
  """--action-std-min-until-level 2.0: the floor (0.3, over a learned std
  of 0.05) holds at levels 1.0 and 1.5 and is gone once the widening to
  the test ranges is done, level 2.0 (promoted here by the patience every
  two 512-step batches, one joined update); bad values are refused before
  the run starts."""
  config = PPOConfig(curriculum="start_state", curriculum_start=0.0,
                     curriculum_widen_to="test", action_std_min=0.1,
                     action_std_min_until_level=1.0)
  assert [config.action_std_min_at(level) for level in (0.0, 0.9, 0.1 * 10, 1.5)] == [
      0.1, 0.1, 0.0, 0.0]
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "4096",
                      "--curriculum-start", "1.0", "--curriculum-step", "0.5",
                      "--curriculum-patience-frames", "600",
                      "--curriculum-widen-to", "test", "--initial-log-std", "-3",
                      "--action-std-min", "0.3", "--action-std-min-until-level", "2.0",
                      "--logger", "csv")
  assert result.returncode == 0, result.stderr[-3000:]
  levels = logged_scalars(tmp_path, "ppo_sync_plus_s0", "curriculum_level")
  assert [level for _, level in levels] == pytest.approx([1.5, 2.0, 2.0, 2.0])
  # each row's std is the one its batch was collected and trained with,
  # before that row's promotion
  stds = [std for _, std in logged_scalars(tmp_path, "ppo_sync_plus_s0", "action_std")]
  assert stds[:2] == pytest.approx([0.3, 0.3])
  assert all(0.03 < std < 0.08 for std in stds[2:]), stds
  for options, message in (
      ({"curriculum": "start_state", "curriculum_start": 0.5, "action_std_min": 0.1,
        "action_std_min_until_level": 0.5},
       "allowed values: 0 (never lifted) or above curriculum_start=0.5"),
      ({"action_std_min": 0.1, "action_std_min_until_level": -1.0},
       "allowed values: 0 (never lifted) or a curriculum level in (0, 2]")):
    with pytest.raises(ValueError, match=re.escape(message)):
      PPOConfig(**options)
  # where the levels never reach it the floor holds throughout, said once
  for options, message in (
      ({"curriculum": "none", "action_std_min": 0.1, "action_std_min_until_level": 1.0},
       "curriculum='none' has no levels"),
      ({"curriculum": "start_state", "curriculum_start": 0.0, "action_std_min": 0.1,
        "action_std_min_until_level": 1.5},  # no widening: the levels end at 1
       "the curriculum's levels end at 1")):
    with pytest.warns(UserWarning, match=re.escape(message)):
      PPOConfig(**options)
  # no floor: nothing to lift, nothing to say (ppo_sync_plus --action-std-min 0)
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    PPOConfig(curriculum="none", action_std_min=0.0, action_std_min_until_level=2.0)
  result = run_recipe("ppo_sync_plus", tmp_path, "--action-std-min-until-level", "2.5")
  assert result.returncode == 2 and "action_std_min_until_level=2.5" in result.stderr


def test_compile_networks_keeps_outputs_gradients_and_state_dicts(tmp_path):
  """--compile-networks compiles the Gaussian head and the critic body in place
  (`nn.Module.compile`): outputs and gradients those of the eager modules to
  float rounding, the forward hook the closed-form KL reads still fires, the
  state dict keys unchanged, so checkpoints and policy files load either way;
  and the recipe trains with it."""
  import copy
  from agile_rl.objectives.kl import LastGaussian
  from agile_rl.objectives.networks import GaussianHead, make_actor_critic
  actor, critic, _ = make_actor_critic((32,), (32,), privileged_critic=True,
                                       normalize_value=True, mirror_symmetric=True)
  eager_actor, eager_critic = copy.deepcopy(actor), copy.deepcopy(critic)
  head = next(m for m in actor.modules() if isinstance(m, GaussianHead))
  keys = (list(actor.state_dict()), list(critic.state_dict()))
  head.compile()
  critic.module.compile()
  assert (list(actor.state_dict()), list(critic.state_dict())) == keys
  last = LastGaussian(head)
  torch.manual_seed(0)
  observation = torch.randn(64, 19)
  privileged = [torch.rand(64, 1), torch.randn(64, 1), torch.randn(64, 1)]
  eager_head = next(m for m in eager_actor.modules() if isinstance(m, GaussianHead))
  for module, reference, inputs in ((head, eager_head, [observation]),
                                    (critic.module, eager_critic.module,
                                     [observation, *privileged])):
    compiled_out, eager_out = module(*inputs), reference(*inputs)
    compiled_out = compiled_out if isinstance(compiled_out, tuple) else (compiled_out,)
    eager_out = eager_out if isinstance(eager_out, tuple) else (eager_out,)
    for a, b in zip(compiled_out, eager_out):
      torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    sum(out.square().sum() for out in compiled_out).backward()
    sum(out.square().sum() for out in eager_out).backward()
    for (name, a), b in zip(module.named_parameters(), reference.parameters()):
      torch.testing.assert_close(a.grad, b.grad, rtol=1e-4, atol=1e-6, msg=name)
  assert last.loc is not None and last.loc.shape == (64, 4)
  # the recipe with the option: one iteration, a checkpoint that loads as any
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "512",
                      "--logger", "csv", "--compile-networks", "true")
  assert result.returncode == 0, result.stderr[-3000:]
  checkpoint = os.path.join(tmp_path, "ppo_sync_plus_s0", "checkpoint.pt")
  assert load_checkpoint(checkpoint)["config"]["compile_networks"] is True
  policy = load_policy(checkpoint)
  assert policy(TensorDict({"observation": torch.zeros(19)}))["action"].shape == (4,)


def test_a_run_with_the_gate_hidden_after_passage_records_it_for_its_policy(tmp_path):
  """--hide-gate-after-passage trains on the hidden observation and the
  checkpoint says so: `controller_options` (which the evaluator flies a
  policy with) carries it; a policy trained without it has no such key."""
  from agile_rl import controller_options
  result = run_recipe("ppo_sync_plus", tmp_path, "--total-frames", "512",
                      "--logger", "csv", "--hide-gate-after-passage", "true")
  assert result.returncode == 0, result.stderr[-3000:]
  checkpoint = os.path.join(tmp_path, "ppo_sync_plus_s0", "checkpoint.pt")
  assert controller_options(checkpoint)["hide_gate_after_passage"] is True
  assert load_policy(checkpoint).controller_options["hide_gate_after_passage"] is True
  plain = os.path.join(ROOT, "policies", "sync_plus_std_floor.pt")
  assert "hide_gate_after_passage" not in controller_options(plain)


def replay_rollback(*args):
  result = subprocess.run([sys.executable, os.path.join(RECIPES, "replay_rollback.py"),
                           *args], capture_output=True, text=True, timeout=300)
  return result


def test_replayed_windows_of_36b_give_37as_rollback_frame():
  """The replay runs 36b's logged windows (seed 1, no rollback) through the
  recipe's own curriculum and rule: its first rollback falls on the frame at
  which 37a (the same run with the rule, the same floats until then) rolled
  back, and a run the rule never touched (36a) reports how far it stayed."""
  curves = os.path.join(ROOT, "results", "curves")
  result = replay_rollback("--curves", os.path.join(curves, "bounds_s1"), "--",
                           "--curriculum-rollback-below", "0.5")
  assert result.returncode == 0, result.stderr[-3000:]
  replayed = json.loads(result.stdout)
  fired = [frames for frames, count in logged_scalars(curves, "rollback_s1", "rollbacks")
           if count > 0]
  assert replayed["first_rollback_at_frames"] == fired[0] == 6062080
  assert replayed["level"] == 0.3
  result = replay_rollback("--curves", os.path.join(curves, "bounds_s0"), "--",
                           "--curriculum-rollback-below", "0.5")
  replayed = json.loads(result.stdout)
  assert replayed["first_rollback_at_frames"] is None
  assert replayed["replayed_to_frames"] == 65536000
  assert 0.5 <= replayed["lowest_window_to_best_ratio"]["ratio"] < 1


def test_replay_names_wrong_flags_and_missing_logs(tmp_path):
  curves = os.path.join(ROOT, "results", "curves")
  result = replay_rollback("--curves", os.path.join(curves, "bounds_s1"))
  assert result.returncode != 0 and "--curriculum-rollback-below" in result.stderr
  result = replay_rollback("--curves", str(tmp_path), "--",
                           "--curriculum-rollback-below", "0.5")
  assert result.returncode != 0 and "--curves" in result.stderr
  # a run with other curriculum settings: the replayed levels leave the logged ones
  result = replay_rollback("--curves", os.path.join(curves, "bounds_s1"), "--",
                           "--curriculum-rollback-below", "0.5",
                           "--curriculum-promote-at", "0.9")
  assert result.returncode == 0, result.stderr[-3000:]
  assert "mismatch_at_frames" in json.loads(result.stdout)


def level_outcomes(*args):
  return subprocess.run([sys.executable, os.path.join(RECIPES, "level_outcomes.py"), *args],
                        capture_output=True, text=True, timeout=300,
                        env={**os.environ, "MUJOCO_GL": "disable"})


def test_level_outcomes_of_a_trained_policy_at_the_still_gate():
  """recipes/level_outcomes.py on a committed policy (99.78 % on the train
  ranges): at level 0 with the gate hanging still it flies through, the
  row's shares add up to 100 %, and out-of-range levels and angles are
  refused before any episode runs."""
  policy = os.path.join(ROOT, "policies", "sync_plus_rollback_s1.pt")
  result = level_outcomes("--level", "0", "--gate-angle", "0", "0", "--episodes", "16",
                          "--checkpoints", policy)
  assert result.returncode == 0, result.stderr[-3000:]
  row = next(line for line in result.stdout.splitlines() if line.startswith(f"| {policy}"))
  success, crashed, not_passed = (float(cell.strip().rstrip("%"))
                                  for cell in row.split("|")[2:5])
  assert success + crashed + not_passed == pytest.approx(100.0, abs=0.2)
  assert success >= 90.0
  result = level_outcomes("--level", "3", "--gate-angle", "0", "10", "--checkpoints", policy)
  assert result.returncode != 0 and "--level 3; allowed values: [0, 2]" in result.stderr
  result = level_outcomes("--level", "0.4", "--gate-angle", "36", "18", "--checkpoints", policy)
  assert result.returncode != 0 and "--gate-angle 36 18; allowed" in result.stderr


def outcome_advantages(*args):
  return subprocess.run([sys.executable, os.path.join(RECIPES, "outcome_advantages.py"), *args],
                        capture_output=True, text=True, timeout=300,
                        env={**os.environ, "MUJOCO_GL": "disable"})


def test_outcome_advantages_of_a_trained_checkpoint_at_the_still_gate():
  """recipes/outcome_advantages.py on a committed training checkpoint (the
  99.78 % run's): at the train ranges with the gate hanging still its
  sampled actions mostly fly through, the classes' shares add up to 100 %,
  each class's per-term returns add up to its G0, and a policy file (no
  critic) and a ghost-gate level are refused before any episode runs."""
  checkpoint = os.path.join(ROOT, "results", "checkpoints", "rollback_s1_53M.pt")
  result = outcome_advantages("--level", "1", "--gate-angle", "0", "0", "--sims", "16",
                              "--checkpoints", checkpoint)
  assert result.returncode == 0, result.stderr[-3000:]
  header = next(line for line in result.stdout.splitlines() if line.startswith("| class"))
  columns = [cell.strip() for cell in header.strip("|").split("|")]
  rows = {}
  for line in result.stdout.splitlines():
    cells = [cell.strip() for cell in line.strip("|").split("|")]
    if line.startswith("| ") and cells[0] in ("success", "off-centre passage", "passed, crashed",
                                             "gate contact", "other crash", "no passage"):
      rows[cells[0]] = cells
  assert len(rows) == 6
  shares = {name: float(cells[1].rstrip("%")) for name, cells in rows.items()}
  assert sum(shares.values()) == pytest.approx(100.0, abs=0.2)
  assert shares["success"] >= 50.0
  terms = columns[7:]
  assert terms, header
  for name, cells in rows.items():
    if shares[name] > 0:
      g0 = float(cells[columns.index("G0")])
      assert sum(float(cells[columns.index(term)]) for term in terms) == pytest.approx(
          g0, abs=0.05 * len(terms) + 0.1)
  policy = os.path.join(ROOT, "policies", "sync_plus_rollback_s1.pt")
  result = outcome_advantages("--level", "1", "--checkpoints", policy)
  assert result.returncode != 0 and "--checkpoints:" in result.stderr
  assert "level" not in result.stdout  # refused before any episode
  result = outcome_advantages("--level", "0", "--checkpoints", checkpoint)
  assert result.returncode != 0 and "--level 0; allowed values: (0, 2]" in result.stderr


def test_min_stay_frames_round_up_to_collected_batches():
  sys.path.insert(0, RECIPES)
  from ppo import make_curriculum
  config = PPOConfig(curriculum="start_state", num_envs=16, horizon=32,
                     minibatch_size=128,
                     curriculum_patience_frames=2000,
                     curriculum_min_stay_frames=600,
                     curriculum_min_stay_levels=(0.7, 1.1))
  curriculum = make_curriculum(config)  # 600 steps of 512-step batches: 2
  assert (curriculum.min_stay, curriculum.patience) == (2, 4)
  assert curriculum.min_stay_levels == (0.7, 1.1)
  assert make_curriculum(PPOConfig(curriculum="start_state")).min_stay == 0
