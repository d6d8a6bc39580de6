"""The evaluator against known behaviour, its statistics, files, figures and videos."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from PIL import Image

from agile_rl import controller_options, load_policy
from agile_rl.envs.initial_state import StartRanges
from agile_rl.evaluation import (FlyToPoint, load_evaluation, markdown_table,
                                 run_episodes, summarize, wilson_interval,
                                 write_evaluation)
from agile_rl.evaluation.crossings import first_crossings
from agile_rl.evaluation.figures import seeds_on_common_steps
from agile_rl.transforms.episode import CRASHED, NOT_PASSED, SUCCESS

RECIPES = os.path.join(os.path.dirname(__file__), os.pardir, "recipes")
# The gate hangs still (theta0 = 0, ring centre at (2, 0, 3)); the drone
# starts level at rest 3 m before it, on the line to the target (4, 0, 3).
STILL_GATE_IN_LINE = StartRanges(gate_angle=(0.0, 0.0), drone_x=(-1.0, -1.0),
                                 drone_y=(0.0, 0.0), drone_z=(0.0, 0.0))
# The same, 0.9 m higher: the straight line at z = 3.9 m meets the bar.
STILL_GATE_BAR_HEIGHT = StartRanges(gate_angle=(0.0, 0.0), drone_x=(-1.0, -1.0),
                                    drone_y=(0.0, 0.0), drone_z=(0.9, 0.9))


def recipe(name, *args, mujoco_gl="disable", cwd=None):
  env = dict(os.environ, MUJOCO_GL=mujoco_gl, WANDB_MODE="offline", WANDB_SILENT="true")
  return subprocess.run([sys.executable, os.path.join(os.path.abspath(RECIPES), f"{name}.py"),
                         *map(str, args)], env=env, capture_output=True, text=True,
                        timeout=600, cwd=cwd)


def test_counts_add_up_and_random_policy_crashes():
  result = run_episodes("random", 45, ranges="train", seed=3, num_envs=16)
  episodes = result["episodes"]
  assert all(len(values) == 45 for values in episodes.values())
  # 45 episodes over 16 simulations: 13 run three, 3 run two.
  counts = np.bincount(episodes["simulation"], minlength=16)
  assert sorted(counts.tolist()) == [2] * 3 + [3] * 13
  summary = summarize(episodes)
  assert sum(summary[k]["count"] for k in ("success", "crashed", "not_passed")) == 45
  assert summary["crashed"]["rate"] >= 0.95
  assert (episodes["step_count"][episodes["outcome"] == CRASHED] < 700).all()
  # random rates flip the drone, drop it or fling it away, not into the gate;
  # only crashes have a cause
  crashed = episodes["outcome"] == CRASHED
  assert np.isin(episodes["crash_cause"][crashed], [2, 3, 4]).all()
  assert (episodes["crash_cause"][~crashed] == 0).all()
  assert sum(summary["crash_causes"].values()) == summary["crashed"]["count"]
  assert "crashes: gate contact 0, flipped" in markdown_table(summary)


def test_an_evaluation_leaves_the_callers_random_stream_alone():
  """A training run evaluates between its updates; the evaluation seeds torch's
  stream for its own draws, and the run's next draws must not depend on it."""
  torch.manual_seed(11)
  expected = torch.rand(5)
  torch.manual_seed(11)
  first = run_episodes("random", 4, seed=3, num_envs=4)
  assert torch.equal(torch.rand(5), expected)
  second = run_episodes("random", 4, seed=3, num_envs=4)  # its own draws: the same
  for field in ("start_gate_angle", "step_count", "outcome"):
    assert np.array_equal(first["episodes"][field], second["episodes"][field])


