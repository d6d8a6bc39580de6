"""The benchmark suite runs from its command line and prints its JSON (tiny sizes:
the figures themselves are measured by running it, never asserted in tests)."""

import json
import os
import subprocess
import sys

import pytest

TINY = {
    "env": ["--num-envs", "16", "--nthread", "1", "--workers", "2", "--rounds", "1",
            "--seconds", "0.2"],
    "scaling": ["--num-envs", "8", "32", "--nthread", "1", "2", "--workers", "1",
                "--rounds", "1", "--seconds", "0.2"],
    "collect": ["--num-envs", "16", "--horizon", "4", "--nthread", "1",
                "--torch-threads", "1", "--rounds", "2", "--batches", "1"],
    "update": ["--num-envs", "16", "--horizon", "8", "--minibatch-size", "64",
               "--iterations", "2", "--rounds", "1", "--variants", "ppo_sync",
               "ppo_sync_bf16", "ppo_sync_plus", "ppo_sync_plus_bf16"],  # compiling: test_ppo
    "train": ["--num-envs", "16", "--minibatch-size", "64", "--frames", "1024",
              "--eval-every", "1", "--eval-episodes", "8"],
}
FIGURES = {
    "env": ["a_parallel_composer_steps_per_s", "b_batched_steps_per_s",
            "c_raw_batch_steps_per_s", "d_make_env_sync_steps_per_s"],
    "scaling": ["worst_growth_per_doubling", "batched_over_naive_best"],
    "collect": ["random_steps_per_s", "thesis_steps_per_s", "small_steps_per_s"],
    "update": ["ppo_sync_update_samples_per_s", "ppo_sync_plus_update_samples_per_s",
               "ppo_sync_update_share", "ppo_sync_plus_update_share",
               "ppo_sync_bf16_update_samples_per_s", "ppo_sync_bf16_over_float32",
               "ppo_sync_plus_bf16_over_float32"],
    "train": ["frames_budget"],
}


@pytest.mark.parametrize("name", sorted(TINY))
def test_benchmark_prints_its_json(name):
  env = dict(os.environ, MUJOCO_GL="disable")
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", name, *TINY[name]],
                       env=env, capture_output=True, text=True, timeout=600)
  assert out.returncode == 0, out.stderr[-2000:]
  result = json.loads(out.stdout)
  assert result["benchmark"] == name
  for key in FIGURES[name]:
    assert result[key] > 0, key
  if name == "scaling":  # every kind at every size and thread count, measured
    rows = {(row["kind"], row["num_envs"], row["nthread"]): row for row in result["table"]}
    assert set(rows) == {(kind, n, t) for kind in ("batched", "make_env", "raw")
                         for n in (8, 32) for t in (1, 2)}
    assert all(row["steps_per_s"] > 0 and row["ms_per_step"] > 0 for row in rows.values())
    assert len(result["time_per_step_growth_per_doubling"]) == 3 * 2
    assert result["naive_parallel_composer_steps_per_s"]["1"] > 0
  if name == "train":  # a random start reaches no threshold in 1024 steps
    for configuration in ("thesis", "default"):
      run = result[configuration]
      assert run["frames"] >= 1024 and run["evaluations"] >= 1
      assert run["frames_to_90"] is None and run["seconds_to_90"] is None
      assert 0 <= run["best_success"] <= 1


def test_the_suite_lists_its_benchmarks():
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", "--help"],
                       capture_output=True, text=True, timeout=120)
  assert out.returncode == 0, out.stderr[-2000:]  # the summaries' "%" once broke it
  for name in ("env", "scaling", "collect", "update", "train", "all"):
    assert f"    {name} " in out.stdout, name


def test_unknown_benchmark_is_refused():
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", "fast"],
                       capture_output=True, text=True, timeout=120)
  assert out.returncode == 2
  assert "invalid choice: 'fast'" in out.stderr and "'collect'" in out.stderr


@pytest.mark.parametrize("flags, message", [
    (["--num-envs", "1024", "256"], "--num-envs 1024 256: allowed values: distinct numbers"),
    (["--nthread", "0"], "--nthread 0: allowed values: integers >= 1"),
])
def test_scaling_benchmark_refuses_bad_sizes_before_building(flags, message):
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", "scaling", *flags],
                       capture_output=True, text=True, timeout=120)
  assert out.returncode == 1
  assert message in out.stderr


def test_update_benchmark_refuses_an_unknown_variant():
  out = subprocess.run([sys.executable, "-m", "agile_rl.bench", "update",
                        "--variants", "ppo_sync", "ppo_fast"],
                       capture_output=True, text=True, timeout=120)
  assert out.returncode == 1
  assert "--variants ppo_fast: allowed values: ppo_sync, ppo_sync_bf16" in out.stderr


def _train(*flags):
  """The train benchmark at TINY sizes, its default configuration only."""
  return subprocess.run([sys.executable, "-m", "agile_rl.bench", "train", *TINY["train"],
                         "--configurations", "default", *flags],
                        env=dict(os.environ, MUJOCO_GL="disable"), capture_output=True,
                        text=True, timeout=600)


def test_train_benchmark_keeps_reads_and_resumes_its_runs(tmp_path):
  """Two runs of the budget take more than a sitting: a kept run is read, not
  trained again, and a larger budget resumes it from its checkpoint."""
  work = tmp_path / "train"
  first = _train("--work-dir", str(work))
  assert first.returncode == 0, first.stderr[-2000:]
  first = json.loads(first.stdout)
  assert "thesis" not in first and first["default_over_thesis_seconds_to_90"] is None
  assert first["default"]["frames"] == 1024 and first["default"]["resumed_at_frames"] == []
  assert first["default"]["reached_budget"]
  assert (work / "default.log").is_file() and (work / "default" / "checkpoint.pt").is_file()
  scalars = work / "default" / "scalars" / "train" / "wall_time_s.csv"
  logged = scalars.read_text()

  again = _train("--work-dir", str(work))
  assert again.returncode == 0, again.stderr[-2000:]
  assert json.loads(again.stdout)["default"] == first["default"]
  assert scalars.read_text() == logged  # read, not trained again

  longer = _train("--work-dir", str(work), "--frames", "2048")
  assert longer.returncode == 0, longer.stderr[-2000:]
  longer = json.loads(longer.stdout)["default"]
  assert longer["frames"] == 2048 and longer["resumed_at_frames"] == [1024]
  assert scalars.read_text().startswith(logged)  # the first part's rows kept
  assert longer["wall_time_s"] > first["default"]["wall_time_s"]  # over both parts


@pytest.mark.parametrize("change, message", [
    (["--seed", "1"], "holds a run of"),
    (["--eval-every", "0"], "--eval-every 0: must be a positive integer"),
])
def test_train_benchmark_refuses_to_mix_runs(tmp_path, change, message):
  work = tmp_path / "train"
  assert _train("--work-dir", str(work)).returncode == 0
  out = _train("--work-dir", str(work), "--frames", "2048", *change)
  assert out.returncode == 1 and message in out.stderr, out.stderr[-2000:]
  assert json.loads(_train("--work-dir", str(work)).stdout)["default"]["frames"] == 1024


@pytest.mark.parametrize("to_log", [False, True])
def test_a_failed_recipe_run_reports_the_end_of_its_output(tmp_path, to_log):
  from agile_rl.bench.recipe_runs import run_recipe
  log = str(tmp_path / "run.log") if to_log else None
  with pytest.raises(RuntimeError, match="num_envs=0; allowed values"):
    run_recipe("ppo_sync_plus", ["--num-envs", "0"], str(tmp_path), "bad", log_path=log)