def test_scripted_flight_through_a_still_gate_succeeds():
  result = run_episodes(FlyToPoint((4.0, 0.0, 3.0)), 4, ranges=STILL_GATE_IN_LINE,
                        num_envs=4, trajectories=2)
  episodes = result["episodes"]
  assert (episodes["outcome"] == SUCCESS).all()
  assert episodes["traversed_strict"].all() and episodes["strict_success"].all()
  assert (episodes["step_count"] == 700).all()
  assert (episodes["closest_gate_distance"] < 0.05).all()
  assert (episodes["final_distance"] < 0.05).all()
  assert (episodes["crash_cause"] == 0).all()
  # straight through a still ring: no sideways velocity relative to it
  assert (episodes["traversal_mismatch"] < 0.05).all()
  assert (episodes["traversal_lead"] == 0).all()  # a still ring has no sides
  assert (episodes["crossing_miss"] < 0.05).all()
  assert summarize(episodes)["gate_plane_crossings"] == {
      "within_bonus_radius": 4, "inside_ring": 0, "beside_ring": 0, "never": 0}
  np.testing.assert_allclose(episodes["start_drone_position"], [[-1.0, 0.0, 3.0]] * 4,
                             atol=1e-6)
  # The traversal step is where the recorded path passes x = 2 m.
  path = result["trajectories"]["drone_position"][0]
  step = int(episodes["traversal_step"][0])
  assert abs(path[step - 1, 0] - 2.0) <= 0.1
  assert np.isfinite(path).all()  # a full episode: no blank steps


def test_scripted_flight_into_the_bar_crashes():
  result = run_episodes(FlyToPoint((4.0, 0.0, 3.9)), 2, ranges=STILL_GATE_BAR_HEIGHT,
                        num_envs=2, trajectories=1)
  episodes = result["episodes"]
  assert (episodes["outcome"] == CRASHED).all()
  assert not episodes["traversed"].any()
  assert (episodes["crash_cause"] == 1).all()  # gate contact
  assert not (episodes["crossing_miss"] < 0.205).any()  # not through the ring
  assert np.isnan(episodes["traversal_mismatch"]).all()
  assert np.isfinite(episodes["final_mismatch"]).all()
  assert summarize(episodes)["median_gate_contact_mismatch"] == pytest.approx(
      float(np.median(episodes["final_mismatch"])))
  crash = int(episodes["step_count"][0])
  path = result["trajectories"]["drone_position"][0]
  assert 1.7 < path[crash - 1, 0] < 2.1  # at the bar's plane, x = 2 m
  assert np.isnan(path[crash:]).all() and np.isfinite(path[:crash]).all()


def test_flight_through_the_ring_off_its_centre_is_not_a_traversal():
  """0.15 m above the centre of a still ring: through the opening (0.205 m
  before the drone's sphere touches the tube), outside the bonus sphere."""
  ranges = StartRanges(gate_angle=(0.0, 0.0), drone_x=(-1.0, -1.0),
                       drone_y=(0.0, 0.0), drone_z=(0.15, 0.15))
  episodes = run_episodes(FlyToPoint((4.0, 0.0, 3.15)), 2, ranges=ranges,
                          num_envs=2)["episodes"]
  assert (episodes["outcome"] == NOT_PASSED).all()
  assert episodes["traversed_strict"].all() and not episodes["traversed"].any()
  np.testing.assert_allclose(episodes["crossing_miss"], 0.15, atol=0.02)
  summary = summarize(episodes)
  assert summary["gate_plane_crossings"]["inside_ring"] == 2
  assert "elsewhere inside the ring 2, beside it 0, never 0" in markdown_table(summary)


# The gate released from theta0 = 0.3 rad: ring centre at (2, 0.443, 3.067) m.
SWING_START = (0.3, 1.5 * np.sin(0.3), 4.5 - 1.5 * np.cos(0.3) - 3.0)


@pytest.mark.parametrize("hover_at, side", [
    ((2.0, 0.0, 3.0), "ahead_of_ring"),  # in the ring's path: its leading side comes
    ((2.0, SWING_START[1], 3.0 + SWING_START[2]), "behind_ring"),  # inside it: it swings away
])
def test_gate_contacts_are_told_by_the_side_of_the_ring(hover_at, side):
  """A drone that holds a point in the gate plane is swept by the ring; the
  evaluator names the side of the moving ring that hit it."""
  angle, _, _ = SWING_START
  ranges = StartRanges(gate_angle=(angle, angle), drone_x=(2.0, 2.0),
                       drone_y=(hover_at[1],) * 2, drone_z=(hover_at[2] - 3.0,) * 2)
  episodes = run_episodes(FlyToPoint(hover_at), 2, ranges=ranges, num_envs=2)["episodes"]
  assert (episodes["crash_cause"] == 1).all()
  assert (episodes["step_count"] < 60).all()  # within a second of the release
  lead = episodes["final_lead"]
  assert (lead > 0.1).all() if side == "ahead_of_ring" else (lead < -0.1).all()
  summary = summarize(episodes)
  assert summary[f"gate_contacts_{side}"] == 2
  behind = summary["gate_contacts_behind_ring"]
  assert f"trailing side (drone behind the moving ring) {behind}, leading side " \
      f"{2 - behind}" in markdown_table(summary)


def test_wilson_interval():
  low, high = wilson_interval(0, 10)
  assert low == 0 and high == pytest.approx(0.2775, abs=1e-4)
  low, high = wilson_interval(5, 10)
  assert (low, high) == pytest.approx((0.2366, 0.7634), abs=1e-4)
  low, high = wilson_interval(4876, 5000)  # the thesis's 97.52 %
  assert low < 0.9752 < high and high - low < 0.01
  with pytest.raises(ValueError, match="count"):
    wilson_interval(11, 10)


def test_evaluation_files_round_trip(tmp_path):
  result = run_episodes(FlyToPoint((4.0, 0.0, 3.0)), 3, ranges=STILL_GATE_IN_LINE,
                        num_envs=3, trajectories=1)
  summary = summarize(result["episodes"])
  json_path, table_path = write_evaluation(
      tmp_path, result, summary, {"policy": "fly", "ranges": "train", "thesis_policy": "sync"})
  loaded = load_evaluation(json_path)
  assert loaded["summary"]["success"]["count"] == 3
  np.testing.assert_array_equal(loaded["episodes"]["outcome"], result["episodes"]["outcome"])
  # NaN (an episode that never crossed the plane) is written as null and read back
  never = dict(result["episodes"], crossing_miss=np.array([np.nan, 0.02, 0.03]))
  write_evaluation(tmp_path / "never", dict(result, episodes=never), summarize(never), {})
  reloaded = load_evaluation(tmp_path / "never" / "evaluation.json.gz")["episodes"]
  assert reloaded["crossing_miss"].dtype == float and np.isnan(reloaded["crossing_miss"][0])
  assert summarize(reloaded)["gate_plane_crossings"]["never"] == 1
  assert loaded["trajectories"]["drone_position"].shape == (1, 700, 3)
  table = open(table_path).read()
  assert "| success | 3 | 100.00 |" in table and "97.52" in table
  # header, rule, four rows; no crashes line; the relative velocity at
  # traversals; where the gate plane was crossed
  lines = markdown_table(summary).splitlines()
  assert len(lines) == 10 and not any(line.startswith("crashes") for line in lines)
  assert lines[-3].startswith("sideways velocity relative to the ring, median: at traversals")
  assert lines[-1] == ("first crossing of the gate plane: within the bonus radius "
                       "(0.1 m) 3, elsewhere inside the ring 0, beside it 0, never 0")


def test_bad_arguments_are_named():
  with pytest.raises(ValueError, match="episodes"):
    run_episodes("random", 0)
  with pytest.raises(ValueError, match="policy"):
    run_episodes("scripted", 4)
  with pytest.raises(ValueError, match="ranges"):
    run_episodes("random", 4, ranges="wide")
  result = recipe("evaluate", "--policy", "random", "--episodes", "0")
  assert result.returncode != 0 and "--episodes=0" in result.stderr
  result = recipe("evaluate", "--checkpoint", "missing.pt", "--episodes", "2")
  assert result.returncode != 0 and "missing.pt" in result.stderr


def test_first_crossings_interpolates_the_gate_plane():
  """A path 0.2 m/step in x through the plane x = 2 between steps 1 and 2,
  drifting in y; a second path that never reaches the plane."""
  steps = 4
  drone = np.full((2, steps, 3), np.nan)
  drone[0] = [[1.5, 0.0, 3.0], [1.9, 0.1, 3.0], [2.1, 0.3, 2.9], [2.3, 0.5, 2.8]]
  drone[1, :3] = [[0.0, 0.0, 3.0], [0.5, 0.0, 3.0], [1.0, 0.0, 3.0]]  # then ended
  gate = np.tile([2.0, 0.05, 3.0], (2, steps, 1))
  quaternion = [np.cos(np.pi / 12), 0.0, 0.0, np.sin(np.pi / 12)]  # heading 30 deg
  qpos = np.zeros((2, steps, 8))
  qpos[..., 3:7] = quaternion
  offsets, headings = first_crossings(
      {"drone_position": drone, "gate_position": gate, "qpos": qpos})
  np.testing.assert_allclose(offsets[0], [0.15, -0.05], atol=1e-12)  # halfway
  np.testing.assert_allclose(headings[0], 30.0, atol=1e-9)
  assert np.isnan(offsets[1]).all() and np.isnan(headings[1])


def test_straight_flight_crosses_a_still_ring_at_its_centre():
  result = run_episodes(FlyToPoint((4.0, 0.0, 3.0)), 2, ranges=STILL_GATE_IN_LINE,
                        num_envs=2, trajectories=2)
  offsets, headings = first_crossings(result["trajectories"])
  assert np.abs(offsets).max() < 0.02 and np.abs(headings).max() < 1.0


def test_crossings_recipe_prints_its_table():
  result = recipe("crossings", "--checkpoint", os.path.join(RECIPES, os.pardir, "policies",
                                                          "sync_plus.pt"),
                  "--gate-angle", 15, "--episodes", 12, "--bins", 2)
  assert result.returncode == 0, result.stderr[-3000:]
  rows = [line for line in result.stdout.splitlines() if " … " in line]
  assert len(rows) == 3  # two bins and all
  assert sum(int(row.split("|")[2]) for row in rows[:2]) == 12
  bad = recipe("crossings", "--checkpoint", "x.pt", "--gate-angle", 120)
  assert bad.returncode != 0 and "--gate-angle=120.0; allowed values: 0 to 90" in bad.stderr


def test_passage_precision_recipe_agrees_with_the_evaluation_summary():
  """Read from a committed 5000-episode evaluation: the |θ0| bins hold every
  episode once, the success rate is the summary's, near misses are not-passed
  episodes."""
  folder = os.path.join(RECIPES, os.pardir, "results", "avg_s1_averaged_train")
  result = recipe("passage_precision", os.path.join(folder, "evaluation.json.gz"),
                  "--bin-width", 30)
  assert result.returncode == 0, result.stderr[-3000:]
  rows = [line.split("|") for line in result.stdout.splitlines()
          if line.startswith("| ") and "–" in line.split("|")[1]]
  assert [row[1].strip() for row in rows] == ["0–30", "30–60", "60–90", "0–90"]
  counts = [int(row[2]) for row in rows]
  assert sum(counts[:3]) == counts[3] == 5000
  with open(os.path.join(folder, "summary.json")) as file:
    summary = json.load(file)["summary"]
  assert float(rows[3][3]) == pytest.approx(100 * summary["success"]["rate"], abs=0.05)
  for row in rows:
    assert int(row[6].split("(")[0]) <= int(row[5])  # near misses among the not passed
  bad = recipe("passage_precision", "nowhere.json.gz")
  assert bad.returncode != 0 and "nowhere.json.gz: no such file" in bad.stderr
  bad = recipe("passage_precision", os.path.join(folder, "evaluation.json.gz"),
               "--bin-width", 0)
  assert bad.returncode != 0 and "--bin-width=0.0; allowed values: (0, 90]" in bad.stderr


def test_a_loaded_policy_flies_with_its_own_controller():
  """run_episodes without controller options flies a `load_policy` policy
  with the controller it was trained with (sync_plus: no D term), not
  SPEC's: the same episodes as with them given, others than SPEC's."""
  path = os.path.join(RECIPES, os.pardir, "policies", "sync_plus.pt")
  policy = load_policy(path)
  assert policy.controller_options == controller_options(path)
  assert controller_options(path)["rate_d_gains"] != (1.0, 1.0, 1.0)
  returns = lambda **options: run_episodes(policy, 8, num_envs=8, **options)["episodes"]["return"]
  np.testing.assert_array_equal(returns(), returns(**controller_options(path)))
  assert not np.array_equal(returns(), returns(rate_d_gains=(1.0, 1.0, 1.0)))


def test_crash_phases_recipe_prints_every_ending():
  result = recipe("crash_phases", "--checkpoint", os.path.join(RECIPES, os.pardir, "policies",
                                                             "sync_plus.pt"),
                  "--gate-angle", 60, 90, "--episodes", 12)
  assert result.returncode == 0, result.stderr[-3000:]
  rows = [line.split("|") for line in result.stdout.splitlines() if line.startswith("| ")][2:]
  first = {row[1].strip(): float(row[2].strip(" %")) for row in rows}
  assert list(first) == ["gate contact", "flipped", "other crashes", "success"]
  assert sum(first.values()) <= 100.0 + 1e-6  # not passed is the rest
  for row in rows:  # three rows (30, 10, 0 steps before) per ending that happened
    assert row[3].strip() in ("30", "10", "0", "–")
  bad = recipe("crash_phases", "--checkpoint", "x.pt", "--gate-angle", 50, 20)
  assert bad.returncode != 0 and "--gate-angle=50 20; allowed values" in bad.stderr


def test_seed_band_ends_where_the_shortest_seed_stops():
  finished = (np.array([0.0, 10.0, 20.0, 30.0, 40.0]), np.array([0.0, 0.1, 0.2, 0.3, 0.4]))
  stopped = (np.array([0.0, 15.0, 25.0]), np.array([0.5, 0.5, 0.9]))
  steps, values = seeds_on_common_steps([stopped, finished])
  # the longest seed's steps, cut where the stopped seed ends (25): its last
  # value is not held over the finished seed's 30 and 40
  np.testing.assert_array_equal(steps, [0.0, 10.0, 20.0])
  np.testing.assert_allclose(values[0], [0.5, 0.5, 0.5 + 0.4 * 5 / 10])
  np.testing.assert_allclose(values[1], [0.0, 0.1, 0.2])


def test_evaluate_recipe_and_plots_from_a_tiny_run(tmp_path):
  tiny = ["--num-envs", "32", "--horizon", "16", "--minibatch-size", "256",
          "--eval-every", "2", "--eval-episodes", "8", "--total-frames", "2048",
          "--run-dir", tmp_path / "runs", "--rate-d-gains", 0, 0.5, 0,
          "--average-actor-last", 0.5]  # its evaluations drawn dashed
  assert recipe("ppo_sync", *tiny).returncode == 0
  run = tmp_path / "runs" / "ppo_sync_s0"
  assert os.path.isfile(run / "scalars" / "eval_averaged" / "success_rate.csv")
  out = tmp_path / "results" / "sync_train"
  result = recipe("evaluate", "--checkpoint", run / "checkpoint.pt", "--episodes", 40,
                  "--num-envs", 20, "--trajectories", 4, "--out", out)
  assert result.returncode == 0, result.stderr[-3000:]
  assert "| crashed |" in result.stdout
  saved = json.load(open(out / "summary.json"))
  summary = saved["summary"]
  assert sum(summary[k]["count"] for k in ("success", "crashed", "not_passed")) == 40
  # evaluated with the controller it was trained with
  assert saved["metadata"]["rate_d_gains"] == [0.0, 0.5, 0.0]
  assert saved["metadata"]["rate_loop"] == "control"
  assert controller_options(run / "checkpoint.pt") == {
      "rate_loop": "control", "rate_d_gains": (0.0, 0.5, 0.0), "yaw_rate_max": 3.0}

  figures = tmp_path / "figures"
  result = recipe("plots", "--runs", run, "--evaluations", out / "evaluation.json.gz",
                  "--out", figures)
  assert result.returncode == 0, result.stderr[-3000:]
  names = sorted(os.listdir(figures))
  assert names == ["learning_curves.png", "sync_train_heatmaps.png",
                   "sync_train_positions.png", "sync_train_trajectories.png"]
  for name in names:
    pixels = np.asarray(Image.open(figures / name).convert("L"), dtype=float)
    assert pixels.shape[0] > 200 and pixels.std() > 5  # drawn, not blank


def _rendering_available():
  probe = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); "
           "mujoco.Renderer(m, 8, 8).close()")
  env = dict(os.environ, MUJOCO_GL="egl")
  return subprocess.run([sys.executable, "-c", probe], env=env,
                        capture_output=True).returncode == 0


@pytest.mark.skipif(not _rendering_available(), reason="no EGL back end to render with")
def test_video_of_a_scripted_episode(tmp_path):
  script = f"""
import numpy as np
from agile_rl.envs.initial_state import StartRanges
from agile_rl.evaluation import FlyToPoint, run_episodes
from agile_rl.evaluation.video import render_trajectories, write_gif
result = run_episodes(FlyToPoint((4.0, 0.0, 3.0)), 1, ranges={STILL_GATE_IN_LINE!r},
                      num_envs=1, trajectories=1)
frames = render_trajectories(result["trajectories"]["qpos"][:, :120], every=10,
                             width=96, height=72)
assert frames.shape == (12, 72, 96, 3), frames.shape
assert frames.std() > 5 and np.abs(frames[0].astype(int) - frames[-1]).max() > 0
write_gif(frames, {str(tmp_path / "clip.gif")!r})
"""
  env = dict(os.environ, MUJOCO_GL="egl")
  result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=300)
  assert result.returncode == 0, result.stderr[-3000:]
  clip = Image.open(tmp_path / "clip.gif")
  assert clip.n_frames == 12


@pytest.mark.skipif(not _rendering_available(), reason="no EGL back end to render with")
def test_training_logs_an_evaluation_clip_to_wandb(tmp_path):
  result = recipe("ppo_sync", "--num-envs", 32, "--horizon", 16, "--minibatch-size", 256,
                  "--eval-every", 2, "--eval-episodes", 4, "--eval-video-every", 1,
                  "--total-frames", 1024, "--run-dir", tmp_path, mujoco_gl="egl")
  assert result.returncode == 0, result.stderr[-3000:]
  clip = tmp_path / "ppo_sync_s0" / "videos" / "eval_1024.gif"
  assert Image.open(clip).n_frames > 1
  media = list((tmp_path / "ppo_sync_s0" / "wandb").glob("offline-run-*/files/media/videos/eval/*.gif"))
  assert len(media) == 1


def test_hiding_the_gate_after_the_passage_holds_the_hover():
  """Run 27a's committed policy follows the swinging ring after its passage
  (ending ~0.8 m from the target after swings of 45-55 degrees); shown a
  still ring once through, the same policy hovers at the target, and its
  passages are the same (the observation changes only behind the plane)."""
  import dataclasses
  from agile_rl.envs.initial_state import RANGES
  path = os.path.join(RECIPES, os.pardir, "policies", "sync_plus_std_floor.pt")
  policy = load_policy(path)
  assert "hide_gate_after_passage" not in policy.controller_options  # trained without
  ranges = dataclasses.replace(RANGES["train"], gate_angle=tuple(np.radians([45, 55])))
  flown = {hide: run_episodes(policy, 16, ranges=ranges, num_envs=16,
                              hide_gate_after_passage=hide)["episodes"]
           for hide in (False, True)}
  np.testing.assert_array_equal(flown[False]["traversal_step"], flown[True]["traversal_step"])
  passed = flown[True]["outcome"] == SUCCESS
  assert passed.sum() >= 12
  assert np.median(flown[False]["final_distance"][passed]) > 0.4
  assert np.median(flown[True]["final_distance"][passed]) < 0.2
